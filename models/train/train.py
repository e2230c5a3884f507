"""Trains the LPNN scorer on a dataset of `lpnn-dataset generate` and exports it to ONNX.

    models/train/.venv/bin/python models/train/train.py --data DIR --out models/lpnn.onnx

JAX, Flax (linen) and optax on the CPU, seeded. The network is the prototype's PointNet
segmentation head, narrowed (see models/README.md for why and what it costs):

  raw features [N, 30]  -> per-scene normalization (inside the model):
      colours (18 of the 24 shading values; alpha is always 1) / m, m the cloud's mean
      luminance of them; max(x, 0)^(1/4); luminance and RGB variances / m^2, ^(1/4);
      normal variance and occlusion as they are; then standardized by training-set constants
  neighbourhood (`--neighbors K`, default 6): each candidate's K nearest others (the rule of
      lpnn_core::neighbors, fed as an input): their mean minus its own standardized values
      (24), the largest absolute difference (24), the K distances and the length of the mean
      offset over the cloud's smallest nearest distance (K + 1): what greedy's removal order
      depends on and a candidate's own features cannot show
  per point 24 (+ 49 + K) -> 64 -> 128 -> 128 (ReLU)
  global max and mean pooling over the cloud (256), projected once per cloud
  head: 128 local + projected global -> 128 -> 64 -> 1 (ReLU between)

Loss: an ordinal (cumulative-link) model, logit_k = s - theta_k with binary cross-entropy per
level k, so that one score ranks for every R_t: by default the teacher's removal rank cut at
11 levels (R_t 0.1 to 0.95, a superset of the stored keep sets at 0.5, 0.75, 0.9), or with
`--labels rt` those three keep sets alone. Clouds of different
sizes are padded to a bucket and masked in the pooling, the normalization and the loss.

The ONNX graph is written with onnx's helper, op by op the same as `Net` (opset 17, dynamic
N, inputs `features` [1, N, 30], `positions` [1, N, 3] (metres) and `neighbors` int64
[1, N, K], output `score` [1, N, 1], metadata naming the feature layout), and checked against
JAX with onnxruntime on the test levels (relative 1e-5).
"""

import argparse
import csv
import hashlib
import json
import os
import sys
import time

import numpy as np

TRAINER_VERSION = "lpnn-train-3"  # 2: the exact-arithmetic log; 3: neighbours, fourth roots
RT_LEVELS = [0.5, 0.75, 0.9]
COLOUR = [d * 4 + c for d in range(6) for c in range(3)]  # R, G, B of the six directions
VARIANCES = [24, 27, 28, 29]  # luminance variance, RGB variance
PLAIN = [25, 26]  # normal variance, occlusion
LUM = np.array([0.2126, 0.7152, 0.0722], np.float32)
EPS = 1e-12
WIDTHS = (64, 128, 128)
# Rank cuts of the "rank" labels: kept at R_t = q means rank >= q (rank 1 = removed last).
CUTS = np.asarray([0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.75, 0.8, 0.9, 0.95], np.float32)
HEAD = (128, 64)


def load(data_dir):
    with open(os.path.join(data_dir, "manifest.json"), "rb") as f:
        raw = f.read()
    manifest = json.loads(raw)
    levels = []
    for e in manifest["level_entries"]:
        p = os.path.join(data_dir, e["prefix"])
        levels.append(
            {
                "entry": e,
                "x": np.load(p + "_features.npy").astype(np.float32),
                "keep": np.load(p + "_keep.npy").astype(np.float32),
                "rank": np.load(p + "_rank.npy").astype(np.float32)[:, 0],
                "pos": np.load(p + "_positions.npy").astype(np.float32),
            }
        )
    return manifest, hashlib.sha256(raw).hexdigest(), levels


def neighbors_np(pos, k):
    """[N, k] int64: each candidate's k nearest other candidates, nearest first, ties by index.

    The rule of `lpnn_core::neighbors::nearest`: squared distances in f64 from the f32
    positions, ordered by (distance, index); a cloud of k or fewer points pads with the point
    itself."""
    n = len(pos)
    p = pos.astype(np.float64)
    out = np.empty((n, k), np.int64)
    for s in range(0, n, 512):
        d = p[s : s + 512, None, :] - p[None, :, :]
        d2 = (d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1]) + d[..., 2] * d[..., 2]
        rows = np.arange(s, min(s + 512, n))
        d2[rows - s, rows] = np.inf
        order = np.argsort(d2, axis=1, kind="stable")[:, :k]
        if n - 1 < k:
            order = np.concatenate([order[:, : n - 1], np.repeat(rows[:, None], k - (n - 1), 1)], 1)
        out[s : s + 512] = order
    return out


def lum_matrix():
    """[18, 6]: the luminance of each direction from the 18 colours."""
    w = np.zeros((18, 6), np.float32)
    for d in range(6):
        w[d * 3 : d * 3 + 3, d] = LUM
    return w


def normalize_np(x, mask=None):
    """The in-model normalization in numpy (for the standardization constants)."""
    if mask is None:
        mask = np.ones(x.shape[0], np.float32)
    colour = x[:, COLOUR]
    lum = colour @ lum_matrix()
    m = max((lum * mask[:, None]).sum() / (6 * mask.sum()), EPS)
    c = np.sqrt(np.sqrt(np.maximum(colour / m, 0)))
    v = np.sqrt(np.sqrt(np.maximum(x[:, VARIANCES] / (m * m), 0)))
    return np.concatenate([c, v, x[:, PLAIN]], axis=1)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--epochs", type=int, default=60)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--max-levels", type=int, default=0, help="use only this many levels (smoke runs)")
    ap.add_argument("--widths", default="64,128,128", help="per-point layer widths")
    ap.add_argument("--head", default="128,64", help="head layer widths")
    ap.add_argument("--labels", choices=["rt", "rank"], default="rank",
                    help="ordinal targets: the 3 R_t keep sets, or the teacher's rank cut at 10 levels")
    ap.add_argument("--neighbors", type=int, default=6, help="nearest neighbours the model sees (0: none)")
    ap.add_argument("--curves", default=None, help="CSV of the training curves")
    ap.add_argument("--parity-dir", default=None, help="write a stored input and its onnxruntime scores here")
    a = ap.parse_args()
    global WIDTHS, HEAD
    WIDTHS = tuple(int(w) for w in a.widths.split(","))
    HEAD = tuple(int(w) for w in a.head.split(","))

    import jax
    import jax.numpy as jnp
    import flax.linen as nn
    import optax

    jax.config.update("jax_default_matmul_precision", "highest")
    t_start = time.time()
    manifest, manifest_sha, levels = load(a.data)
    if a.max_levels:
        # Keep the split: some of each.
        levels = [l for l in levels if l["entry"]["split"] != "train"][: max(2, a.max_levels // 4)] + [
            l for l in levels if l["entry"]["split"] == "train"
        ][: a.max_levels]
    for l in levels:
        l["nb"] = neighbors_np(l["pos"], a.neighbors) if a.neighbors else None
    train = [l for l in levels if l["entry"]["split"] == "train"]
    val = [l for l in levels if l["entry"]["split"] == "validation"]
    test = [l for l in levels if l["entry"]["split"] == "test"]
    if not train or not (val or test):
        sys.exit("train.py: the dataset needs train levels and validation or test levels")
    if not val:
        val = test
    print(f"{len(train)} train, {len(val)} validation, {len(test)} test levels; "
          f"{sum(len(l['x']) for l in train)} train candidates", flush=True)

    allf = np.concatenate([normalize_np(l["x"]) for l in train])
    mu = allf.mean(0).astype(np.float32)
    sd = (allf.std(0) + 1e-6).astype(np.float32)
    wl = jnp.asarray(lum_matrix())

    K = a.neighbors

    def neighbor_features(h, pos, nb, mask):
        """What a candidate's k nearest neighbours say (see the module doc): their mean minus
        its own standardized values, the largest absolute difference, the distances to them
        and the length of their mean offset, both over the cloud's smallest nearest distance
        (a lattice's spacing)."""
        take = jax.vmap(lambda t, i: t[i])
        hn = take(h, nb)  # [B, P, K, 24]
        off = take(pos, nb) - pos[:, :, None, :]  # [B, P, K, 3]
        dist = jnp.sqrt((off[..., 0] * off[..., 0] + off[..., 1] * off[..., 1]) + off[..., 2] * off[..., 2])
        spacing = jnp.maximum(jnp.where(mask > 0, dist[..., 0], jnp.inf).min(1), EPS)[:, None, None]
        dh = hn - h[:, :, None, :]
        # Sums in the export's order (neighbour by neighbour).
        lap, big, mo = dh[:, :, 0], jnp.abs(dh[:, :, 0]), off[:, :, 0]
        for k in range(1, K):
            lap, big, mo = lap + dh[:, :, k], jnp.maximum(big, jnp.abs(dh[:, :, k])), mo + off[:, :, k]
        lap = lap / K
        mo = mo / K
        mo_len = jnp.sqrt((mo[..., 0] * mo[..., 0] + mo[..., 1] * mo[..., 1]) + mo[..., 2] * mo[..., 2])
        return jnp.concatenate([lap, big, dist / spacing, mo_len[..., None] / spacing], -1)

    class Net(nn.Module):
        @nn.compact
        def __call__(self, x, pos, nb, mask):
            # x [B, P, 30], pos [B, P, 3], nb [B, P, K], mask [B, P]
            colour = x[..., jnp.asarray(COLOUR)]
            lum = colour @ wl
            msum = mask.sum(1)[:, None, None]
            m = jnp.maximum((lum * mask[..., None]).sum((1, 2), keepdims=True) / (6 * msum), EPS)
            c = jnp.sqrt(jnp.sqrt(jnp.maximum(colour / m, 0)))
            v = jnp.sqrt(jnp.sqrt(jnp.maximum(x[..., jnp.asarray(VARIANCES)] / (m * m), 0)))
            f = jnp.concatenate([c, v, x[..., jnp.asarray(PLAIN)]], -1)
            h = (f - mu) * (1.0 / sd)
            if K:
                h = jnp.concatenate([h, neighbor_features(h, pos, nb, mask)], -1)
            for i, w in enumerate(WIDTHS):
                h = nn.relu(nn.Dense(w, name=f"local{i}")(h))
            neg = jnp.where(mask[..., None] > 0, h, -jnp.inf)
            gmax = neg.max(1, keepdims=True)
            gmean = (h * mask[..., None]).sum(1, keepdims=True) / mask.sum(1)[:, None, None]
            g = jnp.concatenate([gmax, gmean], -1)
            gproj = nn.Dense(HEAD[0], use_bias=False, name="global")(g)
            h = nn.relu(nn.Dense(HEAD[0], name="head0")(h) + gproj)
            h = nn.relu(nn.Dense(HEAD[1], name="head1")(h))
            return nn.Dense(1, name="out")(h)[..., 0]

    net = Net()
    key = jax.random.PRNGKey(a.seed)
    params = {
        "net": net.init(key, jnp.zeros((1, 8, 30)), jnp.zeros((1, 8, 3)),
                        jnp.zeros((1, 8, max(K, 1)), jnp.int32), jnp.ones((1, 8)))["params"],
        "theta": jnp.asarray(np.linspace(-1.0, 1.0, 3 if a.labels == "rt" else len(CUTS)), jnp.float32),
    }

    def bucket(n):
        b = 128
        while b < n:
            b *= 2
        return b

    def pad(level):
        n = len(level["x"])
        b = bucket(n)
        x = np.zeros((1, b, 30), np.float32)
        x[0, :n] = level["x"]
        if a.labels == "rt":
            target = level["keep"]
        else:
            target = (level["rank"][:, None] >= CUTS[None, :]).astype(np.float32)
        keep = np.zeros((1, b, target.shape[1]), np.float32)
        keep[0, :n] = target
        mask = np.zeros((1, b), np.float32)
        mask[0, :n] = 1
        pos = np.zeros((1, b, 3), np.float32)
        pos[0, :n] = level["pos"]
        nb = np.repeat(np.arange(b, dtype=np.int32)[None, :, None], max(K, 1), 2)
        if K:
            nb[0, :n] = level["nb"]
        return jnp.asarray(x), jnp.asarray(pos), jnp.asarray(nb), jnp.asarray(mask), jnp.asarray(keep)

    def loss_fn(p, x, pos, nb, mask, keep):
        s = net.apply({"params": p["net"]}, x, pos, nb, mask)
        theta = jnp.cumsum(jnp.concatenate([p["theta"][:1], jax.nn.softplus(p["theta"][1:])]))
        logits = s[..., None] - theta
        bce = optax.sigmoid_binary_cross_entropy(logits, keep).mean(-1)
        return (bce * mask).sum() / mask.sum()

    steps_per_epoch = len(train)
    sched = optax.cosine_decay_schedule(a.lr, a.epochs * steps_per_epoch, alpha=0.05)
    opt = optax.chain(optax.clip_by_global_norm(1.0), optax.adamw(sched, weight_decay=1e-4))
    state = opt.init(params)

    @jax.jit
    def step(p, st, x, pos, nb, mask, keep):
        l, g = jax.value_and_grad(loss_fn)(p, x, pos, nb, mask, keep)
        up, st = opt.update(g, st, p)
        return optax.apply_updates(p, up), st, l

    eval_loss = jax.jit(loss_fn)
    padded_train = [pad(l) for l in train]
    padded_val = [pad(l) for l in val]

    # Compiled once per bucket size (JAX's eager ops compile per shape: unpadded levels took
    # minutes).
    forward = jax.jit(lambda p, x, pos, nb, mask: net.apply({"params": p}, x, pos, nb, mask))

    def precision(p, levels_p, levels_raw):
        # Share of the model's top (1 - R_t) that the teacher kept, averaged over R_t and levels.
        out = []
        for (x, pos, nb, mask, _), l in zip(levels_p, levels_raw):
            n = len(l["x"])
            s = np.asarray(forward(p["net"], x, pos, nb, mask))[0, :n]
            order = np.argsort(-s, kind="stable")
            for r in range(3):
                k = int(l["keep"][:, r].sum())
                out.append(l["keep"][order[:k], r].mean())
        return float(np.mean(out))

    rng = np.random.default_rng(a.seed)
    best = (np.inf, params, -1)
    curves = []
    for epoch in range(a.epochs):
        t0 = time.time()
        losses = []
        for i in rng.permutation(len(padded_train)):
            params, state, l = step(params, state, *padded_train[i])
            losses.append(float(l))
        vl = float(np.mean([float(eval_loss(params, *v)) for v in padded_val]))
        vp = precision(params, padded_val, val)
        curves.append((epoch, float(np.mean(losses)), vl, vp, time.time() - t0))
        print(f"epoch {epoch:3d} train {np.mean(losses):.4f} validation {vl:.4f} "
              f"precision {vp:.3f} ({time.time() - t0:.1f}s)", flush=True)
        if vl < best[0]:
            best = (vl, jax.tree_util.tree_map(lambda t: t, params), epoch)
    params = best[1]
    train_s = time.time() - t_start
    print(f"best epoch {best[2]} (validation loss {best[0]:.4f}); trained in {train_s:.0f}s", flush=True)
    if a.curves:
        with open(a.curves, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["epoch", "train_loss", "validation_loss", "validation_precision", "seconds"])
            w.writerows(curves)

    # Export.
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    P = jax.tree_util.tree_map(np.asarray, params["net"])
    inits = []

    def const(name, arr):
        inits.append(numpy_helper.from_array(np.asarray(arr), name))
        return name

    nodes = []

    def node(op, ins, out, **kw):
        nodes.append(helper.make_node(op, ins, [out], name=out, **kw))
        return out

    x = "features"
    colour = node("Gather", [x, const("colour_idx", np.asarray(COLOUR, np.int64))], "colour", axis=2)
    lum = node("MatMul", [colour, const("lum_w", lum_matrix())], "lum")
    # Means over the cloud as matrix products with a column of ones: onnxruntime's ReduceMean
    # over the points axis of [1, N, 128] was the slowest node (100k points: 464 ms in all with
    # it, 290 ms with this, one thread).
    n_dim = node("Slice", [node("Shape", [x], "x_shape"), const("i1", np.asarray([1], np.int64)),
                           const("i2", np.asarray([2], np.int64))], "n_dim")
    ones = node("ConstantOfShape", [node("Concat", [n_dim, const("one_dim", np.asarray([1], np.int64))],
                                         "ones_shape", axis=0)], "ones",
                value=numpy_helper.from_array(np.asarray([1.0], np.float32)))
    n_f = node("Cast", [n_dim], "n_float", to=TensorProto.FLOAT)

    def cloud_mean(t, name):
        # t [1, N, C] -> [1, 1, C]
        summed = node("MatMul", [node("Transpose", [t], name + "_t", perm=[0, 2, 1]), ones], name + "_sum")
        return node("Div", [node("Transpose", [summed], name + "_tt", perm=[0, 2, 1]), n_f], name)

    lum_point = node("ReduceSum", [lum, const("axis2", np.asarray([2], np.int64))], "lum_point", keepdims=1)
    m0 = node("Div", [cloud_mean(lum_point, "lum_cloud"), const("six", np.asarray(6.0, np.float32))], "lum_mean")
    m = node("Max", [m0, const("eps", np.asarray(EPS, np.float32))], "m")
    zero = const("zero", np.asarray(0.0, np.float32))
    c = node("Div", [colour, m], "colour_rel")
    c = node("Max", [c, zero], "colour_pos")
    # Fourth roots, not logarithms: Sqrt is correctly rounded in every onnxruntime kernel, so
    # the same bits on any number of threads. onnxruntime's Log has a vector body and a
    # scalar tail that differ in the last bit, and where the tail falls depends on the split
    # (1 of 100k scores moved by an ulp between 1 and 2 threads); a logarithm built from exact
    # operations (lpnn-train-2) fixed that but cost a third of the inference time.
    c = node("Sqrt", [node("Sqrt", [c], "colour_sqrt")], "colour_root4")
    var = node("Gather", [x, const("var_idx", np.asarray(VARIANCES, np.int64))], "var", axis=2)
    m2 = node("Mul", [m, m], "m2")
    v = node("Max", [node("Div", [var, m2], "var_rel"), zero], "var_pos")
    v = node("Sqrt", [node("Sqrt", [v], "var_sqrt")], "var_root4")
    plain = node("Gather", [x, const("plain_idx", np.asarray(PLAIN, np.int64))], "plain", axis=2)
    f = node("Concat", [c, v, plain], "normalized", axis=2)
    h = node("Mul", [node("Sub", [f, const("mu", mu)], "centred"), const("inv_sd", 1.0 / sd)], "standardized")

    def export_neighbor_features(h):
        # As `neighbor_features`, with a Gather per neighbour and sums in a fixed order: only
        # exact operations (Gather, Sub, Abs, Max, Mul, Add, Div, Sqrt), so the same bits on
        # any number of threads.
        h2 = node("Squeeze", [h, const("axis0", np.asarray([0], np.int64))], "h_points")
        p2 = node("Squeeze", ["positions", "axis0"], "p_points")
        axis = [const(f"xyz{c}", np.asarray(c, np.int64)) for c in range(3)]

        def length(v, name):
            sq = [node("Mul", [c, c], f"{name}_sq{i}")
                  for i, c in enumerate(node("Gather", [v, axis[i]], f"{name}_{i}", axis=2) for i in range(3))]
            return node("Sqrt", [node("Add", [node("Add", [sq[0], sq[1]], f"{name}_xy"), sq[2]], f"{name}_xyz")],
                        name)  # [1, N]

        lap = big = mo = None
        dists = []
        for k in range(K):
            idx = node("Gather", ["neighbors", const(f"nb{k}", np.asarray(k, np.int64))], f"nb_idx{k}", axis=2)
            dh = node("Sub", [node("Gather", [h2, idx], f"nb_h{k}", axis=0), h], f"nb_dh{k}")
            off = node("Sub", [node("Gather", [p2, idx], f"nb_p{k}", axis=0), "positions"], f"nb_off{k}")
            ad = node("Abs", [dh], f"nb_adh{k}")
            lap = dh if lap is None else node("Add", [lap, dh], f"nb_lap{k}")
            big = ad if big is None else node("Max", [big, ad], f"nb_big{k}")
            mo = off if mo is None else node("Add", [mo, off], f"nb_mo{k}")
            dists.append(node("Unsqueeze", [length(off, f"nb_dist{k}"), const(f"axis2_{k}", np.asarray([2], np.int64))],
                              f"nb_d{k}"))
        kk = const("k_float", np.asarray(float(K), np.float32))
        # The cloud's smallest nearest distance (a lattice's spacing): a minimum is exact, a
        # mean would differ between JAX and onnxruntime by its summation order (6e-6 relative
        # at 1,620 points, too much for the parity bar).
        spacing = node("Max", [node("ReduceMin", [dists[0]], "spacing0", axes=[1], keepdims=1),
                               const("eps_s", np.asarray(EPS, np.float32))], "spacing")
        d = node("Div", [node("Concat", dists, "nb_dists", axis=2), spacing], "nb_dist_rel")
        mo_len = node("Unsqueeze", [length(node("Div", [mo, kk], "nb_mo_mean"), "nb_mo_len"), "axis2_0"], "nb_mo_len3")
        return node("Concat", [node("Div", [lap, kk], "nb_lap_mean"), big, d,
                               node("Div", [mo_len, spacing], "nb_mo_rel")], "neighbor_features", axis=2)

    def dense(h, layer, name, relu=True, bias=True):
        y = node("MatMul", [h, const(name + "_w", P[layer]["kernel"])], name + "_mm")
        if bias:
            y = node("Add", [y, const(name + "_b", P[layer]["bias"])], name + "_add")
        return node("Relu", [y], name) if relu else y

    if K:
        h = node("Concat", [h, export_neighbor_features(h)], "with_neighbors", axis=2)
    for i in range(len(WIDTHS)):
        h = dense(h, f"local{i}", f"local{i}")
    gmax = node("ReduceMax", [h], "global_max", axes=[1], keepdims=1)
    gmean = cloud_mean(h, "global_mean")
    g = node("Concat", [gmax, gmean], "global", axis=2)
    gproj = dense(g, "global", "global_proj", relu=False, bias=False)  # [1, 1, 128], once per cloud
    h0 = dense(h, "head0", "head0_lin", relu=False)
    h0 = node("Relu", [node("Add", [h0, gproj], "head0_sum")], "head0")
    h1 = dense(h0, "head1", "head1")
    node("Identity", [dense(h1, "out", "out", relu=False)], "score")
    graph = helper.make_graph(
        nodes,
        "lpnn",
        [helper.make_tensor_value_info("features", TensorProto.FLOAT, [1, "N", 30])]
        + ([helper.make_tensor_value_info("positions", TensorProto.FLOAT, [1, "N", 3]),
            helper.make_tensor_value_info("neighbors", TensorProto.INT64, [1, "N", K])] if K else []),
        [helper.make_tensor_value_info("score", TensorProto.FLOAT, [1, "N", 1])],
        inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)], producer_name=TRAINER_VERSION)
    model.ir_version = 8
    for k, val_ in {
        "lpnn.feature_layout": manifest["feature_layout"]["name"],
        "lpnn.feature_layout_version": str(manifest["feature_layout"]["version"]),
        "lpnn.dataset_manifest_sha256": manifest_sha,
        "lpnn.trainer_version": TRAINER_VERSION,
        "lpnn.training_seed": str(a.seed),
        "lpnn.epochs": str(a.epochs),
        "lpnn.best_epoch": str(best[2]),
        "lpnn.neighbors": str(K),
    }.items():
        e = model.metadata_props.add()
        e.key, e.value = k, val_
    onnx.checker.check_model(model)
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    tmp = a.out + ".tmp"
    with open(tmp, "wb") as fh:
        fh.write(model.SerializeToString())
    os.replace(tmp, a.out)

    # Parity: onnxruntime against JAX on the test levels (unpadded, every point valid).
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    sess = ort.InferenceSession(a.out, so, providers=["CPUExecutionProvider"])
    worst = 0.0
    def ort_inputs(l):
        feeds = {"features": l["x"][None]}
        if K:
            feeds.update(positions=l["pos"][None], neighbors=l["nb"][None])
        return feeds

    for l in test or val:
        # JAX on the padded, masked cloud (as in training); onnxruntime on the cloud itself.
        ref = np.asarray(forward(params["net"], *pad(l)[:4]))[0, : len(l["x"])]
        got = sess.run(None, ort_inputs(l))[0][0, :, 0]
        worst = max(worst, float(np.max(np.abs(got - ref) / np.maximum(1.0, np.abs(ref)))))
    print(f"onnxruntime against JAX on {len(test or val)} levels: worst relative difference {worst:.2e}")
    if worst > 1e-5:
        sys.exit(f"train.py: parity failed ({worst:.2e} > 1e-5)")
    if a.parity_dir:
        os.makedirs(a.parity_dir, exist_ok=True)
        l = (test or val)[0]
        np.save(os.path.join(a.parity_dir, "input.npy"), l["x"])
        if K:
            np.save(os.path.join(a.parity_dir, "positions.npy"), l["pos"])
            np.save(os.path.join(a.parity_dir, "neighbors.npy"), l["nb"])
        np.save(os.path.join(a.parity_dir, "scores.npy"), sess.run(None, ort_inputs(l))[0][0])
    summary = {
        "trainer": TRAINER_VERSION,
        "dataset_manifest_sha256": manifest_sha,
        "levels": {"train": len(train), "validation": len(val), "test": len(test)},
        "train_candidates": int(sum(len(l["x"]) for l in train)),
        "epochs": a.epochs,
        "labels": a.labels,
        "best_epoch": best[2],
        "validation_loss": best[0],
        "validation_precision": curves[best[2]][3],
        "train_seconds": train_s,
        "parity_worst_relative": worst,
        "widths": list(WIDTHS),
        "head": list(HEAD),
        "neighbors": K,
        "macs_per_point": int((24 + (49 + K if K else 0)) * WIDTHS[0] + WIDTHS[0] * WIDTHS[1] + WIDTHS[1] * WIDTHS[2]
                              + WIDTHS[2] * HEAD[0] + HEAD[0] * HEAD[1] + HEAD[1]),
        "parameters": int(sum(np.size(t) for t in jax.tree_util.tree_leaves(P))),
    }
    print(json.dumps(summary))
    with open(os.path.splitext(a.out)[0] + ".train.json", "w") as fh:
        json.dump(summary, fh, indent=2)


if __name__ == "__main__":
    main()

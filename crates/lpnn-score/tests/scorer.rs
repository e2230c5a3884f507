//! The scorer against the trainer's onnxruntime, its determinism, the models it refuses, and
//! the options that name its method.

use lpnn_core::features::FeatureVector;
use lpnn_core::placement::PlacementMethod;
use lpnn_core::select::SelectRule;
use lpnn_score::{Convention, Lpnn, Model, ModelError};
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// A little-endian f32 `.npy` as (shape, data).
fn read_npy(path: &Path) -> (Vec<usize>, Vec<f32>) {
    let b = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    lpnn_bake::io::read_npy_f32(&b).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn parity_input() -> Vec<FeatureVector> {
    let (shape, data) = read_npy(&root().join("models/parity/input.npy"));
    assert_eq!(shape[1], 30);
    data.chunks_exact(30)
        .map(|c| c.try_into().unwrap())
        .collect()
}

/// The parity level's candidate positions (f32 metres, as the dataset stores them).
fn parity_positions() -> Vec<[f32; 3]> {
    let (shape, data) = read_npy(&root().join("models/parity/positions.npy"));
    assert_eq!(shape[1], 3);
    data.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
}

/// Positions on an exact grid (multiples of 0.25 m): translating them by whole metres moves
/// no bit of a difference, so a translated copy has the same neighbours.
fn grid_positions(n: usize) -> Vec<[f32; 3]> {
    (0..n)
        .map(|i| {
            [
                (i % 37) as f32 * 1.25,
                ((i / 37) % 23) as f32 * 0.75,
                (i / 851) as f32,
            ]
        })
        .collect()
}

#[test]
fn rust_scores_equal_the_trainers_onnxruntime_scores() {
    let features = parity_input();
    let positions = parity_positions();
    let (_, expected) = read_npy(&root().join("models/parity/scores.npy"));
    let model = Lpnn::builtin(SelectRule::Spread, 1).unwrap().model;
    assert_eq!(model.info.convention, Convention::Lpnn);
    assert_eq!(model.info.feature_layout, "lpnn-unity-30 v1");
    assert!(model.info.dataset_manifest_sha256.is_some() && model.info.trainer_version.is_some());
    // The neighbour rule is the trainer's, index for index.
    let k = model
        .info
        .neighbors
        .expect("the shipped model reads neighbours");
    let b = std::fs::read(root().join("models/parity/neighbors.npy")).unwrap();
    let (shape, trainer_nb) = lpnn_bake::io::read_npy_i64(&b).unwrap();
    assert_eq!(shape, vec![positions.len(), k]);
    let ours: Vec<i64> = lpnn_core::neighbors::nearest(&positions, k)
        .into_iter()
        .map(i64::from)
        .collect();
    assert_eq!(ours, trainer_nb);
    let got = model.score(&features, &positions).unwrap();
    assert_eq!(got.len(), expected.len());
    let worst = got
        .iter()
        .zip(&expected)
        .map(|(a, b)| ((a - b).abs() / b.abs().max(1.0)) as f64)
        .fold(0.0, f64::max);
    assert!(worst <= 1e-5, "worst relative difference {worst:e}");
    // Not a constant: the scores rank the candidates.
    let (lo, hi) = got
        .iter()
        .fold((f32::MAX, f32::MIN), |(a, b), s| (a.min(*s), b.max(*s)));
    assert!(hi - lo > 0.1, "{lo}..{hi}");
}

#[test]
fn scores_are_the_same_bits_on_one_and_two_threads_and_in_any_cloud_size() {
    let features = parity_input();
    let positions = parity_positions();
    let one = Model::from_file(&root().join("models/lpnn.onnx"), 1).unwrap();
    let two = Model::from_file(&root().join("models/lpnn.onnx"), 2).unwrap();
    let a = one.score(&features, &positions).unwrap();
    let b = two.score(&features, &positions).unwrap();
    assert!(a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()));
    // 50k distinct points: onnxruntime's Log gave one of them another last bit on 2 threads.
    let many: Vec<FeatureVector> = (0..50_000)
        .map(|i| {
            let mut f = features[i % features.len()];
            f[0] *= 1.0 + i as f32 * 1e-6;
            f[26] = (i % 97) as f32 / 96.0;
            f
        })
        .collect();
    let at = grid_positions(many.len());
    let (a2, b2) = (
        one.score(&many, &at).unwrap(),
        two.score(&many, &at).unwrap(),
    );
    let differ = a2
        .iter()
        .zip(&b2)
        .filter(|(x, y)| x.to_bits() != y.to_bits())
        .count();
    assert_eq!(differ, 0, "scores that differ between 1 and 2 threads");
    // A cloud and four copies of it, 1 km apart: each point has the same neighbours and the
    // pooled context is the same, so are the scores up to rounding of the means.
    let n = features.len();
    let at = grid_positions(n);
    let a = two.score(&features, &at).unwrap();
    let big: Vec<FeatureVector> = (0..4).flat_map(|_| features.iter().copied()).collect();
    let big_at: Vec<[f32; 3]> = (0..4)
        .flat_map(|c| {
            at.iter()
                .map(move |p| [p[0] + 1000.0 * c as f32, p[1], p[2]])
        })
        .collect();
    let c = two.score(&big, &big_at).unwrap();
    for (x, y) in a.iter().zip(&c[3 * n..]) {
        assert!((x - y).abs() <= 1e-4 * x.abs().max(1.0), "{x} {y}");
    }
    assert!(one.score(&[], &[]).unwrap().is_empty());
    assert!(matches!(
        one.score(&features, &at[1..]),
        Err(ModelError::Positions { .. })
    ));
}

#[test]
fn a_model_sees_the_features_in_order() {
    // sum.onnx scores each candidate by the sum of its 30 features.
    let m = Model::from_file(&root().join("crates/lpnn-score/tests/data/sum.onnx"), 1).unwrap();
    let f: Vec<FeatureVector> = (0..5)
        .map(|i| std::array::from_fn(|k| (i * 30 + k) as f32))
        .collect();
    let s = m.score(&f, &grid_positions(f.len())).unwrap();
    for (i, x) in s.iter().enumerate() {
        let want: f32 = (0..30).map(|k| (i * 30 + k) as f32).sum();
        assert_eq!(*x, want);
    }
}

#[test]
fn a_model_with_neighbourhood_inputs_gets_the_nearest_candidates() {
    // first_neighbor.onnx scores each candidate by the index of its nearest neighbour.
    let m = Model::from_file(
        &root().join("crates/lpnn-score/tests/data/first_neighbor.onnx"),
        1,
    )
    .unwrap();
    assert_eq!(m.info.neighbors, Some(6));
    let features = parity_input();
    let at = grid_positions(features.len());
    let s = m.score(&features, &at).unwrap();
    let nb = lpnn_core::neighbors::nearest(&at, 6);
    for (i, x) in s.iter().enumerate() {
        assert_eq!(*x, nb[i * 6] as f32, "candidate {i}");
    }
    // Not the next index: the first point's nearest is the next row (0.75 m along y), not
    // the next point along x (1.25 m) or the next layer (1 m).
    assert_eq!(s[0], 37.0);
}

#[test]
fn the_prototypes_model_runs_on_its_raw_convention() {
    let p = root().join("../shared/peers/lpnn/lightprobe_model.onnx");
    let m = Model::from_file(&p, 1).unwrap();
    assert_eq!(m.info.convention, Convention::Prototype);
    let s = m.score(&parity_input(), &parity_positions()).unwrap();
    assert!(
        s.iter().all(|x| x.is_finite() && (0.0..=1.0).contains(x)),
        "sigmoid scores"
    );
    assert_eq!(
        Lpnn::new(m, SelectRule::Top).with_polish(false).name(),
        "lpnn-prototype"
    );
}

#[test]
fn bad_models_are_refused_with_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    let junk = dir.path().join("junk.onnx");
    std::fs::write(&junk, b"this is not a protobuf").unwrap();
    let data = root().join("crates/lpnn-score/tests/data");
    let cases: [(PathBuf, &str); 5] = [
        (junk.clone(), "not a loadable ONNX model"),
        (
            data.join("wrong_width.onnx"),
            "expected [1 or dynamic, dynamic N, 30]",
        ),
        (data.join("wrong_layout.onnx"), "lpnn-unity-30 v2"),
        (
            data.join("float_neighbors.onnx"),
            "expected float32 [1, N, 3] and int64 [1, N, K]",
        ),
        (dir.path().join("missing.onnx"), "cannot read"),
    ];
    for (path, want) in cases {
        let e = match Model::from_file(&path, 1) {
            Err(e) => lpnn_core::error::chain(&e),
            Ok(_) => panic!("{} loaded", path.display()),
        };
        assert!(e.contains(want), "{}: {e}", path.display());
        assert!(
            e.contains(&path.display().to_string()),
            "names the file: {e}"
        );
    }
    assert!(matches!(
        Model::from_file(&junk, 1),
        Err(ModelError::NotOnnx { .. })
    ));
}

#[test]
fn the_library_places_with_what_lpnn_bake_places_with() {
    // `lpnn bake --method lpnn` builds this spec; a library caller of Lpnn gets the same method.
    let cli = lpnn_score::MethodSpec::parse("lpnn", None, SelectRule::Spread)
        .unwrap()
        .build(1)
        .unwrap();
    let lib = Lpnn::builtin(SelectRule::Spread, 1).unwrap();
    assert_eq!(lib.name(), cli.name());
    assert_eq!(lib.name(), "lpnn+polish");
    assert_eq!(lib.with_polish(false).name(), "lpnn");
}

#[test]
fn a_polish_pool_is_for_lpnns_polish_only() {
    use lpnn_score::{MethodError, MethodOptions, MethodSpec, PolishPool};
    let opts = |method: &str, no_polish: bool, pool: PolishPool| MethodOptions {
        method: method.into(),
        no_polish,
        polish_pool: pool,
        ..Default::default()
    };
    assert!(matches!(
        opts("lpnn", false, PolishPool::All).spec(),
        Ok(MethodSpec::Lpnn {
            polish: true,
            pool: PolishPool::All,
            ..
        })
    ));
    assert_eq!(
        opts("greedy", false, PolishPool::All).spec(),
        Err(MethodError::Pool { method: "greedy" })
    );
    assert_eq!(
        opts("lpnn", true, PolishPool::All).spec(),
        Err(MethodError::PoolWithoutPolish)
    );
    // The default pool goes with every method, polished or not.
    assert!(opts("greedy", false, PolishPool::Scores).spec().is_ok());
    assert!(opts("lpnn", true, PolishPool::Scores).spec().is_ok());
    // The same for a comparison's lpnn rows.
    let set = |no_polish: bool| lpnn_score::MethodSetOptions {
        methods: vec!["greedy".into(), "lpnn".into()],
        model: None,
        select: SelectRule::Spread,
        no_polish,
        polish_pool: PolishPool::All,
    };
    assert!(matches!(
        set(true).build(1),
        Err(lpnn_score::MethodSetError::Method(
            MethodError::PoolWithoutPolish
        ))
    ));
    let names: Vec<String> = set(false)
        .build(1)
        .unwrap()
        .iter()
        .map(|m| m.name().to_string())
        .collect();
    assert_eq!(names, ["greedy", "lpnn", "lpnn+polish"]);
    assert_eq!("all".parse(), Ok(PolishPool::All));
    assert_eq!("scores".parse(), Ok(PolishPool::Scores));
    assert!("every".parse::<PolishPool>().is_err());
}

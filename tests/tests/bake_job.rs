//! `lpnn bake` as a library: methods against each other, the layout file, the glTF output.

mod common;

use common::{shared_scene, write};
use glam::DVec3;
use lpnn_bake::backend::CpuBackend;
use lpnn_bake::bvh::SceneBvh;
use lpnn_bake::chain::ChainSettings;
use lpnn_bake::job::eval_points::EvalSettings;
use lpnn_bake::job::{BakeJob, BakeOutput, JobTarget, bake_layout};
use lpnn_bake::scene::Scene;
use lpnn_bake::scene::import;
use lpnn_bake::trace::radiance::Tracer;
use lpnn_bake::trace::sky::Sky;
use lpnn_core::candidates::Density;
use lpnn_core::layout::Layout;
use lpnn_core::progress::Progress;
use lpnn_core::select::SelectRule;
use lpnn_score::MethodSpec;
use serde_json::json;

fn shadow_scene(dir: &std::path::Path) -> Scene {
    import::load(&write(
        dir,
        "shadow.glb",
        &lpnn_tests::levels::shadow_room(),
    ))
    .unwrap()
}

/// A job and the name of its method.
struct Job {
    job: BakeJob,
    method: String,
}

/// Runs `j` with its method (the scorer's default model and selection for `lpnn`).
fn run(scene: &Scene, bvh: &SceneBvh, j: &Job) -> Result<BakeOutput, String> {
    let spec = MethodSpec::parse(&j.method, None, SelectRule::Spread).map_err(|e| e.to_string())?;
    let method = spec.build(2).map_err(|e| e.to_string())?;
    bake_layout(
        &Tracer::new(scene, bvh, &Sky::None),
        &CpuBackend,
        &j.job,
        method.as_ref(),
        &Progress::quiet(),
    )
    .map_err(|e| e.to_string())
}

fn job(method: &str, target: JobTarget) -> Job {
    let mut chain = ChainSettings {
        density: Density::Spacing(1.0),
        ..Default::default()
    };
    chain.radiance.samples = 128;
    Job {
        job: BakeJob {
            chain,
            target,
            eval: EvalSettings {
                eps: 128,
                ref_samples: 512,
                ..Default::default()
            },
            seed: 1,
            ..Default::default()
        },
        method: method.into(),
    }
}

fn rmse(scene: &Scene, bvh: &SceneBvh, j: &Job) -> (usize, f64, Layout) {
    let out = run(scene, bvh, j).unwrap();
    let r = out.report.unwrap();
    (out.layout.probes.len(), r.layout.relative_rmse, out.layout)
}

#[test]
fn greedy_beats_random_and_uniform_and_degrades_with_budget() {
    let dir = tempfile::tempdir().unwrap();
    let scene = shadow_scene(dir.path());
    let bvh = SceneBvh::build(&scene);
    let (n_u, e_uniform, _) = rmse(&scene, &bvh, &job("uniform", JobTarget::Rt(0.75)));
    let (n_r, e_random, _) = rmse(&scene, &bvh, &job("random", JobTarget::Budget(n_u)));
    let (n_g, e_greedy, _) = rmse(&scene, &bvh, &job("greedy", JobTarget::Budget(n_u)));
    assert_eq!((n_r, n_g), (n_u, n_u), "equal budgets");
    assert!(
        e_greedy < e_random && e_greedy < e_uniform,
        "greedy {e_greedy}, random {e_random}, uniform {e_uniform}"
    );
    let (_, e_small, _) = rmse(&scene, &bvh, &job("greedy", JobTarget::Budget(n_u / 3)));
    let (_, e_dense, _) = rmse(&scene, &bvh, &job("dense", JobTarget::Rt(0.0)));
    assert!(
        e_small > e_greedy && e_greedy > e_dense,
        "{e_small} > {e_greedy} > {e_dense}"
    );
}

#[test]
fn rt_zero_keeps_everything_and_tiny_budgets_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let scene = shadow_scene(dir.path());
    let bvh = SceneBvh::build(&scene);
    let out = run(&scene, &bvh, &job("greedy", JobTarget::Rt(0.0))).unwrap();
    assert_eq!(
        out.layout.probes.len(),
        out.layout.provenance.free_candidates
    );
    // Fewer than four probes interpolate nothing in 3D: refused before the bake, saying so.
    for (method, budget) in [("random", 1), ("random", 2), ("random", 3), ("uniform", 1)] {
        let e = run(&scene, &bvh, &job(method, JobTarget::Budget(budget))).err();
        let e = e.unwrap_or_else(|| panic!("{method} {budget}: placed"));
        assert!(e.contains("at least 4 probes"), "{method} {budget}: {e}");
    }
    // So is an R_t that keeps fewer than four of the free candidates.
    let free = out.layout.provenance.free_candidates as f64;
    let e = run(
        &scene,
        &bvh,
        &job("random", JobTarget::Rt(1.0 - 2.0 / free)),
    )
    .err()
    .expect("an R_t that keeps 2 is refused");
    assert!(e.contains("keeps 2 of the"), "{e}");
    for (method, budget) in [("random", 4), ("greedy", 4)] {
        let out = run(&scene, &bvh, &job(method, JobTarget::Budget(budget))).unwrap();
        assert_eq!(out.layout.probes.len(), 4, "{method} {budget}");
        let r = out.report.unwrap();
        assert!(r.layout.relative_rmse.is_finite());
    }
    // Bad targets are errors, not panics.
    for t in [
        JobTarget::Rt(1.0),
        JobTarget::Rt(-0.2),
        JobTarget::Budget(0),
        JobTarget::Budget(1_000_000),
    ] {
        assert!(run(&scene, &bvh, &job("random", t)).is_err(), "{t:?}");
    }
    assert!(run(&scene, &bvh, &job("uniform", JobTarget::MaxError(5.0))).is_err());
    assert!(run(&scene, &bvh, &job("nope", JobTarget::Rt(0.5))).is_err());
}

#[test]
fn max_error_stops_greedy_on_the_cost() {
    let dir = tempfile::tempdir().unwrap();
    let scene = shadow_scene(dir.path());
    let bvh = SceneBvh::build(&scene);
    let (loose, _, _) = rmse(&scene, &bvh, &job("greedy", JobTarget::MaxError(30.0)));
    let (tight, _, _) = rmse(&scene, &bvh, &job("greedy", JobTarget::MaxError(3.0)));
    assert!(
        tight > loose,
        "a tighter error keeps more probes: {tight} vs {loose}"
    );
}

#[test]
fn layout_round_trips_and_its_tetrahedra_are_consistent() {
    let dir = tempfile::tempdir().unwrap();
    let scene = shadow_scene(dir.path());
    let bvh = SceneBvh::build(&scene);
    let (_, _, layout) = rmse(&scene, &bvh, &job("geometric", JobTarget::Rt(0.6)));
    let bytes = layout.to_json();
    let back = Layout::from_json(&bytes).unwrap();
    assert!(back == layout, "the layout round-trips exactly");
    assert_eq!(layout.kind, lpnn_core::layout::LayoutKind::Volume);
    let p = layout.positions();
    for (i, t) in layout.tetrahedra.iter().enumerate() {
        let v = t.vertices.map(|k| p[k as usize]);
        assert!(
            (v[1] - v[0]).dot((v[2] - v[0]).cross(v[3] - v[0])) > 0.0,
            "tetrahedron {i} is positive"
        );
        for (k, n) in t.neighbors.iter().enumerate() {
            if *n < 0 {
                continue;
            }
            let other = &layout.tetrahedra[*n as usize];
            assert!(other.neighbors.contains(&(i as i64)), "symmetric");
            let mut a: Vec<u32> = (0..4).filter(|j| *j != k).map(|j| t.vertices[j]).collect();
            a.sort();
            assert!(
                a.iter().all(|x| other.vertices.contains(x)),
                "neighbour {k} shares the face opposite vertex {k}"
            );
        }
    }
    // Every hull triangle faces away from every probe.
    for f in &layout.hull {
        let v = f.map(|k| p[k as usize]);
        let n = (v[1] - v[0]).cross(v[2] - v[0]);
        assert!(p.iter().all(|q| n.dot(*q - v[0]) <= 1e-9));
    }
    // Provenance is filled in.
    assert_eq!(layout.provenance.method, "geometric");
    // The report reads back typed, with the figures the bake printed.
    let report = layout.provenance.metrics.expect("evaluated");
    assert!(report.layout.eps > 0 && report.layout.display_percent > 0.0);
    assert!(report.noise_floor.display_percent.is_finite());
    // Its keys are written in alphabetical order, as every version of the file has had them.
    let text = String::from_utf8(bytes.clone()).unwrap();
    let keys = ["\"below_noise_floor\"", "\"layout\"", "\"noise_floor\""];
    let at: Vec<usize> = keys.iter().map(|k| text.find(k).unwrap()).collect();
    assert!(at.windows(2).all(|w| w[0] < w[1]), "{at:?}");
    let display = text.find("\"display_percent\"").unwrap();
    assert!(display < text[display..].find("\"eps\"").unwrap() + display);
    // A broken file is an error naming the part.
    let mut v: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
    v["probes"][2]["sh"] = json!([1.0]);
    let e = Layout::from_json(&serde_json::to_vec(&v).unwrap()).unwrap_err();
    assert!(e.to_string().contains("probes[2]"), "{e}");
}

#[test]
fn gltf_output_still_loads_with_the_same_meshes() {
    let dir = tempfile::tempdir().unwrap();
    let src = shared_scene("cornell_box.glb");
    let scene = import::load(&src).unwrap();
    let bvh = SceneBvh::build(&scene);
    let mut j = job("uniform", JobTarget::Rt(0.9));
    j.job.chain.density = Density::Resolution(6);
    j.job.evaluate = false;
    let out = run(&scene, &bvh, &j).unwrap();
    assert!(out.report.is_none());
    use lpnn_bake::io::{GltfFormat, gltf_with_layout};
    let opts = import::ImportOptions::default();
    let json = &out.layout;
    // JSON glTF, self-contained: loads from another folder with the same meshes.
    let text = gltf_with_layout(&src, json, GltfFormat::Json, opts).unwrap();
    assert!(text.starts_with(b"{"), "a .gltf is JSON");
    let p = dir.path().join("with_layout.gltf");
    std::fs::write(&p, &text).unwrap();
    assert_eq!(import::load(&p).unwrap().positions, scene.positions);
    let layout_in = |p: &std::path::Path| lpnn_bake::io::read_layout(p).unwrap();
    assert!(layout_in(&p) == out.layout, "the .gltf's layout reads back");
    // And from it, binary again: its data URIs and the layout's arrays go into one binary chunk.
    let p2 = dir.path().join("again.glb");
    std::fs::write(
        &p2,
        gltf_with_layout(&p, json, GltfFormat::Glb, opts).unwrap(),
    )
    .unwrap();
    assert_eq!(import::load(&p2).unwrap().positions, scene.positions);
    assert!(
        layout_in(&p2) == out.layout,
        "the re-written .glb's layout reads back"
    );
    // A .gltf with an external buffer, written elsewhere, embeds the buffer.
    let mixed = common::shared_scene("MixedLightingExample/MixedLightingExample.gltf");
    let m = gltf_with_layout(&mixed, json, GltfFormat::Glb, opts).unwrap();
    let p3 = dir.path().join("mixed.glb");
    std::fs::write(&p3, &m).unwrap();
    let (a, b) = (import::load(&p3).unwrap(), import::load(&mixed).unwrap());
    assert_eq!(a.positions, b.positions);
    assert_eq!(a.textures, b.textures);
    assert!(layout_in(&p3) == out.layout);
    let bytes = gltf_with_layout(&src, json, GltfFormat::Glb, opts).unwrap();
    let p = dir.path().join("with_layout.glb");
    std::fs::write(&p, &bytes).unwrap();
    let again = import::load(&p).unwrap();
    assert_eq!(again.positions, scene.positions, "same meshes");
    let g = gltf::Gltf::from_slice(&bytes).unwrap();
    let extras = g
        .document
        .scenes()
        .next()
        .unwrap()
        .extras()
        .as_ref()
        .unwrap()
        .get()
        .to_string();
    let v: serde_json::Value = serde_json::from_str(&extras).unwrap();
    assert!(
        v["lpnn"]["arrays"]["sh"].is_u64(),
        "the arrays are accessors: {v}"
    );
    assert!(
        Layout::from_glb(&bytes).unwrap() == out.layout,
        "the layout is in extras.lpnn and the binary chunk"
    );
    // What an engine's glTF loader reads: the accessors, through the gltf crate.
    let sh = v["lpnn"]["arrays"]["sh"].as_u64().unwrap() as usize;
    let a = g.document.accessors().nth(sh).unwrap();
    assert_eq!(a.count(), 27 * out.layout.probes.len());
    let view = a.view().unwrap();
    let blob = g.blob.as_ref().unwrap();
    let floats: Vec<f32> = blob[view.offset()..view.offset() + view.length()]
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
        .collect();
    assert_eq!(floats[..27], out.layout.probes[0].sh[..]);
}

#[test]
fn layouts_validate_against_the_schema() {
    let schema: serde_json::Value =
        serde_json::from_str(include_str!("../../docs/layout.schema.json")).unwrap();
    let validator = jsonschema::validator_for(&schema).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let scene = shadow_scene(dir.path());
    let bvh = SceneBvh::build(&scene);
    for (method, target) in [
        ("greedy", JobTarget::Rt(0.7)),
        ("random", JobTarget::Budget(4)),
        ("uniform", JobTarget::Rt(0.5)),
        ("lpnn", JobTarget::Rt(0.5)),
        ("lpnn", JobTarget::MaxError(20.0)),
    ] {
        let mut j = job(method, target);
        j.job.evaluate = method != "uniform";
        let out = run(&scene, &bvh, &j).unwrap();
        let v: serde_json::Value = serde_json::from_slice(&out.layout.to_json()).unwrap();
        let errors: Vec<String> = validator
            .iter_errors(&v)
            .map(|e| format!("{} at {}", e, e.instance_path))
            .collect();
        assert!(errors.is_empty(), "{method}: {errors:?}");
        // The glTF form: extras.lpnn of a .glb layout, its arrays as accessors.
        let glb = out.layout.to_glb();
        let (head, _) = lpnn_core::layout::glb::split(&glb).unwrap();
        let doc: serde_json::Value = serde_json::from_slice(head).unwrap();
        let extras = lpnn_core::layout::glb::extras_of(&doc).unwrap();
        let errors: Vec<String> = validator
            .iter_errors(extras)
            .map(|e| format!("{} at {}", e, e.instance_path))
            .collect();
        assert!(errors.is_empty(), "{method} (glTF): {errors:?}");
        let mut both = extras.clone();
        both["probes"] = v["probes"].clone();
        assert!(!validator.is_valid(&both), "arrays and probes both");
        // The schema is not a formality: a broken layout fails it.
        let mut bad = v.clone();
        bad["tetrahedra"] = json!([{"vertices": [0, 1, 2], "neighbors": [-1, -1, -1, -1]}]);
        bad["probes"][0]["sh"] = json!([0.0]);
        assert!(!validator.is_valid(&bad));
    }
    // A layout of a reach region records it, and validates.
    let mut j = job("uniform", JobTarget::Rt(0.5));
    j.job.chain.reach = lpnn_core::reach::Reach::Walkable(lpnn_core::reach::Band {
        low: 0.1,
        high: 1.0,
    });
    let out = run(&scene, &bvh, &j).unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out.layout.to_json()).unwrap();
    assert_eq!(v["provenance"]["reach"]["mode"], "walkable");
    let errors: Vec<String> = validator.iter_errors(&v).map(|e| e.to_string()).collect();
    assert!(errors.is_empty(), "walkable: {errors:?}");
    let mut bad = v.clone();
    bad["provenance"]["reach"]["mode"] = json!("anywhere");
    assert!(!validator.is_valid(&bad));
}

#[test]
fn greedy_beats_random_and_uniform_on_a_shared_scene() {
    let scene = import::load(&shared_scene("cornell_box.glb")).unwrap();
    let bvh = SceneBvh::build(&scene);
    let mut j = job("uniform", JobTarget::Budget(53));
    j.job.chain.density = Density::Resolution(8);
    j.job.chain.radiance.samples = 64;
    j.job.eval.eps = 256;
    j.job.eval.ref_samples = 256;
    let needs = lpnn_core::placement::Needs {
        eval_points: true,
        ..Default::default()
    };
    let tracer = Tracer::new(&scene, &bvh, &Sky::None);
    let p =
        lpnn_bake::job::prepare(&tracer, &CpuBackend, &j.job, needs, &Progress::quiet()).unwrap();
    let err = |m: &str, budget: usize| {
        let method = MethodSpec::parse(m, None, SelectRule::Spread)
            .unwrap()
            .build(1)
            .unwrap();
        let out = lpnn_bake::job::place(
            &tracer,
            &p,
            method.as_ref(),
            JobTarget::Budget(budget),
            lpnn_core::eval::CostMode::Display,
            1,
        )
        .unwrap();
        (
            out.layout.probes.len(),
            out.report.unwrap().layout.relative_rmse,
        )
    };
    let (n_u, e_u) = err("uniform", 53);
    let (_, e_r) = err("random", n_u);
    let (_, e_g) = err("greedy", n_u);
    assert!(
        e_g < e_u && e_g < e_r,
        "greedy {e_g}, uniform {e_u}, random {e_r} at {n_u} probes"
    );
    let (_, e_g_small) = err("greedy", 12);
    assert!(e_g_small > e_g, "{e_g_small} > {e_g}");
}

#[test]
fn same_seed_same_layout_whatever_the_threads() {
    let dir = tempfile::tempdir().unwrap();
    let scene = shadow_scene(dir.path());
    for method in ["greedy", "lpnn"] {
        let layout_on = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let bvh = SceneBvh::build(&scene);
                let spec = MethodSpec::parse(method, None, SelectRule::Spread).unwrap();
                let m = spec.build(threads).unwrap();
                let j = job(method, JobTarget::Rt(0.7));
                let out = bake_layout(
                    &Tracer::new(&scene, &bvh, &Sky::None),
                    &CpuBackend,
                    &j.job,
                    m.as_ref(),
                    &Progress::quiet(),
                )
                .unwrap();
                let mut l = out.layout;
                l.provenance.timings = Default::default();
                if let Some(d) = l.provenance.method_details.as_mut() {
                    d["inference_s"] = json!(0.0);
                }
                l
            })
        };
        assert!(
            layout_on(1) == layout_on(2),
            "{method}: probes, SH, tetrahedra and metrics are bit-identical"
        );
    }
}

#[test]
fn corrupted_tetrahedra_are_refused_with_their_index() {
    let dir = tempfile::tempdir().unwrap();
    let scene = shadow_scene(dir.path());
    let bvh = SceneBvh::build(&scene);
    let (_, _, layout) = rmse(&scene, &bvh, &job("random", JobTarget::Rt(0.6)));
    layout
        .check_tetrahedra()
        .expect("a baked layout is consistent");
    let mut flipped = layout.clone();
    flipped.tetrahedra[3].vertices.swap(0, 1);
    let mut missing = layout.clone();
    missing.tetrahedra.pop();
    let mut neighbour = layout.clone();
    neighbour.tetrahedra[2].neighbors[0] = -1;
    neighbour.tetrahedra[2].neighbors[1] = -1;
    let mut hull = layout.clone();
    hull.hull[0].swap(0, 1);
    let mut degenerate = layout.clone();
    let v = degenerate.tetrahedra[1].vertices;
    degenerate.tetrahedra[1].vertices = [v[0], v[1], v[2], v[2]];
    for (name, bad, want) in [
        ("flipped", flipped, "tetrahedra[3]"),
        ("missing", missing, "tetrahedra, but"),
        ("neighbour", neighbour, "tetrahedra[2]"),
        ("hull", hull, "hull[0]"),
        ("degenerate", degenerate, "tetrahedra[1]"),
    ] {
        let e = bad.check_tetrahedra().expect_err(name).to_string();
        assert!(e.contains(want), "{name}: {e}");
        // And through the reader eval uses.
        let p = dir.path().join(format!("{name}.json"));
        std::fs::write(&p, bad.to_json()).unwrap();
        let bounds = (DVec3::splat(-10.0), DVec3::splat(10.0));
        assert!(lpnn_bake::io::read_probes(&p, bounds).is_err(), "{name}");
    }
}

#[test]
fn stages_a_run_does_not_need_are_skipped_and_said() {
    let dir = tempfile::tempdir().unwrap();
    let scene = shadow_scene(dir.path());
    let bvh = SceneBvh::build(&scene);
    // Uniform without evaluation: no features, no EPs; the room has a point light only.
    let mut j = job("uniform", JobTarget::Rt(0.5));
    j.job.evaluate = false;
    let out = run(&scene, &bvh, &j).unwrap();
    let s = &out.layout.provenance.skipped;
    for stage in [
        "features",
        "evaluation points",
        "emitter sampling",
        "sky lookups",
        "texture decoding",
    ] {
        assert!(
            s.iter().any(|x| x.starts_with(stage)),
            "{stage} not in {s:?}"
        );
    }
    assert!(out.report.is_none());
    // lpnn needs the features: they are baked and not listed.
    let j = job("lpnn", JobTarget::Rt(0.5));
    let out = run(&scene, &bvh, &j).unwrap();
    let s = &out.layout.provenance.skipped;
    assert!(
        !s.iter()
            .any(|x| x.starts_with("features") || x.starts_with("evaluation")),
        "{s:?}"
    );
}

/// `lpnn eval`'s library call measures a layout exactly as its bake did, given the bake's
/// bounds and EP settings: the same EPs, the same tetrahedra, the same report.
#[test]
fn evaluating_a_layout_reproduces_its_bakes_report() {
    use lpnn_bake::job::{ProbeEvaluation, evaluate_probes, needs_of, place, prepare};
    use lpnn_core::placement::Uniform;
    let dir = tempfile::tempdir().unwrap();
    let scene = shadow_scene(dir.path());
    let bvh = SceneBvh::build(&scene);
    let tracer = Tracer::new(&scene, &bvh, &Sky::None);
    let j = job("uniform", JobTarget::Rt(0.7)).job;
    let p = prepare(
        &tracer,
        &CpuBackend,
        &j,
        needs_of(&[&Uniform], j.target),
        &Progress::quiet(),
    )
    .unwrap();
    let out = place(&tracer, &p, &Uniform, j.target, j.cost, j.seed).unwrap();
    let half = DVec3::splat(p.set.lattice.spacing as f64 * 0.5);
    let probes = lpnn_bake::io::ProbeFile {
        positions: out.layout.positions(),
        sh: out.layout.sh().unwrap(),
        samples: out.layout.provenance.samples,
        bounces: out.layout.provenance.bounces,
        bounds: (
            p.set.world_position(0) - half,
            p.set.world_position(p.set.classes.len() - 1) + half,
        ),
        scene: Some("shadow.glb".into()),
        scenarios: Vec::new(),
    };
    let settings = EvalSettings {
        seed: j.seed,
        bounces: p.chain.radiance.bounces,
        ..j.eval
    };
    let ProbeEvaluation { eps, report, .. } =
        evaluate_probes(&tracer, &CpuBackend, &probes, &settings, &Progress::quiet()).unwrap();
    assert_eq!(eps.positions, p.eval.as_ref().unwrap().positions);
    assert!(
        report == out.report.unwrap(),
        "the same report, bit for bit"
    );
    // The scene check: the right file says nothing, another file and far probes are named.
    let bounds = probes.bounds;
    assert!(
        probes
            .mismatches("x/shadow.glb".as_ref(), bounds)
            .is_empty()
    );
    let mut far = probes.clone();
    far.positions[0] += DVec3::splat(1e3);
    let why = far.mismatches("other.glb".as_ref(), bounds);
    assert_eq!(why.len(), 2, "{why:?}");
    assert!(why[0].contains("baked for shadow.glb") && why[1].starts_with("1 of its"));
}

/// The sample sweep's dense layouts get better with more directions, staying above the noise
/// floor of the EPs.
#[test]
fn the_sample_sweep_falls_with_more_samples() {
    use lpnn_bake::job::{Prepared, prepare, sample_sweep};
    let dir = tempfile::tempdir().unwrap();
    let scene = shadow_scene(dir.path());
    let bvh = SceneBvh::build(&scene);
    let tracer = Tracer::new(&scene, &bvh, &Sky::None);
    let j = job("uniform", JobTarget::Rt(0.0)).job;
    let p: Prepared = prepare(
        &tracer,
        &CpuBackend,
        &j,
        Default::default(),
        &Progress::quiet(),
    )
    .unwrap();
    let sweep = sample_sweep(&tracer, &CpuBackend, &p, &[4, 256], j.seed).unwrap();
    assert_eq!(
        sweep.iter().map(|s| s.samples).collect::<Vec<_>>(),
        [4, 256]
    );
    // At 4 directions noise dominates the per-point VVP21 cost; at 256 interpolation does.
    assert!(
        sweep[1].display_percent < sweep[0].display_percent
            && sweep[1].vvp21_percent < 0.5 * sweep[0].vvp21_percent,
        "{sweep:?}"
    );
    let floor = p.eval.as_ref().unwrap().noise_floor().display_percent;
    assert!(floor < sweep[1].display_percent, "{floor} {sweep:?}");
}

/// `--gltf-out` embeds an external buffer up to its byteLength, as the importer reads it, not
/// whatever else its file holds.
#[test]
fn gltf_output_embeds_buffers_up_to_their_byte_length() {
    use lpnn_bake::io::{GltfFormat, gltf_with_layout};
    let dir = tempfile::tempdir().unwrap();
    let from = shared_scene("MixedLightingExample");
    for e in std::fs::read_dir(&from).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), dir.path().join(e.file_name())).unwrap();
    }
    let src = dir.path().join("MixedLightingExample.gltf");
    let doc: serde_json::Value = serde_json::from_slice(&std::fs::read(&src).unwrap()).unwrap();
    let buffer = &doc["buffers"][0];
    let declared = buffer["byteLength"].as_u64().unwrap() as usize;
    let bin = dir.path().join(buffer["uri"].as_str().unwrap());
    // 1 MB of something else after the buffer's bytes.
    let mut bytes = std::fs::read(&bin).unwrap();
    bytes.extend(std::iter::repeat_n(0xA5u8, 1 << 20));
    // The copy keeps the mode of a read-only ../shared: a new file, not a write into it.
    std::fs::remove_file(&bin).unwrap();
    std::fs::write(&bin, &bytes).unwrap();
    let corners = [DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::Z];
    let t = lpnn_core::tetra::Tetrahedralization::new(&corners, 1).unwrap();
    let sh = [lpnn_core::sh::Sh9Rgb::default(); 4];
    let layout = Layout::new(&corners, &sh, &[0.0; 4], &t, Default::default());
    let out = gltf_with_layout(
        &src,
        &layout,
        GltfFormat::Json,
        import::ImportOptions::default(),
    )
    .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out).unwrap();
    let uri = v["buffers"][0]["uri"].as_str().unwrap();
    let b64 = uri.split_once(";base64,").unwrap().1;
    assert_eq!(
        b64.len(),
        declared.div_ceil(3) * 4,
        "byteLength bytes, base64"
    );
    let p = dir.path().join("out.gltf");
    std::fs::write(&p, &out).unwrap();
    assert_eq!(
        import::load(&p).unwrap().positions,
        import::load(&src).unwrap().positions
    );
}

#[test]
fn the_max_error_outcome_says_where_the_bound_was_met() {
    use lpnn_bake::job::MaxErrorOutcome;
    use lpnn_core::eval::CostMode;
    let o = |measured, driving| MaxErrorOutcome {
        target: 5.0,
        cost: CostMode::Display,
        measured,
        driving,
    };
    assert!(o(4.0, Some(3.0)).met());
    assert_eq!(
        o(4.0, Some(3.0)).to_string(),
        "met (display 4.00% at the evaluation points)"
    );
    let fit = o(6.0, Some(4.5)).to_string();
    assert!(fit.starts_with("not met at the evaluation points (display 6.00%); it was met at the points that drive the placement (4.50%)"), "{fit}");
    let above = o(6.0, Some(5.5)).to_string();
    assert!(
        above.contains("not at the driving points either (5.50%)"),
        "{above}"
    );
    assert_eq!(
        o(6.0, None).to_string(),
        "not met at the evaluation points (display 6.00%)"
    );
    // From a real bake: the job's outcome agrees with its report.
    let dir = tempfile::tempdir().unwrap();
    let scene = shadow_scene(dir.path());
    let bvh = SceneBvh::build(&scene);
    let out = run(&scene, &bvh, &job("greedy", JobTarget::MaxError(20.0))).unwrap();
    let outcome = out.max_error(20.0, CostMode::Display).unwrap();
    let r = out.report.as_ref().unwrap();
    assert_eq!(outcome.measured, r.layout.display_percent);
    assert!(outcome.driving.is_some_and(|d| d <= 20.0), "{outcome:?}");
    // And the report's line leads with the headline.
    let line = r.to_string();
    assert!(
        line.starts_with(&format!("{} EPs: display ", r.layout.eps)),
        "{line}"
    );
    assert!(line.contains("relative RMSE"), "{line}");
}

#[test]
fn references_follow_the_probes_samples_as_lpnn_bake_sets_them() {
    let j = BakeJob::default();
    assert_eq!(j.eval.ref_samples, 4 * j.chain.radiance.samples);
    let j = BakeJob::default().with_probe_samples(64);
    assert_eq!((j.chain.radiance.samples, j.eval.ref_samples), (64, 256));
    // Within the limit, never wrapped.
    let j = BakeJob::default().with_probe_samples(lpnn_core::sphere::MAX_SAMPLES);
    assert_eq!(j.eval.ref_samples, lpnn_core::sphere::MAX_SAMPLES);
    assert_eq!(
        EvalSettings::for_probes(u32::MAX).ref_samples,
        lpnn_core::sphere::MAX_SAMPLES
    );
}

/// The final bake (`BakeJob::final_samples`): the same probes, their SH baked again from
/// random streams of their own with more directions. Where the candidates' noise dominates
/// (16 directions each) the layout's error falls; the file records the bake; the bits are the
/// same whatever the threads, and are a bake of those points from those streams.
#[test]
fn the_final_bake_keeps_the_probes_and_takes_their_noise_down() {
    use lpnn_bake::job::final_bake::FinalBake;
    let dir = tempfile::tempdir().unwrap();
    let scene = shadow_scene(dir.path());
    let bvh = SceneBvh::build(&scene);
    let mut j = job("uniform", JobTarget::Rt(0.7));
    j.job.chain.radiance.samples = 16;
    j.job.eval.ref_samples = 4096;
    let plain = run(&scene, &bvh, &j).unwrap();
    j.job.final_samples = Some(1024);
    let on = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| run(&scene, &bvh, &j).unwrap())
    };
    let fin = on(2);
    let (a, b) = (&plain.layout, &fin.layout);
    assert_eq!(a.probes.len(), b.probes.len());
    assert!(a.tetrahedra == b.tetrahedra);
    for (p, q) in a.probes.iter().zip(&b.probes) {
        assert_eq!(p.position, q.position);
        assert_ne!(p.sh, q.sh, "probe at {:?} baked again", p.position);
    }
    let prov = &b.provenance;
    assert_eq!((prov.samples, prov.final_samples), (16, Some(1024)));
    assert_eq!(prov.probe_samples(), 1024);
    assert!(prov.timings.final_bake_s > 0.0);
    assert_eq!(a.provenance.final_samples, None);
    let (e0, e1) = (
        plain.report.unwrap().layout.display_percent,
        fin.report.unwrap().layout.display_percent,
    );
    assert!(e1 < e0, "display error {e1}% after, {e0}% before");
    assert_eq!(
        prov.metrics, fin.report,
        "the file's report is the final one"
    );
    // The same bits on one thread.
    let strip = |mut l: Layout| {
        l.provenance.timings = Default::default();
        l
    };
    assert!(strip(on(1).layout) == strip(fin.layout.clone()));
    // A bake of the probes' points from the final streams, by hand.
    let tracer = Tracer::new(&scene, &bvh, &Sky::None);
    let fb = FinalBake {
        tracers: &[&tracer],
        backend: &CpuBackend,
        samples: 1024,
    };
    let positions = b.positions();
    let index: Vec<u64> = fin.lattice_index.iter().map(|g| *g as u64).collect();
    let chain = j.job.chain.with_seed(j.job.seed);
    let sh = fb
        .bake(&positions, &index, &chain, &Progress::quiet())
        .unwrap();
    assert_eq!(sh[0], b.sh().unwrap());
    // Against a bake of 16,384 directions from other streams, the final SH are much closer
    // than the candidates' (the noise's variance falls as 1 / directions: 64x here).
    let far: Vec<u64> = index.iter().map(|g| g + (1 << 30)).collect();
    let converged = FinalBake {
        samples: 16_384,
        ..fb
    }
    .bake(&positions, &far, &chain, &Progress::quiet())
    .unwrap()
    .remove(0);
    let sq = |sh: &[lpnn_core::sh::Sh9Rgb]| -> f64 {
        sh.iter()
            .zip(&converged)
            .flat_map(|(a, c)| a.to_flat().into_iter().zip(c.to_flat()))
            .map(|(a, c)| ((a - c) as f64).powi(2))
            .sum()
    };
    let (before, after) = (sq(&a.sh().unwrap()), sq(&sh[0]));
    assert!(
        after < 0.1 * before,
        "squared SH error {after} after, {before} before"
    );
    // Directions no bake takes are refused by name.
    let fb = FinalBake { samples: 0, ..fb };
    let e = fb
        .bake(&positions, &index, &chain, &Progress::quiet())
        .unwrap_err();
    assert!(e.to_string().contains("final bake"), "{e}");
    // The layout written and read again keeps the final bake's record, and validates.
    let back = Layout::read(&b.to_json()).unwrap();
    assert_eq!(back.provenance.final_samples, Some(1024));
    let schema: serde_json::Value =
        serde_json::from_str(include_str!("../../docs/layout.schema.json")).unwrap();
    let v: serde_json::Value = serde_json::from_slice(&b.to_json()).unwrap();
    assert!(jsonschema::validator_for(&schema).unwrap().is_valid(&v));
}

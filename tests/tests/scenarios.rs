//! Lighting scenarios end to end: one set of probes placed for several lightings of one
//! geometry, each lighting's SH stored for the same probes.

mod common;

use common::write;
use glam::DVec3;
use lpnn_bake::job::level::{SceneSource, SkySource};
use lpnn_bake::{Bake, BakeRun};
use lpnn_core::layout::Layout;
use lpnn_core::placement::PlacementMethod;
use lpnn_core::placement::greedy::Greedy;
use lpnn_tests::scenarios::{DayNight, day_night};
use serde_json::json;
use std::path::Path;

fn lpnn() -> Box<dyn PlacementMethod> {
    Box::new(lpnn_score::Lpnn::builtin(lpnn_core::select::SelectRule::Spread, 2).unwrap())
}

/// A method, made afresh for each bake.
type MakeMethod = fn() -> Box<dyn PlacementMethod>;

fn methods() -> Vec<(&'static str, MakeMethod)> {
    vec![("greedy", || Box::new(Greedy)), ("lpnn+polish", lpnn)]
}

/// A small bake of `scene` under `sky`, with the scenarios file `scenarios` if any.
fn bake(
    scene: &Path,
    sky: [f32; 3],
    scenarios: Option<&Path>,
    method: Box<dyn PlacementMethod>,
) -> Result<BakeRun, lpnn_bake::RunError> {
    small(scene, sky, scenarios).method(method).run()
}

/// [`bake`]'s settings, to run with a method and more.
fn small(scene: &Path, sky: [f32; 3], scenarios: Option<&Path>) -> Bake<'static> {
    let source = SceneSource {
        sky: match sky == [0.0; 3] {
            true => SkySource::None,
            false => SkySource::Constant(sky.map(f64::from)),
        },
        scenarios: scenarios.map(Path::to_path_buf),
        ..SceneSource::new(scene)
    };
    Bake::new(scene)
        .source(source)
        .resolution(10)
        .samples(32)
        .eval_points(64)
        .rt(0.75)
        .threads(2)
}

fn write_json(dir: &Path, name: &str, v: &serde_json::Value) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, serde_json::to_vec_pretty(v).unwrap()).unwrap();
    p
}

/// A day/night level in `dir` and a scenarios file of two scenarios that are the scene as it
/// is: the level, its scene file and that file.
fn two_equal_scenarios(dir: &Path) -> (DayNight, std::path::PathBuf, std::path::PathBuf) {
    let dn = day_night(3);
    let scene = write(dir, "level.glb", &dn.level.gltf);
    let same = write_json(
        dir,
        "same.json",
        &json!({"scenarios": [{"name": "a"}, {"name": "b"}]}),
    );
    (dn, scene, same)
}

fn positions(l: &Layout) -> Vec<[f64; 3]> {
    l.probes.iter().map(|p| p.position).collect()
}

#[test]
fn two_equal_scenarios_place_exactly_as_one() {
    let dir = tempfile::tempdir().unwrap();
    let (dn, scene, same) = two_equal_scenarios(dir.path());
    for (name, method) in methods() {
        let one = bake(&scene, dn.level.sky, None, method()).unwrap();
        let two = bake(&scene, dn.level.sky, Some(&same), method()).unwrap();
        let (l1, l2) = (&one.output.layout, &two.output.layout);
        assert_eq!(positions(l1), positions(l2), "{name}: positions");
        assert_eq!(l1.probes, l2.probes, "{name}: probes, SH and scores");
        assert_eq!(l1.tetrahedra, l2.tetrahedra, "{name}");
        assert_eq!(l1.version, 1);
        assert_eq!(l2.version, 2);
        assert_eq!(l2.scenarios.len(), 2);
        assert_eq!(l2.scenarios[0].sh, l2.scenarios[1].sh, "{name}");
        assert_eq!(
            one.output.report.unwrap().layout,
            two.output.report.unwrap().layout,
            "{name}: the same error"
        );
    }
}

/// Both properties on more levels, on the lattice and with candidates beside floors, for
/// greedy and lpnn: two equal scenarios place exactly as one, and the scenarios' order moves
/// no probe. The polish depends on its pool's order, so lpnn joins the scenarios' pools by
/// rank (`lpnn_score`'s `joined_pools`). Joined in index order, as before, equal scenarios
/// placed differently from one here (first at seed 28 with the floors' candidates, which were
/// refused under scenarios for it).
#[test]
fn equal_scenarios_and_their_order_place_alike_on_more_levels() {
    let dir = tempfile::tempdir().unwrap();
    for seed in [3, 28, 42] {
        let dn = day_night(seed);
        let scene = write(dir.path(), "level.glb", &dn.level.gltf);
        let same = write_json(
            dir.path(),
            "same.json",
            &json!({"scenarios": [{"name": "a"}, {"name": "b"}]}),
        );
        let fwd = write_json(dir.path(), "fwd.json", &dn.scenarios);
        let mut rev = dn.scenarios.clone();
        rev["scenarios"].as_array_mut().unwrap().reverse();
        let rev = write_json(dir.path(), "rev.json", &rev);
        for surface in [false, true] {
            for (name, method) in methods() {
                let run = |file: Option<&Path>| {
                    let b = small(&scene, dn.level.sky, file).method(method());
                    let b = match surface {
                        true => b.surface_candidates(lpnn_core::candidates::SurfaceFaces::Floors),
                        false => b,
                    };
                    b.run().unwrap().output.layout
                };
                let at = format!("{name}, seed {seed}, surface {surface}");
                let (one, two) = (run(None), run(Some(&same)));
                assert_eq!(
                    positions(&one),
                    positions(&two),
                    "{at}: equal scenarios as one"
                );
                assert!(one.probes == two.probes, "{at}: the same SH and scores");
                assert_eq!(
                    one.provenance.surface.is_some_and(|s| s.candidates > 0),
                    surface,
                    "{at}"
                );
                let (a, b) = (run(Some(&fwd)), run(Some(&rev)));
                assert_eq!(positions(&a), positions(&b), "{at}: the scenarios' order");
            }
        }
    }
}

/// The final bake bakes every scenario again at the same probes: each scenario's SH and report
/// are the final bake's, and two equal scenarios stay equal.
#[test]
fn the_final_bake_bakes_every_scenario_again() {
    let dir = tempfile::tempdir().unwrap();
    let (dn, scene, same) = two_equal_scenarios(dir.path());
    let fwd = write_json(dir.path(), "fwd.json", &dn.scenarios);
    let run = |file: &Path, fin: Option<u32>| {
        let b = small(&scene, dn.level.sky, Some(file)).method(Box::new(Greedy));
        match fin {
            Some(n) => b.final_samples(n),
            None => b,
        }
        .run()
        .unwrap()
        .output
    };
    let (plain, fin) = (run(&fwd, None), run(&fwd, Some(256)));
    let (a, b) = (&plain.layout, &fin.layout);
    assert_eq!(positions(a), positions(b));
    assert_eq!(b.provenance.final_samples, Some(256));
    for (k, s) in ["day", "night"].iter().enumerate() {
        assert_ne!(a.scenario_sh(s).unwrap(), b.scenario_sh(s).unwrap(), "{s}");
        assert_eq!(b.scenarios[k].metrics, Some(fin.scenario_reports[k]), "{s}");
        assert_eq!(
            b.scenarios[k].positions_sha256,
            a.scenarios[k].positions_sha256
        );
    }
    assert_eq!(b.scenario_sh("day").unwrap(), b.sh().unwrap());
    assert_eq!(fin.report, b.provenance.metrics);
    let two = run(&same, Some(256)).layout;
    assert_eq!(two.scenarios[0].sh, two.scenarios[1].sh);
}

#[test]
fn a_scenario_with_its_lights_off_is_the_scene_without_them() {
    let dir = tempfile::tempdir().unwrap();
    let dn = day_night(3);
    let scene = write(dir.path(), "level.glb", &dn.level.gltf);
    // The same level with the sun's node carrying no light, and no sky.
    let mut dark = dn.level.gltf.clone();
    for n in dark.json["nodes"].as_array_mut().unwrap() {
        if n["name"] == "sun" {
            n.as_object_mut().unwrap().remove("extensions");
        }
    }
    let no_sun = write(dir.path(), "no_sun.glb", &dark);
    let night = write_json(
        dir.path(),
        "night.json",
        &json!({"scenarios": [{"name": "night", "exclude": ["sun"], "sky": [0, 0, 0]}]}),
    );
    let a = bake(&scene, dn.level.sky, Some(&night), Box::new(Greedy)).unwrap();
    let b = bake(&no_sun, [0.0; 3], None, Box::new(Greedy)).unwrap();
    assert_eq!(a.output.layout.probes, b.output.layout.probes);
    assert_eq!(
        a.output.report.unwrap().layout,
        b.output.report.unwrap().layout
    );
    // One scenario is a layout of one lighting.
    assert!(a.output.layout.scenarios.is_empty());
}

#[test]
fn scenario_order_moves_no_probe_and_blends_give_each_scenario() {
    let dir = tempfile::tempdir().unwrap();
    let dn = day_night(3);
    let scene = write(dir.path(), "level.glb", &dn.level.gltf);
    let fwd = write_json(dir.path(), "fwd.json", &dn.scenarios);
    let mut rev = dn.scenarios.clone();
    rev["scenarios"].as_array_mut().unwrap().reverse();
    let rev = write_json(dir.path(), "rev.json", &rev);
    for (name, method) in methods() {
        let a = bake(&scene, dn.level.sky, Some(&fwd), method()).unwrap();
        let b = bake(&scene, dn.level.sky, Some(&rev), method()).unwrap();
        let (la, lb) = (&a.output.layout, &b.output.layout);
        assert_eq!(positions(la), positions(lb), "{name}: positions");
        assert_eq!(la.scenarios[0].name, "day");
        assert_eq!(lb.scenarios[0].name, "night");
        for s in ["day", "night"] {
            assert_eq!(
                la.scenario_sh(s).unwrap(),
                lb.scenario_sh(s).unwrap(),
                "{name}: {s}"
            );
        }
        // The day and the night differ, and both are lit.
        let (day, night) = (
            la.scenario_sh("day").unwrap(),
            la.scenario_sh("night").unwrap(),
        );
        assert_ne!(day, night);
        assert_eq!(a.output.scenario_reports.len(), 2);
        assert_eq!(
            la.scenarios[0].positions_sha256,
            la.scenarios[1].positions_sha256
        );

        // Blending at weights 0 and 1 is each scenario's own interpolation.
        let p = la.positions();
        let t = lpnn_core::tetra::Tetrahedralization::new(&p, la.provenance.seed).unwrap();
        let (lo, hi) = p
            .iter()
            .fold((p[0], p[0]), |(lo, hi), q| (lo.min(*q), hi.max(*q)));
        let at: Vec<DVec3> = (0..50)
            .map(|i| {
                let f = |k: u64| ((i * 2654435761 + k * 40503) % 1000) as f64 / 1000.0;
                lo + (hi - lo) * DVec3::new(f(1), f(2), f(3))
            })
            .collect();
        for (w, own) in [(1.0, &day), (0.0, &night)] {
            let blend = la.blend(&[("day", w), ("night", 1.0 - w)]).unwrap();
            assert_eq!(
                t.interpolate(&blend, &at),
                t.interpolate(own, &at),
                "{name} w {w}"
            );
        }
        // Halfway lies between the two.
        let half = la.blend(&[("day", 0.5), ("night", 0.5)]).unwrap();
        let c = |s: &[lpnn_core::sh::Sh9Rgb]| s[0].coeffs[0][0];
        let (x, y, z) = (c(&day), c(&night), c(&half));
        assert!((z - 0.5 * (x + y)).abs() <= 1e-6 * (x.abs() + y.abs()).max(1e-20));
        assert!(
            la.blend(&[("dusk", 1.0)]).is_err(),
            "an unknown scenario is named"
        );
    }
}

#[test]
fn scenario_layouts_round_trip_and_refuse_a_stale_scenario() {
    let dir = tempfile::tempdir().unwrap();
    let dn = day_night(3);
    let (scene, file) = dn.write(dir.path());
    let run = bake(&scene, dn.level.sky, Some(&file), Box::new(Greedy)).unwrap();
    let layout = run.output.layout;
    assert_eq!(Layout::read(&layout.to_json()).unwrap(), layout);
    assert_eq!(Layout::read(&layout.to_glb()).unwrap(), layout);
    layout.check_tetrahedra().unwrap();
    assert_eq!(
        layout.provenance.scenario_cost,
        Some(lpnn_core::placement::ScenarioCost::Mean)
    );
    // Settings are recorded as the file gave them.
    assert_eq!(layout.scenarios[0].settings["lights"], json!(["sun"]));

    // A scenario of other probes: its hash names the mismatch.
    let mut moved = layout.clone();
    moved.probes[0].position[0] += 0.25;
    let e = Layout::read(&moved.to_json()).unwrap_err().to_string();
    assert!(
        e.contains("scenarios[0] \"day\"") && e.contains("cannot be blended"),
        "{e}"
    );
    // Scenarios in a file that says version 1; a version past 2; SH of the wrong length.
    let mut v1 = layout.clone();
    v1.version = 1;
    let e = Layout::read(&v1.to_json()).unwrap_err().to_string();
    assert!(e.contains("version 2 field"), "{e}");
    let mut v3 = layout.clone();
    v3.version = 3;
    assert!(Layout::read(&v3.to_json()).is_err());
    let mut cut = layout.clone();
    cut.scenarios[1].sh.pop();
    let e = Layout::read(&cut.to_json()).unwrap_err().to_string();
    assert!(
        e.contains("scenarios[1] \"night\"") && e.contains("expected 27 x"),
        "{e}"
    );
    let mut twice = layout.clone();
    twice.scenarios[1].name = "day".into();
    assert!(Layout::read(&twice.to_json()).is_err());

    // The schema knows them.
    let schema: serde_json::Value =
        serde_json::from_str(include_str!("../../docs/layout.schema.json")).unwrap();
    let validator = jsonschema::validator_for(&schema).unwrap();
    let doc: serde_json::Value = serde_json::from_slice(&layout.to_json()).unwrap();
    let errors: Vec<String> = validator.iter_errors(&doc).map(|e| e.to_string()).collect();
    assert!(errors.is_empty(), "{errors:?}");
    let mut bad = doc.clone();
    bad["scenarios"][0]["positions_sha256"] = json!(12);
    assert!(!validator.is_valid(&bad), "the schema checks the scenarios");
}

#[test]
fn bad_scenarios_are_refused_before_any_work_naming_the_file_and_the_part() {
    let dir = tempfile::tempdir().unwrap();
    let dn = day_night(3);
    let scene = write(dir.path(), "level.glb", &dn.level.gltf);
    let refused = |name: &str, body: &str, wanted: &[&str]| {
        let p = dir.path().join(name);
        std::fs::write(&p, body).unwrap();
        let e = match bake(&scene, dn.level.sky, Some(&p), Box::new(Greedy)) {
            Ok(_) => panic!("{name}: baked"),
            Err(e) => lpnn_core::error::chain(&e),
        };
        assert!(e.contains(name), "{name}: {e}");
        for w in wanted {
            assert!(e.contains(w), "{name}: {w:?} not in {e}");
        }
    };
    refused(
        "nomatch.json",
        r#"{"scenarios": [{"name": "x", "lights": ["street_*"]}]}"#,
        &[
            "scenarios[0] \"x\"",
            "\"street_*\" matches no light",
            "sun",
            "lamp_0",
        ],
    );
    refused(
        "nomaterial.json",
        r#"{"scenarios": [{"name": "x", "emissive": {"neon": 0}}]}"#,
        &["\"neon\" matches no material"],
    );
    refused(
        "twice.json",
        r#"{"scenarios": [{"name": "a"}, {"name": "a"}]}"#,
        &["scenarios[1] \"a\"", "unique"],
    );
    refused(
        "dark.json",
        r#"{"scenarios": [{"name": "lit"}, {"name": "blackout", "lights": [], "emissive": {"*": 0}, "sky": [0, 0, 0]}]}"#,
        &["scenarios[1] \"blackout\"", "lights nothing"],
    );
    refused(
        "negative.json",
        r#"{"scenarios": [{"name": "x", "scale": {"sun": -2}}]}"#,
        &["scenarios[0] \"x\"", "factor -2"],
    );
    refused(
        "huge.json",
        r#"{"scenarios": [{"name": "x", "scale": {"sun": 1e999}}]}"#,
        &["line 1"],
    );
    refused(
        "typo.json",
        r#"{"scenarios": [{"name": "x", "ligths": ["sun"]}]}"#,
        &["line 1", "ligths"],
    );
    refused("empty.json", r#"{"scenarios": []}"#, &["empty"]);
    let many: Vec<serde_json::Value> = (0..65).map(|i| json!({"name": format!("s{i}")})).collect();
    refused(
        "many.json",
        &json!({ "scenarios": many }).to_string(),
        &["65 scenarios: at most 64"],
    );
    refused("notjson.json", "scenarios = []", &["line 1", "JSON"]);
    refused(
        "sun.json",
        r#"{"scenarios": [{"name": "x", "sun": {"direction": [0, 0, 0], "illuminance": 1}}]}"#,
        &["sun: direction"],
    );
    refused(
        "negativesky.json",
        r#"{"scenarios": [{"name": "x", "sky": [1, -1, 1]}]}"#,
        &["scenarios[0] \"x\"", "sky (1, -1, 1)", "negative"],
    );
    refused(
        "bothskies.json",
        r#"{"scenarios": [{"name": "x", "sky": [1, 1, 1], "env": "sky.exr"}]}"#,
        &["both sky and env"],
    );
}

/// `--max-error` bounds the worst scenario: greedy's and lpnn's layouts under an error target
/// keep every scenario's error at their driving points within it, and record the worst as
/// their driving error.
#[test]
fn a_maximum_error_bounds_the_worst_scenario() {
    use lpnn_bake::backend::CpuBackend;
    use lpnn_bake::job::{BakeJob, JobTarget, needs_of, place, prepare_lit};
    use lpnn_core::eval::{CostMode, EpCost};
    use lpnn_core::progress::Progress;
    let dir = tempfile::tempdir().unwrap();
    let q = Progress::quiet();
    let level = common::day_night_level(
        &day_night(3),
        dir.path(),
        lpnn_bake::backend::open::Choice::Cpu,
    );
    let tracers = level.tracers();
    let refs: Vec<&lpnn_bake::trace::Tracer> = tracers.iter().collect();
    let mut job = BakeJob::default().with_probe_samples(64);
    job.chain.density = lpnn_core::candidates::Density::Resolution(16);
    job.eval.eps = 64;
    let target = JobTarget::MaxError(18.0);
    let greedy = Greedy;
    let lpnn = lpnn();
    for m in [&greedy as &dyn PlacementMethod, lpnn.as_ref()] {
        let needs = needs_of(&[m], target);
        let p = prepare_lit(
            &refs,
            &level.scenario_records(),
            &CpuBackend,
            &job,
            needs,
            &q,
        )
        .unwrap();
        let out = place(refs[0], &p, m, target, CostMode::Display, 0).unwrap();
        let train = p.train.as_ref().unwrap();
        let pos: Vec<DVec3> = out
            .placement
            .kept
            .iter()
            .map(|i| p.positions[*i as usize])
            .collect();
        let worst = (0..2)
            .map(|k| {
                let lit = train.scenario(k);
                let sh: Vec<_> = out
                    .placement
                    .kept
                    .iter()
                    .map(|i| match k {
                        0 => p.sh[*i as usize],
                        _ => p.more[0].sh[*i as usize],
                    })
                    .collect();
                let cost = EpCost::new(CostMode::Display, &lit.reference);
                lpnn_core::tetra::cost_at(&pos, &sh, &lit.positions, &lit.reference, &cost, 0)
                    .unwrap()
            })
            .fold(0.0, f64::max);
        let d = out.placement.details.as_ref().unwrap();
        let d = d
            .get("max_error_search")
            .filter(|v| !v.is_null())
            .unwrap_or(d);
        let driving = d["driving_error_percent"].as_f64().unwrap();
        assert!(
            (driving - worst).abs() < 1e-9,
            "{}: {driving} vs {worst}",
            m.name()
        );
        assert!(worst <= 18.0, "{}: {worst}", m.name());
        // The bound is one that removes probes, and not all of them.
        let (kept, free) = (out.placement.kept.len(), p.positions.len());
        assert!(
            4 < kept && kept < free / 2,
            "{}: {kept} of {free}",
            m.name()
        );
    }
}

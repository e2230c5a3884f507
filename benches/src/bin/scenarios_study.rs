//! Lighting scenarios, measured (#24): each case is one geometry under two lightings (generated
//! day and night pairs, the shared scenes under two lightings, a generated 120k-triangle town
//! by day and by night), baked once for both, and placed at the same probe count in several
//! ways per method: for both scenarios jointly (greedy and the polish folding the scenarios'
//! costs by their mean, their worst, and balanced; lpnn's scores folded by their maximum, their
//! mean, or its pools joined), and for each scenario alone. Every layout is measured in both
//! scenarios at the same EPs.
//! Also the bake's time for both scenarios against the bake of the first alone.
//!
//! One tab-separated row per case, R_t, method and variant on stdout (`kind` `place`), and one
//! per case for the time (`kind` `time`). `scripts/scenarios_study.sh` runs it for
//! `docs/scenarios.md`.
//!
//! `scenarios_study [--quick] [--case NAME] [--time-only] [--eps N] [--ref-samples N]
//! [--surface floors|all]`:
//! `--quick` takes one small case (a smoke run), `--case` the cases whose name starts with NAME,
//! `--time-only` the time rows alone, `--eps` and `--ref-samples` measure at N EPs (default
//! 1024) with references of N directions (default the bake's, 1024), baked apart from those
//! that drive the methods, `--surface` adds the candidates beside those surfaces
//! (`--surface-candidates`) to every bake.

use lpnn_bake::backend::CpuBackend;
use lpnn_bake::job::level::{Level, SceneSource, SkySource};
use lpnn_bake::job::{BakeJob, JobTarget, Prepared, needs_of, place, prepare_lit};
use lpnn_core::candidates::Density;
use lpnn_core::eval::CostMode;
use lpnn_core::placement::{PlacementMethod, ScenarioCost};
use lpnn_core::progress::Progress;
use lpnn_score::{Lpnn, ScenarioScores};
use serde_json::json;
use std::path::{Path, PathBuf};
use std::time::Instant;

struct Case {
    name: String,
    scene: PathBuf,
    sky: [f64; 3],
    density: Density,
    scenarios: serde_json::Value,
    /// Greedy too (slow on the largest case).
    greedy: bool,
}

fn shared(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/scenes")
        .join(name)
}

fn cases(dir: &Path, quick: bool) -> Vec<Case> {
    let mut out = Vec::new();
    let seeds: &[u64] = if quick { &[3] } else { &[3, 21, 40, 77] };
    for &seed in seeds {
        let dn = lpnn_tests::scenarios::day_night(seed);
        let scene = dir.join(format!("daynight_{}.glb", dn.seed));
        dn.level.gltf.write(&scene).unwrap();
        let size = dn.level.size.as_dvec3();
        out.push(Case {
            name: format!("day/night {} ({})", dn.seed, dn.level.kind.name()),
            scene,
            sky: dn.level.sky.map(f64::from),
            density: Density::Spacing(lpnn_tests::procedural::lattice_spacing(size, dn.seed)),
            scenarios: dn.scenarios,
            greedy: true,
        });
    }
    if quick {
        return out;
    }
    // The open side of the box is +z: a low sun through it, a blue sky, its ceiling lamp off.
    out.push(Case {
        name: "cornell_box: lamp / sun".into(),
        scene: shared("cornell_box.glb"),
        sky: [0.0; 3],
        density: Density::Spacing(0.2),
        scenarios: json!({"scenarios": [
            {"name": "lamp"},
            {"name": "sun", "emissive": {"*": 0}, "sky": [0.4, 0.5, 0.7],
             "sun": {"direction": [0.3, -0.5, -1.0], "illuminance": 20}}
        ]}),
        greedy: true,
    });
    // Noon (the file's sun, a bright sky) and evening (a low warm sun from the other side, a
    // dim orange sky).
    out.push(Case {
        name: "MixedLightingExample: noon / evening".into(),
        scene: shared("MixedLightingExample/MixedLightingExample.gltf"),
        sky: [0.0; 3],
        density: Density::Resolution(16),
        scenarios: json!({"scenarios": [
            {"name": "noon", "sky": [120.0, 130.0, 150.0]},
            {"name": "evening", "exclude": ["Sun"], "sky": [12.0, 7.0, 4.0],
             "sun": {"direction": [-0.9, -0.25, 0.35], "color": [1.0, 0.55, 0.3], "illuminance": 900}}
        ]}),
        greedy: true,
    });
    let mut town = lpnn_tests::levels::town(8, 40.0, 10.0);
    lpnn_tests::scenarios::name_lights(&mut town);
    let scene = dir.join("town.glb");
    town.write(&scene).unwrap();
    out.push(Case {
        name: "town 8x8 (day / night)".into(),
        scene,
        sky: [0.0; 3],
        density: Density::Spacing(4.0),
        scenarios: json!({"scenarios": [
            {"name": "day", "lights": ["sun"], "sky": [0.6, 0.75, 1.0]},
            {"name": "night", "exclude": ["sun"], "sky": [0.0, 0.0, 0.0]}
        ]}),
        greedy: false,
    });
    out
}

fn load(case: &Case, dir: &Path, progress: &Progress) -> Level {
    let file = dir.join("scenarios.json");
    std::fs::write(&file, serde_json::to_vec(&case.scenarios).unwrap()).unwrap();
    let source = SceneSource {
        sky: match case.sky == [0.0; 3] {
            true => SkySource::None,
            false => SkySource::Constant(case.sky),
        },
        scenarios: Some(file),
        ..SceneSource::new(&case.scene)
    };
    source
        .load(lpnn_bake::backend::open::Choice::Cpu, progress)
        .unwrap_or_else(|e| panic!("{}: {}", case.name, lpnn_core::error::chain(&e)))
}

fn bake_s(p: &Prepared) -> f64 {
    let t = &p.set.timings;
    t.classify_s + t.radiance_s + t.features_s + p.eval_points_s
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let quick = args.iter().any(|a| a == "--quick");
    let time_only = args.iter().any(|a| a == "--time-only");
    let only = args
        .iter()
        .position(|a| a == "--case")
        .map(|i| args[i + 1].clone());
    let number = |flag: &str| {
        args.iter()
            .position(|a| a == flag)
            .map(|i| args[i + 1].parse::<u32>().unwrap())
    };
    let (measure_eps, ref_samples) = (number("--eps"), number("--ref-samples"));
    let surface: Option<lpnn_core::candidates::SurfaceFaces> = args
        .iter()
        .position(|a| a == "--surface")
        .map(|i| args[i + 1].parse().expect("--surface floors|all"));
    let tmp = tempfile::tempdir().unwrap();
    let progress = Progress::quiet();
    let lpnn_max = Lpnn {
        scenario_scores: ScenarioScores::Max,
        ..Lpnn::builtin(Default::default(), 2).unwrap()
    };
    let lpnn_mean = Lpnn {
        scenario_scores: ScenarioScores::Mean,
        ..Lpnn::builtin(Default::default(), 2).unwrap()
    };
    // The default.
    let lpnn_pools = Lpnn::builtin(Default::default(), 2).unwrap();
    let greedy = lpnn_core::placement::greedy::Greedy;
    println!(
        "kind\tcase\ttriangles\tfree\trt\tmethod\tvariant\tprobes\tdisplay_a\tdisplay_b\trmse_a\trmse_b\tnoise_a\tnoise_b\tseconds"
    );
    for case in cases(tmp.path(), quick) {
        if only
            .as_ref()
            .is_some_and(|o| !case.name.starts_with(o.as_str()))
        {
            continue;
        }
        let level = load(&case, tmp.path(), &progress);
        let tracers = level.tracers();
        let refs: Vec<&lpnn_bake::trace::Tracer> = tracers.iter().collect();
        let mut job = BakeJob::default();
        job.chain.density = case.density;
        job.chain.surface = surface;
        job.eval.eps = 1024;
        let methods: Vec<&dyn PlacementMethod> = vec![&lpnn_pools, &greedy];
        let needs = needs_of(&methods, JobTarget::Rt(0.5));
        let records = level.scenario_records();
        // Each scenario alone, then both, in turn, twice; the faster of each run kept (the
        // machine's other load varies). A scenario's own bakes are its radiance and its two
        // EP reference bakes (placing the EPs is shared), timed in its bake alone.
        let n = refs.len();
        let (mut alone_s, mut own_s, mut both_s) =
            (vec![f64::INFINITY; n], vec![0.0; n], f64::INFINITY);
        let mut kept = None;
        let rounds = if time_only { 2 } else { 1 };
        for _ in 0..rounds {
            for k in 0..n {
                let t = Instant::now();
                let one = prepare_lit(
                    &refs[k..k + 1],
                    &records[k..k + 1],
                    &CpuBackend,
                    &job,
                    needs,
                    &progress,
                )
                .unwrap();
                let s = t.elapsed().as_secs_f64();
                if s < alone_s[k] {
                    alone_s[k] = s;
                    own_s[k] = one.set.timings.radiance_s + one.eval_points_s - one.eps_place_s;
                }
            }
            let t = Instant::now();
            let both = prepare_lit(&refs, &records, &CpuBackend, &job, needs, &progress).unwrap();
            both_s = both_s.min(t.elapsed().as_secs_f64());
            kept = Some(both);
        }
        let mut p = kept.unwrap();
        let measure_eps = measure_eps.map(|n| n as usize);
        lpnn_benches::measure_at(&mut p, &refs, &job, measure_eps, ref_samples, &progress);
        let tri = level.scene.positions.len();
        let free = p.positions.len();
        // What the scenarios share (the rest of a bake alone, the least of them), plus each
        // scenario's own bakes: what both should cost.
        let shared = (0..n)
            .map(|k| alone_s[k] - own_s[k])
            .fold(f64::INFINITY, f64::min);
        let bound = shared + own_s.iter().sum::<f64>();
        // Columns reused: display_a/b the seconds of the first scenario alone and of both,
        // rmse_a the bound (shared stages once, each scenario's own bakes), rmse_b both
        // against it, noise_a/b the second scenario alone and the shared stages.
        println!(
            "time\t{}\t{tri}\t{free}\t\t\t\t\t{:.3}\t{both_s:.3}\t{bound:.3}\t{:.3}\t{:.3}\t{shared:.3}\t{:.3}",
            case.name,
            alone_s[0],
            both_s / bound,
            alone_s[1],
            bake_s(&p),
        );
        let noise: Vec<f64> = (0..2)
            .map(|k| {
                p.eval
                    .as_ref()
                    .unwrap()
                    .scenario(k)
                    .noise_floor()
                    .display_percent
            })
            .collect();
        let names: Vec<String> = records.iter().map(|(n, _)| n.clone()).collect();
        let rts: &[f64] = if time_only { &[] } else { &[0.75, 0.9] };
        for &rt in rts {
            let row = |method: &str,
                       variant: &str,
                       reports: &[lpnn_core::eval::Report],
                       probes: usize,
                       s: f64| {
                println!(
                    "place\t{}\t{tri}\t{free}\t{rt}\t{method}\t{variant}\t{probes}\t{:.3}\t{:.3}\t{:.4}\t{:.4}\t{:.3}\t{:.3}\t{s:.2}",
                    case.name,
                    reports[0].layout.display_percent,
                    reports[1].layout.display_percent,
                    reports[0].layout.relative_rmse,
                    reports[1].layout.relative_rmse,
                    noise[0],
                    noise[1],
                );
            };
            let mut variants: Vec<(&str, &str, &dyn PlacementMethod, ScenarioCost)> = vec![
                (
                    "lpnn+polish",
                    "joint (cost mean, scores max)",
                    &lpnn_max,
                    ScenarioCost::Mean,
                ),
                (
                    "lpnn+polish",
                    "joint (cost worst, scores max)",
                    &lpnn_max,
                    ScenarioCost::Worst,
                ),
                (
                    "lpnn+polish",
                    "joint (cost mean, scores mean)",
                    &lpnn_mean,
                    ScenarioCost::Mean,
                ),
                (
                    "lpnn+polish",
                    "joint (cost mean, pools joined)",
                    &lpnn_pools,
                    ScenarioCost::Mean,
                ),
            ];
            variants.push((
                "lpnn+polish",
                "joint (cost balanced, pools joined)",
                &lpnn_pools,
                ScenarioCost::Balanced,
            ));
            if case.greedy {
                variants.push(("greedy", "joint (cost mean)", &greedy, ScenarioCost::Mean));
                variants.push(("greedy", "joint (cost worst)", &greedy, ScenarioCost::Worst));
                variants.push((
                    "greedy",
                    "joint (cost balanced)",
                    &greedy,
                    ScenarioCost::Balanced,
                ));
            }
            for (method, variant, m, fold) in variants {
                p.scenario_cost = fold;
                let out = place(refs[0], &p, m, JobTarget::Rt(rt), CostMode::Display, 0).unwrap();
                row(
                    method,
                    variant,
                    &out.scenario_reports,
                    out.layout.probes.len(),
                    out.placement.seconds,
                );
            }
            p.scenario_cost = ScenarioCost::Mean;
            let alone_methods: Vec<(&str, &dyn PlacementMethod)> = match case.greedy {
                true => vec![("lpnn+polish", &lpnn_pools), ("greedy", &greedy)],
                false => vec![("lpnn+polish", &lpnn_pools)],
            };
            for (method, m) in alone_methods {
                for (k, name) in names.iter().enumerate() {
                    let alone = p.alone(k);
                    let out =
                        place(refs[0], &alone, m, JobTarget::Rt(rt), CostMode::Display, 0).unwrap();
                    let reports = p
                        .measure_in_scenarios(refs[0], &out.placement.kept, 0)
                        .unwrap();
                    row(
                        method,
                        &format!("for {name} alone"),
                        &reports,
                        out.layout.probes.len(),
                        out.placement.seconds,
                    );
                }
            }
        }
    }
}

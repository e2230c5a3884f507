//! Where the player goes, measured (`--reach`): each generated level is baked twice on the same
//! lattice, over the whole volume and over a reach region, and both are placed at the same
//! probe count (a quarter and a twelfth of the region's free candidates) by `lpnn+polish` and
//! `greedy`, and once more over the region with both pricing leaks (`lpnn_core::placement::Leak`,
//! weight 1 unless told). Every layout is measured at the same EPs, those in the region, so the error is the
//! error where the player is. One tab-separated row per level, reach and method: free candidates, bake
//! seconds (classification, radiance, features), probes, display error, relative RMSE and the
//! mean hidden weight (leaks). `scripts/reach_study.sh` runs it for `docs/reach.md`.
//!
//! `reach_study [--quick] [--write DIR] [--leak-weight W] [--only LEVEL] [--floor]
//! [--ref-samples N] [--eps N] [--samples N] [--final-samples N] [--equal-candidates]
//! [--surface floors|all] [--shares 4,12] [--no-twins] [--lattice-twins] [--fine-spacing S]
//! [--polish-pool scores|all]`:
//! `--quick`
//! takes small levels (a smoke run), `--write` leaves the generated GLBs and pictures in DIR,
//! `--leak-weight` prices leaks at W (default 1), `--only` runs the levels whose name starts so,
//! `--floor` adds per bake a row with every free candidate kept (what keeping them all gives at
//! these EPs; method `all`), `--ref-samples N` measures at references of N
//! directions (the bake's are 4x the probes', 1024; their noise floor is the last column),
//! `--eps N` measures at N evaluation points (default 256), `--samples N` bakes the candidates
//! with N directions (default 256), `--final-samples N` bakes the kept probes again with N
//! directions, `--equal-candidates` adds the reach on a lattice fine enough for about as many
//! free candidates as the volume has (measured at the same EPs), `--surface FACES` adds the
//! reach with candidates beside those surfaces (`lpnn_bake::chain::surface`), as it is and pricing
//! leaks, and on the finer lattice, `--shares` places at these fractions of the reach's free
//! candidates (1/4 and 1/12 unless told), `--no-twins` lets greedy and the polish split the
//! surface candidates that face each other across a wall (`lpnn_bake::job::BakeJob::twins`),
//! `--lattice-twins` makes lattice neighbours across a wall twins too
//! (`BakeJob::lattice_twins`), `--fine-spacing S` bakes the finer lattice at S metres on every level instead (whatever
//! its count), `--polish-pool all` has lpnn's polish decimate every candidate
//! (`lpnn_score::PolishPool`).
//! The methods are driven by the
//! bake's own training EPs (256, references of 1024 directions) whatever the measuring ones
//! are. The last column is the share of a layout's probes among the reach's candidates.

use lpnn_bake::backend::CpuBackend;
use lpnn_bake::job::final_bake::FinalBake;
use lpnn_bake::job::level::SceneSource;
use lpnn_bake::job::{BakeJob, BakeOutput, JobTarget, Prepared, needs_of, place, prepare};
use lpnn_core::candidates::Density;
use lpnn_core::eval::CostMode;
use lpnn_core::placement::PlacementMethod;
use lpnn_core::progress::Progress;
use lpnn_core::reach::{Band, Reach};
use std::path::Path;

struct Case {
    name: &'static str,
    gltf: lpnn_tests::Gltf,
    spacing: f32,
    /// Reaches measured against the volume, with the region node each needs.
    reaches: Vec<(Reach, Option<&'static str>)>,
}

fn cases(quick: bool) -> Vec<Case> {
    use lpnn_tests::levels::{atrium, storeys, thin_walls};
    let walkable = (Reach::Walkable(Band::default()), None);
    let nav = (Reach::Mesh(Band::default()), Some("NavMesh"));
    if quick {
        return vec![Case {
            name: "thin_walls_small",
            gltf: thin_walls(2, 0.1, 3.0, 2),
            spacing: 0.6,
            reaches: vec![walkable],
        }];
    }
    vec![
        Case {
            name: "thin_walls_3m",
            gltf: thin_walls(4, 0.15, 3.0, 12),
            spacing: 0.5,
            reaches: vec![walkable],
        },
        Case {
            name: "thin_walls_5m",
            gltf: thin_walls(4, 0.15, 5.0, 12),
            spacing: 0.5,
            reaches: vec![walkable],
        },
        Case {
            name: "storeys_4m",
            gltf: storeys(3, 4.0, 20, true),
            spacing: 0.7,
            reaches: vec![walkable, nav],
        },
        Case {
            name: "atrium",
            gltf: atrium(100_000),
            spacing: 1.2,
            reaches: vec![walkable],
        },
    ]
}

/// `DIR/LEVEL_REACH.png` and `DIR/LEVEL_REACH_side.png`: the region's candidates and the
/// probes seen from above and from the side.
fn picture(
    dir: &Path,
    level: &str,
    reach: &str,
    scene: &lpnn_bake::scene::Scene,
    p: &Prepared,
    out: &BakeOutput,
) {
    use lpnn_bake::job::plots;
    let triangles: Vec<[glam::DVec3; 3]> = scene
        .positions
        .iter()
        .map(|t| t.map(|q| scene.to_world(q)))
        .collect();
    let caption = format!(
        "{level}, {reach}: {} probes, {} candidates (green)",
        out.layout.probes.len(),
        p.positions.len(),
    );
    let font = plots::register_font();
    let stem = format!(
        "{level}_{}",
        reach.split(['=', ',']).next().unwrap_or(reach)
    );
    for (view, suffix) in [(plots::View::TopDown, ""), (plots::View::Side, "_side")] {
        let png = plots::plan(
            view,
            &triangles,
            &p.positions,
            &out.layout,
            &[],
            font.then_some(caption.as_str()),
        )
        .unwrap();
        std::fs::write(dir.join(format!("{stem}{suffix}.png")), png).unwrap();
    }
}

fn bake_time(p: &Prepared) -> f64 {
    let t = &p.set.timings;
    t.classify_s + t.radiance_s + t.features_s
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    // The value after `name`, if given; a value that does not parse stops the study.
    let value = |name: &str| -> Option<&str> {
        let i = args.iter().position(|a| a == name)?;
        Some(
            args.get(i + 1)
                .unwrap_or_else(|| panic!("{name} needs a value")),
        )
    };
    fn parse<T: std::str::FromStr>(name: &str, v: Option<&str>) -> Option<T> {
        v.map(|v| {
            v.parse()
                .unwrap_or_else(|_| panic!("{name}: {v:?} is not a number"))
        })
    }
    let quick = args.iter().any(|a| a == "--quick");
    let floor = args.iter().any(|a| a == "--floor");
    let keep = value("--write").map(std::path::PathBuf::from);
    let only = value("--only").map(str::to_string);
    let leak_weight: f64 = parse("--leak-weight", value("--leak-weight")).unwrap_or(1.0);
    let ref_samples: Option<u32> = parse("--ref-samples", value("--ref-samples"));
    let eps: Option<usize> = parse("--eps", value("--eps"));
    let samples: Option<u32> = parse("--samples", value("--samples"));
    let final_samples: Option<u32> = parse("--final-samples", value("--final-samples"));
    let equal_candidates = args.iter().any(|a| a == "--equal-candidates");
    let no_twins = args.iter().any(|a| a == "--no-twins");
    let lattice_twins = args.iter().any(|a| a == "--lattice-twins");
    let fine_spacing: Option<f32> = parse("--fine-spacing", value("--fine-spacing"));
    let surface: Option<lpnn_core::candidates::SurfaceFaces> =
        parse("--surface", value("--surface"));
    let shares: Vec<usize> = value("--shares").map_or(vec![4, 12], |v| {
        v.split(',')
            .map(|x| parse("--shares", Some(x)).expect("a share"))
            .collect()
    });
    let tmp = tempfile::tempdir().unwrap();
    let dir: &Path = keep.as_deref().unwrap_or(tmp.path());
    std::fs::create_dir_all(dir).unwrap();
    let progress = Progress::quiet();
    let pool: lpnn_score::PolishPool = value("--polish-pool").map_or(Default::default(), |v| {
        v.parse().unwrap_or_else(|e| panic!("--polish-pool: {e}"))
    });
    let lpnn = lpnn_score::Lpnn::builtin(Default::default(), 2)
        .unwrap()
        .with_pool(pool);
    let greedy = lpnn_core::placement::greedy::Greedy;
    let methods: [(&str, &dyn PlacementMethod); 2] = [("lpnn+polish", &lpnn), ("greedy", &greedy)];
    let refs: Vec<&dyn PlacementMethod> = methods.iter().map(|m| m.1).collect();
    println!(
        "level\ttriangles\treach\tmethod\tfree\tbake_s\tprobes\tdisplay_percent\trelative_rmse\thidden_mean\tnoise_floor_percent\tin_reach_percent"
    );
    for case in cases(quick) {
        if only
            .as_ref()
            .is_some_and(|o| !case.name.starts_with(o.as_str()))
        {
            continue;
        }
        let path = dir.join(format!("{}.glb", case.name));
        case.gltf.write(&path).unwrap();
        for (reach, node) in &case.reaches {
            let source = SceneSource {
                region: node.map(str::to_string),
                ..SceneSource::new(&path)
            };
            let level = source
                .load(lpnn_bake::backend::open::Choice::Cpu, &progress)
                .unwrap_or_else(|e| panic!("{}: {e}", case.name));
            let tracer = level.tracer();
            let mut job = BakeJob {
                twins: !no_twins,
                lattice_twins,
                ..BakeJob::default()
            };
            job.chain.density = Density::Spacing(case.spacing);
            if let Some(n) = samples {
                job.chain.radiance.samples = n;
            }
            let needs = needs_of(&refs, JobTarget::Budget(8));
            let mut volume = prepare(&tracer, &CpuBackend, &job, needs, &progress).unwrap();
            job.chain.reach = *reach;
            let mut region = prepare(&tracer, &CpuBackend, &job, needs, &progress).unwrap();
            lpnn_benches::measure_at(&mut region, &[&tracer], &job, eps, ref_samples, &progress);
            // Both measured where the player is: the region's EPs.
            volume.eval = region.eval.clone();
            // The reach on a finer lattice with as many free candidates as the volume's: the
            // bake time the reach saves spent on choice in the band (`--equal-candidates`).
            // Where the reach keeps (nearly) every candidate, there is no finer lattice to bake.
            let ratio = region.positions.len() as f64 / volume.positions.len() as f64;
            // The spacing is guessed from the ratio of counts, then corrected once by the count
            // it gave (the reach's half-cell margin shrinks with the cells).
            let fine = (equal_candidates && ratio < 0.9 && fine_spacing.is_none()).then(|| {
                let mut j = job.clone();
                let mut spacing = case.spacing * ratio.cbrt() as f32;
                let mut bake = |spacing: f32| {
                    j.chain.density = Density::Spacing(spacing);
                    prepare(&tracer, &CpuBackend, &j, needs, &progress).unwrap()
                };
                let first = bake(spacing).positions.len() as f64;
                spacing *= (first / volume.positions.len() as f64).cbrt() as f32;
                let mut p = bake(spacing);
                p.eval = region.eval.clone();
                (p, spacing)
            });
            // Or on a lattice of the spacing given (`--fine-spacing`), whatever it costs.
            let fine = fine.or_else(|| {
                fine_spacing.map(|spacing| {
                    let mut j = job.clone();
                    j.chain.density = Density::Spacing(spacing);
                    let mut p = prepare(&tracer, &CpuBackend, &j, needs, &progress).unwrap();
                    p.eval = region.eval.clone();
                    (p, spacing)
                })
            });
            // The reach with candidates beside its surfaces (`--surface`), as it is and
            // pricing leaks.
            let beside = surface.map(|faces| {
                let mut j = job.clone();
                j.chain.surface = Some(faces);
                let mut plain = prepare(&tracer, &CpuBackend, &j, needs, &progress).unwrap();
                plain.eval = region.eval.clone();
                let priced = Prepared {
                    leak_weight,
                    ..plain.clone()
                };
                (plain, priced)
            });
            // The finer lattice with candidates beside its surfaces (`--surface`).
            let fine_beside = fine
                .as_ref()
                .filter(|_| surface.is_some())
                .map(|(_, spacing)| {
                    let mut j = job.clone();
                    j.chain.surface = surface;
                    j.chain.density = Density::Spacing(*spacing);
                    let mut p = prepare(&tracer, &CpuBackend, &j, needs, &progress).unwrap();
                    p.eval = region.eval.clone();
                    p
                });
            // The kept probes baked again, when asked (`--final-samples`).
            let lit = [&tracer];
            let final_bake = |p: &Prepared, out: &mut BakeOutput| {
                if let Some(samples) = final_samples {
                    let fb = FinalBake {
                        tracers: &lit,
                        backend: &CpuBackend,
                        samples,
                    };
                    fb.apply(p, out, CostMode::Display, 0).unwrap();
                }
            };
            let reach_label = match node {
                Some(n) => format!("mesh={n}"),
                None => reach.to_string(),
            };
            let fine_label = fine
                .as_ref()
                .map(|(_, spacing)| format!("{reach_label}, {spacing:.2} m"));
            // The reach's candidates (both lattices'): a probe among them lies in the reach.
            let in_reach: std::collections::HashSet<[u64; 3]> = region
                .positions
                .iter()
                .chain(fine.iter().flat_map(|(f, _)| &f.positions))
                .map(|q| q.to_array().map(f64::to_bits))
                .collect();
            // One row of the table: the level, the reach, the method and its layout's figures.
            let row = |label: &str, method: &str, p: &Prepared, out: &BakeOutput| {
                let r = out.report.expect("evaluated");
                let probes = &out.layout.probes;
                let inside = probes
                    .iter()
                    .filter(|q| in_reach.contains(&q.position.map(f64::to_bits)))
                    .count();
                println!(
                    "{}\t{}\t{label}\t{method}\t{}\t{:.2}\t{}\t{:.3}\t{:.4}\t{:.4}\t{:.3}\t{:.1}",
                    case.name,
                    level.scene.positions.len(),
                    p.positions.len(),
                    bake_time(p),
                    out.layout.probes.len(),
                    r.layout.display_percent,
                    r.layout.relative_rmse,
                    r.leaks.map_or(f64::NAN, |l| l.mean_share),
                    r.noise_floor.display_percent,
                    100.0 * inside as f64 / probes.len() as f64,
                );
            };
            if floor {
                let mut sets = vec![(&volume, "volume"), (&region, reach_label.as_str())];
                if let (Some((p, _)), Some(label)) = (&fine, &fine_label) {
                    sets.push((p, label.as_str()));
                }
                let surface_label = format!("{reach_label}, surface");
                if let Some((p, _)) = &beside {
                    sets.push((p, surface_label.as_str()));
                }
                let fine_surface_label = fine_label.as_ref().map(|l| format!("{l}, surface"));
                if let (Some(p), Some(label)) = (&fine_beside, &fine_surface_label) {
                    sets.push((p, label.as_str()));
                }
                for (p, label) in sets {
                    let all = p.positions.len();
                    let mut out = place(
                        &tracer,
                        p,
                        &greedy,
                        JobTarget::Budget(all),
                        CostMode::Display,
                        0,
                    )
                    .unwrap();
                    final_bake(p, &mut out);
                    row(label, "all", p, &out);
                }
            }
            for share in shares.iter().copied() {
                let budget = (region.positions.len() / share).max(8);
                // The region again, greedy and the polish pricing leaks ([`Leak`], weight 1).
                let priced = Prepared {
                    leak_weight,
                    ..region.clone()
                };
                let priced_name = format!("{reach_label}, leak {leak_weight}");
                let mut sets = vec![
                    (&volume, "volume".to_string()),
                    (&region, reach_label.clone()),
                    (&priced, priced_name),
                ];
                if let (Some((p, _)), Some(label)) = (&fine, &fine_label) {
                    sets.push((p, label.clone()));
                }
                if let Some((plain, priced)) = &beside {
                    sets.push((plain, format!("{reach_label}, surface")));
                    sets.push((
                        priced,
                        format!("{reach_label}, surface, leak {leak_weight}"),
                    ));
                }
                if let (Some(p), Some(label)) = (&fine_beside, &fine_label) {
                    sets.push((p, format!("{label}, surface")));
                }
                for (p, label) in sets {
                    let label = label.as_str();
                    for (name, m) in methods {
                        let mut out = place(
                            &tracer,
                            p,
                            m,
                            JobTarget::Budget(budget),
                            CostMode::Display,
                            0,
                        )
                        .unwrap();
                        final_bake(p, &mut out);
                        if name == "lpnn+polish" && label == reach_label && share == 4 {
                            picture(dir, case.name, label, &level.scene, p, &out);
                        }
                        row(label, name, p, &out);
                    }
                }
            }
        }
    }
}

//! Seams of tiled bakes, measured (#23): each scene is planned in 2 x 2 and 4 x 4 tiles across its
//! ground plan (`--tiles 2,1,2` and `4,1,4`: glTF is +Y up) at R_t 0.5 and 0.9, every tile baked in-process (`lpnn_bake::tiles::bake_tile`, the default
//! method, lpnn+polish), merged, and compared with a single-machine layout of the same probe
//! count (the same candidates, placed by the same method at a budget of the merged count),
//! both measured at the same evaluation points, split into those within one halo of an inner
//! tile border and the others. Also the compute of the tiles against the single bake's
//! (classification, radiance, features, placement). One tab-separated row per scene, split
//! and R_t; `scripts/tile_seams.sh` runs it for `docs/tiles.md`.
//!
//! `tile_seams [--quick] [--halo N | --wider K] [--scene NAME] [--tiles X,Y,Z] [--rt R]`:
//! `--quick` takes one small scene (a smoke run); `--halo` sets the halo (default: the plan's
//! default), `--wider` adds K cells to the default;
//! `--scene`, `--tiles` and `--rt` keep one scene, split or R_t.

use glam::DVec3;
use lpnn_bake::job::options::BakeOptions;
use lpnn_bake::job::{BakeJob, JobTarget, needs_of, place, prepare};
use lpnn_bake::tiles::{self, PlanRequest, Split, TileBake, TileOutcome};
use lpnn_core::eval::metrics;
use lpnn_core::placement::PlacementMethod;
use lpnn_core::progress::Progress;
use lpnn_core::sh::Sh9Rgb;
use std::path::{Path, PathBuf};
use std::time::Instant;

struct Case {
    name: &'static str,
    scene: PathBuf,
    spacing: f32,
    sky: Option<[f64; 3]>,
}

fn shared(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/scenes")
        .join(name)
}

fn cases(dir: &Path, quick: bool) -> Vec<Case> {
    let generated = |name: &'static str, g: lpnn_tests::Gltf, spacing, sky| {
        let scene = dir.join(format!("{name}.glb"));
        g.write(&scene).unwrap();
        Case {
            name,
            scene,
            spacing,
            sky,
        }
    };
    let cornell = Case {
        name: "cornell_box",
        scene: shared("cornell_box.glb"),
        spacing: 0.14,
        sky: None,
    };
    if quick {
        return vec![Case {
            spacing: 0.3,
            ..cornell
        }];
    }
    use lpnn_tests::levels::{atrium, thin_walls};
    vec![
        cornell,
        Case {
            name: "PCCMExample",
            scene: shared("PCCMExample.glb"),
            spacing: 0.35,
            sky: None,
        },
        generated("thin_walls_110k", thin_walls(4, 0.15, 3.0, 12), 0.4, None),
        generated("atrium_100k", atrium(100_000), 1.0, None),
    ]
}

/// Whether world point `p` lies within `halo` cells of an inner border of `counts` tiles.
fn near_border(plan: &tiles::TilePlan, p: DVec3, halo: f64) -> bool {
    let l = &plan.lattice;
    let g = (p - DVec3::from_array(plan.origin) - l.origin.as_dvec3()) / l.spacing as f64;
    (0..3).any(|k| {
        let (d, n) = (l.dims[k] as u64, plan.counts[k] as u64);
        (1..n).any(|j| {
            let cut = (j * d / n) as f64 - 0.5;
            (g[k] - cut).abs() < halo
        })
    })
}

fn display(at: &[Sh9Rgb], reference: &[Sh9Rgb], keep: &[bool], want: bool) -> f64 {
    let (a, r): (Vec<Sh9Rgb>, Vec<Sh9Rgb>) = at
        .iter()
        .zip(reference)
        .zip(keep)
        .filter(|(_, k)| **k == want)
        .map(|((a, r), _)| (*a, *r))
        .unzip();
    metrics(&a, &r).display_percent
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let quick = args.iter().any(|a| a == "--quick");
    let value = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1).cloned())
    };
    let halo: Option<u32> = value("--halo").map(|h| h.parse().expect("--halo: cells"));
    let wider: u32 = value("--wider").map_or(0, |k| k.parse().expect("--wider: cells"));
    let only_scene = value("--scene");
    let only_tiles: Option<[u32; 3]> = value("--tiles").map(|t| {
        let v: Vec<u32> = t
            .split(',')
            .map(|x| x.parse().expect("--tiles X,Y,Z"))
            .collect();
        [v[0], v[1], v[2]]
    });
    let only_rt: Option<f64> = value("--rt").map(|r| r.parse().expect("--rt: a number"));
    let work = tempfile::tempdir().unwrap();
    let progress = Progress::quiet();
    let lpnn = lpnn_score::Lpnn::builtin(Default::default(), rayon::current_num_threads()).unwrap();
    let method: &dyn PlacementMethod = &lpnn;
    println!(
        "scene\ttriangles\ttiles\thalo\trt\tfree\tprobes\tsingle\tmerged\tratio\tborder_eps\tsingle_border\tmerged_border\tsingle_inner\tmerged_inner\tsingle_s\ttiles_s\toverhead\ttiles_total_s\tcandidates_per_tile"
    );
    for case in cases(work.path(), quick) {
        if only_scene.as_ref().is_some_and(|s| s != case.name) {
            continue;
        }
        let mut o = BakeOptions::default();
        o.scene.scene = case.scene.clone();
        o.scene.sky = case.sky.map(|s| s.to_vec());
        o.lattice.spacing = Some(case.spacing);
        o.lattice.samples = 128;
        o.eval.eps = 1024;
        // The single bake, once: its candidates, and the EPs every layout is measured at.
        let job = BakeJob {
            evaluate: true,
            ..o.job().unwrap()
        };
        let chain = job.chain;
        let level = o
            .scene
            .source()
            .unwrap()
            .load(o.backend.backend, &progress)
            .unwrap();
        let opened = level.open(o.backend.backend, &progress).unwrap();
        let tracer = level.tracer();
        let needs = needs_of(&[method], JobTarget::Budget(8));
        let single = prepare(&tracer, opened.backend(), &job, needs, &progress).unwrap();
        let eps = single.eval.as_ref().unwrap();
        let bake_s = single.set.timings.classify_s
            + single.set.timings.radiance_s
            + single.set.timings.features_s;
        for counts in [[2, 1, 2], [4, 1, 4]] {
            if only_tiles.is_some_and(|t| t != counts) {
                continue;
            }
            for rt in [0.5, 0.9] {
                if only_rt.is_some_and(|r| r != rt) {
                    continue;
                }
                o.target.rt = Some(rt);
                let f = &chain.features;
                let default_halo = lpnn_bake::tiles::plan::default_halo(
                    case.spacing,
                    f.variance_radius.max(f.normal_radius),
                );
                let request = PlanRequest {
                    split: Split::Tiles(counts),
                    halo: Some(halo.unwrap_or(default_halo + wider)),
                    method: serde_json::json!({"method": "lpnn"}),
                    method_inputs: vec![],
                };
                let plan = tiles::plan(&o, &request, &progress).unwrap();
                let dir = work
                    .path()
                    .join(format!("{}-{}-{rt}", case.name, counts[0]));
                let (mut tiles_s, mut tiles_total_s) = (0.0, 0.0);
                for t in &plan.tiles {
                    let how = TileBake {
                        dir: &dir,
                        scene: None,
                        force: false,
                    };
                    let done =
                        tiles::bake_tile(&plan, t.index.into(), method, &how, &progress).unwrap();
                    let TileOutcome::Baked { header: h, .. } = done else {
                        panic!("tile {} was there already", t.index)
                    };
                    let s = h.timings;
                    tiles_s += s.classify_s + s.radiance_s + s.features_s + s.placement_s;
                    tiles_total_s += s.total_s;
                }
                let merged = tiles::merge(&plan, &dir, &Default::default(), &progress).unwrap();
                let pos = merged.layout.positions();
                let sh: Vec<Sh9Rgb> = merged
                    .layout
                    .probes
                    .iter()
                    .map(|p| Sh9Rgb::from_flat(p.sh.as_slice().try_into().unwrap()))
                    .collect();
                let n = pos.len();
                let t = Instant::now();
                let one = place(
                    &tracer,
                    &single,
                    method,
                    JobTarget::Budget(n),
                    o.cost,
                    o.scene.seed,
                )
                .unwrap();
                let single_s = bake_s + t.elapsed().as_secs_f64();
                let kept: Vec<usize> = one.placement.kept.iter().map(|i| *i as usize).collect();
                let one_pos: Vec<DVec3> = kept.iter().map(|i| single.positions[*i]).collect();
                let one_sh: Vec<Sh9Rgb> = kept.iter().map(|i| single.sh[*i]).collect();
                let at_m = lpnn_core::tetra::interpolate_at(&pos, &sh, &eps.positions, 0).unwrap();
                let at_s =
                    lpnn_core::tetra::interpolate_at(&one_pos, &one_sh, &eps.positions, 0).unwrap();
                let border: Vec<bool> = eps
                    .positions
                    .iter()
                    .map(|p| near_border(&plan, *p, plan.halo as f64))
                    .collect();
                let all = vec![true; border.len()];
                let (s_all, m_all) = (
                    display(&at_s, &eps.reference, &all, true),
                    display(&at_m, &eps.reference, &all, true),
                );
                let per_tile =
                    plan.tiles.iter().map(|t| t.halo.len()).sum::<usize>() / plan.tiles.len();
                println!(
                    "{}\t{}\t{}x{}x{}\t{}\t{rt}\t{}\t{n}\t{s_all:.3}\t{m_all:.3}\t{:.3}\t{}\t{:.3}\t{:.3}\t{:.3}\t{:.3}\t{single_s:.2}\t{tiles_s:.2}\t{:.2}\t{tiles_total_s:.2}\t{per_tile}",
                    case.name,
                    level.scene.positions.len(),
                    counts[0],
                    counts[1],
                    counts[2],
                    plan.halo,
                    single.positions.len(),
                    m_all / s_all,
                    border.iter().filter(|b| **b).count(),
                    display(&at_s, &eps.reference, &border, true),
                    display(&at_m, &eps.reference, &border, true),
                    display(&at_s, &eps.reference, &border, false),
                    display(&at_m, &eps.reference, &border, false),
                    tiles_s / single_s,
                );
            }
        }
    }
}

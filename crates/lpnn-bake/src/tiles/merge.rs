//! The tiles of a plan made one layout (`lpnn tiles merge`), and which are done (`lpnn tiles
//! status`).

use crate::job::eval_points::measure;
use crate::job::{JobError, box_eval_points, cell_faces};
use crate::tiles::bake::{TileRead, lock_path, read_tile};
use crate::tiles::file::{TileFile, TileHeader};
use crate::tiles::share::share;
use crate::tiles::{TileError, TilePlan};
use glam::DVec3;
use lpnn_core::candidates::ClassCounts;
use lpnn_core::eval::Report;
use lpnn_core::layout::{Layout, Provenance, StageTimes};
use lpnn_core::progress::Progress;
use lpnn_core::tetra::Tetrahedralization;
use std::path::Path;
use std::time::Instant;

/// Where a tile stands.
#[derive(Clone, Debug, PartialEq)]
pub enum TileState {
    /// Its file is whole and of this plan.
    Done(Box<TileHeader>),
    /// No file yet; `running` when a task holds its lock now.
    Missing { running: bool },
    /// A file that the merge cannot take (of another plan, cut short, damaged), and why.
    Stale(String),
}

/// Each tile's state, in tile order.
pub fn status(plan: &TilePlan, dir: &Path) -> Vec<TileState> {
    plan.tiles
        .iter()
        .map(|t| match read_tile(plan, dir, t.index) {
            TileRead::Done(f) => TileState::Done(Box::new(f.header)),
            TileRead::Missing => TileState::Missing {
                running: held(dir, t.index),
            },
            TileRead::Stale(why) => TileState::Stale(why),
        })
        .collect()
}

/// Whether a task holds tile `index`'s lock now.
fn held(dir: &Path, index: u32) -> bool {
    let Ok(f) = std::fs::File::open(lock_path(dir, index)) else {
        return false;
    };
    matches!(f.try_lock_shared(), Err(std::fs::TryLockError::WouldBlock))
}

/// What [`merge`] takes besides the plan and the folder.
#[derive(Clone, Debug, Default)]
pub struct MergeOptions<'a> {
    /// Measure the merged layout over the whole world (the plan's evaluation settings, the
    /// EPs a single bake of the plan's settings measures at).
    pub eval: bool,
    /// The scene at another path than the plan's (with `eval`).
    pub scene: Option<&'a Path>,
}

/// The merged layout, its report (with `eval`) and the tiles' headers.
pub struct Merged {
    pub layout: Layout,
    pub report: Option<Report>,
    pub tiles: Vec<TileHeader>,
    /// Seconds the merge took (reading, tetrahedra, evaluation).
    pub seconds: f64,
}

/// Merges `plan`'s tiles from `dir`: every tile must be done (the missing and stale ones are
/// listed otherwise); the world's count shared among the tiles where they ranked their
/// removals ([`share`]), the probes in tile order, one tetrahedralization.
pub fn merge(
    plan: &TilePlan,
    dir: &Path,
    options: &MergeOptions,
    progress: &Progress,
) -> Result<Merged, TileError> {
    let t0 = Instant::now();
    // Every tile read once: the missing and stale ones listed, the others merged.
    let (mut missing, mut stale, mut files) = (Vec::new(), Vec::new(), Vec::new());
    for t in &plan.tiles {
        match read_tile(plan, dir, t.index) {
            TileRead::Done(f) => files.push(*f),
            TileRead::Missing => missing.push(t.index),
            TileRead::Stale(why) => stale.push((t.index, why)),
        }
    }
    if !missing.is_empty() || !stale.is_empty() {
        return Err(TileError::NotReady { missing, stale });
    }
    let free: usize = files.iter().map(|f| f.header.core_counts.free).sum();
    let count = world_count(plan, &files, free);
    let keep = share(&files.iter().collect::<Vec<_>>(), count);
    let (mut positions, mut sh, mut scores) = (Vec::new(), Vec::new(), Vec::new());
    let (mut headers, mut kept) = (Vec::new(), Vec::new());
    for (f, keep) in files.into_iter().zip(keep) {
        let before = positions.len();
        for i in (0..keep.len()).filter(|i| keep[*i]) {
            positions.push(f.positions[i]);
            sh.push(f.sh[i]);
            scores.push(f.scores[i]);
        }
        kept.push(positions.len() - before);
        headers.push(f.header);
    }
    let o = plan.options(options.scene);
    if positions.len() < lpnn_core::placement::MIN_PROBES {
        return Err(JobError::TooFewProbes {
            count: positions.len(),
            free,
        }
        .into());
    }
    let tt = Instant::now();
    let tetra = Tetrahedralization::new(&positions, o.scene.seed).map_err(JobError::from)?;
    let tetrahedralize_s = tt.elapsed().as_secs_f64();
    let report = match options.eval {
        false => None,
        true => Some(evaluate(
            plan,
            &o,
            options.scene,
            &tetra,
            &positions,
            &sh,
            progress,
        )?),
    };
    let layout = Layout::new(
        &positions,
        &sh,
        &scores,
        &tetra,
        provenance(plan, &headers, &kept, report, tetrahedralize_s, t0),
    );
    Ok(Merged {
        layout,
        report,
        tiles: headers,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// How many probes the merged layout keeps: under R_t, where some tile ranked its removals,
/// the count a single bake keeps of the world's free candidates ([`share`] spends it); else
/// every tile's own.
fn world_count(plan: &TilePlan, files: &[TileFile], free: usize) -> usize {
    let own: usize = files.iter().map(|f| f.positions.len()).sum();
    match plan.bake.target.rt {
        Some(rt) if files.iter().any(|f| f.header.ranked) => {
            lpnn_core::select::keep_count(rt, free).unwrap_or(own)
        }
        _ => own,
    }
}

/// The merged layout's error at the EPs a single bake of the plan measures at: the whole
/// lattice's box, the plan's seed and settings.
fn evaluate(
    plan: &TilePlan,
    o: &crate::job::options::BakeOptions,
    scene: Option<&Path>,
    tetra: &Tetrahedralization,
    positions: &[DVec3],
    sh: &[lpnn_core::sh::Sh9Rgb],
    progress: &Progress,
) -> Result<Report, TileError> {
    plan.check_inputs(scene)?;
    let job = o.job()?;
    let level = o.scene.source()?.load(o.backend.backend, progress)?;
    let opened = level.open(o.backend.backend, progress)?;
    let tracer = level.tracer();
    let (l, origin) = (&plan.lattice, DVec3::from_array(plan.origin));
    let at = |i: usize| origin + l.position(i).as_dvec3();
    let eps = box_eval_points(
        &tracer,
        opened.backend(),
        cell_faces(at(0), at(l.len() - 1), l.spacing),
        &job.chain,
        &job.eval,
        job.seed,
        progress,
    )?;
    let (report, _) = measure(&tracer, tetra, positions, sh, &eps);
    Ok(report)
}

/// The merged layout's provenance: the plan's settings, the counts of every tile's core
/// added up, and under `method_details.tiles` the plan and each tile's counts and timings.
fn provenance(
    plan: &TilePlan,
    headers: &[TileHeader],
    kept: &[usize],
    report: Option<Report>,
    tetrahedralize_s: f64,
    t0: Instant,
) -> Provenance {
    let o = &plan.bake;
    let mut counts = ClassCounts::default();
    let mut t = StageTimes::default();
    for h in headers {
        let c = &h.core_counts;
        counts.free += c.free;
        counts.unreachable += c.unreachable;
        let s = &h.timings;
        t.import_s += s.import_s;
        t.bvh_s += s.bvh_s;
        t.classify_s += s.classify_s;
        t.radiance_s += s.radiance_s;
        t.features_s += s.features_s;
        t.eval_points_s += s.eval_points_s;
        t.placement_s += s.placement_s;
        t.final_bake_s += s.final_bake_s;
        t.total_s += s.total_s;
    }
    t.tetrahedralize_s = tetrahedralize_s;
    t.total_s += t0.elapsed().as_secs_f64();
    let first = headers.first();
    let mut skipped: Vec<String> = headers.iter().flat_map(|h| h.skipped.clone()).collect();
    skipped.sort();
    skipped.dedup();
    let reach = o.scene.reach();
    Provenance {
        scene: o.scene.scene.display().to_string(),
        method: first.map_or(String::new(), |h| h.method.clone()),
        rt: o.target.rt.or(match o.target.max_error {
            None => Some(0.5),
            Some(_) => None,
        }),
        budget: None,
        seed: o.scene.seed,
        candidates: plan.lattice.len(),
        free_candidates: counts.free,
        surface: None,
        reach: (!reach.reach.is_volume()).then(|| lpnn_core::reach::ReachRecord {
            reach: reach.reach,
            node: reach.node.clone(),
            unreachable_candidates: counts.unreachable,
        }),
        leak_weight: (o.leak_weight > 0.0).then_some(o.leak_weight),
        lattice_twins: None,
        scenario_cost: None,
        samples: o.lattice.samples,
        final_samples: o.final_samples,
        bounces: o.scene.bounces.unwrap_or(2),
        timings: t,
        metrics: report,
        method_details: Some(serde_json::json!({
            "tiles": {
                "plan_hash": plan.hash,
                "counts": plan.counts,
                "halo": plan.halo,
                "shared_count": headers.iter().any(|h| h.ranked),
                "tiles": headers.iter().zip(kept).map(|(h, kept)| serde_json::json!({
                    "index": h.index,
                    "core": h.core,
                    "halo": h.halo,
                    "free_in_core": h.core_counts.free,
                    "free_in_halo": h.halo_free,
                    "probes": kept,
                    "probes_at_target": h.probes_at_target,
                    "probes_offered": h.probes,
                    "empty": h.empty,
                    "timings": h.timings,
                    "peak_rss_bytes": h.peak_rss_bytes,
                })).collect::<Vec<_>>(),
            }
        })),
        backend: first.map(|h| h.backend.clone()),
        skipped,
    }
}

//! One tile of a plan, baked: `lpnn tiles bake`.

use crate::chain::{ChainError, whole_lattice};
use crate::job::final_bake::FinalBake;
use crate::job::{
    BakeJob, JobError, JobTarget, check_method, default_target, needs_of, place_ranked, prepare,
};
use crate::tiles::file::{NOT_RANKED, TileFile, TileHeader, tile_path};
use crate::tiles::{TileError, TilePlan};
use lpnn_core::candidates::{CandidateClass, ClassCounts};
use lpnn_core::layout::StageTimes;
use lpnn_core::placement::PlacementMethod;
use lpnn_core::progress::Progress;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Where and how a tile is baked.
#[derive(Clone, Copy, Debug)]
pub struct TileBake<'a> {
    /// The folder of the tile files (created if missing).
    pub dir: &'a Path,
    /// The scene at another path than the plan's (a task that mounts it elsewhere); its
    /// files are checked against the plan's hashes all the same.
    pub scene: Option<&'a Path>,
    /// Bake again a tile whose file is already done.
    pub force: bool,
}

/// What [`bake_tile`] did.
#[derive(Debug)]
pub enum TileOutcome {
    /// Baked and written to `path`.
    Baked { path: PathBuf, header: TileHeader },
    /// Its file was already there, of this plan, and whole: nothing done.
    AlreadyDone { path: PathBuf, header: TileHeader },
}

/// The lock file of tile `index` in `dir`.
pub fn lock_path(dir: &Path, index: u32) -> PathBuf {
    dir.join(format!(".tile-{index:05}.lock"))
}

/// The error of a write to `path` that failed.
fn write_error(path: &Path, source: std::io::Error) -> TileError {
    crate::io::OutputError::Write(crate::io::WriteError {
        path: path.to_path_buf(),
        source,
    })
    .into()
}

/// Takes tile `index`'s lock in `dir` (an advisory lock the kernel drops when the process
/// dies, so a killed task never leaves a tile locked), or says who holds it.
pub(crate) fn lock(dir: &Path, index: u32) -> Result<std::fs::File, TileError> {
    let path = lock_path(dir, index);
    let f = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&path)
        .map_err(|e| write_error(&path, e))?;
    match f.try_lock() {
        Ok(()) => Ok(f),
        Err(std::fs::TryLockError::WouldBlock) => Err(TileError::Busy { index, lock: path }),
        Err(std::fs::TryLockError::Error(e)) => Err(write_error(&path, e)),
    }
}

/// What a tile's file in a folder holds.
pub(crate) enum TileRead {
    /// Whole, of the plan and of the tile.
    Done(Box<TileFile>),
    Missing,
    /// A file the merge cannot take, and why.
    Stale(String),
}

/// Reads tile `index`'s file in `dir`, once: of another plan or another tile, cut short or
/// damaged, it is stale.
pub(crate) fn read_tile(plan: &TilePlan, dir: &Path, index: u32) -> TileRead {
    let path = tile_path(dir, index);
    let bytes = match std::fs::read(&path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return TileRead::Missing,
        Err(e) => return TileRead::Stale(format!("cannot read {} ({e})", path.display())),
    };
    let header = match TileFile::header_of(&path, &bytes) {
        Ok(h) => h,
        Err(e) => return TileRead::Stale(e.to_string()),
    };
    if header.plan_hash != plan.hash {
        return TileRead::Stale(format!(
            "{} is of another plan ({}, not {})",
            path.display(),
            &header.plan_hash[..header.plan_hash.len().min(12)],
            plan.short_hash()
        ));
    }
    if header.index != index {
        return TileRead::Stale(format!("{} holds tile {}", path.display(), header.index));
    }
    match TileFile::with_header(&path, &bytes, header) {
        Ok(f) => TileRead::Done(Box::new(f)),
        Err(e) => TileRead::Stale(e.to_string()),
    }
}

/// Bakes tile `index` of `plan` with `method` (the plan's, as the caller built it from
/// `plan.method`) into its file in `how.dir`: a no-op when that file is done, unless forced.
pub fn bake_tile(
    plan: &TilePlan,
    index: u64,
    method: &dyn PlacementMethod,
    how: &TileBake,
    progress: &Progress,
) -> Result<TileOutcome, TileError> {
    let t0 = Instant::now();
    let tile = *plan.tile(index)?;
    std::fs::create_dir_all(how.dir).map_err(|e| write_error(how.dir, e))?;
    let _lock = lock(how.dir, tile.index)?;
    let path = tile_path(how.dir, tile.index);
    if !how.force
        && let TileRead::Done(f) = read_tile(plan, how.dir, tile.index)
    {
        return Ok(TileOutcome::AlreadyDone {
            path,
            header: f.header,
        });
    }
    plan.check_inputs(how.scene)?;
    let o = plan.options(how.scene);
    let target = o.target.target().unwrap_or(default_target(method));
    check_method(method, target)?;
    // The merge measures the whole; a tile's own error would be measured in its box only.
    let mut job = BakeJob {
        target,
        evaluate: false,
        ..o.job()?
    };
    job.chain.window = Some(tile.halo);
    let level = o.scene.source()?.load(o.backend.backend, progress)?;
    let whole = whole_lattice(&level.scene, &job.chain)?;
    if whole != plan.lattice {
        return Err(TileError::LatticeChanged {
            planned: format!("{:?}", plan.lattice),
            now: format!("{whole:?}"),
        });
    }
    let opened = level.open(o.backend.backend, progress)?;
    let tracer = level.tracer();
    let mut header = TileHeader {
        plan_hash: plan.hash.clone(),
        index: tile.index,
        core: tile.core,
        halo: tile.halo,
        method: method.name().to_string(),
        backend: opened.backend().name(),
        core_counts: ClassCounts::default(),
        halo_free: 0,
        probes: 0,
        probes_at_target: 0,
        ranked: false,
        empty: None,
        timings: StageTimes {
            import_s: level.import_s,
            bvh_s: level.bvh_s,
            ..StageTimes::default()
        },
        peak_rss_bytes: 0,
        skipped: Vec::new(),
        payload_bytes: 0,
        payload_sha256: String::new(),
    };
    let (mut positions, mut sh, mut scores, mut lattice_index) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (mut rank, mut removal_cost) = (Vec::new(), Vec::new());
    let needs = needs_of(&[method], target);
    match prepare(&tracer, opened.backend(), &job, needs, progress) {
        // A tile inside solid ground, beyond the reach, or that no light reaches keeps no
        // probe (a single bake would refuse such a level; a tile of one is part of a world).
        Err(JobError::Chain(
            e @ (ChainError::TooFewCandidates { .. }
            | ChainError::NothingReachable { .. }
            | ChainError::Unlit { .. }),
        )) => header.empty = Some(e.to_string()),
        Err(e) => return Err(e.into()),
        Ok(p) => {
            let set = &p.set;
            let classes: Vec<CandidateClass> = (0..set.classes.len())
                .filter(|i| tile.core.contains(set.window.outer(set.lattice.coords(*i))))
                .map(|i| set.classes[i])
                .collect();
            header.core_counts = ClassCounts::from_classes(&classes);
            header.halo_free = p.positions.len();
            header.skipped = p.skipped.clone();
            // Under R_t, removals ranked around the tile's own count, so that the merge can
            // give probes to the tiles whose light needs them (the count is the world's).
            let ranked = match target {
                JobTarget::Rt(rt) => {
                    lpnn_core::select::keep_count(rt, p.positions.len()).map_or(0, ranked_removals)
                }
                _ => 0,
            };
            match place_ranked(&tracer, &p, method, target, job.cost, job.seed, ranked) {
                Err(e @ JobError::TooFewProbes { .. }) => header.empty = Some(e.to_string()),
                Err(e) => return Err(e.into()),
                Ok(out) => {
                    // The bake's stages; the tile's own tetrahedra are not its output.
                    header.timings = StageTimes {
                        tetrahedralize_s: 0.0,
                        ..out.layout.provenance.timings
                    };
                    header.timings.import_s = level.import_s;
                    header.timings.bvh_s = level.bvh_s;
                    // The core's probes at the target and, ranked, those removed last before
                    // it: (free index, score, rank, cost).
                    let pl = &out.placement;
                    let mut offered: Vec<(usize, f32, u32, f64)> = pl
                        .kept
                        .iter()
                        .enumerate()
                        .map(|(k, i)| {
                            (
                                *i as usize,
                                pl.scores.get(k).copied().unwrap_or(0.0),
                                NOT_RANKED,
                                0.0,
                            )
                        })
                        .collect();
                    if let Some(r) = &pl.ranking {
                        // Costs summed over the halo box's free cells (see TileFile).
                        let cells = p.positions.len() as f64;
                        let at: std::collections::HashMap<u32, usize> =
                            pl.kept.iter().enumerate().map(|(k, i)| (*i, k)).collect();
                        for (j, m) in r.removals.iter().enumerate() {
                            let entry = (m.index as usize, m.score, j as u32, m.cost * cells);
                            match at.get(&m.index) {
                                Some(k) => offered[*k] = entry,
                                None => offered.push(entry),
                            }
                        }
                        header.ranked = true;
                    }
                    let in_core = |free: usize| {
                        let g = p.set.whole_index(p.free[free]);
                        tile.core
                            .contains(plan.lattice.coords(g))
                            .then_some(g as u64)
                    };
                    let mut core: Vec<(u64, (usize, f32, u32, f64))> = offered
                        .into_iter()
                        .filter_map(|o| in_core(o.0).map(|g| (g, o)))
                        .collect();
                    core.sort_unstable_by_key(|(g, _)| *g);
                    header.probes_at_target = pl
                        .kept
                        .iter()
                        .filter(|i| in_core(**i as usize).is_some())
                        .count();
                    for (g, (free, score, r, c)) in core {
                        positions.push(p.positions[free]);
                        sh.push(p.sh[free]);
                        scores.push(score);
                        lattice_index.push(g);
                        rank.push(r);
                        removal_cost.push(c);
                    }
                    // The probes offered baked again, as a single bake bakes those it keeps
                    // (the same streams: the same bits for the same probe).
                    if let Some(samples) = job.final_samples {
                        let t = std::time::Instant::now();
                        let fb = FinalBake {
                            tracers: &[&tracer],
                            backend: opened.backend(),
                            samples,
                        };
                        sh = fb
                            .bake(&positions, &lattice_index, &p.chain, progress)
                            .map_err(JobError::Chain)?
                            .remove(0);
                        header.timings.final_bake_s = t.elapsed().as_secs_f64();
                    }
                }
            }
        }
    }
    crate::job::level::warn_fell_back(&opened, progress);
    header.timings.total_s = t0.elapsed().as_secs_f64();
    header.peak_rss_bytes = peak_rss_bytes();
    let file = TileFile {
        header,
        positions,
        sh,
        scores,
        lattice_index,
        rank,
        removal_cost,
    };
    let (bytes, header) = file.encode();
    crate::io::write_atomic(&path, &bytes)?;
    Ok(TileOutcome::Baked { path, header })
}

/// The share of a tile's own count that it ranks on each side of it
/// ([`PlacementInput::ranked`](lpnn_core::placement::PlacementInput)): the merge can give a
/// tile up to this share more or fewer probes than its own count (less more where the
/// polish's pool is smaller). Measured on the seam study's 4 x 4 tilings (docs/tiles.md): 0.25 and 0.5
/// gave the same errors (within 0.2%), and 0.5 cost 20 to 30% more tile compute, 0.25 under 10%
/// (the polish decimates further).
pub const RANKED_SHARE: f64 = 0.25;

/// How many removals a tile whose own count is `keep` ranks on each side of it.
pub fn ranked_removals(keep: usize) -> usize {
    (RANKED_SHARE * keep as f64).ceil() as usize
}

/// The process's peak resident memory, bytes (Linux `VmHWM`; 0 elsewhere).
pub fn peak_rss_bytes() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("VmHWM:"))
                .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
        })
        .map_or(0, |kb| kb * 1024)
}

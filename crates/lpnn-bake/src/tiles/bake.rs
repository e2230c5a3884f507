//! One tile of a plan, baked: `lpnn tiles bake`.

use crate::chain::{ChainError, whole_lattice};
use crate::job::{BakeJob, JobError, JobTarget, check_method, needs_of, place, prepare};
use crate::tiles::file::{TileFile, TileHeader, tile_path};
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

/// Takes tile `index`'s lock in `dir` (an advisory lock the kernel drops when the process
/// dies, so a killed task never leaves a tile locked), or says who holds it.
pub(crate) fn lock(dir: &Path, index: u32) -> Result<std::fs::File, TileError> {
    let path = lock_path(dir, index);
    let write = |source| {
        crate::io::OutputError::Write(crate::io::WriteError {
            path: path.clone(),
            source,
        })
    };
    let f = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&path)
        .map_err(write)?;
    match f.try_lock() {
        Ok(()) => Ok(f),
        Err(std::fs::TryLockError::WouldBlock) => Err(TileError::Busy { index, lock: path }),
        Err(std::fs::TryLockError::Error(e)) => Err(write(e).into()),
    }
}

/// The tile's file in `dir` if it is whole and of `plan`.
pub(crate) fn done(plan: &TilePlan, dir: &Path, index: u32) -> Result<TileHeader, String> {
    let path = tile_path(dir, index);
    let bytes = std::fs::read(&path).map_err(|e| match e.kind() {
        std::io::ErrorKind::NotFound => "missing".to_string(),
        _ => format!("cannot read {} ({e})", path.display()),
    })?;
    let header = TileFile::header_of(&path, &bytes).map_err(|e| e.to_string())?;
    if header.plan_hash != plan.hash {
        return Err(format!(
            "{} is of another plan ({}, not {})",
            path.display(),
            &header.plan_hash[..header.plan_hash.len().min(12)],
            plan.short_hash()
        ));
    }
    if header.index != index {
        return Err(format!("{} holds tile {}", path.display(), header.index));
    }
    TileFile::from_bytes(&path, &bytes).map_err(|e| e.to_string())?;
    Ok(header)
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
    std::fs::create_dir_all(how.dir).map_err(|source| {
        crate::io::OutputError::Write(crate::io::WriteError {
            path: how.dir.to_path_buf(),
            source,
        })
    })?;
    let _lock = lock(how.dir, tile.index)?;
    let path = tile_path(how.dir, tile.index);
    if !how.force
        && let Ok(header) = done(plan, how.dir, tile.index)
    {
        return Ok(TileOutcome::AlreadyDone { path, header });
    }
    plan.check_inputs(how.scene)?;
    let o = plan.options(how.scene);
    let mut chain = o.lattice.chain(&o.scene)?;
    chain.window = Some(tile.halo);
    let eval = o.eval.settings(chain.radiance.samples, &o.scene)?;
    let target = o.target.target().unwrap_or(if method.keeps_all() {
        JobTarget::Rt(0.0)
    } else {
        JobTarget::Rt(0.5)
    });
    check_method(method, target)?;
    // The merge measures the whole; a tile's own error would be measured in its box only.
    let job = BakeJob {
        chain,
        target,
        eval,
        evaluate: false,
        cost: o.cost,
        seed: o.scene.seed,
        leak_weight: o.leak_weight()?,
    };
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
    let mut file = TileFile {
        header: header.clone(),
        positions: Vec::new(),
        sh: Vec::new(),
        scores: Vec::new(),
        lattice_index: Vec::new(),
    };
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
            match place(&tracer, &p, method, target, job.cost, job.seed) {
                Err(e @ JobError::TooFewProbes { .. }) => header.empty = Some(e.to_string()),
                Err(e) => return Err(e.into()),
                Ok(out) => {
                    let t = &out.layout.provenance.timings;
                    header.timings = StageTimes {
                        tetrahedralize_s: 0.0,
                        total_s: 0.0,
                        ..*t
                    };
                    header.timings.import_s = level.import_s;
                    header.timings.bvh_s = level.bvh_s;
                    // The core's probes, in lattice order.
                    let mut kept: Vec<(u64, usize)> = out
                        .lattice_index
                        .iter()
                        .enumerate()
                        .filter(|(_, g)| tile.core.contains(plan.lattice.coords(**g)))
                        .map(|(k, g)| (*g as u64, k))
                        .collect();
                    kept.sort_unstable();
                    for (g, k) in kept {
                        let free = out.placement.kept[k] as usize;
                        file.positions.push(p.positions[free]);
                        file.sh.push(p.sh[free]);
                        file.scores
                            .push(out.placement.scores.get(k).copied().unwrap_or(0.0));
                        file.lattice_index.push(g);
                    }
                }
            }
        }
    }
    crate::job::level::warn_fell_back(&opened, progress);
    header.timings.total_s = t0.elapsed().as_secs_f64();
    header.peak_rss_bytes = peak_rss_bytes();
    file.header = header;
    let bytes = file.to_bytes();
    crate::io::write_atomic(&path, &bytes)?;
    let header = TileFile::header_of(&path, &bytes)?;
    Ok(TileOutcome::Baked { path, header })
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

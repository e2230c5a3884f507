//! Tiled bakes: a world larger than one machine, baked as an array job of tiles and merged
//! into one layout.
//!
//! ```no_run
//! use lpnn_bake::job::options::BakeOptions;
//! use lpnn_bake::tiles::{self, PlanRequest, Split, TileBake};
//! use lpnn_core::progress::Progress;
//!
//! let mut options = BakeOptions::default();
//! options.scene.scene = "town.glb".into();
//! options.lattice.spacing = Some(1.0);
//! let request = PlanRequest {
//!     split: Split::Tiles([4, 4, 1]),
//!     halo: None,
//!     method: serde_json::json!({"method": "greedy"}),
//!     method_inputs: vec![],
//! };
//! let quiet = Progress::quiet();
//! let plan = tiles::plan(&options, &request, &quiet)?;
//! let dir = std::path::Path::new("tiles");
//! for tile in &plan.tiles {
//!     // One array task each (Slurm, Kubernetes), in any order, on any machine.
//!     let bake = TileBake { dir, scene: None, force: false };
//!     tiles::bake_tile(&plan, tile.index.into(), &lpnn_core::placement::greedy::Greedy, &bake, &quiet)?;
//! }
//! let merged = tiles::merge(&plan, dir, &tiles::MergeOptions::default(), &quiet)?;
//! std::fs::write("layout.json", merged.layout.to_json())?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! How it divides the work, and why the seams stay small:
//! - [`plan()`] splits the whole candidate lattice (the one a single bake makes) along its
//!   cells into tiles, each a core box and a halo box around it ([`plan::default_halo`]).
//! - [`bake_tile`] traces against the whole scene (light crosses tiles; the BVH of a large
//!   level fits in memory, it is the candidates and their bake that grow), but classifies,
//!   bakes and scores only the halo box's candidates, from the random streams a single bake
//!   gives them ([`crate::chain::ChainSettings::window`]): a candidate's SH is the single
//!   bake's, bit for bit. It places at the plan's R_t over the halo box and keeps the probes
//!   in its core; the halo is context only. Decimating methods (greedy, the polish) also rank
//!   the removals around the tile's own count, with what each cost. Its file ([`mod@file`]) is
//!   written atomically, under a lock that the kernel releases when the task dies, and
//!   carries the plan's hash.
//! - [`merge()`] refuses missing tiles and tiles of another plan, listing them, then keeps the
//!   count a single bake keeps, shared among the tiles by those costs ([`share`]: alone, each
//!   tile would keep its own share of probes where the light asks for more or fewer), puts
//!   the tiles' probes in tile order, tetrahedralizes them once, and can measure the whole.
//!
//! Memory: a task holds the scene and its BVH (all of it) plus its halo box's candidates (SH,
//! features, evaluation points); the merge holds every probe and one tetrahedralization, and
//! with `eval` the scene and BVH again.

pub mod bake;
pub mod file;
pub mod merge;
pub mod plan;
pub mod share;

pub use bake::{TileBake, TileOutcome, bake_tile};
pub use file::{TileFile, TileHeader, tile_path};
pub use merge::{MergeOptions, Merged, TileState, merge, status};
pub use plan::{PlanRequest, Split, Tile, TilePlan, plan};

use std::path::PathBuf;

/// Why a tiled bake's step cannot run.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TileError {
    #[error(
        "a budget ({0} probes) cannot be shared between tiles before their candidates are known: give --rt or --max-error"
    )]
    Budget(usize),
    #[error(
        "--scenarios {}: a tiled bake places for one lighting; bake lighting scenarios with lpnn bake",
        .0.display()
    )]
    Scenarios(std::path::PathBuf),
    #[error(
        "--surface-candidates: a tiled bake places on the lattice alone; bake candidates beside surfaces with lpnn bake"
    )]
    SurfaceCandidates,
    #[error(
        "--lattice-twins: a tile's twins would stop at its window; bake with lattice twins with lpnn bake"
    )]
    LatticeTwins,
    #[error("{0}")]
    Split(String),
    #[error("{}: {why}", path.display())]
    Plan { path: PathBuf, why: String },
    #[error("{}: cannot read", path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}", path.display())]
    Input {
        path: PathBuf,
        #[source]
        source: lpnn_core::files::InputError,
    },
    #[error(
        "{}: changed since the plan (SHA-256 {now}, planned {planned}): plan again for this scene",
        path.display()
    )]
    SceneChanged {
        path: PathBuf,
        planned: String,
        now: String,
    },
    #[error("the scene's lattice is not the plan's ({now}, planned {planned}): plan again")]
    LatticeChanged { planned: String, now: String },
    #[error("tile {index} is not in the plan: its tiles are 0 to {}", .tiles.saturating_sub(1))]
    Index { index: u64, tiles: usize },
    #[error(
        "no tile index: give --index, or run as a Kubernetes Indexed Job (JOB_COMPLETION_INDEX) or a Slurm array task (SLURM_ARRAY_TASK_ID)"
    )]
    NoIndex,
    #[error("{var}={value:?} is not a tile index (a whole number from 0)")]
    BadIndex { var: &'static str, value: String },
    #[error(
        "tile {index} is being baked by another task ({} is locked); wait for it, or stop it first",
        lock.display()
    )]
    Busy { index: u32, lock: PathBuf },
    #[error("{}: {why}", path.display())]
    TileFile { path: PathBuf, why: String },
    #[error("{}", not_ready(.missing, .stale))]
    NotReady {
        missing: Vec<u32>,
        stale: Vec<(u32, String)>,
    },
    #[error(transparent)]
    Write(#[from] crate::io::OutputError),
    #[error(transparent)]
    Options(Box<crate::job::options::OptionError>),
    #[error(transparent)]
    Level(Box<crate::job::level::LevelError>),
    #[error(transparent)]
    Open(#[from] crate::backend::open::OpenError),
    #[error(transparent)]
    Job(#[from] crate::job::JobError),
}

/// "tiles 1, 3 missing; tile 2: of another plan (...)".
fn not_ready(missing: &[u32], stale: &[(u32, String)]) -> String {
    let mut parts = Vec::new();
    if !missing.is_empty() {
        let ids: Vec<String> = missing.iter().map(u32::to_string).collect();
        let s = if missing.len() == 1 { "" } else { "s" };
        parts.push(format!("tile{s} {} missing", ids.join(", ")));
    }
    for (i, why) in stale {
        parts.push(format!("tile {i}: {why}"));
    }
    format!("cannot merge: {}", parts.join("; "))
}

/// The tile index a task runs: `given`, else `JOB_COMPLETION_INDEX` (a Kubernetes Indexed
/// Job), else `SLURM_ARRAY_TASK_ID` (a Slurm array task), else [`TileError::NoIndex`].
pub fn task_index(given: Option<u64>) -> Result<u64, TileError> {
    if let Some(i) = given {
        return Ok(i);
    }
    for var in ["JOB_COMPLETION_INDEX", "SLURM_ARRAY_TASK_ID"] {
        if let Ok(value) = std::env::var(var) {
            return value
                .trim()
                .parse()
                .map_err(|_| TileError::BadIndex { var, value });
        }
    }
    Err(TileError::NoIndex)
}

//! The plan of a tiled bake: the settings, the scene's hash and the tiles, each a core box of
//! the candidate lattice and a halo box around it.
//!
//! The lattice is the one a single bake of the same settings makes ([`whole_lattice`]); tiles
//! split it along its cells, as evenly as the cells divide: `--tiles X,Y,Z` parts per axis,
//! or `--tile-size M` metres at most per tile and axis. Tiles are numbered x fastest, then y,
//! then z. A plan names its scene by an absolute path and records the SHA-256 of every file
//! the bake reads (the glTF, its buffers and images, the environment map, the model), so that
//! a tile of a changed scene is refused; its own hash (SHA-256 of its JSON with `hash` empty)
//! is carried by every tile file.

use crate::chain::{ChainError, whole_lattice};
use crate::job::level::LevelError;
use crate::job::options::{BakeOptions, OptionError};
use crate::tiles::TileError;
use glam::UVec3;
use lpnn_core::candidates::{CellBox, Lattice};
use lpnn_core::progress::Progress;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

/// `format` of a plan file.
pub const PLAN_FORMAT: &str = "lpnn-tile-plan";
/// Its version: a plan of another version is refused, not guessed at.
pub const PLAN_VERSION: u32 = 1;
/// Most tiles a plan may hold.
pub const MAX_TILES: usize = 100_000;

/// How the lattice is split.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Split {
    /// Parts along x, y, z.
    Tiles([u32; 3]),
    /// At most this many metres of lattice per tile and axis.
    TileSize(f64),
}

/// One tile: the candidates it keeps probes of (`core`) and those it bakes as context
/// (`halo`, which holds the core): features, placement and evaluation points near the core's
/// border see what a single bake sees there.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Tile {
    pub index: u32,
    pub core: CellBox,
    pub halo: CellBox,
}

/// A file the bake reads, hashed.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct InputHash {
    pub path: PathBuf,
    pub bytes: u64,
    pub sha256: String,
}

/// A tiled bake's plan (`lpnn tiles plan`), as its JSON file holds it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TilePlan {
    pub format: String,
    pub version: u32,
    /// The lpnn that planned it: tiles are baked and merged by the same version.
    pub lpnn: String,
    /// Every scene, lattice, target and evaluation option, as `lpnn bake` takes them; the
    /// scene's path absolute.
    pub bake: BakeOptions,
    /// The placement method as the caller named it (for the `lpnn` binary,
    /// `lpnn_score::MethodOptions`): the library carries and hashes it.
    pub method: serde_json::Value,
    /// Every file the bake reads, with its SHA-256; `scene_sha256` hashes them together.
    pub inputs: Vec<InputHash>,
    pub scene_sha256: String,
    /// The whole candidate lattice, in the scene's local frame (metres), and the world
    /// position of that frame's origin.
    pub lattice: Lattice,
    pub origin: [f64; 3],
    pub split: Split,
    /// Tiles along x, y, z.
    pub counts: [u32; 3],
    /// Halo width, lattice cells on each side of a core.
    pub halo: u32,
    pub tiles: Vec<Tile>,
    /// SHA-256 of this plan's JSON with `hash` empty.
    pub hash: String,
}

/// What [`plan`] takes besides the bake's options.
#[derive(Clone, Debug, PartialEq)]
pub struct PlanRequest {
    pub split: Split,
    /// Halo cells; [`default_halo`] when `None`.
    pub halo: Option<u32>,
    /// The method, as the caller names it (recorded and hashed).
    pub method: serde_json::Value,
    /// Files the method reads (a model), hashed with the scene's.
    pub method_inputs: Vec<PathBuf>,
}

/// Cells of a lattice of `spacing` metres that a candidate's features read around it: the SH
/// field up to `feature_reach` metres away (the variance and normal radii, 1 m by default),
/// plus one cell for the trilinear lookup. Core candidates this far from a halo's outer face
/// get the single bake's features, bit for bit.
pub fn feature_halo(spacing: f32, feature_reach: f32) -> u32 {
    (feature_reach / spacing).ceil().max(0.0) as u32 + 1
}

/// Cells a default halo adds past the features' reach (at least 3 of that), for placement: the
/// spread selection's suppression radius and the polish's tetrahedra span two to three cells
/// at R_t 0.5 to 0.9, and the polish's evaluation points near the halo's outer face, served
/// by probes the tile cannot see beyond it, pull probes towards that face. Measured
/// (docs/tiles.md): with 3 more cells the merged layouts came within 1.05x of the single
/// machine's in 15 of 16 rows against 14 without, at a halo overhead of 1.09x on the 1 km town
/// (1.04x without).
pub const PLACEMENT_CELLS: u32 = 3;

/// The halo a lattice of `spacing` metres gets by default: [`feature_halo`], at least 3, plus
/// [`PLACEMENT_CELLS`].
pub fn default_halo(spacing: f32, feature_reach: f32) -> u32 {
    feature_halo(spacing, feature_reach).max(3) + PLACEMENT_CELLS
}

/// Plans a tiled bake of `options` (the scene is imported to find its lattice; nothing is
/// baked).
pub fn plan(
    options: &BakeOptions,
    request: &PlanRequest,
    progress: &Progress,
) -> Result<TilePlan, TileError> {
    if let Some(f) = &options.scene.scenarios {
        return Err(TileError::Scenarios(f.clone()));
    }
    if let Some(b) = options.target.budget {
        return Err(TileError::Budget(b));
    }
    if options.lattice.surface_candidates.is_some() {
        return Err(TileError::SurfaceCandidates);
    }
    if options.lattice_twins {
        return Err(TileError::LatticeTwins);
    }
    let mut bake = options.clone();
    bake.scene.scene = absolute(&options.scene.scene)?;
    if let Some(p) = &bake.scene.env {
        bake.scene.env = Some(absolute(p)?);
    }
    // Every option checked before the import, as a tile will check them.
    let chain = bake.job()?.chain;
    let source = bake.scene.source()?;
    let (scene, _sky) = source.import(progress)?;
    let lattice = whole_lattice(&scene, &chain)?;
    let counts = match request.split {
        Split::Tiles(n) => {
            if let Some(k) = (0..3).find(|k| n[*k] == 0 || n[*k] > lattice.dims[*k]) {
                return Err(TileError::Split(format!(
                    "{} tiles along {}: the lattice has {} cells there (spacing {} m); give 1 to {}",
                    n[k],
                    ["x", "y", "z"][k],
                    lattice.dims[k],
                    lattice.spacing,
                    lattice.dims[k]
                )));
            }
            n
        }
        Split::TileSize(m) => {
            if !(m.is_finite() && m > 0.0) {
                return Err(TileError::Split(format!(
                    "a tile size of {m} m: give a positive number of metres"
                )));
            }
            let cells = (m / lattice.spacing as f64).floor().max(1.0);
            lattice
                .dims
                .to_array()
                .map(|d| (d as f64 / cells).ceil().max(1.0) as u32)
        }
    };
    let total = counts.iter().map(|c| *c as usize).product::<usize>();
    if total > MAX_TILES {
        return Err(TileError::Split(format!(
            "{total} tiles is over the limit of {MAX_TILES}; give larger tiles"
        )));
    }
    let f = &chain.features;
    let halo = request
        .halo
        .unwrap_or_else(|| default_halo(lattice.spacing, f.variance_radius.max(f.normal_radius)));
    let tiles = split(lattice.dims, counts, halo);
    let mut inputs = Vec::new();
    for p in source.files_read().iter().chain(&request.method_inputs) {
        inputs.push(hash_input(p)?);
    }
    let mut plan = TilePlan {
        format: PLAN_FORMAT.into(),
        version: PLAN_VERSION,
        lpnn: env!("CARGO_PKG_VERSION").into(),
        bake,
        method: request.method.clone(),
        scene_sha256: combined(&inputs),
        inputs,
        lattice,
        origin: scene.origin.to_array(),
        split: request.split,
        counts,
        halo,
        tiles,
        hash: String::new(),
    };
    plan.hash = plan.content_hash();
    Ok(plan)
}

/// `dims` cut into `counts` parts per axis (part `j` of `n` over `d` cells starts at
/// `j d / n`), each core grown by `halo` cells within the lattice; x fastest.
pub fn split(dims: UVec3, counts: [u32; 3], halo: u32) -> Vec<Tile> {
    let cut = |k: usize, j: u32| (j as u64 * dims[k] as u64 / counts[k] as u64) as u32;
    let mut out = Vec::new();
    for z in 0..counts[2] {
        for y in 0..counts[1] {
            for x in 0..counts[0] {
                let at = [x, y, z];
                let core = CellBox {
                    lo: [0, 1, 2].map(|k| cut(k, at[k])),
                    hi: [0, 1, 2].map(|k| cut(k, at[k] + 1)),
                };
                out.push(Tile {
                    index: out.len() as u32,
                    core,
                    halo: core.grown(halo, dims),
                });
            }
        }
    }
    out
}

/// `p` made absolute (against the working folder), so that a task started elsewhere finds it.
fn absolute(p: &Path) -> Result<PathBuf, TileError> {
    std::path::absolute(p).map_err(|source| TileError::Read {
        path: p.to_path_buf(),
        source,
    })
}

/// The SHA-256 of the file at `p`, read in pieces (a scene's buffers can be gigabytes).
pub fn hash_input(p: &Path) -> Result<InputHash, TileError> {
    let read = |source| TileError::Read {
        path: p.to_path_buf(),
        source,
    };
    let mut f = std::fs::File::open(p).map_err(read)?;
    let mut h = Sha256::new();
    let bytes = std::io::copy(&mut f, &mut h).map_err(read)?;
    Ok(InputHash {
        path: p.to_path_buf(),
        bytes,
        sha256: hex(&h.finalize()),
    })
}

/// One hash of the inputs' hashes, in order.
fn combined(inputs: &[InputHash]) -> String {
    let mut h = Sha256::new();
    for i in inputs {
        h.update(i.sha256.as_bytes());
    }
    hex(&h.finalize())
}

pub(crate) fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

impl TilePlan {
    /// SHA-256 of the plan's JSON with `hash` empty.
    pub fn content_hash(&self) -> String {
        let blank = TilePlan {
            hash: String::new(),
            ..self.clone()
        };
        let json = serde_json::to_vec(&blank).expect("a plan serializes");
        hex(&Sha256::digest(&json))
    }

    /// The plan as its file holds it.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a plan serializes") + "\n"
    }

    /// Reads a plan file, refusing one of another format or version, or whose content does
    /// not match its hash (edited or damaged).
    pub fn read(path: &Path) -> Result<TilePlan, TileError> {
        let bytes =
            lpnn_core::files::read_input(path, 1 << 30).map_err(|source| TileError::Input {
                path: path.to_path_buf(),
                source,
            })?;
        let bad = |why: String| TileError::Plan {
            path: path.to_path_buf(),
            why,
        };
        let v: serde_json::Value =
            serde_json::from_slice(&bytes).map_err(|e| bad(format!("not JSON ({e})")))?;
        let (format, version) = (v["format"].as_str(), v["version"].as_u64());
        if format != Some(PLAN_FORMAT) || version != Some(PLAN_VERSION as u64) {
            return Err(bad(format!(
                "format {format:?} version {version:?} is not {PLAN_FORMAT} version {PLAN_VERSION}"
            )));
        }
        let lpnn = v["lpnn"].as_str().unwrap_or("?");
        if lpnn != env!("CARGO_PKG_VERSION") {
            return Err(bad(format!(
                "planned by lpnn {lpnn}; this is lpnn {}: plan again with this version (tiles of two versions do not merge)",
                env!("CARGO_PKG_VERSION")
            )));
        }
        let plan: TilePlan =
            serde_json::from_value(v).map_err(|e| bad(format!("not a tile plan ({e})")))?;
        let h = plan.content_hash();
        if h != plan.hash {
            return Err(bad(format!(
                "its content hashes to {h}, not to the {} it records: the file was edited or damaged; plan again",
                plan.hash
            )));
        }
        Ok(plan)
    }

    /// The tile of `index`, or an error naming the range.
    pub fn tile(&self, index: u64) -> Result<&Tile, TileError> {
        self.tiles
            .get(usize::try_from(index).unwrap_or(usize::MAX))
            .ok_or(TileError::Index {
                index,
                tiles: self.tiles.len(),
            })
    }

    /// The plan's first 12 hex digits, as messages and file names show it.
    pub fn short_hash(&self) -> &str {
        &self.hash[..self.hash.len().min(12)]
    }

    /// Checks that the scene files are those planned (sizes, then SHA-256), with the scene
    /// read at `scene` when given (a task that sees the files under another path).
    pub fn check_inputs(&self, scene: Option<&Path>) -> Result<(), TileError> {
        for (k, want) in self.inputs.iter().enumerate() {
            let path = self.input_path(k, scene);
            let got = hash_input(&path)?;
            if got.bytes != want.bytes || got.sha256 != want.sha256 {
                return Err(TileError::SceneChanged {
                    path,
                    planned: want.sha256.clone(),
                    now: got.sha256,
                });
            }
        }
        Ok(())
    }

    /// Where input `k` is read: its planned path, or, when the scene is given elsewhere, the
    /// same path relative to the scene's folder.
    pub fn input_path(&self, k: usize, scene: Option<&Path>) -> PathBuf {
        let planned = &self.inputs[k].path;
        match scene {
            None => planned.clone(),
            Some(s) if k == 0 => s.to_path_buf(),
            Some(s) => {
                let from = self.bake.scene.scene.parent().unwrap_or(Path::new(""));
                match planned.strip_prefix(from) {
                    Ok(rel) => s.parent().unwrap_or(Path::new("")).join(rel),
                    Err(_) => planned.clone(),
                }
            }
        }
    }

    /// The bake's options with the scene at `scene` when given.
    pub fn options(&self, scene: Option<&Path>) -> BakeOptions {
        let mut o = self.bake.clone();
        if let Some(s) = scene {
            o.scene.scene = s.to_path_buf();
        }
        o
    }
}

impl From<LevelError> for TileError {
    fn from(e: LevelError) -> TileError {
        TileError::Level(Box::new(e))
    }
}

impl From<OptionError> for TileError {
    fn from(e: OptionError) -> TileError {
        TileError::Options(Box::new(e))
    }
}

impl From<ChainError> for TileError {
    fn from(e: ChainError) -> TileError {
        TileError::Options(Box::new(OptionError::Chain(e)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tiles_cover_the_lattice_once_and_halos_hold_their_cores() {
        let dims = UVec3::new(10, 7, 3);
        let tiles = split(dims, [3, 2, 1], 2);
        assert_eq!(tiles.len(), 6);
        let mut seen = vec![0u32; 210];
        for t in &tiles {
            for z in 0..dims.z {
                for y in 0..dims.y {
                    for x in 0..dims.x {
                        let c = UVec3::new(x, y, z);
                        if t.core.contains(c) {
                            seen[(x + 10 * (y + 7 * z)) as usize] += 1;
                            assert!(t.halo.contains(c));
                        }
                    }
                }
            }
            assert!(t.halo.within(dims));
        }
        assert!(seen.iter().all(|n| *n == 1));
        assert_eq!(
            tiles[1].core,
            CellBox {
                lo: [3, 0, 0],
                hi: [6, 3, 3]
            }
        );
        assert_eq!(
            tiles[1].halo,
            CellBox {
                lo: [1, 0, 0],
                hi: [8, 5, 3]
            }
        );
        assert_eq!(feature_halo(0.5, 1.0), 3);
        assert_eq!(default_halo(0.5, 1.0), 6);
        assert_eq!(default_halo(2.0, 1.0), 6);
        assert_eq!(default_halo(0.25, 1.0), 8);
    }
}

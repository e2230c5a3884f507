//! A tile's file: what one task of a tiled bake hands to the merge.
//!
//! Little-endian: the 8 bytes `LPNNTILE`, a u32 version (2), a u32 header length, the header
//! (JSON, [`TileHeader`]), then the payload: per probe its world position (3 f64, metres), its
//! SH (27 f32: 9 real SH coefficients, Sloan's order and normalization, each RGB, as
//! `lpnn_core::sh` holds them), its score (f32), its index in the whole lattice (u64), its
//! place in the tile's removal order (u32; [`NOT_RANKED`] for a probe the tile never offers to
//! remove) and the cost of its removal (f64; see [`TileFile::removal_cost`]). The header
//! records the payload's length and SHA-256, the plan's hash and the tile's index: a cut,
//! damaged or foreign file is refused by name, never merged.

use crate::tiles::TileError;
use lpnn_core::candidates::{CellBox, ClassCounts};
use lpnn_core::layout::StageTimes;
use lpnn_core::sh::Sh9Rgb;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

const MAGIC: &[u8; 8] = b"LPNNTILE";
/// The file version this code writes and reads (1: before the removal order).
pub const TILE_VERSION: u32 = 2;
/// Bytes per probe in the payload.
const PROBE_BYTES: usize = 3 * 8 + 27 * 4 + 4 + 8 + 4 + 8;
/// The removal rank of a probe that the merge must keep.
pub const NOT_RANKED: u32 = u32::MAX;

/// What a tile's file says about it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TileHeader {
    /// The plan it was baked for ([`crate::tiles::TilePlan::hash`]).
    pub plan_hash: String,
    pub index: u32,
    pub core: CellBox,
    pub halo: CellBox,
    /// The method's name and the backend that baked it.
    pub method: String,
    pub backend: String,
    /// The classes of the core's candidates (the merged layout's counts add them up).
    pub core_counts: ClassCounts,
    /// Free candidates of the halo box (core included), what the tile placed from.
    pub halo_free: usize,
    /// Probes in the file: the core's at the plan's target, and with a removal order
    /// (`ranked`) also those the tile removed last before reaching it.
    pub probes: usize,
    /// The core's probes at the plan's target, the tile alone.
    pub probes_at_target: usize,
    /// Whether the probes carry a removal order, so that the merge may share the world's count
    /// among the tiles (greedy and the polish under `--rt`).
    pub ranked: bool,
    /// Why the tile keeps no probe, when it keeps none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub empty: Option<String>,
    /// The tile's stages, seconds.
    pub timings: StageTimes,
    /// Peak resident memory of the task, bytes (Linux: `VmHWM`; 0 where unknown).
    pub peak_rss_bytes: u64,
    /// Stages left out, with their reasons.
    pub skipped: Vec<String>,
    pub payload_bytes: u64,
    pub payload_sha256: String,
}

/// A tile's probes (core only, ascending lattice index) and its header.
#[derive(Clone, Debug, PartialEq)]
pub struct TileFile {
    pub header: TileHeader,
    /// World positions, metres.
    pub positions: Vec<glam::DVec3>,
    pub sh: Vec<Sh9Rgb>,
    pub scores: Vec<f32>,
    pub lattice_index: Vec<u64>,
    /// Per probe, its place in the tile's removal order (0 is removed first; [`NOT_RANKED`]:
    /// never offered for removal).
    pub rank: Vec<u32>,
    /// Per ranked probe, the rise of the display error's cost (or the plan's `--cost`) that
    /// its removal made, summed over the tile's halo box: the rise of the mean over its
    /// evaluation points times the box's free candidates, one a cell of free space, so that
    /// costs of tiles of different sizes compare; 0 for an unranked one.
    pub removal_cost: Vec<f64>,
}

/// The file name of tile `index` in an output folder.
pub fn tile_name(index: u32) -> String {
    format!("tile-{index:05}.lpnn-tile")
}

/// The path of tile `index` in `dir`.
pub fn tile_path(dir: &Path, index: u32) -> PathBuf {
    dir.join(tile_name(index))
}

impl TileFile {
    /// The file's bytes.
    pub fn to_bytes(&self) -> Vec<u8> {
        self.encode().0
    }

    /// The file's bytes and the header they hold: its probe count, payload length and hash
    /// are set here.
    pub fn encode(&self) -> (Vec<u8>, TileHeader) {
        let n = self.positions.len();
        let mut payload = Vec::with_capacity(n * PROBE_BYTES);
        for p in &self.positions {
            for c in p.to_array() {
                payload.extend_from_slice(&c.to_le_bytes());
            }
        }
        for s in &self.sh {
            for c in s.coeffs.iter().flatten() {
                payload.extend_from_slice(&c.to_le_bytes());
            }
        }
        for s in &self.scores {
            payload.extend_from_slice(&s.to_le_bytes());
        }
        for i in &self.lattice_index {
            payload.extend_from_slice(&i.to_le_bytes());
        }
        for r in &self.rank {
            payload.extend_from_slice(&r.to_le_bytes());
        }
        for c in &self.removal_cost {
            payload.extend_from_slice(&c.to_le_bytes());
        }
        let header = TileHeader {
            probes: n,
            payload_bytes: payload.len() as u64,
            payload_sha256: crate::tiles::plan::hex(&Sha256::digest(&payload)),
            ..self.header.clone()
        };
        let json = serde_json::to_vec(&header).expect("a tile header serializes");
        let mut out = Vec::with_capacity(16 + json.len() + payload.len());
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&TILE_VERSION.to_le_bytes());
        out.extend_from_slice(&(json.len() as u32).to_le_bytes());
        out.extend_from_slice(&json);
        out.extend_from_slice(&payload);
        (out, header)
    }

    /// Reads a tile file's bytes (`path` names it in errors): a wrong magic or version, a
    /// cut file, a payload that does not hash to its header's, or arrays of the wrong length
    /// are refused.
    pub fn from_bytes(path: &Path, bytes: &[u8]) -> Result<TileFile, TileError> {
        Self::with_header(path, bytes, Self::header_of(path, bytes)?)
    }

    /// [`TileFile::from_bytes`] of a file whose `header` was read already
    /// ([`TileFile::header_of`]).
    pub(crate) fn with_header(
        path: &Path,
        bytes: &[u8],
        header: TileHeader,
    ) -> Result<TileFile, TileError> {
        let bad = |why: String| TileError::TileFile {
            path: path.to_path_buf(),
            why,
        };
        let start = 16 + u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
        let payload = &bytes[start..];
        if payload.len() as u64 != header.payload_bytes {
            return Err(bad(format!(
                "cut short: {} payload bytes of the {} its header records (a task stopped while writing, or a damaged copy)",
                payload.len(),
                header.payload_bytes
            )));
        }
        if crate::tiles::plan::hex(&Sha256::digest(payload)) != header.payload_sha256 {
            return Err(bad("its payload does not match its SHA-256: damaged".into()));
        }
        let n = header.probes;
        if n.checked_mul(PROBE_BYTES) != Some(payload.len()) {
            return Err(bad(format!(
                "{} payload bytes do not hold {n} probes of {PROBE_BYTES} bytes",
                payload.len()
            )));
        }
        // The k-th of an array of N-byte words from `at`.
        fn word<const N: usize>(payload: &[u8], at: usize, k: usize) -> [u8; N] {
            payload[at + N * k..at + N * (k + 1)].try_into().unwrap()
        }
        let f64s = |at: usize, k: usize| f64::from_le_bytes(word(payload, at, k));
        let f32s = |at: usize, k: usize| f32::from_le_bytes(word(payload, at, k));
        let positions = (0..n)
            .map(|i| glam::DVec3::new(f64s(0, 3 * i), f64s(0, 3 * i + 1), f64s(0, 3 * i + 2)))
            .collect();
        let sh_at = 24 * n;
        let sh = (0..n)
            .map(|i| {
                let mut s = Sh9Rgb::ZERO;
                for (c, rgb) in s.coeffs.iter_mut().enumerate() {
                    for (ch, v) in rgb.iter_mut().enumerate() {
                        *v = f32s(sh_at, 27 * i + 3 * c + ch);
                    }
                }
                s
            })
            .collect();
        let scores_at = sh_at + 108 * n;
        let scores = (0..n).map(|i| f32s(scores_at, i)).collect();
        let index_at = scores_at + 4 * n;
        let lattice_index = (0..n)
            .map(|i| u64::from_le_bytes(word(payload, index_at, i)))
            .collect();
        let rank_at = index_at + 8 * n;
        let rank = (0..n)
            .map(|i| u32::from_le_bytes(word(payload, rank_at, i)))
            .collect();
        let cost_at = rank_at + 4 * n;
        let removal_cost = (0..n).map(|i| f64s(cost_at, i)).collect();
        Ok(TileFile {
            header,
            positions,
            sh,
            scores,
            lattice_index,
            rank,
            removal_cost,
        })
    }

    /// The header alone (what `tiles status` reads), the container checked.
    pub fn header_of(path: &Path, bytes: &[u8]) -> Result<TileHeader, TileError> {
        let bad = |why: String| TileError::TileFile {
            path: path.to_path_buf(),
            why,
        };
        if bytes.len() < 16 || &bytes[..8] != MAGIC {
            return Err(bad(format!(
                "not a tile file (it does not begin with {:?}; {} bytes)",
                std::str::from_utf8(MAGIC).unwrap(),
                bytes.len()
            )));
        }
        let version = u32::from_le_bytes(bytes[8..12].try_into().unwrap());
        if version != TILE_VERSION {
            return Err(bad(format!(
                "tile file version {version}, not {TILE_VERSION}"
            )));
        }
        let len = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
        let json = bytes.get(16..16 + len).ok_or_else(|| {
            bad(format!(
                "cut short: {} bytes, its header alone takes {}",
                bytes.len(),
                16 + len
            ))
        })?;
        serde_json::from_slice(json)
            .map_err(|e| bad(format!("its header is not a tile header ({e})")))
    }
}

/// A tile header of `probes` probes for unit tests (a greedy CPU tile of one 4 x 1 x 4 box,
/// ranked).
#[cfg(test)]
pub(crate) fn test_header(probes: usize) -> TileHeader {
    let cell = |hi| CellBox { lo: [0; 3], hi };
    TileHeader {
        plan_hash: String::new(),
        index: 0,
        core: cell([2, 1, 2]),
        halo: cell([4, 1, 4]),
        method: "greedy".into(),
        backend: "cpu".into(),
        core_counts: ClassCounts::default(),
        halo_free: 16,
        probes,
        probes_at_target: probes,
        ranked: true,
        empty: None,
        timings: StageTimes::default(),
        peak_rss_bytes: 0,
        skipped: vec![],
        payload_bytes: 0,
        payload_sha256: String::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tile() -> TileFile {
        let mut sh = Sh9Rgb::ZERO;
        sh.coeffs[4] = [0.5, -1.0, 2.0];
        TileFile {
            header: TileHeader {
                plan_hash: "ab".repeat(32),
                index: 3,
                ..test_header(2)
            },
            positions: vec![glam::DVec3::new(1.0, 2.5, -3.25), glam::DVec3::splat(0.1)],
            sh: vec![sh, Sh9Rgb::ZERO],
            scores: vec![0.25, f32::MIN_POSITIVE],
            lattice_index: vec![7, u64::MAX],
            rank: vec![NOT_RANKED, 0],
            removal_cost: vec![0.0, 1.5e-7],
        }
    }

    #[test]
    fn tile_files_read_back_exactly_and_refuse_damage_by_name() {
        let t = tile();
        let bytes = t.to_bytes();
        let p = Path::new("t/tile-00003.lpnn-tile");
        let back = TileFile::from_bytes(p, &bytes).unwrap();
        assert_eq!(back.positions, t.positions);
        assert_eq!(back.sh, t.sh);
        assert_eq!(back.scores, t.scores);
        assert_eq!(back.lattice_index, t.lattice_index);
        assert_eq!((&back.rank, &back.removal_cost), (&t.rank, &t.removal_cost));
        assert_eq!(back.header.probes, 2);
        let why = |b: &[u8]| TileFile::from_bytes(p, b).unwrap_err().to_string();
        assert!(why(&bytes[..bytes.len() - 1]).contains("cut short"));
        assert!(why(&bytes[..20]).contains("cut short"));
        let mut flipped = bytes.clone();
        *flipped.last_mut().unwrap() ^= 1;
        assert!(why(&flipped).contains("damaged"));
        let mut other = bytes.clone();
        other[8] = 9;
        assert!(why(&other).contains("version 9"));
        let e = why(b"{\"probes\": []}");
        assert!(
            e.starts_with("t/tile-00003.lpnn-tile: not a tile file"),
            "{e}"
        );
        assert_eq!(
            tile_path(Path::new("d"), 12),
            Path::new("d/tile-00012.lpnn-tile")
        );
    }
}

//! Probes read back from a file (a layout or a candidates file), and why a file cannot be read.

use std::path::{Path, PathBuf};

/// Probes read back from a file: world positions and SH, with how they were baked.
#[derive(Clone, Debug, PartialEq)]
pub struct ProbeFile {
    pub positions: Vec<glam::DVec3>,
    pub sh: Vec<lpnn_core::sh::Sh9Rgb>,
    pub samples: u32,
    pub bounces: u32,
    /// World box of the candidate lattice (cell faces), metres.
    pub bounds: (glam::DVec3, glam::DVec3),
    /// The scene the file says it was baked from (its provenance), if it says.
    pub scene: Option<String>,
}

impl ProbeFile {
    /// Why these probes may not belong to the scene at `scene` (world bounds `scene_bounds`,
    /// metres): the provenance names another file, or probes lie outside the bounds by more
    /// than 1% of their size. Such a file still evaluates, but its error means little.
    pub fn mismatches(
        &self,
        scene: &Path,
        scene_bounds: (glam::DVec3, glam::DVec3),
    ) -> Vec<String> {
        let mut out = Vec::new();
        let name = |p: &Path| p.file_name().map(|n| n.to_string_lossy().into_owned());
        if let Some(baked) = &self.scene
            && name(Path::new(baked)) != name(scene)
        {
            out.push(format!("it was baked for {baked}, not {}", scene.display()));
        }
        let (lo, hi) = scene_bounds;
        let margin = (hi - lo) * 0.01;
        let outside = self
            .positions
            .iter()
            .filter(|p| p.cmplt(lo - margin).any() || p.cmpgt(hi + margin).any())
            .count();
        if outside > 0 {
            out.push(format!(
                "{outside} of its {} probes lie outside the bounds of {}",
                self.positions.len(),
                scene.display()
            ));
        }
        out
    }
}

/// A probe file that cannot be read.
#[derive(Debug, thiserror::Error)]
#[error("{}: {part}: {message}", path.display())]
pub struct ReadError {
    pub path: PathBuf,
    /// JSON path of the bad part (`candidates[3].sh`), or "file".
    pub part: String,
    pub message: String,
}

impl ReadError {
    pub fn new(path: &Path, part: &str, message: impl Into<String>) -> ReadError {
        ReadError {
            path: path.to_path_buf(),
            part: part.to_string(),
            message: message.into(),
        }
    }
}

/// The bytes of the input file at `path`, read as [`lpnn_core::files::read_input`] reads
/// every input (a regular file, within its size), or why not (part "file").
pub(super) fn read_bytes(path: &Path) -> Result<Vec<u8>, ReadError> {
    lpnn_core::files::read_input(path, lpnn_core::files::MAX_INPUT_BYTES)
        .map_err(|e| ReadError::new(path, "file", lpnn_core::error::chain(&e)))
}

/// Whether `bytes` are a glTF file, binary (its magic) or JSON (an `asset` and no `format`):
/// where a layout may lie in the extras of a scene.
pub(super) fn is_gltf(bytes: &[u8]) -> bool {
    #[derive(serde::Deserialize)]
    struct Header {
        format: Option<serde::de::IgnoredAny>,
        asset: Option<serde::de::IgnoredAny>,
    }
    bytes.starts_with(&lpnn_core::layout::glb::MAGIC)
        || serde_json::from_slice::<Header>(bytes)
            .is_ok_and(|h| h.format.is_none() && h.asset.is_some())
}

/// The `format` a JSON file names (`None` when it names none), without reading the rest of it
/// into memory.
pub(super) fn format_of(path: &Path, bytes: &[u8]) -> Result<Option<String>, ReadError> {
    #[derive(serde::Deserialize)]
    struct Header {
        format: Option<serde_json::Value>,
    }
    let h: Header = serde_json::from_slice(bytes)
        .map_err(|e| ReadError::new(path, "file", format!("not JSON: {e}")))?;
    Ok(h.format.map(|f| match f {
        serde_json::Value::String(s) => s,
        other => other.to_string(),
    }))
}

//! Probes read back from a file (a layout or a candidates file), and why a file cannot be read.

use std::path::{Path, PathBuf};

/// Probes read back from a file: world positions and SH, with how they were baked.
#[derive(Clone, Debug, PartialEq)]
pub struct ProbeFile {
    pub positions: Vec<glam::DVec3>,
    pub sh: Vec<lpnn_core::sh::Sh9Rgb>,
    /// Directions each probe was baked with (a layout's final bake's, where it had one).
    pub samples: u32,
    pub bounces: u32,
    /// World box of the candidate lattice (cell faces), metres.
    pub bounds: (glam::DVec3, glam::DVec3),
    /// The scene the file says it was baked from (its provenance), if it says.
    pub scene: Option<String>,
    /// A layout's lighting scenarios: name, settings as recorded, SH per probe (`sh` above is
    /// the first's). Empty for one lighting.
    pub scenarios: Vec<(String, serde_json::Value, Vec<lpnn_core::sh::Sh9Rgb>)>,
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
pub(crate) fn read_bytes(path: &Path) -> Result<Vec<u8>, ReadError> {
    lpnn_core::files::read_input(path, lpnn_core::files::MAX_INPUT_BYTES)
        .map_err(|e| ReadError::new(path, "file", lpnn_core::error::chain(&e)))
}

/// What a probe file is, from one look at its header.
pub(super) enum FileKind {
    /// A glTF file, binary (its magic) or JSON (an `asset` and no `format`): its layout, if
    /// any, lies in the extras of its default scene.
    Gltf,
    /// A JSON file naming `format` (`None` when it names none): a layout or a candidates file.
    Json(Option<String>),
}

/// What `bytes` (read from `path`) are, parsing their JSON once without keeping the rest of it
/// in memory; bytes that are neither GLB nor JSON are an error (part "file").
pub(super) fn kind_of(path: &Path, bytes: &[u8]) -> Result<FileKind, ReadError> {
    if bytes.starts_with(&lpnn_core::layout::glb::MAGIC) {
        return Ok(FileKind::Gltf);
    }
    json_kind(path, bytes)
}

/// [`kind_of`] for a JSON file: bytes that are not JSON (a GLB too) are an error.
fn json_kind(path: &Path, bytes: &[u8]) -> Result<FileKind, ReadError> {
    #[derive(serde::Deserialize)]
    struct Header {
        format: Option<serde_json::Value>,
        asset: Option<serde::de::IgnoredAny>,
    }
    let h: Header = serde_json::from_slice(bytes)
        .map_err(|e| ReadError::new(path, "file", format!("not JSON: {e}")))?;
    Ok(match (h.format, h.asset) {
        (None, Some(_)) => FileKind::Gltf,
        (format, _) => FileKind::Json(format.map(|f| match f {
            serde_json::Value::String(s) => s,
            other => other.to_string(),
        })),
    })
}

/// The `format` a JSON file names (`None` when it names none, a JSON glTF among them),
/// without reading the rest of it into memory.
pub(super) fn format_of(path: &Path, bytes: &[u8]) -> Result<Option<String>, ReadError> {
    Ok(match json_kind(path, bytes)? {
        FileKind::Gltf => None,
        FileKind::Json(format) => format,
    })
}

/// The bytes of a base64 data URI (`data:MIME;base64,...`, the only kind glTF writers use),
/// or why not, naming `part` of the file at `path`; `None` for a URI that is not a data URI.
pub(super) fn data_uri(path: &Path, part: &str, uri: &str) -> Option<Result<Vec<u8>, ReadError>> {
    use base64::Engine;
    let rest = uri.strip_prefix("data:")?;
    Some(match rest.split_once(";base64,") {
        None => Err(ReadError::new(path, part, "a data URI that is not base64")),
        Some((_, payload)) => base64::engine::general_purpose::STANDARD
            .decode(payload)
            .map_err(|e| ReadError::new(path, part, format!("data URI: {e}"))),
    })
}

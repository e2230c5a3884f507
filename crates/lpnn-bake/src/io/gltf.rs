//! The scene with its layout in `extras.lpnn`, and `lpnn bake`'s files written together.

use super::probe_file::ReadError;
use super::write::{OutputError, Outputs};
use std::path::{Path, PathBuf};

/// `lpnn bake`'s files: the layout (JSON) and, optionally, the scene with the layout in its
/// extras, checked before any work ([`Outputs::check`]) and written together.
pub struct LayoutFiles {
    outputs: Outputs,
    out: PathBuf,
    gltf: Option<(PathBuf, GltfFormat)>,
}

/// Why `lpnn bake`'s files cannot be written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LayoutFilesError {
    #[error(transparent)]
    Output(#[from] OutputError),
    #[error("{}: name a .glb (binary glTF) or a .gltf (JSON glTF) file", .0.display())]
    GltfName(PathBuf),
    #[error(transparent)]
    Scene(#[from] ReadError),
}

impl LayoutFiles {
    /// Checks `out` and `gltf_out` against the run's `inputs` and each other.
    pub fn check(
        inputs: &[PathBuf],
        out: &Path,
        gltf_out: Option<&Path>,
    ) -> Result<LayoutFiles, LayoutFilesError> {
        let mut files = vec![out.to_path_buf()];
        files.extend(gltf_out.map(Path::to_path_buf));
        let outputs = Outputs::check(inputs, &files, &[])?;
        let gltf = match gltf_out {
            Some(g) => Some((
                g.to_path_buf(),
                GltfFormat::from_path(g).ok_or_else(|| LayoutFilesError::GltfName(g.into()))?,
            )),
            None => None,
        };
        Ok(LayoutFiles {
            outputs,
            out: out.to_path_buf(),
            gltf,
        })
    }

    /// Writes the layout's JSON and, if asked, `scene` (read with `options`) with it embedded.
    pub fn write(
        mut self,
        layout_json: Vec<u8>,
        scene: &Path,
        options: crate::scene::import::ImportOptions,
    ) -> Result<(), LayoutFilesError> {
        if let Some((g, format)) = &self.gltf {
            let bytes = gltf_with_layout(scene, &layout_json, *format, options)?;
            self.outputs.set(g, bytes)?;
        }
        self.outputs.set(&self.out, layout_json)?;
        Ok(self.outputs.commit()?)
    }
}

/// How the scene with its layout is written.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GltfFormat {
    /// Binary glTF (`.glb`): the JSON chunk rewritten, the binary chunk kept.
    Glb,
    /// JSON glTF (`.gltf`), self-contained: the binary chunk becomes a base64 data URI.
    Json,
}

impl GltfFormat {
    /// The format an output path's extension names (`.glb` or `.gltf`), or None.
    pub fn from_path(path: &Path) -> Option<GltfFormat> {
        match path.extension()?.to_str()?.to_ascii_lowercase().as_str() {
            "glb" => Some(GltfFormat::Glb),
            "gltf" => Some(GltfFormat::Json),
            _ => None,
        }
    }
}

/// The scene file at `scene` with `layout_json` in `extras.lpnn` of its default scene object,
/// written as `format`. Files the scene names by relative URI are embedded as data URIs (read
/// under the importer's rules), so the result loads from any folder.
pub fn gltf_with_layout(
    scene: &Path,
    layout_json: &[u8],
    format: GltfFormat,
    options: crate::scene::import::ImportOptions,
) -> Result<Vec<u8>, ReadError> {
    use base64::Engine;
    let fail = |part: &str, message: String| ReadError::new(scene, part, message);
    let bytes = super::probe_file::read_bytes(scene)?;
    let layout: serde_json::Value =
        serde_json::from_slice(layout_json).map_err(|e| fail("layout", e.to_string()))?;
    let (json_bytes, bin) = if bytes.starts_with(b"glTF") {
        let glb = gltf::Glb::from_slice(&bytes).map_err(|e| fail("file", format!("GLB: {e}")))?;
        (glb.json.into_owned(), glb.bin.map(|b| b.into_owned()))
    } else {
        (bytes, None)
    };
    let mut doc: serde_json::Value =
        serde_json::from_slice(&json_bytes).map_err(|e| fail("file", format!("JSON: {e}")))?;
    let index = doc["scene"].as_u64().unwrap_or(0) as usize;
    let scenes = doc
        .get_mut("scenes")
        .and_then(|s| s.as_array_mut())
        .ok_or_else(|| fail("scenes", "missing".into()))?;
    let target = scenes
        .get_mut(index)
        .ok_or_else(|| fail(&format!("scenes[{index}]"), "missing".into()))?;
    let Some(target) = target.as_object_mut() else {
        return Err(fail(&format!("scenes[{index}]"), "not an object".into()));
    };
    let extras = target
        .entry("extras")
        .or_insert_with(|| serde_json::json!({}));
    if !extras.is_object() {
        *extras = serde_json::json!({});
    }
    extras["lpnn"] = layout;
    // External files become data URIs; the binary chunk too, for JSON output.
    let b64 = base64::engine::general_purpose::STANDARD;
    use crate::scene::import::{Limit, error::Part};
    let parts = [
        ("buffers", Part::Buffer as fn(usize) -> Part),
        ("images", Part::Image),
    ];
    for (kind, part) in parts {
        let Some(items) = doc.get_mut(kind).and_then(|v| v.as_array_mut()) else {
            continue;
        };
        for (i, item) in items.iter_mut().enumerate() {
            let uri = item.get("uri").and_then(|u| u.as_str()).map(str::to_owned);
            // A buffer's file is embedded up to its byteLength (the importer reads no more);
            // an image whole, within the importer's size limit.
            let limit = match kind {
                "buffers" => Limit::Prefix(item["byteLength"].as_u64().unwrap_or(0)),
                _ => Limit::Whole(crate::scene::import::MAX_IMAGE_FILE),
            };
            let data = match uri {
                Some(u) if u.starts_with("data:") => continue,
                Some(u) => crate::scene::import::read_scene_uri(scene, &u, part(i), limit, options)
                    .map_err(|e| fail(&format!("{kind}[{i}]"), e.message))?,
                None if kind == "buffers" && i == 0 && format == GltfFormat::Json => match &bin {
                    Some(b) => b.clone(),
                    None => continue,
                },
                None => continue,
            };
            let mime = item
                .get("mimeType")
                .and_then(|m| m.as_str())
                .unwrap_or("application/octet-stream")
                .to_owned();
            item["uri"] =
                serde_json::Value::String(format!("data:{mime};base64,{}", b64.encode(&data)));
        }
    }
    let js = serde_json::to_vec(&doc).expect("JSON serialises");
    match format {
        GltfFormat::Json => Ok(js),
        GltfFormat::Glb => {
            let mut js = js;
            while !js.len().is_multiple_of(4) {
                js.push(b' ');
            }
            let bin = bin.map(|mut b| {
                b.resize(b.len().next_multiple_of(4), 0);
                b
            });
            let length = 12 + 8 + js.len() + bin.as_ref().map_or(0, |b| 8 + b.len());
            let glb = gltf::Glb {
                header: gltf::binary::Header {
                    magic: *b"glTF",
                    version: 2,
                    length: u32::try_from(length)
                        .map_err(|_| fail("file", format!("{length} bytes: too large for GLB")))?,
                },
                json: std::borrow::Cow::Owned(js),
                bin: bin.map(std::borrow::Cow::Owned),
            };
            glb.to_vec().map_err(|e| fail("file", format!("GLB: {e}")))
        }
    }
}

//! The scene with its layout in `extras.lpnn`, and `lpnn bake`'s files written together.

use super::probe_file::{ReadError, data_uri};
use super::write::{OutputError, Outputs};
use lpnn_core::layout::{Layout, glb};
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

    /// Writes the layout (binary glTF when `out` names a `.glb`, JSON otherwise) and, if
    /// asked, `scene` (read with `options`) with it embedded.
    pub fn write(
        mut self,
        layout: &Layout,
        scene: &Path,
        options: crate::scene::import::ImportOptions,
    ) -> Result<(), LayoutFilesError> {
        if let Some((g, format)) = &self.gltf {
            let bytes = gltf_with_layout(scene, layout, *format, options)?;
            self.outputs.set(g, bytes)?;
        }
        let bytes = match GltfFormat::from_path(&self.out) {
            Some(GltfFormat::Glb) => layout.to_glb(),
            _ => layout.to_json(),
        };
        self.outputs.set(&self.out, bytes)?;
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

/// The scene file at `scene` with `layout` in `extras.lpnn` of its default scene object,
/// written as `format`: the layout's arrays as accessors in a binary buffer (the GLB's binary
/// chunk, or a data URI in a `.gltf`; see [`lpnn_core::layout::glb`]), the rest as JSON. Files
/// the scene names by relative URI (read under the importer's rules) are embedded, so the
/// result loads from any folder: in a `.glb` into its binary chunk, with the scene's data URIs
/// (a GLB holds one binary buffer, and the glTF Validator warns of data URIs in one); in a
/// `.gltf` as data URIs.
pub fn gltf_with_layout(
    scene: &Path,
    layout: &Layout,
    format: GltfFormat,
    options: crate::scene::import::ImportOptions,
) -> Result<Vec<u8>, ReadError> {
    use base64::Engine;
    let fail = |part: &str, message: String| ReadError::new(scene, part, message);
    let bytes = super::probe_file::read_bytes(scene)?;
    let (json_bytes, bin) = if bytes.starts_with(b"glTF") {
        let glb = gltf::Glb::from_slice(&bytes).map_err(|e| fail("file", format!("GLB: {e}")))?;
        (glb.json.into_owned(), glb.bin.map(|b| b.into_owned()))
    } else {
        (bytes, None)
    };
    let mut doc: serde_json::Value =
        serde_json::from_slice(&json_bytes).map_err(|e| fail("file", format!("JSON: {e}")))?;
    let index = doc["scene"].as_u64().unwrap_or(0) as usize;
    match doc
        .get("scenes")
        .and_then(|s| s.as_array())
        .map(|s| s.get(index))
    {
        None => return Err(fail("scenes", "missing".into())),
        Some(None) => return Err(fail(&format!("scenes[{index}]"), "missing".into())),
        Some(Some(s)) if !s.is_object() => {
            return Err(fail(&format!("scenes[{index}]"), "not an object".into()));
        }
        Some(Some(_)) => {}
    }
    if !doc.is_object() {
        return Err(fail("file", "not a JSON object".into()));
    }
    // The binary chunk is the first buffer, without a URI (glTF 2.0, GLB).
    let bin_is_first = bin.is_some()
        && doc
            .pointer("/buffers/0")
            .is_some_and(|b| b.get("uri").is_none());
    let bin = if bin_is_first { bin } else { None };
    let map = doc.as_object_mut().expect("checked above");
    let (lpnn, data) = match format {
        GltfFormat::Json => {
            embed_as_data_uris(map, bin.as_deref(), scene, options)?;
            let buffer = map
                .get("buffers")
                .and_then(|b| b.as_array())
                .map_or(0, Vec::len);
            let mut data = Vec::new();
            let lpnn = glb::embed(layout, map, buffer, &mut data);
            let uri = format!(
                "data:application/octet-stream;base64,{}",
                base64::engine::general_purpose::STANDARD.encode(&data)
            );
            list(map, "buffers").push(serde_json::json!({"byteLength": data.len(), "uri": uri}));
            (lpnn, None)
        }
        GltfFormat::Glb => {
            let mut data = pack_into_bin(map, bin.as_deref(), scene, options)?;
            let lpnn = glb::embed(layout, map, 0, &mut data);
            list(map, "buffers")[0]["byteLength"] = serde_json::json!(data.len());
            (lpnn, Some(data))
        }
    };
    let target = doc["scenes"][index].as_object_mut().expect("checked above");
    let extras = target
        .entry("extras")
        .or_insert_with(|| serde_json::json!({}));
    if !extras.is_object() {
        *extras = serde_json::json!({});
    }
    extras["lpnn"] = lpnn;
    let js = serde_json::to_vec(&doc).expect("JSON serialises");
    match data {
        None => Ok(js),
        Some(data) => {
            let glb = glb::join(&js, Some(&data));
            if u32::try_from(glb.len()).is_err() {
                return Err(fail(
                    "file",
                    format!("{} bytes: too large for GLB", glb.len()),
                ));
            }
            Ok(glb)
        }
    }
}

/// The array at `key` of the document, made one where there is none.
fn list<'a>(
    doc: &'a mut serde_json::Map<String, serde_json::Value>,
    key: &str,
) -> &'a mut Vec<serde_json::Value> {
    let v = doc.entry(key).or_insert_with(|| serde_json::json!([]));
    if !v.is_array() {
        *v = serde_json::json!([]);
    }
    v.as_array_mut().expect("an array")
}

/// The bytes of buffer or image `i` (`kind`: "buffers" or "images") of the scene at `scene`:
/// a data URI decoded, a file beside the scene read under the importer's rules (a buffer up to
/// its byteLength, an image whole within the importer's limit), or `None` where it has no URI.
fn resource(
    scene: &Path,
    kind: &str,
    i: usize,
    item: &serde_json::Value,
    options: crate::scene::import::ImportOptions,
) -> Result<Option<Vec<u8>>, ReadError> {
    use crate::scene::import::{Limit, error::Part};
    let Some(uri) = item.get("uri").and_then(|u| u.as_str()) else {
        return Ok(None);
    };
    let part = format!("{kind}[{i}]");
    if let Some(data) = data_uri(scene, &part, uri) {
        return data.map(Some);
    }
    let (limit, which) = match kind {
        "buffers" => (
            Limit::Prefix(item["byteLength"].as_u64().unwrap_or(0)),
            Part::Buffer(i),
        ),
        _ => (
            Limit::Whole(crate::scene::import::MAX_IMAGE_FILE),
            Part::Image(i),
        ),
    };
    crate::scene::import::read_scene_uri(scene, uri, which, limit, options)
        .map(Some)
        .map_err(|e| ReadError::new(scene, &part, e.message))
}

/// For a `.gltf`: every buffer and image the scene names by a file becomes a data URI, and
/// the GLB's binary chunk `bin` (buffer 0), if any, too.
fn embed_as_data_uris(
    doc: &mut serde_json::Map<String, serde_json::Value>,
    bin: Option<&[u8]>,
    scene: &Path,
    options: crate::scene::import::ImportOptions,
) -> Result<(), ReadError> {
    use base64::Engine;
    for kind in ["buffers", "images"] {
        let Some(items) = doc.get_mut(kind).and_then(|v| v.as_array_mut()) else {
            continue;
        };
        for (i, item) in items.iter_mut().enumerate() {
            let uri = item.get("uri").and_then(|u| u.as_str());
            let data = match uri {
                Some(u) if u.starts_with("data:") => continue,
                Some(_) => resource(scene, kind, i, item, options)?.expect("a URI"),
                None if kind == "buffers" && i == 0 => match bin {
                    Some(b) => b.to_vec(),
                    None => continue,
                },
                None => continue,
            };
            let mime = item
                .get("mimeType")
                .and_then(|m| m.as_str())
                .unwrap_or("application/octet-stream")
                .to_owned();
            item["uri"] = serde_json::Value::String(format!(
                "data:{mime};base64,{}",
                base64::engine::general_purpose::STANDARD.encode(&data)
            ));
        }
    }
    Ok(())
}

/// For a `.glb`: one binary chunk holding every buffer that has bytes (the old binary chunk
/// `bin`, data URIs, files beside the scene) and every image the scene names by URI, each at
/// a 16-byte boundary; buffer views, the meshopt extension's views and images re-pointed into
/// it. Buffers without bytes (meshopt's fallback buffers) stay, after it. Returns the chunk's
/// bytes; the document's first buffer is the chunk.
fn pack_into_bin(
    doc: &mut serde_json::Map<String, serde_json::Value>,
    bin: Option<&[u8]>,
    scene: &Path,
    options: crate::scene::import::ImportOptions,
) -> Result<Vec<u8>, ReadError> {
    let mut packed: Vec<u8> = Vec::new();
    let old = std::mem::take(list(doc, "buffers"));
    // Per old buffer: its new index, and where its bytes begin in the chunk.
    let mut moved = Vec::with_capacity(old.len());
    let mut kept = Vec::new();
    for (i, b) in old.iter().enumerate() {
        let data = match (i, bin) {
            (0, Some(bin)) if b.get("uri").is_none() => Some(bin.to_vec()),
            _ => resource(scene, "buffers", i, b, options)?,
        };
        match data {
            Some(mut d) => {
                d.truncate(b["byteLength"].as_u64().unwrap_or(d.len() as u64) as usize);
                packed.resize(packed.len().next_multiple_of(16), 0);
                moved.push((0u64, packed.len() as u64));
                packed.extend_from_slice(&d);
            }
            None => {
                kept.push(b.clone());
                moved.push((kept.len() as u64, 0));
            }
        }
    }
    for v in list(doc, "bufferViews").iter_mut() {
        for at in ["", "/extensions/EXT_meshopt_compression"] {
            let Some(view) = v.pointer_mut(at) else {
                continue;
            };
            let Some(&(index, base)) = view
                .get("buffer")
                .and_then(|b| b.as_u64())
                .and_then(|b| moved.get(b as usize))
            else {
                continue;
            };
            let offset = view.get("byteOffset").and_then(|o| o.as_u64()).unwrap_or(0);
            view["buffer"] = serde_json::json!(index);
            view["byteOffset"] = serde_json::json!(offset + base);
        }
    }
    let mut images = std::mem::take(list(doc, "images"));
    for (i, image) in images.iter_mut().enumerate() {
        let Some(data) = resource(scene, "images", i, image, options)? else {
            continue;
        };
        let uri = image["uri"]
            .as_str()
            .unwrap_or_default()
            .to_ascii_lowercase();
        let mime = image
            .get("mimeType")
            .and_then(|m| m.as_str())
            .map(str::to_owned)
            .or_else(|| {
                uri.strip_prefix("data:")
                    .and_then(|r| r.split(';').next())
                    .map(str::to_owned)
            })
            .or_else(|| {
                let ext = uri.rsplit('.').next().unwrap_or_default();
                let mime = match ext {
                    "png" => "image/png",
                    "jpg" | "jpeg" => "image/jpeg",
                    "webp" => "image/webp",
                    "ktx2" => "image/ktx2",
                    _ => return None,
                };
                Some(mime.to_owned())
            })
            .ok_or_else(|| {
                ReadError::new(
                    scene,
                    &format!("images[{i}]"),
                    "no mimeType and no known file extension",
                )
            })?;
        packed.resize(packed.len().next_multiple_of(16), 0);
        let view = list(doc, "bufferViews").len();
        list(doc, "bufferViews").push(serde_json::json!({
            "buffer": 0, "byteOffset": packed.len(), "byteLength": data.len()
        }));
        packed.extend_from_slice(&data);
        let obj = image
            .as_object_mut()
            .expect("an image with a URI is an object");
        obj.remove("uri");
        obj.insert("bufferView".into(), serde_json::json!(view));
        obj.insert("mimeType".into(), serde_json::json!(mime));
    }
    if !images.is_empty() {
        doc.insert("images".into(), serde_json::Value::Array(images));
    } else {
        doc.remove("images");
    }
    let buffers = list(doc, "buffers");
    buffers.push(serde_json::json!({"byteLength": packed.len()}));
    buffers.extend(kept);
    Ok(packed)
}

/// The layout in the default scene's `extras.lpnn` of a glTF file (`bytes`, read from `path`):
/// binary (its arrays in the binary chunk) or JSON (its arrays in a data-URI buffer), or why
/// not. Buffers in other files are not read: lpnn writes none.
pub fn layout_in_gltf(path: &Path, bytes: &[u8]) -> Result<Layout, ReadError> {
    let fail = |part: &str, message: String| ReadError::new(path, part, message);
    let layout_error =
        |e: lpnn_core::layout::LayoutError| fail("layout", lpnn_core::error::chain(&e));
    let (json, bin) = if bytes.starts_with(&glb::MAGIC) {
        glb::split(bytes).map_err(layout_error)?
    } else {
        (bytes, None)
    };
    let doc: serde_json::Value =
        serde_json::from_slice(json).map_err(|e| fail("file", format!("JSON: {e}")))?;
    let extras = glb::extras_of(&doc).ok_or_else(|| {
        fail(
            "scenes",
            "the default scene has no extras.lpnn: not a layout nor a scene written with --gltf-out"
                .into(),
        )
    })?;
    let mut decoded = Vec::new();
    for (i, b) in doc["buffers"].as_array().into_iter().flatten().enumerate() {
        let data = match b.get("uri").and_then(|u| u.as_str()) {
            None if i == 0 => bin.map(<[u8]>::to_vec),
            Some(u) => data_uri(path, &format!("buffers[{i}]"), u).transpose()?,
            None => None,
        };
        decoded.push(data);
    }
    let buffers: Vec<Option<&[u8]>> = decoded.iter().map(|d| d.as_deref()).collect();
    glb::extract(&doc, extras, &buffers).map_err(layout_error)
}

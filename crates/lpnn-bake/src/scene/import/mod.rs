//! glTF 2.0 import (`.gltf` and `.glb`) into a [`Scene`].
//!
//! Read: the default scene's node hierarchy (matrix or TRS, composed in f64), every triangle
//! primitive (indexed or not; strips and fans converted; points and lines skipped and counted),
//! base colour factor and texture (sRGB), emissive factor and texture with
//! `KHR_materials_emissive_strength`, `KHR_texture_transform`, double-sidedness,
//! `KHR_lights_punctual` and the first perspective camera. `EXT_meshopt_compression` views are
//! decoded with meshoptimizer and `KHR_mesh_quantization` attributes of any component type are
//! dequantised by our own accessor reader. Extensions that change only specular or sheen
//! response are ignored (lpnn's surfaces are Lambertian); any other required extension is an
//! error.
//!
//! Buffers and images are loaded here rather than by the gltf crate, because its loader cannot
//! leave a meshopt fallback buffer empty and cannot name the failing part.

mod accessor;
pub mod error;

use crate::scene::{
    Camera, ImportStats, Light, LightKind, Material, Scene, Texture, TextureRef, Wrap,
};
use base64::Engine;
use error::{ImportError, Part};
use glam::{DMat4, DVec3, Vec2, Vec3, Vec4};
use gltf::mesh::Mode;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// Extensions whose meaning we implement.
const IMPLEMENTED: &[&str] = &[
    "KHR_lights_punctual",
    "KHR_texture_transform",
    "KHR_materials_emissive_strength",
    "KHR_mesh_quantization",
    "EXT_meshopt_compression",
];
/// Extensions that only change what a Lambertian integrator does not model.
const IGNORABLE: &[&str] = &[
    "KHR_materials_ior",
    "KHR_materials_specular",
    "KHR_materials_sheen",
    "KHR_materials_clearcoat",
    "KHR_materials_variants",
    "KHR_materials_iridescence",
    "KHR_materials_anisotropy",
    "KHR_materials_dispersion",
];

/// Most node nesting followed (deeper hierarchies are reported as errors, never overflow).
const MAX_DEPTH: usize = 256;

enum ViewData {
    /// Bytes `range` of buffer `buffer`.
    Slice {
        buffer: usize,
        range: std::ops::Range<usize>,
    },
    /// Decoded meshopt data.
    Owned(Vec<u8>),
}

pub(crate) struct Ctx {
    file: PathBuf,
    options: ImportOptions,
    buffers: Vec<Vec<u8>>,
    views: Vec<ViewData>,
}

impl Ctx {
    fn err(&self, part: Part, message: String) -> ImportError {
        ImportError {
            file: self.file.clone(),
            part,
            message,
            outside_folder: false,
        }
    }

    fn view_bytes(&self, i: usize) -> Result<&[u8], ImportError> {
        match self.views.get(i) {
            Some(ViewData::Slice { buffer, range }) => Ok(&self.buffers[*buffer][range.clone()]),
            Some(ViewData::Owned(v)) => Ok(v),
            None => Err(self.err(Part::BufferView(i), "does not exist".into())),
        }
    }
}

/// The farthest a transformed vertex may lie from the origin, metres (10 million km): past it
/// f64 cannot hold a level's millimetres and the transforms are surely wrong.
pub const MAX_COORDINATE: f64 = lpnn_core::layout::MAX_COORDINATE;

/// The largest extent of a scene, metres: its recentred f32 frame and the BVH's quantized
/// nodes lose the geometry beyond (a node scale of 1e20 used to panic in the BVH build).
pub const MAX_EXTENT: f64 = 1e7;

/// The most bytes one `EXT_meshopt_compression` view may decode to (1 GiB; a view's count and
/// stride are claims of the file, checked before anything is allocated).
pub const MAX_DECODED_VIEW: usize = 1 << 30;

/// The most bytes all `EXT_meshopt_compression` views of a file may decode to (4 GiB).
pub const MAX_DECODED_TOTAL: usize = 1 << 32;

/// Images read from files larger than this are refused (a texture of 16k × 16k RGBA is 1 GiB
/// only uncompressed; a compressed file beyond it is not a texture).
pub const MAX_IMAGE_FILE: u64 = 1 << 30;

/// What the importer may read besides the file itself.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ImportOptions {
    /// Read buffer and image URIs that leave the scene's folder (`../../etc/passwd`, absolute
    /// paths). Off by default: a scene from elsewhere cannot make lpnn read other files.
    pub allow_outside_folder: bool,
}

/// Import the glTF file at `path`, reading its URIs inside its folder only.
pub fn load(path: &Path) -> Result<Scene, ImportError> {
    load_with(path, ImportOptions::default())
}

/// The bytes a URI of the scene at `scene` names, under the importer's rules (inside the
/// scene's folder unless `options` allow others, regular files only, within `limit`).
pub fn read_scene_uri(
    scene: &Path,
    uri: &str,
    part: Part,
    limit: Limit,
    options: ImportOptions,
) -> Result<Vec<u8>, ImportError> {
    let ctx = Ctx {
        file: scene.to_path_buf(),
        options,
        buffers: Vec::new(),
        views: Vec::new(),
    };
    let base = scene.parent().unwrap_or(Path::new("."));
    read_uri(&ctx, base, uri, part, limit)
}

/// The files an import of `path` reads: the scene itself and every buffer and image it names
/// by a URI that is not a data URI (resolved beside the scene, as the import resolves them).
/// What cannot be parsed here is left to the import to report; this list only protects
/// inputs from being overwritten by outputs, before any work.
pub fn files_read(path: &Path) -> Vec<PathBuf> {
    use std::io::Read;
    let mut out = vec![path.to_path_buf()];
    if lpnn_core::files::not_regular(path).is_some() {
        return out;
    }
    let Ok(mut f) = std::fs::File::open(path) else {
        return out;
    };
    // A GLB's JSON chunk only (its length at byte 12, its data from byte 20), not its binary
    // chunk; a JSON glTF whole.
    let mut head = [0u8; 20];
    let Ok(n) = f.read(&mut head) else {
        return out;
    };
    let mut json = head[..n].to_vec();
    let rest = if json.starts_with(b"glTF") && n == 20 {
        json.clear();
        u32::from_le_bytes([head[12], head[13], head[14], head[15]]) as u64
    } else {
        lpnn_core::files::MAX_INPUT_BYTES
    };
    if f.take(rest).read_to_end(&mut json).is_err() {
        return out;
    }
    let Ok(doc) = serde_json::from_slice::<serde_json::Value>(&json) else {
        return out;
    };
    let base = path.parent().unwrap_or(Path::new("."));
    for kind in ["buffers", "images"] {
        let Some(items) = doc.get(kind).and_then(|v| v.as_array()) else {
            continue;
        };
        for uri in items.iter().filter_map(|i| i.get("uri")?.as_str()) {
            if !uri.starts_with("data:") {
                out.push(base.join(percent_decode(uri)));
            }
        }
    }
    out
}

/// A GLB's header and chunk lengths against the file's: a truncated file says so.
fn check_glb(bytes: &[u8]) -> Result<(), String> {
    if !bytes.starts_with(b"glTF") {
        return Ok(());
    }
    let word = |at: usize| {
        bytes
            .get(at..at + 4)
            .map(|w| u32::from_le_bytes([w[0], w[1], w[2], w[3]]) as usize)
    };
    let Some(declared) = word(8) else {
        return Err(format!(
            "truncated GLB: {} bytes, shorter than its 12-byte header",
            bytes.len()
        ));
    };
    if declared < 20 {
        return Err(format!(
            "not a GLB: the header declares {declared} bytes, less than a header and one chunk (20)"
        ));
    }
    if declared > bytes.len() {
        return Err(format!(
            "truncated GLB: the header declares {declared} bytes, the file has {}",
            bytes.len()
        ));
    }
    let mut at = 12;
    let mut i = 0;
    while at < declared {
        let (Some(len), Some(kind)) = (word(at), word(at + 4)) else {
            return Err(format!(
                "truncated GLB: chunk {i} has no complete header at byte {at}"
            ));
        };
        let kind = match kind {
            0x4E4F_534A => "JSON",
            0x004E_4942 => "BIN",
            _ => "unknown",
        };
        let end = at + 8 + len;
        if end > declared {
            return Err(format!(
                "truncated GLB: chunk {i} ({kind}) declares {len} bytes, {} past the file's end",
                end - declared
            ));
        }
        at = end;
        i += 1;
    }
    Ok(())
}

/// Import the glTF file at `path` as `options` allow.
pub fn load_with(path: &Path, options: ImportOptions) -> Result<Scene, ImportError> {
    let file = path.to_path_buf();
    let fail = |part: Part, message: String| ImportError {
        file: file.clone(),
        part,
        message,
        outside_folder: false,
    };
    let bytes = lpnn_core::files::read_input(path, lpnn_core::files::MAX_INPUT_BYTES)
        .map_err(|e| fail(Part::File, lpnn_core::error::chain(&e)))?;
    load_slice(&bytes, path, options)
}

/// Import a glTF file already in memory; `path` names it in errors and its folder is where
/// relative URIs are read. (The fuzz target `fuzz/fuzz_targets/import_gltf.rs` enters here.)
pub fn load_slice(bytes: &[u8], path: &Path, options: ImportOptions) -> Result<Scene, ImportError> {
    let file = path.to_path_buf();
    let fail = |part: Part, message: String| ImportError {
        file: file.clone(),
        part,
        message,
        outside_folder: false,
    };
    check_glb(bytes).map_err(|m| fail(Part::File, m))?;
    let gltf = gltf::Gltf::from_slice_without_validation(bytes)
        .map_err(|e| fail(Part::File, format!("not a glTF file: {e}")))?;
    let blob = gltf.blob;
    let mut root = gltf.document.into_json();

    for ext in &root.extensions_required {
        if !IMPLEMENTED.contains(&ext.as_str()) && !IGNORABLE.contains(&ext.as_str()) {
            return Err(fail(
                Part::Extension(ext.clone()),
                "is required by the file but not supported by lpnn".into(),
            ));
        }
    }
    // The gltf crate's validator rejects required extensions it does not know; we checked them.
    let required = std::mem::take(&mut root.extensions_required);
    validate(&root).map_err(|(p, m)| fail(Part::Json(p), m))?;
    root.extensions_required = required;
    let doc = gltf::Document::from_json_without_validation(root);

    let base = path.parent().unwrap_or(Path::new("."));
    let mut ctx = Ctx {
        file: file.clone(),
        options,
        buffers: Vec::new(),
        views: Vec::new(),
    };
    load_buffers(&mut ctx, &doc, base, blob)?;
    load_views(&mut ctx, &doc)?;

    let mut b = Builder {
        ctx: &ctx,
        doc: &doc,
        base,
        world: Vec::new(),
        triangle_node: Vec::new(),
        material: Vec::new(),
        uv: Vec::new(),
        lights: Vec::new(),
        camera: None,
        stats: ImportStats::default(),
        texture_map: HashMap::new(),
        textures: Vec::new(),
    };
    let materials = b.materials()?;
    let roots: Vec<gltf::Node> = match doc.default_scene().or_else(|| doc.scenes().next()) {
        Some(s) => s.nodes().collect(),
        None => {
            let mut is_child = vec![false; doc.nodes().len()];
            for n in doc.nodes() {
                for c in n.children() {
                    is_child[c.index()] = true;
                }
            }
            doc.nodes().filter(|n| !is_child[n.index()]).collect()
        }
    };
    let mut on_path = vec![false; doc.nodes().len()];
    for n in roots {
        b.node(&n, DMat4::IDENTITY, 0, &mut on_path)?;
    }
    b.finish(materials, file)
}

fn validate(root: &gltf::json::Root) -> Result<(), (String, String)> {
    use gltf::json::validation::Validate;
    // gltf-json 1.4's primitive hook indexes `accessors` with the POSITION index before that
    // index is checked (a panic, found by fuzzing): check the primitives' accessors first.
    let accessors = root.accessors.len();
    for (m, mesh) in root.meshes.iter().enumerate() {
        for (p, prim) in mesh.primitives.iter().enumerate() {
            let named = prim
                .attributes
                .iter()
                .map(|(k, v)| (format!("attributes.{}", semantic_name(k)), v.value()))
                .chain(prim.indices.map(|i| ("indices".to_string(), i.value())));
            for (what, i) in named {
                if i >= accessors {
                    return Err((
                        format!("meshes[{m}].primitives[{p}].{what}"),
                        format!("accessor {i} does not exist ({accessors} accessors)"),
                    ));
                }
            }
        }
    }
    structure(root)?;
    let mut first: Option<(String, String)> = None;
    // Any other panic of the validator is this file's error, not lpnn's crash.
    let ran = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        root.validate(root, gltf::json::Path::new, &mut |path, e| {
            if first.is_none() {
                first = Some((path().to_string(), format!("{e}")));
            }
        })
    }));
    if ran.is_err() {
        return Err((
            "file".into(),
            "the glTF validator failed on this file".into(),
        ));
    }
    first.map_or(Ok(()), Err)
}

/// What the gltf crate assumes of a file and panics or allocates without bound on when it is
/// not so, and what glTF requires that the validator leaves out: every buffer has a byteLength
/// of at least 1, every image exactly one source (a bufferView with its mimeType, or a uri),
/// every punctual light's range is above 0, and the nodes form a forest (no node is the
/// child of two parents or listed twice, or both a scene root and a child), so that each node
/// is placed once and instancing cannot grow exponentially.
fn structure(root: &gltf::json::Root) -> Result<(), (String, String)> {
    for (i, b) in root.buffers.iter().enumerate() {
        if b.byte_length.0 == 0 {
            return Err((
                format!("buffers[{i}].byteLength"),
                "is missing or 0; glTF requires the buffer's length in bytes, at least 1".into(),
            ));
        }
    }
    let views = root.buffer_views.len();
    for (i, im) in root.images.iter().enumerate() {
        let at = format!("images[{i}]");
        match (&im.uri, &im.buffer_view) {
            (None, None) => {
                return Err((at, "has neither a uri nor a bufferView".into()));
            }
            (Some(_), Some(_)) => {
                return Err((
                    at,
                    "has both a uri and a bufferView; glTF allows one".into(),
                ));
            }
            (None, Some(v)) if v.value() >= views => {
                return Err((
                    format!("{at}.bufferView"),
                    format!(
                        "bufferView {} does not exist ({views} bufferViews)",
                        v.value()
                    ),
                ));
            }
            (None, Some(_)) if im.mime_type.is_none() => {
                return Err((
                    format!("{at}.mimeType"),
                    "is required for an image stored in a bufferView".into(),
                ));
            }
            _ => {}
        }
    }
    let lights = root
        .extensions
        .as_ref()
        .and_then(|e| e.khr_lights_punctual.as_ref())
        .map_or(&[][..], |l| &l.lights[..]);
    for (i, l) in lights.iter().enumerate() {
        if let Some(r) = l.range
            && !(r.is_finite() && r > 0.0)
        {
            return Err((
                format!("extensions.KHR_lights_punctual.lights[{i}].range"),
                format!(
                    "is {r}; a light's range must be finite and above 0 (leave it out for no limit)"
                ),
            ));
        }
    }
    let n = root.nodes.len();
    let mut parent: Vec<Option<usize>> = vec![None; n];
    for (i, node) in root.nodes.iter().enumerate() {
        for c in node.children.iter().flatten() {
            let c = c.value();
            if c >= n {
                return Err((
                    format!("nodes[{i}].children"),
                    format!("node {c} does not exist ({n} nodes)"),
                ));
            }
            if let Some(p) = parent[c] {
                return Err((
                    format!("nodes[{c}]"),
                    format!(
                        "is a child of node {p} and of node {i}; glTF nodes form a forest (each node has at most one parent)"
                    ),
                ));
            }
            parent[c] = Some(i);
        }
    }
    for (s, scene) in root.scenes.iter().enumerate() {
        let mut listed = vec![false; n];
        for r in &scene.nodes {
            let r = r.value();
            if r >= n {
                return Err((
                    format!("scenes[{s}].nodes"),
                    format!("node {r} does not exist ({n} nodes)"),
                ));
            }
            if let Some(p) = parent[r] {
                return Err((
                    format!("scenes[{s}].nodes"),
                    format!("node {r} is a root of the scene and a child of node {p}"),
                ));
            }
            if std::mem::replace(&mut listed[r], true) {
                return Err((
                    format!("scenes[{s}].nodes"),
                    format!("node {r} is listed twice"),
                ));
            }
        }
    }
    Ok(())
}

fn semantic_name(s: &gltf::json::validation::Checked<gltf::json::mesh::Semantic>) -> String {
    match s {
        gltf::json::validation::Checked::Valid(s) => s.to_string(),
        gltf::json::validation::Checked::Invalid => "(unknown)".into(),
    }
}

/// How much of a URI's file is read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Limit {
    /// At most this many bytes (a buffer's byteLength; the rest of a longer file is unused).
    Prefix(u64),
    /// The whole file, refused beyond this size (an image).
    Whole(u64),
}

/// The bytes a URI names: a data URI, or a regular file inside the scene's folder (unless the
/// options allow others), read within `limit` (so nothing reads forever).
fn read_uri(
    ctx: &Ctx,
    base: &Path,
    uri: &str,
    part: Part,
    limit: Limit,
) -> Result<Vec<u8>, ImportError> {
    if let Some(rest) = uri.strip_prefix("data:") {
        let (_, data) = rest
            .split_once(";base64,")
            .ok_or_else(|| ctx.err(part.clone(), "data URI is not base64".into()))?;
        return base64::engine::general_purpose::STANDARD
            .decode(data)
            .map_err(|e| ctx.err(part, format!("bad base64 in data URI: {e}")));
    }
    let decoded = percent_decode(uri);
    let p = base.join(&decoded);
    let cannot =
        |e: std::io::Error| ctx.err(part.clone(), format!("cannot read {}: {e}", p.display()));
    let real = std::fs::canonicalize(&p).map_err(cannot)?;
    if !ctx.options.allow_outside_folder {
        let folder = std::fs::canonicalize(base).map_err(cannot)?;
        if !real.starts_with(&folder) {
            return Err(ImportError {
                outside_folder: true,
                ..ctx.err(
                    part,
                    format!(
                        "URI {uri:?} names {}, outside the scene's folder {}: refused",
                        real.display(),
                        folder.display()
                    ),
                )
            });
        }
    }
    let meta = std::fs::metadata(&real).map_err(cannot)?;
    if !meta.is_file() {
        return Err(ctx.err(
            part,
            format!(
                "URI {uri:?} names {}, which is not a regular file",
                real.display()
            ),
        ));
    }
    let (Limit::Prefix(take) | Limit::Whole(take)) = limit;
    if let Limit::Whole(limit) = limit
        && meta.len() > limit
    {
        return Err(ctx.err(
            part,
            format!(
                "{} has {} bytes, more than the {limit} it may have",
                p.display(),
                meta.len()
            ),
        ));
    }
    use std::io::Read;
    let mut out = Vec::new();
    std::fs::File::open(&real)
        .and_then(|f| f.take(take).read_to_end(&mut out))
        .map_err(cannot)?;
    Ok(out)
}

fn percent_decode(s: &str) -> String {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        // Bytes, not str slices: a '%' may precede a multi-byte character.
        let hex = b
            .get(i + 1..i + 3)
            .and_then(|h| std::str::from_utf8(h).ok())
            .and_then(|h| u8::from_str_radix(h, 16).ok());
        match (b[i], hex) {
            (b'%', Some(v)) => {
                out.push(v);
                i += 3;
            }
            (c, _) => {
                out.push(c);
                i += 1;
            }
        }
    }
    String::from_utf8_lossy(&out).into_owned()
}

fn meshopt_fallback(buffer: &gltf::Buffer) -> bool {
    buffer
        .extension_value("EXT_meshopt_compression")
        .and_then(|v| v.get("fallback"))
        .and_then(|v| v.as_bool())
        .unwrap_or(false)
}

fn load_buffers(
    ctx: &mut Ctx,
    doc: &gltf::Document,
    base: &Path,
    mut blob: Option<Vec<u8>>,
) -> Result<(), ImportError> {
    for buffer in doc.buffers() {
        let part = Part::Buffer(buffer.index());
        let data = match buffer.source() {
            gltf::buffer::Source::Uri(uri) => read_uri(
                ctx,
                base,
                uri,
                part.clone(),
                Limit::Prefix(buffer.length() as u64),
            )?,
            gltf::buffer::Source::Bin => match blob.take() {
                Some(b) if buffer.index() == 0 => b,
                // A meshopt fallback holds no data: every view of it is decoded from another
                // buffer. Its byteLength is only a claim, so nothing is allocated for it (a
                // byteLength of 2^45 once asked for 32 TB of zeros).
                _ if meshopt_fallback(&buffer) => {
                    ctx.buffers.push(Vec::new());
                    continue;
                }
                _ => {
                    return Err(ctx.err(part, "has no uri and there is no GLB binary chunk".into()));
                }
            },
        };
        let mut data = data;
        if data.len() < buffer.length() {
            return Err(ctx.err(
                part,
                format!(
                    "has {} bytes, byteLength says {}",
                    data.len(),
                    buffer.length()
                ),
            ));
        }
        // Views read within byteLength only (a GLB's binary chunk may be longer).
        data.truncate(buffer.length());
        ctx.buffers.push(data);
    }
    Ok(())
}

fn load_views(ctx: &mut Ctx, doc: &gltf::Document) -> Result<(), ImportError> {
    let mut decoded = 0usize;
    for view in doc.views() {
        let part = Part::BufferView(view.index());
        if let Some(ext) = view.extension_value("EXT_meshopt_compression") {
            let data = decode_meshopt(ctx, ext, view.length())
                .map_err(|m| ctx.err(part.clone(), format!("EXT_meshopt_compression: {m}")))?;
            decoded += data.len();
            if decoded > MAX_DECODED_TOTAL {
                return Err(ctx.err(
                    part,
                    format!(
                        "EXT_meshopt_compression: the views decode to more than {MAX_DECODED_TOTAL} bytes in all"
                    ),
                ));
            }
            ctx.views.push(ViewData::Owned(data));
            continue;
        }
        let buffer = view.buffer().index();
        let range = view.offset()..view.offset().saturating_add(view.length());
        if range.end > ctx.buffers[buffer].len() {
            return Err(ctx.err(
                part,
                format!(
                    "bytes {}..{} lie outside buffer {buffer} ({} bytes)",
                    range.start,
                    range.end,
                    ctx.buffers[buffer].len()
                ),
            ));
        }
        ctx.views.push(ViewData::Slice { buffer, range });
    }
    Ok(())
}

fn decode_meshopt(ctx: &Ctx, ext: &serde_json::Value, view_len: usize) -> Result<Vec<u8>, String> {
    let num = |k: &str| ext.get(k).and_then(|v| v.as_u64()).map(|v| v as usize);
    let buffer = num("buffer").ok_or("missing buffer")?;
    let offset = num("byteOffset").unwrap_or(0);
    let length = num("byteLength").ok_or("missing byteLength")?;
    let stride = num("byteStride").ok_or("missing byteStride")?;
    let count = num("count").ok_or("missing count")?;
    let mode = ext
        .get("mode")
        .and_then(|v| v.as_str())
        .ok_or("missing mode")?;
    let filter = ext.get("filter").and_then(|v| v.as_str()).unwrap_or("NONE");
    let src = ctx
        .buffers
        .get(buffer)
        .and_then(|b| b.get(offset..offset.checked_add(length)?))
        .ok_or_else(|| format!("source bytes {offset}+{length} lie outside buffer {buffer}"))?;
    if stride == 0 || stride > 256 || count.checked_mul(stride).is_none() {
        return Err(format!("bad byteStride {stride} or count {count}"));
    }
    // The view holds count x byteStride bytes (its byteLength should say the same).
    let decoded = (count * stride).max(view_len);
    if decoded > MAX_DECODED_VIEW {
        return Err(format!(
            "count {count} x byteStride {stride} (byteLength {view_len}) is {decoded} decoded bytes, more than the {MAX_DECODED_VIEW} a view may decode to"
        ));
    }
    let mut dst = vec![0u8; decoded];
    // SAFETY: dst holds count * stride bytes and src is a valid slice; meshoptimizer writes at
    // most count * stride bytes and reads at most src.len() bytes.
    let rc = unsafe {
        let d = dst.as_mut_ptr().cast();
        match mode {
            "ATTRIBUTES" => {
                meshopt::ffi::meshopt_decodeVertexBuffer(d, count, stride, src.as_ptr(), src.len())
            }
            "TRIANGLES" if stride == 2 || stride == 4 => {
                meshopt::ffi::meshopt_decodeIndexBuffer(d, count, stride, src.as_ptr(), src.len())
            }
            "INDICES" if stride == 2 || stride == 4 => {
                meshopt::ffi::meshopt_decodeIndexSequence(d, count, stride, src.as_ptr(), src.len())
            }
            _ => return Err(format!("unsupported mode {mode} with byteStride {stride}")),
        }
    };
    if rc != 0 {
        return Err(format!("decoding failed (code {rc})"));
    }
    // SAFETY: as above; the filters rewrite count elements of stride bytes in place.
    unsafe {
        let d = dst.as_mut_ptr().cast();
        match (filter, stride) {
            ("NONE", _) => {}
            ("OCTAHEDRAL", 4 | 8) => meshopt::ffi::meshopt_decodeFilterOct(d, count, stride),
            ("QUATERNION", 8) => meshopt::ffi::meshopt_decodeFilterQuat(d, count, stride),
            ("EXPONENTIAL", s) if s % 4 == 0 => {
                meshopt::ffi::meshopt_decodeFilterExp(d, count, stride)
            }
            ("COLOR", 4 | 8) => meshopt::ffi::meshopt_decodeFilterColor(d, count, stride),
            _ => {
                return Err(format!(
                    "unsupported filter {filter} with byteStride {stride}"
                ));
            }
        }
    }
    Ok(dst)
}

struct Builder<'a> {
    ctx: &'a Ctx,
    doc: &'a gltf::Document,
    base: &'a Path,
    world: Vec<[DVec3; 3]>,
    triangle_node: Vec<u32>,
    material: Vec<u32>,
    uv: Vec<[[Vec2; 3]; 2]>,
    lights: Vec<(
        gltf::khr_lights_punctual::Kind,
        DVec3,
        DVec3,
        Vec3,
        Option<f32>,
        usize,
    )>,
    camera: Option<(DVec3, DVec3, DVec3, f32)>,
    stats: ImportStats,
    texture_map: HashMap<usize, usize>,
    textures: Vec<Texture>,
}

impl Builder<'_> {
    fn texture(&mut self, info: gltf::texture::Info) -> Result<TextureRef, ImportError> {
        let tex = info.texture();
        let idx = match self.texture_map.get(&tex.index()) {
            Some(i) => *i,
            None => {
                let t = self.decode_texture(&tex)?;
                self.textures.push(t);
                self.texture_map
                    .insert(tex.index(), self.textures.len() - 1);
                self.textures.len() - 1
            }
        };
        let mut tex_coord = info.tex_coord();
        let mut transform = [1.0, 0.0, 0.0, 1.0, 0.0, 0.0];
        if let Some(t) = info.texture_transform() {
            let [ox, oy] = t.offset();
            let [sx, sy] = t.scale();
            let (s, c) = t.rotation().sin_cos();
            transform = [c * sx, -s * sx, s * sy, c * sy, ox, oy];
            if let Some(tc) = t.tex_coord() {
                tex_coord = tc;
            }
        }
        Ok(TextureRef {
            texture: idx,
            tex_coord,
            transform,
        })
    }

    fn decode_texture(&self, tex: &gltf::Texture) -> Result<Texture, ImportError> {
        let image = tex.source();
        let part = Part::Image(image.index());
        let bytes = match image.source() {
            gltf::image::Source::View { view, .. } => self.ctx.view_bytes(view.index())?.to_vec(),
            gltf::image::Source::Uri { uri, .. } => read_uri(
                self.ctx,
                self.base,
                uri,
                part.clone(),
                Limit::Whole(MAX_IMAGE_FILE),
            )?,
        };
        let img = image::load_from_memory(&bytes)
            .map_err(|e| self.ctx.err(part, format!("cannot decode: {e}")))?
            .to_rgb8();
        let wrap = |m: gltf::texture::WrappingMode| match m {
            gltf::texture::WrappingMode::ClampToEdge => Wrap::Clamp,
            gltf::texture::WrappingMode::MirroredRepeat => Wrap::Mirror,
            gltf::texture::WrappingMode::Repeat => Wrap::Repeat,
        };
        let s = tex.sampler();
        Ok(Texture {
            width: img.width(),
            height: img.height(),
            srgb: img.pixels().map(|p| p.0).collect(),
            wrap: [wrap(s.wrap_s()), wrap(s.wrap_t())],
        })
    }

    fn materials(&mut self) -> Result<Vec<Material>, ImportError> {
        let mut out = Vec::new();
        for m in self.doc.materials() {
            let pbr = m.pbr_metallic_roughness();
            let base_color_texture = pbr
                .base_color_texture()
                .map(|i| self.texture(i))
                .transpose()?;
            let emissive =
                Vec3::from_array(m.emissive_factor()) * m.emissive_strength().unwrap_or(1.0);
            if !emissive.is_finite() || emissive.min_element() < 0.0 {
                // Negative radiance would subtract light and pass every check downstream.
                return Err(self.ctx.err(
                    Part::Json(format!("materials[{}]", out.len())),
                    format!(
                        "emissive factor x KHR_materials_emissive_strength is {emissive}: emission must be finite and non-negative"
                    ),
                ));
            }
            if emissive.max_element() > crate::scene::MAX_RADIANCE {
                return Err(self.ctx.err(
                    Part::Json(format!("materials[{}]", out.len())),
                    format!(
                        "emissive factor x KHR_materials_emissive_strength is {emissive}, above the {:e} the bake's f32 sums hold; scale the scene's light units down",
                        crate::scene::MAX_RADIANCE
                    ),
                ));
            }
            let emissive_texture = match emissive == Vec3::ZERO {
                true => None,
                false => m.emissive_texture().map(|i| self.texture(i)).transpose()?,
            };
            out.push(Material {
                name: m.name().map(str::to_owned),
                base_color: Vec4::from_array(pbr.base_color_factor()),
                base_color_texture,
                emissive,
                emissive_texture,
                double_sided: m.double_sided(),
            });
        }
        // The default material, for primitives without one.
        out.push(Material::default());
        Ok(out)
    }

    fn node(
        &mut self,
        node: &gltf::Node,
        parent: DMat4,
        depth: usize,
        on_path: &mut [bool],
    ) -> Result<(), ImportError> {
        let part = Part::Node(node.index());
        if on_path[node.index()] {
            return Err(self
                .ctx
                .err(part, "is its own ancestor (cycle in the hierarchy)".into()));
        }
        if depth > MAX_DEPTH {
            return Err(self
                .ctx
                .err(part, format!("is nested deeper than {MAX_DEPTH} levels")));
        }
        let local = node.transform().matrix();
        let local = DMat4::from_cols_array_2d(&local.map(|c| c.map(|v| v as f64)));
        if !local.is_finite() {
            return Err(self.ctx.err(part, "transform is not finite".into()));
        }
        let world = parent * local;
        self.stats.nodes += 1;
        if let Some(mesh) = node.mesh() {
            for prim in mesh.primitives() {
                self.primitive(&mesh, &prim, &world, node.index() as u32)?;
            }
        }
        if let Some(light) = node.light() {
            let pos = world.transform_point3(DVec3::ZERO);
            let dir = world.transform_vector3(DVec3::NEG_Z).normalize_or_zero();
            if dir == DVec3::ZERO && !matches!(light.kind(), gltf::khr_lights_punctual::Kind::Point)
            {
                return Err(self
                    .ctx
                    .err(part, "light direction is degenerate (zero scale)".into()));
            }
            let intensity = Vec3::from_array(light.color()) * light.intensity();
            if !intensity.is_finite() || intensity.min_element() < 0.0 {
                return Err(self.ctx.err(
                    part,
                    format!("light intensity {intensity} is not finite and non-negative"),
                ));
            }
            if intensity.max_element() > crate::scene::MAX_RADIANCE {
                return Err(self.ctx.err(
                    part,
                    format!(
                        "light {}: colour x intensity is {intensity}, above the {:e} the bake's f32 sums hold; scale the scene's light units down",
                        light.index(),
                        crate::scene::MAX_RADIANCE
                    ),
                ));
            }
            if let gltf::khr_lights_punctual::Kind::Spot {
                inner_cone_angle,
                outer_cone_angle,
            } = light.kind()
                && !(0.0 <= inner_cone_angle
                    && inner_cone_angle < outer_cone_angle
                    && outer_cone_angle <= std::f32::consts::FRAC_PI_2)
            {
                // KHR_lights_punctual: 0 <= inner < outer <= pi/2; otherwise the falloff divides
                // by a non-positive width.
                return Err(self.ctx.err(
                    part,
                    format!(
                        "spot light {}: innerConeAngle {inner_cone_angle} and outerConeAngle {outer_cone_angle} must satisfy 0 <= inner < outer <= pi/2",
                        light.index()
                    ),
                ));
            }
            self.lights.push((
                light.kind(),
                pos,
                dir,
                intensity,
                light.range(),
                node.index(),
            ));
        }
        if let (None, Some(cam)) = (&self.camera, node.camera())
            && let gltf::camera::Projection::Perspective(p) = cam.projection()
        {
            self.camera = Some((
                world.transform_point3(DVec3::ZERO),
                world.transform_vector3(DVec3::NEG_Z).normalize_or_zero(),
                world.transform_vector3(DVec3::Y).normalize_or_zero(),
                p.yfov(),
            ));
        }
        on_path[node.index()] = true;
        for child in node.children() {
            self.node(&child, world, depth + 1, on_path)?;
        }
        on_path[node.index()] = false;
        Ok(())
    }

    fn primitive(
        &mut self,
        mesh: &gltf::Mesh,
        prim: &gltf::Primitive,
        world: &DMat4,
        node: u32,
    ) -> Result<(), ImportError> {
        let part = Part::Primitive {
            mesh: mesh.index(),
            primitive: prim.index(),
        };
        let mode = prim.mode();
        if matches!(
            mode,
            Mode::Points | Mode::Lines | Mode::LineLoop | Mode::LineStrip
        ) {
            self.stats.skipped_point_line_primitives += 1;
            return Ok(());
        }
        self.stats.primitives += 1;
        let pos_acc = prim.get(&gltf::Semantic::Positions).ok_or_else(|| {
            self.ctx
                .err(part.clone(), "has no POSITION attribute".into())
        })?;
        // Core glTF positions are floats; integers need KHR_mesh_quantization declared.
        if pos_acc.data_type() != gltf::accessor::DataType::F32
            && !self
                .doc
                .extensions_used()
                .any(|e| e == "KHR_mesh_quantization")
        {
            return Err(self.ctx.err(
                Part::Accessor(pos_acc.index()),
                format!(
                    "POSITION is {:?}, but only float positions are core glTF: quantized positions need KHR_mesh_quantization in extensionsUsed",
                    pos_acc.data_type()
                ),
            ));
        }
        let (pos, _) = accessor::read_f32(self.ctx, &pos_acc, &[3])?;
        let vcount = pos.len() / 3;
        let mut uvs: [Option<Vec<f32>>; 2] = [None, None];
        for (set, slot) in uvs.iter_mut().enumerate() {
            if let Some(a) = prim.get(&gltf::Semantic::TexCoords(set as u32)) {
                let (v, _) = accessor::read_f32(self.ctx, &a, &[2])?;
                if v.len() / 2 != vcount {
                    return Err(self.ctx.err(
                        Part::Accessor(a.index()),
                        format!(
                            "TEXCOORD_{set} has {} elements, POSITION has {vcount}",
                            v.len() / 2
                        ),
                    ));
                }
                *slot = Some(v);
            }
        }
        let indices = match prim.indices() {
            Some(a) => {
                let idx = accessor::read_indices(self.ctx, &a)?;
                if let Some(bad) = idx.iter().find(|i| **i as usize >= vcount) {
                    return Err(self.ctx.err(
                        Part::Accessor(a.index()),
                        format!("index {bad} is out of range (POSITION has {vcount} vertices)"),
                    ));
                }
                idx
            }
            None => (0..vcount as u32).collect(),
        };
        let tris = assemble(mode, &indices);
        let material = prim
            .material()
            .index()
            .map_or(self.doc.materials().len(), |i| i) as u32;
        let flip = world.determinant() < 0.0;
        for mut t in tris {
            if flip {
                t.swap(1, 2);
            }
            let p = t.map(|i| {
                let i = i as usize;
                world.transform_point3(DVec3::new(
                    pos[3 * i] as f64,
                    pos[3 * i + 1] as f64,
                    pos[3 * i + 2] as f64,
                ))
            });
            if !p.iter().all(|v| v.is_finite()) {
                return Err(self
                    .ctx
                    .err(part, "transformed position is not finite".into()));
            }
            // f64 keeps millimetres to 1e12 m, the recentred f32 frame to about 1e4 m of
            // extent at millimetres; beyond MAX_COORDINATE the transforms are broken.
            if let Some(v) = p.iter().find(|v| v.abs().max_element() > MAX_COORDINATE) {
                return Err(self.ctx.err(
                    part,
                    format!(
                        "a transformed position lies {:.3e} m from the origin, beyond {MAX_COORDINATE:e} m: check the node transforms (scale, translation, matrix)",
                        v.abs().max_element()
                    ),
                ));
            }
            if (p[1] - p[0]).cross(p[2] - p[0]).length_squared() <= 0.0 {
                self.stats.skipped_degenerate_triangles += 1;
                continue;
            }
            let uv = [0, 1].map(|s| match &uvs[s] {
                Some(v) => t.map(|i| Vec2::new(v[2 * i as usize], v[2 * i as usize + 1])),
                None => [Vec2::ZERO; 3],
            });
            self.world.push(p);
            self.triangle_node.push(node);
            self.material.push(material);
            self.uv.push(uv);
        }
        Ok(())
    }

    fn finish(self, materials: Vec<Material>, file: PathBuf) -> Result<Scene, ImportError> {
        let node_names = self
            .doc
            .nodes()
            .map(|n| n.name().map(str::to_owned))
            .collect();
        let node_has_mesh = self.doc.nodes().map(|n| n.mesh().is_some()).collect();
        if self.world.is_empty() {
            return Err(self.ctx.err(Part::Scene, "has no triangles".into()));
        }
        if self.world.len() > crate::scene::MAX_TRIANGLES {
            let message = format!(
                "has {} triangles; the BVH indexes at most {}",
                self.world.len(),
                crate::scene::MAX_TRIANGLES
            );
            return Err(self.ctx.err(Part::Scene, message));
        }
        let mut lo = DVec3::splat(f64::INFINITY);
        let mut hi = DVec3::splat(f64::NEG_INFINITY);
        for t in &self.world {
            for p in t {
                lo = lo.min(*p);
                hi = hi.max(*p);
            }
        }
        if (hi - lo).max_element() > MAX_EXTENT {
            let message = format!(
                "spans {:.3e} m, beyond {MAX_EXTENT:e} m: check the node transforms and the units (glTF is in metres)",
                (hi - lo).max_element()
            );
            return Err(self.ctx.err(Part::Scene, message));
        }
        let origin = (lo + hi) * 0.5;
        let positions: Vec<[Vec3; 3]> = self
            .world
            .iter()
            .map(|t| t.map(|p| (p - origin).as_vec3()))
            .collect();
        let lights = self
            .lights
            .iter()
            .map(|(kind, pos, dir, intensity, range, node)| Light {
                kind: match kind {
                    gltf::khr_lights_punctual::Kind::Point => LightKind::Point,
                    gltf::khr_lights_punctual::Kind::Directional => LightKind::Directional,
                    gltf::khr_lights_punctual::Kind::Spot {
                        inner_cone_angle,
                        outer_cone_angle,
                    } => LightKind::Spot {
                        cos_inner: inner_cone_angle.cos(),
                        cos_outer: outer_cone_angle.cos(),
                    },
                },
                position: (*pos - origin).as_vec3(),
                direction: dir.as_vec3(),
                intensity: *intensity,
                range: *range,
                node: Some(*node),
            })
            .collect::<Vec<_>>();
        let camera = self.camera.map(|(p, f, u, yfov)| Camera {
            position: (p - origin).as_vec3(),
            forward: f.as_vec3(),
            up: u.as_vec3(),
            yfov,
        });
        let mut stats = self.stats;
        stats.triangles = positions.len();
        stats.lights = lights.len();
        stats.textures = self.textures.len();
        Ok(Scene {
            source: file,
            origin,
            bounds_min: (lo - origin).as_vec3(),
            bounds_max: (hi - origin).as_vec3(),
            positions,
            material: self.material,
            triangle_node: self.triangle_node,
            node_names,
            node_has_mesh,
            region: None,
            uv: self.uv,
            materials,
            textures: self.textures,
            lights,
            camera,
            stats,
        })
    }
}

/// Triangles (vertex index triples) of a triangle list, strip or fan.
fn assemble(mode: Mode, idx: &[u32]) -> Vec<[u32; 3]> {
    match mode {
        Mode::Triangles => idx.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
        Mode::TriangleStrip => (0..idx.len().saturating_sub(2))
            .map(|i| {
                if i % 2 == 0 {
                    [idx[i], idx[i + 1], idx[i + 2]]
                } else {
                    [idx[i + 1], idx[i], idx[i + 2]]
                }
            })
            .collect(),
        Mode::TriangleFan => (1..idx.len().saturating_sub(1))
            .map(|i| [idx[i], idx[i + 1], idx[0]])
            .collect(),
        _ => Vec::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strips_and_fans() {
        assert_eq!(
            assemble(Mode::TriangleStrip, &[0, 1, 2, 3]),
            vec![[0, 1, 2], [2, 1, 3]]
        );
        assert_eq!(
            assemble(Mode::TriangleFan, &[0, 1, 2, 3]),
            vec![[1, 2, 0], [2, 3, 0]]
        );
        assert!(assemble(Mode::Triangles, &[0, 1]).is_empty());
    }

    #[test]
    fn percent_decoding() {
        assert_eq!(percent_decode("a%20b.bin"), "a b.bin");
        assert_eq!(percent_decode("100%"), "100%");
        assert_eq!(percent_decode("%é.bin"), "%é.bin");
    }
}

//! A layout in binary glTF: its arrays as accessors in the binary buffer, the rest as JSON.
//!
//! ```
//! use lpnn_core::layout::{Layout, Provenance};
//! use lpnn_core::sh::Sh9Rgb;
//! use lpnn_core::tetra::Tetrahedralization;
//! use glam::DVec3;
//!
//! let p: Vec<DVec3> = (0..8)
//!     .map(|i| DVec3::new((i & 1) as f64, (i >> 1 & 1) as f64, (i >> 2) as f64))
//!     .collect();
//! let t = Tetrahedralization::new(&p, 1).unwrap();
//! let prov = Provenance { samples: 64, ..Provenance::default() };
//! let layout = Layout::new(&p, &vec![Sh9Rgb::default(); 8], &[0.0; 8], &t, prov);
//! let glb = layout.to_glb();
//! assert_eq!(Layout::read(&glb).unwrap(), layout);
//! ```
//!
//! The same `extras.lpnn` object in two places: a `.glb` layout file (one scene without nodes)
//! and the scene that `--gltf-out` writes, in the extras of its default scene. It is the JSON
//! layout without `probes`, `tetrahedra` and `hull`; `arrays` names the accessors that hold
//! them instead, so an engine reads 100k probes as a few buffer slices:
//!
//! | `arrays` key | accessor | holds |
//! | --- | --- | --- |
//! | `positions` | VEC3, FLOAT | world positions, metres (f32) |
//! | `positions_f64` | a buffer view, no accessor | the same positions as little-endian f64 x y z: exact |
//! | `sh` | SCALAR, FLOAT, 27 per probe | `conventions.sh_layout` |
//! | `scores` | SCALAR, FLOAT | the method's importance |
//! | `tetrahedra` | VEC4, UNSIGNED_INT | four probe indices each, positively oriented |
//! | `neighbors` | VEC4, UNSIGNED_INT | across the face opposite vertex k; 4294967295 on the hull |
//! | `hull` | VEC3, UNSIGNED_INT | hull triangles, counter-clockwise from outside |
//! | `scenario_sh` | a list: per scenario, SCALAR, FLOAT, 27 per probe | each lighting scenario's SH (version 2; absent for one lighting) |
//!
//! `probe_count`, `tetrahedron_count` and `hull_count` say how many; glTF forbids empty
//! accessors, so the key of an empty array is absent. glTF has no f64 accessor: the exact
//! positions are a plain buffer view, which lpnn reads and engines may ignore.
//!
//! The GLB container (a 12-byte header, a JSON chunk, a binary chunk) is written and read here
//! by hand: it is three fields, and the core crate stays free of a glTF dependency.

use super::{Layout, LayoutError, Probe, Tetrahedron};
use serde_json::{Map, Value, json};

/// The first four bytes of every GLB file.
pub const MAGIC: [u8; 4] = *b"glTF";
const CHUNK_JSON: u32 = 0x4E4F_534A;
const CHUNK_BIN: u32 = 0x004E_4942;
const FLOAT: u32 = 5126;
const UNSIGNED_INT: u32 = 5125;
/// A hull face's neighbour in the `neighbors` accessor (−1 in the JSON layout).
pub const NO_NEIGHBOR: u32 = u32::MAX;

/// Appends `layout`'s arrays to glTF document `doc`: their bytes to `bin`, the bytes of
/// buffer `buffer`, and their buffer views and accessors to `doc`. Returns the `extras.lpnn`
/// object that references them. The caller sets the buffer's `byteLength` to `bin.len()`.
pub fn embed(
    layout: &Layout,
    doc: &mut Map<String, Value>,
    buffer: usize,
    bin: &mut Vec<u8>,
) -> Value {
    let mut out = Writer { doc, buffer, bin };
    let n = layout.probes.len();
    let mut arrays = Map::new();
    arrays.insert("probe_count".into(), json!(n));
    if n > 0 {
        let f32s: Vec<f32> = layout
            .probes
            .iter()
            .flat_map(|p| p.position.map(|x| x as f32))
            .collect();
        let (lo, hi) = min_max::<3>(&f32s);
        let bytes: Vec<u8> = f32s.iter().flat_map(|x| x.to_le_bytes()).collect();
        let a = out.array(&bytes, FLOAT, n, "VEC3", Some((lo, hi)));
        arrays.insert("positions".into(), json!(a));
        let exact: Vec<u8> = layout
            .probes
            .iter()
            .flat_map(|p| p.position)
            .flat_map(f64::to_le_bytes)
            .collect();
        arrays.insert("positions_f64".into(), json!(out.view(&exact)));
        let sh: Vec<u8> = layout
            .probes
            .iter()
            .flat_map(|p| p.sh.iter().flat_map(|c| c.to_le_bytes()))
            .collect();
        let a = out.array(&sh, FLOAT, sh.len() / 4, "SCALAR", None);
        arrays.insert("sh".into(), json!(a));
        let scores: Vec<u8> = layout
            .probes
            .iter()
            .flat_map(|p| p.score.to_le_bytes())
            .collect();
        let a = out.array(&scores, FLOAT, n, "SCALAR", None);
        arrays.insert("scores".into(), json!(a));
        if !layout.scenarios.is_empty() {
            let at: Vec<usize> = layout
                .scenarios
                .iter()
                .map(|sc| {
                    let b: Vec<u8> = sc.sh.iter().flat_map(|c| c.to_le_bytes()).collect();
                    out.array(&b, FLOAT, b.len() / 4, "SCALAR", None)
                })
                .collect();
            arrays.insert("scenario_sh".into(), json!(at));
        }
    }
    let t = layout.tetrahedra.len();
    arrays.insert("tetrahedron_count".into(), json!(t));
    if t > 0 {
        let verts: Vec<u8> = layout
            .tetrahedra
            .iter()
            .flat_map(|t| t.vertices)
            .flat_map(u32::to_le_bytes)
            .collect();
        let a = out.array(&verts, UNSIGNED_INT, t, "VEC4", None);
        arrays.insert("tetrahedra".into(), json!(a));
        let neighbors: Vec<u8> = layout
            .tetrahedra
            .iter()
            .flat_map(|t| t.neighbors)
            .flat_map(|k| u32::try_from(k).unwrap_or(NO_NEIGHBOR).to_le_bytes())
            .collect();
        let a = out.array(&neighbors, UNSIGNED_INT, t, "VEC4", None);
        arrays.insert("neighbors".into(), json!(a));
    }
    let h = layout.hull.len();
    arrays.insert("hull_count".into(), json!(h));
    if h > 0 {
        let faces: Vec<u8> = layout
            .hull
            .iter()
            .flatten()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let a = out.array(&faces, UNSIGNED_INT, h, "VEC3", None);
        arrays.insert("hull".into(), json!(a));
    }
    // Everything but the three arrays, borrowed (a clone of the layout would copy them all).
    #[derive(serde::Serialize)]
    struct Head<'a> {
        format: &'a str,
        version: u32,
        conventions: &'a super::Conventions,
        kind: super::LayoutKind,
        provenance: &'a super::Provenance,
        #[serde(skip_serializing_if = "Vec::is_empty")]
        scenarios: Vec<super::Scenario>,
    }
    // The scenarios without their SH, which the accessors hold.
    let scenarios = layout
        .scenarios
        .iter()
        .map(|sc| super::Scenario {
            name: sc.name.clone(),
            settings: sc.settings.clone(),
            positions_sha256: sc.positions_sha256.clone(),
            sh: Vec::new(),
            metrics: sc.metrics,
        })
        .collect();
    let mut header = serde_json::to_value(Head {
        format: &layout.format,
        version: layout.version,
        conventions: &layout.conventions,
        kind: layout.kind,
        provenance: &layout.provenance,
        scenarios,
    })
    .expect("a layout serialises");
    let obj = header.as_object_mut().expect("a layout is an object");
    obj.insert("arrays".into(), Value::Object(arrays));
    header
}

/// The layout in `extras.lpnn` (`extras`) of a glTF document `doc`, its arrays read from
/// `buffers` (the bytes of each of `doc`'s buffers, `None` where the caller has none), checked
/// as [`Layout::from_json`] checks a JSON layout. A bad part is named (`accessors[4]`).
pub fn extract(
    doc: &Value,
    extras: &Value,
    buffers: &[Option<&[u8]>],
) -> Result<Layout, LayoutError> {
    let fail = |part: &str, m: String| LayoutError::Binary {
        part: part.to_string(),
        message: m,
    };
    let Some(obj) = extras.as_object() else {
        return Err(fail("extras.lpnn", "not an object".into()));
    };
    let Some(arrays) = obj.get("arrays").and_then(Value::as_object) else {
        return Err(fail(
            "extras.lpnn.arrays",
            "missing: not a layout with its arrays in accessors".into(),
        ));
    };
    let mut head = obj.clone();
    head.remove("arrays");
    for k in ["probes", "tetrahedra", "hull"] {
        head.insert(k.into(), json!([]));
    }
    let mut layout: Layout = serde_json::from_value(Value::Object(head))?;
    let count = |key: &str| -> Result<usize, LayoutError> {
        arrays
            .get(key)
            .and_then(Value::as_u64)
            // Probe indices are u32: no count of a layout is larger.
            .filter(|c| *c <= u64::from(u32::MAX))
            .map(|c| c as usize)
            .ok_or_else(|| {
                fail(
                    &format!("extras.lpnn.arrays.{key}"),
                    "missing, or not a count below 2^32".into(),
                )
            })
    };
    let read = Reader { doc, buffers };
    let n = count("probe_count")?;
    let accessor = |key: &str, ty: (u32, &str), count: usize| -> Result<Vec<u8>, LayoutError> {
        if count == 0 {
            return Ok(Vec::new());
        }
        let index = index_at(arrays, key)?;
        read.accessor(index, ty, count)
            .map_err(|m| fail(&format!("extras.lpnn.arrays.{key}: accessors[{index}]"), m))
    };
    let f32s = |b: Vec<u8>| -> Vec<f32> {
        b.chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
            .collect()
    };
    let u32s = |b: Vec<u8>| -> Vec<u32> {
        b.chunks_exact(4)
            .map(|c| u32::from_le_bytes(c.try_into().unwrap()))
            .collect()
    };
    let positions: Vec<[f64; 3]> = if n == 0 {
        Vec::new()
    } else if arrays.contains_key("positions_f64") {
        let index = index_at(arrays, "positions_f64")?;
        let bytes = read.view(index, n * 24).map_err(|m| {
            fail(
                &format!("extras.lpnn.arrays.positions_f64: bufferViews[{index}]"),
                m,
            )
        })?;
        bytes
            .chunks_exact(24)
            .map(|c| {
                std::array::from_fn(|k| f64::from_le_bytes(c[8 * k..8 * k + 8].try_into().unwrap()))
            })
            .collect()
    } else {
        f32s(accessor("positions", (FLOAT, "VEC3"), n)?)
            .chunks_exact(3)
            .map(|c| [c[0], c[1], c[2]].map(f64::from))
            .collect()
    };
    let sh = f32s(accessor("sh", (FLOAT, "SCALAR"), 27 * n)?);
    let scores = f32s(accessor("scores", (FLOAT, "SCALAR"), n)?);
    layout.probes = positions
        .into_iter()
        .zip(sh.chunks_exact(27))
        .zip(scores)
        .map(|((position, sh), score)| Probe {
            position,
            sh: sh.to_vec(),
            score,
        })
        .collect();
    let t = count("tetrahedron_count")?;
    let verts = u32s(accessor("tetrahedra", (UNSIGNED_INT, "VEC4"), t)?);
    let neighbors = u32s(accessor("neighbors", (UNSIGNED_INT, "VEC4"), t)?);
    layout.tetrahedra = verts
        .chunks_exact(4)
        .zip(neighbors.chunks_exact(4))
        .map(|(v, k)| Tetrahedron {
            vertices: v.try_into().unwrap(),
            neighbors: std::array::from_fn(|i| {
                if k[i] == NO_NEIGHBOR {
                    -1
                } else {
                    i64::from(k[i])
                }
            }),
        })
        .collect();
    let h = count("hull_count")?;
    layout.hull = u32s(accessor("hull", (UNSIGNED_INT, "VEC3"), h)?)
        .chunks_exact(3)
        .map(|f| f.try_into().unwrap())
        .collect();
    if !layout.scenarios.is_empty() && n > 0 {
        let key = "extras.lpnn.arrays.scenario_sh";
        let at: Vec<usize> = arrays
            .get("scenario_sh")
            .and_then(Value::as_array)
            .map(|v| {
                v.iter()
                    .filter_map(|x| x.as_u64().map(|x| x as usize))
                    .collect()
            })
            .unwrap_or_default();
        if at.len() != layout.scenarios.len() {
            return Err(fail(
                key,
                format!(
                    "{} accessor indices for {} scenarios",
                    at.len(),
                    layout.scenarios.len()
                ),
            ));
        }
        for (k, (sc, index)) in layout.scenarios.iter_mut().zip(at).enumerate() {
            sc.sh = f32s(
                read.accessor(index, (FLOAT, "SCALAR"), 27 * n)
                    .map_err(|m| fail(&format!("{key}[{k}]: accessors[{index}]"), m))?,
            );
        }
    }
    layout.checked()
}

/// The `extras.lpnn` object of the default scene of glTF document `doc`, if there is one.
pub fn extras_of(doc: &Value) -> Option<&Value> {
    let scene = doc.get("scene").and_then(Value::as_u64).unwrap_or(0) as usize;
    doc.get("scenes")?.get(scene)?.get("extras")?.get("lpnn")
}

/// A GLB file's JSON chunk and binary chunk (if any), or why the bytes are not a GLB.
pub fn split(bytes: &[u8]) -> Result<(&[u8], Option<&[u8]>), LayoutError> {
    let fail = |m: &str| LayoutError::Binary {
        part: "GLB".into(),
        message: m.into(),
    };
    let word = |at: usize| -> Option<u32> {
        Some(u32::from_le_bytes(bytes.get(at..at + 4)?.try_into().ok()?))
    };
    if !bytes.starts_with(&MAGIC) || word(4) != Some(2) {
        return Err(fail("not a version 2 binary glTF"));
    }
    let length = word(8).unwrap_or(0) as usize;
    if length > bytes.len() || length < 20 {
        return Err(fail(&format!(
            "the header says {length} bytes, the file has {}",
            bytes.len()
        )));
    }
    let bytes = &bytes[..length];
    let mut chunks = Vec::new();
    let mut at = 12;
    while at < length {
        let (Some(len), Some(kind)) = (word(at), word(at + 4)) else {
            return Err(fail("a chunk header is cut off"));
        };
        let data = bytes
            .get(at + 8..at + 8 + len as usize)
            .ok_or_else(|| fail("a chunk runs past the end of the file"))?;
        chunks.push((kind, data));
        at += 8 + (len as usize).next_multiple_of(4);
    }
    match chunks.as_slice() {
        [(CHUNK_JSON, json), rest @ ..] => {
            let bin = rest.iter().find(|(k, _)| *k == CHUNK_BIN).map(|(_, d)| *d);
            Ok((json, bin))
        }
        _ => Err(fail("the first chunk is not JSON")),
    }
}

/// A GLB file of JSON `json` and binary chunk `bin`, each padded to four bytes as glTF asks
/// (the JSON with spaces, the binary with zeros).
pub fn join(json: &[u8], bin: Option<&[u8]>) -> Vec<u8> {
    let pad = |b: &[u8], with: u8| {
        let mut v = b.to_vec();
        v.resize(b.len().next_multiple_of(4), with);
        v
    };
    let json = pad(json, b' ');
    let bin = bin.map(|b| pad(b, 0));
    let length = 12 + 8 + json.len() + bin.as_ref().map_or(0, |b| 8 + b.len());
    let mut out = Vec::with_capacity(length);
    out.extend(MAGIC);
    out.extend(2u32.to_le_bytes());
    out.extend((length as u32).to_le_bytes());
    for (kind, data) in [(CHUNK_JSON, Some(&json)), (CHUNK_BIN, bin.as_ref())] {
        if let Some(data) = data {
            out.extend((data.len() as u32).to_le_bytes());
            out.extend(kind.to_le_bytes());
            out.extend(data);
        }
    }
    out
}

impl Layout {
    /// The layout as a binary glTF file of its own: one scene without nodes whose
    /// `extras.lpnn` is the layout, its arrays as accessors (see the module doc).
    pub fn to_glb(&self) -> Vec<u8> {
        let mut doc = Map::new();
        doc.insert(
            "asset".into(),
            json!({"version": "2.0", "generator": concat!("lpnn ", env!("CARGO_PKG_VERSION"))}),
        );
        let mut bin = Vec::new();
        let lpnn = embed(self, &mut doc, 0, &mut bin);
        doc.insert("scene".into(), json!(0));
        doc.insert(
            "scenes".into(),
            json!([{"name": "lpnn layout", "extras": {"lpnn": lpnn}}]),
        );
        if !bin.is_empty() {
            doc.insert("buffers".into(), json!([{"byteLength": bin.len()}]));
        }
        let json = serde_json::to_vec(&Value::Object(doc)).expect("JSON serialises");
        join(&json, (!bin.is_empty()).then_some(&bin[..]))
    }

    /// Reads and checks a layout from a binary glTF file (a `.glb` layout, or a scene written
    /// with `--gltf-out` as GLB) whose arrays lie in its binary chunk.
    pub fn from_glb(bytes: &[u8]) -> Result<Layout, LayoutError> {
        let (json, bin) = split(bytes)?;
        let doc: Value = serde_json::from_slice(json)?;
        let extras = extras_of(&doc).ok_or_else(|| LayoutError::Binary {
            part: "scenes".into(),
            message: "the default scene has no extras.lpnn: not a layout".into(),
        })?;
        // Only the first buffer, without a URI, is the binary chunk; others are not in the file.
        let first_is_bin = doc
            .pointer("/buffers/0")
            .is_some_and(|b| b.get("uri").is_none());
        let buffers = [if first_is_bin { bin } else { None }];
        extract(&doc, extras, &buffers)
    }
}

fn index_at(arrays: &Map<String, Value>, key: &str) -> Result<usize, LayoutError> {
    arrays
        .get(key)
        .and_then(Value::as_u64)
        .map(|i| i as usize)
        .ok_or_else(|| LayoutError::Binary {
            part: format!("extras.lpnn.arrays.{key}"),
            message: "missing or not an index".into(),
        })
}

fn min_max<const K: usize>(values: &[f32]) -> ([f32; K], [f32; K]) {
    let mut lo = [f32::INFINITY; K];
    let mut hi = [f32::NEG_INFINITY; K];
    for c in values.chunks_exact(K) {
        for k in 0..K {
            lo[k] = lo[k].min(c[k]);
            hi[k] = hi[k].max(c[k]);
        }
    }
    (lo, hi)
}

struct Writer<'a> {
    doc: &'a mut Map<String, Value>,
    buffer: usize,
    bin: &'a mut Vec<u8>,
}

impl Writer<'_> {
    /// A buffer view of `bytes`, aligned to 8 bytes (so that f64 views are aligned too).
    fn view(&mut self, bytes: &[u8]) -> usize {
        self.bin.resize(self.bin.len().next_multiple_of(8), 0);
        let offset = self.bin.len();
        self.bin.extend_from_slice(bytes);
        push(
            self.doc,
            "bufferViews",
            json!({"buffer": self.buffer, "byteOffset": offset, "byteLength": bytes.len()}),
        )
    }

    /// `bytes` in a buffer view of their own, and an accessor of them.
    fn array(
        &mut self,
        bytes: &[u8],
        component: u32,
        count: usize,
        ty: &str,
        bounds: Option<([f32; 3], [f32; 3])>,
    ) -> usize {
        let view = self.view(bytes);
        let mut a =
            json!({"bufferView": view, "componentType": component, "count": count, "type": ty});
        if let Some((lo, hi)) = bounds {
            a["min"] = json!(lo);
            a["max"] = json!(hi);
        }
        push(self.doc, "accessors", a)
    }
}

fn push(doc: &mut Map<String, Value>, key: &str, item: Value) -> usize {
    let list = doc.entry(key).or_insert_with(|| json!([]));
    if !list.is_array() {
        *list = json!([]);
    }
    let list = list.as_array_mut().expect("an array");
    list.push(item);
    list.len() - 1
}

struct Reader<'a> {
    doc: &'a Value,
    buffers: &'a [Option<&'a [u8]>],
}

impl Reader<'_> {
    /// The `len` bytes at the start of buffer view `index`.
    fn view(&self, index: usize, len: usize) -> Result<&[u8], String> {
        let v = self
            .doc
            .pointer(&format!("/bufferViews/{index}"))
            .ok_or("no such buffer view")?;
        let field = |k: &str| v.get(k).and_then(Value::as_u64).map(|x| x as usize);
        let buffer = field("buffer").ok_or("bufferView.buffer missing")?;
        let offset = field("byteOffset").unwrap_or(0);
        let length = field("byteLength").ok_or("bufferView.byteLength missing")?;
        if v.get("byteStride").is_some() {
            return Err("a strided buffer view: lpnn writes its arrays tightly packed".into());
        }
        let data = self
            .buffers
            .get(buffer)
            .copied()
            .flatten()
            .ok_or_else(|| format!("buffer {buffer} is not in the file"))?;
        if length < len {
            return Err(format!("{length} bytes, {len} expected"));
        }
        offset
            .checked_add(len)
            .and_then(|end| data.get(offset..end))
            .ok_or_else(|| {
                format!(
                    "bytes {offset}.. lie past the end of buffer {buffer} ({} bytes)",
                    data.len()
                )
            })
    }

    /// The bytes of accessor `index`, which must be of component type and type `ty` and hold
    /// `count` elements.
    fn accessor(&self, index: usize, ty: (u32, &str), count: usize) -> Result<Vec<u8>, String> {
        let a = self
            .doc
            .pointer(&format!("/accessors/{index}"))
            .ok_or("no such accessor")?;
        let component = a.get("componentType").and_then(Value::as_u64);
        let kind = a.get("type").and_then(Value::as_str);
        if component != Some(u64::from(ty.0)) || kind != Some(ty.1) {
            return Err(format!(
                "{kind:?} of component type {component:?}, expected {} of {}",
                ty.1, ty.0
            ));
        }
        if a.get("count").and_then(Value::as_u64) != Some(count as u64) {
            return Err(format!("count {:?}, expected {count}", a.get("count")));
        }
        if a.get("sparse").is_some() {
            return Err("sparse: lpnn writes its arrays dense".into());
        }
        let view = a
            .get("bufferView")
            .and_then(Value::as_u64)
            .ok_or("no bufferView")? as usize;
        let width = match ty.1 {
            "VEC4" => 16,
            "VEC3" => 12,
            _ => 4,
        };
        let offset = a.get("byteOffset").and_then(Value::as_u64).unwrap_or(0) as usize;
        let end = offset
            .checked_add(count * width)
            .ok_or("byteOffset past any buffer")?;
        let bytes = self
            .view(view, end)
            .map_err(|m| format!("bufferViews[{view}]: {m}"))?;
        Ok(bytes[offset..].to_vec())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::layout::Provenance;
    use crate::sh::Sh9Rgb;
    use crate::tetra::Tetrahedralization;
    use glam::DVec3;

    fn layout(n: usize) -> Layout {
        use rand::Rng;
        let mut rng = crate::rng::stream(5, 0, 0);
        let p: Vec<DVec3> = (0..n)
            .map(|_| {
                DVec3::new(rng.random(), rng.random(), rng.random()) * 10.0
                    + DVec3::splat(1e3 / 3.0)
            })
            .collect();
        let sh: Vec<Sh9Rgb> = (0..n)
            .map(|i| {
                let f: [f32; 27] = std::array::from_fn(|k| (i * 27 + k) as f32 * 0.01);
                Sh9Rgb::from_flat(&f)
            })
            .collect();
        let scores: Vec<f32> = (0..n).map(|i| i as f32).collect();
        let t = Tetrahedralization::new(&p, 3).unwrap();
        let prov = Provenance {
            samples: 64,
            ..Provenance::default()
        };
        Layout::new(&p, &sh, &scores, &t, prov)
    }

    #[test]
    fn a_glb_layout_reads_back_bit_identical() {
        for n in [1, 2, 3, 40] {
            let l = layout(n);
            let glb = l.to_glb();
            assert_eq!(glb.len() % 4, 0);
            assert_eq!(Layout::read(&glb).unwrap(), l, "{n} probes");
            assert_eq!(Layout::read(&l.to_json()).unwrap(), l);
        }
    }

    #[test]
    fn accessors_of_the_wrong_shape_are_named() {
        let l = layout(30);
        let glb = l.to_glb();
        let (json, bin) = split(&glb).unwrap();
        let doc: Value = serde_json::from_slice(json).unwrap();
        let sh = extras_of(&doc).unwrap()["arrays"]["sh"].as_u64().unwrap();
        for (edit, words) in [
            ((format!("/accessors/{sh}/count"), json!(3)), "count"),
            (
                (format!("/accessors/{sh}/type"), json!("VEC3")),
                "expected SCALAR",
            ),
            (
                (format!("/accessors/{sh}/bufferView"), json!(99)),
                "no such buffer view",
            ),
            (
                (
                    "/buffers/0".to_string(),
                    json!({"uri": "x.bin", "byteLength": 1}),
                ),
                "not in the file",
            ),
            (
                (
                    "/scenes/0/extras/lpnn/arrays/probe_count".to_string(),
                    json!("x"),
                ),
                "probe_count",
            ),
        ] {
            let mut d = doc.clone();
            *d.pointer_mut(&edit.0)
                .unwrap_or_else(|| panic!("{}", edit.0)) = edit.1;
            let bytes = join(&serde_json::to_vec(&d).unwrap(), bin);
            let e = Layout::read(&bytes).expect_err(&edit.0).to_string();
            assert!(e.contains(words), "{}: {e}", edit.0);
        }
        // A cut file, and a buffer view that runs past its buffer.
        let e = Layout::read(&glb[..glb.len() - 8]).unwrap_err().to_string();
        assert!(e.contains("GLB"), "{e}");
        let mut d = doc.clone();
        let view = doc["accessors"][sh as usize]["bufferView"]
            .as_u64()
            .unwrap() as usize;
        d["bufferViews"][view]["byteOffset"] = json!(1 << 30);
        let e = Layout::read(&join(&serde_json::to_vec(&d).unwrap(), bin)).unwrap_err();
        assert!(e.to_string().contains("past the end"), "{e}");
        // What the JSON reader refuses, the binary one refuses too.
        let mut bad = l.clone();
        bad.tetrahedra[0].vertices[0] = 1000;
        let e = Layout::read(&bad.to_glb()).unwrap_err().to_string();
        assert!(e.contains("tetrahedra[0]"), "{e}");
    }

    #[test]
    fn without_the_exact_view_the_f32_positions_are_read() {
        let l = layout(12);
        let (json, bin) = split(&l.to_glb())
            .map(|(j, b)| (j.to_vec(), b.map(<[u8]>::to_vec)))
            .unwrap();
        let mut doc: Value = serde_json::from_slice(&json).unwrap();
        doc["scenes"][0]["extras"]["lpnn"]["arrays"]
            .as_object_mut()
            .unwrap()
            .remove("positions_f64");
        let back = Layout::read(&join(&serde_json::to_vec(&doc).unwrap(), bin.as_deref())).unwrap();
        for (a, b) in back.probes.iter().zip(&l.probes) {
            for k in 0..3 {
                assert_eq!(a.position[k], b.position[k] as f32 as f64);
            }
        }
    }
}

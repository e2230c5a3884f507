//! Scene generation for tests and benchmarks: a small GLB writer ([`Gltf`]) and generated
//! levels ([`levels`]): boxes, rooms, corridors and atria with pillars, of any size.
//!
//! Everything is glTF's frame (right-handed, +Y up, metres). Faces wind counter-clockwise seen
//! from the side their normal points to.

pub mod levels;

use serde_json::{Value, json};

/// A glTF document under construction, written as GLB. The JSON is public so tests can break
/// it on purpose.
#[derive(Clone, Debug)]
pub struct Gltf {
    pub json: Value,
    pub bin: Vec<u8>,
}

impl Default for Gltf {
    fn default() -> Self {
        Self::new()
    }
}

fn push(v: &mut Value, key: &str, item: Value) -> usize {
    let arr = v
        .as_object_mut()
        .expect("object")
        .entry(key)
        .or_insert_with(|| json!([]))
        .as_array_mut()
        .expect("array");
    arr.push(item);
    arr.len() - 1
}

impl Gltf {
    pub fn new() -> Gltf {
        Gltf {
            json: json!({
                "asset": {"version": "2.0", "generator": "lpnn-tests"},
                "scene": 0,
                "scenes": [{"nodes": []}],
            }),
            bin: Vec::new(),
        }
    }

    fn view(&mut self, bytes: &[u8], target: Option<u32>) -> usize {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let offset = self.bin.len();
        self.bin.extend_from_slice(bytes);
        let mut v = json!({"buffer": 0, "byteOffset": offset, "byteLength": bytes.len()});
        if let Some(t) = target {
            v["target"] = json!(t);
        }
        push(&mut self.json, "bufferViews", v)
    }

    /// A VEC3 float accessor (with min and max where finite).
    pub fn positions(&mut self, p: &[[f32; 3]]) -> usize {
        let bytes: Vec<u8> = p.iter().flatten().flat_map(|f| f.to_le_bytes()).collect();
        let view = self.view(&bytes, Some(34962));
        let mut lo = [f32::INFINITY; 3];
        let mut hi = [f32::NEG_INFINITY; 3];
        for v in p {
            for k in 0..3 {
                lo[k] = lo[k].min(v[k]);
                hi[k] = hi[k].max(v[k]);
            }
        }
        let mut acc =
            json!({"bufferView": view, "componentType": 5126, "count": p.len(), "type": "VEC3"});
        // Bounds only when finite: JSON has no infinity, and tests feed non-finite positions.
        if lo.iter().chain(&hi).all(|v| v.is_finite()) {
            acc["min"] = json!(lo);
            acc["max"] = json!(hi);
        }
        push(&mut self.json, "accessors", acc)
    }

    /// A VEC2 float accessor.
    pub fn uvs(&mut self, uv: &[[f32; 2]]) -> usize {
        let bytes: Vec<u8> = uv.iter().flatten().flat_map(|f| f.to_le_bytes()).collect();
        let view = self.view(&bytes, Some(34962));
        push(
            &mut self.json,
            "accessors",
            json!({"bufferView": view, "componentType": 5126, "count": uv.len(), "type": "VEC2"}),
        )
    }

    /// A u32 index accessor.
    pub fn indices(&mut self, idx: &[u32]) -> usize {
        let bytes: Vec<u8> = idx.iter().flat_map(|i| i.to_le_bytes()).collect();
        let view = self.view(&bytes, Some(34963));
        push(
            &mut self.json,
            "accessors",
            json!({"bufferView": view, "componentType": 5125, "count": idx.len(), "type": "SCALAR"}),
        )
    }

    /// A Lambertian material; `emissive` is the factor, `strength` the emissive strength.
    pub fn material(
        &mut self,
        base: [f32; 3],
        emissive: [f32; 3],
        strength: Option<f32>,
        double_sided: bool,
    ) -> usize {
        let mut m = json!({
            "pbrMetallicRoughness": {"baseColorFactor": [base[0], base[1], base[2], 1.0], "metallicFactor": 0.0},
            "emissiveFactor": emissive,
            "doubleSided": double_sided,
        });
        if let Some(s) = strength {
            m["extensions"] = json!({"KHR_materials_emissive_strength": {"emissiveStrength": s}});
            self.uses("KHR_materials_emissive_strength", false);
        }
        push(&mut self.json, "materials", m)
    }

    /// Declares an extension used (and required).
    pub fn uses(&mut self, ext: &str, required: bool) {
        for key in ["extensionsUsed"]
            .into_iter()
            .chain(required.then_some("extensionsRequired"))
        {
            let have = self
                .json
                .get(key)
                .and_then(|v| v.as_array())
                .is_some_and(|a| a.iter().any(|e| e == ext));
            if !have {
                push(&mut self.json, key, json!(ext));
            }
        }
    }

    /// A mesh of one primitive (mode 4 = triangles) and returns its index.
    pub fn mesh(
        &mut self,
        positions: &[[f32; 3]],
        indices: Option<&[u32]>,
        material: Option<usize>,
        mode: u32,
    ) -> usize {
        let pos = self.positions(positions);
        let mut prim = json!({"attributes": {"POSITION": pos}, "mode": mode});
        if let Some(i) = indices {
            prim["indices"] = json!(self.indices(i));
        }
        if let Some(m) = material {
            prim["material"] = json!(m);
        }
        push(&mut self.json, "meshes", json!({"primitives": [prim]}))
    }

    /// A node (any JSON: mesh, matrix, TRS, children, extensions) and returns its index.
    pub fn node(&mut self, node: Value) -> usize {
        push(&mut self.json, "nodes", node)
    }

    /// Makes node `n` a root of the scene.
    pub fn root(&mut self, n: usize) {
        self.json["scenes"][0]["nodes"]
            .as_array_mut()
            .expect("nodes")
            .push(json!(n));
    }

    /// A root node holding a mesh.
    pub fn instance(&mut self, mesh: usize) -> usize {
        let n = self.node(json!({"mesh": mesh}));
        self.root(n);
        n
    }

    /// A `KHR_lights_punctual` light (JSON of the light) on a new root node (JSON of the node,
    /// without the extension) and returns the node.
    pub fn light(&mut self, light: Value, mut node: Value) -> usize {
        self.uses("KHR_lights_punctual", false);
        let lights = self
            .json
            .as_object_mut()
            .expect("object")
            .entry("extensions")
            .or_insert_with(|| json!({}))
            .as_object_mut()
            .expect("object")
            .entry("KHR_lights_punctual")
            .or_insert_with(|| json!({"lights": []}));
        let arr = lights["lights"].as_array_mut().expect("lights");
        arr.push(light);
        let index = arr.len() - 1;
        node["extensions"] = json!({"KHR_lights_punctual": {"light": index}});
        let n = self.node(node);
        self.root(n);
        n
    }

    /// The GLB bytes.
    pub fn to_glb(&self) -> Vec<u8> {
        let mut doc = self.json.clone();
        if !self.bin.is_empty() {
            doc["buffers"] = json!([{"byteLength": self.bin.len()}]);
        }
        let mut js = serde_json::to_vec(&doc).expect("json");
        while !js.len().is_multiple_of(4) {
            js.push(b' ');
        }
        let mut bin = self.bin.clone();
        while !bin.len().is_multiple_of(4) {
            bin.push(0);
        }
        let total = 12 + 8 + js.len() + if bin.is_empty() { 0 } else { 8 + bin.len() };
        let mut out = Vec::with_capacity(total);
        out.extend_from_slice(b"glTF");
        out.extend_from_slice(&2u32.to_le_bytes());
        out.extend_from_slice(&(total as u32).to_le_bytes());
        out.extend_from_slice(&(js.len() as u32).to_le_bytes());
        out.extend_from_slice(b"JSON");
        out.extend_from_slice(&js);
        if !bin.is_empty() {
            out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
            out.extend_from_slice(b"BIN\0");
            out.extend_from_slice(&bin);
        }
        out
    }

    /// Writes the GLB to `path`.
    pub fn write(&self, path: &std::path::Path) -> std::io::Result<()> {
        std::fs::write(path, self.to_glb())
    }
}
pub mod procedural;
pub mod scenarios;

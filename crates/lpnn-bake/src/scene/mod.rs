//! The imported scene: world-space triangles, materials, textures, lights and a camera.
//!
//! Frame: glTF's, right-handed, +Y up, metres. Geometry is stored *recentred*: every position
//! here is `world − origin`, with `origin` the centre of the scene's bounds kept in f64, so that a
//! level far from the world origin keeps its f32 precision. Convert back with
//! [`Scene::to_world`]. Triangles wind counter-clockwise seen from their front (glTF's rule;
//! mirrored nodes are re-wound at import so this holds in world space).

pub mod import;

/// The most triangles a scene may have: the BVH's leaves pack the first triangle into 29 bits.
pub const MAX_TRIANGLES: usize = 1 << 29;

/// The brightest light the bake takes, in the scene's units (radiance for emission and skies,
/// candela for point and spot lights, lux for suns): radiance is accumulated and squared in
/// f32 (whose largest value is 3.4e38), so a light at 1e38 made the VVP21 figures NaN. Brighter
/// inputs are refused at import with this limit; scale the scene's light units down.
pub const MAX_RADIANCE: f32 = 1e15;

use glam::{DVec3, Vec2, Vec3, Vec4};
use std::path::PathBuf;

/// Everything the baker needs from a scene file.
#[derive(Clone, Debug, Default)]
pub struct Scene {
    /// The file it came from.
    pub source: PathBuf,
    /// World position of the local frame's origin (the bounds' centre), metres.
    pub origin: DVec3,
    /// Triangle vertices, local frame.
    pub positions: Vec<[Vec3; 3]>,
    /// Per triangle: material index into `materials`.
    pub material: Vec<u32>,
    /// Per triangle: texture coordinates of sets 0 and 1 (zero where the primitive has none).
    pub uv: Vec<[[Vec2; 3]; 2]>,
    pub materials: Vec<Material>,
    pub textures: Vec<Texture>,
    pub lights: Vec<Light>,
    pub camera: Option<Camera>,
    /// Per triangle: the glTF node whose mesh it came from (an index into `node_names`).
    pub triangle_node: Vec<u32>,
    /// Every glTF node's name, by node index (`None` where unnamed).
    pub node_names: Vec<Option<String>>,
    /// The mesh that marks the reach region ([`Scene::take_region`]), kept out of the geometry.
    pub region: Option<RegionMesh>,
    /// Local-frame bounds of the triangles.
    pub bounds_min: Vec3,
    pub bounds_max: Vec3,
    pub stats: ImportStats,
    /// Nodes by index: whether each has a mesh (for [`Scene::take_region`]'s errors).
    pub node_has_mesh: Vec<bool>,
}

/// The triangles of the nodes that mark a reach region (`lpnn_core::reach::Reach::Mesh`),
/// local frame like the scene's.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RegionMesh {
    /// The nodes' name.
    pub name: String,
    /// The glTF node indices it came from.
    pub nodes: Vec<usize>,
    pub triangles: Vec<[Vec3; 3]>,
    /// Whether every edge is shared by exactly two triangles (vertices welded at 0.1 mm): then
    /// the region is its inside, else the band above it.
    pub closed: bool,
}

impl RegionMesh {
    /// Whether `triangles` close a volume: every edge, its ends welded on a 0.1 mm grid, used by
    /// exactly two triangles.
    pub fn is_closed(triangles: &[[Vec3; 3]]) -> bool {
        use std::collections::HashMap;
        let key = |p: Vec3| (p * 1e4).round().as_ivec3().to_array();
        let mut edges: HashMap<([i32; 3], [i32; 3]), u32> = HashMap::new();
        for t in triangles {
            for k in 0..3 {
                let (a, b) = (key(t[k]), key(t[(k + 1) % 3]));
                *edges
                    .entry(if a < b { (a, b) } else { (b, a) })
                    .or_default() += 1;
            }
        }
        !edges.is_empty() && edges.values().all(|n| *n == 2)
    }
}

/// A region node that cannot mark a region.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RegionError {
    #[error(
        "{}: no node is named {name:?} (the reach region); the named nodes are: {}",
        .file.display(),
        if .names.is_empty() { "none".to_string() } else { .names.join(", ") }
    )]
    Missing {
        file: PathBuf,
        name: String,
        names: Vec<String>,
    },
    #[error("{}: node {node} {name:?} (the reach region) has no mesh", .file.display())]
    NotAMesh {
        file: PathBuf,
        node: usize,
        name: String,
    },
    #[error(
        "{}: node {node} {name:?} (the reach region) has no triangles (points, lines or only degenerate faces)",
        .file.display()
    )]
    Empty {
        file: PathBuf,
        node: usize,
        name: String,
    },
    #[error("{}: every triangle belongs to the region {name:?}; no geometry is left to bake", .file.display())]
    NothingElse { file: PathBuf, name: String },
}

/// What import met and left out.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct ImportStats {
    pub nodes: usize,
    pub primitives: usize,
    pub triangles: usize,
    /// Primitives of points or lines, skipped.
    pub skipped_point_line_primitives: usize,
    /// Zero-area triangles, skipped.
    pub skipped_degenerate_triangles: usize,
    pub lights: usize,
    pub textures: usize,
}

/// A Lambertian material with emission.
#[derive(Clone, Debug, PartialEq)]
pub struct Material {
    pub name: Option<String>,
    /// Linear RGBA base colour factor.
    pub base_color: Vec4,
    pub base_color_texture: Option<TextureRef>,
    /// Linear emitted radiance: emissive factor × `KHR_materials_emissive_strength`.
    pub emissive: Vec3,
    pub emissive_texture: Option<TextureRef>,
    pub double_sided: bool,
}

impl Default for Material {
    /// glTF's default material: white, not emissive, single-sided.
    fn default() -> Self {
        Material {
            name: None,
            base_color: Vec4::ONE,
            base_color_texture: None,
            emissive: Vec3::ZERO,
            emissive_texture: None,
            double_sided: false,
        }
    }
}

/// A texture as a material uses it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TextureRef {
    pub texture: usize,
    /// Texture coordinate set (0 or 1).
    pub tex_coord: u32,
    /// `KHR_texture_transform` as uv' = T · R · S · uv, column-major 2x3 (identity without it).
    pub transform: [f32; 6],
}

/// How a texture repeats outside [0, 1].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Wrap {
    Repeat,
    Clamp,
    Mirror,
}

/// An sRGB-encoded RGB texture (8 bits per channel), decoded to linear when sampled.
#[derive(Clone, Debug, PartialEq)]
pub struct Texture {
    pub width: u32,
    pub height: u32,
    pub srgb: Vec<[u8; 3]>,
    pub wrap: [Wrap; 2],
}

/// sRGB 8-bit values decoded to linear, the table every texture lookup uses (the GPU backend
/// uploads the same one).
pub(crate) fn srgb_lut() -> &'static [f32; 256] {
    static LUT: std::sync::OnceLock<[f32; 256]> = std::sync::OnceLock::new();
    LUT.get_or_init(|| {
        let mut t = [0.0; 256];
        for (i, v) in t.iter_mut().enumerate() {
            let c = i as f32 / 255.0;
            *v = if c <= 0.04045 {
                c / 12.92
            } else {
                ((c + 0.055) / 1.055).powf(2.4)
            };
        }
        t
    })
}

fn wrap_coord(x: i64, n: u32, mode: Wrap) -> u32 {
    let n = n as i64;
    (match mode {
        Wrap::Repeat => x.rem_euclid(n),
        Wrap::Clamp => x.clamp(0, n - 1),
        Wrap::Mirror => {
            let p = x.rem_euclid(2 * n);
            if p < n { p } else { 2 * n - 1 - p }
        }
    }) as u32
}

impl Texture {
    /// Bilinear, linear-RGB sample at texture coordinates `uv` (glTF: origin top-left).
    pub fn sample(&self, uv: Vec2) -> Vec3 {
        let lut = srgb_lut();
        let x = uv.x * self.width as f32 - 0.5;
        let y = uv.y * self.height as f32 - 0.5;
        if !(x.is_finite() && y.is_finite()) {
            return Vec3::ZERO;
        }
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let mut out = Vec3::ZERO;
        for (dx, dy, w) in [
            (0, 0, (1.0 - fx) * (1.0 - fy)),
            (1, 0, fx * (1.0 - fy)),
            (0, 1, (1.0 - fx) * fy),
            (1, 1, fx * fy),
        ] {
            let px = wrap_coord(x0 as i64 + dx, self.width, self.wrap[0]);
            let py = wrap_coord(y0 as i64 + dy, self.height, self.wrap[1]);
            let t = self.srgb[(py * self.width + px) as usize];
            out += Vec3::new(lut[t[0] as usize], lut[t[1] as usize], lut[t[2] as usize]) * w;
        }
        out
    }
}

/// A `KHR_lights_punctual` light, in the local frame. Intensities are glTF's physical units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Light {
    pub kind: LightKind,
    /// Position, local frame (unused for directional lights).
    pub position: Vec3,
    /// Unit direction the light travels (the node's −Z).
    pub direction: Vec3,
    /// Colour × intensity: candela for point and spot lights, lux for directional ones.
    pub intensity: Vec3,
    /// Distance at which the light's influence ends (smooth window), metres.
    pub range: Option<f32>,
    /// The glTF node that carries it (an index into [`Scene::node_names`]); `None` for a
    /// light that no node of the file carries (a scenario's added sun).
    pub node: Option<usize>,
}

/// The light's type.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LightKind {
    Point,
    /// Cosines of the inner and outer cone angles.
    Spot {
        cos_inner: f32,
        cos_outer: f32,
    },
    Directional,
}

impl Light {
    /// Irradiance (on a surface facing the light) and the unit direction *toward* the light at
    /// local point `p`, with the distance to it (infinite for directional lights). None where
    /// the light does not reach (outside the cone or range).
    pub fn incident(&self, p: Vec3) -> Option<(Vec3, Vec3, f32)> {
        match self.kind {
            LightKind::Directional => Some((self.intensity, -self.direction, f32::INFINITY)),
            LightKind::Point | LightKind::Spot { .. } => {
                let to = self.position - p;
                let d2 = to.length_squared();
                if d2 <= 1e-12 {
                    return None;
                }
                let d = d2.sqrt();
                let wi = to / d;
                let mut atten = 1.0 / d2;
                if let Some(r) = self.range {
                    // glTF's recommended window: clamp(1 − (d/r)⁴, 0, 1).
                    atten *= (1.0 - (d / r).powi(4)).clamp(0.0, 1.0);
                }
                if let LightKind::Spot {
                    cos_inner,
                    cos_outer,
                } = self.kind
                {
                    let cd = (-wi).dot(self.direction);
                    let t = ((cd - cos_outer) / (cos_inner - cos_outer).max(1e-4)).clamp(0.0, 1.0);
                    atten *= t * t;
                }
                (atten > 0.0).then_some((self.intensity * atten, wi, d))
            }
        }
    }
}

/// A perspective camera, local frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    pub position: Vec3,
    /// Unit vectors: where it looks (the node's −Z) and its up (+Y).
    pub forward: Vec3,
    pub up: Vec3,
    /// Vertical field of view, radians.
    pub yfov: f32,
}

impl Scene {
    /// World position of a local-frame point.
    pub fn to_world(&self, p: Vec3) -> DVec3 {
        self.origin + p.as_dvec3()
    }

    /// Local-frame position of a world point.
    pub fn to_local(&self, p: DVec3) -> Vec3 {
        (p - self.origin).as_vec3()
    }

    /// Number of triangles.
    /// Moves the triangles of every node named `name` out of the geometry into
    /// [`Scene::region`] and shrinks the bounds to what is left: a node that marks a region is
    /// not geometry. Refuses a name no node has (listing the names there are), a node without
    /// a mesh or without triangles, and a scene that would be left with no geometry.
    pub fn take_region(&mut self, name: &str) -> Result<(), RegionError> {
        let file = self.source.clone();
        let nodes: Vec<usize> = (0..self.node_names.len())
            .filter(|i| self.node_names[*i].as_deref() == Some(name))
            .collect();
        if nodes.is_empty() {
            let mut names: Vec<String> = self.node_names.iter().flatten().cloned().collect();
            names.sort();
            names.dedup();
            return Err(RegionError::Missing {
                file,
                name: name.to_string(),
                names: names.into_iter().map(|n| format!("{n:?}")).collect(),
            });
        }
        let err_node = |node: usize| (file.clone(), node, name.to_string());
        if let Some(&n) = nodes
            .iter()
            .find(|n| !self.node_has_mesh.get(**n).copied().unwrap_or(false))
        {
            let (file, node, name) = err_node(n);
            return Err(RegionError::NotAMesh { file, node, name });
        }
        let is_region: Vec<bool> = self
            .triangle_node
            .iter()
            .map(|n| nodes.contains(&(*n as usize)))
            .collect();
        for &n in &nodes {
            if !self.triangle_node.iter().any(|t| *t as usize == n) {
                let (file, node, name) = err_node(n);
                return Err(RegionError::Empty { file, node, name });
            }
        }
        if is_region.iter().all(|r| *r) {
            return Err(RegionError::NothingElse {
                file,
                name: name.to_string(),
            });
        }
        let triangles: Vec<[Vec3; 3]> = (self.positions.iter().zip(&is_region))
            .filter(|(_, r)| **r)
            .map(|(t, _)| *t)
            .collect();
        fn keep_others<T>(v: &mut Vec<T>, is_region: &[bool]) {
            let mut r = is_region.iter();
            v.retain(|_| !r.next().copied().unwrap_or(false));
        }
        keep_others(&mut self.positions, &is_region);
        keep_others(&mut self.material, &is_region);
        keep_others(&mut self.uv, &is_region);
        keep_others(&mut self.triangle_node, &is_region);
        let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
        for p in self.positions.iter().flatten() {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
        self.bounds_min = lo;
        self.bounds_max = hi;
        self.stats.triangles = self.positions.len();
        let closed = RegionMesh::is_closed(&triangles);
        self.region = Some(RegionMesh {
            name: name.to_string(),
            nodes,
            triangles,
            closed,
        });
        Ok(())
    }

    pub fn triangle_count(&self) -> usize {
        self.positions.len()
    }

    /// Base colour (linear RGB) at barycentrics (u, v) of triangle `tri`.
    pub fn albedo(&self, tri: usize, u: f32, v: f32) -> Vec3 {
        let m = &self.materials[self.material[tri] as usize];
        let base = m.base_color.truncate();
        match m.base_color_texture {
            Some(t) => base * self.sample_texture(tri, u, v, &t),
            None => base,
        }
    }

    /// Emitted radiance (linear RGB) at barycentrics (u, v) of triangle `tri`, seen from the
    /// front, or from either side for double-sided materials.
    pub fn emission(&self, tri: usize, u: f32, v: f32, front_face: bool) -> Vec3 {
        let m = &self.materials[self.material[tri] as usize];
        if m.emissive == Vec3::ZERO || !(front_face || m.double_sided) {
            return Vec3::ZERO;
        }
        match m.emissive_texture {
            Some(t) => m.emissive * self.sample_texture(tri, u, v, &t),
            None => m.emissive,
        }
    }

    fn sample_texture(&self, tri: usize, u: f32, v: f32, t: &TextureRef) -> Vec3 {
        let uvs = &self.uv[tri][t.tex_coord.min(1) as usize];
        let uv = uvs[0] * (1.0 - u - v) + uvs[1] * u + uvs[2] * v;
        let m = t.transform;
        let uv = Vec2::new(
            m[0] * uv.x + m[2] * uv.y + m[4],
            m[1] * uv.x + m[3] * uv.y + m[5],
        );
        self.textures[t.texture].sample(uv)
    }

    /// Whether any triangle has an emissive material.
    pub fn has_emission(&self) -> bool {
        // A triangle's material, not any material: an emissive material that no triangle uses
        // (or only a points primitive, which is skipped) lights nothing.
        let emits: Vec<bool> = self
            .materials
            .iter()
            .map(|m| m.emissive != Vec3::ZERO)
            .collect();
        emits.iter().any(|e| *e)
            && self
                .material
                .iter()
                .any(|m| emits.get(*m as usize).copied().unwrap_or(false))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spot_light_cone_and_range() {
        let l = Light {
            kind: LightKind::Spot {
                cos_inner: 0.9,
                cos_outer: 0.8,
            },
            position: Vec3::ZERO,
            direction: Vec3::NEG_Y,
            intensity: Vec3::splat(100.0),
            range: Some(10.0),
            node: None,
        };
        let (e, wi, d) = l.incident(Vec3::new(0.0, -2.0, 0.0)).unwrap();
        assert!((e.x - 25.0 * (1.0 - 0.2f32.powi(4))).abs() < 1e-3);
        assert_eq!(wi, Vec3::Y);
        assert_eq!(d, 2.0);
        assert!(
            l.incident(Vec3::new(2.0, -0.1, 0.0)).is_none(),
            "outside the cone"
        );
        assert!(
            l.incident(Vec3::new(0.0, -11.0, 0.0)).is_none(),
            "past the range"
        );
    }

    #[test]
    fn texture_wrap_modes() {
        assert_eq!(wrap_coord(-1, 4, Wrap::Repeat), 3);
        assert_eq!(wrap_coord(5, 4, Wrap::Clamp), 3);
        assert_eq!(wrap_coord(4, 4, Wrap::Mirror), 3);
        assert_eq!(wrap_coord(-1, 4, Wrap::Mirror), 0);
    }

    #[test]
    fn texture_decodes_srgb() {
        let t = Texture {
            width: 1,
            height: 1,
            srgb: vec![[255, 188, 0]],
            wrap: [Wrap::Repeat; 2],
        };
        let c = t.sample(Vec2::new(0.3, 0.7));
        assert!((c.x - 1.0).abs() < 1e-6 && (c.y - 0.5).abs() < 0.01 && c.z == 0.0);
    }
}

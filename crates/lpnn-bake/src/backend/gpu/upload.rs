//! The scene as the kernels read it: plain-old-data structs whose layout is the WGSL one
//! (`shaders/*.wgsl`, checked by size in a test), built once per scene.
//!
//! The BVH is a BVH2 of 32-byte nodes (obvhs's node layout) from the same binned-SAH builder
//! the CPU's wide tree starts from ([`crate::bvh::binned_sah`]; taken from the CPU's build when
//! it kept it, [`crate::bvh::SceneBvh::build_keeping_binary`]), one triangle per leaf, the
//! triangles stored in leaf order. A binary tree is what a WGSL loop with a short stack
//! traverses simply; the CPU's 8-wide compressed nodes need byte unpacking per child that WGSL
//! (no 8-bit types) does with shifts. Both are measured: [`super::cwbvh`] traverses the CPU's
//! wide tree on the device (bench `gpu`, README "Speed"); the kernel here is the binary one.

use super::error::GpuError;
use crate::bvh::binned_sah;
use crate::scene::{LightKind, Wrap};
use crate::trace::radiance::Tracer;
use crate::trace::sky::Sky;
use bytemuck::{Pod, Zeroable};
use glam::Vec3;

/// Deepest tree the kernels' traversal stack holds (`STACK` in `common.wgsl`).
pub const MAX_DEPTH: usize = 64;

#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuNode {
    pub lo: [f32; 3],
    /// 1 for a leaf (its triangle is slot `first`), 0 for an inner node.
    pub count: u32,
    pub hi: [f32; 3],
    /// A leaf's triangle slot, or an inner node's first child (the second follows it).
    pub first: u32,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuTri {
    pub v0: [f32; 3],
    pub original: u32,
    pub e1: [f32; 3],
    pub _pad0: u32,
    pub e2: [f32; 3],
    pub _pad1: u32,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuMaterial {
    pub base: [f32; 4],
    pub emissive: [f32; 3],
    pub double_sided: u32,
    pub base_xf0: [f32; 4],
    pub base_xf1: [f32; 2],
    /// Texture index, −1 for none.
    pub base_tex: i32,
    pub base_set: u32,
    pub em_xf0: [f32; 4],
    pub em_xf1: [f32; 2],
    pub em_tex: i32,
    pub em_set: u32,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuLight {
    pub position: [f32; 3],
    /// 0 point, 1 spot, 2 directional.
    pub kind: u32,
    pub direction: [f32; 3],
    pub has_range: u32,
    pub intensity: [f32; 3],
    pub range: f32,
    pub cos_inner: f32,
    pub cos_outer: f32,
    pub _pad: [u32; 2],
}

/// One probe of a dispatch: position, stream id and the rows of its random rotation.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuProbe {
    pub position: [f32; 3],
    pub stream_lo: u32,
    /// Row 0 of the rotation; w holds the stream id's high half as bits.
    pub row0: [f32; 4],
    pub row1: [f32; 4],
    pub row2: [f32; 4],
}

/// The radiance kernel's uniforms.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct RadianceParams {
    pub probes: u32,
    pub samples: u32,
    pub bounces: u32,
    pub lights: u32,
    pub seed: [u32; 2],
    pub emitters: u32,
    pub sky_kind: u32,
    pub sky_constant: [f32; 3],
    pub eps: f32,
    pub sky_size: [u32; 2],
    pub textures: u32,
    pub _pad: u32,
}

/// The scene's arrays, ready to become storage buffers.
pub struct SceneArrays {
    pub nodes: Vec<GpuNode>,
    pub tris: Vec<GpuTri>,
    /// Per scene triangle three texels (uv set 0 in xy, set 1 in zw, per vertex), then the
    /// leaf slot of every scene triangle as bits, four per texel.
    pub tri_uv: Vec<[f32; 4]>,
    pub tri_material: Vec<u32>,
    /// The sRGB table, per-texture headers, then packed RGBA8 texels.
    pub textures: Vec<u32>,
    pub lighting: LightArrays,
    pub eps: f32,
}

/// What a lighting scenario changes: materials (their emission), lights, the emitter table and
/// the sky. The geometry's arrays stay uploaded while these are replaced
/// ([`crate::trace::scenario`]).
#[derive(Clone, Debug)]
pub struct LightArrays {
    pub materials: Vec<GpuMaterial>,
    pub lights: Vec<GpuLight>,
    /// (triangle, cumulative probability as f32 bits) per emitter.
    pub emitters: Vec<[u32; 2]>,
    pub area_pdf: Vec<f32>,
    pub sky: Vec<[f32; 4]>,
    pub sky_kind: u32,
    pub sky_constant: [f32; 3],
    pub sky_size: [u32; 2],
}

fn wrap_code(w: Wrap) -> u32 {
    match w {
        Wrap::Repeat => 0,
        Wrap::Clamp => 1,
        Wrap::Mirror => 2,
    }
}

impl SceneArrays {
    /// Flattens what `tracer` traces. Fails on a tree deeper than the kernels' stack.
    pub fn new(tracer: &Tracer) -> Result<SceneArrays, GpuError> {
        let scene = tracer.scene;
        let tris = crate::bvh::obvhs_triangles(scene);
        // The CPU's own binary tree when it kept it, else the same build again.
        let built;
        let bvh2 = match tracer.bvh.binary() {
            Some(b) => b,
            None => {
                built = binned_sah::build(&crate::bvh::triangle_aabbs(scene));
                &built
            }
        };
        let mut nodes = Vec::with_capacity(bvh2.nodes.len());
        let mut depth = 0usize;
        // Depth of every node, from the root down (children follow their parent).
        let mut node_depth = vec![0usize; bvh2.nodes.len()];
        for (i, n) in bvh2.nodes.iter().enumerate() {
            let leaf = n.prim_count > 0;
            if !leaf {
                for c in [n.first_index, n.first_index + 1] {
                    node_depth[c as usize] = node_depth[i] + 1;
                }
            }
            depth = depth.max(node_depth[i]);
            nodes.push(GpuNode {
                lo: n.aabb.min.into(),
                count: leaf as u32,
                hi: n.aabb.max.into(),
                first: n.first_index,
            });
        }
        if depth >= MAX_DEPTH {
            return Err(GpuError::TreeTooDeep {
                depth,
                max: MAX_DEPTH,
            });
        }
        let mut slot_of = vec![0u32; tris.len()];
        let leaf_tris: Vec<GpuTri> = bvh2
            .primitive_indices
            .iter()
            .enumerate()
            .map(|(slot, i)| {
                slot_of[*i as usize] = slot as u32;
                let t = &tris[*i as usize];
                GpuTri {
                    v0: t.v0.into(),
                    original: *i,
                    e1: (t.v1 - t.v0).into(),
                    e2: (t.v2 - t.v0).into(),
                    ..GpuTri::default()
                }
            })
            .collect();
        let mut tri_uv: Vec<[f32; 4]> = scene
            .uv
            .iter()
            .flat_map(|uv| (0..3).map(move |k| [uv[0][k].x, uv[0][k].y, uv[1][k].x, uv[1][k].y]))
            .collect();
        for c in slot_of.chunks(4) {
            let mut t = [0.0f32; 4];
            for (t, s) in t.iter_mut().zip(c) {
                *t = f32::from_bits(*s);
            }
            tri_uv.push(t);
        }
        let mut textures: Vec<u32> = crate::scene::srgb_lut()
            .iter()
            .map(|v| v.to_bits())
            .collect();
        let mut offset = 256 + 4 * scene.textures.len();
        for t in &scene.textures {
            textures.extend([
                offset as u32,
                t.width,
                t.height,
                wrap_code(t.wrap[0]) | (wrap_code(t.wrap[1]) << 4),
            ]);
            offset += t.srgb.len();
        }
        if offset > u32::MAX as usize {
            return Err(GpuError::TooLarge {
                what: "textures",
                bytes: offset as u64 * 4,
                limit: u32::MAX as u64,
            });
        }
        for t in &scene.textures {
            textures.extend(
                t.srgb
                    .iter()
                    .map(|c| c[0] as u32 | (c[1] as u32) << 8 | (c[2] as u32) << 16),
            );
        }
        Ok(SceneArrays {
            nodes,
            tris: leaf_tris,
            tri_uv,
            tri_material: scene.material.clone(),
            textures,
            lighting: LightArrays::new(tracer),
            eps: tracer.bvh.epsilon(),
        })
    }
}

impl LightArrays {
    /// The lighting `tracer` traces.
    pub fn new(tracer: &Tracer) -> LightArrays {
        let scene = tracer.scene;
        let tex_ref = |t: &Option<crate::scene::TextureRef>| match t {
            Some(t) => (
                t.texture as i32,
                t.tex_coord.min(1),
                [
                    t.transform[0],
                    t.transform[1],
                    t.transform[2],
                    t.transform[3],
                ],
                [t.transform[4], t.transform[5]],
            ),
            None => (-1, 0, [1.0, 0.0, 0.0, 1.0], [0.0, 0.0]),
        };
        let materials = scene
            .materials
            .iter()
            .map(|m| {
                let (base_tex, base_set, base_xf0, base_xf1) = tex_ref(&m.base_color_texture);
                let (em_tex, em_set, em_xf0, em_xf1) = tex_ref(&m.emissive_texture);
                GpuMaterial {
                    base: m.base_color.into(),
                    emissive: m.emissive.into(),
                    double_sided: m.double_sided as u32,
                    base_xf0,
                    base_xf1,
                    base_tex,
                    base_set,
                    em_xf0,
                    em_xf1,
                    em_tex,
                    em_set,
                }
            })
            .collect();
        let lights = scene
            .lights
            .iter()
            .map(|l| {
                let (kind, cos_inner, cos_outer) = match l.kind {
                    LightKind::Point => (0, 0.0, 0.0),
                    LightKind::Spot {
                        cos_inner,
                        cos_outer,
                    } => (1, cos_inner, cos_outer),
                    LightKind::Directional => (2, 0.0, 0.0),
                };
                GpuLight {
                    position: l.position.into(),
                    kind,
                    direction: l.direction.into(),
                    has_range: l.range.is_some() as u32,
                    intensity: l.intensity.into(),
                    range: l.range.unwrap_or(0.0),
                    cos_inner,
                    cos_outer,
                    _pad: [0; 2],
                }
            })
            .collect();
        let (em_tris, cdf, area_pdf) = tracer.emitters().table();
        let emitters = em_tris
            .iter()
            .zip(cdf)
            .map(|(t, c)| [*t, (*c as f32).to_bits()])
            .collect();
        let (sky_kind, sky_constant, sky_size, sky) = match tracer.sky {
            Sky::None => (0, [0.0; 3], [0, 0], Vec::new()),
            Sky::Constant(c) if *c == Vec3::ZERO => (0, [0.0; 3], [0, 0], Vec::new()),
            Sky::Constant(c) => (1, (*c).into(), [0, 0], Vec::new()),
            Sky::Equirect {
                width,
                height,
                texels,
            } => (
                2,
                [0.0; 3],
                [*width as u32, *height as u32],
                texels.iter().map(|t| [t.x, t.y, t.z, 0.0]).collect(),
            ),
        };
        LightArrays {
            materials,
            lights,
            emitters,
            area_pdf: area_pdf.to_vec(),
            sky,
            sky_kind,
            sky_constant,
            sky_size,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The WGSL structs' sizes (std430 storage layout), so a field added on one side only
    /// fails here rather than on a device.
    #[test]
    fn layouts_match_wgsl() {
        assert_eq!(size_of::<GpuNode>(), 32);
        assert_eq!(size_of::<GpuTri>(), 48);
        assert_eq!(size_of::<GpuMaterial>(), 96);
        assert_eq!(size_of::<GpuLight>(), 64);
        assert_eq!(size_of::<GpuProbe>(), 64);
        assert_eq!(size_of::<RadianceParams>(), 64);
    }
}

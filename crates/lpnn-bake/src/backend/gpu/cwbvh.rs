//! The CPU's 8-wide compressed tree (obvhs's CWBVH nodes, as [`crate::bvh::SceneBvh`] builds
//! them) traversed on the GPU by `shaders/closest_hit_cwbvh.wgsl`, to measure it against the
//! BVH2 kernel that the backend uses. Not part of the bake: the bench `gpu` and a parity test
//! run it. WGSL has no 8-bit types, so each child's quantized planes are unpacked from words
//! with shifts; the binary tree needs none of that, but takes more, larger steps (a node per
//! pair of children, 32 bytes each, against one 80-byte node per eight). On the CPU's tree
//! with the CPU's node test it finds the CPU's hits exactly (a test, 100k rays).

use super::GpuDevice;
use super::error::GpuError;
use super::upload::GpuTri;
use crate::bvh::SceneBvh;
use bytemuck::{Pod, Zeroable};
use lpnn_core::ray::Ray;

/// `CW_STACK` in the kernel: pending children it holds (7 per level).
pub const CW_STACK: usize = 128;

/// obvhs's `CwBvhNode` as the kernel reads it (80 bytes, see the kernel's `CwNode`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct GpuCwNode {
    pub p: [f32; 3],
    /// Exponents x, y, z and the inner-child mask, one byte each.
    pub e_imask: u32,
    pub child_base: u32,
    pub prim_base: u32,
    /// Eight bytes each, as two little-endian words: child metadata, then the quantized planes
    /// min x, max x, min y, max y, min z, max z.
    pub bytes: [[u32; 2]; 7],
}

/// A closest hit of the wide-tree kernel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CwHit {
    pub t: f32,
    /// The scene's triangle index.
    pub triangle: u32,
}

/// The wide tree uploaded to a device.
pub struct CwbvhTracer<'a> {
    device: &'a GpuDevice,
    pipeline: wgpu::ComputePipeline,
    nodes: wgpu::Buffer,
    tris: wgpu::Buffer,
}

impl<'a> CwbvhTracer<'a> {
    /// Uploads obvhs's compressed wide tree, collapsed from `bvh`'s binary tree (built with
    /// [`SceneBvh::build_keeping_binary`]), and its triangles (leaf order). Fails on a tree
    /// whose pending children would overflow the kernel's stack.
    pub fn new(device: &'a GpuDevice, bvh: &SceneBvh) -> Result<CwbvhTracer<'a>, GpuError> {
        let binary = bvh.binary().ok_or(GpuError::NoBinaryTree)?;
        let tree = &obvhs::cwbvh::bvh2_to_cwbvh::bvh2_to_cwbvh(binary, 3, true, false);
        let by_scene = bvh.prepared_triangles();
        let prepared: Vec<_> = tree
            .primitive_indices
            .iter()
            .map(|&i| by_scene[i as usize])
            .collect();
        let need = stack_len(tree);
        if need > CW_STACK {
            return Err(GpuError::TreeTooDeep {
                depth: need / 7,
                max: CW_STACK / 7,
            });
        }
        let words = |b: &[u8; 8]| {
            [
                u32::from_le_bytes([b[0], b[1], b[2], b[3]]),
                u32::from_le_bytes([b[4], b[5], b[6], b[7]]),
            ]
        };
        let nodes: Vec<GpuCwNode> = tree
            .nodes
            .iter()
            .map(|n| GpuCwNode {
                p: n.p.into(),
                e_imask: u32::from_le_bytes([n.e[0], n.e[1], n.e[2], n.imask]),
                child_base: n.child_base_idx,
                prim_base: n.primitive_base_idx,
                bytes: [
                    words(&n.child_meta),
                    words(&n.child_min_x),
                    words(&n.child_max_x),
                    words(&n.child_min_y),
                    words(&n.child_max_y),
                    words(&n.child_min_z),
                    words(&n.child_max_z),
                ],
            })
            .collect();
        let tris: Vec<GpuTri> = prepared
            .iter()
            .map(|t| GpuTri {
                v0: t.v0.into(),
                original: t.original,
                e1: t.e1.into(),
                e2: t.e2.into(),
                ..GpuTri::default()
            })
            .collect();
        let tracer = CwbvhTracer {
            pipeline: device.pipeline("closest_hit_cwbvh", super::shaders::CLOSEST_HIT_CWBVH),
            nodes: device.storage("wide BVH nodes", &nodes)?,
            tris: device.storage("triangles (wide order)", &tris)?,
            device,
        };
        device.check()?;
        Ok(tracer)
    }

    /// The closest hit of every ray within its `t_max`.
    pub fn trace_closest(&self, rays: &[Ray]) -> Result<Vec<Option<CwHit>>, GpuError> {
        let words = self
            .device
            .trace_rays(&self.pipeline, &self.nodes, &self.tris, rays)?;
        Ok(words
            .iter()
            .map(|w| {
                (w[3] != u32::MAX).then(|| CwHit {
                    t: f32::from_bits(w[0]),
                    triangle: w[3],
                })
            })
            .collect())
    }
}

/// The stack length that no traversal of `bvh` can exceed: at most 7 siblings wait per level.
fn stack_len(bvh: &obvhs::cwbvh::CwBvh) -> usize {
    fn depth(bvh: &obvhs::cwbvh::CwBvh, n: usize) -> usize {
        let node = &bvh.nodes[n];
        (0..8u32)
            .filter(|i| node.imask & (1 << i) != 0)
            .map(|i| {
                let below = (node.imask as u32 & ((1 << i) - 1)).count_ones();
                depth(bvh, (node.child_base_idx + below) as usize)
            })
            .max()
            .unwrap_or(0)
            + 1
    }
    if bvh.nodes.is_empty() {
        1
    } else {
        7 * depth(bvh, 0) + 8
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn node_layout_matches_wgsl() {
        assert_eq!(size_of::<GpuCwNode>(), 80);
    }
}

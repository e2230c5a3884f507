//! The scene's BVH: obvhs's compressed wide BVH (CWBVH, 8-wide) over the recentred triangles,
//! traversed on the CPU. The binary tree it is converted from comes from our binned-SAH
//! builder ([`binned_sah`], which says why) rather than obvhs's PLOC.
//!
//! Triangles are stored in BVH leaf order so the traversal callback indexes them directly;
//! `original` maps back to the scene's triangle index. Rays start at `t = 0`: callers offset
//! their origins by [`SceneBvh::epsilon`] along the surface normal to avoid self-hits.

use crate::scene::Scene;
use glam::{Vec3, Vec3A};
use lpnn_core::ray::{Hit, RayQuery};
use obvhs::cwbvh::CwBvh;
use obvhs::ray::{Ray, RayHit};
use obvhs::triangle::Triangle;

pub mod binned_sah;

/// A built BVH over a scene's triangles.
pub struct SceneBvh {
    bvh: CwBvh,
    tris: Vec<Triangle>,
    original: Vec<u32>,
    epsilon: f32,
}

/// The scene's triangles as obvhs primitives, in scene order (local frame).
pub fn obvhs_triangles(scene: &Scene) -> Vec<Triangle> {
    scene
        .positions
        .iter()
        .map(|t| Triangle {
            v0: t[0].into(),
            v1: t[1].into(),
            v2: t[2].into(),
        })
        .collect()
}

impl SceneBvh {
    /// Builds the BVH.
    pub fn build(scene: &Scene) -> SceneBvh {
        let tris = obvhs_triangles(scene);
        let aabbs: Vec<_> = tris.iter().map(|t| t.aabb()).collect();
        let bvh2 = binned_sah::build(&aabbs);
        let bvh = obvhs::cwbvh::bvh2_to_cwbvh::bvh2_to_cwbvh(&bvh2, 3, true, false);
        let original = bvh.primitive_indices.clone();
        let tris = original.iter().map(|i| tris[*i as usize]).collect();
        let extent = (scene.bounds_max - scene.bounds_min).max_element();
        SceneBvh {
            bvh,
            tris,
            original,
            epsilon: 1e-5 * extent.max(1.0),
        }
    }

    /// Offset for ray origins leaving a surface, metres (scaled with the scene's size).
    pub fn epsilon(&self) -> f32 {
        self.epsilon
    }
}

impl RayQuery for SceneBvh {
    fn closest_hit(&self, origin: Vec3, dir: Vec3, t_max: f32) -> Option<Hit> {
        let ray = Ray::new(origin.into(), dir.into(), 0.0, t_max);
        let mut hit = RayHit::none();
        if !self
            .bvh
            .ray_traverse(ray, &mut hit, |r, id| self.tris[id].intersect(r))
        {
            return None;
        }
        let tri = &self.tris[hit.primitive_id as usize];
        let p = Vec3A::from(origin) + Vec3A::from(dir) * hit.t;
        let (e1, e2) = (tri.v1 - tri.v0, tri.v2 - tri.v0);
        let ng = e1.cross(e2);
        let n2 = ng.length_squared();
        let q = p - tri.v0;
        // Barycentrics by sub-triangle areas against the full normal.
        let u = q.cross(e2).dot(ng) / n2;
        let v = e1.cross(q).dot(ng) / n2;
        let normal = Vec3::from(ng / n2.sqrt());
        Some(Hit {
            t: hit.t,
            triangle: self.original[hit.primitive_id as usize],
            u: u.clamp(0.0, 1.0),
            v: v.clamp(0.0, 1.0),
            normal,
            front_face: normal.dot(dir) < 0.0,
        })
    }

    fn occluded(&self, origin: Vec3, dir: Vec3, t_max: f32) -> bool {
        let ray = Ray::new(origin.into(), dir.into(), 0.0, t_max);
        !self
            .bvh
            .ray_traverse_miss(ray, |r, id| self.tris[id].intersect(r))
    }
}

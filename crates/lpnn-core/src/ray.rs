//! What the scene-independent stages need from a ray caster. `lpnn-bake`'s BVH implements it.

use glam::Vec3;

/// A closest hit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Distance along the (unit) ray direction, metres.
    pub t: f32,
    /// Index of the triangle in the scene's triangle list.
    pub triangle: u32,
    /// Barycentric weights of the triangle's vertices 1 and 2 (vertex 0 gets `1 - u - v`).
    pub u: f32,
    pub v: f32,
    /// Unit geometric normal from the triangle's winding (counter-clockwise is front, as glTF).
    pub normal: Vec3,
    /// True when the ray arrived on the side the winding normal points to.
    pub front_face: bool,
}

/// Closest-hit and occlusion queries in world space (metres, glTF axes).
pub trait RayQuery: Sync {
    /// The nearest hit with `t` in `(0, t_max]`, `dir` unit length.
    fn closest_hit(&self, origin: Vec3, dir: Vec3, t_max: f32) -> Option<Hit>;
    /// Whether anything lies along the ray with `t` in `(0, t_max)`.
    fn occluded(&self, origin: Vec3, dir: Vec3, t_max: f32) -> bool;
}

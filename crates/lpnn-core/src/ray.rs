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

/// A ray of a batched query.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    pub origin: Vec3,
    /// Unit length.
    pub dir: Vec3,
    /// Metres along `dir`.
    pub t_max: f32,
}

/// Closest-hit and occlusion queries in world space (metres, glTF axes).
pub trait RayQuery: Sync {
    /// The nearest hit with `t` in `(0, t_max]`, `dir` unit length.
    fn closest_hit(&self, origin: Vec3, dir: Vec3, t_max: f32) -> Option<Hit>;
    /// Whether anything lies along the ray with `t` in `(0, t_max)`.
    fn occluded(&self, origin: Vec3, dir: Vec3, t_max: f32) -> bool;

    /// [`Self::closest_hit`] of every ray into `hits` (as long as `rays`). Implementations may
    /// trace the rays together, which is faster in large scenes; the answers are the same.
    fn closest_hits(&self, rays: &[Ray], hits: &mut [Option<Hit>]) {
        for (r, h) in rays.iter().zip(hits) {
            *h = self.closest_hit(r.origin, r.dir, r.t_max);
        }
    }

    /// [`Self::occluded`] of every ray into `blocked` (as long as `rays`).
    fn occluded_many(&self, rays: &[Ray], blocked: &mut [bool]) {
        for (r, b) in rays.iter().zip(blocked) {
            *b = self.occluded(r.origin, r.dir, r.t_max);
        }
    }
}

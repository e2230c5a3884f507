//! Candidates beside surfaces: off the lattice, an eighth of a spacing in front of the
//! surfaces the free lattice candidates face.
//!
//! Why: a lattice leaves a gap of up to one spacing between its last candidates and a wall,
//! a floor or a ceiling, and the points in that gap are interpolated from tetrahedra that
//! reach across the surface to the probes on its far side (light read through walls), or
//! they lie outside every tetrahedron and read the nearest hull point. Measured on the
//! generated atrium (docs/reach.md): on a lattice of 0.7526 m one layer fell inside the
//! balcony's 0.3 m floor slab, so the balcony's band was interpolated between probes 0.7 m
//! above it and probes under the slab, and its EPs' display error came to 27 to 33% (5 to 7%
//! on a lattice of 1.2 m whose layer stands just above the slab). And in the thin-walled rooms,
//! keeping every lattice candidate still left 1.7% of the weight read through walls. A
//! candidate just in front of each surface closes the gap on the surface's own side.
//!
//! For each free lattice candidate `p` and each lattice direction `d` (±Y for floors and
//! ceilings, [`SurfaceFaces::Floors`], the default; all six with walls, [`SurfaceFaces::All`]),
//! one ray from `p` along `d`, as long as one spacing: where it first meets a front face at
//! `t`, the candidate `p + (t - spacing / 8) d`, unless that is within a quarter spacing of `p`
//! (the lattice candidate already stands close to the surface). Positions are the scene's
//! local frame (metres, glTF's +Y up), like the lattice's.
//!
//! Candidates that face each other across a thin wall or slab are *twins* ([`twins`]), and
//! greedy and the polish keep or drop them together: a probe kept before one side of a wall
//! without its twin on the other is the nearest probe of the points just beyond the wall.
//!
//! Why floors by default: at a quarter or a twelfth of the candidates kept, candidates before
//! walls made the thin-walled rooms' layouts leak more than the lattice alone, with twins
//! kept together too (less than without: docs/reach.md), while floors alone gave the storeys
//! the same gain at fewer candidates.

use crate::bvh::SceneBvh;
use glam::Vec3;
pub use lpnn_core::candidates::SurfaceFaces;
use lpnn_core::ray::{Ray, RayQuery};

/// Where a surface candidate stands in front of its surface, in spacings.
pub const STANDOFF: f32 = 0.125;

/// The least distance of a surface candidate from the lattice candidate it comes from, in
/// spacings: nearer, that candidate already samples the surface's side.
pub const MIN_STEP: f32 = 0.25;

/// The six lattice directions, in the order of [`SurfacePoint::dir`].
pub use lpnn_core::candidates::AXIS_DIRECTIONS as DIRECTIONS;

/// A candidate beside a surface.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfacePoint {
    /// Position, the scene's local frame (metres).
    pub position: Vec3,
    /// The lattice candidate it stands beside (an index into the candidate set).
    pub parent: u32,
    /// Which of [`DIRECTIONS`] the surface lies in from the parent.
    pub dir: u8,
}

impl SurfacePoint {
    /// The candidate's random stream, from its parent's index in the whole lattice: apart from
    /// every lattice candidate's, EP's and final bake's ([`SURFACE_STREAMS`]).
    pub fn stream(&self, parent_whole_index: usize) -> u64 {
        SURFACE_STREAMS + 6 * parent_whole_index as u64 + self.dir as u64
    }
}

/// Random streams of surface candidates start here (lattice candidates use their index in
/// the lattice, under 2^24; EPs 2^40 and 2^41; final bakes 3 x 2^40 plus a candidate's
/// stream).
pub const SURFACE_STREAMS: u64 = 4 << 40;

/// The surface candidates before `faces` of the free lattice candidates at `points` (local
/// frame, a lattice of `spacing`), indexed by `ids` (their indices in the set), in order of
/// candidate then direction.
pub fn surface_points(
    bvh: &SceneBvh,
    points: &[Vec3],
    ids: &[usize],
    spacing: f32,
    faces: SurfaceFaces,
) -> Vec<SurfacePoint> {
    let dirs: &[u8] = match faces {
        SurfaceFaces::Floors => &[2, 3],
        SurfaceFaces::All => &[0, 1, 2, 3, 4, 5],
    };
    let rays: Vec<Ray> = points
        .iter()
        .flat_map(|p| {
            dirs.iter().map(move |d| Ray {
                origin: *p,
                dir: DIRECTIONS[*d as usize],
                t_max: spacing,
            })
        })
        .collect();
    let mut hits = vec![None; rays.len()];
    use rayon::prelude::*;
    rays.par_chunks(4096)
        .zip(hits.par_chunks_mut(4096))
        .for_each(|(r, h)| bvh.closest_hits(r, h));
    let mut out = Vec::new();
    for (k, (ray, hit)) in rays.iter().zip(&hits).enumerate() {
        let Some(hit) = hit else { continue };
        let step = hit.t - STANDOFF * spacing;
        if !hit.front_face || step < MIN_STEP * spacing {
            continue;
        }
        out.push(SurfacePoint {
            position: ray.origin + step * ray.dir,
            parent: ids[k / dirs.len()] as u32,
            dir: dirs[k % dirs.len()],
        });
    }
    out
}

/// Surface candidates that face each other across a thin wall or slab, as [`SurfacePoint`]s'
/// twins: per point of `points`, the index of the one it faces, or `None`.
///
/// Two points are twins when they stand on one lattice line (a candidate stands on its
/// parent's line, so their other two coordinates are equal bit for bit), face opposite ways
/// towards each other, are next on that line among the points facing along it, no more than
/// one `spacing` apart, and geometry lies between them. Why: a probe kept before one side of a
/// thin wall without its twin is the nearest probe of the points just beyond the wall, which
/// read it through the wall; greedy and the polish keep or drop twins together
/// ([`lpnn_core::placement::PlacementInput::twins`]).
pub fn twins(bvh: &SceneBvh, points: &[SurfacePoint], spacing: f32) -> Vec<Option<u32>> {
    // Per axis, the line's two other coordinates and the coordinate along it.
    let mut lines: Vec<(usize, [u32; 2], f32, u32)> = points
        .iter()
        .enumerate()
        .map(|(k, q)| {
            let axis = (q.dir / 2) as usize;
            let p = q.position.to_array();
            let other = [p[(axis + 1) % 3].to_bits(), p[(axis + 2) % 3].to_bits()];
            (axis, other, p[axis], k as u32)
        })
        .collect();
    lines.sort_by(|a, b| {
        (a.0, a.1)
            .cmp(&(b.0, b.1))
            .then(a.2.total_cmp(&b.2))
            .then(a.3.cmp(&b.3))
    });
    let mut pairs = Vec::new();
    for w in lines.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        let (qa, qb) = (&points[a.3 as usize], &points[b.3 as usize]);
        // `a` faces up the axis (even directions), `b` down it, and `b` lies ahead of `a`.
        if a.0 == b.0 && a.1 == b.1 && qa.dir.is_multiple_of(2) && qb.dir == qa.dir + 1 {
            let gap = b.2 - a.2;
            if gap > 0.0 && gap <= spacing {
                pairs.push((a.3, b.3));
            }
        }
    }
    let rays: Vec<Ray> = pairs
        .iter()
        .map(|(a, b)| {
            let (pa, pb) = (points[*a as usize].position, points[*b as usize].position);
            Ray {
                origin: pa,
                dir: (pb - pa).normalize(),
                t_max: pa.distance(pb),
            }
        })
        .collect();
    let mut blocked = vec![false; rays.len()];
    bvh.occluded_many(&rays, &mut blocked);
    let mut out = vec![None; points.len()];
    for ((a, b), blocked) in pairs.into_iter().zip(blocked) {
        if blocked {
            out[a as usize] = Some(b);
            out[b as usize] = Some(a);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{Material, Scene};

    /// A floor quad at y = 0, 10 m wide, facing up (or down), one-sided.
    fn floor(up: bool) -> Scene {
        let (a, b, c, d) = (
            Vec3::new(-5.0, 0.0, -5.0),
            Vec3::new(5.0, 0.0, -5.0),
            Vec3::new(5.0, 0.0, 5.0),
            Vec3::new(-5.0, 0.0, 5.0),
        );
        // Counter-clockwise seen from +Y faces up.
        let positions = match up {
            true => vec![[a, d, c], [a, c, b]],
            false => vec![[a, b, c], [a, c, d]],
        };
        Scene {
            material: vec![0; 2],
            uv: vec![Default::default(); 2],
            triangle_node: vec![0; 2],
            positions,
            materials: vec![Material::default()],
            bounds_min: Vec3::splat(-5.0),
            bounds_max: Vec3::splat(5.0),
            ..Scene::default()
        }
    }

    /// A candidate 0.7 spacings above a floor gets one in front of it, an eighth of a spacing
    /// up; one 0.3 spacings above (already near), one beyond a spacing, and one above the
    /// floor's back face get none.
    #[test]
    fn a_surface_candidate_stands_an_eighth_of_a_spacing_in_front_of_a_near_face() {
        let bvh = SceneBvh::build(&floor(true));
        let points = [
            Vec3::new(1.0, 1.4, 2.0),
            Vec3::new(0.0, 0.6, 0.0),
            Vec3::new(0.0, 2.5, 0.0),
        ];
        let found = surface_points(&bvh, &points, &[7, 8, 9], 2.0, SurfaceFaces::Floors);
        assert_eq!(
            found,
            surface_points(&bvh, &points, &[7, 8, 9], 2.0, SurfaceFaces::All)
        );
        assert_eq!(found.len(), 1, "{found:?}");
        let q = found[0];
        assert_eq!((q.parent, q.dir), (7, 3), "below the first candidate");
        assert!(
            (q.position - Vec3::new(1.0, 0.25, 2.0)).length() < 1e-5,
            "{q:?}"
        );
        let down = SceneBvh::build(&floor(false));
        for faces in [SurfaceFaces::Floors, SurfaceFaces::All] {
            assert!(surface_points(&down, &points, &[7, 8, 9], 2.0, faces).is_empty());
        }
    }

    /// A wall (the plane x = 0, facing +x) gets a candidate before it with walls asked for
    /// (`All`), none with floors alone.
    #[test]
    fn walls_get_candidates_only_when_asked_for() {
        let (a, b, c, d) = (
            Vec3::new(0.0, -5.0, -5.0),
            Vec3::new(0.0, 5.0, -5.0),
            Vec3::new(0.0, 5.0, 5.0),
            Vec3::new(0.0, -5.0, 5.0),
        );
        let mut scene = floor(true);
        scene.positions = vec![[a, b, c], [a, c, d]];
        let bvh = SceneBvh::build(&scene);
        let points = [Vec3::new(1.4, 1.0, 0.0)];
        assert!(surface_points(&bvh, &points, &[4], 2.0, SurfaceFaces::Floors).is_empty());
        let found = surface_points(&bvh, &points, &[4], 2.0, SurfaceFaces::All);
        assert_eq!(found.len(), 1, "{found:?}");
        assert_eq!((found[0].parent, found[0].dir), (4, 1));
        assert!((found[0].position - Vec3::new(0.25, 1.0, 0.0)).length() < 1e-5);
    }

    /// A wall 0.2 m thick between x = 0 and x = 0.2 (faces out both ways, no ends).
    fn thick_wall() -> Scene {
        let quad = |x: f32, out: bool| {
            let p = [
                Vec3::new(x, -5.0, -5.0),
                Vec3::new(x, 5.0, -5.0),
                Vec3::new(x, 5.0, 5.0),
                Vec3::new(x, -5.0, 5.0),
            ];
            // [p0, p1, p2] faces +x.
            match out {
                true => vec![[p[0], p[1], p[2]], [p[0], p[2], p[3]]],
                false => vec![[p[0], p[2], p[1]], [p[0], p[3], p[2]]],
            }
        };
        let mut scene = floor(true);
        scene.positions = [quad(0.0, false), quad(0.2, true)].concat();
        scene.material = vec![0; 4];
        scene.uv = vec![Default::default(); 4];
        scene.triangle_node = vec![0; 4];
        scene
    }

    /// The candidates before the two faces of a thin wall, on one lattice line, are twins;
    /// one with no partner across, two facing each other with no wall between, two on
    /// different lines and two farther apart than a spacing are not.
    #[test]
    fn candidates_facing_each_other_across_a_thin_wall_are_twins() {
        let bvh = SceneBvh::build(&thick_wall());
        let points = [
            Vec3::new(-0.6, 1.0, 0.0),
            Vec3::new(0.8, 1.0, 0.0),
            Vec3::new(-0.6, 2.0, 0.0),
        ];
        let found = surface_points(&bvh, &points, &[0, 1, 2], 1.0, SurfaceFaces::All);
        assert_eq!(found.len(), 3, "{found:?}");
        assert_eq!(twins(&bvh, &found, 1.0), vec![Some(1), Some(0), None]);
        let at = |x: f32, y: f32, dir: u8| SurfacePoint {
            position: Vec3::new(x, y, 0.0),
            parent: 0,
            dir,
        };
        // Facing each other in open space (left of the wall): no wall between.
        assert_eq!(
            twins(&bvh, &[at(-0.9, 1.0, 0), at(-0.5, 1.0, 1)], 1.0),
            vec![None, None]
        );
        // Across the wall, but on different lines, or beyond a spacing apart.
        assert_eq!(
            twins(&bvh, &[at(-0.1, 1.0, 0), at(0.3, 1.5, 1)], 1.0),
            vec![None, None]
        );
        assert_eq!(
            twins(&bvh, &[at(-0.5, 1.0, 0), at(0.7, 1.0, 1)], 1.0),
            vec![None, None]
        );
        // Back to back (each facing away from the other) are not twins either.
        assert_eq!(
            twins(&bvh, &[at(-0.1, 1.0, 1), at(0.3, 1.0, 0)], 1.0),
            vec![None, None]
        );
    }

    /// Streams of surface candidates are their own: apart from the lattice's, the EPs' and
    /// the final bake's, and one per parent and direction.
    #[test]
    fn surface_streams_are_apart_from_every_other() {
        let q = |dir| SurfacePoint {
            position: Vec3::ZERO,
            parent: 0,
            dir,
        };
        let lattice_max = lpnn_core::candidates::MAX_CANDIDATES;
        let s = q(5).stream(lattice_max as usize - 1);
        assert!(q(0).stream(0) > (3 << 40) + lattice_max && s < 5 << 40);
        assert_ne!(q(1).stream(0), q(0).stream(1));
        assert_eq!(q(0).stream(1), q(0).stream(0) + 6);
    }
}

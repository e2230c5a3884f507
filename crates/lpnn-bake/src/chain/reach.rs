//! Which points lie where the player goes ([`lpnn_core::reach::Reach`]), by rays.
//!
//! - Walkable: one ray straight down (−Y) from the point, as long as the band's top. Its first
//!   hit must lie at least the band's bottom below, and the surface must face up within
//!   [`MAX_SLOPE_DEG`]: the side the ray arrives on is the surface's top, so a single-sided
//!   face seen from behind (the top of a ceiling modelled as one downward quad) is not
//!   walkable, and a double-sided one is walkable from either side.
//! - A closed region mesh: its inside, by the parity of crossings along three fixed
//!   directions, the majority deciding (a ray grazing an edge can count one crossing too many
//!   or too few; three rays in general position rarely all do). Winding does not matter.
//! - An open region mesh (a navigation mesh): one ray down against the region alone, its hit
//!   within the band, and nothing of the scene between the point and that hit.
//!
//! Rays are traced on the CPU: two per point at most, a small share of the classification's 64.

use crate::bvh::SceneBvh;
use crate::scene::{Material, RegionMesh, Scene};
use glam::Vec3;
use lpnn_core::ray::RayQuery;
use lpnn_core::reach::{Band, MAX_SLOPE_DEG, Reach};
use rayon::prelude::*;
use std::path::PathBuf;

/// A reach that this scene cannot use.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ReachError {
    #[error(transparent)]
    Band(#[from] lpnn_core::reach::ReachError),
    #[error(
        "{}: no surface faces up within {MAX_SLOPE_DEG} degrees of horizontal (front faces, or either face of double-sided materials), so nothing is walkable under --reach walkable",
        .0.display()
    )]
    NoWalkable(PathBuf),
    #[error(
        "{}: the reach is a region mesh, but none was taken from the scene (Scene::take_region, `--reach mesh=NAME`)",
        .0.display()
    )]
    NoRegionMesh(PathBuf),
}

/// A reach ready to test points of one scene (local frame, metres).
pub struct Region<'a> {
    reach: Reach,
    scene: &'a Scene,
    bvh: &'a SceneBvh,
    /// The region mesh's own tree and whether it is closed.
    mesh: Option<(SceneBvh, bool)>,
}

/// Directions of the parity rays: general position, no axis or diagonal.
const PARITY_DIRS: [[f32; 3]; 3] = [
    [0.538, 0.803, 0.257],
    [-0.714, 0.301, 0.632],
    [0.187, -0.412, -0.892],
];

impl<'a> Region<'a> {
    /// The region of `reach` in `scene` (traced through `bvh`, the scene's tree). Refuses a bad
    /// band, a walkable reach in a scene with no upward surface, and a mesh reach without the
    /// scene's region mesh.
    pub fn new(
        scene: &'a Scene,
        bvh: &'a SceneBvh,
        reach: Reach,
    ) -> Result<Region<'a>, ReachError> {
        reach.check()?;
        let mesh = match reach {
            Reach::Volume => None,
            Reach::Walkable(_) => {
                if !has_walkable_face(scene) {
                    return Err(ReachError::NoWalkable(scene.source.clone()));
                }
                None
            }
            Reach::Mesh(_) => {
                let region = scene
                    .region
                    .as_ref()
                    .ok_or_else(|| ReachError::NoRegionMesh(scene.source.clone()))?;
                Some((region_tree(region), region.closed))
            }
        };
        Ok(Region {
            reach,
            scene,
            bvh,
            mesh,
        })
    }

    pub fn reach(&self) -> Reach {
        self.reach
    }

    /// Whether the point `p` (local frame) lies in the region.
    pub fn contains(&self, p: Vec3) -> bool {
        match (self.reach, &self.mesh) {
            (Reach::Volume, _) => true,
            (Reach::Walkable(band), _) => self.above_walkable(p, band),
            (Reach::Mesh(_), Some((tree, true))) => inside(tree, p),
            (Reach::Mesh(band), Some((tree, false))) => self.above_mesh(tree, p, band),
            (Reach::Mesh(_), None) => unreachable!("Region::new builds the mesh's tree"),
        }
    }

    /// [`Region::contains`] of every point, in parallel.
    pub fn mask(&self, points: &[Vec3]) -> Vec<bool> {
        if self.reach.is_volume() {
            return vec![true; points.len()];
        }
        points.par_iter().map(|p| self.contains(*p)).collect()
    }

    /// Which lattice points (of spacing `step`) the region keeps as candidates: those whose
    /// cell (the cube of side `step` around them) meets it, tested at the centre and at the
    /// six face centres. Probes only at points inside the region would leave its edges (the
    /// band's top and bottom, a balcony's rim) up to a cell outside their tetrahedra, read by
    /// extrapolation: measured on two generated 3 m rooms at 0.6 m spacing, such a layout's
    /// error in the band was 1.4x the whole volume's at the same count. With the cells that
    /// meet it, nothing of the region is more than half a cell from a kept candidate.
    pub fn candidates(&self, points: &[Vec3], step: f32) -> Vec<bool> {
        if self.reach.is_volume() {
            return vec![true; points.len()];
        }
        let step = 0.5 * step;
        // The centre, then the six face centres.
        let offsets: Vec<Vec3> = std::iter::once(Vec3::ZERO)
            .chain(super::surface::DIRECTIONS)
            .collect();
        points
            .par_iter()
            .map(|p| offsets.iter().any(|o| self.contains(*p + *o * step)))
            .collect()
    }

    fn above_walkable(&self, p: Vec3, band: Band) -> bool {
        let Some(h) = self.bvh.closest_hit(p, Vec3::NEG_Y, band.high) else {
            return false;
        };
        if !band.holds(h.t) {
            return false;
        }
        let m = material(self.scene, h.triangle as usize);
        let up = if h.front_face {
            h.normal
        } else if m.double_sided {
            -h.normal
        } else {
            return false;
        };
        up.y >= min_up()
    }

    fn above_mesh(&self, tree: &SceneBvh, p: Vec3, band: Band) -> bool {
        match tree.closest_hit(p, Vec3::NEG_Y, band.high) {
            Some(h) if band.holds(h.t) => {
                let gap = h.t - self.bvh.epsilon();
                gap <= 0.0 || !self.bvh.occluded(p, Vec3::NEG_Y, gap)
            }
            _ => false,
        }
    }
}

/// The cosine of the steepest walkable slope: the least `y` of a walkable surface's normal.
fn min_up() -> f32 {
    MAX_SLOPE_DEG.to_radians().cos()
}

fn material(scene: &Scene, tri: usize) -> &Material {
    &scene.materials[scene.material[tri] as usize]
}

/// Whether any triangle can carry a walker: its front faces up within the slope, or it is
/// double-sided and either face does.
fn has_walkable_face(scene: &Scene) -> bool {
    let min = min_up();
    scene.positions.par_iter().enumerate().any(|(i, t)| {
        let n = (t[1] - t[0]).cross(t[2] - t[0]).normalize_or_zero();
        n.y >= min || (material(scene, i).double_sided && -n.y >= min)
    })
}

/// The region mesh's own tree (its triangles as a scene of one double-sided material).
fn region_tree(region: &RegionMesh) -> SceneBvh {
    let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    for p in region.triangles.iter().flatten() {
        lo = lo.min(*p);
        hi = hi.max(*p);
    }
    let n = region.triangles.len();
    let scene = Scene {
        positions: region.triangles.clone(),
        material: vec![0; n],
        uv: vec![Default::default(); n],
        triangle_node: vec![0; n],
        materials: vec![Material {
            double_sided: true,
            ..Material::default()
        }],
        bounds_min: lo,
        bounds_max: hi,
        ..Scene::default()
    };
    SceneBvh::build(&scene)
}

/// Inside a closed mesh: an odd number of crossings along most of the parity rays.
fn inside(tree: &SceneBvh, p: Vec3) -> bool {
    let eps = tree.epsilon();
    let odd = PARITY_DIRS
        .iter()
        .filter(|d| {
            let dir = Vec3::from_array(**d).normalize();
            let (mut o, mut crossings) = (p, 0u32);
            // A closed mesh of n triangles is crossed at most n times; the cap guards a ray
            // stuck on a degenerate sliver.
            for _ in 0..4096 {
                match tree.closest_hit(o, dir, f32::INFINITY) {
                    Some(h) => {
                        crossings += 1;
                        o += dir * (h.t + eps);
                    }
                    None => break,
                }
            }
            crossings % 2 == 1
        })
        .count();
    odd >= 2
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quad(y: f32, up: bool, half: f32) -> Vec<[Vec3; 3]> {
        let (a, b, c, d) = (
            Vec3::new(-half, y, -half),
            Vec3::new(half, y, -half),
            Vec3::new(half, y, half),
            Vec3::new(-half, y, half),
        );
        // Counter-clockwise seen from +Y faces up.
        if up {
            vec![[a, d, c], [a, c, b]]
        } else {
            vec![[a, b, c], [a, c, d]]
        }
    }

    fn scene(tris: Vec<[Vec3; 3]>, double_sided: bool) -> Scene {
        let n = tris.len();
        Scene {
            positions: tris,
            material: vec![0; n],
            uv: vec![Default::default(); n],
            triangle_node: vec![0; n],
            materials: vec![Material {
                double_sided,
                ..Material::default()
            }],
            bounds_min: Vec3::splat(-5.0),
            bounds_max: Vec3::splat(5.0),
            ..Scene::default()
        }
    }

    #[test]
    fn walkable_band_above_an_upward_floor_only() {
        let s = scene(quad(0.0, true, 5.0), false);
        let bvh = SceneBvh::build(&s);
        let r = Region::new(&s, &bvh, "walkable".parse().unwrap()).unwrap();
        assert!(r.contains(Vec3::new(0.0, 1.0, 0.0)));
        assert!(r.contains(Vec3::new(1.0, 2.5, 1.0)));
        assert!(!r.contains(Vec3::new(0.0, 0.05, 0.0)), "under the band");
        assert!(!r.contains(Vec3::new(0.0, 2.6, 0.0)), "over the band");
        assert!(!r.contains(Vec3::new(6.0, 1.0, 0.0)), "past the floor");
        // The same quad facing down: a ceiling seen from above, nothing to walk on.
        let s = scene(quad(0.0, false, 5.0), false);
        let bvh = SceneBvh::build(&s);
        assert!(matches!(
            Region::new(&s, &bvh, "walkable".parse().unwrap()),
            Err(ReachError::NoWalkable(_))
        ));
        // Double-sided, either winding carries a walker.
        let s = scene(quad(0.0, false, 5.0), true);
        let bvh = SceneBvh::build(&s);
        let r = Region::new(&s, &bvh, "walkable".parse().unwrap()).unwrap();
        assert!(r.contains(Vec3::new(0.0, 1.0, 0.0)));
    }

    #[test]
    fn a_steep_face_is_not_walkable() {
        // A ramp at 60 degrees: its normal's y is cos 60 = 0.5, below cos 45.
        let (a, b, c) = (
            Vec3::new(-5.0, 0.0, -5.0),
            Vec3::new(-5.0, 0.0, 5.0),
            Vec3::new(0.0, 5.0 * 3f32.sqrt(), 0.0),
        );
        let s = scene(vec![[a, b, c]], true);
        let bvh = SceneBvh::build(&s);
        assert!(matches!(
            Region::new(&s, &bvh, "walkable".parse().unwrap()),
            Err(ReachError::NoWalkable(_))
        ));
    }

    #[test]
    fn a_closed_region_marks_its_inside_and_an_open_one_its_band() {
        let mut geometry = scene(quad(0.0, true, 5.0), false);
        // A closed box 2 x 2 x 2 at (2, 1, 0), wound any way.
        let mut cube = Vec::new();
        for sign in [-1.0f32, 1.0] {
            for axis in 0..3 {
                let n = Vec3::AXES[axis] * sign;
                let (u, v) = (Vec3::AXES[(axis + 1) % 3], Vec3::AXES[(axis + 2) % 3]);
                let c = Vec3::new(2.0, 1.0, 0.0) + n;
                let (p, q, r, s) = (c - u - v, c + u - v, c + u + v, c - u + v);
                cube.push([p, q, r]);
                cube.push([p, r, s]);
            }
        }
        assert!(RegionMesh::is_closed(&cube));
        geometry.region = Some(RegionMesh {
            name: "zone".into(),
            nodes: vec![1],
            closed: true,
            triangles: cube,
        });
        let bvh = SceneBvh::build(&geometry);
        let r = Region::new(&geometry, &bvh, Reach::Mesh(Band::default())).unwrap();
        assert!(r.contains(Vec3::new(2.0, 1.0, 0.0)));
        assert!(r.contains(Vec3::new(2.9, 0.2, -0.9)));
        assert!(!r.contains(Vec3::new(0.0, 1.0, 0.0)));
        assert!(!r.contains(Vec3::new(2.0, 2.1, 0.0)));

        // An open navmesh patch at y = 0.01 over x in [-1, 1]: its band, where the scene does
        // not cover it.
        let patch = quad(0.01, true, 1.0);
        assert!(!RegionMesh::is_closed(&patch));
        let mut s = scene(
            [quad(0.0, true, 5.0), quad(1.0, false, 0.5)].concat(),
            false,
        );
        s.region = Some(RegionMesh {
            name: "nav".into(),
            nodes: vec![1],
            closed: false,
            triangles: patch,
        });
        let bvh = SceneBvh::build(&s);
        let r = Region::new(&s, &bvh, Reach::Mesh(Band::default())).unwrap();
        assert!(r.contains(Vec3::new(0.8, 1.5, 0.8)));
        assert!(!r.contains(Vec3::new(0.0, 1.5, 0.0)), "a slab between");
        assert!(r.contains(Vec3::new(0.0, 0.6, 0.0)), "under the slab");
        assert!(!r.contains(Vec3::new(3.0, 1.0, 0.0)), "off the patch");
        let none = scene(quad(0.0, true, 5.0), false);
        let bvh = SceneBvh::build(&none);
        assert!(matches!(
            Region::new(&none, &bvh, Reach::Mesh(Band::default())),
            Err(ReachError::NoRegionMesh(_))
        ));
    }
}

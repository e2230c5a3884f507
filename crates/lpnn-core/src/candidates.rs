//! The dense candidate lattice.
//!
//! Candidates are the points of a regular lattice over an axis-aligned box (world space,
//! metres): the centres of the cubic cells of side `spacing` that fit in the box, the whole
//! lattice centred in it. So no candidate lies on the box's faces (in a closed room those are
//! the walls), and the margin, at least half a cell, is equal on both sides of each axis. An
//! axis shorter than one cell gets one candidate at its middle. Index order is x fastest, then
//! y, then z: `i + nx * (j + ny * k)`.

use glam::{UVec3, Vec3};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Errors in lattice parameters.
#[derive(Debug, Error, PartialEq)]
pub enum LatticeError {
    #[error("lattice spacing must be finite and positive, got {0}")]
    BadSpacing(f32),
    #[error("lattice resolution must be at least 1 cell, got {0}")]
    BadResolution(u32),
    #[error("lattice bounds are empty or not finite: min {min:?}, max {max:?}")]
    BadBounds { min: Vec3, max: Vec3 },
    #[error("lattice of {0} points is over the limit of {1}; use a larger spacing")]
    TooLarge(u64, u64),
}

/// Most candidates a lattice may hold (about 1.3 GB of features at 30 floats).
pub const MAX_CANDIDATES: u64 = 10_000_000;

/// How the lattice density is given.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Density {
    /// Distance between neighbouring candidates, metres.
    Spacing(f32),
    /// Number of cells (candidates) along the box's longest axis.
    Resolution(u32),
}

/// A regular lattice of candidate positions.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Lattice {
    /// Position of candidate (0, 0, 0), metres.
    pub origin: Vec3,
    /// Distance between neighbours, metres.
    pub spacing: f32,
    /// Points along x, y, z (each at least 1).
    pub dims: UVec3,
}

impl Lattice {
    /// The lattice over the box `[min, max]` with the given density.
    pub fn new(min: Vec3, max: Vec3, density: Density) -> Result<Lattice, LatticeError> {
        if !(min.is_finite() && max.is_finite()) || max.cmplt(min).any() {
            return Err(LatticeError::BadBounds { min, max });
        }
        let extent = max - min;
        let spacing = match density {
            Density::Spacing(s) if s.is_finite() && s > 0.0 => s,
            Density::Spacing(s) => return Err(LatticeError::BadSpacing(s)),
            Density::Resolution(0) => return Err(LatticeError::BadResolution(0)),
            Density::Resolution(r) => {
                let longest = extent.max_element();
                if longest <= 0.0 {
                    return Err(LatticeError::BadBounds { min, max });
                }
                longest / r as f32
            }
        };
        let cells = (extent / spacing + Vec3::splat(1e-4))
            .floor()
            .max(Vec3::ONE);
        let total = cells.to_array().iter().map(|c| *c as f64).product::<f64>();
        if total > MAX_CANDIDATES as f64 {
            return Err(LatticeError::TooLarge(total as u64, MAX_CANDIDATES));
        }
        let dims = cells.as_uvec3();
        let span = (dims - UVec3::ONE).as_vec3() * spacing;
        let origin = (min + max) * 0.5 - span * 0.5;
        Ok(Lattice {
            origin,
            spacing,
            dims,
        })
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        (self.dims.x as usize) * (self.dims.y as usize) * (self.dims.z as usize)
    }

    /// Whether the lattice has no points (never, for a constructed lattice).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Flat index of lattice coordinates.
    #[inline]
    pub fn index(&self, c: UVec3) -> usize {
        c.x as usize + self.dims.x as usize * (c.y as usize + self.dims.y as usize * c.z as usize)
    }

    /// Lattice coordinates of a flat index.
    #[inline]
    pub fn coords(&self, index: usize) -> UVec3 {
        let nx = self.dims.x as usize;
        let ny = self.dims.y as usize;
        UVec3::new(
            (index % nx) as u32,
            ((index / nx) % ny) as u32,
            (index / (nx * ny)) as u32,
        )
    }

    /// World position of a flat index.
    #[inline]
    pub fn position(&self, index: usize) -> Vec3 {
        self.origin + self.coords(index).as_vec3() * self.spacing
    }

    /// All positions in index order.
    pub fn positions(&self) -> Vec<Vec3> {
        (0..self.len()).map(|i| self.position(i)).collect()
    }

    /// The lattice of the points of `cells` (a box within this one, not empty): the same
    /// spacing, its origin at the box's first point. Its positions can differ from this
    /// lattice's in the last bit (`origin + lo s` is rounded once more); the bake takes
    /// positions from the whole lattice ([`Lattice::position`] at [`Lattice::index`] of
    /// [`CellBox::outer`]), so that a tile's candidates are the whole bake's, bit for bit.
    pub fn window(&self, cells: &CellBox) -> Lattice {
        Lattice {
            origin: self.origin + UVec3::from_array(cells.lo).as_vec3() * self.spacing,
            spacing: self.spacing,
            dims: cells.dims().max(UVec3::ONE),
        }
    }
}

/// A box of a lattice's points, half-open in lattice coordinates (`lo <= c < hi` on each
/// axis): the core or the halo of one tile of a tiled bake (`lpnn_bake::tiles`). Empty when
/// `lo >= hi` on an axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct CellBox {
    pub lo: [u32; 3],
    pub hi: [u32; 3],
}

impl CellBox {
    /// Every point of a lattice of `dims`.
    pub fn whole(dims: UVec3) -> CellBox {
        CellBox {
            lo: [0; 3],
            hi: dims.to_array(),
        }
    }

    /// Points along each axis (0 where empty).
    pub fn dims(&self) -> UVec3 {
        UVec3::from_array(self.hi).saturating_sub(UVec3::from_array(self.lo))
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        let d = self.dims();
        d.x as usize * d.y as usize * d.z as usize
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Whether lattice coordinates `c` lie in the box.
    pub fn contains(&self, c: UVec3) -> bool {
        (0..3).all(|k| self.lo[k] <= c[k] && c[k] < self.hi[k])
    }

    /// Whether the box lies within a lattice of `dims`.
    pub fn within(&self, dims: UVec3) -> bool {
        (0..3).all(|k| self.hi[k] <= dims[k])
    }

    /// The box grown by `cells` on every side, clipped to a lattice of `dims`.
    pub fn grown(&self, cells: u32, dims: UVec3) -> CellBox {
        CellBox {
            lo: self.lo.map(|x| x.saturating_sub(cells)),
            hi: [0, 1, 2].map(|k| self.hi[k].saturating_add(cells).min(dims[k])),
        }
    }

    /// Lattice coordinates of the box's point `c` (coordinates within the box).
    pub fn outer(&self, c: UVec3) -> UVec3 {
        UVec3::from_array(self.lo) + c
    }

    /// Lattice steps from `c` to the nearest face of the box, or 0 outside it: how far a
    /// point lies from the box's border, in cells (`x - lo` or `hi - 1 - x`, the least over
    /// the axes that the box does not span whole in a lattice of `dims`; `u32::MAX` when it
    /// spans every axis whole).
    pub fn depth(&self, c: UVec3, dims: UVec3) -> u32 {
        if !self.contains(c) {
            return 0;
        }
        (0..3)
            .flat_map(|k| {
                let low = (self.lo[k] > 0).then(|| c[k] - self.lo[k]);
                let high = (self.hi[k] < dims[k]).then(|| self.hi[k] - 1 - c[k]);
                [low, high]
            })
            .flatten()
            .min()
            .unwrap_or(u32::MAX)
    }
}

/// `a`..`b`, for messages: `[0, 0, 0]..[8, 8, 4]`.
impl std::fmt::Display for CellBox {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:?}..{:?}", self.lo, self.hi)
    }
}

/// What the classification found at a candidate.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CandidateClass {
    /// In open space: baked and kept as a candidate probe.
    Free,
    /// Inside geometry (too many rays hit back faces): left out.
    InsideGeometry,
    /// Shut in a small pocket that no light reaches, such as the inside of a closed
    /// double-sided mesh, whose faces all look front-facing (see `lpnn_bake::chain::classify`): left
    /// out.
    Enclosed,
    /// Within a fraction of the lattice spacing of a point or spot light (see
    /// `lpnn_bake::chain::classify::ClassifySettings::light_clearance`): its irradiance, the light's
    /// `I / d²`, holds only within centimetres of the lamp, and a probe there lights everything
    /// interpolated from it. Left out.
    AtLight,
    /// Free, but outside the region the run's reach names (`lpnn_core::reach`): never baked
    /// or placed.
    Unreachable,
}

/// How many candidates fell in each class.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ClassCounts {
    pub total: usize,
    pub free: usize,
    pub inside_geometry: usize,
    /// Absent from files written before the class existed.
    #[serde(default)]
    pub enclosed: usize,
    /// Absent from files written before the class existed.
    #[serde(default)]
    pub at_light: usize,
    /// Absent from files written before the class existed, and from runs of the whole
    /// volume (where it is always 0).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub unreachable: usize,
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

impl ClassCounts {
    pub fn from_classes(classes: &[CandidateClass]) -> Self {
        let count = |k: CandidateClass| classes.iter().filter(|c| **c == k).count();
        ClassCounts {
            total: classes.len(),
            free: count(CandidateClass::Free),
            inside_geometry: count(CandidateClass::InsideGeometry),
            enclosed: count(CandidateClass::Enclosed),
            at_light: count(CandidateClass::AtLight),
            unreachable: count(CandidateClass::Unreachable),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spacing_lattice_is_centred() {
        let l = Lattice::new(Vec3::ZERO, Vec3::new(2.0, 1.0, 0.55), Density::Spacing(0.5)).unwrap();
        assert_eq!(l.dims, UVec3::new(4, 2, 1));
        assert!((l.origin - Vec3::new(0.25, 0.25, 0.275)).length() < 1e-6);
        assert_eq!(l.coords(l.index(UVec3::new(3, 1, 0))), UVec3::new(3, 1, 0));
        assert!((l.position(l.len() - 1) - Vec3::new(1.75, 0.75, 0.275)).length() < 1e-5);
    }

    #[test]
    fn cell_boxes_grow_clip_and_measure_depth() {
        let dims = UVec3::new(10, 4, 1);
        let core = CellBox {
            lo: [5, 0, 0],
            hi: [10, 2, 1],
        };
        assert_eq!(core.len(), 10);
        assert!(core.within(dims));
        let halo = core.grown(2, dims);
        assert_eq!(
            halo,
            CellBox {
                lo: [3, 0, 0],
                hi: [10, 4, 1]
            }
        );
        assert!(halo.contains(UVec3::new(3, 3, 0)) && !halo.contains(UVec3::new(2, 0, 0)));
        // Depth counts only the faces inside the lattice: x = 5 and y = 1.
        assert_eq!(core.depth(UVec3::new(5, 0, 0), dims), 0);
        assert_eq!(core.depth(UVec3::new(7, 0, 0), dims), 1);
        assert_eq!(core.depth(UVec3::new(9, 0, 0), dims), 1);
        assert_eq!(core.depth(UVec3::new(4, 0, 0), dims), 0);
        assert_eq!(CellBox::whole(dims).depth(UVec3::ZERO, dims), u32::MAX);
        assert_eq!(core.outer(UVec3::new(1, 1, 0)), UVec3::new(6, 1, 0));
        assert!(
            CellBox {
                lo: [2, 0, 0],
                hi: [2, 1, 1]
            }
            .is_empty()
        );
        assert_eq!(core.to_string(), "[5, 0, 0]..[10, 2, 1]");
    }

    #[test]
    fn resolution_lattice() {
        let l = Lattice::new(Vec3::ZERO, Vec3::new(4.0, 2.0, 1.0), Density::Resolution(8)).unwrap();
        assert_eq!(l.spacing, 0.5);
        assert_eq!(l.dims, UVec3::new(8, 4, 2));
    }

    #[test]
    fn bad_parameters_are_errors() {
        let b = Vec3::ONE;
        assert!(Lattice::new(Vec3::ZERO, b, Density::Spacing(0.0)).is_err());
        assert!(Lattice::new(Vec3::ZERO, b, Density::Spacing(f32::NAN)).is_err());
        assert!(Lattice::new(Vec3::ZERO, b, Density::Resolution(0)).is_err());
        assert!(Lattice::new(b, Vec3::ZERO, Density::Spacing(0.1)).is_err());
        assert!(matches!(
            Lattice::new(Vec3::ZERO, Vec3::splat(1000.0), Density::Spacing(0.01)),
            Err(LatticeError::TooLarge(..))
        ));
    }

    #[test]
    fn flat_box_gives_a_plane_of_candidates() {
        let l = Lattice::new(Vec3::ZERO, Vec3::new(1.0, 0.0, 1.0), Density::Spacing(0.5)).unwrap();
        assert_eq!(l.dims, UVec3::new(2, 1, 2));
    }
}

/// The lattice's six axis directions, in this order: +X, -X, +Y, -Y, +Z, -Z (unit steps; a
/// candidate beside a surface names its direction by its index here).
pub const AXIS_DIRECTIONS: [Vec3; 6] = [
    Vec3::X,
    Vec3::NEG_X,
    Vec3::Y,
    Vec3::NEG_Y,
    Vec3::Z,
    Vec3::NEG_Z,
];

/// Which surfaces get candidates in front of them (`--surface-candidates`;
/// `lpnn_bake::chain::surface`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SurfaceFaces {
    /// Floors and ceilings: the faces met along ±Y (glTF's up).
    #[default]
    Floors,
    /// Walls too: the faces met along any of the six lattice directions.
    All,
}

impl std::str::FromStr for SurfaceFaces {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "floors" => Ok(SurfaceFaces::Floors),
            "all" => Ok(SurfaceFaces::All),
            _ => Err(format!("{s:?} is not a choice of surfaces: floors or all")),
        }
    }
}

/// A layout's record of its candidates beside surfaces: which surfaces, and how many free
/// candidates stood there (the layout's `candidates` and `free_candidates` count the
/// lattice's only).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct SurfaceRecord {
    pub faces: SurfaceFaces,
    pub candidates: usize,
}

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

//! The dense SH field, read back at any point.
//!
//! The field is the lattice of baked candidates. A point is read by trilinear interpolation of
//! the eight surrounding candidates, where candidates inside geometry carry no value: their
//! weight goes to zero and the rest are renormalised. Where none of the eight is free, the
//! nearest free candidate by lattice steps (precomputed by a breadth-first flood) answers.
//! Points outside the lattice box are clamped onto it.

use crate::candidates::{CandidateClass, Lattice};
use crate::sh::Sh9Rgb;
use glam::{IVec3, UVec3, Vec3};
use std::collections::VecDeque;

/// Errors building a field.
#[derive(Debug, thiserror::Error, PartialEq)]
#[non_exhaustive]
pub enum FieldError {
    #[error("field has {got} SH values for a lattice of {want} candidates")]
    LengthMismatch { got: usize, want: usize },
    #[error("no free candidate: every candidate is inside geometry")]
    NoFreeCandidate,
}

/// SH values on a lattice, some of them missing.
pub struct ShField {
    lattice: Lattice,
    /// Where lattice coordinates are measured from: the origin of the whole lattice and this
    /// field's first point in it (0 unless the field is a window, [`ShField::in_window`]).
    frame_origin: Vec3,
    offset: Vec3,
    sh: Vec<Sh9Rgb>,
    valid: Vec<bool>,
    nearest_valid: Vec<u32>,
}

impl ShField {
    /// A field from per-candidate SH (ignored where the class is not free).
    pub fn new(
        lattice: Lattice,
        classes: &[CandidateClass],
        sh: Vec<Sh9Rgb>,
    ) -> Result<ShField, FieldError> {
        let n = lattice.len();
        if sh.len() != n || classes.len() != n {
            return Err(FieldError::LengthMismatch {
                got: sh.len().min(classes.len()),
                want: n,
            });
        }
        let valid: Vec<bool> = classes.iter().map(|c| *c == CandidateClass::Free).collect();
        let nearest_valid = flood_nearest(&lattice, &valid).ok_or(FieldError::NoFreeCandidate)?;
        Ok(ShField {
            frame_origin: lattice.origin,
            offset: Vec3::ZERO,
            lattice,
            sh,
            valid,
            nearest_valid,
        })
    }

    /// The field as a window whose first point is `lo` of a whole lattice with origin
    /// `whole_origin` (the same spacing): positions are turned into lattice coordinates as the
    /// whole lattice's field does, then shifted by `lo` (exact in f32), so that a tile's
    /// samples are the whole field's, bit for bit, wherever all eight corners are in the
    /// window.
    pub fn in_window(mut self, whole_origin: Vec3, lo: UVec3) -> ShField {
        self.frame_origin = whole_origin;
        self.offset = lo.as_vec3();
        self
    }

    /// The lattice the field lives on.
    pub fn lattice(&self) -> &Lattice {
        &self.lattice
    }

    /// The field's SH at world position `p`.
    pub fn sample(&self, p: Vec3) -> Sh9Rgb {
        let l = &self.lattice;
        let max = (l.dims - UVec3::ONE).as_vec3();
        let g = ((p - self.frame_origin) / l.spacing - self.offset).clamp(Vec3::ZERO, max);
        let base = g.floor().min((max - Vec3::ONE).max(Vec3::ZERO));
        let f = g - base;
        let b = base.as_uvec3();
        let mut out = Sh9Rgb::ZERO;
        let mut wsum = 0.0;
        for corner in 0..8u32 {
            let o = UVec3::new(corner & 1, (corner >> 1) & 1, (corner >> 2) & 1);
            let c = (b + o).min(l.dims - UVec3::ONE);
            let idx = l.index(c);
            if !self.valid[idx] {
                continue;
            }
            let w = axis_weight(f.x, o.x) * axis_weight(f.y, o.y) * axis_weight(f.z, o.z);
            if w > 0.0 {
                out.lerp_add(&self.sh[idx], w);
                wsum += w;
            }
        }
        if wsum > 1e-6 {
            for c in out.coeffs.iter_mut() {
                for v in c.iter_mut() {
                    *v /= wsum;
                }
            }
            out
        } else {
            let near = l.index(g.round().as_uvec3().min(l.dims - UVec3::ONE));
            self.sh[self.nearest_valid[near] as usize]
        }
    }
}

#[inline]
fn axis_weight(f: f32, o: u32) -> f32 {
    if o == 1 { f } else { 1.0 - f }
}

/// For every lattice point, a valid point reached in the fewest face-neighbour steps (ties go to
/// the lowest index, since sources are queued in index order). `None` if no point is valid.
fn flood_nearest(lattice: &Lattice, valid: &[bool]) -> Option<Vec<u32>> {
    let mut nearest = vec![u32::MAX; valid.len()];
    let mut queue = VecDeque::new();
    for (i, v) in valid.iter().enumerate() {
        if *v {
            nearest[i] = i as u32;
            queue.push_back(i);
        }
    }
    if queue.is_empty() {
        return None;
    }
    let dims = lattice.dims.as_ivec3();
    let steps = crate::candidates::AXIS_DIRECTIONS.map(|d| d.as_ivec3());
    while let Some(i) = queue.pop_front() {
        let c = lattice.coords(i).as_ivec3();
        for s in steps {
            let n = c + s;
            if n.cmplt(IVec3::ZERO).any() || n.cmpge(dims).any() {
                continue;
            }
            let j = lattice.index(n.as_uvec3());
            if nearest[j] == u32::MAX {
                nearest[j] = nearest[i];
                queue.push_back(j);
            }
        }
    }
    Some(nearest)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::candidates::Density;

    fn linear_field(classes: Vec<CandidateClass>) -> (Lattice, ShField) {
        let l = Lattice {
            origin: Vec3::ZERO,
            spacing: 1.0,
            dims: UVec3::splat(3),
        };
        let sh = l
            .positions()
            .iter()
            .map(|p| {
                let mut s = Sh9Rgb::ZERO;
                s.coeffs[0] = [p.x + 2.0 * p.y + 3.0 * p.z, 1.0, 0.0];
                s
            })
            .collect();
        (l, ShField::new(l, &classes, sh).unwrap())
    }

    #[test]
    fn trilinear_reproduces_linear_values() {
        let (l, f) = linear_field(vec![CandidateClass::Free; 27]);
        let p = Vec3::new(0.25, 1.5, 0.75);
        assert!((f.sample(p).coeffs[0][0] - (0.25 + 3.0 + 2.25)).abs() < 1e-5);
        // Outside the box: clamped.
        assert!((f.sample(Vec3::new(-1.0, 0.0, 0.0)).coeffs[0][0]).abs() < 1e-6);
        assert_eq!(l.len(), 27);
    }

    #[test]
    fn invalid_corners_are_skipped() {
        let mut classes = vec![CandidateClass::Free; 27];
        classes[0] = CandidateClass::InsideGeometry;
        let (_, f) = linear_field(classes);
        // At the invalid corner itself the remaining neighbours answer, never its zero value.
        let s = f.sample(Vec3::ZERO);
        assert!(
            s.coeffs[0][1] == 1.0,
            "partition of unity after renormalisation"
        );
        assert!(s.coeffs[0][0] > 0.0);
    }

    #[test]
    fn all_inside_is_an_error() {
        let l = Lattice::new(Vec3::ZERO, Vec3::ONE, Density::Spacing(0.5)).unwrap();
        let r = ShField::new(
            l,
            &[CandidateClass::InsideGeometry; 8],
            vec![Sh9Rgb::ZERO; 8],
        );
        assert!(matches!(r, Err(FieldError::NoFreeCandidate)));
    }
}

//! Exact geometric predicates ([`super::exact`]: Shewchuk's filter, then integer arithmetic where
//! the coordinates allow it, then the `robust` crate's adaptive stages) and their symbolic
//! perturbation.
//!
//! Orientation convention used throughout lpnn: `orient(a, b, c, d) > 0` when
//! `det[b − a, c − a, d − a] > 0`, i.e. `d` lies on the side of plane `abc` that `(b − a) × (c − a)`
//! points to. (This is the opposite sign of Shewchuk's `orient3d`.) A tetrahedron `(v0, v1, v2,
//! v3)` is positively oriented when `orient(v0, v1, v2, v3) > 0`.
//!
//! **Perturbation.** Cospherical points (every regular grid) make the Delaunay triangulation
//! ambiguous. We resolve every tie as if each point's paraboloid lift `|p|²` were raised by
//! `ε^(N − i)` for its index `i` (the larger the index, the larger the perturbation), as CGAL's
//! symbolic perturbation of the power test does (Devillers and Teillaud 2011). The perturbed
//! test is linear in the perturbations, so its sign is the sign of the first non-zero term in
//! decreasing index order: `−1` for the query point itself, and for a tetrahedron vertex `j` the
//! sign of the query point's barycentric coordinate `λ_j` (an exact `orient`). The query point's
//! own term never vanishes, so the perturbed test is never zero.

use super::exact;
use robust::Coord;
use std::cmp::Ordering;

/// A point in f64.
pub type P3 = [f64; 3];

/// Exact sign of `det[b − a, c − a, d − a]`: 1, 0 or −1.
#[inline]
pub fn orient(a: &P3, b: &P3, c: &P3, d: &P3) -> i32 {
    // Shewchuk's sign is the opposite of ours.
    -(exact::orient3d(a, b, c, d) as i32)
}

/// Whether a, b, c are exactly collinear (all three axis projections degenerate).
pub fn collinear(a: &P3, b: &P3, c: &P3) -> bool {
    let proj = |i: usize, j: usize| {
        robust::orient2d(
            Coord { x: a[i], y: a[j] },
            Coord { x: b[i], y: b[j] },
            Coord { x: c[i], y: c[j] },
        ) == 0.0
    };
    proj(0, 1) && proj(1, 2) && proj(0, 2)
}

/// Perturbed in-sphere test: is point `q` (index `qi`) inside the circumsphere of the positively
/// oriented tetrahedron `t` (points `tp`, indices `ti`)? Never ambiguous.
pub fn in_sphere(tp: [&P3; 4], ti: [u32; 4], q: &P3, qi: u32) -> bool {
    // Shewchuk's insphere wants his positive order: swap the last two.
    let d = exact::insphere(tp[0], tp[1], tp[3], tp[2], q);
    if d != Ordering::Equal {
        return d == Ordering::Greater;
    }
    let mut order = [0usize, 1, 2, 3, 4];
    order.sort_by_key(|&k| std::cmp::Reverse(if k == 4 { qi } else { ti[k] }));
    for k in order {
        if k == 4 {
            return false;
        }
        let mut r = tp;
        r[k] = q;
        let s = orient(r[0], r[1], r[2], r[3]);
        if s != 0 {
            return s > 0;
        }
    }
    unreachable!("the query point's own term ends the loop")
}

/// Perturbed in-circle test for a point `q` coplanar with triangle `(a, b, c)`: is it inside the
/// triangle's circumcircle? The limit of [`in_sphere`] for a tetrahedron whose fourth vertex is
/// at infinity, as used for the infinite cells on the convex hull.
pub fn in_circle_coplanar(tp: [&P3; 3], ti: [u32; 3], q: &P3, qi: u32) -> bool {
    // Any point off the plane spans a sphere that cuts the plane in the circumcircle.
    let mut off = *tp[0];
    let mut base = 0;
    for axis in 0..3 {
        let mut o = *tp[0];
        o[axis] += 1.0 + o[axis].abs();
        let s = orient(tp[0], tp[1], tp[2], &o);
        if s != 0 {
            off = o;
            base = s;
            break;
        }
    }
    debug_assert!(base != 0, "triangle is degenerate");
    let t4: [&P3; 4] = if base > 0 {
        [tp[0], tp[1], tp[2], &off]
    } else {
        [tp[1], tp[0], tp[2], &off]
    };
    let d = exact::insphere(t4[0], t4[1], t4[3], t4[2], q);
    if d != Ordering::Equal {
        return d == Ordering::Greater;
    }
    let mut order = [0usize, 1, 2, 3];
    order.sort_by_key(|&k| std::cmp::Reverse(if k == 3 { qi } else { ti[k] }));
    for k in order {
        if k == 3 {
            return false;
        }
        let mut r = tp;
        r[k] = q;
        let s = orient(r[0], r[1], r[2], &off) * base;
        if s != 0 {
            return s > 0;
        }
    }
    unreachable!("the query point's own term ends the loop")
}

#[cfg(test)]
mod tests {
    use super::*;

    const A: P3 = [0.0, 0.0, 0.0];
    const B: P3 = [1.0, 0.0, 0.0];
    const C: P3 = [0.0, 1.0, 0.0];
    const D: P3 = [0.0, 0.0, 1.0];

    #[test]
    fn orientation_convention() {
        assert_eq!(orient(&A, &B, &C, &D), 1);
        assert_eq!(orient(&A, &C, &B, &D), -1);
        assert_eq!(orient(&A, &B, &C, &[0.3, 0.3, 0.0]), 0);
        assert!(collinear(&A, &B, &[3.0, 0.0, 0.0]));
        assert!(!collinear(&A, &B, &C));
    }

    #[test]
    fn in_sphere_plain_and_perturbed() {
        let t = [&A, &B, &C, &D];
        assert!(in_sphere(t, [0, 1, 2, 3], &[0.2, 0.2, 0.2], 4));
        assert!(!in_sphere(t, [0, 1, 2, 3], &[2.0, 2.0, 2.0], 4));
        // (1, 1, 1) is on the circumsphere of the unit corner tetrahedron: the tie is broken
        // one way for the highest index and consistently for every tetrahedron.
        let q = [1.0, 1.0, 1.0];
        assert!(
            !in_sphere(t, [0, 1, 2, 3], &q, 4),
            "query most perturbed: outside"
        );
        // Query least perturbed: vertex D (index 4) dominates; q is on D's side of ABC.
        assert!(in_sphere(t, [1, 2, 3, 4], &q, 0));
    }

    #[test]
    fn in_circle_on_a_plane() {
        let t = [&A, &B, &C];
        assert!(in_circle_coplanar(t, [0, 1, 2], &[0.4, 0.4, 0.0], 3));
        assert!(!in_circle_coplanar(t, [0, 1, 2], &[2.0, 2.0, 0.0], 3));
        // (1, 1, 0) is cocircular: perturbation decides and never says "on".
        let _ = in_circle_coplanar(t, [0, 1, 2], &[1.0, 1.0, 0.0], 3);
        assert!(!in_circle_coplanar(t, [0, 1, 2], &[1.0, 1.0, 0.0], 3));
    }
}

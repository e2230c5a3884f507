//! Exact signs of the orientation and in-sphere determinants: Shewchuk's floating-point filter,
//! then integer arithmetic where the points' coordinates lie on a common binary grain not too
//! fine for their spread, then the `robust` crate's adaptive stages.
//!
//! Why not only the `robust` crate: on a lattice most of these tests are exactly degenerate
//! (a cube's eight corners are cospherical, its faces coplanar). Shewchuk's adaptive stages
//! cannot decide an exact zero, so every such test ends in the exact stage, and `robust`'s
//! exact in-sphere zeroes 21,000 f64 (168 KB) of stack arrays per call before it starts. On a
//! bake of the 100k atrium at a 2 m spacing (1,745 candidates) that memset was 30% of all the
//! instructions the bake ran, most of them in greedy's and the polish's local Delaunay
//! rebuilds. Probe positions are f32 (24-bit mantissas) widened to f64, so the differences
//! between nearby ones are small integers times a common power of two: their determinants are
//! exact in 128- and 256-bit integers. Measured: a lattice tie 127 ns against `robust`'s 1,042,
//! a random f32 test 15 ns against 35 (bench `tetra/in_sphere`); the placement of that atrium
//! at a 1 m spacing (13,958 free candidates, one thread) 1.00 to 1.07 s against 1.82 to 1.88 s,
//! the same layout.
//!
//! The polynomials are `robust`'s own (`orient3d`, `insphere`), term for term, and so is the
//! filter (Shewchuk's first-stage error bounds), so every sign here is the sign `robust`
//! computes. The integer stage ([`orient3d_exact`], [`insphere_exact`]) declines (`None`) where
//! the grain is too fine for the spread (more than [`MAX_BITS`] bits between the largest
//! difference and the finest coordinate bit) or a coordinate is not finite.

use super::predicates::P3;
use robust::Coord3D;
use std::cmp::Ordering;

/// Half a unit in the last place of 1.0, Shewchuk's epsilon.
const EPSILON: f64 = f64::EPSILON / 2.0;
/// Shewchuk's first-stage error bounds, relative to the determinants' permanents.
const O3D_ERRBOUND_A: f64 = (7.0 + 56.0 * EPSILON) * EPSILON;
const ISP_ERRBOUND_A: f64 = (16.0 + 224.0 * EPSILON) * EPSILON;

fn c3(p: &P3) -> Coord3D<f64> {
    Coord3D {
        x: p[0],
        y: p[1],
        z: p[2],
    }
}

/// The exact sign of Shewchuk's `orient3d(a, b, c, d)`: positive when `d` lies below the plane
/// of `a, b, c` seen counter-clockwise from above.
pub fn orient3d(a: &P3, b: &P3, c: &P3, d: &P3) -> Ordering {
    let [adx, ady, adz] = [0, 1, 2].map(|i| a[i] - d[i]);
    let [bdx, bdy, bdz] = [0, 1, 2].map(|i| b[i] - d[i]);
    let [cdx, cdy, cdz] = [0, 1, 2].map(|i| c[i] - d[i]);
    let (bdxcdy, cdxbdy) = (bdx * cdy, cdx * bdy);
    let (cdxady, adxcdy) = (cdx * ady, adx * cdy);
    let (adxbdy, bdxady) = (adx * bdy, bdx * ady);
    let det = adz * (bdxcdy - cdxbdy) + bdz * (cdxady - adxcdy) + cdz * (adxbdy - bdxady);
    let permanent = (bdxcdy.abs() + cdxbdy.abs()) * adz.abs()
        + (cdxady.abs() + adxcdy.abs()) * bdz.abs()
        + (adxbdy.abs() + bdxady.abs()) * cdz.abs();
    let bound = O3D_ERRBOUND_A * permanent;
    if det > bound || -det > bound {
        return det.partial_cmp(&0.0).unwrap_or(Ordering::Equal);
    }
    orient3d_exact(a, b, c, d).unwrap_or_else(|| {
        let r = robust::orient3d(c3(a), c3(b), c3(c), c3(d));
        r.partial_cmp(&0.0).unwrap_or(Ordering::Equal)
    })
}

/// The exact sign of Shewchuk's `insphere(a, b, c, d, e)`: positive when `e` lies inside the
/// sphere through `a, b, c, d`, which [`orient3d`] must find positive.
pub fn insphere(a: &P3, b: &P3, c: &P3, d: &P3, e: &P3) -> Ordering {
    let [aex, aey, aez] = [0, 1, 2].map(|i| a[i] - e[i]);
    let [bex, bey, bez] = [0, 1, 2].map(|i| b[i] - e[i]);
    let [cex, cey, cez] = [0, 1, 2].map(|i| c[i] - e[i]);
    let [dex, dey, dez] = [0, 1, 2].map(|i| d[i] - e[i]);
    let (aexbey, bexaey) = (aex * bey, bex * aey);
    let (bexcey, cexbey) = (bex * cey, cex * bey);
    let (cexdey, dexcey) = (cex * dey, dex * cey);
    let (dexaey, aexdey) = (dex * aey, aex * dey);
    let (aexcey, cexaey) = (aex * cey, cex * aey);
    let (bexdey, dexbey) = (bex * dey, dex * bey);
    let (ab, bc, cd) = (aexbey - bexaey, bexcey - cexbey, cexdey - dexcey);
    let (da, ac, bd) = (dexaey - aexdey, aexcey - cexaey, bexdey - dexbey);
    let abc = aez * bc - bez * ac + cez * ab;
    let bcd = bez * cd - cez * bd + dez * bc;
    let cda = cez * da + dez * ac + aez * cd;
    let dab = dez * ab + aez * bd + bez * da;
    let alift = aex * aex + aey * aey + aez * aez;
    let blift = bex * bex + bey * bey + bez * bez;
    let clift = cex * cex + cey * cey + cez * cez;
    let dlift = dex * dex + dey * dey + dez * dez;
    let det = (dlift * abc - clift * dab) + (blift * cda - alift * bcd);
    let (az, bz, cz, dz) = (aez.abs(), bez.abs(), cez.abs(), dez.abs());
    let p_ab = aexbey.abs() + bexaey.abs();
    let p_bc = bexcey.abs() + cexbey.abs();
    let p_cd = cexdey.abs() + dexcey.abs();
    let p_da = dexaey.abs() + aexdey.abs();
    let p_ac = aexcey.abs() + cexaey.abs();
    let p_bd = bexdey.abs() + dexbey.abs();
    let permanent = (p_cd * bz + p_bd * cz + p_bc * dz) * alift
        + (p_da * cz + p_ac * dz + p_cd * az) * blift
        + (p_ab * dz + p_bd * az + p_da * bz) * clift
        + (p_bc * az + p_ac * bz + p_ab * cz) * dlift;
    let bound = ISP_ERRBOUND_A * permanent;
    if det > bound || -det > bound {
        return det.partial_cmp(&0.0).unwrap_or(Ordering::Equal);
    }
    insphere_exact(a, b, c, d, e).unwrap_or_else(|| {
        let r = robust::insphere(c3(a), c3(b), c3(c), c3(d), c3(e));
        r.partial_cmp(&0.0).unwrap_or(Ordering::Equal)
    })
}

/// The most bits a coordinate difference may take, in units of the points' finest grain. With
/// differences under 2^41 the 2x2 minors stay under 2^83, the 3x3 minors and the lifts under
/// 2^126 and 2^84 (i128), and the in-sphere's four products under 2^210 (256 bits).
pub const MAX_BITS: u32 = 41;

/// `x = m · 2^k` with `m` odd, or `(0, 0)` for zero; `None` for infinities and NaN.
fn split(x: f64) -> Option<(i64, i32)> {
    if !x.is_finite() {
        return None;
    }
    if x == 0.0 {
        return Some((0, 0));
    }
    let bits = x.to_bits();
    let biased = ((bits >> 52) & 0x7ff) as i32;
    let fraction = bits & ((1u64 << 52) - 1);
    // Subnormals have no implicit bit and the least exponent.
    let (m, k) = if biased == 0 {
        (fraction, -1074)
    } else {
        (fraction | (1u64 << 52), biased - 1075)
    };
    let tz = m.trailing_zeros();
    let m = (m >> tz) as i64;
    Some((if x < 0.0 { -m } else { m }, k + tz as i32))
}

/// The first `N - 1` points' coordinates minus the last point's, as integers in units of the
/// finest grain among all `3N` coordinates; `None` when one is not finite, a coordinate does
/// not fit in 62 bits on that grain, or a difference needs more than [`MAX_BITS`] bits.
fn differences<const N: usize, const M: usize>(p: [&P3; N]) -> Option<[[i64; 3]; M]> {
    debug_assert_eq!(M + 1, N);
    let mut parts = [[(0i64, 0i32); 3]; N];
    let mut k_min = i32::MAX;
    for (part, point) in parts.iter_mut().zip(p) {
        for (slot, &x) in part.iter_mut().zip(point) {
            *slot = split(x)?;
            if slot.0 != 0 {
                k_min = k_min.min(slot.1);
            }
        }
    }
    let mut values = [[0i64; 3]; N];
    for (value, part) in values.iter_mut().zip(&parts) {
        for (v, &(m, k)) in value.iter_mut().zip(part) {
            if m == 0 {
                continue;
            }
            let shift = (k - k_min) as u32;
            let bits = 64 - m.unsigned_abs().leading_zeros();
            if shift + bits > 62 {
                return None;
            }
            *v = m << shift;
        }
    }
    let last = values[N - 1];
    let mut out = [[0i64; 3]; M];
    for (o, v) in out.iter_mut().zip(&values) {
        for axis in 0..3 {
            // |v| < 2^62 on both sides: the difference fits in i64.
            let d = v[axis] - last[axis];
            if d.unsigned_abs() >> MAX_BITS != 0 {
                return None;
            }
            o[axis] = d;
        }
    }
    Some(out)
}

/// [`orient3d`] in integer arithmetic; `None` where the coordinates do not allow it.
pub fn orient3d_exact(a: &P3, b: &P3, c: &P3, d: &P3) -> Option<Ordering> {
    let [[adx, ady, adz], [bdx, bdy, bdz], [cdx, cdy, cdz]] = differences([a, b, c, d])?;
    let m = |p: i64, q: i64| p as i128 * q as i128;
    let det = adz as i128 * (m(bdx, cdy) - m(cdx, bdy))
        + bdz as i128 * (m(cdx, ady) - m(adx, cdy))
        + cdz as i128 * (m(adx, bdy) - m(bdx, ady));
    Some(det.cmp(&0))
}

/// [`insphere`] in integer arithmetic; `None` where the coordinates do not allow it.
pub fn insphere_exact(a: &P3, b: &P3, c: &P3, d: &P3, e: &P3) -> Option<Ordering> {
    let [
        [aex, aey, aez],
        [bex, bey, bez],
        [cex, cey, cez],
        [dex, dey, dez],
    ] = differences([a, b, c, d, e])?;
    let m = |p: i64, q: i64| p as i128 * q as i128;
    let ab = m(aex, bey) - m(bex, aey);
    let bc = m(bex, cey) - m(cex, bey);
    let cd = m(cex, dey) - m(dex, cey);
    let da = m(dex, aey) - m(aex, dey);
    let ac = m(aex, cey) - m(cex, aey);
    let bd = m(bex, dey) - m(dex, bey);
    let z = |v: i64| v as i128;
    let abc = z(aez) * bc - z(bez) * ac + z(cez) * ab;
    let bcd = z(bez) * cd - z(cez) * bd + z(dez) * bc;
    let cda = z(cez) * da + z(dez) * ac + z(aez) * cd;
    let dab = z(dez) * ab + z(aez) * bd + z(bez) * da;
    let lift = |x: i64, y: i64, z: i64| m(x, x) + m(y, y) + m(z, z);
    let (al, bl, cl, dl) = (
        lift(aex, aey, aez),
        lift(bex, bey, bez),
        lift(cex, cey, cez),
        lift(dex, dey, dez),
    );
    // det = (dl·abc − cl·dab) + (bl·cda − al·bcd), each product up to 2^210: summed as
    // magnitudes, the positive terms apart from the negative ones.
    let mut sum = Sum256::default();
    sum.add(dl, abc);
    sum.add(-cl, dab);
    sum.add(bl, cda);
    sum.add(-al, bcd);
    Some(sum.sign())
}

/// Sums of products of two i128 as two unsigned 256-bit totals, `(high, low)` words.
#[derive(Default)]
struct Sum256 {
    positive: (u128, u128),
    negative: (u128, u128),
}

impl Sum256 {
    fn add(&mut self, p: i128, q: i128) {
        let product = mul_wide(p.unsigned_abs(), q.unsigned_abs());
        let total = if (p < 0) != (q < 0) {
            &mut self.negative
        } else {
            &mut self.positive
        };
        let (low, carry) = total.1.overflowing_add(product.1);
        // Four terms under 2^210 each: the high word cannot overflow.
        *total = (total.0 + product.0 + carry as u128, low);
    }

    fn sign(&self) -> Ordering {
        self.positive.cmp(&self.negative)
    }
}

/// `a · b` as `(high, low)` 128-bit words.
fn mul_wide(a: u128, b: u128) -> (u128, u128) {
    let (a0, a1) = (a as u64 as u128, a >> 64);
    let (b0, b1) = (b as u64 as u128, b >> 64);
    let (mid, mid_carry) = (a0 * b1).overflowing_add(a1 * b0);
    let (low, low_carry) = (a0 * b0).overflowing_add(mid << 64);
    let high = a1 * b1 + (mid >> 64) + ((mid_carry as u128) << 64) + low_carry as u128;
    (high, low)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn robust_orient(p: [P3; 4]) -> Ordering {
        robust::orient3d(c3(&p[0]), c3(&p[1]), c3(&p[2]), c3(&p[3]))
            .partial_cmp(&0.0)
            .unwrap()
    }

    fn robust_insphere(p: [P3; 5]) -> Ordering {
        robust::insphere(c3(&p[0]), c3(&p[1]), c3(&p[2]), c3(&p[3]), c3(&p[4]))
            .partial_cmp(&0.0)
            .unwrap()
    }

    /// f32 positions as probes have them: a lattice cell's corners from an arbitrary origin
    /// and spacing, as f32 arithmetic rounds them.
    fn lattice(origin: [f32; 3], spacing: f32, cells: [[u8; 3]; 5]) -> [P3; 5] {
        cells.map(|cell| std::array::from_fn(|a| (origin[a] + cell[a] as f32 * spacing) as f64))
    }

    #[test]
    fn splits_are_exact() {
        for x in [1.0, -3.0, 0.1, 1e-310, -f64::MAX, 6.5e-8, 12345.678] {
            let (m, k) = split(x).unwrap();
            assert_eq!(m as f64 * 2f64.powi(k), x, "{x}");
            assert!(m % 2 != 0);
        }
        assert_eq!(split(0.0), Some((0, 0)));
        assert_eq!(split(-0.0), Some((0, 0)));
        assert_eq!(split(f64::NAN), None);
        assert_eq!(split(f64::INFINITY), None);
    }

    #[test]
    fn wide_products_are_exact() {
        let cases = [
            (u128::MAX, u128::MAX),
            (u128::MAX, 1),
            (1u128 << 127, 2),
            (0xdead_beef_u128 << 70, 0x1234_5678_9abc_u128 << 60),
        ];
        for (a, b) in cases {
            let (high, low) = mul_wide(a, b);
            // Check against schoolbook arithmetic on 32-bit digits.
            let digits = |x: u128| [0, 1, 2, 3].map(|i| (x >> (32 * i)) as u32 as u64);
            let (da, db) = (digits(a), digits(b));
            let mut out = [0u64; 8];
            for i in 0..4 {
                let mut carry = 0u64;
                for j in 0..4 {
                    let t = out[i + j] + da[i] * db[j] + carry;
                    out[i + j] = t & 0xffff_ffff;
                    carry = t >> 32;
                }
                out[i + 4] += carry;
            }
            let word = |w: &[u64]| {
                w.iter()
                    .rev()
                    .fold(0u128, |acc, &d| (acc << 32) | d as u128)
            };
            assert_eq!((high, low), (word(&out[4..]), word(&out[..4])), "{a} * {b}");
        }
    }

    #[test]
    fn a_cubes_corners_are_cospherical_and_coplanar() {
        let p = lattice(
            [0.3, -12.7, 5.01],
            0.7,
            [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]],
        );
        let exact = insphere_exact(&p[0], &p[1], &p[2], &p[3], &p[4]);
        assert_eq!(exact, Some(robust_insphere(p)));
        assert_eq!(
            insphere(&p[0], &p[1], &p[2], &p[3], &p[4]),
            robust_insphere(p)
        );
        let face = lattice(
            [0.3, -12.7, 5.01],
            0.7,
            [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [0, 0, 1]],
        );
        let flat = orient3d_exact(&face[0], &face[1], &face[2], &face[3]);
        assert_eq!(flat, Some(Ordering::Equal));
        assert_eq!(
            orient3d(&face[0], &face[1], &face[2], &face[3]),
            Ordering::Equal
        );
        let up = orient3d_exact(&face[0], &face[1], &face[2], &face[4]);
        assert_eq!(
            up,
            Some(robust_orient([face[0], face[1], face[2], face[4]]))
        );
        assert_ne!(up, Some(Ordering::Equal));
    }

    #[test]
    fn too_wide_a_spread_is_left_to_robust() {
        let a = [1e-9, 0.0, 0.0];
        let b = [1000.0, 0.0, 0.0];
        let o = [0.0, 0.0, 0.0];
        let up = [0.0, 1.0, 0.0];
        assert_eq!(orient3d_exact(&a, &b, &o, &up), None);
        assert_eq!(orient3d_exact(&[f64::NAN, 0.0, 0.0], &b, &o, &o), None);
        // The full test still decides it, by robust's stages.
        assert_eq!(orient3d(&a, &b, &o, &up), robust_orient([a, b, o, up]));
    }

    /// Both tests' signs against `robust`'s on five points (the orientation on the first four):
    /// the integer stage's where it decides (it must when `decided`), the full test's always.
    fn agrees_with_robust(p: [P3; 5], decided: bool) -> Result<(), TestCaseError> {
        let (sphere, plane) = (robust_insphere(p), robust_orient([p[0], p[1], p[2], p[3]]));
        let exact_sphere = insphere_exact(&p[0], &p[1], &p[2], &p[3], &p[4]);
        let exact_plane = orient3d_exact(&p[0], &p[1], &p[2], &p[3]);
        if decided {
            prop_assert!(exact_sphere.is_some() && exact_plane.is_some());
        }
        if let Some(s) = exact_sphere {
            prop_assert_eq!(s, sphere);
        }
        if let Some(s) = exact_plane {
            prop_assert_eq!(s, plane);
        }
        prop_assert_eq!(insphere(&p[0], &p[1], &p[2], &p[3], &p[4]), sphere);
        prop_assert_eq!(orient3d(&p[0], &p[1], &p[2], &p[3]), plane);
        Ok(())
    }

    proptest! {
        #[test]
        fn lattice_signs_are_robusts(
            origin in prop::array::uniform3(-500.0f32..500.0),
            spacing in 0.05f32..4.0,
            cells in prop::array::uniform5(prop::array::uniform3(0u8..4)),
        ) {
            agrees_with_robust(lattice(origin, spacing, cells), false)?;
        }

        #[test]
        fn nearly_degenerate_signs_are_robusts(
            base in prop::array::uniform3(1.0f32..50.0),
            cells in prop::array::uniform5(prop::array::uniform3(0u8..3)),
            nudges in prop::array::uniform5(prop::array::uniform3(-2i32..=2)),
        ) {
            // Lattice points moved by a few ulps: near-zero determinants of either sign.
            let mut p = lattice(base, 1.0, cells);
            for (q, n) in p.iter_mut().zip(nudges) {
                for a in 0..3 {
                    let x = q[a] as f32;
                    let bits = (x.to_bits() as i64 + n[a] as i64) as u32;
                    q[a] = f32::from_bits(bits) as f64;
                }
            }
            agrees_with_robust(p, true)?;
        }

        #[test]
        fn random_f32_points_agree(
            p in prop::array::uniform5(prop::array::uniform3(-1e3f32..1e3)),
        ) {
            agrees_with_robust(p.map(|q| q.map(f64::from)), false)?;
        }

        #[test]
        fn f64_points_agree_where_decided(
            p in prop::array::uniform5(prop::array::uniform3(-1e3f64..1e3)),
        ) {
            if let Some(s) = insphere_exact(&p[0], &p[1], &p[2], &p[3], &p[4]) {
                prop_assert_eq!(s, robust_insphere(p));
            }
            prop_assert_eq!(insphere(&p[0], &p[1], &p[2], &p[3], &p[4]), robust_insphere(p));
        }
    }
}

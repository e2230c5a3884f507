//! Real L2 spherical harmonics, RGB.
//!
//! **Basis.** The real, orthonormal basis (`∫ Y_i Y_j dω = δ_ij` over the unit sphere), with no
//! Condon-Shortley phase, in the world frame (glTF: right-handed, +Y up), indexed `i = l(l+1)+m`:
//!
//! | i | (l, m) | Y_i(x, y, z) |
//! |---|--------|--------------|
//! | 0 | (0, 0)  | 0.282095 |
//! | 1 | (1,-1)  | 0.488603 y |
//! | 2 | (1, 0)  | 0.488603 z |
//! | 3 | (1, 1)  | 0.488603 x |
//! | 4 | (2,-2)  | 1.092548 x y |
//! | 5 | (2,-1)  | 1.092548 y z |
//! | 6 | (2, 0)  | 0.315392 (3 z² − 1) |
//! | 7 | (2, 1)  | 1.092548 x z |
//! | 8 | (2, 2)  | 0.546274 (x² − y²) |
//!
//! **What the coefficients hold.** [`Sh9Rgb`] stores the projection of incoming *radiance*,
//! `c_i = ∫ L(ω) Y_i(ω) dω`, per colour channel. Irradiance (the cosine-lobe convolution,
//! Ramamoorthi and Hanrahan 2001) multiplies band l by `A_0 = π`, `A_1 = 2π/3`, `A_2 = π/4`.
//! Diffuse shading of a white Lambertian surface is irradiance / π.
//!
//! **Flat layout.** 27 floats, coefficient-major, RGB innermost: `[c0.r, c0.g, c0.b, c1.r, …]`.

use glam::Vec3;
use serde::{Deserialize, Serialize};
use std::f32::consts::PI;

/// Number of coefficients per channel of an L2 expansion.
pub const SH_COEFFS: usize = 9;
/// Floats in the flat RGB layout.
pub const SH_FLOATS: usize = 27;

/// Cosine-lobe convolution factors per band, `A_l`.
pub const COSINE_LOBE: [f32; 3] = [PI, 2.0 * PI / 3.0, PI / 4.0];

const K0: f32 = 0.282_094_8; // 1 / (2 sqrt(pi))
const K1: f32 = 0.488_602_5; // sqrt(3 / (4 pi))
const K2: f32 = 1.092_548_4; // sqrt(15 / (4 pi))
const K20: f32 = 0.315_391_57; // sqrt(5 / (16 pi))
const K22: f32 = 0.546_274_2; // sqrt(15 / (16 pi))

/// The nine basis functions at a unit direction `d`.
#[inline]
pub fn basis(d: Vec3) -> [f32; SH_COEFFS] {
    let (x, y, z) = (d.x, d.y, d.z);
    [
        K0,
        K1 * y,
        K1 * z,
        K1 * x,
        K2 * x * y,
        K2 * y * z,
        K20 * (3.0 * z * z - 1.0),
        K2 * x * z,
        K22 * (x * x - y * y),
    ]
}

/// Band l of coefficient i.
#[inline]
pub const fn band(i: usize) -> usize {
    match i {
        0 => 0,
        1..=3 => 1,
        _ => 2,
    }
}

/// The weight of each coefficient in the value at `d` of SH convolved with a lobe of these
/// band weights (`basis(d)[i]` times `band_weight[band(i)]`; [`COSINE_LOBE`] for irradiance):
/// what [`Sh9Rgb::weighted_sum`] takes.
pub fn lobe_weights(d: Vec3, band_weight: [f32; 3]) -> [f32; SH_COEFFS] {
    let y = basis(d);
    std::array::from_fn(|i| y[i] * band_weight[band(i)])
}

/// RGB radiance in real L2 SH (see the module doc for basis and layout).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Sh9Rgb {
    /// `coeffs[i]` is coefficient i for (R, G, B).
    pub coeffs: [[f32; 3]; SH_COEFFS],
}

impl Default for Sh9Rgb {
    fn default() -> Self {
        Self::ZERO
    }
}

impl Sh9Rgb {
    pub const ZERO: Sh9Rgb = Sh9Rgb {
        coeffs: [[0.0; 3]; SH_COEFFS],
    };

    /// Adds `weight * L * Y(d)`: one sample of radiance `radiance` arriving from direction `d`
    /// (unit, pointing away from the probe). For a Monte Carlo estimate over N uniform sphere
    /// directions the weight is 4π/N; for a delta light (point, spot, sun) it is 1 and
    /// `radiance` is the irradiance it delivers on a surface facing it.
    #[inline]
    pub fn add_radiance(&mut self, d: Vec3, radiance: Vec3, weight: f32) {
        let y = basis(d);
        let r = radiance * weight;
        for (c, yi) in self.coeffs.iter_mut().zip(y) {
            c[0] += r.x * yi;
            c[1] += r.y * yi;
            c[2] += r.z * yi;
        }
    }

    /// Radiance reconstructed in direction `d` (the truncated expansion; may ring negative).
    pub fn radiance(&self, d: Vec3) -> Vec3 {
        self.eval_weighted(d, [1.0; 3])
    }

    /// Irradiance on a surface with unit normal `n`: the cosine-lobe convolution of the field.
    pub fn irradiance(&self, n: Vec3) -> Vec3 {
        self.eval_weighted(n, COSINE_LOBE)
    }

    /// Diffuse shading of a white Lambertian surface facing `n`: irradiance / π. This is what
    /// Unity's `SphericalHarmonicsL2.Evaluate` returns for its (pre-convolved) probes.
    pub fn diffuse_shading(&self, n: Vec3) -> Vec3 {
        self.irradiance(n) / PI
    }

    fn eval_weighted(&self, d: Vec3, band_weight: [f32; 3]) -> Vec3 {
        self.weighted_sum(&lobe_weights(d, band_weight))
    }

    /// `sum_i w[i] * coefficient i` (RGB), in coefficient order: with `w` the basis at a
    /// direction times a lobe's band weights, the value there (callers that reuse one
    /// direction's weights get the same bits as [`Sh9Rgb::irradiance`]).
    #[inline]
    pub fn weighted_sum(&self, w: &[f32; SH_COEFFS]) -> Vec3 {
        let mut out = Vec3::ZERO;
        for (c, wi) in self.coeffs.iter().zip(w) {
            out += Vec3::from_array(*c) * *wi;
        }
        out
    }

    /// `a * self + b * other`, coefficient-wise.
    pub fn lerp_add(&mut self, other: &Sh9Rgb, w: f32) {
        for (a, b) in self.coeffs.iter_mut().zip(other.coeffs.iter()) {
            for k in 0..3 {
                a[k] += w * b[k];
            }
        }
    }

    /// The 27-float flat layout (coefficient-major, RGB innermost).
    pub fn to_flat(&self) -> [f32; SH_FLOATS] {
        let mut out = [0.0; SH_FLOATS];
        for (i, c) in self.coeffs.iter().enumerate() {
            out[3 * i..3 * i + 3].copy_from_slice(c);
        }
        out
    }

    /// Inverse of [`Sh9Rgb::to_flat`].
    pub fn from_flat(flat: &[f32; SH_FLOATS]) -> Self {
        let mut sh = Self::ZERO;
        for (i, c) in sh.coeffs.iter_mut().enumerate() {
            c.copy_from_slice(&flat[3 * i..3 * i + 3]);
        }
        sh
    }

    /// Whether every coefficient is finite.
    pub fn is_finite(&self) -> bool {
        self.coeffs.iter().flatten().all(|v| v.is_finite())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sphere::fibonacci_sphere;

    fn project(n: usize, f: impl Fn(Vec3) -> f32) -> Sh9Rgb {
        let mut sh = Sh9Rgb::ZERO;
        for d in fibonacci_sphere(n) {
            sh.add_radiance(d, Vec3::splat(f(d)), 4.0 * PI / n as f32);
        }
        sh
    }

    #[test]
    fn basis_is_orthonormal() {
        let dirs = fibonacci_sphere(20_000);
        let w = 4.0 * PI / dirs.len() as f32;
        for i in 0..9 {
            for j in 0..9 {
                let s: f32 = dirs.iter().map(|&d| basis(d)[i] * basis(d)[j] * w).sum();
                let expect = if i == j { 1.0 } else { 0.0 };
                assert!((s - expect).abs() < 2e-3, "<Y{i},Y{j}> = {s}");
            }
        }
    }

    #[test]
    fn constant_projects_to_closed_form() {
        // c0 = L sqrt(4 pi), all other coefficients 0.
        let sh = project(8192, |_| 2.0);
        assert!((sh.coeffs[0][0] - 2.0 * (4.0 * PI).sqrt()).abs() < 1e-3);
        for c in &sh.coeffs[1..] {
            assert!(c[0].abs() < 1e-3, "{c:?}");
        }
        // Irradiance of a uniform field L is pi L in every direction.
        let e = sh.irradiance(Vec3::new(0.3, -0.8, 0.52).normalize());
        assert!((e.x - 2.0 * PI).abs() < 2e-3);
    }

    #[test]
    fn clamped_cosine_projects_to_closed_form() {
        // max(0, z): c0 = sqrt(pi)/2, c(1,0) = sqrt(pi/3), c(2,0) = sqrt(5 pi)/8, others 0.
        let sh = project(65_536, |d| d.z.max(0.0));
        let expect = [
            PI.sqrt() / 2.0,
            0.0,
            (PI / 3.0).sqrt(),
            0.0,
            0.0,
            0.0,
            (5.0 * PI).sqrt() / 8.0,
            0.0,
            0.0,
        ];
        for (i, e) in expect.iter().enumerate() {
            assert!(
                (sh.coeffs[i][0] - e).abs() < 2e-3,
                "c{i} = {} vs {e}",
                sh.coeffs[i][0]
            );
        }
    }

    #[test]
    fn delta_light_irradiance_has_l2_factor() {
        // A delta of irradiance E from direction w, reconstructed facing it: E * 1.0625
        // (sum over bands of A_l (2l+1) / 4pi = 1/4 + 1/2 + 5/16).
        let w = Vec3::new(1.0, 2.0, -0.5).normalize();
        let mut sh = Sh9Rgb::ZERO;
        sh.add_radiance(w, Vec3::splat(3.0), 1.0);
        let e = sh.irradiance(w);
        assert!((e.x - 3.0 * 1.0625).abs() < 1e-4, "{e}");
    }

    #[test]
    fn flat_roundtrip() {
        let mut sh = Sh9Rgb::ZERO;
        sh.add_radiance(Vec3::X, Vec3::new(1.0, 2.0, 3.0), 1.0);
        assert_eq!(Sh9Rgb::from_flat(&sh.to_flat()), sh);
        assert_eq!(sh.to_flat()[3 * 3], sh.coeffs[3][0]);
    }
}

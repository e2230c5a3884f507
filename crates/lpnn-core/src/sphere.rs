//! Direction sets and sampling on the unit sphere and hemisphere.

use glam::{Quat, Vec3};
use rand::Rng;
use std::f32::consts::PI;

/// The most directions any bake takes per point (2^20): probes, references and the files that
/// record them. A direction table or a count past this is a typo or a hostile file (4,294,967,295
/// samples asked for 16 GB before any message).
pub const MAX_SAMPLES: u32 = 1 << 20;

/// The most surface bounces a bake follows: each adds a ray per path, and light past a few
/// bounces is below the Monte Carlo noise.
pub const MAX_BOUNCES: u32 = 64;

/// `n` spherical-Fibonacci directions: near-uniform, equal-area stratification of the sphere
/// (point i at height `z = 1 − (2i+1)/n`, azimuth `2π i / φ`).
pub fn fibonacci_sphere(n: usize) -> Vec<Vec3> {
    (0..n).map(|i| fibonacci_point(i, n)).collect()
}

/// Point i of the n-point spherical Fibonacci set.
#[inline]
pub fn fibonacci_point(i: usize, n: usize) -> Vec3 {
    const GOLDEN: f64 = 1.618_033_988_749_895;
    let z = 1.0 - (2.0 * i as f64 + 1.0) / n as f64;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let phi = 2.0 * std::f64::consts::PI * (i as f64 / GOLDEN).fract();
    Vec3::new((r * phi.cos()) as f32, (r * phi.sin()) as f32, z as f32)
}

/// A uniformly random unit vector.
pub fn random_unit_vector(rng: &mut impl Rng) -> Vec3 {
    let z = 1.0 - 2.0 * rng.random::<f32>();
    let r = (1.0 - z * z).max(0.0).sqrt();
    let phi = 2.0 * PI * rng.random::<f32>();
    Vec3::new(r * phi.cos(), r * phi.sin(), z)
}

/// A uniformly random rotation (Shoemake's method).
pub fn random_rotation(rng: &mut impl Rng) -> Quat {
    let (u1, u2, u3): (f32, f32, f32) = (rng.random(), rng.random(), rng.random());
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    let (t2, t3) = (2.0 * PI * u2, 2.0 * PI * u3);
    Quat::from_xyzw(a * t2.sin(), a * t2.cos(), b * t3.sin(), b * t3.cos()).normalize()
}

/// Cosine-weighted direction on the hemisphere around unit `n` (pdf = cos θ / π).
pub fn cosine_hemisphere(n: Vec3, rng: &mut impl Rng) -> Vec3 {
    let (u1, u2): (f32, f32) = (rng.random(), rng.random());
    let r = u1.sqrt();
    let phi = 2.0 * PI * u2;
    let (t, b) = n.any_orthonormal_pair();
    let local = Vec3::new(r * phi.cos(), r * phi.sin(), (1.0 - u1).max(0.0).sqrt());
    (t * local.x + b * local.y + n * local.z).normalize()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::stream;

    #[test]
    fn fibonacci_is_unit_and_balanced() {
        let d = fibonacci_sphere(1000);
        let mean: Vec3 = d.iter().copied().sum::<Vec3>() / 1000.0;
        assert!(mean.length() < 1e-2);
        assert!(d.iter().all(|v| (v.length() - 1.0).abs() < 1e-5));
    }

    #[test]
    fn cosine_hemisphere_stays_above() {
        let mut rng = stream(1, 0, 0);
        let n = Vec3::new(0.2, -0.9, 0.1).normalize();
        let mut mean_cos = 0.0;
        for _ in 0..20_000 {
            let d = cosine_hemisphere(n, &mut rng);
            assert!(d.dot(n) >= -1e-5);
            mean_cos += d.dot(n);
        }
        // E[cos] under cos/pi is 2/3.
        assert!((mean_cos / 20_000.0 - 2.0 / 3.0).abs() < 1e-2);
    }

    #[test]
    fn random_rotation_is_rotation() {
        let mut rng = stream(2, 0, 0);
        let q = random_rotation(&mut rng);
        assert!((q.length() - 1.0).abs() < 1e-5);
    }
}

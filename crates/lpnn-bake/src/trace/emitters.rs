//! Emissive triangles as lights: chosen in proportion to their power, a point uniform on the
//! chosen triangle. Lets the integrator sample small emitters directly (next-event estimation)
//! instead of waiting for a bounce to hit them.

use crate::scene::Scene;
use glam::Vec3;
use lpnn_core::features::luminance;
use rand::Rng;

/// The scene's emitters and their sampling distribution.
#[derive(Clone, Debug, Default)]
pub struct Emitters {
    /// Emissive triangle indices.
    triangles: Vec<u32>,
    /// Cumulative selection probability, same order.
    cdf: Vec<f64>,
    /// Per scene triangle: selection probability / area (the area density of a sample), 0 for
    /// non-emitters. Empty when the scene has no emitter.
    area_pdf: Vec<f32>,
}

/// A point sampled on an emitter.
pub struct EmitterSample {
    pub triangle: u32,
    pub u: f32,
    pub v: f32,
    pub position: Vec3,
    /// Unit geometric normal by winding.
    pub normal: Vec3,
    /// Density per unit area.
    pub area_pdf: f32,
}

impl Emitters {
    /// The emitters of `scene` (none when no material emits).
    pub fn new(scene: &Scene) -> Emitters {
        if !scene.has_emission() {
            return Emitters::default();
        }
        let mut triangles = Vec::new();
        let mut power = Vec::new();
        let mut area = Vec::new();
        for (i, t) in scene.positions.iter().enumerate() {
            let e = scene.materials[scene.material[i] as usize].emissive;
            if e == Vec3::ZERO {
                continue;
            }
            let a = 0.5 * (t[1] - t[0]).cross(t[2] - t[0]).length();
            let w = luminance(e).max(e.max_element()) as f64 * a as f64;
            if w > 0.0 {
                triangles.push(i as u32);
                power.push(w);
                area.push(a);
            }
        }
        let total: f64 = power.iter().sum();
        if triangles.is_empty() || !(total > 0.0 && total.is_finite()) {
            return Emitters::default();
        }
        let mut acc = 0.0;
        let cdf = power
            .iter()
            .map(|w| {
                acc += w / total;
                acc
            })
            .collect();
        let mut area_pdf = vec![0.0f32; scene.positions.len()];
        for ((t, w), a) in triangles.iter().zip(&power).zip(&area) {
            area_pdf[*t as usize] = ((w / total) / *a as f64) as f32;
        }
        Emitters {
            triangles,
            cdf,
            area_pdf,
        }
    }

    /// Whether there is anything to sample.
    pub fn is_empty(&self) -> bool {
        self.triangles.is_empty()
    }

    /// The area density with which triangle `t` is sampled (0 for a non-emitter).
    pub fn area_pdf(&self, t: u32) -> f32 {
        self.area_pdf.get(t as usize).copied().unwrap_or(0.0)
    }

    /// The sampling table: emissive triangles, their cumulative selection probabilities and,
    /// per scene triangle, the area density (for the GPU backend, which samples the same way).
    pub fn table(&self) -> (&[u32], &[f64], &[f32]) {
        (&self.triangles, &self.cdf, &self.area_pdf)
    }

    /// A point on an emitter.
    pub fn sample(&self, scene: &Scene, rng: &mut impl Rng) -> EmitterSample {
        // An f32 draw against the table in f32, as the GPU kernel does (WGSL has no f64): the
        // same emitter for the same number on both backends.
        let x: f32 = rng.random();
        let k = self
            .cdf
            .partition_point(|c| (*c as f32) < x)
            .min(self.triangles.len() - 1);
        let t = self.triangles[k];
        let (mut u, mut v): (f32, f32) = (rng.random(), rng.random());
        if u + v > 1.0 {
            (u, v) = (1.0 - u, 1.0 - v);
        }
        let p = scene.positions[t as usize];
        let ng = (p[1] - p[0]).cross(p[2] - p[0]);
        EmitterSample {
            triangle: t,
            u,
            v,
            position: p[0] * (1.0 - u - v) + p[1] * u + p[2] * v,
            normal: ng.normalize_or_zero(),
            area_pdf: self.area_pdf[t as usize],
        }
    }
}

/// The power heuristic (β = 2) weight of a sample drawn with density `a` against `b`.
#[inline]
pub fn power_heuristic(a: f32, b: f32) -> f32 {
    let (a2, b2) = (a * a, b * b);
    if a2 + b2 > 0.0 { a2 / (a2 + b2) } else { 0.0 }
}

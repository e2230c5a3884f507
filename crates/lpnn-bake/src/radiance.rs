//! The radiance integrator: incoming radiance at a point, projected onto L2 SH.
//!
//! Per probe, `samples` directions from a spherical-Fibonacci set under a seeded random rotation
//! (stratified and unbiased). Each direction is a path: Lambertian bounces (albedo = base colour,
//! cosine-weighted sampling), emission on every hit, next-event estimation with shadow rays to
//! every punctual light at every bounce, the sky on escape, Russian roulette from the third
//! bounce on. Emissive triangles are also sampled directly ([`crate::emitters`]) at every
//! surface vertex and, once per direction, at the probe itself, combined with the directional
//! samples by the power heuristic (multiple importance sampling), so small emitters do not
//! leave the probes noisy. Light reflected off `k` surfaces counts as `k` bounces: with
//! `bounces = B`, emission is gathered at path vertices `0..=B` and light sampling at vertices
//! `0..B`. Direct light from punctual lights at the probe itself is added as exact deltas. The
//! SH coefficients hold radiance (see `lpnn_core::sh`). Back faces of single-sided materials
//! absorb.

use crate::bvh::SceneBvh;
use crate::emitters::{Emitters, power_heuristic};
use crate::scene::Scene;
use crate::sky::Sky;
use glam::Vec3;
use lpnn_core::ray::RayQuery;
use lpnn_core::rng::{stage, stream};
use lpnn_core::sh::Sh9Rgb;
use lpnn_core::sphere::{cosine_hemisphere, fibonacci_point, random_rotation};
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::f32::consts::PI;

/// Integrator parameters.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RadianceSettings {
    /// Directions per probe.
    pub samples: u32,
    /// Surface reflections followed (0: what the probe sees directly).
    pub bounces: u32,
    pub seed: u64,
}

impl Default for RadianceSettings {
    fn default() -> Self {
        RadianceSettings {
            samples: 256,
            bounces: 2,
            seed: 0,
        }
    }
}

/// The scene ready to be traced: geometry, its BVH, the sky and the emitters.
pub struct Tracer<'a> {
    pub scene: &'a Scene,
    pub bvh: &'a SceneBvh,
    pub sky: &'a Sky,
    emitters: Emitters,
}

impl<'a> Tracer<'a> {
    /// A tracer that samples the scene's emissive triangles directly.
    pub fn new(scene: &'a Scene, bvh: &'a SceneBvh, sky: &'a Sky) -> Tracer<'a> {
        Tracer {
            scene,
            bvh,
            sky,
            emitters: Emitters::new(scene),
        }
    }

    /// The same tracer finding emitters only by the paths' own directions (for tests that
    /// need every path to carry the same value, as in the white furnace).
    pub fn without_emitter_sampling(mut self) -> Self {
        self.emitters = Emitters::default();
        self
    }
}

impl Tracer<'_> {
    /// Radiance arriving at `origin` from direction `dir` along one path. `dir_pdf` is the
    /// solid-angle density `dir` was drawn with when emitters were also sampled at `origin`
    /// (the probe), so that emission seen along `dir` is weighted against that; `None` counts
    /// it fully (a camera ray).
    pub fn path_radiance(
        &self,
        origin: Vec3,
        dir: Vec3,
        bounces: u32,
        dir_pdf: Option<f32>,
        rng: &mut impl Rng,
    ) -> Vec3 {
        let eps = self.bvh.epsilon();
        let has_lights = !self.scene.lights.is_empty();
        let has_sky = !self.sky.is_black();
        let sample_emitters = !self.emitters.is_empty();
        let mut l = Vec3::ZERO;
        let mut beta = Vec3::ONE;
        let (mut o, mut d) = (origin, dir);
        let mut prev_pdf = dir_pdf;
        for depth in 0..=bounces {
            let Some(h) = self.bvh.closest_hit(o, d, f32::INFINITY) else {
                if has_sky {
                    l += beta * self.sky.radiance(d);
                }
                break;
            };
            let tri = h.triangle as usize;
            let e = self.scene.emission(tri, h.u, h.v, h.front_face);
            if e != Vec3::ZERO {
                let w = match prev_pdf {
                    Some(p) if sample_emitters => {
                        let cos_y = h.normal.dot(d).abs().max(1e-8);
                        power_heuristic(p, self.emitters.area_pdf(h.triangle) * h.t * h.t / cos_y)
                    }
                    _ => 1.0,
                };
                l += beta * e * w;
            }
            if depth == bounces {
                break;
            }
            let m = &self.scene.materials[self.scene.material[tri] as usize];
            if !h.front_face && !m.double_sided {
                break;
            }
            let n = if h.front_face { h.normal } else { -h.normal };
            let albedo = self.scene.albedo(tri, h.u, h.v);
            let p = o + d * h.t + n * eps;
            if has_lights {
                let e = self.direct_irradiance(p, Some(n));
                l += beta * albedo / PI * e;
            }
            if sample_emitters {
                l += beta * albedo / PI * self.emitter_sample(p, Some(n), rng).1;
            }
            beta *= albedo;
            if depth >= 2 {
                let q = beta.max_element().min(0.95);
                if q <= 0.0 || rng.random::<f32>() > q {
                    break;
                }
                beta /= q;
            }
            if beta == Vec3::ZERO {
                break;
            }
            o = p;
            d = cosine_hemisphere(n, rng);
            prev_pdf = Some(n.dot(d).max(1e-8) / PI);
        }
        l
    }

    /// One emitter sample seen from `p`: its direction and its MIS-weighted contribution to
    /// `∫ L cos dω` on a surface of normal `n` (cosine-weighted BSDF sampling is the other
    /// strategy), or, with no normal, to `∫ L dω` at a probe (uniform sphere sampling).
    fn emitter_sample(&self, p: Vec3, n: Option<Vec3>, rng: &mut impl Rng) -> (Vec3, Vec3) {
        let s = self.emitters.sample(self.scene, rng);
        let to = s.position - p;
        let d2 = to.length_squared();
        if d2 <= 0.0 {
            return (Vec3::Y, Vec3::ZERO);
        }
        let dist = d2.sqrt();
        let wi = to / dist;
        let cos_x = n.map_or(1.0, |n| n.dot(wi));
        let cos_y = s.normal.dot(wi).abs();
        if cos_x <= 0.0 || cos_y <= 1e-8 {
            return (wi, Vec3::ZERO);
        }
        let front = s.normal.dot(wi) < 0.0;
        let le = self.scene.emission(s.triangle as usize, s.u, s.v, front);
        if le == Vec3::ZERO || self.bvh.occluded(p, wi, dist * (1.0 - 1e-4)) {
            return (wi, Vec3::ZERO);
        }
        let pdf_light = s.area_pdf * d2 / cos_y;
        let pdf_other = n.map_or(1.0 / (4.0 * PI), |_| cos_x / PI);
        (
            wi,
            le * cos_x * power_heuristic(pdf_light, pdf_other) / pdf_light,
        )
    }

    /// Irradiance from the punctual lights at `p` on a surface of normal `n` (cosine-weighted),
    /// or, without a normal, the sum of the unoccluded lights' deltas.
    fn direct_irradiance(&self, p: Vec3, n: Option<Vec3>) -> Vec3 {
        let mut e = Vec3::ZERO;
        for light in &self.scene.lights {
            let Some((irr, wi, dist)) = light.incident(p) else {
                continue;
            };
            let cos = n.map_or(1.0, |n| n.dot(wi));
            if cos <= 0.0 {
                continue;
            }
            let t_max = if dist.is_finite() {
                dist * (1.0 - 1e-4)
            } else {
                f32::INFINITY
            };
            if !self.bvh.occluded(p, wi, t_max) {
                e += irr * cos;
            }
        }
        e
    }

    /// The SH of the radiance arriving at `p`; `index` names the probe's random stream.
    pub fn probe_sh(&self, p: Vec3, index: u64, settings: &RadianceSettings) -> Sh9Rgb {
        let mut rng = stream(settings.seed, stage::RADIANCE, index);
        let rot = random_rotation(&mut rng);
        let n = settings.samples.max(1) as usize;
        let w = 4.0 * PI / n as f32;
        let mut sh = Sh9Rgb::ZERO;
        let sphere_pdf = 1.0 / (4.0 * PI);
        for i in 0..n {
            let d = (rot * fibonacci_point(i, n)).normalize();
            let l = self.path_radiance(p, d, settings.bounces, Some(sphere_pdf), &mut rng);
            sh.add_radiance(d, l, w);
            if !self.emitters.is_empty() {
                // The estimate is L·w_mis / pdf per sample; averaged over the n samples.
                let (wi, c) = self.emitter_sample(p, None, &mut rng);
                sh.add_radiance(wi, c, 1.0 / n as f32);
            }
        }
        for light in &self.scene.lights {
            if let Some((irr, wi, dist)) = light.incident(p) {
                let t_max = if dist.is_finite() {
                    dist * (1.0 - 1e-4)
                } else {
                    f32::INFINITY
                };
                if !self.bvh.occluded(p, wi, t_max) {
                    sh.add_radiance(wi, irr, 1.0);
                }
            }
        }
        sh
    }
}

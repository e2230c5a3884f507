//! The radiance integrator: incoming radiance at a point, projected onto L2 SH.
//!
//! Per probe, `samples` directions from a spherical-Fibonacci set under a seeded random rotation
//! (stratified and unbiased). Each direction is a path: Lambertian bounces (albedo = base colour,
//! cosine-weighted sampling), emission on every hit, next-event estimation with shadow rays to
//! every punctual light at every bounce, the sky on escape, Russian roulette from the third
//! bounce on. Emissive triangles are also sampled directly ([`crate::trace::emitters`]) at every
//! surface vertex and, once per direction, at the probe itself, combined with the directional
//! samples by the power heuristic (multiple importance sampling), so small emitters do not
//! leave the probes noisy. Light reflected off `k` surfaces counts as `k` bounces: with
//! `bounces = B`, emission is gathered at path vertices `0..=B` and light sampling at vertices
//! `0..B`. Direct light from punctual lights at the probe itself is added as exact deltas. The
//! SH coefficients hold radiance (see `lpnn_core::sh`). Back faces of single-sided materials
//! absorb.
//!
//! A probe's paths advance together ([`Tracer::trace_paths`]): each bounce's rays go to the BVH
//! as one batch, then the shadow rays as another, which large scenes trace twice as fast as one
//! ray at a time. Each path draws from its own stream, seeded from the probe's, in the order it
//! would alone, so the result does not depend on how paths are grouped.

use crate::bvh::SceneBvh;
use crate::scene::Scene;
use crate::trace::emitters::{Emitters, power_heuristic};
use crate::trace::sky::Sky;
use glam::Vec3;
use lpnn_core::ray::{Ray, RayQuery};
use lpnn_core::rng::{PathRng, stage, stream};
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
    /// A hash of what lights the scene (materials, lights, sky, the emitters sampled), made
    /// once: a backend that holds a lighting uploaded tells by it whether a tracer's is the
    /// same (lighting scenarios relight one geometry) without comparing the arrays each bake.
    lighting: u64,
}

impl<'a> Tracer<'a> {
    /// A tracer that samples the scene's emissive triangles directly.
    pub fn new(scene: &'a Scene, bvh: &'a SceneBvh, sky: &'a Sky) -> Tracer<'a> {
        let emitters = Emitters::new(scene);
        Tracer {
            lighting: lighting_hash(scene, sky, &emitters),
            scene,
            bvh,
            sky,
            emitters,
        }
    }

    /// See the field: equal for tracers that light the scene alike.
    pub fn lighting(&self) -> u64 {
        self.lighting
    }

    /// The emitters it samples (empty when it does not).
    pub fn emitters(&self) -> &Emitters {
        &self.emitters
    }

    /// The same tracer finding emitters only by the paths' own directions (for tests that
    /// need every path to carry the same value, as in the white furnace).
    pub fn without_emitter_sampling(mut self) -> Self {
        self.emitters = Emitters::default();
        self.lighting = lighting_hash(self.scene, self.sky, &self.emitters);
        self
    }
}

/// [`Tracer::lighting`]: the materials, lights and sky as their bits, and the emitter table.
fn lighting_hash(scene: &Scene, sky: &Sky, emitters: &Emitters) -> u64 {
    use std::hash::{Hash, Hasher};
    let mut h = std::collections::hash_map::DefaultHasher::new();
    let bits = |h: &mut std::collections::hash_map::DefaultHasher, v: &[f32]| {
        v.iter().for_each(|x| x.to_bits().hash(h))
    };
    // Debug text covers every field (textures by index); materials and lights are few.
    format!("{:?}{:?}", scene.materials, scene.lights).hash(&mut h);
    match sky {
        Sky::None => 0u8.hash(&mut h),
        Sky::Constant(c) => {
            1u8.hash(&mut h);
            bits(&mut h, &c.to_array());
        }
        Sky::Equirect {
            width,
            height,
            texels,
        } => {
            2u8.hash(&mut h);
            (width, height).hash(&mut h);
            texels.iter().for_each(|t| bits(&mut h, &t.to_array()));
        }
    }
    let (tris, cdf, pdf) = emitters.table();
    tris.hash(&mut h);
    cdf.iter().for_each(|c| c.to_bits().hash(&mut h));
    bits(&mut h, pdf);
    h.finish()
}

/// The random rotation of probe `index`'s direction set. The GPU backend takes the same
/// rotation, so both backends trace the same directions.
pub fn probe_rotation(seed: u64, index: u64) -> glam::Quat {
    random_rotation(&mut stream(seed, stage::RADIANCE, index))
}

/// Where a path starts: a ray from the probe or the camera.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PathStart {
    pub origin: Vec3,
    /// Unit direction.
    pub dir: Vec3,
    /// The solid-angle density `dir` was drawn with when emitters were also sampled at
    /// `origin` (the probe), so that emission seen along `dir` is weighted against that; `None`
    /// counts it fully (a camera ray).
    pub dir_pdf: Option<f32>,
}

/// Shadow rays waiting for one batched occlusion query, each with what it contributes when
/// nothing blocks it.
struct ShadowRays<T> {
    rays: Vec<Ray>,
    adds: Vec<T>,
}

impl<T> ShadowRays<T> {
    fn new() -> Self {
        ShadowRays {
            rays: Vec::new(),
            adds: Vec::new(),
        }
    }

    fn push(&mut self, ray: Ray, add: T) {
        self.rays.push(ray);
        self.adds.push(add);
    }

    /// Traces them, hands each unblocked one to `apply`, and empties the list.
    fn resolve(&mut self, bvh: &SceneBvh, mut apply: impl FnMut(&Ray, &T)) {
        let mut blocked = vec![false; self.rays.len()];
        bvh.occluded_many(&self.rays, &mut blocked);
        for ((ray, add), b) in self.rays.iter().zip(&self.adds).zip(&blocked) {
            if !b {
                apply(ray, add);
            }
        }
        self.rays.clear();
        self.adds.clear();
    }
}

/// The ray toward a light `dist` away (infinitely for directional lights), stopping short of it.
fn light_ray(p: Vec3, wi: Vec3, dist: f32) -> Ray {
    let t_max = if dist.is_finite() {
        dist * (1.0 - 1e-4)
    } else {
        f32::INFINITY
    };
    Ray {
        origin: p,
        dir: wi,
        t_max,
    }
}

impl Tracer<'_> {
    /// Radiance arriving at `start.origin` from `start.dir` along one path.
    pub fn path_radiance(&self, start: PathStart, bounces: u32, rng: &mut impl Rng) -> Vec3 {
        self.trace_paths(&[start], bounces, std::slice::from_mut(rng))[0]
    }

    /// Radiance along many paths, path `i` drawing from `rngs[i]`. The paths advance together,
    /// a bounce at a time: each bounce's rays go to the BVH as one batch, then its shadow rays
    /// as another, which in large scenes is much faster than one ray at a time (see
    /// [`crate::bvh::traverse`]). Each path's numbers are drawn in the same order as if it were
    /// traced alone, so the result does not depend on which paths share a batch.
    pub fn trace_paths<R: Rng>(
        &self,
        starts: &[PathStart],
        bounces: u32,
        rngs: &mut [R],
    ) -> Vec<Vec3> {
        assert_eq!(starts.len(), rngs.len(), "one random stream per path");
        let eps = self.bvh.epsilon();
        let has_sky = !self.sky.is_black();
        let sample_emitters = !self.emitters.is_empty();
        let mut l = vec![Vec3::ZERO; starts.len()];
        let mut beta = vec![Vec3::ONE; starts.len()];
        let mut rays: Vec<Ray> = starts
            .iter()
            .map(|s| Ray {
                origin: s.origin,
                dir: s.dir,
                t_max: f32::INFINITY,
            })
            .collect();
        let mut prev_pdf: Vec<Option<f32>> = starts.iter().map(|s| s.dir_pdf).collect();
        let mut alive: Vec<usize> = (0..starts.len()).collect();
        let mut batch = Vec::with_capacity(starts.len());
        let mut hits = Vec::with_capacity(starts.len());
        let mut shadows = ShadowRays::new();
        for depth in 0..=bounces {
            batch.clear();
            batch.extend(alive.iter().map(|i| rays[*i]));
            hits.clear();
            hits.resize(batch.len(), None);
            self.bvh.closest_hits(&batch, &mut hits);
            let mut still = 0;
            for k in 0..alive.len() {
                let i = alive[k];
                let Ray {
                    origin: o, dir: d, ..
                } = rays[i];
                let Some(h) = hits[k] else {
                    if has_sky {
                        l[i] += beta[i] * self.sky.radiance(d);
                    }
                    continue;
                };
                let tri = h.triangle as usize;
                let e = self.scene.emission(tri, h.u, h.v, h.front_face);
                if e != Vec3::ZERO {
                    let w = match prev_pdf[i] {
                        Some(p) if sample_emitters => {
                            let cos_y = h.normal.dot(d).abs().max(1e-8);
                            let light_pdf = self.emitters.area_pdf(h.triangle) * h.t * h.t / cos_y;
                            power_heuristic(p, light_pdf)
                        }
                        _ => 1.0,
                    };
                    l[i] += beta[i] * e * w;
                }
                if depth == bounces {
                    continue;
                }
                let m = &self.scene.materials[self.scene.material[tri] as usize];
                if !h.front_face && !m.double_sided {
                    continue;
                }
                let n = if h.front_face { h.normal } else { -h.normal };
                let albedo = self.scene.albedo(tri, h.u, h.v);
                let p = o + d * h.t + n * eps;
                let reflect = beta[i] * albedo / PI;
                for light in &self.scene.lights {
                    if let Some((irr, wi, dist)) = light.incident(p) {
                        let cos = n.dot(wi);
                        if cos > 0.0 {
                            shadows.push(light_ray(p, wi, dist), (i, reflect * irr * cos));
                        }
                    }
                }
                let rng = &mut rngs[i];
                if sample_emitters && let Some((ray, c)) = self.emitter_sample(p, Some(n), rng) {
                    shadows.push(ray, (i, reflect * c));
                }
                beta[i] *= albedo;
                if depth >= 2 {
                    let q = beta[i].max_element().min(0.95);
                    if q <= 0.0 || rng.random::<f32>() > q {
                        continue;
                    }
                    beta[i] /= q;
                }
                if beta[i] == Vec3::ZERO {
                    continue;
                }
                let d = cosine_hemisphere(n, rng);
                rays[i] = Ray {
                    origin: p,
                    dir: d,
                    t_max: f32::INFINITY,
                };
                prev_pdf[i] = Some(n.dot(d).max(1e-8) / PI);
                alive[still] = i;
                still += 1;
            }
            alive.truncate(still);
            shadows.resolve(self.bvh, |_, (i, add)| l[*i] += *add);
            if alive.is_empty() {
                break;
            }
        }
        l
    }

    /// One emitter sample seen from `p`: the shadow ray toward it and, if nothing blocks that,
    /// its MIS-weighted contribution to `∫ L cos dω` on a surface of normal `n`
    /// (cosine-weighted BSDF sampling is the other strategy), or, with no normal, to `∫ L dω`
    /// at a probe (uniform sphere sampling). None when it cannot contribute.
    fn emitter_sample(&self, p: Vec3, n: Option<Vec3>, rng: &mut impl Rng) -> Option<(Ray, Vec3)> {
        let s = self.emitters.sample(self.scene, rng);
        let to = s.position - p;
        let d2 = to.length_squared();
        if d2 <= 0.0 {
            return None;
        }
        let dist = d2.sqrt();
        let wi = to / dist;
        let cos_x = n.map_or(1.0, |n| n.dot(wi));
        let cos_y = s.normal.dot(wi).abs();
        if cos_x <= 0.0 || cos_y <= 1e-8 {
            return None;
        }
        let front = s.normal.dot(wi) < 0.0;
        let le = self.scene.emission(s.triangle as usize, s.u, s.v, front);
        if le == Vec3::ZERO {
            return None;
        }
        let pdf_light = s.area_pdf * d2 / cos_y;
        let pdf_other = n.map_or(1.0 / (4.0 * PI), |_| cos_x / PI);
        let ray = Ray {
            origin: p,
            dir: wi,
            t_max: dist * (1.0 - 1e-4),
        };
        Some((
            ray,
            le * cos_x * power_heuristic(pdf_light, pdf_other) / pdf_light,
        ))
    }

    /// The SH of the radiance arriving at `p`; `index` names the probe's random stream.
    pub fn probe_sh(&self, p: Vec3, index: u64, settings: &RadianceSettings) -> Sh9Rgb {
        let rot = probe_rotation(settings.seed, index);
        let n = settings.samples.max(1) as usize;
        // Direction i's path draws from path stream 2i, its emitter sample from 2i + 1: the
        // GPU's streams, so the backends agree sample by sample.
        let mut rngs: Vec<PathRng> = (0..n)
            .map(|i| PathRng::new(settings.seed, index, 2 * i as u32))
            .collect();
        let sphere_pdf = 1.0 / (4.0 * PI);
        let starts: Vec<PathStart> = (0..n)
            .map(|i| PathStart {
                origin: p,
                dir: (rot * fibonacci_point(i, n)).normalize(),
                dir_pdf: Some(sphere_pdf),
            })
            .collect();
        // One emitter sample per direction at the probe itself, drawn before its path; each
        // estimates L·w_mis / pdf, averaged over the n of them.
        let mut shadows = ShadowRays::new();
        if !self.emitters.is_empty() {
            for i in 0..n {
                let mut rng = PathRng::new(settings.seed, index, 2 * i as u32 + 1);
                if let Some((ray, c)) = self.emitter_sample(p, None, &mut rng) {
                    shadows.push(ray, (c, 1.0 / n as f32));
                }
            }
        }
        let l = self.trace_paths(&starts, settings.bounces, &mut rngs);
        let mut sh = Sh9Rgb::ZERO;
        let w = 4.0 * PI / n as f32;
        for (s, l) in starts.iter().zip(&l) {
            sh.add_radiance(s.dir, *l, w);
        }
        // And the exact deltas of the punctual lights.
        for (irr, wi, dist) in self.scene.lights.iter().filter_map(|l| l.incident(p)) {
            shadows.push(light_ray(p, wi, dist), (irr, 1.0));
        }
        shadows.resolve(self.bvh, |ray, (c, w)| sh.add_radiance(ray.dir, *c, *w));
        sh
    }
}

//! Candidate classification: free space, inside geometry, or at a light.
//!
//! As Unity's APV validity and DDGI's probe relocation decide it: from each candidate, `rays`
//! directions (spherical Fibonacci under a seeded random rotation) are traced without a length
//! limit; if more than `back_face_fraction` of *all* rays hit a back face (by winding), the
//! candidate is inside geometry. The default 0.25 is DDGI's: a point in the open sees at most a
//! few back faces (the underside of a floor seen from below counts, so candidates under a
//! terrain are inside too), a point inside a closed mesh sees nothing else.
//!
//! A double-sided closed mesh has no back faces: every face is front-facing from inside too. So
//! a point whose every ray hits within `enclosed_radius` is classed *enclosed* here, a
//! suspicion only: the chain (three lattice spacings) bakes it and leaves it out only if no
//! light reaches it at all (its SH is zero while other candidates' are not); a lit closet stays
//! free. The inside of `cornell_box.glb`'s logo cube is such a pocket.
//!
//! A candidate closer to a point or spot light than `light_clearance` lattice spacings is *at a
//! light* ([`at_lights`]): a punctual light is a point, so the candidate's irradiance `I / d²`
//! is at least 9 times that of its lattice neighbours (at `3/4` of a spacing or more) at the
//! default quarter spacing, and interpolating from it lights the whole star of tetrahedra
//! around it by a value that holds only within centimetres of the lamp. Measured on a generated
//! room (`models/README.md`): a probe kept 4.4 cm from a spot light gave every method that kept
//! it a relative RMSE over 6 (greedy, which drops it, 0.57). Emissive triangles are geometry, and
//! their irradiance is bounded; they do not count.

use crate::backend::{BakeBackend, BakeError, Tick};
use crate::bvh::SceneBvh;
use crate::radiance::Tracer;
use crate::scene::{Light, LightKind};
use glam::Vec3;
use lpnn_core::candidates::CandidateClass;
use lpnn_core::ray::{Hit, Ray, RayQuery};
use lpnn_core::rng::{stage, stream};
use lpnn_core::sphere::{fibonacci_point, random_rotation};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Classification parameters.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClassifySettings {
    pub rays: u32,
    /// A candidate is inside when more than this share of its rays hit back faces.
    pub back_face_fraction: f32,
    /// A point whose every ray hits within this distance (metres) is suspected enclosed; 0
    /// turns the test off.
    #[serde(default)]
    pub enclosed_radius: f32,
    /// A candidate closer than this many lattice spacings to a point or spot light is at a
    /// light and left out; 0 turns the test off. Default 0.25.
    #[serde(default = "default_light_clearance")]
    pub light_clearance: f32,
    pub seed: u64,
}

fn default_light_clearance() -> f32 {
    0.25
}

impl Default for ClassifySettings {
    fn default() -> Self {
        ClassifySettings {
            rays: 64,
            back_face_fraction: 0.25,
            enclosed_radius: 0.0,
            light_clearance: default_light_clearance(),
            seed: 0,
        }
    }
}

/// Points classified per batch of rays handed to the backend.
const BLOCK: usize = 4096;

/// The class of every point (point i uses random stream i), its rays traced by `backend` in
/// batches. Calls `tick` as points are done.
pub fn classify(
    tracer: &Tracer,
    backend: &dyn BakeBackend,
    points: &[Vec3],
    settings: &ClassifySettings,
    tick: Tick,
) -> Result<Vec<CandidateClass>, BakeError> {
    let n = settings.rays.max(1) as usize;
    let mut out = Vec::with_capacity(points.len());
    for (b, chunk) in points.chunks(BLOCK).enumerate() {
        let rays: Vec<Ray> = chunk
            .par_iter()
            .enumerate()
            .flat_map_iter(|(k, p)| rays_of(*p, settings, (b * BLOCK + k) as u64))
            .collect();
        let hits = backend.closest_hits(tracer, &rays)?;
        out.extend(hits.chunks(n).map(|h| decide(h, settings)));
        tick(chunk.len() as u64);
    }
    Ok(out)
}

/// The class of one point, drawing from random stream `stream_id`, traced on the CPU.
pub fn classify_point(
    bvh: &SceneBvh,
    p: Vec3,
    settings: &ClassifySettings,
    stream_id: u64,
) -> CandidateClass {
    let rays = rays_of(p, settings, stream_id);
    let mut hits = vec![None; rays.len()];
    bvh.closest_hits(&rays, &mut hits);
    decide(&hits, settings)
}

/// A point's classification rays: `rays` spherical-Fibonacci directions under the rotation
/// drawn from its stream.
fn rays_of(p: Vec3, settings: &ClassifySettings, stream_id: u64) -> Vec<Ray> {
    let n = settings.rays.max(1) as usize;
    let mut rng = stream(settings.seed, stage::CLASSIFY, stream_id);
    let rot = random_rotation(&mut rng);
    (0..n)
        .map(|k| Ray {
            origin: p,
            dir: (rot * fibonacci_point(k, n)).normalize(),
            t_max: f32::INFINITY,
        })
        .collect()
}

/// Which of `points` lie closer than `radius` (metres, scene-local frame like the points) to a
/// point or spot light of `lights`. Directional lights have no position. A radius of 0 (or
/// below) marks none.
pub fn at_lights(points: &[Vec3], lights: &[Light], radius: f32) -> Vec<bool> {
    let near: Vec<Vec3> = lights
        .iter()
        .filter(|l| !matches!(l.kind, LightKind::Directional))
        .map(|l| l.position)
        .collect();
    let r2 = radius * radius;
    points
        .par_iter()
        .map(|p| radius > 0.0 && near.iter().any(|l| (*l - *p).length_squared() < r2))
        .collect()
}

/// The class that a point's hits say.
fn decide(hits: &[Option<Hit>], settings: &ClassifySettings) -> CandidateClass {
    let n = hits.len();
    let back = hits.iter().flatten().filter(|h| !h.front_face).count();
    if back as f32 > settings.back_face_fraction * n as f32 {
        CandidateClass::InsideGeometry
    } else if settings.enclosed_radius > 0.0
        && hits
            .iter()
            .all(|h| h.is_some_and(|h| h.t < settings.enclosed_radius))
    {
        CandidateClass::Enclosed
    } else {
        CandidateClass::Free
    }
}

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
use crate::scene::{Light, LightKind};
use crate::trace::radiance::Tracer;
use glam::{IVec3, UVec3, Vec3};
use lpnn_core::candidates::{CandidateClass, Lattice};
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

/// The class of every point, point `k` drawing from random stream `stream(k)` (its index in
/// the whole lattice, so that a tile's candidates classify as in a whole bake), its rays
/// traced by `backend` in batches. Calls `tick` as points are done.
pub fn classify(
    tracer: &Tracer,
    backend: &dyn BakeBackend,
    points: &[Vec3],
    stream: &(dyn Fn(usize) -> u64 + Sync),
    settings: &ClassifySettings,
    tick: Tick,
) -> Result<Vec<CandidateClass>, BakeError> {
    let n = settings.rays.max(1) as usize;
    let mut out = Vec::with_capacity(points.len());
    for (b, chunk) in points.chunks(BLOCK).enumerate() {
        let rays: Vec<Ray> = chunk
            .par_iter()
            .enumerate()
            .flat_map_iter(|(k, p)| rays_of(*p, settings, stream(b * BLOCK + k)))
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

/// Which candidates of `lattice` lie closer than `radius` (metres, the scene's local frame like
/// the lattice) to a point or spot light of `lights`, indexed like the lattice. Directional
/// lights have no position; a radius of 0 (or below) marks none. Each light visits only the
/// lattice box around it, so the cost is the number of lights times the box, not times the
/// candidates: scenes with thousands of lamps stay cheap.
pub fn at_lights(lattice: &Lattice, lights: &[Light], radius: f32) -> Vec<bool> {
    let mut near = vec![false; lattice.len()];
    if radius.is_nan() || radius <= 0.0 || lattice.is_empty() {
        return near;
    }
    let r2 = radius * radius;
    let last = lattice.dims.as_ivec3() - 1;
    // Past the lattice's own extent a wider box visits nothing more (and stays in i32).
    let cap = lattice.dims.max_element() as f32 + 2.0;
    for l in lights
        .iter()
        .filter(|l| !matches!(l.kind, LightKind::Directional))
    {
        // One cell wider than the ball on each side, then the exact test on the positions the
        // chain bakes, so rounding cannot miss a candidate.
        let rel = ((l.position - lattice.origin) / lattice.spacing)
            .clamp(Vec3::splat(-cap), lattice.dims.as_vec3() + cap);
        let reach = (radius / lattice.spacing).min(cap);
        let lo = ((rel - reach).floor().as_ivec3() - 1).clamp(IVec3::ZERO, last);
        let hi = ((rel + reach).ceil().as_ivec3() + 1).clamp(IVec3::ZERO, last);
        for z in lo.z..=hi.z {
            for y in lo.y..=hi.y {
                for x in lo.x..=hi.x {
                    let i = lattice.index(UVec3::new(x as u32, y as u32, z as u32));
                    if (lattice.position(i) - l.position).length_squared() < r2 {
                        near[i] = true;
                    }
                }
            }
        }
    }
    near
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

#[cfg(test)]
mod tests {
    use super::*;
    use lpnn_core::candidates::Density;

    fn light(kind: LightKind, position: Vec3) -> Light {
        Light {
            kind,
            position,
            direction: Vec3::NEG_Y,
            intensity: Vec3::ONE,
            range: None,
            node: None,
        }
    }

    /// The lattice box each light visits finds exactly what testing every candidate finds, for
    /// lights inside, on cell faces, at candidates and outside the lattice, and radii from a
    /// tenth to two spacings.
    #[test]
    fn at_lights_matches_testing_every_candidate() {
        let lattice = Lattice::new(
            Vec3::new(-1.0, 0.0, 2.0),
            Vec3::new(2.5, 2.0, 5.0),
            Density::Spacing(0.5),
        )
        .unwrap();
        let points = lattice.positions();
        // A fixed walk over awkward positions (no RNG needed): candidates, faces between them,
        // corners and points past the bounds.
        let mut lights = Vec::new();
        for k in 0..60 {
            let t = k as f32;
            let p = Vec3::new(
                -1.6 + (t * 0.37) % 4.6,
                -0.5 + (t * 0.61) % 3.0,
                1.4 + (t * 0.23) % 4.2,
            );
            let p = if k % 5 == 0 {
                points[(k * 7) % points.len()]
            } else {
                p
            };
            let kind = if k % 2 == 0 {
                LightKind::Point
            } else {
                LightKind::Spot {
                    cos_inner: 0.9,
                    cos_outer: 0.8,
                }
            };
            lights.push(light(kind, p));
        }
        lights.push(light(LightKind::Directional, points[3]));
        for radius in [0.05, 0.125, 0.25, 0.49, 1.0, 1e30, f32::INFINITY] {
            let got = at_lights(&lattice, &lights, radius);
            let want: Vec<bool> = points
                .iter()
                .map(|q| {
                    lights.iter().any(|l| {
                        !matches!(l.kind, LightKind::Directional)
                            && (*q - l.position).length_squared() < radius * radius
                    })
                })
                .collect();
            assert_eq!(got, want, "radius {radius}");
            assert!(got.iter().any(|b| *b), "radius {radius} marks some");
        }
        // The directional light sits on candidate 3 and marks nothing; radius 0 marks nothing.
        let only_sun = [light(LightKind::Directional, points[3])];
        assert!(!at_lights(&lattice, &only_sun, 0.3).iter().any(|b| *b));
        assert!(!at_lights(&lattice, &lights, 0.0).iter().any(|b| *b));
    }
}

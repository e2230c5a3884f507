//! Candidate classification: free space or inside geometry.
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

use crate::bvh::SceneBvh;
use glam::Vec3;
use indicatif::ProgressBar;
use lpnn_core::candidates::CandidateClass;
use lpnn_core::ray::{Ray, RayQuery};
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
    pub seed: u64,
}

impl Default for ClassifySettings {
    fn default() -> Self {
        ClassifySettings {
            rays: 64,
            back_face_fraction: 0.25,
            enclosed_radius: 0.0,
            seed: 0,
        }
    }
}

/// The class of every point (point i uses random stream i).
pub fn classify(
    bvh: &SceneBvh,
    points: &[Vec3],
    settings: &ClassifySettings,
    progress: &ProgressBar,
) -> Vec<CandidateClass> {
    points
        .par_iter()
        .enumerate()
        .map(|(i, p)| {
            let c = classify_point(bvh, *p, settings, i as u64);
            progress.inc(1);
            c
        })
        .collect()
}

/// The class of one point, drawing from random stream `stream_id`.
pub fn classify_point(
    bvh: &SceneBvh,
    p: Vec3,
    settings: &ClassifySettings,
    stream_id: u64,
) -> CandidateClass {
    let n = settings.rays.max(1) as usize;
    let mut rng = stream(settings.seed, stage::CLASSIFY, stream_id);
    let rot = random_rotation(&mut rng);
    let rays: Vec<Ray> = (0..n)
        .map(|k| Ray {
            origin: p,
            dir: (rot * fibonacci_point(k, n)).normalize(),
            t_max: f32::INFINITY,
        })
        .collect();
    let mut hits = vec![None; n];
    bvh.closest_hits(&rays, &mut hits);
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

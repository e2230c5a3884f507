//! Evaluation points: placed in free space, baked as references, and compared with a layout.
//! The metrics themselves are `lpnn_core::eval`'s.

use crate::backend::BakeBackend;
use crate::bvh::SceneBvh;
use crate::chain::classify::{ClassifySettings, classify_point};
use crate::chain::{ChainError, bake_batched};
use crate::trace::radiance::{RadianceSettings, Tracer};
use glam::DVec3;
use lpnn_core::candidates::CandidateClass;
use lpnn_core::eval::{Leaks, Report, best_candidate_eps, hidden_share, metrics};
use lpnn_core::progress::Progress;
use lpnn_core::ray::RayQuery;
use lpnn_core::sh::Sh9Rgb;
use lpnn_core::tetra::{TetraError, Tetrahedralization};

/// Random streams of EPs start here, apart from the candidates' (indexed from 0).
const EP_STREAMS: u64 = 1 << 40;
/// The noise floor's re-bake uses these streams.
const REBAKE_STREAMS: u64 = 2 << 40;

/// How EPs are placed and baked.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EvalSettings {
    /// Number of EPs.
    pub eps: usize,
    /// Best-candidate sampling's candidates per EP.
    pub candidates: usize,
    /// Directions of the reference bake (4x the probes' by convention: [`EvalSettings::for_probes`]).
    pub ref_samples: u32,
    pub bounces: u32,
    pub seed: u64,
    pub classify: ClassifySettings,
    /// Measure even where every reference is zero (no light reaches the EPs: refused by
    /// default, since every error would read 0%).
    pub allow_unlit: bool,
    /// Where EPs may lie besides free space ([`lpnn_core::reach`]): the error is the error
    /// where the player is.
    pub reach: lpnn_core::reach::Reach,
}

/// The most evaluation points a run takes (2^20; each bakes a reference and a re-bake, and
/// 2^40 once asked for 26 TB).
pub const MAX_EPS: usize = 1 << 20;

/// References take this many times the probes' directions, by convention (their noise must be
/// well under the probes').
pub const REFERENCE_SAMPLES_PER_PROBE_SAMPLE: u32 = 4;

impl EvalSettings {
    /// The default settings for probes baked with `samples` directions: references of 4x as
    /// many (within [`lpnn_core::sphere::MAX_SAMPLES`]), as `lpnn bake` uses.
    pub fn for_probes(samples: u32) -> EvalSettings {
        EvalSettings {
            ref_samples: samples
                .saturating_mul(REFERENCE_SAMPLES_PER_PROBE_SAMPLE)
                .clamp(1, lpnn_core::sphere::MAX_SAMPLES),
            ..EvalSettings::default()
        }
    }

    /// Refuses counts no run can take: EPs outside 1..=[`MAX_EPS`], reference samples or
    /// bounces out of their range.
    pub fn check(&self) -> Result<(), crate::chain::ChainError> {
        if !(1..=MAX_EPS).contains(&self.eps) {
            return Err(crate::chain::ChainError::Eps {
                eps: self.eps,
                max: MAX_EPS,
            });
        }
        self.reach
            .check()
            .map_err(|e| crate::chain::ChainError::Reach(e.into()))?;
        crate::chain::check_samples(self.ref_samples, "reference")?;
        crate::chain::check_bounces(self.bounces)
    }
}

impl Default for EvalSettings {
    fn default() -> Self {
        EvalSettings {
            eps: 256,
            candidates: 32,
            ref_samples: 1024,
            bounces: 2,
            seed: 0,
            classify: ClassifySettings::default(),
            allow_unlit: false,
            reach: lpnn_core::reach::Reach::Volume,
        }
    }
}

/// EPs with their reference SH and an independent re-bake (for the noise floor).
#[derive(Clone, Debug)]
pub struct EvalPoints {
    /// World positions, metres.
    pub positions: Vec<DVec3>,
    pub reference: Vec<Sh9Rgb>,
    pub rebake: Vec<Sh9Rgb>,
    /// The lighting scenarios past the first ([`bake_lit_eval_points`]): their reference and
    /// re-bake at the same points; `reference` and `rebake` above are the first's.
    pub more: Vec<EpLighting>,
    /// Seconds spent placing them (shared by every scenario; the rest is their bakes).
    pub place_s: f64,
}

/// The EPs' bakes under another lighting.
#[derive(Clone, Debug)]
pub struct EpLighting {
    pub reference: Vec<Sh9Rgb>,
    pub rebake: Vec<Sh9Rgb>,
}

impl EvalPoints {
    /// Scenario `k`'s reference and re-bake (0 the first).
    pub fn bakes(&self, k: usize) -> (&[Sh9Rgb], &[Sh9Rgb]) {
        match k {
            0 => (&self.reference, &self.rebake),
            _ => (&self.more[k - 1].reference, &self.more[k - 1].rebake),
        }
    }

    /// The EPs under scenario `k` (0 the first): themselves, with that scenario's bakes.
    pub fn scenario(&self, k: usize) -> EvalPoints {
        let (reference, rebake) = self.bakes(k);
        EvalPoints {
            positions: self.positions.clone(),
            reference: reference.to_vec(),
            rebake: rebake.to_vec(),
            more: Vec::new(),
            place_s: self.place_s,
        }
    }

    /// How many lightings they are baked under.
    pub fn scenarios(&self) -> usize {
        1 + self.more.len()
    }

    /// The error of the second bake against the reference: what Monte Carlo noise alone costs.
    pub fn noise_floor(&self) -> lpnn_core::eval::Metrics {
        metrics(&self.rebake, &self.reference)
    }
}

/// Places EPs in the free space of the world box `[lo, hi]`, within the settings' reach, and
/// bakes them twice.
pub fn bake_eval_points(
    tracer: &Tracer,
    backend: &dyn BakeBackend,
    lo: DVec3,
    hi: DVec3,
    settings: &EvalSettings,
    progress: &Progress,
) -> Result<EvalPoints, ChainError> {
    bake_lit_eval_points(&[tracer], backend, lo, hi, settings, progress)
}

/// [`bake_eval_points`] under several lightings of one geometry (scenarios): the points are
/// placed once (by the first tracer's geometry, which all share), and each lighting bakes
/// its reference and re-bake there from the same random streams.
pub fn bake_lit_eval_points(
    tracers: &[&Tracer],
    backend: &dyn BakeBackend,
    lo: DVec3,
    hi: DVec3,
    settings: &EvalSettings,
    progress: &Progress,
) -> Result<EvalPoints, ChainError> {
    let tracer = tracers[0];
    progress.check()?;
    let t = std::time::Instant::now();
    let scene = tracer.scene;
    let bvh: &SceneBvh = tracer.bvh;
    let region = crate::chain::reach::Region::new(scene, bvh, settings.reach)?;
    let positions = best_candidate_eps(
        lo,
        hi,
        settings.eps,
        settings.candidates,
        settings.seed,
        |p, id| {
            // The region's two rays before the classification's 64.
            let p = scene.to_local(p);
            region.contains(p)
                && classify_point(bvh, p, &settings.classify, EP_STREAMS + id)
                    == CandidateClass::Free
        },
    );
    let local: Vec<_> = positions.iter().map(|p| scene.to_local(*p)).collect();
    let place_s = t.elapsed().as_secs_f64();
    let rs = RadianceSettings {
        samples: settings.ref_samples,
        bounces: settings.bounces,
        seed: settings.seed,
    };
    let ids: Vec<u64> = (0..local.len() as u64).map(|i| EP_STREAMS + i).collect();
    let rebake_ids: Vec<u64> = (0..local.len() as u64)
        .map(|i| REBAKE_STREAMS + i)
        .collect();
    let n = (local.len() * tracers.len()) as u64;
    let bar = progress.start("reference", Some(n));
    let mut references = Vec::with_capacity(tracers.len());
    for tr in tracers {
        references.push(bake_batched(
            backend, tr, &local, &ids, &rs, progress, &bar,
        )?);
    }
    drop(bar);
    let bar = progress.start("noise", Some(n));
    let mut lit = Vec::with_capacity(tracers.len());
    for (tr, reference) in tracers.iter().zip(references) {
        let rebake = bake_batched(backend, tr, &local, &rebake_ids, &rs, progress, &bar)?;
        lit.push(EpLighting { reference, rebake });
    }
    drop(bar);
    let first = lit.remove(0);
    Ok(EvalPoints {
        positions,
        reference: first.reference,
        rebake: first.rebake,
        more: lit,
        place_s,
    })
}

/// The layout's report at the EPs, leaks included.
pub fn evaluate(
    tracer: &Tracer,
    positions: &[DVec3],
    sh: &[Sh9Rgb],
    eps: &EvalPoints,
    seed: u64,
) -> Result<Report, TetraError> {
    let tetra = Tetrahedralization::new(positions, seed)?;
    Ok(measure(tracer, &tetra, positions, sh, eps).0)
}

/// The report at the EPs of probes (`positions`, `sh`) already tetrahedralized, leaks
/// included, and each EP's hidden weight ([`hidden_shares`]).
pub fn measure(
    tracer: &Tracer,
    tetra: &Tetrahedralization,
    positions: &[DVec3],
    sh: &[Sh9Rgb],
    eps: &EvalPoints,
) -> (Report, Vec<f64>) {
    let (mut reports, hidden) = measure_lit(tracer, tetra, positions, &[sh], eps);
    (reports.remove(0), hidden)
}

/// [`measure`] under each lighting the EPs are baked for: `sh[k]` the probes' SH under
/// scenario `k`, against its reference and noise floor. The leaks are geometry's, traced once
/// and the same in every report.
pub fn measure_lit(
    tracer: &Tracer,
    tetra: &Tetrahedralization,
    positions: &[DVec3],
    sh: &[&[Sh9Rgb]],
    eps: &EvalPoints,
) -> (Vec<Report>, Vec<f64>) {
    let hidden = hidden_shares(tracer, tetra, positions, &eps.positions);
    let reports = reports_lit(tetra, sh, eps, &hidden);
    (reports, hidden)
}

/// [`measure_lit`]'s reports where each EP's hidden weight is already traced (`hidden`, as
/// [`hidden_shares`] gives it for these probes): probes whose SH changed but not their places
/// (a final bake) are measured again without a ray.
pub fn reports_lit(
    tetra: &Tetrahedralization,
    sh: &[&[Sh9Rgb]],
    eps: &EvalPoints,
    hidden: &[f64],
) -> Vec<Report> {
    let leaks = Leaks::of(hidden);
    sh.iter()
        .enumerate()
        .map(|(k, sh)| {
            let at = tetra.interpolate(sh, &eps.positions);
            let (reference, rebake) = eps.bakes(k);
            Report::new(metrics(&at, reference), metrics(rebake, reference)).with_leaks(leaks)
        })
        .collect()
}

/// For each EP of `at`, the part of its interpolation weight on probes whose segment to it
/// crosses geometry ([`hidden_share`], [`blocked`]).
pub fn hidden_shares(
    tracer: &Tracer,
    tetra: &Tetrahedralization,
    probes: &[DVec3],
    at: &[DVec3],
) -> Vec<f64> {
    use rayon::prelude::*;
    let weights = tetra.weights_batch(at);
    at.par_iter()
        .zip(&weights)
        .map(|(q, w)| {
            let read: [(u32, f64); 4] = std::array::from_fn(|k| (w.indices[k], w.weights[k]));
            hidden_share(&read, |i| blocked(tracer, *q, probes[i as usize]))
        })
        .collect()
}

/// Whether the segment between two points of free space (world metres) crosses geometry. Its
/// ends are left out by the BVH's self-hit offset (probes and EPs both lie in free space), and
/// points closer than two offsets see each other.
pub fn blocked(tracer: &Tracer, a: DVec3, b: DVec3) -> bool {
    let (scene, bvh) = (tracer.scene, tracer.bvh);
    let eps = bvh.epsilon();
    let o = scene.to_local(a);
    let to = scene.to_local(b) - o;
    let d = to.length();
    d > 2.0 * eps && bvh.occluded(o, to / d, d - eps)
}

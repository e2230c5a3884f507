//! The baking chain: scene → lattice → classes → SH at the free candidates → features.
//!
//! ```no_run
//! use lpnn_bake::chain::{bake_candidates, ChainSettings};
//! use lpnn_core::progress::Progress;
//! use lpnn_bake::{backend::CpuBackend, bvh::SceneBvh, scene::import, trace::radiance::Tracer, trace::sky::Sky};
//!
//! let scene = import::load("level.glb".as_ref())?;
//! let bvh = SceneBvh::build(&scene);
//! let tracer = Tracer::new(&scene, &bvh, &Sky::None); // the emitter table, built once
//! let set = bake_candidates(&tracer, &CpuBackend, &ChainSettings::default(), &Progress::quiet())?;
//! println!("{} free of {} candidates", set.counts.free, set.counts.total);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod classify;
pub mod reach;
pub mod surface;

use crate::backend::BakeBackend;
use crate::chain::classify::{ClassifySettings, at_lights, classify};
use crate::scene::Scene;
use crate::trace::radiance::{RadianceSettings, Tracer};
use crate::trace::sky::Sky;
use glam::{DVec3, Vec3};
use lpnn_core::candidates::{CandidateClass, CellBox, ClassCounts, Density, Lattice, LatticeError};
use lpnn_core::features::{FeatureParams, FeatureRays, FeatureVector};
use lpnn_core::field::{FieldError, ShField};
use lpnn_core::progress::Progress;
use lpnn_core::sh::Sh9Rgb;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Everything the chain takes besides the scene.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ChainSettings {
    pub density: Density,
    /// A user box in world coordinates (metres); the scene's bounds when `None`.
    pub bounds: Option<(DVec3, DVec3)>,
    pub radiance: RadianceSettings,
    pub classify: ClassifySettings,
    pub features: FeatureParams,
    /// Leave the features out (methods that do not score candidates need none): every
    /// candidate's features are then `None`.
    pub skip_features: bool,
    /// Bake a scene whose free candidates all receive no light (refused by default: every
    /// probe would be zero and every error would read 0%).
    pub allow_unlit: bool,
    /// Which free candidates count ([`lpnn_core::reach`]); those whose lattice cell does not
    /// meet the region are [`CandidateClass::Unreachable`], never baked
    /// ([`reach::Region::candidates`]).
    pub reach: lpnn_core::reach::Reach,
    /// Bake only these points of the lattice (one tile of a tiled bake, its halo included):
    /// each is classified, baked and given features from the same random streams as in the
    /// whole lattice's bake (streams are named by the index in the whole lattice), so its SH
    /// is the whole bake's, bit for bit; features read the SH field within the box only.
    /// `None`: the whole lattice.
    pub window: Option<CellBox>,
    /// Add candidates beside these surfaces where the free lattice candidates face them
    /// ([`surface`]), baked and given features as the lattice's are
    /// ([`CandidateSet::surface`]); `None`: the lattice alone. Not with a window (a tiled
    /// bake).
    pub surface: Option<lpnn_core::candidates::SurfaceFaces>,
}

impl Default for ChainSettings {
    /// 16 cells along the longest axis, 256 samples, 2 bounces, the prototype's features.
    fn default() -> Self {
        ChainSettings {
            density: Density::Resolution(16),
            bounds: None,
            radiance: RadianceSettings::default(),
            classify: ClassifySettings::default(),
            features: FeatureParams::default(),
            skip_features: false,
            allow_unlit: false,
            reach: lpnn_core::reach::Reach::Volume,
            window: None,
            surface: None,
        }
    }
}

impl ChainSettings {
    /// Refuses settings no scene can bake: a user box that is not finite or whose minimum is
    /// above its maximum on an axis (it is never swapped silently), a light clearance that
    /// is negative or not finite, and samples or bounces out of their range
    /// ([`check_samples`], [`check_bounces`]). [`bake_candidates`] checks
    /// it; callers can check first to fail before importing.
    pub fn check(&self) -> Result<(), ChainError> {
        if let Some((lo, hi)) = self.bounds {
            if !(lo.is_finite() && hi.is_finite()) {
                return Err(ChainError::Bounds(format!(
                    "({}, {}, {})..({}, {}, {}) m is not finite",
                    lo.x, lo.y, lo.z, hi.x, hi.y, hi.z
                )));
            }
            if let Some(k) = (0..3).find(|k| lo[*k] > hi[*k]) {
                return Err(ChainError::Bounds(format!(
                    "the minimum {} m is above the maximum {} m on the {} axis",
                    lo[k],
                    hi[k],
                    ["x", "y", "z"][k]
                )));
            }
        }
        self.reach
            .check()
            .map_err(|e| ChainError::Reach(e.into()))?;
        let c = self.classify.light_clearance;
        if !(c.is_finite() && c >= 0.0) {
            return Err(ChainError::LightClearance(c));
        }
        if self.surface.is_some() && self.window.is_some() {
            return Err(ChainError::SurfaceInTiles);
        }
        check_samples(self.radiance.samples, "probe")?;
        check_bounces(self.radiance.bounces)
    }
}

/// Refuses a direction count outside 1..=[`MAX_SAMPLES`](lpnn_core::sphere::MAX_SAMPLES);
/// `what` names whose directions they are.
pub fn check_samples(samples: u32, what: &'static str) -> Result<(), ChainError> {
    if !(1..=lpnn_core::sphere::MAX_SAMPLES).contains(&samples) {
        return Err(ChainError::Samples { samples, what });
    }
    Ok(())
}

/// Refuses more bounces than [`MAX_BOUNCES`](lpnn_core::sphere::MAX_BOUNCES).
pub fn check_bounces(bounces: u32) -> Result<(), ChainError> {
    if bounces > lpnn_core::sphere::MAX_BOUNCES {
        return Err(ChainError::Bounces(bounces));
    }
    Ok(())
}

impl ChainSettings {
    /// The same settings with every stage's seed set to `seed`.
    pub fn with_seed(mut self, seed: u64) -> Self {
        self.radiance.seed = seed;
        self.classify.seed = seed;
        self.features.seed = seed;
        self
    }
}

/// A failure of the chain.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ChainError {
    #[error("candidate lattice")]
    Lattice(#[from] LatticeError),
    #[error("SH field")]
    Field(#[from] FieldError),
    #[error("bounds: {0}")]
    Bounds(String),
    #[error("bounds ({}, {}, {})..({}, {}, {}) m do not overlap the scene", .0.x, .0.y, .0.z, .1.x, .1.y, .1.z)]
    BoundsOutsideScene(DVec3, DVec3),
    #[error("light clearance {0} spacings: must be finite and at least 0 (0 turns it off)")]
    LightClearance(f32),
    #[error("{samples} directions per {what}: a bake takes 1 to {max}", max = lpnn_core::sphere::MAX_SAMPLES)]
    Samples { samples: u32, what: &'static str },
    #[error("{0} bounces: a bake follows at most {max}", max = lpnn_core::sphere::MAX_BOUNCES)]
    Bounces(u32),
    #[error("{eps} evaluation points: at least 1 and at most {max}")]
    Eps { eps: usize, max: usize },
    #[error(
        "no lights, no emissive surfaces and a black sky: every probe would bake to zero and every error would read 0%"
    )]
    NoLight,
    #[error(
        "no light reached any of the {baked} candidates baked, so every probe would be zero and every error would read 0%; the scene has {sources}"
    )]
    Unlit { baked: usize, sources: String },
    #[error(
        "the lattice has {free} free candidates of {total} (spacing {spacing} m); a layout needs at least {min} probes to interpolate between: use a finer spacing or resolution, or bounds that hold more free space",
        min = lpnn_core::placement::MIN_PROBES
    )]
    TooFewCandidates {
        free: usize,
        total: usize,
        spacing: f32,
    },
    #[error(
        "candidate {index} at ({}, {}, {}) m baked to a radiance that is not finite: the scene's light is beyond f32's range there; scale its light units down",
        .position.x, .position.y, .position.z
    )]
    NotFinite { index: usize, position: DVec3 },
    #[error("reach")]
    Reach(#[from] reach::ReachError),
    #[error(
        "scenario {name:?}: no light reached any of the {baked} candidates baked, so each of its probes would be zero; under it the scene has {sources}"
    )]
    ScenarioUnlit {
        name: String,
        baked: usize,
        sources: String,
    },
    #[error(
        "surface candidates (--surface-candidates) are not baked in tiles yet: bake the level whole, or leave them out"
    )]
    SurfaceInTiles,
    #[error("the window {window} of the lattice is empty or reaches past its {dims} points")]
    Window { window: CellBox, dims: glam::UVec3 },
    #[error(
        "no free candidate of the {free} lies in the reach region ({reach}); check the region, or use a finer spacing"
    )]
    NothingReachable { free: usize, reach: String },
    #[error(transparent)]
    Backend(#[from] crate::backend::BakeError),
    #[error(transparent)]
    Cancelled(#[from] lpnn_core::progress::Cancelled),
}

/// Refuses, before anything is baked, a scene with no source of light at all: no punctual
/// light, no triangle of an emissive material, a black sky. (A scene with sources that reach
/// no candidate is refused after the bake, by [`bake_candidates`].)
pub fn check_lit(scene: &Scene, sky: &Sky, allow_unlit: bool) -> Result<(), ChainError> {
    if scene.lights.is_empty() && !scene.has_emission() && sky.is_black() && !allow_unlit {
        return Err(ChainError::NoLight);
    }
    Ok(())
}

/// What could light `scene` under `sky`, in words (for [`ChainError::Unlit`]). Positions are
/// world metres.
pub fn light_sources(scene: &Scene, sky: &Sky) -> String {
    use crate::scene::LightKind;
    let mut parts = Vec::new();
    let lights: Vec<String> = scene
        .lights
        .iter()
        .enumerate()
        .map(|(i, l)| {
            let p = scene.to_world(l.position);
            let i3 = l.intensity;
            let range = l.range.map_or(String::new(), |r| format!(", range {r} m"));
            match l.kind {
                LightKind::Directional => format!("sun {i} of ({}, {}, {}) lux", i3.x, i3.y, i3.z),
                LightKind::Point => format!(
                    "point light {i} at ({:.2}, {:.2}, {:.2}) of ({}, {}, {}) cd{range}",
                    p.x, p.y, p.z, i3.x, i3.y, i3.z
                ),
                LightKind::Spot { cos_outer, .. } => format!(
                    "spot light {i} at ({:.2}, {:.2}, {:.2}) of ({}, {}, {}) cd, outer cone {:.3e} rad{range}",
                    p.x,
                    p.y,
                    p.z,
                    i3.x,
                    i3.y,
                    i3.z,
                    cos_outer.clamp(-1.0, 1.0).acos()
                ),
            }
        })
        .collect();
    parts.push(match lights.len() {
        0 => "no punctual light".to_string(),
        n => format!(
            "{n} punctual light{} ({})",
            if n == 1 { "" } else { "s" },
            lights.join("; ")
        ),
    });
    let emissive: Vec<String> = scene
        .materials
        .iter()
        .enumerate()
        .filter(|(_, m)| m.emissive != Vec3::ZERO)
        .map(|(i, m)| match &m.name {
            Some(n) => format!("{i} ({n:?})"),
            None => i.to_string(),
        })
        .collect();
    parts.push(match emissive.len() {
        0 => "no emissive material".to_string(),
        _ => format!("emissive materials {}", emissive.join(", ")),
    });
    parts.push(match sky {
        Sky::None => "no sky".to_string(),
        Sky::Constant(c) => format!("a constant sky of ({}, {}, {})", c.x, c.y, c.z),
        Sky::Equirect { width, height, .. } => format!("an environment map of {width} x {height}"),
    });
    parts.join(", ")
}

/// Seconds spent in each stage.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Timings {
    pub classify_s: f64,
    pub radiance_s: f64,
    pub features_s: f64,
}

/// The candidates with their lighting.
#[derive(Clone, Debug)]
pub struct CandidateSet {
    /// The lattice of the candidates baked, in the scene's local (recentred) frame: the
    /// window's points ([`ChainSettings::window`]), or the whole lattice.
    pub lattice: Lattice,
    /// The whole lattice, and the box of it that `lattice` covers.
    pub whole: Lattice,
    pub window: CellBox,
    /// World position of the local frame's origin.
    pub origin: DVec3,
    pub classes: Vec<CandidateClass>,
    /// SH per candidate (zero where not free).
    pub sh: Vec<Sh9Rgb>,
    /// Features per candidate (`None` where not free).
    pub features: Vec<Option<FeatureVector>>,
    /// The lighting scenarios past the first ([`bake_scenarios`]), each with its SH and
    /// features for the same candidates; `sh` and `features` above are the first's. Empty for
    /// a bake of one lighting.
    pub more: Vec<Relit>,
    /// Candidates beside surfaces ([`ChainSettings::surface`], [`surface`]), all free, after
    /// the lattice's: where they stand and, per lighting (the first, then `more`'s), their SH
    /// and features (`None` where features are left out). Empty unless asked for.
    pub surface: Vec<surface::SurfacePoint>,
    pub surface_lit: Vec<Relit>,
    /// Per surface candidate, the one facing it across a thin wall or slab
    /// ([`surface::twins`]), or `None`.
    pub surface_twin: Vec<Option<u32>>,
    pub counts: ClassCounts,
    pub timings: Timings,
}

/// Another lighting of a [`CandidateSet`]'s candidates.
#[derive(Clone, Debug)]
pub struct Relit {
    pub sh: Vec<Sh9Rgb>,
    pub features: Vec<Option<FeatureVector>>,
}

impl CandidateSet {
    /// Indices of the free candidates (the ones that become probes), ascending.
    pub fn free(&self) -> Vec<usize> {
        (0..self.classes.len())
            .filter(|i| self.classes[*i] == CandidateClass::Free)
            .collect()
    }

    /// Index in the whole lattice of candidate `i` (its random streams' name).
    pub fn whole_index(&self, i: usize) -> usize {
        self.whole.index(self.window.outer(self.lattice.coords(i)))
    }

    /// World position of candidate `i` (the whole lattice's, bit for bit).
    pub fn world_position(&self, i: usize) -> DVec3 {
        self.origin + self.whole.position(self.whole_index(i)).as_dvec3()
    }

    /// World position of surface candidate `j` ([`CandidateSet::surface`]).
    pub fn surface_world_position(&self, j: usize) -> DVec3 {
        self.origin + self.surface[j].position.as_dvec3()
    }

    /// The random stream of surface candidate `j` (its radiance's; a final bake's is offset
    /// from it as a lattice candidate's is from its index).
    pub fn surface_stream(&self, j: usize) -> u64 {
        let q = &self.surface[j];
        q.stream(self.whole_index(q.parent as usize))
    }
}

/// Candidates whose feature rays go to the backend in one batch.
const FEATURE_BLOCK: usize = 4096;

/// The features of candidates `ids` (at `points[id]`, random stream `stream(id)`: the index
/// in the whole lattice, so that a tile's candidates get the whole bake's features) from
/// `field`, their normal-variance and occlusion rays traced by `backend` in batches; the same
/// vectors as [`lpnn_core::features::features`] on the CPU. Calls `tick` as candidates are
/// done.
#[allow(clippy::too_many_arguments)]
pub fn candidate_features(
    tracer: &Tracer,
    backend: &dyn BakeBackend,
    field: &ShField,
    points: &[Vec3],
    ids: &[usize],
    stream: &(dyn Fn(usize) -> usize + Sync),
    params: &FeatureParams,
    tick: crate::backend::Tick,
) -> Result<Vec<FeatureVector>, crate::backend::BakeError> {
    let mut all =
        lit_candidate_features(tracer, backend, &[field], points, ids, stream, params, tick)?;
    Ok(all.pop().unwrap_or_default())
}

/// [`candidate_features`] under several lightings, one SH field each: the rays are traced
/// once (they see geometry only) and each field finishes its own vectors.
#[allow(clippy::too_many_arguments)]
pub fn lit_candidate_features(
    tracer: &Tracer,
    backend: &dyn BakeBackend,
    fields: &[&ShField],
    points: &[Vec3],
    ids: &[usize],
    stream: &(dyn Fn(usize) -> usize + Sync),
    params: &FeatureParams,
    tick: crate::backend::Tick,
) -> Result<Vec<Vec<FeatureVector>>, crate::backend::BakeError> {
    let mut out: Vec<Vec<FeatureVector>> = fields
        .iter()
        .map(|_| Vec::with_capacity(ids.len()))
        .collect();
    for chunk in ids.chunks(FEATURE_BLOCK) {
        let rays: Vec<FeatureRays> = chunk
            .par_iter()
            .map(|i| FeatureRays::new(stream(*i), points[*i], params))
            .collect();
        let hits = backend.feature_hits(tracer, &rays)?;
        for (field, out) in fields.iter().zip(&mut out) {
            out.par_extend(
                rays.par_iter()
                    .zip(&hits)
                    .map(|(r, h)| r.finish(field, params, h)),
            );
        }
        tick(chunk.len() as u64);
    }
    Ok(out)
}

/// Points per call of [`BakeBackend::bake`] in [`bake_batched`]: a cancelled bake stops after
/// the batch under way (about a second of CPU time at 256 samples), and a GPU still gets
/// millions of paths per call.
pub const CANCEL_BATCH: usize = 8192;

/// [`BakeBackend::bake`] in batches of [`CANCEL_BATCH`] points, looking at the cancellation
/// token between them and ticking `stage`. A point's SH does not depend on its batch, so the
/// result is the one call's, bit for bit.
pub fn bake_batched(
    backend: &dyn BakeBackend,
    tracer: &Tracer,
    points: &[Vec3],
    stream_ids: &[u64],
    settings: &RadianceSettings,
    progress: &Progress,
    stage: &lpnn_core::progress::Stage,
) -> Result<Vec<Sh9Rgb>, ChainError> {
    let mut out = Vec::with_capacity(points.len());
    for (p, ids) in points
        .chunks(CANCEL_BATCH)
        .zip(stream_ids.chunks(CANCEL_BATCH))
    {
        progress.check()?;
        out.extend(backend.bake(tracer, p, ids, settings, &|n| stage.tick(n))?);
    }
    Ok(out)
}

/// The candidate lattice of `scene` under `settings` (its bounds, or the user's box within
/// them), in the scene's local frame; a window bakes part of it.
pub fn whole_lattice(scene: &Scene, settings: &ChainSettings) -> Result<Lattice, ChainError> {
    let (lo, hi) = match settings.bounds {
        Some((a, b)) => {
            let (lo, hi) = (scene.to_local(a), scene.to_local(b));
            let (lo, hi) = (lo.max(scene.bounds_min), hi.min(scene.bounds_max));
            if hi.cmplt(lo).any() {
                return Err(ChainError::BoundsOutsideScene(a, b));
            }
            (lo, hi)
        }
        None => (scene.bounds_min, scene.bounds_max),
    };
    Ok(Lattice::new(lo, hi, settings.density)?)
}

/// Runs the chain on `scene`.
pub fn bake_candidates(
    tracer: &Tracer,
    backend: &dyn BakeBackend,
    settings: &ChainSettings,
    progress: &Progress,
) -> Result<CandidateSet, ChainError> {
    bake_scenarios(&[tracer], &[], backend, settings, progress)
}

/// Runs the chain once for several lightings of one geometry (lighting scenarios,
/// [`crate::trace::scenario`]): `tracers` share the scene's geometry and BVH and differ in
/// lights, emission and sky; `names` name them in errors (empty for one lighting). The
/// lattice, the classes, the feature rays are made once; radiance, SH fields and features once
/// per lighting. A candidate is at a light if it is at any scenario's light, and a suspected
/// pocket is free if any scenario lights it, so that every scenario has the same free
/// candidates. The first tracer's SH and features are the set's `sh` and `features`, the
/// others' its `more`.
pub fn bake_scenarios(
    tracers: &[&Tracer],
    names: &[String],
    backend: &dyn BakeBackend,
    settings: &ChainSettings,
    progress: &Progress,
) -> Result<CandidateSet, ChainError> {
    settings.check()?;
    let tracer = tracers[0];
    let scene = tracer.scene;
    let lights: Vec<crate::scene::Light> = tracers
        .iter()
        .flat_map(|t| t.scene.lights.iter().copied())
        .collect();
    let whole = whole_lattice(scene, settings)?;
    let window = settings.window.unwrap_or(CellBox::whole(whole.dims));
    if window.is_empty() || !window.within(whole.dims) {
        return Err(ChainError::Window {
            window,
            dims: whole.dims,
        });
    }
    let lattice = whole.window(&window);
    // Positions and random streams are the whole lattice's.
    let whole_index = |i: usize| whole.index(window.outer(lattice.coords(i)));
    let points: Vec<Vec3> = (0..lattice.len())
        .map(|i| whole.position(whole_index(i)))
        .collect();
    // The region is checked (a band, a walkable surface, the region mesh) before any ray.
    let region = reach::Region::new(scene, tracer.bvh, settings.reach)?;

    let t = Instant::now();
    progress.check()?;
    let bar = progress.start("classify", Some(points.len() as u64));
    // Pockets within three cells are suspected enclosed (the logo cube of cornell_box.glb needs
    // 2.6), unless the caller set its own radius; a dark room wider than that keeps its probes.
    let mut cs = settings.classify;
    if cs.enclosed_radius == 0.0 {
        cs.enclosed_radius = 3.0 * lattice.spacing;
    }
    let stream = |k: usize| whole_index(k) as u64;
    let mut classes = classify(tracer, backend, &points, &stream, &cs, &|n| bar.tick(n))?;
    // At a light is decided on what is not already inside geometry, before baking: those are
    // never baked.
    let near = at_lights(&lattice, &lights, cs.light_clearance * lattice.spacing);
    for (c, near) in classes.iter_mut().zip(near) {
        if near && *c != CandidateClass::InsideGeometry {
            *c = CandidateClass::AtLight;
        }
    }
    // Outside the reach is decided on what would be baked: those are never baked.
    if !settings.reach.is_volume() {
        let open: Vec<usize> = (0..points.len())
            .filter(|i| matches!(classes[*i], CandidateClass::Free | CandidateClass::Enclosed))
            .collect();
        let at: Vec<Vec3> = open.iter().map(|i| points[*i]).collect();
        let inside = region.candidates(&at, lattice.spacing);
        for (i, inside) in open.iter().zip(&inside) {
            if !inside {
                classes[*i] = CandidateClass::Unreachable;
            }
        }
        if !inside.iter().any(|b| *b) {
            return Err(ChainError::NothingReachable {
                free: open.len(),
                reach: settings.reach.to_string(),
            });
        }
    }
    drop(bar);
    let classify_s = t.elapsed().as_secs_f64();

    // Suspected pockets are baked with the free candidates and decided after.
    let baked_ids: Vec<usize> = (0..points.len())
        .filter(|i| matches!(classes[*i], CandidateClass::Free | CandidateClass::Enclosed))
        .collect();
    let free_points: Vec<Vec3> = baked_ids.iter().map(|i| points[*i]).collect();
    let t = Instant::now();
    progress.check()?;
    let bar = progress.start("radiance", Some((baked_ids.len() * tracers.len()) as u64));
    // Each probe's random stream is named by its index in the whole lattice (the same in
    // every scenario: their noise is alike, and two equal scenarios bake equal bits).
    let ids: Vec<u64> = baked_ids.iter().map(|i| whole_index(*i) as u64).collect();
    let mut lit_sh: Vec<Vec<Sh9Rgb>> = Vec::with_capacity(tracers.len());
    for (k, tr) in tracers.iter().enumerate() {
        let baked = bake_batched(
            backend,
            tr,
            &free_points,
            &ids,
            &settings.radiance,
            progress,
            &bar,
        )?;
        let mut sh = vec![Sh9Rgb::ZERO; points.len()];
        for (i, s) in baked_ids.iter().zip(baked) {
            sh[*i] = s;
        }
        if let Some(&index) = baked_ids.iter().find(|i| !sh[**i].is_finite()) {
            return Err(ChainError::NotFinite {
                index: whole_index(index),
                position: scene.to_world(points[index]),
            });
        }
        // A scenario that reaches none of the candidates would place for nothing.
        if tracers.len() > 1
            && !settings.allow_unlit
            && !baked_ids
                .iter()
                .any(|i| sh[*i].coeffs.iter().flatten().any(|c| *c != 0.0))
        {
            return Err(ChainError::ScenarioUnlit {
                name: names.get(k).cloned().unwrap_or_else(|| k.to_string()),
                baked: baked_ids.len(),
                sources: light_sources(tr.scene, tr.sky),
            });
        }
        lit_sh.push(sh);
    }
    // A suspected pocket that no light reaches is enclosed; a lit one is free. In a scene where
    // nothing is lit at all, every candidate stays free (and the scene is refused unless
    // allowed).
    let lit = |i: usize| {
        lit_sh
            .iter()
            .any(|sh| sh[i].coeffs.iter().flatten().any(|c| *c != 0.0))
    };
    let any_lit = baked_ids.iter().any(|i| lit(*i));
    // Too few to place from says more than "unlit" (a lattice of one cell inside a wall).
    if baked_ids.len() < lpnn_core::placement::MIN_PROBES {
        return Err(ChainError::TooFewCandidates {
            free: baked_ids.len(),
            total: points.len(),
            spacing: lattice.spacing,
        });
    }
    if !any_lit && !settings.allow_unlit {
        return Err(ChainError::Unlit {
            baked: baked_ids.len(),
            sources: light_sources(scene, tracer.sky),
        });
    }
    for &i in &baked_ids {
        if classes[i] == CandidateClass::Enclosed && (lit(i) || !any_lit) {
            classes[i] = CandidateClass::Free;
        }
    }
    let free: Vec<usize> = baked_ids
        .into_iter()
        .filter(|i| classes[*i] == CandidateClass::Free)
        .collect();
    if free.len() < lpnn_core::placement::MIN_PROBES {
        return Err(ChainError::TooFewCandidates {
            free: free.len(),
            total: points.len(),
            spacing: lattice.spacing,
        });
    }
    drop(bar);
    // Candidates beside surfaces, baked from their own streams under every lighting.
    let surface = match settings.surface {
        Some(faces) => surface_candidates(
            tracer, &region, &lights, &points, &free, &lattice, &cs, faces,
        ),
        None => Vec::new(),
    };
    let surface_twin = surface::twins(tracer.bvh, &surface, lattice.spacing);
    let surface_at: Vec<Vec3> = surface.iter().map(|q| q.position).collect();
    let surface_ids: Vec<u64> = surface
        .iter()
        .map(|q| q.stream(whole_index(q.parent as usize)))
        .collect();
    let mut surface_sh = vec![Vec::new(); tracers.len()];
    // No stage shown where there are none.
    if !surface.is_empty() {
        let n = (surface.len() * tracers.len()) as u64;
        let bar = progress.start("surface radiance", Some(n));
        for (tr, out) in tracers.iter().zip(&mut surface_sh) {
            let sh = bake_batched(
                backend,
                tr,
                &surface_at,
                &surface_ids,
                &settings.radiance,
                progress,
                &bar,
            )?;
            if let Some(j) = sh.iter().position(|s| !s.is_finite()) {
                return Err(ChainError::NotFinite {
                    index: whole_index(surface[j].parent as usize),
                    position: scene.to_world(surface_at[j]),
                });
            }
            *out = sh;
        }
    }
    let radiance_s = t.elapsed().as_secs_f64();

    let t = Instant::now();
    let fields: Vec<ShField> = lit_sh
        .iter()
        .map(|sh| {
            Ok(ShField::new(lattice, &classes, sh.clone())?
                .in_window(whole.origin, glam::UVec3::from_array(window.lo)))
        })
        .collect::<Result<_, FieldError>>()?;
    progress.check()?;
    let bar = progress.start(
        "features",
        Some(if settings.skip_features {
            0
        } else {
            (free.len() + surface_at.len()) as u64
        }),
    );
    let todo: &[usize] = if settings.skip_features { &[] } else { &free };
    let field_refs: Vec<&ShField> = fields.iter().collect();
    let feats = lit_candidate_features(
        tracer,
        backend,
        &field_refs,
        &points,
        todo,
        &whole_index,
        &settings.features,
        &|n| bar.tick(n),
    )?;
    // The surface candidates' features, from the same fields.
    let surface_todo: Vec<usize> = match settings.skip_features {
        true => Vec::new(),
        false => (0..surface.len()).collect(),
    };
    let surface_feats = lit_candidate_features(
        tracer,
        backend,
        &field_refs,
        &surface_at,
        &surface_todo,
        &|j| surface_ids[j] as usize,
        &settings.features,
        &|n| bar.tick(n),
    )?;
    drop(bar);
    let surface_lit: Vec<Relit> = surface_sh
        .into_iter()
        .zip(surface_feats)
        .map(|(sh, f)| Relit {
            features: match settings.skip_features {
                true => vec![None; sh.len()],
                false => f.into_iter().map(Some).collect(),
            },
            sh,
        })
        .collect();
    let mut lit: Vec<Relit> = lit_sh
        .into_iter()
        .zip(feats)
        .map(|(sh, f)| {
            let mut features = vec![None; points.len()];
            for (i, f) in todo.iter().zip(f) {
                features[*i] = Some(f);
            }
            Relit { sh, features }
        })
        .collect();
    let first = lit.remove(0);
    Ok(CandidateSet {
        lattice,
        whole,
        window,
        origin: scene.origin,
        counts: ClassCounts::from_classes(&classes),
        classes,
        sh: first.sh,
        features: first.features,
        more: lit,
        surface,
        surface_lit,
        surface_twin,
        timings: Timings {
            classify_s,
            radiance_s,
            features_s: t.elapsed().as_secs_f64(),
        },
    })
}

/// The surface candidates ([`surface`]) before `faces` of the free lattice candidates `free`
/// (indices into `points`, the lattice's local positions): those in the region, and none
/// closer to a point or spot light than the lattice's own clearance (`cs`).
#[allow(clippy::too_many_arguments)]
fn surface_candidates(
    tracer: &Tracer,
    region: &reach::Region,
    lights: &[crate::scene::Light],
    points: &[Vec3],
    free: &[usize],
    lattice: &Lattice,
    cs: &ClassifySettings,
    faces: lpnn_core::candidates::SurfaceFaces,
) -> Vec<surface::SurfacePoint> {
    let at: Vec<Vec3> = free.iter().map(|i| points[*i]).collect();
    let found = surface::surface_points(tracer.bvh, &at, free, lattice.spacing, faces);
    let positions: Vec<Vec3> = found.iter().map(|q| q.position).collect();
    let inside = region.candidates(&positions, lattice.spacing);
    let radius = cs.light_clearance * lattice.spacing;
    let placed: Vec<Vec3> = lights
        .iter()
        .filter(|l| !matches!(l.kind, crate::scene::LightKind::Directional))
        .map(|l| l.position)
        .collect();
    let clear: Vec<bool> = positions
        .par_iter()
        .map(|q| placed.iter().all(|l| l.distance(*q) >= radius))
        .collect();
    found
        .into_iter()
        .zip(inside.into_iter().zip(clear))
        .filter_map(|(q, (inside, clear))| (inside && clear).then_some(q))
        .collect()
}

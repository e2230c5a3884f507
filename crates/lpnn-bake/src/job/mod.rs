//! The main job, as a library call: scene → candidates → placement → layout (→ error).
//!
//! ```no_run
//! use lpnn_bake::job::{BakeJob, JobTarget, bake_layout};
//! use lpnn_bake::{backend::CpuBackend, bvh::SceneBvh, scene::import};
//! use lpnn_core::progress::Progress;
//! use lpnn_bake::{trace::radiance::Tracer, trace::sky::Sky};
//! use lpnn_core::placement::greedy::Greedy;
//!
//! let scene = import::load("level.glb".as_ref())?;
//! let bvh = SceneBvh::build(&scene);
//! let tracer = Tracer::new(&scene, &bvh, &Sky::None);
//! let job = BakeJob { target: JobTarget::Rt(0.5), ..BakeJob::default() };
//! let out = bake_layout(&tracer, &CpuBackend, &job, &Greedy, &Progress::quiet())?;
//! std::fs::write("layout.json", out.layout.to_json())?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod builder;
pub mod compare;
pub mod error;
pub mod eval_points;
pub mod evaluate;
pub mod features;
pub mod final_bake;
pub mod level;
pub mod options;
pub mod plots;
pub mod preview;
pub mod table;

use crate::backend::BakeBackend;
use crate::chain::{ChainError, ChainSettings, bake_candidates};
use crate::job::eval_points::EvalSettings;
use crate::trace::radiance::Tracer;
use glam::DVec3;
use lpnn_core::eval::{CostMode, EpCost, Report, metrics};
use lpnn_core::features::FeatureVector;
use lpnn_core::layout::{Layout, Provenance, StageTimes};
use lpnn_core::placement::{
    Lighting, MIN_PROBES, NO_TWIN, Needs, Placement, PlacementError, PlacementInput,
    PlacementMethod, ScenarioCost, Target,
};
use lpnn_core::progress::Progress;
use lpnn_core::select::{SelectError, check_budget, keep_count};
use lpnn_core::tetra::{TetraError, Tetrahedralization};
use std::time::Instant;

/// Seed offset of the EPs that drive the greedy method (apart from those that measure it).
const TRAINING_EPS: u64 = 0x7EA1_4E55;

/// How many probes the job keeps.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum JobTarget {
    /// The paper's R_t: keep `round((1 − R_t) · N)` of the N free candidates.
    Rt(f64),
    /// Exactly this many.
    Budget(usize),
    /// As few as keep the job's cost (the display error by default) at or below this
    /// percentage (methods that support it).
    MaxError(f64),
}

/// Everything `lpnn bake` takes besides the scene.
#[derive(Clone, Debug, PartialEq)]
pub struct BakeJob {
    pub chain: ChainSettings,
    pub target: JobTarget,
    /// EPs and their reference; `evaluate: false` skips the error (not possible for greedy,
    /// which is driven by it).
    pub eval: EvalSettings,
    pub evaluate: bool,
    /// The EP cost error-driven methods minimise and `MaxError` bounds. The display error by
    /// default, the headline of the report (see `lpnn_core::eval`): greedy on VVP21's per-EP
    /// ratios ignores bright regions (on PCCMExample.glb its relative RMSE was 0.92 against
    /// uniform's 0.25), and VVP21's chrominance weights are rounding noise in grey scenes.
    pub cost: CostMode,
    pub seed: u64,
    /// The price greedy and lpnn's polish put on light read through walls
    /// ([`lpnn_core::placement::Leak`]); 0 (the default) leaves their cost as it is.
    pub leak_weight: f64,
    /// How greedy and the polish fold several scenarios' costs (lighting scenarios only).
    pub scenario_cost: ScenarioCost,
    /// Bake the kept probes again with this many directions each, after placement
    /// ([`final_bake`]); `None` (the default): the layout's SH are the candidates' own.
    pub final_samples: Option<u32>,
    /// Keep or drop surface candidates that face each other across a thin wall together in
    /// greedy and the polish ([`Prepared::twins`]); on by default.
    pub twins: bool,
    /// Also lattice neighbours with a wall between them ([`Prepared::lattice_twins`]); off by
    /// default (measured on generated levels only: docs/reach.md).
    pub lattice_twins: bool,
}

impl Default for BakeJob {
    fn default() -> Self {
        BakeJob {
            chain: ChainSettings::default(),
            target: JobTarget::Rt(0.5),
            // References at 4x the chain's 256 directions, as lpnn bake.
            eval: EvalSettings::for_probes(ChainSettings::default().radiance.samples),
            evaluate: true,
            cost: CostMode::Display,
            seed: 0,
            leak_weight: 0.0,
            scenario_cost: ScenarioCost::default(),
            final_samples: None,
            twins: true,
            lattice_twins: false,
        }
    }
}

impl BakeJob {
    /// The same job with probes of `samples` directions and references of 4x as many
    /// ([`EvalSettings::for_probes`]), as `lpnn bake --samples` sets them together.
    pub fn with_probe_samples(mut self, samples: u32) -> BakeJob {
        self.chain.radiance.samples = samples;
        self.eval.ref_samples = EvalSettings::for_probes(samples).ref_samples;
        self
    }
}

/// A job that cannot run.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum JobError {
    #[error(transparent)]
    Chain(#[from] ChainError),
    #[error(transparent)]
    Select(#[from] SelectError),
    #[error("placement")]
    Placement(#[from] PlacementError),
    #[error("tetrahedralization")]
    Tetra(#[from] TetraError),
    #[error("a maximum error of {0}% cannot be met: give a positive percentage")]
    MaxErrorNotPositive(f64),
    #[error("a maximum error works with greedy and lpnn only, not with {0}")]
    MaxErrorUnsupported(String),
    #[error(
        "{0} keeps every candidate: an R_t above 0, a budget or a maximum error does not apply to it"
    )]
    KeepsAll(String),
    #[error("{method} keeps at least {min} probes; a budget of {budget} is below that")]
    BelowMinimum {
        method: String,
        min: usize,
        budget: usize,
    },
    #[error(
        "no evaluation point lies in free space inside the bounds (the candidate lattice, or the evaluated layout's scene)"
    )]
    NoEvalPoints,
    #[error(
        "the target keeps {count} of the {free} free candidates; a layout needs at least {min} probes to interpolate between (a lower R_t, a larger budget, or a finer lattice)",
        min = lpnn_core::placement::MIN_PROBES
    )]
    TooFewProbes { count: usize, free: usize },
    #[error(
        "every evaluation point's reference is zero: no light reaches the free space where the error is measured, so every error would read 0%; the scene has {sources}"
    )]
    UnlitEvalPoints { sources: String },
    #[error(
        "the error came out not finite ({what}): the light is beyond what f32 sums hold; scale the scene's light units down"
    )]
    NotFinite { what: &'static str },
    #[error(
        "a final bake was given {tracers} lightings for a bake of {lightings}: one tracer per lighting scenario, in order"
    )]
    FinalBakeLightings { tracers: usize, lightings: usize },
}

/// The job's result.
pub struct BakeOutput {
    pub layout: Layout,
    pub report: Option<Report>,
    /// Each measuring EP's hidden weight (the leaks' per-point figures; empty without EPs).
    pub hidden: Vec<f64>,
    /// The method's own result (kept indices into the free candidates, scores, order).
    pub placement: Placement,
    /// Each probe's index in the whole candidate lattice, in the layout's order (a tile's
    /// probes are told from its halo's by it); for a probe beside a surface, its own random
    /// stream ([`Prepared::stream_index`]).
    pub lattice_index: Vec<usize>,
    /// Under several lighting scenarios, each scenario's report in order (`report` is then the
    /// worst's); empty for one lighting or without EPs.
    pub scenario_reports: Vec<Report>,
}

impl BakeOutput {
    /// Whether a [`JobTarget::MaxError`] of `target` percent (of `cost`) was met at the
    /// measuring EPs, and at the EPs that drove the placement; `None` without a report.
    pub fn max_error(&self, target: f64, cost: CostMode) -> Option<MaxErrorOutcome> {
        let r = self.report.as_ref()?;
        let details = self.placement.details.as_ref();
        // The lpnn search records its verdict apart from its polish; greedy at the top level.
        let search = details.and_then(|d| d.get("max_error_search").filter(|v| !v.is_null()));
        let driving = search
            .or(details)
            .and_then(|d| d.get("driving_error_percent"))
            .and_then(|v| v.as_f64());
        Some(MaxErrorOutcome {
            target,
            cost,
            measured: r.layout.percent(cost),
            driving,
        })
    }
}

/// How a maximum error came out: at the EPs that measure the layout, and at those that drove
/// the placement (a method fits the points it is driven by).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MaxErrorOutcome {
    /// The bound, percent.
    pub target: f64,
    pub cost: CostMode,
    /// The layout's error at the measuring EPs, percent.
    pub measured: f64,
    /// Its error at the driving EPs, as the method recorded it.
    pub driving: Option<f64>,
}

impl MaxErrorOutcome {
    /// Whether the layout's measured error is within the bound.
    pub fn met(&self) -> bool {
        self.measured <= self.target
    }
}

/// `met (display 4.20% at the evaluation points)`, or why not.
impl std::fmt::Display for MaxErrorOutcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (name, m) = (self.cost.name(), self.measured);
        if self.met() {
            return write!(f, "met ({name} {m:.2}% at the evaluation points)");
        }
        write!(f, "not met at the evaluation points ({name} {m:.2}%)")?;
        match self.driving {
            Some(d) if d <= self.target => write!(
                f,
                "; it was met at the points that drive the placement ({d:.2}%): the method fits the points it is driven by, so more evaluation points narrow the gap"
            ),
            Some(d) => write!(
                f,
                "; not at the driving points either ({d:.2}%): even the densest layout this method reaches stays above it"
            ),
            None => Ok(()),
        }
    }
}

/// Whether `e` says that nothing in the scene is lit (no light at all, no light reaching the
/// candidates, or zero references), for a caller to add what to do about it.
pub fn is_unlit(e: &(dyn std::error::Error + 'static)) -> bool {
    let chain = |c: &ChainError| matches!(c, ChainError::NoLight | ChainError::Unlit { .. });
    e.downcast_ref::<ChainError>().is_some_and(chain)
        || match e.downcast_ref::<JobError>() {
            Some(JobError::UnlitEvalPoints { .. }) => true,
            Some(JobError::Chain(c)) => chain(c),
            _ => false,
        }
}

/// Everything methods are placed from: the baked candidates and the EPs, made once.
#[derive(Clone)]
pub struct Prepared<'a> {
    pub set: crate::chain::CandidateSet,
    /// The free lattice candidates' indices in `set`, ascending.
    pub free: Vec<usize>,
    /// Free candidates: world positions, SH, lattice coordinates. The first `free.len()` are
    /// the lattice's, in `free`'s order; the rest are `set`'s surface candidates
    /// ([`crate::chain::surface`]), in its order, each with its parent's coordinates.
    pub positions: Vec<DVec3>,
    pub sh: Vec<lpnn_core::sh::Sh9Rgb>,
    pub coords: Vec<glam::UVec3>,
    /// Free candidates' features (empty unless a method needs them).
    pub features: Vec<FeatureVector>,
    /// EPs that measure every method.
    pub eval: Option<crate::job::eval_points::EvalPoints>,
    /// EPs that drive error-driven methods (independent of `eval`).
    pub train: Option<crate::job::eval_points::EvalPoints>,
    /// Scene triangles in world metres (for the geometric method).
    pub triangles: Vec<[DVec3; 3]>,
    pub scene: String,
    pub chain: ChainSettings,
    pub eval_points_s: f64,
    /// Of `eval_points_s`, the seconds spent placing the EPs (shared by every scenario).
    pub eps_place_s: f64,
    /// How placement reports its progress (as the bake did).
    pub progress: Progress<'a>,
    /// Stages left out, with their reasons (the layout's `provenance.skipped`).
    pub skipped: Vec<String>,
    /// The backend that baked it ([`BakeBackend::name`]).
    pub backend: String,
    /// The price greedy and the polish put on leaks ([`lpnn_core::placement::Leak`]); 0: none.
    pub leak_weight: f64,
    /// The lighting scenarios past the first: the free candidates' SH and features under each
    /// (`sh` and `features` above are the first's). Empty for one lighting.
    pub more: Vec<PreparedLighting>,
    /// Every scenario's name and settings, in order (empty for one lighting).
    pub scenarios: Vec<(String, serde_json::Value)>,
    /// How greedy and the polish fold the scenarios' costs.
    pub scenario_cost: ScenarioCost,
    /// Whether greedy and the polish keep or drop the surface candidates that face each other
    /// across a thin wall together ([`crate::chain::CandidateSet::surface_twin`],
    /// [`lpnn_core::placement::PlacementInput::twins`]).
    pub twins: bool,
    /// Where [`BakeJob::lattice_twins`] asked for them (the layout then records how many
    /// pairs): per free lattice candidate, the lattice neighbour across a wall from it (its
    /// twin, by its place among the free candidates), or `NO_TWIN`; empty when none has one.
    pub lattice_twins: Option<Vec<u32>>,
}

/// The free lattice candidates' twins ([`Prepared::lattice_twins`]): neighbours one spacing
/// apart along a lattice axis with geometry between them, matched one to one (in candidate
/// order, then axis order).
fn lattice_twins(tracer: &Tracer, set: &crate::chain::CandidateSet, free: &[usize]) -> Vec<u32> {
    use rayon::prelude::*;
    let dims = set.lattice.dims;
    let found: Vec<[Option<u32>; 3]> = free
        .par_iter()
        .map(|i| {
            let c = set.lattice.coords(*i);
            std::array::from_fn(|axis| {
                let mut n = c;
                n[axis] += 1;
                if n[axis] >= dims[axis] {
                    return None;
                }
                let j = free.binary_search(&set.lattice.index(n)).ok()?;
                crate::job::eval_points::blocked(
                    tracer,
                    set.world_position(*i),
                    set.world_position(free[j]),
                )
                .then_some(j as u32)
            })
        })
        .collect();
    let mut twins = vec![NO_TWIN; free.len()];
    for (k, f) in found.iter().enumerate() {
        for j in f.iter().flatten() {
            if twins[k] == NO_TWIN && twins[*j as usize] == NO_TWIN {
                twins[k] = *j;
                twins[*j as usize] = k as u32;
            }
        }
    }
    match twins.iter().all(|t| *t == NO_TWIN) {
        true => Vec::new(),
        false => twins,
    }
}

impl<'a> Prepared<'a> {
    /// The free candidates' SH under scenario `k` (0 the first).
    pub fn lighting_sh(&self, k: usize) -> &[lpnn_core::sh::Sh9Rgb] {
        match k {
            0 => &self.sh,
            _ => &self.more[k - 1].sh,
        }
    }

    /// [`PlacementInput::twins`] for the first `offered` free candidates: the surface
    /// candidates' twins ([`crate::chain::CandidateSet::surface_twin`]) by their places among
    /// them; empty where twins are not kept together ([`Prepared::twins`]), none is offered or
    /// none has a twin.
    pub fn twin_indices(&self, offered: usize) -> Vec<u32> {
        let first = self.free.len();
        let twins = &self.set.surface_twin;
        let lattice = self.lattice_twins.as_deref().unwrap_or_default();
        if !self.twins
            || (lattice.is_empty() && (offered <= first || twins.iter().all(Option::is_none)))
        {
            return Vec::new();
        }
        (0..offered)
            .map(|i| match i.checked_sub(first) {
                None => lattice.get(i).copied().unwrap_or(NO_TWIN),
                Some(j) => match twins[j] {
                    Some(t) if first + (t as usize) < offered => (first + t as usize) as u32,
                    _ => NO_TWIN,
                },
            })
            .collect()
    }

    /// The same candidates and EPs under scenario `k` alone (0 the first), as if baked for it
    /// only: what a layout placed for one scenario is placed from.
    pub fn alone(&self, k: usize) -> Prepared<'a> {
        let features = match k {
            0 => self.features.clone(),
            _ => self.more[k - 1].features.clone(),
        };
        Prepared {
            set: self.set.clone(),
            free: self.free.clone(),
            positions: self.positions.clone(),
            sh: self.lighting_sh(k).to_vec(),
            coords: self.coords.clone(),
            features,
            eval: self.eval.as_ref().map(|e| e.scenario(k)),
            train: self.train.as_ref().map(|e| e.scenario(k)),
            triangles: self.triangles.clone(),
            scene: self.scene.clone(),
            chain: self.chain,
            eval_points_s: self.eval_points_s,
            eps_place_s: self.eps_place_s,
            progress: self.progress,
            skipped: self.skipped.clone(),
            backend: self.backend.clone(),
            leak_weight: self.leak_weight,
            more: Vec::new(),
            scenarios: Vec::new(),
            scenario_cost: self.scenario_cost,
            twins: self.twins,
            lattice_twins: self.lattice_twins.clone(),
        }
    }

    /// The random stream that names free candidate `i` (an index into `positions`): a lattice
    /// candidate's index in the whole lattice, or a surface candidate's own stream
    /// ([`crate::chain::surface::SURFACE_STREAMS`]).
    pub fn stream_index(&self, i: usize) -> usize {
        match self.free.get(i) {
            Some(c) => self.set.whole_index(*c),
            None => self.set.surface_stream(i - self.free.len()) as usize,
        }
    }

    /// Each scenario's SH at the free candidates `kept` (indices into them), in order.
    fn kept_sh(&self, kept: &[u32]) -> Vec<Vec<lpnn_core::sh::Sh9Rgb>> {
        (0..=self.more.len())
            .map(|k| {
                let sh = self.lighting_sh(k);
                kept.iter().map(|i| sh[*i as usize]).collect()
            })
            .collect()
    }

    /// The reports, one per scenario in order, of the free candidates `kept` (indices into
    /// them) as probes at the measuring EPs, each scenario's SH at them; empty without EPs.
    pub fn measure_in_scenarios(
        &self,
        tracer: &Tracer,
        kept: &[u32],
        seed: u64,
    ) -> Result<Vec<Report>, JobError> {
        let Some(e) = &self.eval else {
            return Ok(Vec::new());
        };
        let pos: Vec<DVec3> = kept.iter().map(|i| self.positions[*i as usize]).collect();
        let tetra = Tetrahedralization::new(&pos, seed)?;
        let sh = self.kept_sh(kept);
        let refs: Vec<&[lpnn_core::sh::Sh9Rgb]> = sh.iter().map(Vec::as_slice).collect();
        let (reports, _) = crate::job::eval_points::measure_lit(tracer, &tetra, &pos, &refs, e);
        reports.iter().try_for_each(check_report)?;
        Ok(reports)
    }
}

/// The report of the worst of `reports` by `cost` (the first of equals).
pub fn worst_report(reports: &[Report], cost: CostMode) -> Option<Report> {
    reports.iter().copied().reduce(
        |a, b| match b.layout.percent(cost) > a.layout.percent(cost) {
            true => b,
            false => a,
        },
    )
}

/// The free candidates under another lighting scenario.
#[derive(Clone)]
pub struct PreparedLighting {
    pub sh: Vec<lpnn_core::sh::Sh9Rgb>,
    pub features: Vec<FeatureVector>,
}

/// What `methods` need at `target` together.
pub fn needs_of(methods: &[&dyn PlacementMethod], target: JobTarget) -> Needs {
    let mut n = Needs::default();
    for m in methods {
        let x = m.needs();
        n.eval_points |= x.eval_points;
        n.triangles |= x.triangles;
        n.features |= x.features;
    }
    // A maximum error is searched for at the driving EPs.
    n.eval_points |= matches!(target, JobTarget::MaxError(_));
    n
}

/// Bakes the candidates and, as `needs` says, the EPs, features and triangles.
pub fn prepare<'a>(
    tracer: &Tracer,
    backend: &dyn BakeBackend,
    job: &BakeJob,
    needs: Needs,
    progress: &Progress<'a>,
) -> Result<Prepared<'a>, JobError> {
    prepare_lit(&[tracer], &[], backend, job, needs, progress)
}

/// [`prepare`] under several lighting scenarios of one geometry: `tracers` one per scenario
/// (sharing the scene's geometry and BVH), `scenarios` their names and settings (empty for
/// one lighting). The candidates, their classes, the feature rays and the EPs' positions are
/// made once; radiance, features and references once per scenario.
pub fn prepare_lit<'a>(
    tracers: &[&Tracer],
    scenarios: &[(String, serde_json::Value)],
    backend: &dyn BakeBackend,
    job: &BakeJob,
    needs: Needs,
    progress: &Progress<'a>,
) -> Result<Prepared<'a>, JobError> {
    let tracer = tracers[0];
    let scene = tracer.scene;
    if job.evaluate || needs.eval_points {
        job.eval.check()?;
    }
    let mut chain = job.chain.with_seed(job.seed);
    chain.skip_features |= !needs.features;
    let names: Vec<String> = scenarios.iter().map(|(n, _)| n.clone()).collect();
    let set = crate::chain::bake_scenarios(tracers, &names, backend, &chain, progress)?;
    // What the scene or the methods do not need, said in the provenance.
    let mut skipped = Vec::new();
    if !needs.features {
        skipped.push("features: no method of this run scores candidates".to_string());
    }
    if !job.evaluate && !needs.eval_points {
        skipped.push("evaluation points: not asked for, and the method needs none".to_string());
    }
    if tracers.iter().all(|t| !t.scene.has_emission()) {
        skipped.push("emitter sampling: no surface emits".to_string());
    }
    if tracers.iter().all(|t| t.sky.is_black()) {
        skipped.push("sky lookups: the sky is black".to_string());
    }
    if scene.textures.is_empty() {
        skipped.push("texture decoding: no material is textured".to_string());
    }
    let free = set.free();
    let lattice_twins =
        (job.twins && job.lattice_twins).then(|| lattice_twins(tracer, &set, &free));
    // The lattice's free candidates, then those beside surfaces.
    let positions: Vec<DVec3> = free
        .iter()
        .map(|i| set.world_position(*i))
        .chain((0..set.surface.len()).map(|j| set.surface_world_position(j)))
        .collect();
    let coords: Vec<_> = free
        .iter()
        .map(|i| set.lattice.coords(*i))
        .chain(
            set.surface
                .iter()
                .map(|q| set.lattice.coords(q.parent as usize)),
        )
        .collect();
    let sh_of = |sh: &[lpnn_core::sh::Sh9Rgb], k: usize| -> Vec<lpnn_core::sh::Sh9Rgb> {
        let beside = &set.surface_lit[k].sh;
        free.iter()
            .map(|i| sh[*i])
            .chain(beside.iter().copied())
            .collect()
    };
    let features_of = |f: &[Option<FeatureVector>], k: usize| -> Vec<FeatureVector> {
        let beside = &set.surface_lit[k].features;
        match needs.features {
            true => free
                .iter()
                .map(|i| &f[*i])
                .chain(beside)
                .map(|f| f.expect("free candidates have features"))
                .collect(),
            false => Vec::new(),
        }
    };
    let sh = sh_of(&set.sh, 0);
    let features = features_of(&set.features, 0);
    let more: Vec<PreparedLighting> = set
        .more
        .iter()
        .enumerate()
        .map(|(k, r)| PreparedLighting {
            sh: sh_of(&r.sh, k + 1),
            features: features_of(&r.features, k + 1),
        })
        .collect();
    // Greedy is driven by EPs of its own; the error is measured at an independent set, so that
    // a method is never scored on the points it optimised.
    let t = Instant::now();
    let bake_eps =
        |seed: u64| lattice_eval_points(tracers, backend, &set, &chain, &job.eval, seed, progress);
    let eval = if job.evaluate {
        Some(bake_eps(job.seed)?)
    } else {
        None
    };
    let train = if needs.eval_points {
        Some(bake_eps(job.seed ^ TRAINING_EPS)?)
    } else {
        None
    };
    let triangles = if needs.triangles {
        scene
            .positions
            .iter()
            .map(|t| t.map(|p| scene.to_world(p)))
            .collect()
    } else {
        Vec::new()
    };
    let eps_place_s = [&eval, &train]
        .iter()
        .filter_map(|e| e.as_ref().map(|e| e.place_s))
        .sum();
    Ok(Prepared {
        free,
        set,
        positions,
        sh,
        coords,
        features,
        eval,
        train,
        triangles,
        scene: scene.source.display().to_string(),
        chain,
        eval_points_s: t.elapsed().as_secs_f64(),
        eps_place_s,
        backend: backend.name(),
        leak_weight: job.leak_weight,
        progress: *progress,
        skipped,
        more,
        scenarios: scenarios.to_vec(),
        scenario_cost: job.scenario_cost,
        twins: job.twins,
        lattice_twins,
    })
}

/// EPs with `settings` (their seed `seed`, the chain's bounces and reach) in the box of `set`'s
/// lattice (half a spacing past its outer candidates), baked under each of `tracers`' lightings:
/// what [`prepare`] measures and drives methods with, public so that a study can measure at
/// references of its own sample count.
pub fn lattice_eval_points(
    tracers: &[&Tracer],
    backend: &dyn BakeBackend,
    set: &crate::chain::CandidateSet,
    chain: &ChainSettings,
    settings: &EvalSettings,
    seed: u64,
    progress: &Progress,
) -> Result<crate::job::eval_points::EvalPoints, JobError> {
    let (first, last) = (
        set.world_position(0),
        set.world_position(set.classes.len() - 1),
    );
    let faces = cell_faces(first, last, set.lattice.spacing);
    lit_box_eval_points(tracers, backend, faces, chain, settings, seed, progress)
}

/// The world box of a lattice's cell faces: half a spacing past its `first` and `last`
/// candidates (world metres), where the evaluation points of its bake lie.
pub fn cell_faces(first: DVec3, last: DVec3, spacing: f32) -> (DVec3, DVec3) {
    let half = DVec3::splat(spacing as f64 * 0.5);
    (first - half, last + half)
}

/// [`lattice_eval_points`] in the world box `lo..hi` (metres): a tiled bake's merge measures
/// the whole lattice's box, as a single bake does.
pub fn box_eval_points(
    tracer: &Tracer,
    backend: &dyn BakeBackend,
    faces: (DVec3, DVec3),
    chain: &ChainSettings,
    settings: &EvalSettings,
    seed: u64,
    progress: &Progress,
) -> Result<crate::job::eval_points::EvalPoints, JobError> {
    lit_box_eval_points(&[tracer], backend, faces, chain, settings, seed, progress)
}

/// [`box_eval_points`] under several lighting scenarios (one tracer each).
pub fn lit_box_eval_points(
    tracers: &[&Tracer],
    backend: &dyn BakeBackend,
    (lo, hi): (DVec3, DVec3),
    chain: &ChainSettings,
    settings: &EvalSettings,
    seed: u64,
    progress: &Progress,
) -> Result<crate::job::eval_points::EvalPoints, JobError> {
    let es = EvalSettings {
        seed,
        bounces: chain.radiance.bounces,
        reach: chain.reach,
        ..*settings
    };
    es.check()?;
    let eps =
        crate::job::eval_points::bake_lit_eval_points(tracers, backend, lo, hi, &es, progress)?;
    if eps.positions.is_empty() {
        return Err(JobError::NoEvalPoints);
    }
    Ok(eps)
}

/// Places one method at one target on prepared candidates and measures it.
pub fn place(
    tracer: &Tracer,
    p: &Prepared,
    m: &dyn PlacementMethod,
    target: JobTarget,
    cost: CostMode,
    seed: u64,
) -> Result<BakeOutput, JobError> {
    place_ranked(tracer, p, m, target, cost, seed, 0)
}

/// [`place`], asking decimating methods under a count for `ranked` removals on each side of it
/// ([`PlacementInput::ranked`]; the placement's `ranking`): a tile of a tiled bake, whose
/// merge shares the world's count among the tiles.
pub fn place_ranked(
    tracer: &Tracer,
    p: &Prepared,
    m: &dyn PlacementMethod,
    target: JobTarget,
    cost: CostMode,
    seed: u64,
    ranked: usize,
) -> Result<BakeOutput, JobError> {
    let t0 = Instant::now();
    check_method(m, target)?;
    let method_name = m.name();
    let n = p.positions.len();
    let t = match target {
        JobTarget::Rt(rt) => Target::Count(keep_count(rt, n)?),
        JobTarget::Budget(b) => Target::Count(check_budget(b, n)?),
        JobTarget::MaxError(e) => Target::MaxError {
            percent: e,
            min: MIN_PROBES,
        },
    };
    if let Target::Count(count) = t
        && count < MIN_PROBES
        && !m.keeps_all()
    {
        return Err(JobError::TooFewProbes { count, free: n });
    }
    // A method that works on the lattice's structure is offered its candidates alone (the
    // first `free.len()`), at the count the target gives for all of them, as far as they go.
    let offered = match m.lattice_only() {
        true => p.free.len(),
        false => n,
    };
    let t = match t {
        Target::Count(c) => Target::Count(c.min(offered)),
        t => t,
    };
    let set = &p.set;
    let blocked = |a: DVec3, b: DVec3| crate::job::eval_points::blocked(tracer, a, b);
    let scenarios: Vec<Lighting> = p
        .more
        .iter()
        .enumerate()
        .map(|(k, l)| {
            let reference = p.train.as_ref().map_or(&[][..], |e| &e.more[k].reference);
            Lighting {
                sh: &l.sh[..offered],
                features: &l.features[..l.features.len().min(offered)],
                reference,
                cost: EpCost::new(cost, reference),
            }
        })
        .collect();
    let twins = p.twin_indices(offered);
    let input = PlacementInput {
        positions: &p.positions[..offered],
        sh: &p.sh[..offered],
        coords: &p.coords[..offered],
        dims: set.lattice.dims,
        spacing: set.lattice.spacing as f64,
        origin: set.world_position(0),
        triangles: &p.triangles,
        features: &p.features[..p.features.len().min(offered)],
        eps: p.train.as_ref().map_or(&[], |e| &e.positions),
        reference: p.train.as_ref().map_or(&[], |e| &e.reference),
        cost: EpCost::new(cost, p.train.as_ref().map_or(&[], |e| &e.reference)),
        seed,
        progress: p.progress,
        leak: (p.leak_weight > 0.0).then_some(lpnn_core::placement::Leak {
            weight: p.leak_weight,
            blocked: &blocked,
        }),
        scenarios: &scenarios,
        scenario_cost: p.scenario_cost,
        scenario_weights: &[],
        ranked: match t {
            Target::Count(_) => ranked,
            Target::MaxError { .. } => 0,
        },
        twins: &twins,
    };
    let placement = m.place(&input, t)?;
    // A method may keep fewer than asked (uniform's nearest sub-lattice).
    if placement.kept.len() < MIN_PROBES && !m.keeps_all() {
        return Err(JobError::TooFewProbes {
            count: placement.kept.len(),
            free: n,
        });
    }
    let tt = Instant::now();
    let kept_pos: Vec<DVec3> = placement
        .kept
        .iter()
        .map(|i| p.positions[*i as usize])
        .collect();
    // Each scenario's SH at the kept probes (the first's alone for one lighting).
    let all_sh = p.kept_sh(&placement.kept);
    let tetra = Tetrahedralization::new(&kept_pos, seed)?;
    let tetrahedralize_s = tt.elapsed().as_secs_f64();
    let (reports, hidden) = match &p.eval {
        Some(e) => {
            let refs: Vec<&[lpnn_core::sh::Sh9Rgb]> = all_sh.iter().map(Vec::as_slice).collect();
            crate::job::eval_points::measure_lit(tracer, &tetra, &kept_pos, &refs, e)
        }
        None => (Vec::new(), Vec::new()),
    };
    reports.iter().try_for_each(check_report)?;
    // With several scenarios the headline report is the worst scenario's (by the job's cost).
    let report = worst_report(&reports, cost);
    let scenario_reports = match p.more.is_empty() {
        true => Vec::new(),
        false => reports,
    };
    let provenance = Provenance {
        scene: p.scene.clone(),
        method: method_name.to_string(),
        rt: match target {
            JobTarget::Rt(r) => Some(r),
            _ => None,
        },
        budget: match target {
            JobTarget::Budget(b) => Some(b),
            _ => None,
        },
        seed,
        candidates: set.counts.total,
        free_candidates: set.counts.free,
        surface: p
            .chain
            .surface
            .map(|faces| lpnn_core::candidates::SurfaceRecord {
                faces,
                candidates: set.surface.len(),
            }),
        reach: (!p.chain.reach.is_volume()).then(|| lpnn_core::reach::ReachRecord {
            reach: p.chain.reach,
            node: tracer.scene.region.as_ref().map(|r| r.name.clone()),
            unreachable_candidates: set.counts.unreachable,
        }),
        leak_weight: (p.leak_weight > 0.0).then_some(p.leak_weight),
        lattice_twins: p
            .lattice_twins
            .as_ref()
            .map(|t| lpnn_core::placement::twin_pairs(t).count()),
        scenario_cost: (!p.more.is_empty()).then_some(p.scenario_cost),
        samples: p.chain.radiance.samples,
        final_samples: None,
        bounces: p.chain.radiance.bounces,
        timings: StageTimes {
            import_s: 0.0,
            bvh_s: 0.0,
            classify_s: set.timings.classify_s,
            radiance_s: set.timings.radiance_s,
            features_s: set.timings.features_s,
            eval_points_s: p.eval_points_s,
            placement_s: placement.seconds,
            tetrahedralize_s,
            final_bake_s: 0.0,
            total_s: set.timings.classify_s
                + set.timings.radiance_s
                + set.timings.features_s
                + p.eval_points_s
                + t0.elapsed().as_secs_f64(),
        },
        metrics: report,
        method_details: placement.details.clone(),
        backend: Some(p.backend.clone()),
        skipped: p.skipped.clone(),
    };
    let layout = Layout::new(&kept_pos, &all_sh[0], &placement.scores, &tetra, provenance)
        .with_scenarios(
            p.scenarios
                .iter()
                .zip(all_sh)
                .enumerate()
                .map(|(k, ((name, settings), sh))| {
                    (
                        name.clone(),
                        settings.clone(),
                        sh,
                        scenario_reports.get(k).copied(),
                    )
                })
                .collect(),
        );
    let lattice_index = placement
        .kept
        .iter()
        .map(|i| p.stream_index(*i as usize))
        .collect();
    Ok(BakeOutput {
        lattice_index,
        hidden,
        layout,
        report,
        placement,
        scenario_reports,
    })
}

/// Refuses a report with a figure that is not finite (never written to a file or printed).
pub(crate) fn check_report(r: &Report) -> Result<(), JobError> {
    let finite = |m: &lpnn_core::eval::Metrics| {
        [
            m.display_percent,
            m.vvp21_percent,
            m.vvp21_luminance_percent,
            m.vvp21_rgb_percent,
            m.relative_rmse,
            m.p95_percent,
            m.max_percent,
        ]
        .iter()
        .all(|x| x.is_finite())
    };
    if !finite(&r.layout) {
        return Err(JobError::NotFinite {
            what: "the layout's error",
        });
    }
    if !finite(&r.noise_floor) {
        return Err(JobError::NotFinite {
            what: "the noise floor",
        });
    }
    Ok(())
}

/// The target when none is given: every candidate for a method that keeps them all (R_t 0),
/// half of them otherwise (R_t 0.5), as `lpnn bake` does.
pub fn default_target(method: &dyn PlacementMethod) -> JobTarget {
    match method.keeps_all() {
        true => JobTarget::Rt(0.0),
        false => JobTarget::Rt(0.5),
    }
}

/// Refuses a target the method cannot honour, before anything is baked.
pub fn check_method(m: &dyn PlacementMethod, target: JobTarget) -> Result<(), JobError> {
    if matches!(target, JobTarget::MaxError(_)) && !m.supports_max_error() {
        return Err(JobError::MaxErrorUnsupported(m.name().to_string()));
    }
    if m.keeps_all() && target != JobTarget::Rt(0.0) {
        return Err(JobError::KeepsAll(m.name().to_string()));
    }
    if let JobTarget::Budget(b) = target
        && b < m.min_probes().max(MIN_PROBES)
    {
        return Err(JobError::BelowMinimum {
            method: m.name().to_string(),
            min: m.min_probes().max(MIN_PROBES),
            budget: b,
        });
    }
    match target {
        JobTarget::Rt(rt) => {
            lpnn_core::select::check_rt(rt)?;
        }
        JobTarget::MaxError(e) if !(e.is_finite() && e > 0.0) => {
            return Err(JobError::MaxErrorNotPositive(e));
        }
        _ => {}
    }
    Ok(())
}

/// Runs the job with `method`.
pub fn bake_layout(
    tracer: &Tracer,
    backend: &dyn BakeBackend,
    job: &BakeJob,
    method: &dyn PlacementMethod,
    progress: &Progress,
) -> Result<BakeOutput, JobError> {
    bake_layout_lit(&[tracer], &[], backend, job, method, progress)
}

/// [`bake_layout`] under several lighting scenarios ([`prepare_lit`]): one set of probes,
/// placed for all of them, each scenario's SH in the layout.
pub fn bake_layout_lit(
    tracers: &[&Tracer],
    scenarios: &[(String, serde_json::Value)],
    backend: &dyn BakeBackend,
    job: &BakeJob,
    method: &dyn PlacementMethod,
    progress: &Progress,
) -> Result<BakeOutput, JobError> {
    // Fail on a bad target before baking anything.
    check_method(method, job.target)?;
    let p = prepare_lit(
        tracers,
        scenarios,
        backend,
        job,
        needs_of(&[method], job.target),
        progress,
    )?;
    let mut out = place(tracers[0], &p, method, job.target, job.cost, job.seed)?;
    if let Some(samples) = job.final_samples {
        let fb = final_bake::FinalBake {
            tracers,
            backend,
            samples,
        };
        fb.apply(&p, &mut out, job.cost, job.seed)?;
    }
    Ok(out)
}

/// A layout measured by [`evaluate_probes`]: its EPs and its report at them; `Display` is the
/// table `lpnn eval` prints.
pub struct ProbeEvaluation {
    pub eps: crate::job::eval_points::EvalPoints,
    /// The report; under several lighting scenarios the worst scenario's (display error).
    pub report: Report,
    /// Each scenario's name and report, in the layout's order (empty for one lighting).
    pub scenarios: Vec<(String, Report)>,
    pub probes: usize,
    pub ref_samples: u32,
    pub bounces: u32,
}

impl std::fmt::Display for ProbeEvaluation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "{} probes, {} EPs, reference {} samples x {} bounces",
            self.probes,
            self.eps.positions.len(),
            self.ref_samples,
            self.bounces
        )?;
        if self.scenarios.is_empty() {
            return report_table(f, &self.report);
        }
        for (name, r) in &self.scenarios {
            writeln!(f, "scenario {name:?}")?;
            report_table(f, r)?;
        }
        let worst = self
            .scenarios
            .iter()
            .find(|(_, r)| r == &self.report)
            .map_or("", |(n, _)| n.as_str());
        writeln!(
            f,
            "worst scenario: {worst:?}, display error {:.4}%",
            self.report.layout.display_percent
        )
    }
}

/// The metric table `lpnn eval` prints for one report.
fn report_table(f: &mut std::fmt::Formatter<'_>, report: &Report) -> std::fmt::Result {
    let (l, n) = (&report.layout, &report.noise_floor);
    writeln!(f, "{:<28}{:>12}{:>14}", "metric", "layout", "noise floor")?;
    for (name, x, y) in [
        (
            "display error % (headline)",
            l.display_percent,
            n.display_percent,
        ),
        (
            "VVP21 cost (chrominance) %",
            l.vvp21_percent,
            n.vvp21_percent,
        ),
        (
            "VVP21 cost (luminance) %",
            l.vvp21_luminance_percent,
            n.vvp21_luminance_percent,
        ),
        (
            "VVP21 cost (RGB) %",
            l.vvp21_rgb_percent,
            n.vvp21_rgb_percent,
        ),
        ("relative RMSE", l.relative_rmse, n.relative_rmse),
        ("per-EP cost p95 %", l.p95_percent, n.p95_percent),
        ("per-EP cost max %", l.max_percent, n.max_percent),
    ] {
        writeln!(f, "{name:<28}{x:>12.4}{y:>14.4}")?;
    }
    if let Some(k) = &report.leaks {
        // The noise floor has no probes to hide: the layout's column only.
        for (name, x) in [
            ("hidden weight mean %", k.mean_share),
            ("hidden weight p95 %", k.p95_share),
            ("EPs over half hidden %", k.above_half),
        ] {
            writeln!(f, "{name:<28}{:>12.4}", 100.0 * x)?;
        }
    }
    if report.below_noise_floor {
        writeln!(
            f,
            "the layout's error is below the noise floor: it cannot be told from Monte Carlo noise"
        )?;
    }
    Ok(())
}

impl ProbeEvaluation {
    /// `lpnn eval --json`: the layout's name, counts, the report and the seconds it took.
    pub fn to_json(&self, layout: &std::path::Path, seconds: f64) -> serde_json::Value {
        let mut v = serde_json::json!({
            "layout": layout.display().to_string(),
            "probes": self.probes,
            "eps": self.eps.positions.len(),
            "ref_samples": self.ref_samples,
            "report": self.report,
            "seconds": seconds,
        });
        // Under lighting scenarios `report` is the worst's, and each scenario has its own.
        if !self.scenarios.is_empty() {
            v["scenarios"] = self
                .scenarios
                .iter()
                .map(|(name, report)| serde_json::json!({"name": name, "report": report}))
                .collect();
        }
        v
    }
}

/// What `lpnn eval` does: EPs in free space inside `probes.bounds`, baked with `settings` (seed
/// included), and the error of the probes' tetrahedral interpolation at them.
pub fn evaluate_probes(
    tracer: &Tracer,
    backend: &dyn BakeBackend,
    probes: &crate::io::ProbeFile,
    settings: &EvalSettings,
    progress: &Progress,
) -> Result<ProbeEvaluation, JobError> {
    evaluate_probes_lit(&[tracer], &[], backend, probes, settings, progress)
}

/// [`evaluate_probes`] under several lighting scenarios: `tracers` one per scenario, `names`
/// theirs (empty for one lighting), the probes' SH under each in `probes.scenarios` (the same
/// names, in the same order). The EPs are placed once and baked under every scenario.
pub fn evaluate_probes_lit(
    tracers: &[&Tracer],
    names: &[String],
    backend: &dyn BakeBackend,
    probes: &crate::io::ProbeFile,
    settings: &EvalSettings,
    progress: &Progress,
) -> Result<ProbeEvaluation, JobError> {
    settings.check()?;
    let tracer = tracers[0];
    let (lo, hi) = probes.bounds;
    let eps = crate::job::eval_points::bake_lit_eval_points(
        tracers, backend, lo, hi, settings, progress,
    )?;
    if eps.positions.is_empty() {
        return Err(JobError::NoEvalPoints);
    }
    for (k, tr) in tracers.iter().enumerate() {
        let (reference, _) = eps.bakes(k);
        if !settings.allow_unlit
            && reference
                .iter()
                .all(|s| s.coeffs.iter().flatten().all(|c| *c == 0.0))
        {
            let sources = crate::chain::light_sources(tr.scene, tr.sky);
            return Err(JobError::UnlitEvalPoints {
                sources: match names.get(k) {
                    Some(n) => format!("{sources} (scenario {n:?})"),
                    None => sources,
                },
            });
        }
    }
    // The probes' own SH, or each scenario's (the first's are the probes' own).
    let sh: Vec<&[lpnn_core::sh::Sh9Rgb]> = match names.is_empty() {
        true => vec![&probes.sh],
        false => probes
            .scenarios
            .iter()
            .map(|(_, _, sh)| sh.as_slice())
            .collect(),
    };
    let tetra = Tetrahedralization::new(&probes.positions, settings.seed)?;
    let (reports, _) =
        crate::job::eval_points::measure_lit(tracer, &tetra, &probes.positions, &sh, &eps);
    reports.iter().try_for_each(check_report)?;
    let report = worst_report(&reports, CostMode::Display).ok_or(JobError::NoEvalPoints)?;
    let scenarios = match names.is_empty() {
        true => Vec::new(),
        false => names.iter().cloned().zip(reports).collect(),
    };
    Ok(ProbeEvaluation {
        eps,
        report,
        scenarios,
        probes: probes.positions.len(),
        ref_samples: settings.ref_samples,
        bounces: settings.bounces,
    })
}

/// One dense bake of [`sample_sweep`]: every free candidate kept, baked at `samples`
/// directions, measured at the prepared EPs.
#[derive(Clone, Debug, serde::Serialize)]
pub struct SweepPoint {
    pub samples: u32,
    /// Seconds of the candidates' bake (classification, radiance, features as prepared).
    pub bake_s: f64,
    pub display_percent: f64,
    pub relative_rmse: f64,
    /// VVP21 cost, chrominance mode.
    pub vvp21_percent: f64,
}

/// How the error of the dense layout (every free candidate a probe) falls as its bake gets more
/// directions: `lpnn compare --samples-sweep`. Needs the prepared EPs (`p.eval`); an empty
/// sweep without them.
pub fn sample_sweep(
    tracer: &Tracer,
    backend: &dyn BakeBackend,
    p: &Prepared,
    samples: &[u32],
    seed: u64,
) -> Result<Vec<SweepPoint>, JobError> {
    let Some(eps) = &p.eval else {
        return Ok(Vec::new());
    };
    let mut out = Vec::with_capacity(samples.len());
    for &s in samples {
        let mut chain = p.chain;
        chain.radiance.samples = s;
        let t = Instant::now();
        let set = bake_candidates(tracer, backend, &chain, &p.progress)?;
        let bake_s = t.elapsed().as_secs_f64();
        let free = set.free();
        let pos: Vec<DVec3> = free.iter().map(|i| set.world_position(*i)).collect();
        let sh: Vec<_> = free.iter().map(|i| set.sh[*i]).collect();
        let at = lpnn_core::tetra::interpolate_at(&pos, &sh, &eps.positions, seed)?;
        let m = metrics(&at, &eps.reference);
        out.push(SweepPoint {
            samples: s,
            bake_s,
            display_percent: m.display_percent,
            relative_rmse: m.relative_rmse,
            vvp21_percent: m.vvp21_percent,
        });
    }
    Ok(out)
}

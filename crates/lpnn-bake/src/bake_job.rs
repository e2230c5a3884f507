//! The main job, as a library call: scene → candidates → placement → layout (→ error).
//!
//! ```no_run
//! use lpnn_bake::bake_job::{BakeJob, JobTarget, bake_layout};
//! use lpnn_bake::{backend::CpuBackend, bvh::SceneBvh, gltf_import, pipeline::Progress, sky::Sky};
//!
//! let scene = gltf_import::load("level.glb".as_ref())?;
//! let bvh = SceneBvh::build(&scene);
//! let job = BakeJob { target: JobTarget::Rt(0.5), ..BakeJob::default() };
//! let out = bake_layout(&scene, &bvh, &Sky::None, &CpuBackend, &job, &Progress::quiet())?;
//! std::fs::write("layout.json", out.layout.to_json())?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use crate::backend::BakeBackend;
use crate::bvh::SceneBvh;
use crate::eval_points::{EvalSettings, bake_eval_points};
use crate::pipeline::{ChainError, ChainSettings, Progress, bake_candidates};
use crate::radiance::Tracer;
use crate::scene::Scene;
use crate::sky::Sky;
use glam::DVec3;
use lpnn_core::candidates::CandidateClass;
use lpnn_core::eval::{CostMode, Report, metrics};
use lpnn_core::layout::{Layout, Provenance, StageTimes};
use lpnn_core::placement::{PlacementError, PlacementInput, Target, method};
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
    /// As few as keep the VVP21 cost at or below this percentage (greedy only).
    MaxError(f64),
}

/// Everything `lpnn bake` takes besides the scene.
#[derive(Clone, Debug, PartialEq)]
pub struct BakeJob {
    pub chain: ChainSettings,
    pub method: String,
    pub target: JobTarget,
    /// EPs and their reference; `evaluate: false` skips the error (not possible for greedy,
    /// which is driven by it).
    pub eval: EvalSettings,
    pub evaluate: bool,
    /// The EP cost the greedy method minimises. RGB by default: VVP21's chrominance weights
    /// put 90% on Co and Cg, which are rounding noise in grey scenes (on cornell_box.glb at 53
    /// probes, greedy on chrominance left a relative RMSE of 1.0, on RGB 0.31).
    pub cost: CostMode,
    pub seed: u64,
}

impl Default for BakeJob {
    fn default() -> Self {
        BakeJob {
            chain: ChainSettings::default(),
            method: "greedy".into(),
            target: JobTarget::Rt(0.5),
            eval: EvalSettings::default(),
            evaluate: true,
            cost: CostMode::Rgb,
            seed: 0,
        }
    }
}

/// A job that cannot run.
#[derive(Debug, thiserror::Error)]
pub enum JobError {
    #[error(transparent)]
    Chain(#[from] ChainError),
    #[error("{0}")]
    Select(#[from] SelectError),
    #[error("placement: {0}")]
    Placement(#[from] PlacementError),
    #[error("tetrahedralization: {0}")]
    Tetra(#[from] TetraError),
    #[error("unknown method {0:?}; methods: {1}")]
    Method(String, String),
    #[error("--max-error works with the greedy method only")]
    MaxErrorNeedsGreedy,
    #[error("no evaluation point lies in free space inside the candidate bounds")]
    NoEvalPoints,
}

/// The job's result.
pub struct BakeOutput {
    pub layout: Layout,
    pub report: Option<Report>,
}

/// Everything methods are placed from: the baked candidates and the EPs, made once.
pub struct Prepared {
    pub set: crate::pipeline::CandidateSet,
    /// Free candidates: world positions, SH, lattice coordinates.
    pub positions: Vec<DVec3>,
    pub sh: Vec<lpnn_core::sh::Sh9Rgb>,
    pub coords: Vec<glam::UVec3>,
    /// EPs that measure every method.
    pub eval: Option<crate::eval_points::EvalPoints>,
    /// EPs that drive greedy (independent of `eval`).
    pub train: Option<crate::eval_points::EvalPoints>,
    /// Scene triangles in world metres (for the geometric method).
    pub triangles: Vec<[DVec3; 3]>,
    pub scene: String,
    pub chain: ChainSettings,
    pub eval_points_s: f64,
}

/// Bakes the candidates and, as needed, the EPs for `methods`.
pub fn prepare(
    scene: &Scene,
    bvh: &SceneBvh,
    sky: &Sky,
    backend: &dyn BakeBackend,
    job: &BakeJob,
    methods: &[&str],
    progress: &Progress,
) -> Result<Prepared, JobError> {
    let chain = job.chain.with_seed(job.seed);
    let set = bake_candidates(scene, bvh, sky, backend, &chain, progress)?;
    let free: Vec<usize> = (0..set.classes.len())
        .filter(|i| set.classes[*i] == CandidateClass::Free)
        .collect();
    let positions: Vec<DVec3> = free.iter().map(|i| set.world_position(*i)).collect();
    let sh: Vec<_> = free.iter().map(|i| set.sh[*i]).collect();
    let coords: Vec<_> = free.iter().map(|i| set.lattice.coords(*i)).collect();
    // Greedy is driven by EPs of its own; the error is measured at an independent set, so that
    // a method is never scored on the points it optimised.
    let t = Instant::now();
    let tracer = Tracer::new(scene, bvh, sky);
    let half = DVec3::splat(set.lattice.spacing as f64 * 0.5);
    let lo = set.world_position(0) - half;
    let hi = set.world_position(set.classes.len() - 1) + half;
    let bake_eps = |seed: u64| -> Result<crate::eval_points::EvalPoints, JobError> {
        let mut es = job.eval;
        es.seed = seed;
        es.bounces = chain.radiance.bounces;
        let eps = bake_eval_points(&tracer, backend, lo, hi, &es, progress);
        if eps.positions.is_empty() {
            return Err(JobError::NoEvalPoints);
        }
        Ok(eps)
    };
    let eval = if job.evaluate {
        Some(bake_eps(job.seed)?)
    } else {
        None
    };
    let train = if methods.contains(&"greedy") {
        Some(bake_eps(job.seed ^ TRAINING_EPS)?)
    } else {
        None
    };
    let triangles = if methods.contains(&"geometric") {
        scene
            .positions
            .iter()
            .map(|t| t.map(|p| scene.to_world(p)))
            .collect()
    } else {
        Vec::new()
    };
    Ok(Prepared {
        set,
        positions,
        sh,
        coords,
        eval,
        train,
        triangles,
        scene: scene.source.display().to_string(),
        chain,
        eval_points_s: t.elapsed().as_secs_f64(),
    })
}

/// Places one method at one target on prepared candidates and measures it.
pub fn place(
    p: &Prepared,
    method_name: &str,
    target: JobTarget,
    cost: CostMode,
    seed: u64,
) -> Result<BakeOutput, JobError> {
    let t0 = Instant::now();
    let m = method(method_name).ok_or_else(|| {
        JobError::Method(
            method_name.to_string(),
            lpnn_core::placement::METHODS.join(", "),
        )
    })?;
    if matches!(target, JobTarget::MaxError(_)) && method_name != "greedy" {
        return Err(JobError::MaxErrorNeedsGreedy);
    }
    let n = p.positions.len();
    let t = match target {
        JobTarget::Rt(rt) => Target::Count(keep_count(rt, n)?),
        JobTarget::Budget(b) => Target::Count(check_budget(b, n)?),
        JobTarget::MaxError(e) => Target::MaxError { percent: e, min: 4 },
    };
    let set = &p.set;
    let input = PlacementInput {
        positions: &p.positions,
        sh: &p.sh,
        coords: &p.coords,
        dims: set.lattice.dims,
        spacing: set.lattice.spacing as f64,
        origin: set.world_position(0),
        triangles: &p.triangles,
        eps: p.train.as_ref().map_or(&[], |e| &e.positions),
        reference: p.train.as_ref().map_or(&[], |e| &e.reference),
        cost,
        seed,
    };
    let placement = m.place(&input, t)?;
    let tt = Instant::now();
    let kept_pos: Vec<DVec3> = placement
        .kept
        .iter()
        .map(|i| p.positions[*i as usize])
        .collect();
    let kept_sh: Vec<_> = placement.kept.iter().map(|i| p.sh[*i as usize]).collect();
    let tetra = Tetrahedralization::new(&kept_pos, seed)?;
    let tetrahedralize_s = tt.elapsed().as_secs_f64();
    let report = p.eval.as_ref().map(|e| {
        let at: Vec<_> = tetra
            .weights_batch(&e.positions)
            .iter()
            .map(|w| w.interpolate(&kept_sh))
            .collect();
        Report::new(metrics(&at, &e.reference), metrics(&e.rebake, &e.reference))
    });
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
        samples: p.chain.radiance.samples,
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
            total_s: set.timings.classify_s
                + set.timings.radiance_s
                + set.timings.features_s
                + p.eval_points_s
                + t0.elapsed().as_secs_f64(),
        },
        metrics: report
            .as_ref()
            .map(|r| serde_json::to_value(r).expect("report serialises")),
    };
    let layout = Layout::new(&kept_pos, &kept_sh, &placement.scores, &tetra, provenance);
    Ok(BakeOutput { layout, report })
}

/// Runs the job.
pub fn bake_layout(
    scene: &Scene,
    bvh: &SceneBvh,
    sky: &Sky,
    backend: &dyn BakeBackend,
    job: &BakeJob,
    progress: &Progress,
) -> Result<BakeOutput, JobError> {
    // Fail on a bad method or target before baking anything.
    if method(&job.method).is_none() {
        return Err(JobError::Method(
            job.method.clone(),
            lpnn_core::placement::METHODS.join(", "),
        ));
    }
    if matches!(job.target, JobTarget::MaxError(_)) && job.method != "greedy" {
        return Err(JobError::MaxErrorNeedsGreedy);
    }
    if let JobTarget::Rt(rt) = job.target
        && !(0.0..1.0).contains(&rt)
    {
        return Err(SelectError::Rt(rt).into());
    }
    let p = prepare(
        scene,
        bvh,
        sky,
        backend,
        job,
        &[job.method.as_str()],
        progress,
    )?;
    place(&p, &job.method, job.target, job.cost, job.seed)
}

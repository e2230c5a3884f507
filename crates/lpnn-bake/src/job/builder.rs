//! The front door: [`Bake`], a builder whose defaults are exactly `lpnn bake`'s, that imports
//! the scene, checks it is lit, builds the BVH, opens the backend (a hardware GPU where there
//! is one, the CPU otherwise or when the GPU fails), bakes, places and measures, on as many
//! threads as asked, reporting to the caller's [`Observer`] and stopping at its [`Cancel`].
//!
//! ```
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let run = lpnn_bake::Bake::new("../../../shared/scenes/PCCMExample.glb")
//!     .resolution(5)
//!     .samples(32)
//!     .eval_points(32)
//!     .rt(0.75)
//!     .threads(2)
//!     .run()?;
//! assert_eq!(run.output.layout.probes.len(), 31); // round(0.25 x 125 free candidates)
//! println!("{run}"); // the lines `lpnn bake` prints
//! # Ok(()) }
//! ```

use crate::backend::open::Choice;
use crate::job::error::RunError;
use crate::job::level::{SceneSource, SkySource};
use crate::job::options::{BakeOptions, OptionError};
use crate::job::{BakeJob, BakeOutput, JobTarget, bake_layout_lit, check_method, default_target};
use crate::scene::import::ImportOptions;
use lpnn_core::candidates::Density;
use lpnn_core::placement::PlacementMethod;
use lpnn_core::progress::{Cancel, Observer, Progress, Silent};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Worker threads at most per core: past this a run only adds scheduling (1,024 threads on 2
/// cores stalled the bake), and results never depend on the count.
pub const MAX_THREADS_PER_CORE: usize = 8;

/// The threads a run takes when `asked` for `asked`: at most [`MAX_THREADS_PER_CORE`] per core
/// of this machine, at least one.
pub fn capped_threads(asked: usize) -> usize {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    asked.clamp(1, cores * MAX_THREADS_PER_CORE)
}

/// One bake, configured by its methods; [`Bake::run`] does it.
pub struct Bake<'a> {
    source: SceneSource,
    /// Everything else `lpnn bake` takes, as the library's job ([`BakeJob`]); its references
    /// are set at run time to 4x the probes' directions unless [`Bake::ref_samples`] says.
    pub job: BakeJob,
    target: Option<JobTarget>,
    ref_samples: Option<u32>,
    backend: Choice,
    threads: Option<usize>,
    method: Option<Box<dyn PlacementMethod>>,
    observer: &'a dyn Observer,
    cancel: Option<&'a Cancel>,
}

/// What a run made: the job's output (layout, report, placement), and what the summary
/// prints.
#[non_exhaustive]
pub struct BakeRun {
    pub output: BakeOutput,
    pub scene: PathBuf,
    pub triangles: usize,
    pub lights: usize,
    pub target: JobTarget,
    pub cost: lpnn_core::eval::CostMode,
}

impl<'a> Bake<'a> {
    /// A bake as `options` describe it (the method is set apart, [`Bake::method`]).
    pub fn from_options(o: &BakeOptions) -> Result<Bake<'static>, OptionError> {
        let job = o.job()?;
        let mut b = Bake::new(&o.scene.scene)
            .source(o.scene.source()?)
            .backend(o.backend.backend)
            .ref_samples(job.eval.ref_samples);
        b.job = job;
        b.target = o.target.target();
        Ok(b)
    }

    /// A bake of the glTF 2.0 file `scene` with `lpnn bake`'s defaults: 16 cells along the
    /// longest axis, 256 directions, 2 bounces, seed 0, R_t 0.5, the learned method with its
    /// spread selection and polish (cargo feature `learned`; greedy without it), 256 evaluation
    /// points with references at 4x the probes' directions, the display error, backend `auto`,
    /// all cores, no sky.
    pub fn new(scene: impl AsRef<Path>) -> Bake<'static> {
        Bake {
            source: SceneSource::new(scene),
            job: BakeJob::default(),
            target: None,
            ref_samples: None,
            backend: Choice::Auto,
            threads: None,
            method: None,
            observer: &Silent,
            cancel: None,
        }
    }

    /// Candidates `spacing` metres apart.
    pub fn spacing(mut self, spacing: f32) -> Self {
        self.job.chain.density = Density::Spacing(spacing);
        self
    }

    /// `cells` candidate cells along the longest axis of the bounds.
    pub fn resolution(mut self, cells: u32) -> Self {
        self.job.chain.density = Density::Resolution(cells);
        self
    }

    /// Candidates beside `faces` too ([`crate::chain::surface`]).
    pub fn surface_candidates(mut self, faces: lpnn_core::candidates::SurfaceFaces) -> Self {
        self.job.chain.surface = Some(faces);
        self
    }

    /// Greedy and the polish keep or drop lattice neighbours with a wall between them together
    /// ([`BakeJob::lattice_twins`]).
    pub fn lattice_twins(mut self) -> Self {
        self.job.lattice_twins = true;
        self
    }

    /// Directions per candidate (references follow at 4x unless [`Bake::ref_samples`] says).
    pub fn samples(mut self, samples: u32) -> Self {
        self.job.chain.radiance.samples = samples;
        self
    }

    /// Bake the kept probes again with `samples` directions each after placement
    /// ([`crate::job::final_bake`]).
    pub fn final_samples(mut self, samples: u32) -> Self {
        self.job.final_samples = Some(samples);
        self
    }

    pub fn ref_samples(mut self, samples: u32) -> Self {
        self.ref_samples = Some(samples);
        self
    }

    pub fn bounces(mut self, bounces: u32) -> Self {
        self.job.chain.radiance.bounces = bounces;
        self
    }

    pub fn seed(mut self, seed: u64) -> Self {
        self.job.seed = seed;
        self
    }

    /// Evaluation points that measure the layout.
    pub fn eval_points(mut self, eps: usize) -> Self {
        self.job.eval.eps = eps;
        self
    }

    /// Skips the error at evaluation points (greedy needs them anyway).
    pub fn no_eval(mut self) -> Self {
        self.job.evaluate = false;
        self
    }

    /// Keeps `round((1 - rt) N)` of the N free candidates.
    pub fn rt(self, rt: f64) -> Self {
        self.target(JobTarget::Rt(rt))
    }

    pub fn target(mut self, target: JobTarget) -> Self {
        self.target = Some(target);
        self
    }

    pub fn sky(mut self, sky: SkySource) -> Self {
        self.source.sky = sky;
        self
    }

    pub fn import_options(mut self, options: ImportOptions) -> Self {
        self.source.import = options;
        self
    }

    /// The scene, sky and import options, as every command names them.
    pub fn source(mut self, source: SceneSource) -> Self {
        self.source = source;
        self
    }

    /// Bakes a scene with no light at all (every probe zero) instead of refusing it.
    pub fn allow_unlit(mut self) -> Self {
        self.source.allow_unlit = true;
        self.job.chain.allow_unlit = true;
        self.job.eval.allow_unlit = true;
        self
    }

    pub fn backend(mut self, choice: Choice) -> Self {
        self.backend = choice;
        self
    }

    /// Worker threads for every stage (the scorer's included); results do not depend on it.
    pub fn threads(mut self, threads: usize) -> Self {
        self.threads = Some(capped_threads(threads));
        self
    }

    /// The placement method (default: `lpnn bake`'s, see [`Bake::new`]).
    pub fn method(mut self, method: Box<dyn PlacementMethod>) -> Self {
        self.method = Some(method);
        self
    }

    pub fn observer<'b>(self, observer: &'b dyn Observer) -> Bake<'b>
    where
        'a: 'b,
    {
        Bake { observer, ..self }
    }

    pub fn cancel<'b>(self, cancel: &'b Cancel) -> Bake<'b>
    where
        'a: 'b,
    {
        Bake {
            cancel: Some(cancel),
            ..self
        }
    }

    /// Runs the bake on a pool of [`Bake::threads`] threads (rayon's global pool if unset).
    pub fn run(self) -> Result<BakeRun, RunError> {
        match self.threads {
            Some(threads) => rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .map_err(|source| RunError::Threads { threads, source })?
                .install(|| self.run_here()),
            None => self.run_here(),
        }
    }

    fn run_here(&self) -> Result<BakeRun, RunError> {
        let t0 = Instant::now();
        let progress = match self.cancel {
            Some(c) => Progress::new(self.observer).with_cancel(c),
            None => Progress::new(self.observer),
        };
        let default;
        let method: &dyn PlacementMethod = match &self.method {
            Some(m) => m.as_ref(),
            None => {
                default = default_method(rayon::current_num_threads())?;
                default.as_ref()
            }
        };
        let target = self.target.unwrap_or(default_target(method));
        check_method(method, target).map_err(RunError::Bake)?;
        let samples = self.job.chain.radiance.samples;
        let mut job = BakeJob {
            target,
            ..self.job.clone()
        }
        .with_probe_samples(samples);
        if let Some(r) = self.ref_samples {
            job.eval.ref_samples = r;
        }
        job.chain.check().map_err(RunError::Settings)?;
        crate::job::final_bake::check_final_samples(job.final_samples)
            .map_err(RunError::Settings)?;
        if job.evaluate {
            job.eval.check().map_err(RunError::Settings)?;
        }
        let level = SceneSource {
            allow_unlit: self.source.allow_unlit || job.chain.allow_unlit,
            ..self.source.clone()
        }
        .load(self.backend, &progress)?;
        let opened = level.open(self.backend, &progress)?;
        let tracers = level.tracers();
        let refs: Vec<&crate::trace::Tracer> = tracers.iter().collect();
        let mut output = bake_layout_lit(
            &refs,
            &level.scenario_records(),
            opened.backend(),
            &job,
            method,
            &progress,
        )
        .map_err(RunError::Bake)?;
        crate::job::level::warn_fell_back(&opened, &progress);
        let t = &mut output.layout.provenance.timings;
        t.import_s = level.import_s;
        t.bvh_s = level.bvh_s;
        t.total_s = t0.elapsed().as_secs_f64();
        Ok(BakeRun {
            output,
            scene: self.source.scene.clone(),
            triangles: level.scene.stats.triangles,
            lights: level.scene.stats.lights,
            target,
            cost: job.cost,
        })
    }
}

/// `lpnn bake`'s method: the shipped model, spread selection, polish.
#[cfg(feature = "learned")]
fn default_method(threads: usize) -> Result<Box<dyn PlacementMethod>, RunError> {
    let m = lpnn_score::Lpnn::builtin(lpnn_core::select::SelectRule::Spread, threads)
        .map_err(|e| RunError::Method(Box::new(e)))?;
    Ok(Box::new(m))
}

/// Without the learned scorer, the method it learns from.
#[cfg(not(feature = "learned"))]
fn default_method(_threads: usize) -> Result<Box<dyn PlacementMethod>, RunError> {
    Ok(Box::new(lpnn_core::placement::greedy::Greedy))
}

impl std::fmt::Display for BakeRun {
    /// What `lpnn bake` prints when it is done: the scene and the layout, the stage times,
    /// the error and the `--max-error` verdict.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let out = &self.output;
        let p = &out.layout.provenance;
        let t = &p.timings;
        writeln!(
            f,
            "{}: {} triangles, {} lights; {} candidates, {} free; {} kept {} probes ({} tetrahedra, kind {})",
            self.scene.display(),
            self.triangles,
            self.lights,
            p.candidates,
            p.free_candidates,
            p.method,
            out.layout.probes.len(),
            out.layout.tetrahedra.len(),
            out.layout.kind
        )?;
        if let Some(r) = &p.reach {
            writeln!(
                f,
                "reach {}: {} free candidates outside it left out",
                match &r.node {
                    Some(n) => format!("mesh={n}"),
                    None => r.reach.to_string(),
                },
                r.unreachable_candidates
            )?;
        }
        write!(
            f,
            "import {:.2}s, bvh {:.2}s, classify {:.2}s, radiance {:.2}s, features {:.2}s, eval points {:.2}s, placement {:.3}s, tetrahedra {:.3}s, total {:.2}s",
            t.import_s,
            t.bvh_s,
            t.classify_s,
            t.radiance_s,
            t.features_s,
            t.eval_points_s,
            t.placement_s,
            t.tetrahedralize_s,
            t.total_s
        )?;
        if let Some(n) = p.final_samples {
            write!(
                f,
                "\nfinal bake: the {} probes again at {n} directions each, {:.2}s (candidates at {})",
                out.layout.probes.len(),
                t.final_bake_s,
                p.samples
            )?;
        }
        if out.scenario_reports.is_empty() {
            if let Some(r) = &out.report {
                write!(f, "\nerror at {r}")?;
            }
        } else {
            for (s, r) in out.layout.scenarios.iter().zip(&out.scenario_reports) {
                write!(f, "\nscenario {:?}: error at {r}", s.name)?;
            }
            if let Some(r) = &out.report {
                write!(f, "\nworst scenario: error at {r}")?;
            }
        }
        if let JobTarget::MaxError(target) = self.target
            && let Some(outcome) = out.max_error(target, self.cost)
        {
            write!(f, "\nmaximum error {target}%: {outcome}")?;
        }
        Ok(())
    }
}

//! The comparison study: every method at every R_t on the same prepared candidates and
//! evaluation points, each with its own placement time ([`study`], which `lpnn compare` and the
//! model card's quality table both call), and `lpnn compare`'s whole run ([`compare`]): the
//! study, a dense-bake sample sweep, the tables, plots and a picture of each layout, returned
//! as files for the caller to write.

use crate::backend::BakeBackend;
use crate::job::error::RunError;
use crate::job::level::Level;
use crate::job::level::warn_fell_back;
use crate::job::options::{BackendOptions, EvalOptions, LatticeOptions, SceneOptions};
use crate::job::plots::{self};
use crate::job::table::{self, Row, Table};
use crate::job::{
    BakeJob, BakeOutput, JobError, JobTarget, Prepared, SweepPoint, needs_of, place, prepare_lit,
    sample_sweep,
};
use crate::trace::Tracer;
use glam::DVec3;
use lpnn_core::candidates::ClassCounts;
use lpnn_core::eval::CostMode;
use lpnn_core::placement::{MIN_PROBES, PlacementMethod};
use lpnn_core::progress::Progress;
use lpnn_core::select::keep_count;
use std::path::PathBuf;

/// How an R_t becomes a method's target in a study.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Budgets {
    /// The R_t itself: a count under [`MIN_PROBES`] is an error (`lpnn compare`).
    Rt,
    /// The R_t's count, raised to [`MIN_PROBES`] (the quality table's small levels).
    AtLeastMinProbes,
}

/// One method at one R_t of a study, with its layout.
pub struct Placed<'m> {
    pub method: &'m dyn PlacementMethod,
    /// The method's place in the study's list.
    pub index: usize,
    pub rt: f64,
    pub row: Row,
    pub output: BakeOutput,
}

/// A study: methods, R_t values and how they become targets, the cost error-driven methods
/// minimise, the seed, and the shared bake's seconds (added to each row's total).
pub struct Study<'a, 'm> {
    pub methods: &'a [&'m dyn PlacementMethod],
    pub rts: &'a [f64],
    pub budgets: Budgets,
    pub cost: CostMode,
    pub seed: u64,
    pub bake_s: f64,
}

/// Places every method of `s` at every R_t on `p` (a method that keeps every candidate once,
/// at R_t 0), measures each at `p`'s evaluation points, and hands each result to `each` in
/// method order, then R_t order.
pub fn study<'m>(
    tracer: &Tracer,
    p: &Prepared,
    s: &Study<'_, 'm>,
    mut each: impl FnMut(Placed<'m>) -> Result<(), JobError>,
) -> Result<(), JobError> {
    let (rts, budgets, cost, seed, bake_s) = (s.rts, s.budgets, s.cost, s.seed, s.bake_s);
    let methods = s.methods;
    let n = p.positions.len();
    for (index, &m) in methods.iter().enumerate() {
        let these: &[f64] = if m.keeps_all() { &[0.0] } else { rts };
        for &rt in these {
            let target = match budgets {
                _ if m.keeps_all() => JobTarget::Rt(rt),
                Budgets::Rt => JobTarget::Rt(rt),
                Budgets::AtLeastMinProbes => JobTarget::Budget(keep_count(rt, n)?.max(MIN_PROBES)),
            };
            let output = place(tracer, p, m, target, cost, seed)?;
            let Some(r) = output.report.as_ref() else {
                return Err(JobError::NoEvalPoints);
            };
            let t = &output.layout.provenance.timings;
            let row = Row::new(
                m.name(),
                rt,
                (output.layout.probes.len(), keep_count(rt, n)?),
                output.placement.details.as_ref(),
                t.placement_s,
                bake_s + t.placement_s + t.tetrahedralize_s,
                r,
            );
            each(Placed {
                method: m,
                index,
                rt,
                row,
                output,
            })?;
        }
    }
    Ok(())
}

/// What `lpnn compare` varies besides the methods.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CompareSettings {
    pub rts: Vec<f64>,
    /// Dense bakes at these sample counts, each measured at the same EPs (empty: none).
    pub samples_sweep: Vec<u32>,
    /// PNG plots and pictures besides SVG (needs a font: [`plots::register_font`]).
    pub png: bool,
}

/// Everything `lpnn compare` takes besides the methods and the output folder.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "clap", derive(clap::Args))]
pub struct CompareOptions {
    #[cfg_attr(feature = "clap", command(flatten))]
    pub scene: SceneOptions,
    #[cfg_attr(feature = "clap", command(flatten))]
    pub backend: BackendOptions,
    #[cfg_attr(feature = "clap", command(flatten))]
    pub lattice: LatticeOptions,
    #[cfg_attr(feature = "clap", command(flatten))]
    pub eval: EvalOptions,
    /// R_t values, comma-separated (dense is run once, at 0).
    #[cfg_attr(
        feature = "clap",
        arg(
            long,
            value_delimiter = ',',
            default_value = "0.5,0.75,0.9",
            allow_hyphen_values = true
        )
    )]
    pub rt: Vec<f64>,
    /// Also bake the dense field at these sample counts and plot its error against its time.
    #[cfg_attr(feature = "clap", arg(long, value_delimiter = ',', value_parser = clap::value_parser!(u32).range(1..)))]
    pub samples_sweep: Vec<u32>,
    /// Greedy's objective: display (the headline), rgb, luminance or chrominance.
    #[cfg_attr(feature = "clap", arg(long, default_value = "display"))]
    pub cost: CostMode,
    /// Under `--scenarios`: how greedy and lpnn's polish fold the scenarios' costs, `mean`
    /// or `worst`.
    #[cfg_attr(feature = "clap", arg(long, default_value = "mean"))]
    pub scenario_cost: lpnn_core::placement::ScenarioCost,
    /// Greedy and lpnn's polish keep or drop lattice neighbours with a wall between them
    /// together (as `bake --lattice-twins`).
    #[cfg_attr(feature = "clap", arg(long))]
    pub lattice_twins: bool,
}

impl CompareOptions {
    /// The study's settings, each R_t checked; `png` where a font is installed.
    pub fn settings(&self, png: bool) -> Result<CompareSettings, RunError> {
        for &rt in &self.rt {
            lpnn_core::select::check_rt(rt).map_err(|source| RunError::Rt { rt, source })?;
        }
        Ok(CompareSettings {
            rts: self.rt.clone(),
            samples_sweep: self.samples_sweep.clone(),
            png,
        })
    }

    /// Loads the level, opens the backend and runs [`compare`].
    pub fn run(
        &self,
        methods: &[&dyn PlacementMethod],
        settings: &CompareSettings,
        progress: &Progress,
    ) -> Result<Compared, RunError> {
        let chain = self.lattice.chain(&self.scene)?;
        let eval = self.eval.settings(chain.radiance.samples, &self.scene)?;
        let level = self.scene.source()?.load(self.backend.backend, progress)?;
        let opened = level.open(self.backend.backend, progress)?;
        let job = BakeJob {
            eval,
            chain,
            cost: self.cost,
            seed: self.scene.seed,
            scenario_cost: self.scenario_cost,
            lattice_twins: self.lattice_twins,
            ..Default::default()
        };
        let done = compare(&level, opened.backend(), &job, methods, settings, progress)?;
        warn_fell_back(&opened, progress);
        Ok(done)
    }
}

/// A comparison: its rows, the sweep, and every file it makes, by path relative to the
/// output folder.
pub struct Compared {
    pub rows: Vec<Row>,
    pub sweep: Vec<SweepPoint>,
    pub counts: ClassCounts,
    pub bake_s: f64,
    pub files: Vec<(PathBuf, Vec<u8>)>,
    /// Layout pictures among the files.
    pub pictures: usize,
}

/// The layouts' pictures' folder, inside the output folder.
pub const PICTURES: &str = "layouts";

/// Every file [`compare`] makes, relative to the output folder (to check before any work).
pub fn file_names(methods: &[&dyn PlacementMethod], settings: &CompareSettings) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = ["compare.csv", "compare.md", "compare.json"]
        .iter()
        .map(PathBuf::from)
        .collect();
    files.extend(
        plots::plot_names(settings.png, !settings.samples_sweep.is_empty())
            .into_iter()
            .map(PathBuf::from),
    );
    for m in methods {
        let these: &[f64] = if m.keeps_all() { &[0.0] } else { &settings.rts };
        for rt in these {
            files.push(PathBuf::from(PICTURES).join(plots::picture_name(m.name(), *rt)));
        }
    }
    files
}

/// `lpnn compare` on `level`: one bake of what `methods` need, every method at every R_t of
/// `settings`, the sweep, tables, plots and pictures.
pub fn compare(
    level: &Level,
    backend: &dyn BakeBackend,
    job: &BakeJob,
    methods: &[&dyn PlacementMethod],
    settings: &CompareSettings,
    progress: &Progress,
) -> Result<Compared, RunError> {
    let job = BakeJob {
        evaluate: true,
        ..job.clone()
    };
    let tracers = level.tracers();
    let refs: Vec<&Tracer> = tracers.iter().collect();
    let tracer = level.tracer();
    let needs = needs_of(methods, JobTarget::Rt(0.5));
    let p = prepare_lit(
        &refs,
        &level.scenario_records(),
        backend,
        &job,
        needs,
        progress,
    )?;
    let names: Vec<String> = p.scenarios.iter().map(|(n, _)| n.clone()).collect();
    let bake_s = p.set.timings.classify_s
        + p.set.timings.radiance_s
        + p.set.timings.features_s
        + p.eval_points_s;
    let scene = &level.scene;
    let triangles: Vec<[DVec3; 3]> = scene
        .positions
        .iter()
        .map(|t| t.map(|q| scene.to_world(q)))
        .collect();
    let scene_name = scene.source.file_name().map_or_else(
        || scene.source.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    let mut rows = Vec::new();
    let mut files = Vec::new();
    let mut plot_error = None;
    let s = Study {
        methods,
        rts: &settings.rts,
        budgets: Budgets::Rt,
        cost: job.cost,
        seed: job.seed,
        bake_s,
    };
    // The reach region, where it is not the whole volume: its free candidates.
    let region: Vec<DVec3> = if p.chain.reach.is_volume() {
        Vec::new()
    } else {
        p.positions.clone()
    };
    study(&tracer, &p, &s, |placed| {
        let name = placed.method.name();
        let caption = format!(
            "{scene_name}: {name}, R_t {}, {} probes; display error {:.2}%",
            placed.rt,
            placed.output.layout.probes.len(),
            placed.row.display_percent
        );
        // Where light is read through walls: EPs with more than half their weight hidden.
        let leaking: Vec<DVec3> = p.eval.as_ref().map_or(Vec::new(), |e| {
            e.positions
                .iter()
                .zip(&placed.output.hidden)
                .filter(|(_, h)| lpnn_core::eval::Leaks::over_half(**h))
                .map(|(q, _)| *q)
                .collect()
        });
        match plots::top_down(
            &triangles,
            &region,
            &placed.output.layout,
            &leaking,
            settings.png.then_some(caption.as_str()),
        ) {
            Ok(picture) => files.push((
                PathBuf::from(PICTURES).join(plots::picture_name(name, placed.rt)),
                picture,
            )),
            Err(e) => plot_error = plot_error.take().or(Some(e)),
        }
        // Under scenarios the method's row is its worst scenario's; then one row per scenario.
        let extra: Vec<Row> = names
            .iter()
            .zip(&placed.output.scenario_reports)
            .map(|(sc, r)| placed.row.renamed(&format!("{name} @ {sc}"), r))
            .collect();
        rows.push(placed.row);
        rows.extend(extra);
        Ok(())
    })?;
    if let Some(e) = plot_error {
        return Err(e.into());
    }
    // Each method placed for one scenario alone, then used in every scenario: its worst
    // scenario's row ("greedy for day"), then one per scenario ("greedy for day @ night").
    for (k, alone_name) in names.iter().enumerate() {
        let alone = p.alone(k);
        study(&tracer, &alone, &s, |placed| {
            let name = format!("{} for {alone_name}", placed.method.name());
            let reports =
                p.measure_in_scenarios(&tracer, &placed.output.placement.kept, job.seed)?;
            let worst =
                crate::job::worst_report(&reports, job.cost).ok_or(JobError::NoEvalPoints)?;
            rows.push(placed.row.renamed(&name, &worst));
            for (sc, r) in names.iter().zip(&reports) {
                rows.push(placed.row.renamed(&format!("{name} @ {sc}"), r));
            }
            Ok(())
        })?;
    }
    let pictures = files.len();
    let sweep = sample_sweep(&tracer, backend, &p, &settings.samples_sweep, job.seed)?;
    files.push(("compare.csv".into(), table::csv(&rows).into_bytes()));
    files.push(("compare.md".into(), table::markdown(&rows).into_bytes()));
    let json = serde_json::json!({
        "scene": scene.source.display().to_string(),
        "candidates": p.set.counts,
        "eps": job.eval.eps,
        "bake_s": bake_s,
        "rows": rows,
        "samples_sweep": sweep,
    });
    files.push((
        "compare.json".into(),
        serde_json::to_vec_pretty(&json).expect("the comparison serialises"),
    ));
    // Under scenarios the plots show each method's worst scenario (the per-scenario rows are
    // in the tables).
    let plotted: Vec<Row> = rows
        .iter()
        .filter(|r| !r.method.contains(" @ "))
        .cloned()
        .collect();
    let mut drawn = plots::plots(&plotted, settings.png, &scene_name)?;
    if !sweep.is_empty() {
        let noise = p
            .eval
            .as_ref()
            .map_or(0.0, |e| e.noise_floor().display_percent);
        drawn.extend(plots::sweep_plot(&sweep, noise, settings.png, &scene_name)?);
    }
    files.extend(drawn.into_iter().map(|(n, b)| (PathBuf::from(n), b)));
    Ok(Compared {
        rows,
        sweep,
        counts: p.set.counts,
        bake_s,
        files,
        pictures,
    })
}

impl std::fmt::Display for Compared {
    /// The table, then a line per dense bake of the sweep.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", Table(&self.rows))?;
        for r in &self.sweep {
            writeln!(
                f,
                "dense bake at {} samples: {:.2} s, relative RMSE {:.4}",
                r.samples, r.bake_s, r.relative_rmse
            )?;
        }
        Ok(())
    }
}

//! `lpnn-dataset quality`: the model card's quality table. Every method at equal budget (the
//! R_t count of the free candidates) on the dataset's held-out test levels (or, with `--split
//! validation`, its validation levels; regenerated from their seeds) and on the shared scenes,
//! measured at the same independent evaluation points
//! with every metric of `lpnn_core::eval`, with each method's own time. Greedy is driven by its
//! own EPs, as in `lpnn bake`. The methods: uniform, random, greedy, lpnn (as `lpnn bake`
//! places: spread selection, then the polish), lpnn without the polish (`--no-polish`), lpnn
//! with the paper's top-k and no polish, and with `--teacher-spread` the teacher's
//! own order behind the spread selection (what a perfect imitation of greedy's ranks would give
//! behind that selection). Per group and R_t the table also has the noise floor (the metrics
//! between the references and their re-bake) and, for lpnn against the better baseline, a
//! seeded bootstrap interval over the levels: how far the bar's ratio could move with another
//! draw of levels.

use crate::{RT_LEVELS, bake_level, chain, read_manifest};
use anyhow::{Context, Result};
use lpnn_bake::backend::CpuBackend;
use lpnn_bake::bvh::SceneBvh;
use lpnn_bake::io::write_atomic;
use lpnn_bake::job::compare::{Budgets, Study, study};
use lpnn_bake::job::eval_points::EvalSettings;
use lpnn_bake::job::{BakeJob, Prepared, lattice_eval_points, prepare};
use lpnn_bake::trace::radiance::Tracer;
use lpnn_bake::trace::sky::Sky;
use lpnn_core::candidates::Density;
use lpnn_core::eval::CostMode;
use lpnn_core::placement::greedy::Greedy;
use lpnn_core::placement::{
    Needs, Placement, PlacementError, PlacementInput, PlacementMethod, Target, finish,
};
use lpnn_core::progress::Progress;
use lpnn_core::select::SelectRule;
use lpnn_score::MethodSpec;
use serde::Serialize;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct QualityArgs {
    /// The dataset (its manifest names the test levels).
    #[arg(long)]
    data: PathBuf,
    /// The model to measure (default: the built-in one).
    #[arg(long)]
    model: Option<PathBuf>,
    /// The shared scenes' folder (each .glb and .gltf in it is measured).
    #[arg(long)]
    scenes: Option<PathBuf>,
    /// Output: a Markdown table and a JSON file beside it.
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    baking: crate::Baking,
    /// Only the first N levels of the split.
    #[arg(long)]
    max_levels: Option<usize>,
    /// Which held-out levels: `test` (the model card's) or `validation` (for choosing between
    /// variants without looking at the test levels).
    #[arg(long, default_value = "test", value_parser = ["test", "validation"])]
    split: String,
    /// Also measure the teacher's own order through the spread selection (`greedy spread`):
    /// the best a perfect imitation of greedy's ranks could do behind that selection.
    #[arg(long)]
    teacher_spread: bool,
    /// Directions of the measuring EPs' references (default: 4x --samples). The EPs that drive
    /// greedy keep 4x --samples whatever this says, as `lpnn-dataset generate` bakes them, so
    /// that only the measurement changes.
    #[arg(long)]
    ref_samples: Option<u32>,
}

/// Greedy run down to 4 probes, its order of importance taken as scores, kept by
/// [`lpnn_core::select::select_spread`]: what the spread selection makes of the teacher's ranks.
struct TeacherSpread;

impl PlacementMethod for TeacherSpread {
    fn name(&self) -> &str {
        "greedy spread"
    }
    fn needs(&self) -> Needs {
        Greedy.needs()
    }
    fn min_probes(&self) -> usize {
        Greedy.min_probes()
    }
    fn place(&self, input: &PlacementInput, target: Target) -> Result<Placement, PlacementError> {
        let t0 = std::time::Instant::now();
        let full = Greedy.place(input, Target::Count(4))?;
        let mut scores = vec![0f32; input.positions.len()];
        for (k, i) in full.order.iter().enumerate() {
            scores[*i as usize] = k as f32;
        }
        let kept = lpnn_core::select::select_spread(&scores, input.positions, target.count());
        Ok(finish(kept, |i| scores[i as usize], t0))
    }
}

#[derive(Clone, Serialize)]
struct Cell {
    level: String,
    group: &'static str,
    method: String,
    rt: f64,
    probes: usize,
    /// The method's own time (milliseconds), apart from the bake.
    place_ms: f64,
    display: f64,
    vvp21: f64,
    vvp21_rgb: f64,
    rmse: f64,
    /// The noise floor: the same metrics between the reference and an independent re-bake of
    /// the evaluation points (no method can be told apart from noise below them).
    noise_display: f64,
    noise_vvp21: f64,
    noise_vvp21_rgb: f64,
    noise_rmse: f64,
}

/// A metric of a cell.
type Metric = fn(&Cell) -> f64;
/// A mean of a metric over some cells.
type MeanOf<'a> = &'a dyn Fn(&dyn Fn(&Cell) -> f64) -> f64;

const METRICS: [(&str, Metric); 4] = [
    ("display %", |c| c.display),
    ("VVP21 chr %", |c| c.vvp21),
    ("VVP21 RGB %", |c| c.vvp21_rgb),
    ("rel RMSE", |c| c.rmse),
];

/// The noise floor's values of [`METRICS`], in the same order.
const NOISE: [Metric; 4] = [
    |c| c.noise_display,
    |c| c.noise_vvp21,
    |c| c.noise_vvp21_rgb,
    |c| c.noise_rmse,
];

/// Every method at every R_t of [`RT_LEVELS`] on one level, through the study `lpnn compare`
/// runs (each count at least the 4 a layout needs), as cells of the table.
fn measure(
    name: &str,
    group: &'static str,
    tracer: &Tracer,
    p: &Prepared,
    methods: &[(&str, Box<dyn PlacementMethod>)],
    seed: u64,
    out: &mut Vec<Cell>,
) -> Result<()> {
    let refs: Vec<&dyn PlacementMethod> = methods.iter().map(|(_, m)| m.as_ref()).collect();
    let first = out.len();
    let s = Study {
        methods: &refs,
        rts: &RT_LEVELS,
        budgets: Budgets::AtLeastMinProbes,
        cost: CostMode::Display,
        seed,
        bake_s: 0.0,
    };
    study(tracer, p, &s, |placed| {
        let Some(r) = placed.output.report.as_ref() else {
            return Err(lpnn_bake::job::JobError::NoEvalPoints);
        };
        out.push(Cell {
            level: name.to_string(),
            group,
            method: methods[placed.index].0.to_string(),
            rt: placed.rt,
            probes: placed.output.layout.probes.len(),
            place_ms: 1e3 * placed.output.placement.seconds,
            display: r.layout.display_percent,
            vvp21: r.layout.vvp21_percent,
            vvp21_rgb: r.layout.vvp21_rgb_percent,
            rmse: r.layout.relative_rmse,
            noise_display: r.noise_floor.display_percent,
            noise_vvp21: r.noise_floor.vvp21_percent,
            noise_vvp21_rgb: r.noise_floor.vvp21_rgb_percent,
            noise_rmse: r.noise_floor.relative_rmse,
        });
        Ok(())
    })
    .with_context(|| name.to_string())?;
    // The table lists a level's cells R_t by R_t (the study goes method by method).
    let rank = |c: &Cell| RT_LEVELS.iter().position(|r| *r == c.rt);
    out[first..].sort_by_key(rank);
    Ok(())
}

const NEEDS: Needs = Needs {
    eval_points: true,
    features: true,
    triangles: false,
};

/// The job's candidates and driving EPs, and measuring EPs (the job's seed) whose references
/// take `ref_samples` directions.
fn prepare_measured(tracer: &Tracer, job: &BakeJob, ref_samples: u32) -> Result<Prepared<'static>> {
    let unmeasured = BakeJob {
        evaluate: false,
        ..job.clone()
    };
    let mut p = prepare(tracer, &CpuBackend, &unmeasured, NEEDS, &Progress::quiet())?;
    let settings = EvalSettings {
        ref_samples,
        ..job.eval
    };
    p.eval = Some(lattice_eval_points(
        &[tracer],
        &CpuBackend,
        &p.set,
        &p.chain,
        &settings,
        job.seed,
        &Progress::quiet(),
    )?);
    Ok(p)
}

pub fn run(a: QualityArgs) -> Result<()> {
    let manifest = read_manifest(&a.data)?;
    let ref_samples = a.ref_samples.unwrap_or(4 * a.baking.samples).max(1);
    let threads = rayon::current_num_threads();
    let mut names = vec![
        "uniform",
        "random",
        "greedy",
        "lpnn",
        "lpnn --no-polish",
        "lpnn top-k",
    ];
    let mut methods: Vec<(&str, Box<dyn PlacementMethod>)> = Vec::new();
    for (label, spec) in names.iter().copied().zip([
        MethodSpec::Uniform,
        MethodSpec::Random,
        MethodSpec::Greedy,
        MethodSpec::Lpnn {
            model: a.model.clone(),
            rule: SelectRule::Spread,
            polish: true,
            pool: Default::default(),
        },
        MethodSpec::Lpnn {
            model: a.model.clone(),
            rule: SelectRule::Spread,
            polish: false,
            pool: Default::default(),
        },
        MethodSpec::Lpnn {
            model: a.model.clone(),
            rule: SelectRule::Top,
            polish: false,
            pool: Default::default(),
        },
    ]) {
        methods.push((label, spec.build(threads)?));
    }
    if a.teacher_spread {
        names.push("greedy spread");
        methods.push(("greedy spread", Box::new(TeacherSpread)));
    }
    let mut cells = Vec::new();
    let tests: Vec<&serde_json::Value> = manifest["level_entries"]
        .as_array()
        .context("manifest: no level_entries")?
        .iter()
        .filter(|e| e["split"] == a.split.as_str())
        .take(a.max_levels.unwrap_or(usize::MAX))
        .collect();
    for e in &tests {
        let seed = e["seed"].as_u64().context("manifest: level seed")?;
        let b = bake_level(seed)?;
        let j = a
            .baking
            .job(chain(b.spacing, a.baking.samples, seed), seed, true);
        let tracer = Tracer::new(&b.scene, &b.bvh, &b.sky);
        let p = prepare_measured(&tracer, &j, ref_samples)?;
        let name = format!("level {} ({})", e["index"], b.level.kind.name());
        let group = if a.split == "test" {
            "test levels"
        } else {
            "validation levels"
        };
        measure(&name, group, &tracer, &p, &methods, seed, &mut cells)?;
        eprintln!("{name}: {} free candidates", p.positions.len());
    }
    if let Some(dir) = &a.scenes {
        let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
            .with_context(|| format!("{}: cannot list", dir.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .flat_map(|p| {
                if p.is_dir() {
                    std::fs::read_dir(&p)
                        .into_iter()
                        .flatten()
                        .filter_map(|e| e.ok().map(|e| e.path()))
                        .collect::<Vec<_>>()
                } else {
                    vec![p]
                }
            })
            .filter(|p| p.extension().is_some_and(|x| x == "glb" || x == "gltf"))
            .collect();
        files.sort();
        for f in files {
            let scene = lpnn_bake::scene::import::load(&f)?;
            let bvh = SceneBvh::build(&scene);
            let mut c = chain(1.0, a.baking.samples, 0);
            c.density = Density::Resolution(12);
            let j = a.baking.job(c, 0, true);
            let tracer = Tracer::new(&scene, &bvh, &Sky::None);
            let p = prepare_measured(&tracer, &j, ref_samples)?;
            let name = f.file_name().unwrap().to_string_lossy().into_owned();
            measure(&name, "shared scenes", &tracer, &p, &methods, 0, &mut cells)?;
            eprintln!("{name}: {} free candidates", p.positions.len());
        }
    }
    let (summary, levels) = table(&cells, &names);
    print!("{summary}");
    write_atomic(&a.out, format!("{summary}{levels}").as_bytes())?;
    let name = a
        .out
        .file_stem()
        .map_or("quality".into(), |s| s.to_string_lossy().into_owned());
    write_atomic(
        &a.out.with_file_name(format!("{name}_summary.md")),
        summary.as_bytes(),
    )?;
    write_atomic(
        &a.out.with_extension("json"),
        &serde_json::to_vec_pretty(&serde_json::json!({
            "model": a.model.as_ref().map_or("built in".to_string(), |m| m.display().to_string()),
            "samples": a.baking.samples,
            "eps": a.baking.eps,
            "cells": cells,
        }))?,
    )?;
    Ok(())
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let v: Vec<f64> = v.collect();
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// Resamples of [`bootstrap_interval`].
const RESAMPLES: usize = 2000;

/// The 5th and 95th percentiles, over [`RESAMPLES`] resamples of the levels with replacement
/// (seeded: the same cells give the same interval), of `mean(lpnn) / min(mean(uniform),
/// mean(random))` for metric `f`: how far the bar's ratio could move with another draw of
/// levels. The three slices hold one cell per level, in the same order.
fn bootstrap_interval(
    lpnn: &[&Cell],
    uniform: &[&Cell],
    random: &[&Cell],
    f: Metric,
) -> (f64, f64) {
    use rand::Rng;
    let n = lpnn.len();
    if n == 0 || uniform.len() != n || random.len() != n {
        return (f64::NAN, f64::NAN);
    }
    let mut rng = lpnn_core::rng::stream(0, lpnn_core::rng::stage::EVAL, n as u64);
    let mut ratios: Vec<f64> = (0..RESAMPLES)
        .map(|_| {
            let (mut l, mut u, mut r) = (0.0, 0.0, 0.0);
            for _ in 0..n {
                let k = rng.random_range(0..n);
                l += f(lpnn[k]);
                u += f(uniform[k]);
                r += f(random[k]);
            }
            l / u.min(r)
        })
        .collect();
    ratios.sort_by(f64::total_cmp);
    (
        ratios[RESAMPLES / 20],
        ratios[RESAMPLES - 1 - RESAMPLES / 20],
    )
}

/// Markdown: per group and R_t, each method's mean of every metric over the levels and the
/// ratios the bars are set on (the summary), then every level's row.
fn table(cells: &[Cell], names: &[&str]) -> (String, String) {
    let mut s = String::new();
    for group in ["test levels", "validation levels", "shared scenes"] {
        let g: Vec<&Cell> = cells.iter().filter(|c| c.group == group).collect();
        if g.is_empty() {
            continue;
        }
        let levels = {
            let mut l: Vec<&str> = g.iter().map(|c| c.level.as_str()).collect();
            l.dedup();
            l.len()
        };
        s.push_str(&format!(
            "\n**{group} ({levels})**, mean over the levels at equal budget:\n\n| R_t | method | probes | place ms | {} |\n|---|---|---|---|{}\n",
            METRICS.map(|m| m.0).join(" | "),
            "---|".repeat(METRICS.len())
        ));
        for rt in RT_LEVELS {
            let at = |m: &str| -> Vec<&Cell> {
                g.iter()
                    .filter(|c| c.rt == rt && c.method == m)
                    .copied()
                    .collect()
            };
            for m in names {
                let c = at(m);
                s.push_str(&format!(
                    "| {rt} | {m} | {:.0} | {:.1} | {} |\n",
                    mean(c.iter().map(|c| c.probes as f64)),
                    mean(c.iter().map(|c| c.place_ms)),
                    METRICS
                        .map(|(_, f)| format!("{:.4}", mean(c.iter().map(|c| f(c)))))
                        .join(" | ")
                ));
            }
            // The floor is the same for every method (one re-bake per level): uniform's cells.
            let u = at("uniform");
            s.push_str(&format!(
                "| {rt} | noise floor (re-baked references) | | | {} |\n",
                NOISE
                    .map(|f| format!("{:.4}", mean(u.iter().map(|c| f(c)))))
                    .join(" | ")
            ));
            let ratio = |a: &str, b: MeanOf| {
                METRICS
                    .map(|(_, f)| {
                        let num = mean(at(a).iter().map(|c| f(c)));
                        format!("{:.2}", num / b(&|c: &Cell| f(c)))
                    })
                    .join(" | ")
            };
            let greedy = |f: &dyn Fn(&Cell) -> f64| mean(at("greedy").iter().map(|c| f(c)));
            let best_base = |f: &dyn Fn(&Cell) -> f64| {
                mean(at("uniform").iter().map(|c| f(c)))
                    .min(mean(at("random").iter().map(|c| f(c))))
            };
            for m in ["lpnn", "lpnn --no-polish"] {
                if !names.contains(&m) {
                    continue;
                }
                s.push_str(&format!(
                    "| {rt} | {m} / greedy (bar 1.15) | | | {} |\n",
                    ratio(m, &greedy)
                ));
                s.push_str(&format!(
                    "| {rt} | {m} / better of uniform, random (bar 0.90) | | | {} |\n",
                    ratio(m, &best_base)
                ));
                if m == "lpnn" {
                    let (l, r) = (at("lpnn"), at("random"));
                    let intervals = METRICS.map(|(_, f)| {
                        let (lo, hi) = bootstrap_interval(&l, &u, &r, f);
                        format!("{lo:.2}–{hi:.2}")
                    });
                    s.push_str(&format!(
                        "| {rt} | lpnn / better of uniform, random: 90% interval over levels | | | {} |\n",
                        intervals.join(" | ")
                    ));
                }
            }
            s.push_str(&format!(
                "| {rt} | greedy / better of uniform, random | | | {} |\n",
                ratio("greedy", &best_base)
            ));
        }
    }
    let summary = std::mem::take(&mut s);
    s.push_str("\n### every level\n\n| level | R_t | method | probes | display % | VVP21 chr % | VVP21 RGB % | rel RMSE | noise display % | noise chr % |\n|---|---|---|---|---|---|---|---|---|---|\n");
    for c in cells {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {:.3} | {:.3} | {:.3} | {:.4} | {:.3} | {:.3} |\n",
            c.level,
            c.rt,
            c.method,
            c.probes,
            c.display,
            c.vvp21,
            c.vvp21_rgb,
            c.rmse,
            c.noise_display,
            c.noise_vvp21
        ));
    }
    (summary, s)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cell(method: &str, display: f64) -> Cell {
        Cell {
            level: String::new(),
            group: "test levels",
            method: method.to_string(),
            rt: 0.5,
            probes: 0,
            place_ms: 0.0,
            display,
            vvp21: 0.0,
            vvp21_rgb: 0.0,
            rmse: 0.0,
            noise_display: 0.0,
            noise_vvp21: 0.0,
            noise_vvp21_rgb: 0.0,
            noise_rmse: 0.0,
        }
    }

    fn cells(method: &str, v: &[f64]) -> Vec<Cell> {
        v.iter().map(|x| cell(method, *x)).collect()
    }

    fn refs(v: &[Cell]) -> Vec<&Cell> {
        v.iter().collect()
    }

    #[test]
    fn the_interval_brackets_the_ratio_narrows_when_levels_agree_and_is_seeded() {
        let display: Metric = |c| c.display;
        // Levels that disagree: lpnn beats uniform by 1 to 4 on five and loses on one.
        let l = cells("lpnn", &[8.0, 9.0, 12.0, 7.0, 10.0, 6.0]);
        let u = cells("uniform", &[10.0, 10.0, 10.0, 10.0, 10.0, 10.0]);
        let r = cells("random", &[11.0, 12.0, 11.0, 13.0, 12.0, 11.0]);
        let (lo, hi) = bootstrap_interval(&refs(&l), &refs(&u), &refs(&r), display);
        let point = 52.0 / 60.0;
        assert!(lo < point && point < hi, "{lo} {point} {hi}");
        assert!(hi - lo > 0.05, "{lo} {hi}");
        assert_eq!(
            bootstrap_interval(&refs(&l), &refs(&u), &refs(&r), display),
            (lo, hi)
        );
        // Every level the same: every resample gives the same ratio.
        let same = cells("lpnn", &[8.0; 6]);
        let (a, b) = bootstrap_interval(&refs(&same), &refs(&u), &refs(&r), display);
        assert!(
            (a - 0.8).abs() < 1e-12 && (b - 0.8).abs() < 1e-12,
            "{a} {b}"
        );
        // Mismatched slices give no interval rather than a wrong one.
        assert!(
            bootstrap_interval(&refs(&l[..3]), &refs(&u), &refs(&r), display)
                .0
                .is_nan()
        );
    }
}

//! `lpnn eval`: a layout's error at evaluation points, as the library reports it.

use crate::{BackendArgs, MAX_SAMPLES, SceneArgs, eval_settings};
use anyhow::{Context, Result};
use lpnn_bake::job::eval_points::EvalSettings;
use lpnn_core::progress::Progress;
use std::path::PathBuf;
use std::time::Instant;

#[derive(clap::Args)]
pub struct EvalArgs {
    #[command(flatten)]
    scene: SceneArgs,
    #[command(flatten)]
    backend: BackendArgs,
    /// The layout from `lpnn bake`, or a candidates file from `lpnn features` (its free
    /// candidates are the probes).
    #[arg(long)]
    layout: PathBuf,
    /// Evaluation points.
    #[arg(long, default_value_t = 256)]
    eps: usize,
    /// Directions of the reference bake (default: 4x the layout's).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=MAX_SAMPLES))]
    ref_samples: Option<u32>,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
}

pub fn run(a: EvalArgs, progress: Progress) -> Result<()> {
    let t0 = Instant::now();
    let level = a.scene.load(a.backend.choice(), &progress)?;
    let scene = &level.scene;
    let bounds = (
        scene.to_world(scene.bounds_min),
        scene.to_world(scene.bounds_max),
    );
    let layout = lpnn_bake::io::read_probes(&a.layout, bounds)?;
    for why in layout.mismatches(&a.scene.scene, bounds) {
        errln!(
            "warning: {}: {why}; is it this scene's layout?",
            a.layout.display()
        );
    }
    let settings = EvalSettings {
        bounces: a.scene.bounces.unwrap_or(layout.bounces),
        seed: a.scene.seed,
        ..eval_settings(a.eps, a.ref_samples, layout.samples, &a.scene)?
    };
    let backend = a.backend.open(&level)?;
    let tracer = lpnn_bake::trace::Tracer::new(scene, &level.bvh, &level.sky);
    let done =
        lpnn_bake::job::evaluate_probes(&tracer, backend.backend(), &layout, &settings, &progress)
            .map_err(crate::unlit_hint(&a.scene.scene))
            .with_context(|| format!("{} in {}", a.layout.display(), a.scene.scene.display()))?;
    crate::fell_back(&backend);
    match a.json {
        true => outln!(
            "{}",
            serde_json::to_string_pretty(&done.to_json(&a.layout, t0.elapsed().as_secs_f64()))?
        ),
        false => crate::streams::out(&done.to_string()),
    }
    errln!("eval took {:.2}s", t0.elapsed().as_secs_f64());
    Ok(())
}

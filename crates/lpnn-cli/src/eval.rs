//! `lpnn eval`: a layout's error at evaluation points, as the library reports it.

use anyhow::{Context, Result};
use lpnn_bake::job::eval_points::EvalSettings;
use lpnn_bake::job::options::{BackendOptions, EvalOptions, SceneOptions};
use lpnn_core::progress::Progress;
use std::path::PathBuf;
use std::time::Instant;

#[derive(clap::Args)]
pub struct EvalArgs {
    #[command(flatten)]
    scene: SceneOptions,
    #[command(flatten)]
    backend: BackendOptions,
    /// The layout from `lpnn bake`, or a candidates file from `lpnn features` (its free
    /// candidates are the probes).
    #[arg(long)]
    layout: PathBuf,
    #[command(flatten)]
    eval: EvalOptions,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
}

pub fn run(a: EvalArgs, progress: Progress) -> Result<()> {
    let t0 = Instant::now();
    let level = crate::load(&a.scene, a.backend.backend, &progress)?;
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
    let bounces = a.scene.bounces.unwrap_or(layout.bounces);
    let base = a.eval.settings(layout.samples, &a.scene)?;
    let settings = EvalSettings {
        bounces,
        seed: a.scene.seed,
        ..base
    };
    let backend = crate::open_backend(a.backend.backend, &level)?;
    let tracer = lpnn_bake::trace::Tracer::new(scene, &level.bvh, &level.sky);
    let done =
        lpnn_bake::job::evaluate_probes(&tracer, backend.backend(), &layout, &settings, &progress)
            .map_err(crate::unlit_hint(&a.scene.scene))
            .with_context(|| format!("{} in {}", a.layout.display(), a.scene.scene.display()))?;
    crate::fell_back(&backend);
    let seconds = t0.elapsed().as_secs_f64();
    match a.json {
        true => outln!(
            "{}",
            serde_json::to_string_pretty(&done.to_json(&a.layout, seconds))?
        ),
        false => crate::streams::out(&done.to_string()),
    }
    errln!("eval took {seconds:.2}s");
    Ok(())
}

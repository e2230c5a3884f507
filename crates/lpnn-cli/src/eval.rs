//! `lpnn eval`: a layout's error at evaluation points, as the library reports it.

use anyhow::{Context, Result};
use lpnn_bake::job::options::{BackendOptions, EvalOptions, SceneOptions};
use lpnn_core::progress::Progress;
use std::path::PathBuf;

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
    let t0 = std::time::Instant::now();
    let (scene, layout) = (&a.scene, &a.layout);
    let done = lpnn_bake::job::evaluate::evaluate_file(
        scene,
        a.backend.backend,
        layout,
        &a.eval,
        &progress,
    )
    .map_err(crate::unlit_hint(&scene.scene))
    .with_context(|| format!("{} in {}", layout.display(), scene.scene.display()))?;
    let seconds = t0.elapsed().as_secs_f64();
    match a.json {
        true => outln!(
            "{}",
            serde_json::to_string_pretty(&done.to_json(layout, seconds))?
        ),
        false => crate::streams::out(&done.to_string()),
    }
    errln!("eval took {seconds:.2}s");
    Ok(())
}

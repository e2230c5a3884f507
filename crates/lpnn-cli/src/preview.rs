//! `lpnn preview`: a small path-traced picture of the imported scene.

use anyhow::{Result, bail};
use lpnn_bake::backend::open::Choice;
use lpnn_bake::io::Outputs;
use lpnn_bake::job::options::SceneOptions;
use lpnn_bake::trace::preview::{PreviewOptions, render_png};
use lpnn_core::progress::Progress;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct PreviewArgs {
    #[command(flatten)]
    scene: SceneOptions,
    #[command(flatten)]
    picture: PreviewOptions,
    /// Output PNG.
    #[arg(long)]
    out: PathBuf,
}

pub fn run(a: PreviewArgs, progress: Progress) -> Result<()> {
    if !a
        .out
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("png"))
    {
        bail!(
            "{}: preview writes PNG; name the file .png",
            a.out.display()
        );
    }
    let settings = a
        .picture
        .settings(a.scene.bounces.unwrap_or(2), a.scene.seed);
    let mut outputs = Outputs::check(
        &a.scene.source()?.files_read(),
        std::slice::from_ref(&a.out),
        &[],
    )?;
    let level = crate::load(&a.scene, Choice::Cpu, &progress)?;
    outputs.set(&a.out, render_png(&level.tracer(), &settings, &progress)?)?;
    outputs.commit()?;
    errln!("wrote {}", a.out.display());
    Ok(())
}

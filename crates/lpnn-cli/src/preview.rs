//! `lpnn preview`: a small path-traced picture of the imported scene.

use anyhow::{Result, bail};
use lpnn_bake::io::Outputs;
use lpnn_bake::job::options::SceneOptions;
use lpnn_bake::trace::preview::{PreviewSettings, render_png};
use lpnn_core::progress::Progress;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct PreviewArgs {
    #[command(flatten)]
    scene: SceneOptions,
    /// Image width in pixels (1 to 8192).
    #[arg(long, default_value_t = 320, value_parser = clap::value_parser!(u32).range(1..=8192))]
    width: u32,
    /// Image height in pixels (1 to 8192).
    #[arg(long, default_value_t = 240, value_parser = clap::value_parser!(u32).range(1..=8192))]
    height: u32,
    /// Paths per pixel (1 to 65536; width × height × spp at most 2^30 paths).
    #[arg(long, default_value_t = 16, value_parser = clap::value_parser!(u32).range(1..=65536))]
    spp: u32,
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
    let (bounces, seed) = (a.scene.bounces.unwrap_or(2), a.scene.seed);
    let settings = PreviewSettings {
        width: a.width,
        height: a.height,
        spp: a.spp,
        bounces,
        seed,
    };
    let mut outputs = Outputs::check(
        &a.scene.source()?.files_read(),
        std::slice::from_ref(&a.out),
        &[],
    )?;
    let level = crate::load(&a.scene, lpnn_bake::backend::open::Choice::Cpu, &progress)?;
    let tracer = lpnn_bake::trace::Tracer::new(&level.scene, &level.bvh, &level.sky);
    outputs.set(&a.out, render_png(&tracer, &settings, &progress)?)?;
    outputs.commit()?;
    errln!("wrote {}", a.out.display());
    Ok(())
}

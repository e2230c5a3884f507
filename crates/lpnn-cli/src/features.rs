//! `lpnn features`: every candidate's SH and features, as JSON and .npy.

use anyhow::Result;
use lpnn_bake::io::{Outputs, candidates_files};
use lpnn_bake::job::options::{BackendOptions, LatticeOptions, SceneOptions};
use lpnn_core::progress::Progress;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct FeaturesArgs {
    #[command(flatten)]
    scene: SceneOptions,
    #[command(flatten)]
    backend: BackendOptions,
    #[command(flatten)]
    lattice: LatticeOptions,
    /// Output JSON; the feature matrix goes beside it with the extension .npy.
    #[arg(long)]
    out: PathBuf,
}

pub fn run(a: FeaturesArgs, progress: Progress) -> Result<()> {
    let npy = a.out.with_extension("npy");
    let files = [a.out.clone(), npy.clone()];
    let mut outputs = Outputs::check(&a.scene.source()?.files_read(), &files, &[])?;
    let done = lpnn_bake::job::features::run(&a.scene, a.backend.backend, &a.lattice, &progress);
    let (done, settings) = done.map_err(crate::unlit_hint(&a.scene.scene))?;
    let name = npy.file_name().map(|n| n.to_string_lossy().into_owned());
    let (json, matrix) = candidates_files(&done.set, &settings, &a.scene.scene, name.as_deref());
    outputs.set(&npy, matrix)?;
    outputs.set(&a.out, json)?;
    outputs.commit()?;
    errln!("{done}; wrote {} and {}", a.out.display(), npy.display());
    Ok(())
}

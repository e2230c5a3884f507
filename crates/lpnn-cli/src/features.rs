//! `lpnn features`: every candidate's SH and features, as JSON and .npy.

use crate::{BackendArgs, LatticeArgs, SceneArgs, chain_settings};
use anyhow::Result;
use lpnn_bake::io::{Outputs, candidates_files};
use lpnn_core::progress::Progress;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct FeaturesArgs {
    #[command(flatten)]
    scene: SceneArgs,
    #[command(flatten)]
    backend: BackendArgs,
    #[command(flatten)]
    lattice: LatticeArgs,
    /// Output JSON; the feature matrix goes beside it with the extension .npy.
    #[arg(long)]
    out: PathBuf,
}

pub fn run(a: FeaturesArgs, progress: Progress) -> Result<()> {
    let npy_path = a.out.with_extension("npy");
    let settings = chain_settings(&a.lattice, &a.scene)?;
    let files = [a.out.clone(), npy_path.clone()];
    let mut outputs = Outputs::check(&a.scene.source()?.files_read(), &files, &[])?;
    let level = a.scene.load(a.backend.choice(), &progress)?;
    let backend = a.backend.open(&level)?;
    let done =
        lpnn_bake::job::features::bake_features(&level, backend.backend(), &settings, &progress)
            .map_err(crate::unlit_hint(&a.scene.scene))?;
    crate::fell_back(&backend);
    let npy_name = npy_path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned());
    let (json, npy) = candidates_files(&done.set, &settings, &a.scene.scene, npy_name.as_deref());
    outputs.set(&npy_path, npy)?;
    outputs.set(&a.out, json)?;
    outputs.commit()?;
    errln!(
        "{done}; wrote {} and {}",
        a.out.display(),
        npy_path.display()
    );
    Ok(())
}

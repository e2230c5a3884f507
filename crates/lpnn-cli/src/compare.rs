//! `lpnn compare`: the library's comparison, its files written together at the end.

use anyhow::{Context, Result};
use lpnn_bake::io::Outputs;
use lpnn_bake::job::compare::{CompareOptions, PICTURES, file_names};
use lpnn_core::placement::PlacementMethod;
use lpnn_core::progress::Progress;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct CompareArgs {
    #[command(flatten)]
    options: CompareOptions,
    #[command(flatten)]
    methods: lpnn_score::MethodSetOptions,
    /// Folder for compare.csv, compare.json, the plots and the layout pictures.
    #[arg(long, default_value = "compare")]
    out_dir: PathBuf,
}

pub fn run(a: CompareArgs, progress: Progress) -> Result<()> {
    let methods = a
        .methods
        .build(rayon::current_num_threads())
        .context("--methods")?;
    let refs: Vec<&dyn PlacementMethod> = methods.iter().map(|m| m.as_ref()).collect();
    // Text in PNG pictures needs a font (SVG does not).
    let settings = a.options.settings(lpnn_bake::job::plots::register_font())?;
    let files: Vec<PathBuf> = file_names(&refs, &settings)
        .iter()
        .map(|f| a.out_dir.join(f))
        .collect();
    let folders = [a.out_dir.clone(), a.out_dir.join(PICTURES)];
    let mut outputs = Outputs::check(&a.options.scene.source()?.files_read(), &files, &folders)?;
    let done = a.options.run(&refs, &settings, &progress);
    let done = done.map_err(crate::unlit_hint(&a.options.scene.scene))?;
    crate::streams::out(&done.to_string());
    for (name, bytes) in done.files {
        outputs.set(&a.out_dir.join(name), bytes)?;
    }
    outputs.commit()?;
    if !settings.png {
        errln!(
            "no DejaVu Sans font found: plots are written as SVG only (scripts/setup.sh installs fonts-dejavu-core)"
        );
    }
    let (dir, plots, n) = (
        a.out_dir.display(),
        files.len() - done.pictures - 3,
        done.pictures,
    );
    errln!(
        "wrote {dir}/compare.csv, compare.json, {plots} plots and {n} layout pictures in {dir}/{PICTURES}"
    );
    Ok(())
}

//! `lpnn bake`: the main job, through the library's [`lpnn_bake::Bake`].

use anyhow::Result;
use lpnn_bake::io::{LayoutFiles, LayoutFilesError};
use lpnn_bake::job::options::BakeOptions;
use lpnn_core::progress::Progress;
use lpnn_score::MethodOptions;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct BakeArgs {
    #[command(flatten)]
    options: BakeOptions,
    #[command(flatten)]
    method: MethodOptions,
    /// The layout: binary glTF for .glb (its arrays as accessors, read by `eval` as JSON is),
    /// JSON otherwise.
    #[arg(long, default_value = "layout.json")]
    out: PathBuf,
    /// Also write the scene with the layout in `extras.lpnn` of its scene object (its arrays as
    /// accessors in the binary buffer): binary glTF for .glb, self-contained JSON glTF for .gltf.
    #[arg(long)]
    gltf_out: Option<PathBuf>,
}

pub fn run(a: BakeArgs, progress: Progress) -> Result<()> {
    // The method (and its model) before anything is baked: a bad model fails in a second.
    let spec = crate::method_spec(&a.method)?;
    let method = spec.build(rayon::current_num_threads())?;
    let source = a.options.scene.source()?;
    let inputs: Vec<PathBuf> = source
        .files_read()
        .into_iter()
        .chain(a.method.model)
        .collect();
    let files =
        LayoutFiles::check(&inputs, &a.out, a.gltf_out.as_deref()).map_err(|e| match e {
            LayoutFilesError::GltfName(_) => anyhow::Error::new(e).context("--gltf-out"),
            e => e.into(),
        })?;
    let b = lpnn_bake::Bake::from_options(&a.options)?.method(method);
    let run = b.observer(progress.observer()).run();
    let run = run.map_err(crate::unlit_hint(&source.scene))?;
    files.write(&run.output.layout, &source.scene, source.import)?;
    let also = a.gltf_out.map(|g| format!(" and {}", g.display()));
    errln!(
        "{run}\nwrote {}{}",
        a.out.display(),
        also.unwrap_or_default()
    );
    Ok(())
}

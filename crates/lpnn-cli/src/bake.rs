//! `lpnn bake`: the main job, through the library's [`lpnn_bake::Bake`].

use anyhow::{Context, Result};
use lpnn_bake::io::{GltfFormat, Outputs};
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
    /// The layout (JSON).
    #[arg(long, default_value = "layout.json")]
    out: PathBuf,
    /// Also write the scene with the layout in `extras.lpnn` of its scene object: binary glTF
    /// for .glb, self-contained JSON glTF for .gltf.
    #[arg(long)]
    gltf_out: Option<PathBuf>,
}

pub fn run(a: BakeArgs, progress: Progress) -> Result<()> {
    // The method (and its model) before anything is baked: a bad model fails in a second.
    let spec = a.method.spec().map_err(|e| match a.method.no_polish {
        true => anyhow::anyhow!("--no-polish: {e}"),
        false => anyhow::anyhow!("--model: {e}"),
    })?;
    let method = spec.build(rayon::current_num_threads())?;
    if let Some(t) = a.options.target.target() {
        lpnn_bake::job::check_method(method.as_ref(), t)?;
    }
    let source = a.options.scene.source()?;
    let inputs: Vec<PathBuf> = source
        .files_read()
        .into_iter()
        .chain(a.method.model)
        .collect();
    let files: Vec<PathBuf> = std::iter::once(a.out.clone())
        .chain(a.gltf_out.clone())
        .collect();
    let mut outputs = Outputs::check(&inputs, &files, &[])?;
    let b = lpnn_bake::Bake::from_options(&a.options)?;
    let format =
        match &a.gltf_out {
            Some(g) => Some(GltfFormat::from_path(g).with_context(|| {
                format!("--gltf-out {}: name a .glb or a .gltf file", g.display())
            })?),
            None => None,
        };
    let run = b.method(method).observer(progress.observer()).run();
    let run = run.map_err(crate::unlit_hint(&source.scene))?;
    let json = run.output.layout.to_json();
    if let (Some(g), Some(format)) = (&a.gltf_out, format) {
        let bytes = lpnn_bake::io::gltf_with_layout(&source.scene, &json, format, source.import)?;
        outputs.set(g, bytes)?;
    }
    outputs.set(&a.out, json)?;
    outputs.commit()?;
    let also = a.gltf_out.map(|g| format!(" and {}", g.display()));
    errln!(
        "{run}\nwrote {}{}",
        a.out.display(),
        also.unwrap_or_default()
    );
    Ok(())
}

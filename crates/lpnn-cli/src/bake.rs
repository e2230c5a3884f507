//! `lpnn bake`: the main job, through the library's [`lpnn_bake::Bake`].

use crate::{BackendArgs, LatticeArgs, MAX_SAMPLES, SceneArgs, chain_settings, eval_settings};
use anyhow::{Context, Result};
use lpnn_bake::io::{GltfFormat, Outputs};
use lpnn_bake::job::{BakeJob, JobTarget};
use lpnn_core::progress::Progress;
use lpnn_score::MethodSpec;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct BakeArgs {
    #[command(flatten)]
    scene: SceneArgs,
    #[command(flatten)]
    backend: BackendArgs,
    #[command(flatten)]
    lattice: LatticeArgs,
    /// Share of the free candidates to remove, in [0, 1): keeps round((1 - R_t) N) [default: 0.5].
    #[arg(long, conflicts_with_all = ["budget", "max_error"], allow_negative_numbers = true)]
    rt: Option<f64>,
    /// Exact number of probes to keep.
    #[arg(long, conflicts_with = "max_error")]
    budget: Option<usize>,
    /// Keep as few probes as hold the --cost error (display error by default) at or below this
    /// percentage at the driving evaluation points (lpnn and greedy).
    #[arg(long)]
    max_error: Option<f64>,
    #[command(flatten)]
    pub method: MethodArgs,
    /// The error greedy minimises and --max-error bounds: display (the headline), rgb,
    /// luminance or chrominance (VVP21's own weights, weak in grey scenes).
    #[arg(long, default_value = "display")]
    cost: lpnn_core::eval::CostMode,
    /// The layout (JSON).
    #[arg(long, default_value = "layout.json")]
    out: PathBuf,
    /// Also write the scene with the layout in `extras.lpnn` of its scene object: binary glTF
    /// for .glb, self-contained JSON glTF for .gltf.
    #[arg(long)]
    gltf_out: Option<PathBuf>,
    /// Skip the error at evaluation points (greedy needs them anyway).
    #[arg(long)]
    no_eval: bool,
    /// Evaluation points.
    #[arg(long, default_value_t = 256)]
    eps: usize,
    /// Directions of the reference bake at the evaluation points (EPs) (default: 4x --samples).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=MAX_SAMPLES))]
    ref_samples: Option<u32>,
}

#[derive(clap::Args)]
pub struct MethodArgs {
    /// Placement method: lpnn (the paper's network), greedy, uniform, random, geometric, dense.
    #[arg(long, default_value = "lpnn", value_parser = clap::builder::PossibleValuesParser::new(lpnn_score::METHODS))]
    method: String,
    /// The scoring model of lpnn (ONNX; default: the shipped models/lpnn.onnx, built in). The
    /// published prototype's model runs too, on its raw-feature convention.
    #[arg(long)]
    model: Option<PathBuf>,
    /// How lpnn keeps probes from its scores: spread (score order, neighbours suppressed, so
    /// that every region keeps probes) or top (the paper's plain top-k).
    #[arg(long, default_value = "spread")]
    select: lpnn_core::select::SelectRule,
    /// lpnn only: leave out the polish. By default lpnn's selection keeps a larger pool by the
    /// scores and decimates it greedily to the budget, with the free candidates as evaluation
    /// points (within a few percent of greedy's error); without it, the scores and the
    /// selection alone.
    #[arg(long)]
    no_polish: bool,
}

pub fn run(a: BakeArgs, progress: Progress) -> Result<()> {
    // The method (and its model) before anything is baked: a bad model fails in a second.
    let m = &a.method;
    let mut spec = MethodSpec::parse(&m.method, m.model.clone(), m.select)
        .map_err(|e| anyhow::anyhow!("--model: {e}"))?;
    if m.no_polish {
        spec = spec
            .with_polish(false)
            .map_err(|e| anyhow::anyhow!("--no-polish: {e}"))?;
    }
    let method = spec.build(rayon::current_num_threads())?;
    let target = match (a.rt, a.budget, a.max_error) {
        (Some(rt), _, _) => Some(JobTarget::Rt(rt)),
        (_, Some(b), _) => Some(JobTarget::Budget(b)),
        (_, _, e) => e.map(JobTarget::MaxError),
    };
    if let Some(t) = target {
        lpnn_bake::job::check_method(method.as_ref(), t)?;
    }
    let source = a.scene.source()?;
    let mut inputs = source.files_read();
    inputs.extend(m.model.clone());
    let files: Vec<PathBuf> = std::iter::once(a.out.clone())
        .chain(a.gltf_out.clone())
        .collect();
    let mut outputs = Outputs::check(&inputs, &files, &[])?;
    let chain = chain_settings(&a.lattice, &a.scene)?;
    let eval = eval_settings(a.eps, a.ref_samples, chain.radiance.samples, &a.scene)?;
    let gltf_format = match &a.gltf_out {
        Some(g) => Some(GltfFormat::from_path(g).with_context(|| {
            format!(
                "--gltf-out {}: name a .glb (binary glTF) or a .gltf (JSON glTF) file",
                g.display()
            )
        })?),
        None => None,
    };
    let mut b = lpnn_bake::Bake::new(&a.scene.scene)
        .source(source.clone())
        .backend(a.backend.choice())
        .method(method)
        .ref_samples(eval.ref_samples)
        .observer(progress.observer());
    b.job = BakeJob {
        eval,
        chain,
        evaluate: !a.no_eval,
        cost: a.cost,
        seed: a.scene.seed,
        ..b.job
    };
    if let Some(t) = target {
        b = b.target(t);
    }
    let run = b.run().map_err(crate::unlit_hint(&a.scene.scene))?;
    let json = run.output.layout.to_json();
    if let (Some(g), Some(format)) = (&a.gltf_out, gltf_format) {
        let bytes = lpnn_bake::io::gltf_with_layout(&a.scene.scene, &json, format, source.import)?;
        outputs.set(g, bytes)?;
    }
    outputs.set(&a.out, json)?;
    outputs.commit()?;
    errln!("{run}");
    let also = a.gltf_out.as_ref().map(|g| format!(" and {}", g.display()));
    errln!("wrote {}{}", a.out.display(), also.unwrap_or_default());
    Ok(())
}

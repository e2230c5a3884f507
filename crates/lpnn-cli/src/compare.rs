//! `lpnn compare`: the library's comparison study, its files written together at the end.

use anyhow::{Context, Result};
use lpnn_bake::io::Outputs;
use lpnn_bake::job::BakeJob;
use lpnn_bake::job::compare::{CompareSettings, PICTURES, compare, file_names};
use lpnn_bake::job::options::{BackendOptions, EvalOptions, LatticeOptions, SceneOptions};
use lpnn_core::placement::PlacementMethod;
use lpnn_core::progress::Progress;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct CompareArgs {
    #[command(flatten)]
    scene: SceneOptions,
    #[command(flatten)]
    backend: BackendOptions,
    #[command(flatten)]
    lattice: LatticeOptions,
    #[command(flatten)]
    eval: EvalOptions,
    /// Methods, comma-separated.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "dense,uniform,random,geometric,greedy,lpnn"
    )]
    methods: Vec<String>,
    /// Also place with this model as a second scorer (for example the published prototype's
    /// lightprobe_model.onnx), in its own rows.
    #[arg(long)]
    model: Option<PathBuf>,
    /// Selection rule of the lpnn rows: spread or top.
    #[arg(long, default_value = "spread")]
    select: lpnn_core::select::SelectRule,
    /// Leave out the polished lpnn rows (`lpnn+polish`, what `lpnn bake` places by default).
    #[arg(long)]
    no_polish: bool,
    /// R_t values, comma-separated (dense is run once, at 0).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "0.5,0.75,0.9",
        allow_hyphen_values = true
    )]
    rt: Vec<f64>,
    /// Also bake the dense field at these sample counts and plot its error against its time.
    #[arg(long, value_delimiter = ',', value_parser = clap::value_parser!(u32).range(1..))]
    samples_sweep: Vec<u32>,
    /// Greedy's objective: display (the headline), rgb, luminance or chrominance.
    #[arg(long, default_value = "display")]
    cost: lpnn_core::eval::CostMode,
    /// Folder for compare.csv, compare.json, the plots and the layout pictures.
    #[arg(long, default_value = "compare")]
    out_dir: PathBuf,
}

pub fn run(a: CompareArgs, progress: Progress) -> Result<()> {
    let (rule, polish) = (a.select, !a.no_polish);
    let specs = lpnn_score::MethodSpec::compare_set(&a.methods, a.model.clone(), rule, polish)
        .context("--methods")?;
    let threads = rayon::current_num_threads();
    let methods = specs
        .iter()
        .map(|s| s.build(threads))
        .collect::<Result<Vec<_>, _>>()?;
    let refs: Vec<&dyn PlacementMethod> = methods.iter().map(|m| m.as_ref()).collect();
    anyhow::ensure!(
        !refs.is_empty(),
        "--methods: name at least one of {}",
        lpnn_score::METHODS.join(", ")
    );
    for rt in &a.rt {
        lpnn_core::select::check_rt(*rt).with_context(|| format!("--rt {rt}"))?;
    }
    // Text in PNG pictures needs a font (SVG does not).
    let png = lpnn_bake::job::plots::register_font();
    let (rts, samples_sweep) = (a.rt.clone(), a.samples_sweep.clone());
    let settings = CompareSettings {
        rts,
        samples_sweep,
        png,
    };
    let files: Vec<PathBuf> = file_names(&refs, &settings)
        .iter()
        .map(|f| a.out_dir.join(f))
        .collect();
    let folders = [a.out_dir.clone(), a.out_dir.join(PICTURES)];
    let mut outputs = Outputs::check(&a.scene.source()?.files_read(), &files, &folders)?;
    let chain = a.lattice.chain(&a.scene)?;
    let eval = a.eval.settings(chain.radiance.samples, &a.scene)?;
    let level = crate::load(&a.scene, a.backend.backend, &progress)?;
    let backend = crate::open_backend(a.backend.backend, &level)?;
    let job = BakeJob {
        eval,
        chain,
        cost: a.cost,
        seed: a.scene.seed,
        ..Default::default()
    };
    let done = compare(&level, backend.backend(), &job, &refs, &settings, &progress)
        .map_err(crate::unlit_hint(&a.scene.scene))?;
    crate::fell_back(&backend);
    crate::streams::out(&done.to_string());
    for (name, bytes) in done.files {
        outputs.set(&a.out_dir.join(name), bytes)?;
    }
    outputs.commit()?;
    if !png {
        errln!(
            "no DejaVu Sans font found: plots are written as SVG only (scripts/setup.sh installs fonts-dejavu-core)"
        );
    }
    let (dir, plots) = (a.out_dir.display(), files.len() - done.pictures - 3);
    let pictures = format!(
        "{} layout pictures in {}",
        done.pictures,
        a.out_dir.join(PICTURES).display()
    );
    errln!("wrote {dir}/compare.csv, compare.json, {plots} plots and {pictures}");
    Ok(())
}

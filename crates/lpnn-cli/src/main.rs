//! `lpnn`: parses the command line, builds the library's job, prints what it returns.
#[macro_use]
mod streams;
mod bake;
mod bars;
mod compare;
mod eval;
mod features;
mod preview;

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};
use lpnn_bake::backend::open::{Choice, Opened, open};
use lpnn_bake::job::level::{Level, SceneSource, SkySource};
use lpnn_bake::trace::radiance::Tracer;
use lpnn_core::progress::Progress;
use std::path::PathBuf;

/// The `--samples` and `--ref-samples` limit, as clap's range takes it.
const MAX_SAMPLES: i64 = lpnn_core::sphere::MAX_SAMPLES as i64;

#[derive(Parser)]
#[command(
    name = "lpnn",
    version,
    about = "Automatic light-probe placement for glTF levels"
)]
struct Cli {
    /// Worker threads (default: all cores; at most 8 per core, more are capped). Results do
    /// not depend on it.
    #[arg(long, global = true, value_parser = clap::value_parser!(u16).range(1..=1024))]
    threads: Option<u16>,
    /// No progress bars.
    #[arg(long, short, global = true)]
    quiet: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// The main job: place probes and write a layout an engine can load.
    #[command(allow_negative_numbers = true)]
    Bake(bake::BakeArgs),
    /// Every method at every R_t on the same candidates and evaluation points (EPs): error
    /// against run time.
    #[command(allow_negative_numbers = true)]
    Compare(compare::CompareArgs),
    /// Bake every candidate's SH and LPNN features; write them as JSON and the features as .npy.
    #[command(allow_negative_numbers = true)]
    Features(features::FeaturesArgs),
    /// Path-trace a small picture of the scene, to check what was imported.
    #[command(allow_negative_numbers = true)]
    Preview(preview::PreviewArgs),
    /// Error of a layout at evaluation points against a reference bake, with the noise floor.
    #[command(allow_negative_numbers = true)]
    Eval(eval::EvalArgs),
}

#[derive(Args)]
struct SceneArgs {
    /// The level, glTF 2.0 (.gltf or .glb). Axes and units are glTF's: +Y up, metres.
    #[arg(long)]
    scene: PathBuf,
    /// Constant sky radiance for rays that leave the scene, "R,G,B" (default: no sky, black).
    #[arg(
        long,
        conflicts_with = "env",
        value_delimiter = ',',
        allow_hyphen_values = true
    )]
    sky: Option<Vec<f64>>,
    /// Equirectangular OpenEXR environment for rays that leave the scene.
    #[arg(long)]
    env: Option<PathBuf>,
    /// Seed of every random choice (a whole number, 0 to 2^64 - 1).
    #[arg(long, default_value_t = 0, value_parser = parse_seed)]
    seed: u64,
    /// Surface bounces of light followed (default 2; `eval` defaults to the layout's).
    #[arg(long)]
    bounces: Option<u32>,
    /// Bake even a scene with no light at all (no lights, no emissive surface, no sky), whose
    /// probes are all zero and whose every error reads 0%.
    #[arg(long)]
    allow_unlit: bool,
    /// Read buffer and image URIs that leave the scene's folder (refused by default).
    #[arg(long)]
    allow_outside_uris: bool,
}

#[derive(Args)]
struct BackendArgs {
    /// Baking backend. `auto` leaves out software adapters such as lavapipe, which are slower
    /// than the CPU backend; `gpu` takes them.
    #[arg(long, value_enum, default_value_t = BackendChoice::Auto)]
    backend: BackendChoice,
}

/// Where the bake runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum BackendChoice {
    /// A hardware GPU when there is one (Vulkan), the CPU otherwise or when the GPU fails.
    Auto,
    Cpu,
    /// Any Vulkan adapter, software ones (lavapipe) included; its failures are errors.
    Gpu,
}

#[derive(Args)]
struct LatticeArgs {
    /// Candidate spacing, metres.
    #[arg(long, conflicts_with = "resolution")]
    spacing: Option<f32>,
    /// Candidate cells along the longest axis of the bounds (default 16 when no spacing).
    #[arg(long)]
    resolution: Option<u32>,
    /// Candidate box in world metres, "minx,miny,minz,maxx,maxy,maxz" (default: the scene's bounds).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    bounds: Option<Vec<f64>>,
    /// Directions per candidate (1 to 1048576).
    #[arg(long, default_value_t = 256, value_parser = clap::value_parser!(u32).range(1..=MAX_SAMPLES))]
    samples: u32,
}

/// A seed: any whole number from 0 to 2^64 - 1, said so when it is not one.
fn parse_seed(s: &str) -> Result<u64, String> {
    s.trim()
        .parse::<u64>()
        .map_err(|_| format!("a seed is a whole number from 0 to {}", u64::MAX))
}

impl SceneArgs {
    fn source(&self) -> Result<SceneSource> {
        if let Some(c) = self.sky.as_ref().filter(|c| c.len() != 3) {
            anyhow::bail!("--sky {c:?}: expected 3 finite comma-separated numbers (R,G,B)");
        }
        Ok(SceneSource {
            scene: self.scene.clone(),
            sky: match (&self.sky, &self.env) {
                (Some(c), _) => SkySource::Constant([c[0], c[1], c[2]]),
                (None, Some(p)) => SkySource::Env(p.clone()),
                (None, None) => SkySource::None,
            },
            import: lpnn_bake::scene::import::ImportOptions {
                allow_outside_folder: self.allow_outside_uris,
            },
            allow_unlit: self.allow_unlit,
        })
    }

    /// The level, imported and ready to trace on `backend` (unlit scenes named with what to
    /// do).
    fn load(&self, backend: Choice, progress: &Progress) -> Result<Level> {
        self.source()?
            .load(backend, progress)
            .map_err(unlit_hint(&self.scene))
    }
}

impl BackendArgs {
    fn choice(&self) -> Choice {
        match self.backend {
            BackendChoice::Auto => Choice::Auto,
            BackendChoice::Cpu => Choice::Cpu,
            BackendChoice::Gpu => Choice::Gpu,
        }
    }

    /// The backend `--backend` asks for, its warnings printed.
    fn open(&self, level: &Level) -> Result<Opened> {
        let tracer = Tracer::new(&level.scene, &level.bvh, &level.sky);
        let opened = open(self.choice(), &tracer).context("--backend gpu")?;
        opened.warnings.iter().for_each(|w| errln!("warning: {w}"));
        Ok(opened)
    }
}

/// Says once that the GPU failed and the CPU finished the bake.
fn fell_back(opened: &Opened) {
    if let Some(why) = opened.fell_back() {
        errln!("warning: the GPU failed ({why}); the CPU finished the bake");
    }
}

/// The chain's settings from the lattice and scene options, checked.
fn chain_settings(l: &LatticeArgs, s: &SceneArgs) -> Result<lpnn_bake::chain::ChainSettings> {
    use lpnn_core::candidates::Density;
    let mut settings = lpnn_bake::chain::ChainSettings::default().with_seed(s.seed);
    settings.radiance.samples = l.samples;
    settings.radiance.bounces = s.bounces.unwrap_or(2);
    settings.allow_unlit = s.allow_unlit;
    settings.density = match (l.spacing, l.resolution) {
        (Some(sp), _) => Density::Spacing(sp),
        (None, r) => Density::Resolution(r.unwrap_or(16)),
    };
    if let Some(v) = &l.bounds {
        if v.len() != 6 || v.iter().any(|x| !x.is_finite()) {
            anyhow::bail!(
                "--bounds {v:?}: expected 6 finite comma-separated numbers (minx,miny,minz,maxx,maxy,maxz)"
            );
        }
        let (lo, hi) = (
            glam::DVec3::new(v[0], v[1], v[2]),
            glam::DVec3::new(v[3], v[4], v[5]),
        );
        settings.bounds = Some((lo, hi));
        settings
            .check()
            .with_context(|| format!("--bounds {v:?}"))?;
    }
    settings.check()?;
    Ok(settings)
}

/// EP settings: `eps` points with references of `ref_samples` directions (default 4x the
/// probes' `samples`, within the limit), checked.
fn eval_settings(
    eps: usize,
    ref_samples: Option<u32>,
    samples: u32,
    s: &SceneArgs,
) -> Result<lpnn_bake::job::eval_points::EvalSettings> {
    let base = lpnn_bake::job::eval_points::EvalSettings::for_probes(samples);
    let settings = lpnn_bake::job::eval_points::EvalSettings {
        eps,
        ref_samples: ref_samples.unwrap_or(base.ref_samples),
        allow_unlit: s.allow_unlit,
        ..base
    };
    settings
        .check()
        .with_context(|| format!("--eps {eps}, --ref-samples {}", settings.ref_samples))?;
    Ok(settings)
}

/// What to do about a scene that lights nothing, added to the library's reason.
const UNLIT_HINT: &str = "Light the scene, or give it a sky with --sky R,G,B or --env sky.exr (--allow-unlit bakes it anyway)";

/// The library's error, followed by [`UNLIT_HINT`] when it says that nothing is lit.
fn unlit_hint<E: Into<anyhow::Error>>(scene: &std::path::Path) -> impl Fn(E) -> anyhow::Error {
    use lpnn_bake::chain::ChainError;
    use lpnn_bake::job::JobError;
    move |e| {
        let e: anyhow::Error = e.into();
        let unlit = e.chain().any(|c| {
            let chain =
                |c: &ChainError| matches!(c, ChainError::NoLight | ChainError::Unlit { .. });
            c.downcast_ref::<ChainError>().is_some_and(chain)
                || match c.downcast_ref::<JobError>() {
                    Some(JobError::UnlitEvalPoints { .. }) => true,
                    Some(JobError::Chain(c)) => chain(c),
                    _ => false,
                }
        });
        if !unlit {
            return e;
        }
        let text = format!("{e:#}");
        let named = text.starts_with(&scene.display().to_string());
        match named {
            true => anyhow::anyhow!("{text}. {UNLIT_HINT}"),
            false => anyhow::anyhow!("{}: {text}. {UNLIT_HINT}", scene.display()),
        }
    }
}

/// The error and those of its causes that add something (library errors that quote their
/// cause would have it printed twice under "Caused by").
fn render(e: &anyhow::Error) -> String {
    let mut shown = e.to_string();
    let mut out = format!("Error: {shown}\n");
    let mut head = "\nCaused by:\n";
    for cause in e.chain().skip(1).map(|c| c.to_string()) {
        if !shown.contains(&cause) {
            out.push_str(&format!("{head}    {cause}\n"));
            shown.push_str(&cause);
            head = "";
        }
    }
    out
}

fn main() -> std::process::ExitCode {
    let code = match run() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            streams::err(&render(&e));
            std::process::ExitCode::FAILURE
        }
    };
    // A run whose messages could not be written has not told its user what it did.
    match streams::stderr_failed() {
        true => std::process::ExitCode::FAILURE,
        false => code,
    }
}

/// Worker threads at most per core: past this a run only adds scheduling (1,024 threads on 2
/// cores stalled the bake), and results never depend on the count.
const MAX_THREADS_PER_CORE: usize = 8;

/// The command line, or the exit of a run that only prints help or the version (to stdout,
/// through [`streams::out`], so that a full device is an error) or a usage error (status 2).
fn parse() -> Cli {
    Cli::try_parse().unwrap_or_else(|e| {
        let text = e.render().to_string();
        match e.use_stderr() {
            true => streams::err(&text),
            false => streams::out(&text),
        }
        std::process::exit(if streams::stderr_failed() {
            1
        } else {
            e.exit_code()
        })
    })
}

fn run() -> Result<()> {
    // An interrupted run removes the temporaries of the writes it had under way; what the
    // outputs held before stays.
    let _ = ctrlc::set_handler(|| {
        lpnn_bake::io::remove_temporaries();
        errln!("interrupted: outputs not yet written keep what they held");
        std::process::exit(130);
    });
    let cli = parse();
    if let Some(n) = cli.threads {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let most = cores * MAX_THREADS_PER_CORE;
        if n as usize > most {
            errln!(
                "warning: --threads {n}: using {most}, {MAX_THREADS_PER_CORE} per core of this machine's {cores} (results do not depend on it)"
            );
        }
        rayon::ThreadPoolBuilder::new()
            .num_threads(most.min(n as usize))
            .build_global()
            .context("cannot set up the thread pool")?;
    }
    let bars = bars::Bars::new(!cli.quiet);
    let progress = Progress::new(&bars);
    match cli.command {
        Command::Bake(a) => bake::run(a, progress),
        Command::Compare(a) => compare::run(a, progress),
        Command::Features(a) => features::run(a, progress),
        Command::Preview(a) => preview::run(a, progress),
        Command::Eval(a) => eval::run(a, progress),
    }
}

//! `lpnn`: the command line. Thin: parse, call the crates, report.

#[macro_use]
mod streams;
mod bars;
mod compare;

use anyhow::{Context, Result, bail};
use clap::{Args, Parser, Subcommand};
use glam::{DVec3, Vec3};
use lpnn_bake::backend::BakeBackend;
use lpnn_bake::bvh::SceneBvh;
use lpnn_bake::chain::{ChainSettings, bake_candidates};
use lpnn_bake::io::GltfFormat;
use lpnn_bake::io::{Outputs, candidates_files};
use lpnn_bake::scene::import;
use lpnn_bake::trace::preview::{PreviewSettings, png, render_linear};
use lpnn_bake::trace::radiance::Tracer;
use lpnn_bake::trace::sky::Sky;
use lpnn_core::candidates::Density;
use lpnn_core::progress::Progress;
use lpnn_score::MethodSpec;
use std::path::PathBuf;
use std::time::Instant;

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
    Bake(BakeArgs),
    /// Every method at every R_t on the same candidates and evaluation points (EPs): error
    /// against run time.
    #[command(allow_negative_numbers = true)]
    Compare(CompareArgs),
    /// Bake every candidate's SH and LPNN features; write them as JSON and the features as .npy.
    #[command(allow_negative_numbers = true)]
    Features(FeaturesArgs),
    /// Path-trace a small picture of the scene, to check what was imported.
    #[command(allow_negative_numbers = true)]
    Preview(PreviewArgs),
    /// Error of a layout at evaluation points against a reference bake, with the noise floor.
    #[command(allow_negative_numbers = true)]
    Eval(EvalArgs),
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
    #[arg(long, allow_hyphen_values = true)]
    bounds: Option<String>,
    /// Directions per candidate (1 to 1048576).
    #[arg(long, default_value_t = 256, value_parser = clap::value_parser!(u32).range(1..=MAX_SAMPLES))]
    samples: u32,
}

#[derive(Args)]
struct BakeArgs {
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
    method: MethodArgs,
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

#[derive(Args)]
struct MethodArgs {
    /// Placement method: lpnn (the paper's network), greedy, uniform, random, geometric, dense.
    #[arg(long, default_value = "lpnn")]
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
    /// points (within a few percent of greedy's error, at about 0.1 to 0.4 s per thousand
    /// candidates); without it, the scores and the selection alone (milliseconds).
    #[arg(long)]
    no_polish: bool,
}

#[derive(Args)]
struct CompareArgs {
    #[command(flatten)]
    scene: SceneArgs,
    #[command(flatten)]
    backend: BackendArgs,
    #[command(flatten)]
    lattice: LatticeArgs,
    /// Methods, comma-separated.
    #[arg(long, default_value = "dense,uniform,random,geometric,greedy,lpnn")]
    methods: String,
    /// Also place with this model as a second scorer (for example the published prototype's
    /// lightprobe_model.onnx), in its own rows.
    #[arg(long)]
    model: Option<PathBuf>,
    /// Selection rule of the lpnn rows: spread or top.
    #[arg(long, default_value = "spread")]
    select: lpnn_core::select::SelectRule,
    /// Leave out the polished lpnn rows (`lpnn+polish`, what `lpnn bake` places by default);
    /// the lpnn rows without the polish are always there.
    #[arg(long)]
    no_polish: bool,
    /// R_t values, comma-separated (dense is run once, at 0).
    #[arg(long, default_value = "0.5,0.75,0.9", allow_hyphen_values = true)]
    rt: String,
    /// Also bake the dense field at these sample counts and plot its error against its time.
    #[arg(long, allow_hyphen_values = true)]
    samples_sweep: Option<String>,
    /// Evaluation points (each method is measured at the same ones).
    #[arg(long, default_value_t = 256)]
    eps: usize,
    /// Directions of the reference bake (default: 4x --samples).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=MAX_SAMPLES))]
    ref_samples: Option<u32>,
    /// Greedy's objective: display (the headline), rgb, luminance or chrominance.
    #[arg(long, default_value = "display")]
    cost: lpnn_core::eval::CostMode,
    /// Folder for compare.csv, compare.json, the plots and the layout pictures.
    #[arg(long, default_value = "compare")]
    out_dir: PathBuf,
}

#[derive(Args)]
struct EvalArgs {
    #[command(flatten)]
    scene: SceneArgs,
    #[command(flatten)]
    backend: BackendArgs,
    /// The layout from `lpnn bake`, or a candidates file from `lpnn features` (its free
    /// candidates are the probes).
    #[arg(long)]
    layout: PathBuf,
    /// Evaluation points.
    #[arg(long, default_value_t = 256)]
    eps: usize,
    /// Directions of the reference bake (default: 4x the layout's).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=MAX_SAMPLES))]
    ref_samples: Option<u32>,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct SceneArgs {
    /// The level, glTF 2.0 (.gltf or .glb). Axes and units are glTF's: +Y up, metres.
    #[arg(long)]
    scene: PathBuf,
    /// Constant sky radiance for rays that leave the scene, "R,G,B" (default: no sky, black).
    #[arg(long, conflicts_with = "env", allow_hyphen_values = true)]
    sky: Option<String>,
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
struct BackendArgs {
    /// Baking backend. `auto` leaves out software adapters such as lavapipe, which are slower
    /// than the CPU backend; `gpu` takes them.
    #[arg(long, value_enum, default_value_t = BackendChoice::Auto)]
    backend: BackendChoice,
}

#[derive(Args)]
struct FeaturesArgs {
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

#[derive(Args)]
struct PreviewArgs {
    #[command(flatten)]
    scene: SceneArgs,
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

/// A seed: any whole number from 0 to 2^64 - 1, said so when it is not one.
fn parse_seed(s: &str) -> Result<u64, String> {
    s.trim()
        .parse::<u64>()
        .map_err(|_| format!("a seed is a whole number from 0 to {}", u64::MAX))
}

fn floats(s: &str, n: usize, what: &str) -> Result<Vec<f64>> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .with_context(|| format!("{what} {s:?}: not {n} comma-separated numbers"))?;
    if v.len() != n || v.iter().any(|x| !x.is_finite()) {
        bail!("{what} {s:?}: expected {n} finite comma-separated numbers");
    }
    Ok(v)
}

/// The backend a command bakes on: the library's choice, with what it has to say printed.
struct Backend(lpnn_bake::backend::open::Opened);

impl Backend {
    /// Opens what `choice` asks for and uploads the scene; no device is opened for `cpu`.
    fn open(choice: BackendChoice, tracer: &Tracer) -> Result<Backend> {
        let opened =
            lpnn_bake::backend::open::open(choice.into(), tracer).context("--backend gpu")?;
        for w in &opened.warnings {
            errln!("warning: {w}");
        }
        Ok(Backend(opened))
    }

    fn get(&self) -> &dyn BakeBackend {
        self.0.backend()
    }

    /// Says once that the GPU failed and the CPU finished the bake.
    fn report(&self) {
        if let Some(why) = self.0.fell_back() {
            errln!("warning: the GPU failed ({why}); the CPU finished the bake");
        }
    }
}

impl From<BackendChoice> for lpnn_bake::backend::open::Choice {
    fn from(c: BackendChoice) -> Self {
        use lpnn_bake::backend::open::Choice;
        match c {
            BackendChoice::Auto => Choice::Auto,
            BackendChoice::Cpu => Choice::Cpu,
            BackendChoice::Gpu => Choice::Gpu,
        }
    }
}

/// Every file a run on `a` reads: the scene with the buffers and images it names, and the
/// environment map; outputs are checked against them.
fn inputs_of(a: &SceneArgs) -> Vec<PathBuf> {
    let mut v = import::files_read(&a.scene);
    v.extend(a.env.clone());
    v
}

/// A scene ready to trace, and how long its import (with the sky) and its BVH took.
struct Loaded {
    sky: Sky,
    scene: lpnn_bake::scene::Scene,
    bvh: SceneBvh,
    import_s: f64,
    bvh_s: f64,
}

fn import(a: &SceneArgs) -> Result<lpnn_bake::scene::Scene> {
    let options = import::ImportOptions {
        allow_outside_folder: a.allow_outside_uris,
    };
    Ok(import::load_with(&a.scene, options)?)
}

/// Imports the scene and builds its BVH; `backend` says whether a GPU may upload it (then the
/// binary tree is kept for the upload rather than built twice).
fn load_scene(
    a: &SceneArgs,
    backend: Option<BackendChoice>,
    progress: &Progress,
) -> Result<Loaded> {
    let t0 = Instant::now();
    let spin = progress.start("import", None);
    let sky = load_sky(a)?;
    let scene = import(a)?;
    drop(spin);
    check_scene(a, &scene, &sky)?;
    let import_s = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let spin = progress.start("bvh", None);
    let bvh = match backend {
        Some(choice) => lpnn_bake::backend::open::scene_bvh(&scene, choice.into()),
        None => SceneBvh::build(&scene),
    };
    drop(spin);
    Ok(Loaded {
        sky,
        scene,
        bvh,
        import_s,
        bvh_s: t1.elapsed().as_secs_f64(),
    })
}

/// Refuses a scene with no light at all (unless asked), and warns of a scale that is not a
/// level's in metres.
fn check_scene(a: &SceneArgs, scene: &lpnn_bake::scene::Scene, sky: &Sky) -> Result<()> {
    lpnn_bake::chain::check_lit(scene, sky, a.allow_unlit).map_err(unlit_hint(&a.scene))?;
    let size = (scene.bounds_max - scene.bounds_min).max_element();
    if size > 2000.0 {
        errln!(
            "warning: {} is {size:.0} m across. glTF is in metres: a level authored in millimetres \
             or centimetres reads 1000 or 100 times too large. Rescale it at export; --spacing \
             and --bounds are read in the scene's units, as metres",
            a.scene.display()
        );
    } else if size < 0.05 {
        errln!(
            "warning: {} is {:.1} mm across: is it a level in metres? --spacing and --bounds are \
             read in the scene's units, as metres",
            a.scene.display(),
            size * 1000.0
        );
    }
    Ok(())
}

/// What to do about a scene that lights nothing, added to the library's reason.
const UNLIT_HINT: &str = "Light the scene, or give it a sky with --sky R,G,B or --env sky.exr (--allow-unlit bakes it anyway)";

/// The library's error, named for `scene` and followed by [`UNLIT_HINT`], when it says that
/// nothing is lit; any other error as it is.
fn unlit_hint<E: Into<anyhow::Error>>(scene: &std::path::Path) -> impl Fn(E) -> anyhow::Error {
    use lpnn_bake::chain::ChainError;
    use lpnn_bake::job::JobError;
    move |e| {
        let e: anyhow::Error = e.into();
        let unlit = e.chain().any(|c| {
            matches!(
                c.downcast_ref::<ChainError>(),
                Some(ChainError::NoLight | ChainError::Unlit { .. })
            ) || matches!(
                c.downcast_ref::<JobError>(),
                Some(
                    JobError::UnlitEvalPoints { .. }
                        | JobError::Chain(ChainError::NoLight | ChainError::Unlit { .. })
                )
            )
        });
        if unlit {
            anyhow::anyhow!("{}: {e:#}. {UNLIT_HINT}", scene.display())
        } else {
            e
        }
    }
}

fn load_sky(a: &SceneArgs) -> Result<Sky> {
    if let Some(s) = &a.sky {
        let v = floats(s, 3, "--sky")?;
        if v.iter().any(|x| *x < 0.0) {
            bail!("--sky {s:?}: radiance cannot be negative");
        }
        // Radiance is summed and squared in f32: beyond the limit that overflows to infinity.
        let most = lpnn_bake::scene::MAX_RADIANCE as f64;
        if v.iter().any(|x| *x > most) {
            bail!(
                "--sky {s:?}: radiance above {most:e} overflows the bake's f32 sums; scale the scene's light units down"
            );
        }
        return Ok(Sky::Constant(Vec3::new(
            v[0] as f32,
            v[1] as f32,
            v[2] as f32,
        )));
    }
    if let Some(p) = &a.env {
        return Ok(Sky::from_exr(p)?);
    }
    Ok(Sky::None)
}

/// Prints the error and those of its causes that add something: library errors already
/// include their cause in their message, and anyhow would print it again under "Caused by".
fn report(e: &anyhow::Error) {
    streams::err(&render(e));
}

fn render(e: &anyhow::Error) -> String {
    let mut shown = e.to_string();
    let mut out = format!("Error: {shown}\n");
    let mut first = true;
    for cause in e.chain().skip(1) {
        let text = cause.to_string();
        if shown.contains(&text) {
            continue;
        }
        if first {
            out.push_str("\nCaused by:\n");
            first = false;
        }
        out.push_str(&format!("    {text}\n"));
        shown.push_str(&text);
    }
    out
}

fn main() -> std::process::ExitCode {
    let code = match run() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            report(&e);
            std::process::ExitCode::FAILURE
        }
    };
    // A run whose messages could not be written has not told its user what it did.
    if streams::stderr_failed() {
        return std::process::ExitCode::FAILURE;
    }
    code
}

/// Worker threads at most per core: past this a run only adds scheduling (1,024 threads on 2
/// cores stalled the bake), and results never depend on the count.
const MAX_THREADS_PER_CORE: usize = 8;

/// The command line, or the exit of a run that only prints help or the version (to stdout,
/// through [`streams::out`], so that a full device is an error) or a usage error (status 2).
fn parse() -> Cli {
    match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            let text = e.render().to_string();
            if e.use_stderr() {
                streams::err(&text);
            } else {
                streams::out(&text);
            }
            std::process::exit(if streams::stderr_failed() {
                1
            } else {
                e.exit_code()
            })
        }
    }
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
        let n = if n as usize > most {
            errln!(
                "warning: --threads {n}: using {most}, {MAX_THREADS_PER_CORE} per core of this machine's {cores} (results do not depend on it)"
            );
            most
        } else {
            n as usize
        };
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
            .context("cannot set up the thread pool")?;
    }
    let bars = bars::Bars::new(!cli.quiet);
    let progress = Progress::new(&bars);
    let threads = rayon::current_num_threads();
    match cli.command {
        Command::Bake(a) => bake(a, progress, threads),
        Command::Compare(a) => compare_cmd(a, progress, threads),
        Command::Features(a) => features(a, progress),
        Command::Preview(a) => preview(a, progress),
        Command::Eval(a) => eval(a, progress),
    }
}

fn features(a: FeaturesArgs, progress: Progress) -> Result<()> {
    let t0 = Instant::now();
    let npy_path = a.out.with_extension("npy");
    let settings = chain_settings(&a.lattice, &a.scene)?;
    let mut outputs = Outputs::check(
        &inputs_of(&a.scene),
        &[a.out.clone(), npy_path.clone()],
        &[],
    )?;
    let Loaded {
        sky,
        scene,
        bvh,
        import_s,
        bvh_s,
    } = load_scene(&a.scene, Some(a.backend.backend), &progress)?;
    let tracer = Tracer::new(&scene, &bvh, &sky);
    let backend = Backend::open(a.backend.backend, &tracer)?;
    let set = bake_candidates(&tracer, backend.get(), &settings, &progress)
        .map_err(unlit_hint(&a.scene.scene))?;
    backend.report();
    let npy_name = npy_path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned());
    let (json, npy) = candidates_files(&set, &settings, &a.scene.scene, npy_name.as_deref());
    outputs.set(&npy_path, npy)?;
    outputs.set(&a.out, json)?;
    outputs.commit()?;
    let s = &scene.stats;
    errln!(
        "{}: {} triangles, {} lights; {} candidates: {} free, {} inside geometry, {} enclosed and {} at a light (left out)",
        a.scene.scene.display(),
        s.triangles,
        s.lights,
        set.counts.total,
        set.counts.free,
        set.counts.inside_geometry,
        set.counts.enclosed,
        set.counts.at_light
    );
    if s.skipped_point_line_primitives + s.skipped_degenerate_triangles > 0 {
        errln!(
            "skipped {} point/line primitives and {} zero-area triangles",
            s.skipped_point_line_primitives,
            s.skipped_degenerate_triangles
        );
    }
    errln!(
        "import {:.2}s, bvh {:.2}s, classify {:.2}s, radiance {:.2}s, features {:.2}s, total {:.2}s; wrote {} and {}",
        import_s,
        bvh_s,
        set.timings.classify_s,
        set.timings.radiance_s,
        set.timings.features_s,
        t0.elapsed().as_secs_f64(),
        a.out.display(),
        npy_path.display()
    );
    Ok(())
}

fn preview(a: PreviewArgs, progress: Progress) -> Result<()> {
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
    let paths = a.width as u64 * a.height as u64 * a.spp as u64;
    if paths > 1 << 30 {
        bail!(
            "preview {}x{} at {} paths per pixel is {paths} paths, more than 2^30 (hours on a CPU): lower --spp or the size",
            a.width,
            a.height,
            a.spp
        );
    }
    let mut outputs = Outputs::check(&inputs_of(&a.scene), std::slice::from_ref(&a.out), &[])?;
    let Loaded {
        sky, scene, bvh, ..
    } = load_scene(&a.scene, None, &progress)?;
    let tracer = Tracer::new(&scene, &bvh, &sky);
    let settings = PreviewSettings {
        width: a.width,
        height: a.height,
        spp: a.spp,
        bounces: a.scene.bounces.unwrap_or(2),
        seed: a.scene.seed,
    };
    let px = render_linear(&tracer, &settings, &progress)?;
    outputs.set(&a.out, png(&px, settings.width, settings.height))?;
    outputs.commit()?;
    errln!("wrote {}", a.out.display());
    Ok(())
}

fn eval(a: EvalArgs, progress: Progress) -> Result<()> {
    use lpnn_bake::job::{ProbeEvaluation, evaluate_probes};
    let t0 = Instant::now();
    let Loaded {
        sky, scene, bvh, ..
    } = load_scene(&a.scene, Some(a.backend.backend), &progress)?;
    let scene_bounds = (
        scene.to_world(scene.bounds_min),
        scene.to_world(scene.bounds_max),
    );
    let layout = lpnn_bake::io::read_probes(&a.layout, scene_bounds)?;
    for why in layout.mismatches(&a.scene.scene, scene_bounds) {
        errln!(
            "warning: {}: {why}; is it this scene's layout?",
            a.layout.display()
        );
    }
    let settings = lpnn_bake::job::eval_points::EvalSettings {
        bounces: a.scene.bounces.unwrap_or(layout.bounces),
        seed: a.scene.seed,
        ..eval_settings(a.eps, a.ref_samples, layout.samples, &a.scene)?
    };
    let tracer = Tracer::new(&scene, &bvh, &sky);
    let backend = Backend::open(a.backend.backend, &tracer)?;
    let ProbeEvaluation { eps, report } =
        evaluate_probes(&tracer, backend.get(), &layout, &settings, &progress)
            .map_err(unlit_hint(&a.scene.scene))
            .with_context(|| format!("{} in {}", a.layout.display(), a.scene.scene.display()))?;
    backend.report();
    if a.json {
        outln!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "layout": a.layout.display().to_string(),
                "probes": layout.positions.len(),
                "eps": eps.positions.len(),
                "ref_samples": settings.ref_samples,
                "report": report,
                "seconds": t0.elapsed().as_secs_f64(),
            }))?
        );
        return Ok(());
    }
    let (l, n) = (&report.layout, &report.noise_floor);
    outln!(
        "{} probes, {} EPs, reference {} samples x {} bounces",
        layout.positions.len(),
        eps.positions.len(),
        settings.ref_samples,
        settings.bounces
    );
    outln!("{:<28}{:>12}{:>14}", "metric", "layout", "noise floor");
    for (name, x, y) in [
        (
            "display error % (headline)",
            l.display_percent,
            n.display_percent,
        ),
        (
            "VVP21 cost (chrominance) %",
            l.vvp21_percent,
            n.vvp21_percent,
        ),
        (
            "VVP21 cost (luminance) %",
            l.vvp21_luminance_percent,
            n.vvp21_luminance_percent,
        ),
        (
            "VVP21 cost (RGB) %",
            l.vvp21_rgb_percent,
            n.vvp21_rgb_percent,
        ),
        ("relative RMSE", l.relative_rmse, n.relative_rmse),
        ("per-EP cost p95 %", l.p95_percent, n.p95_percent),
        ("per-EP cost max %", l.max_percent, n.max_percent),
    ] {
        outln!("{name:<28}{x:>12.4}{y:>14.4}");
    }
    if report.below_noise_floor {
        outln!(
            "the layout's error is below the noise floor: it cannot be told from Monte Carlo noise"
        );
    }
    errln!("eval took {:.2}s", t0.elapsed().as_secs_f64());
    Ok(())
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

fn chain_settings(l: &LatticeArgs, s: &SceneArgs) -> Result<ChainSettings> {
    let mut settings = ChainSettings::default().with_seed(s.seed);
    settings.radiance.samples = l.samples;
    settings.radiance.bounces = s.bounces.unwrap_or(2);
    settings.allow_unlit = s.allow_unlit;
    settings.density = match (l.spacing, l.resolution) {
        (Some(sp), _) => Density::Spacing(sp),
        (None, Some(r)) => Density::Resolution(r),
        (None, None) => Density::Resolution(16),
    };
    if let Some(b) = &l.bounds {
        let v = floats(b, 6, "--bounds")?;
        settings.bounds = Some((DVec3::new(v[0], v[1], v[2]), DVec3::new(v[3], v[4], v[5])));
        settings
            .check()
            .with_context(|| format!("--bounds {b:?} (give minx,miny,minz,maxx,maxy,maxz)"))?;
    }
    settings.check()?;
    Ok(settings)
}

fn bake(a: BakeArgs, progress: Progress, threads: usize) -> Result<()> {
    use lpnn_bake::job::{BakeJob, JobTarget};
    // The method (and its model) before anything is baked: a bad model fails in a second.
    let spec = MethodSpec::parse(&a.method.method, a.method.model.clone(), a.method.select)
        .and_then(|s| match (&s, a.method.no_polish) {
            (MethodSpec::Lpnn { .. }, no) => s.with_polish(!no),
            (_, false) => Ok(s),
            (_, true) => Err(format!(
                "--no-polish is for the lpnn method, not {}",
                a.method.method
            )),
        })
        .map_err(anyhow::Error::msg)?;
    let method = spec.build(threads)?;
    let target = match (a.rt, a.budget, a.max_error) {
        (Some(rt), _, _) => Some(JobTarget::Rt(rt)),
        (_, Some(b), _) => Some(JobTarget::Budget(b)),
        (_, _, Some(e)) => Some(JobTarget::MaxError(e)),
        (None, None, None) => None,
    };
    if let Some(t) = target {
        lpnn_bake::job::check_method(method.as_ref(), t)?;
    }
    let mut files = vec![a.out.clone()];
    files.extend(a.gltf_out.clone());
    let mut inputs = inputs_of(&a.scene);
    inputs.extend(a.method.model.clone());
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
    let options = import::ImportOptions {
        allow_outside_folder: a.scene.allow_outside_uris,
    };
    let mut b = lpnn_bake::Bake::new(&a.scene.scene)
        .sky(load_sky(&a.scene)?)
        .import_options(options)
        .backend(a.backend.backend.into())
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
    let run = b.run().map_err(unlit_hint(&a.scene.scene))?;
    let json = run.output.layout.to_json();
    if let (Some(g), Some(format)) = (&a.gltf_out, gltf_format) {
        let bytes = lpnn_bake::io::gltf_with_layout(&a.scene.scene, &json, format, options)?;
        outputs.set(g, bytes)?;
    }
    outputs.set(&a.out, json)?;
    outputs.commit()?;
    errln!("{run}");
    errln!(
        "wrote {}{}",
        a.out.display(),
        a.gltf_out
            .as_ref()
            .map(|g| format!(" and {}", g.display()))
            .unwrap_or_default()
    );
    Ok(())
}

fn compare_cmd(a: CompareArgs, progress: Progress, threads: usize) -> Result<()> {
    use lpnn_bake::job::{BakeJob, JobTarget, needs_of, place, prepare, sample_sweep};
    let mut methods: Vec<Box<dyn lpnn_core::placement::PlacementMethod>> = Vec::new();
    for m in a
        .methods
        .split(',')
        .map(str::trim)
        .filter(|m| !m.is_empty())
    {
        let spec =
            MethodSpec::parse(m, None, a.select).map_err(|e| anyhow::anyhow!("--methods: {e}"))?;
        if let MethodSpec::Lpnn { .. } = spec {
            // Both lpnn rows: the scores and selection alone, and polished (bake's default).
            let plain = spec
                .clone()
                .with_polish(false)
                .map_err(anyhow::Error::msg)?;
            methods.push(plain.build(threads)?);
            if !a.no_polish {
                methods.push(spec.build(threads)?);
            }
        } else {
            methods.push(spec.build(threads)?);
        }
    }
    if let Some(model) = &a.model {
        let spec = MethodSpec::Lpnn {
            model: Some(model.clone()),
            rule: a.select,
            polish: false,
        };
        methods.push(spec.build(threads)?);
        if !a.no_polish {
            methods.push(
                spec.with_polish(true)
                    .map_err(anyhow::Error::msg)?
                    .build(threads)?,
            );
        }
    }
    if methods.is_empty() {
        bail!(
            "--methods {:?}: name at least one of {}",
            a.methods,
            lpnn_score::METHODS.join(", ")
        );
    }
    let rts = floats(&a.rt, a.rt.split(',').count(), "--rt")?;
    for rt in &rts {
        lpnn_core::select::check_rt(*rt).with_context(|| format!("--rt {rt}"))?;
    }
    let sweep: Vec<u32> = match &a.samples_sweep {
        Some(s) => s
            .split(',')
            .map(|x| x.trim().parse::<u32>().ok().filter(|v| *v > 0))
            .collect::<Option<_>>()
            .with_context(|| format!("--samples-sweep {s:?}: expected positive integers"))?,
        None => Vec::new(),
    };
    // Every file the run writes, checked before any work; written together at the end.
    let font = compare::register_font();
    let pictures = a.out_dir.join("layouts");
    let mut files: Vec<PathBuf> = ["compare.csv", "compare.md", "compare.json"]
        .iter()
        .map(|n| a.out_dir.join(n))
        .collect();
    files.extend(
        compare::plot_names(font, !sweep.is_empty())
            .iter()
            .map(|n| a.out_dir.join(n)),
    );
    for m in &methods {
        let these: &[f64] = if m.keeps_all() { &[0.0] } else { &rts };
        for rt in these {
            files.push(pictures.join(compare::picture_name(m.name(), *rt)));
        }
    }
    let mut outputs = Outputs::check(
        &inputs_of(&a.scene),
        &files,
        &[a.out_dir.clone(), pictures.clone()],
    )?;
    let chain = chain_settings(&a.lattice, &a.scene)?;
    let eval = eval_settings(a.eps, a.ref_samples, chain.radiance.samples, &a.scene)?;
    let Loaded {
        sky, scene, bvh, ..
    } = load_scene(&a.scene, Some(a.backend.backend), &progress)?;
    let job = BakeJob {
        eval,
        chain,
        evaluate: true,
        cost: a.cost,
        seed: a.scene.seed,
        ..Default::default()
    };
    let refs: Vec<&dyn lpnn_core::placement::PlacementMethod> =
        methods.iter().map(|m| m.as_ref()).collect();
    let needs = needs_of(&refs, JobTarget::Rt(0.5));
    let tracer = Tracer::new(&scene, &bvh, &sky);
    let backend = Backend::open(a.backend.backend, &tracer)?;
    let p = prepare(&tracer, backend.get(), &job, needs, &progress)
        .map_err(unlit_hint(&a.scene.scene))?;
    backend.report();
    let bake_s = p.set.timings.classify_s
        + p.set.timings.radiance_s
        + p.set.timings.features_s
        + p.eval_points_s;
    let triangles: Vec<[DVec3; 3]> = scene
        .positions
        .iter()
        .map(|t| t.map(|q| scene.to_world(q)))
        .collect();
    let scene_name = a.scene.scene.file_name().map_or_else(
        || a.scene.scene.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    // Text in PNG pictures needs a font (SVG does not): `font` above.
    let mut rows = Vec::new();
    for m in &methods {
        let name = m.name().to_string();
        let these: Vec<f64> = if m.keeps_all() {
            vec![0.0]
        } else {
            rts.clone()
        };
        for rt in these {
            let out = place(&p, m.as_ref(), JobTarget::Rt(rt), a.cost, a.scene.seed)?;
            let r = out.report.expect("compare always evaluates");
            let t = &out.layout.provenance.timings;
            let target = lpnn_core::select::keep_count(rt, p.positions.len())?;
            rows.push(compare::Row::new(
                &name,
                rt,
                (out.layout.probes.len(), target),
                out.placement.details.as_ref(),
                t.placement_s,
                bake_s + t.placement_s + t.tetrahedralize_s,
                &r,
            ));
            let caption = format!(
                "{scene_name}: {name}, R_t {rt}, {} probes; display error {:.2}%",
                out.layout.probes.len(),
                r.layout.display_percent
            );
            let picture =
                compare::top_down(&triangles, &out.layout, font.then_some(caption.as_str()))?;
            outputs.set(&pictures.join(compare::picture_name(&name, rt)), picture)?;
        }
    }
    let sweep_rows = sample_sweep(&tracer, backend.get(), &p, &sweep, a.scene.seed)?;
    compare::print_table(&rows);
    for r in &sweep_rows {
        outln!(
            "dense bake at {} samples: {:.2} s, relative RMSE {:.4}",
            r.samples,
            r.bake_s,
            r.relative_rmse
        );
    }
    outputs.set(
        &a.out_dir.join("compare.csv"),
        compare::csv(&rows).into_bytes(),
    )?;
    outputs.set(
        &a.out_dir.join("compare.md"),
        compare::markdown(&rows).into_bytes(),
    )?;
    let json = serde_json::json!({
        "scene": a.scene.scene.display().to_string(),
        "candidates": p.set.counts,
        "eps": a.eps,
        "bake_s": bake_s,
        "rows": rows,
        "samples_sweep": sweep_rows,
    });
    outputs.set(
        &a.out_dir.join("compare.json"),
        serde_json::to_vec_pretty(&json)?,
    )?;
    let png = font;
    if !png {
        errln!(
            "no DejaVu Sans font found: plots are written as SVG only (scripts/setup.sh installs fonts-dejavu-core)"
        );
    }
    let mut written = compare::plots(&rows, png, &scene_name)?;
    if !sweep_rows.is_empty() {
        let noise = p
            .eval
            .as_ref()
            .map_or(0.0, |e| e.noise_floor().display_percent);
        written.extend(compare::sweep_plot(&sweep_rows, noise, png, &scene_name)?);
    }
    let plots = written.len();
    for (name, bytes) in written {
        outputs.set(&a.out_dir.join(name), bytes)?;
    }
    outputs.commit()?;
    errln!(
        "wrote {}/compare.csv, compare.json, {} plots and {} layout pictures in {}",
        a.out_dir.display(),
        plots,
        rows.len(),
        pictures.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn causes_already_in_the_message_are_not_repeated() {
        let io = std::io::Error::new(std::io::ErrorKind::PermissionDenied, "no write access");
        let e = anyhow::Error::new(lpnn_bake::io::WriteError {
            path: "out.json".into(),
            source: io,
        });
        let text = render(&e);
        assert_eq!(text.matches("no write access").count(), 1, "{text}");
        assert!(!text.contains("Caused by"), "{text}");
        // A context that does not repeat its cause keeps it.
        let e = anyhow::anyhow!("adapter lost").context("--backend gpu");
        let text = render(&e);
        assert!(text.contains("Caused by:\n    adapter lost"), "{text}");
    }
}

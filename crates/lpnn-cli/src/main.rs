//! `lpnn`: the command line. Thin: parse, call the crates, report.

use anyhow::{Context, Result, bail};
use clap::{Args, Parser, Subcommand};
use glam::{DVec3, Vec3};
use lpnn_bake::backend::CpuBackend;
use lpnn_bake::bvh::SceneBvh;
use lpnn_bake::gltf_import;
use lpnn_bake::output::{candidates_files, write_atomic};
use lpnn_bake::pipeline::{ChainSettings, Progress, bake_candidates};
use lpnn_bake::preview::{PreviewSettings, png, render_linear};
use lpnn_bake::radiance::Tracer;
use lpnn_bake::sky::Sky;
use lpnn_core::candidates::Density;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Parser)]
#[command(
    name = "lpnn",
    version,
    about = "Automatic light-probe placement for glTF levels"
)]
struct Cli {
    /// Worker threads (default: all cores). Results do not depend on it.
    #[arg(long, global = true)]
    threads: Option<usize>,
    /// No progress bars.
    #[arg(long, short, global = true)]
    quiet: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Bake every candidate's SH and LPNN features; write them as JSON and the features as .npy.
    Features(FeaturesArgs),
    /// Path-trace a small picture of the scene, to check what was imported.
    Preview(PreviewArgs),
    /// Error of a layout at evaluation points against a reference bake, with the noise floor.
    Eval(EvalArgs),
}

#[derive(Args)]
struct EvalArgs {
    #[command(flatten)]
    scene: SceneArgs,
    /// The layout: for now a candidates file from `lpnn features` (its free candidates are the
    /// probes).
    #[arg(long)]
    layout: PathBuf,
    /// Evaluation points.
    #[arg(long, default_value_t = 256)]
    eps: usize,
    /// Directions of the reference bake (default: 4x the layout's).
    #[arg(long)]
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
    #[arg(long, conflicts_with = "env")]
    sky: Option<String>,
    /// Equirectangular OpenEXR environment for rays that leave the scene.
    #[arg(long)]
    env: Option<PathBuf>,
    /// Seed of every random choice.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Surface bounces of light followed (default 2; `eval` defaults to the layout's).
    #[arg(long)]
    bounces: Option<u32>,
}

#[derive(Args)]
struct FeaturesArgs {
    #[command(flatten)]
    scene: SceneArgs,
    /// Candidate spacing, metres.
    #[arg(long, conflicts_with = "resolution")]
    spacing: Option<f32>,
    /// Candidate cells along the longest axis of the bounds (default 16 when no spacing).
    #[arg(long)]
    resolution: Option<u32>,
    /// Candidate box in world metres, "minx,miny,minz,maxx,maxy,maxz" (default: the scene's bounds).
    #[arg(long)]
    bounds: Option<String>,
    /// Directions per candidate.
    #[arg(long, default_value_t = 256)]
    samples: u32,
    /// Output JSON; the feature matrix goes beside it with the extension .npy.
    #[arg(long)]
    out: PathBuf,
}

#[derive(Args)]
struct PreviewArgs {
    #[command(flatten)]
    scene: SceneArgs,
    #[arg(long, default_value_t = 320)]
    width: u32,
    #[arg(long, default_value_t = 240)]
    height: u32,
    /// Paths per pixel.
    #[arg(long, default_value_t = 16)]
    spp: u32,
    /// Output PNG.
    #[arg(long)]
    out: PathBuf,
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

fn load_sky(a: &SceneArgs) -> Result<Sky> {
    if let Some(s) = &a.sky {
        let v = floats(s, 3, "--sky")?;
        if v.iter().any(|x| *x < 0.0) {
            bail!("--sky {s:?}: radiance cannot be negative");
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

fn main() -> Result<()> {
    let cli = Cli::parse();
    if let Some(n) = cli.threads {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n.max(1))
            .build_global()
            .context("cannot set up the thread pool")?;
    }
    let progress = Progress {
        enabled: !cli.quiet,
    };
    match cli.command {
        Command::Features(a) => features(a, progress),
        Command::Preview(a) => preview(a, progress),
        Command::Eval(a) => eval(a, progress),
    }
}

fn features(a: FeaturesArgs, progress: Progress) -> Result<()> {
    let t0 = Instant::now();
    let sky = load_sky(&a.scene)?;
    let scene = gltf_import::load(&a.scene.scene)?;
    let bvh = SceneBvh::build(&scene);
    let mut settings = ChainSettings::default().with_seed(a.scene.seed);
    settings.radiance.samples = a.samples;
    settings.radiance.bounces = a.scene.bounces.unwrap_or(2);
    settings.density = match (a.spacing, a.resolution) {
        (Some(s), _) => Density::Spacing(s),
        (None, Some(r)) => Density::Resolution(r),
        (None, None) => Density::Resolution(16),
    };
    if let Some(b) = &a.bounds {
        let v = floats(b, 6, "--bounds")?;
        settings.bounds = Some((DVec3::new(v[0], v[1], v[2]), DVec3::new(v[3], v[4], v[5])));
    }
    let set = bake_candidates(&scene, &bvh, &sky, &CpuBackend, &settings, &progress)?;
    let npy_path = a.out.with_extension("npy");
    let npy_name = npy_path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned());
    let (json, npy) = candidates_files(&set, &settings, &a.scene.scene, npy_name.as_deref());
    write_atomic(&npy_path, &npy)?;
    write_atomic(&a.out, &json)?;
    let s = &scene.stats;
    eprintln!(
        "{}: {} triangles, {} lights; {} candidates: {} free, {} inside geometry (left out)",
        a.scene.scene.display(),
        s.triangles,
        s.lights,
        set.counts.total,
        set.counts.free,
        set.counts.inside_geometry
    );
    if s.skipped_point_line_primitives + s.skipped_degenerate_triangles > 0 {
        eprintln!(
            "skipped {} point/line primitives and {} zero-area triangles",
            s.skipped_point_line_primitives, s.skipped_degenerate_triangles
        );
    }
    eprintln!(
        "classify {:.2}s, radiance {:.2}s, features {:.2}s, total {:.2}s; wrote {} and {}",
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
    let sky = load_sky(&a.scene)?;
    let scene = gltf_import::load(&a.scene.scene)?;
    let bvh = SceneBvh::build(&scene);
    let tracer = Tracer::new(&scene, &bvh, &sky);
    let settings = PreviewSettings {
        width: a.width.clamp(1, 8192),
        height: a.height.clamp(1, 8192),
        spp: a.spp,
        bounces: a.scene.bounces.unwrap_or(2),
        seed: a.scene.seed,
    };
    let bar = progress.bar(settings.height as usize, "preview");
    let px = render_linear(&tracer, &settings, &bar);
    bar.finish_and_clear();
    write_atomic(&a.out, &png(&px, settings.width, settings.height))?;
    eprintln!("wrote {}", a.out.display());
    Ok(())
}

fn eval(a: EvalArgs, progress: Progress) -> Result<()> {
    let t0 = Instant::now();
    let sky = load_sky(&a.scene)?;
    let layout = lpnn_bake::output::read_candidates(&a.layout)?;
    let scene = gltf_import::load(&a.scene.scene)?;
    let bvh = SceneBvh::build(&scene);
    let tracer = Tracer::new(&scene, &bvh, &sky);
    if a.eps == 0 {
        bail!("--eps must be at least 1");
    }
    let settings = lpnn_bake::eval_points::EvalSettings {
        eps: a.eps,
        ref_samples: a
            .ref_samples
            .unwrap_or(layout.samples.saturating_mul(4))
            .max(1),
        bounces: a.scene.bounces.unwrap_or(layout.bounces),
        seed: a.scene.seed,
        ..Default::default()
    };
    let (lo, hi) = layout.bounds;
    let eps = lpnn_bake::eval_points::bake_eval_points(
        &tracer,
        &CpuBackend,
        lo,
        hi,
        &settings,
        &progress,
    );
    if eps.positions.is_empty() {
        bail!(
            "{}: no evaluation point found in free space inside the layout's bounds",
            a.scene.scene.display()
        );
    }
    let report =
        lpnn_bake::eval_points::evaluate(&layout.positions, &layout.sh, &eps, a.scene.seed)
            .with_context(|| format!("{}: cannot tetrahedralize the probes", a.layout.display()))?;
    if a.json {
        println!(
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
    println!(
        "{} probes, {} EPs, reference {} samples x {} bounces",
        layout.positions.len(),
        eps.positions.len(),
        settings.ref_samples,
        settings.bounces
    );
    println!("{:<28}{:>12}{:>14}", "metric", "layout", "noise floor");
    for (name, x, y) in [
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
        println!("{name:<28}{x:>12.4}{y:>14.4}");
    }
    if report.below_noise_floor {
        println!(
            "the layout's error is below the noise floor: it cannot be told from Monte Carlo noise"
        );
    }
    eprintln!("eval took {:.2}s", t0.elapsed().as_secs_f64());
    Ok(())
}

//! `lpnn`: parses the command line, builds the library's job, prints what it returns.
#[macro_use]
mod streams;
mod bake;
mod bars;
mod compare;
mod tiles;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use lpnn_core::progress::Progress;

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
    Features(lpnn_bake::job::features::FeaturesOptions),
    /// Path-trace a small picture of the scene, to check what was imported.
    #[command(allow_negative_numbers = true)]
    Preview(lpnn_bake::job::preview::PreviewJob),
    /// A bake split into tiles for a farm (Slurm array jobs, Kubernetes Indexed Jobs): plan,
    /// bake each tile, merge.
    #[command(subcommand)]
    Tiles(tiles::TilesCommand),
    /// Error of a layout at evaluation points against a reference bake, with the noise floor.
    #[command(allow_negative_numbers = true)]
    Eval {
        #[command(flatten)]
        options: lpnn_bake::job::evaluate::EvalFileOptions,
        /// Print the report as JSON.
        #[arg(long)]
        json: bool,
    },
}

/// What to do about a scene that lights nothing, added to the library's reason.
const UNLIT_HINT: &str = "Light the scene, or give it a sky with --sky R,G,B or --env sky.exr (--allow-unlit bakes it anyway)";

/// The library's error, followed by [`UNLIT_HINT`] when it says that nothing is lit.
fn unlit_hint<E: Into<anyhow::Error>>(scene: &std::path::Path) -> impl Fn(E) -> anyhow::Error {
    move |e| {
        let e: anyhow::Error = e.into();
        if !e.chain().any(lpnn_bake::job::is_unlit) {
            return e;
        }
        let (text, name) = (format!("{e:#}"), scene.display().to_string());
        let at = if text.starts_with(&name) {
            String::new()
        } else {
            format!("{name}: ")
        };
        anyhow::anyhow!("{at}{text}. {UNLIT_HINT}")
    }
}

/// The method the options name, a refusal reported under the option that asked for it.
fn method_spec(m: &lpnn_score::MethodOptions) -> Result<lpnn_score::MethodSpec> {
    m.spec().map_err(|e| {
        let flag = e.flag();
        anyhow::Error::new(e).context(flag)
    })
}

/// The error and those of its causes that add something (library errors that quote their
/// cause would have it printed twice under "Caused by").
fn render(e: &anyhow::Error) -> String {
    // Each error's message leaves its cause to `source()`, so the chain reads once, in order.
    let mut out = format!("Error: {e:#}\n");
    use lpnn_score::model::ModelError;
    let no_runtime = |c: &(dyn std::error::Error + 'static)| {
        matches!(c.downcast_ref::<ModelError>(), Some(ModelError::Runtime(_)))
            || c.is::<lpnn_score::runtime::RuntimeError>()
    };
    if e.chain().any(lpnn_bake::job::error::is_outside_folder) {
        out.push_str("--allow-outside-uris reads it.\n");
    }
    if e.chain().any(no_runtime) {
        out.push_str(
            "Run `bash scripts/setup.sh`: it unpacks onnxruntime into .tools/onnxruntime.\n",
        );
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

/// The command line, or the exit of a run that only prints help or the version (to stdout,
/// through [`streams::out`], so that a full device is an error) or a usage error (status 2).
fn parse() -> Cli {
    Cli::try_parse().unwrap_or_else(|e| {
        let text = e.render().to_string();
        match e.use_stderr() {
            true => streams::err(&text),
            false => streams::out(&text),
        }
        let failed = streams::stderr_failed();
        std::process::exit(if failed { 1 } else { e.exit_code() })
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
    if let Some(n) = cli.threads.map(usize::from) {
        let used = lpnn_bake::job::builder::capped_threads(n);
        if used < n {
            errln!(
                "warning: --threads {n}: using {used}, 8 per core (results do not depend on it)"
            );
        }
        let pool = rayon::ThreadPoolBuilder::new().num_threads(used);
        pool.build_global()
            .context("cannot set up the thread pool")?;
    }
    let bars = bars::Bars(!cli.quiet, Default::default());
    let progress = Progress::new(&bars);
    match cli.command {
        Command::Bake(a) => bake::run(a, progress),
        Command::Compare(a) => compare::run(a, progress),
        Command::Tiles(c) => tiles::run(c, progress),
        Command::Features(a) => {
            let done = a.run(&progress).map_err(unlit_hint(&a.scene.scene))?;
            errln!(
                "{done}; wrote {} and {}",
                a.out.display(),
                a.npy().display()
            );
            Ok(())
        }
        Command::Preview(a) => {
            a.run(&progress).map_err(unlit_hint(&a.scene.scene))?;
            errln!("wrote {}", a.out.display());
            Ok(())
        }
        Command::Eval { options: a, json } => {
            let t0 = std::time::Instant::now();
            let done = a.run(&progress).map_err(unlit_hint(&a.scene.scene));
            let at = || format!("{} in {}", a.layout.display(), a.scene.scene.display());
            let (done, s) = (done.with_context(at)?, t0.elapsed().as_secs_f64());
            match json {
                true => outln!(
                    "{}",
                    serde_json::to_string_pretty(&done.to_json(&a.layout, s))?
                ),
                false => streams::out(&done.to_string()),
            }
            errln!("eval took {s:.2}s");
            Ok(())
        }
    }
}

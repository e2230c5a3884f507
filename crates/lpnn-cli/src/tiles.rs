//! `lpnn tiles`: a bake split into tiles for a farm, through the library's
//! [`lpnn_bake::tiles`].

use anyhow::{Context, Result};
use lpnn_bake::io::{LayoutFiles, Outputs};
use lpnn_bake::job::options::BakeOptions;
use lpnn_bake::tiles::{self, PlanRequest, Split, TileBake, TileOutcome, TilePlan, TileState};
use lpnn_core::progress::Progress;
use lpnn_score::MethodOptions;
use std::path::PathBuf;

#[derive(clap::Subcommand)]
pub enum TilesCommand {
    /// Split a bake's candidate lattice into tiles, each a core and a halo around it; write
    /// the plan that every task and the merge read. Prints the number of tiles.
    #[command(allow_negative_numbers = true)]
    Plan(Box<PlanArgs>),
    /// Bake one tile of a plan (the index from --index, JOB_COMPLETION_INDEX or
    /// SLURM_ARRAY_TASK_ID). A tile already done is left as it is.
    Bake(BakeArgs),
    /// Merge a plan's tiles into one layout (every tile must be done).
    Merge(MergeArgs),
    /// Which of a plan's tiles are done, stale or missing.
    Status(StatusArgs),
}

#[derive(clap::Args)]
pub struct PlanArgs {
    #[command(flatten)]
    options: BakeOptions,
    #[command(flatten)]
    method: MethodOptions,
    /// Tiles along x, y, z: "X,Y,Z".
    #[arg(
        long,
        value_delimiter = ',',
        conflicts_with = "tile_size",
        required_unless_present = "tile_size"
    )]
    tiles: Option<Vec<u32>>,
    /// At most this many metres of lattice per tile and axis.
    #[arg(long)]
    tile_size: Option<f64>,
    /// Halo cells around each core (default: the features' reach plus a cell, at least 3, and
    /// 3 more for placement).
    #[arg(long)]
    halo: Option<u32>,
    /// The plan file.
    #[arg(long, default_value = "plan.json")]
    out: PathBuf,
}

#[derive(clap::Args)]
pub struct BakeArgs {
    #[arg(long)]
    plan: PathBuf,
    /// The tile (default: JOB_COMPLETION_INDEX, else SLURM_ARRAY_TASK_ID).
    #[arg(long)]
    index: Option<u64>,
    /// The folder of the tile files (created if missing).
    #[arg(long)]
    out_dir: PathBuf,
    /// The scene where this task sees it, if not at the plan's path (checked against the
    /// plan's SHA-256).
    #[arg(long)]
    scene: Option<PathBuf>,
    /// Bake the tile again even if its file is done.
    #[arg(long)]
    force: bool,
}

#[derive(clap::Args)]
pub struct MergeArgs {
    #[arg(long)]
    plan: PathBuf,
    /// The folder of the tile files.
    #[arg(long = "in")]
    dir: PathBuf,
    /// The layout: binary glTF for .glb, JSON otherwise.
    #[arg(long, default_value = "layout.json")]
    out: PathBuf,
    /// Also write the scene with the layout in `extras.lpnn`, as `lpnn bake --gltf-out`.
    #[arg(long)]
    gltf_out: Option<PathBuf>,
    /// Measure the merged layout over the whole world (the plan's evaluation settings).
    #[arg(long)]
    eval: bool,
    /// The scene where this machine sees it, if not at the plan's path.
    #[arg(long)]
    scene: Option<PathBuf>,
}

#[derive(clap::Args)]
pub struct StatusArgs {
    #[arg(long)]
    plan: PathBuf,
    /// The folder of the tile files.
    #[arg(long = "in")]
    dir: PathBuf,
}

pub fn run(c: TilesCommand, progress: Progress) -> Result<()> {
    match c {
        TilesCommand::Plan(a) => plan(*a, progress),
        TilesCommand::Bake(a) => bake(a, progress),
        TilesCommand::Merge(a) => merge(a, progress),
        TilesCommand::Status(a) => status(a),
    }
}

fn plan(a: PlanArgs, progress: Progress) -> Result<()> {
    let spec = crate::method_spec(&a.method)?;
    // Built once here, so that a bad model fails at the plan rather than in every task.
    spec.build(rayon::current_num_threads())?;
    let source = a.options.scene.source()?;
    let inputs: Vec<PathBuf> = source
        .files_read()
        .into_iter()
        .chain(a.method.model.clone())
        .collect();
    let mut out = Outputs::check(&inputs, std::slice::from_ref(&a.out), &[])?;
    let split = match (&a.tiles, a.tile_size) {
        (Some(t), _) if t.len() == 3 => Split::Tiles([t[0], t[1], t[2]]),
        (Some(t), _) => anyhow::bail!("--tiles {t:?}: expected three counts, X,Y,Z"),
        (None, Some(m)) => Split::TileSize(m),
        (None, None) => unreachable!("clap requires --tiles or --tile-size"),
    };
    let mut method = a.method.clone();
    if let Some(m) = &method.model {
        method.model = Some(std::path::absolute(m).with_context(|| m.display().to_string())?);
    }
    let request = PlanRequest {
        split,
        halo: a.halo,
        method: serde_json::to_value(&method)?,
        method_inputs: method.model.clone().into_iter().collect(),
    };
    let plan =
        tiles::plan(&a.options, &request, &progress).map_err(crate::unlit_hint(&source.scene))?;
    out.set(&a.out, plan.to_json().into_bytes())?;
    out.commit()?;
    let (l, c) = (&plan.lattice, plan.counts);
    errln!(
        "{} candidates ({} x {} x {} at {} m) in {} x {} x {} tiles, halo {} cells; plan {} ({})",
        l.len(),
        l.dims.x,
        l.dims.y,
        l.dims.z,
        l.spacing,
        c[0],
        c[1],
        c[2],
        plan.halo,
        a.out.display(),
        plan.short_hash()
    );
    outln!("{}", plan.tiles.len());
    Ok(())
}

fn read_plan(p: &std::path::Path) -> Result<TilePlan> {
    Ok(TilePlan::read(p)?)
}

fn bake(a: BakeArgs, progress: Progress) -> Result<()> {
    let plan = read_plan(&a.plan)?;
    let index = tiles::task_index(a.index)?;
    let tile = plan
        .tile(index)
        .with_context(|| a.plan.display().to_string())?;
    let method: MethodOptions = serde_json::from_value(plan.method.clone())
        .with_context(|| format!("{}: method", a.plan.display()))?;
    let method = method.spec()?.build(rayon::current_num_threads())?;
    let how = TileBake {
        dir: &a.out_dir,
        scene: a.scene.as_deref(),
        force: a.force,
    };
    let done = tiles::bake_tile(&plan, index, method.as_ref(), &how, &progress)
        .with_context(|| format!("tile {} of {}", tile.index, a.plan.display()))?;
    match done {
        TileOutcome::AlreadyDone { path, header } => errln!(
            "tile {}: already done ({}, {} probes); --force bakes it again",
            header.index,
            path.display(),
            header.probes_at_target
        ),
        TileOutcome::Baked { path, header } => {
            let t = &header.timings;
            errln!(
                "tile {} of {}: {} free candidates in its core, {} with the halo; kept {} probes{}{}; import {:.2}s, bvh {:.2}s, classify {:.2}s, radiance {:.2}s, features {:.2}s, placement {:.2}s, total {:.2}s, peak memory {} MB; wrote {}",
                header.index,
                plan.tiles.len(),
                header.core_counts.free,
                header.halo_free,
                header.probes_at_target,
                match header.ranked {
                    true => format!(
                        " (the merge shares the world's count: {} offered, ranked)",
                        header.probes
                    ),
                    false => String::new(),
                },
                header
                    .empty
                    .as_ref()
                    .map_or(String::new(), |w| format!(" ({w})")),
                t.import_s,
                t.bvh_s,
                t.classify_s,
                t.radiance_s,
                t.features_s,
                t.placement_s,
                t.total_s,
                header.peak_rss_bytes / 1_000_000,
                path.display()
            )
        }
    }
    Ok(())
}

fn merge(a: MergeArgs, progress: Progress) -> Result<()> {
    let plan = read_plan(&a.plan)?;
    let o = plan.options(a.scene.as_deref());
    let mut inputs = vec![a.plan.clone()];
    inputs.extend(o.scene.source()?.files_read());
    inputs.extend((0..plan.tiles.len()).map(|i| tiles::tile_path(&a.dir, i as u32)));
    let files = LayoutFiles::check(&inputs, &a.out, a.gltf_out.as_deref())?;
    let options = tiles::MergeOptions {
        eval: a.eval,
        scene: a.scene.as_deref(),
    };
    let merged = tiles::merge(&plan, &a.dir, &options, &progress)?;
    let source = o.scene.source()?;
    files.write(&merged.layout, &source.scene, source.import)?;
    let l = &merged.layout;
    errln!(
        "{} tiles merged: {} probes, {} tetrahedra (kind {}), {} free candidates of {}; merge {:.2}s, peak memory {} MB",
        merged.tiles.len(),
        l.probes.len(),
        l.tetrahedra.len(),
        l.kind,
        l.provenance.free_candidates,
        l.provenance.candidates,
        merged.seconds,
        lpnn_bake::tiles::bake::peak_rss_bytes() / 1_000_000
    );
    if let Some(r) = &merged.report {
        errln!("error at {r}");
    }
    let also = a.gltf_out.map(|g| format!(" and {}", g.display()));
    errln!("wrote {}{}", a.out.display(), also.unwrap_or_default());
    Ok(())
}

fn status(a: StatusArgs) -> Result<()> {
    let plan = read_plan(&a.plan)?;
    let states = tiles::status(&plan, &a.dir);
    let mut done = 0;
    for (t, s) in plan.tiles.iter().zip(&states) {
        let line = match s {
            TileState::Done(h) => {
                done += 1;
                format!(
                    "done     {} probes, {:.2}s, peak memory {} MB",
                    h.probes_at_target,
                    h.timings.total_s,
                    h.peak_rss_bytes / 1_000_000
                )
            }
            TileState::Missing { running: true } => "running".to_string(),
            TileState::Missing { running: false } => "missing".to_string(),
            TileState::Stale(why) => format!("stale    {why}"),
        };
        outln!("tile {:>5}  {line}", t.index);
    }
    outln!("{done} of {} tiles done", plan.tiles.len());
    Ok(())
}

//! `lpnn-dataset`: training data for the LPNN scorer, made by the Rust library from generated
//! levels (`lpnn_tests::procedural`) and labelled by the greedy teacher.
//!
//! ```text
//! cargo run --release -p lpnn-dataset -- generate --levels 160 --seed 1 --out models/data
//! ```
//!
//! For each level: the chain's free candidates with their 30 features (`lpnn-unity-30` v1),
//! and greedy's full removal order, stored as a rank normalized to [0, 1] (1 = removed last,
//! the most important) and as the nested keep sets at R_t 0.5, 0.75 and 0.9. Files per level
//! `level_NNNN_{features,rank,keep,positions}.npy` and one `manifest.json` (generator version,
//! seeds, settings, feature layout, per-level counts and split). Levels are split by level,
//! never by candidate: index % 10 == 0 is test, == 1 validation, the rest train. The same seed
//! gives the same bytes (timings go to `timings.json`, outside that promise).

mod quality;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use glam::DVec3;
use lpnn_bake::backend::CpuBackend;
use lpnn_bake::bvh::SceneBvh;
use lpnn_bake::chain::ChainSettings;
use lpnn_bake::io::{npy_f32, write_atomic};
use lpnn_bake::job::eval_points::EvalSettings;
use lpnn_bake::job::{BakeJob, JobTarget, place, prepare};
use lpnn_bake::trace::radiance::Tracer;
use lpnn_bake::trace::sky::Sky;
use lpnn_core::candidates::Density;
use lpnn_core::eval::CostMode;
use lpnn_core::features::FeatureLayout;
use lpnn_core::placement::Needs;
use lpnn_core::placement::greedy::Greedy;
use lpnn_core::progress::Progress;
use lpnn_core::select::keep_count;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The R_t levels whose keep sets are stored.
pub const RT_LEVELS: [f64; 3] = [0.5, 0.75, 0.9];

#[derive(Parser)]
#[command(
    name = "lpnn-dataset",
    about = "Training data and quality tables of the LPNN scorer"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Generate levels, bake them and label them with the greedy teacher.
    Generate(GenerateArgs),
    /// The model card's quality table: every method on the test levels and the shared scenes.
    Quality(quality::QualityArgs),
}

#[derive(clap::Args)]
struct GenerateArgs {
    /// Number of levels.
    #[arg(long, default_value_t = 160)]
    levels: u32,
    /// Seed of the whole dataset (each level's seed derives from it).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    baking: Baking,
}

/// How levels are baked and measured, the same for the teacher's labels and the quality table.
#[derive(clap::Args)]
pub struct Baking {
    /// Directions per candidate (references at the evaluation points take 4x).
    #[arg(long, default_value_t = 128)]
    pub samples: u32,
    /// Evaluation points (driving greedy; as many again measure every method).
    #[arg(long, default_value_t = 256)]
    pub eps: usize,
}

impl Baking {
    /// The job on lattice `chain` with these EPs, the display error as the cost.
    pub fn job(&self, mut chain: ChainSettings, seed: u64, evaluate: bool) -> BakeJob {
        // Every level the generator draws is baked, as when the dataset was made: a few have
        // their only light inside a wall, so that nothing is lit, and `lpnn bake` would refuse
        // them (zero probes; every method's error is 0 there).
        chain.allow_unlit = true;
        BakeJob {
            chain,
            target: JobTarget::Rt(0.5),
            eval: EvalSettings {
                eps: self.eps,
                ref_samples: self.samples * 4,
                allow_unlit: true,
                ..EvalSettings::default()
            },
            evaluate,
            cost: CostMode::Display,
            seed,
            leak_weight: 0.0,
            scenario_cost: Default::default(),
            final_samples: None,
            twins: true,
            lattice_twins: false,
        }
    }
}

/// One level's entry in the manifest.
#[derive(Serialize)]
struct LevelEntry {
    index: u32,
    seed: u64,
    kind: &'static str,
    split: &'static str,
    size_m: [f32; 3],
    open: bool,
    night: bool,
    sky: [f32; 3],
    lights: LightCounts,
    triangles: usize,
    spacing_m: f32,
    candidates: usize,
    free: usize,
    inside_geometry: usize,
    at_light: usize,
    keep_counts: Vec<usize>,
    prefix: String,
}

#[derive(Serialize)]
struct LightCounts {
    sun: u32,
    point: u32,
    spot: u32,
    panels: u32,
}

/// The seed of level `i` of a dataset seeded `seed` (splitmix64).
pub fn level_seed(seed: u64, i: u32) -> u64 {
    let mut z = seed
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(i as u64 + 1);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The split of level `i`.
pub fn split(i: u32) -> &'static str {
    match i % 10 {
        0 => "test",
        1 => "validation",
        _ => "train",
    }
}

/// A generated level, imported and ready to bake.
pub struct Baked {
    pub level: lpnn_tests::procedural::Level,
    pub scene: lpnn_bake::scene::Scene,
    pub bvh: SceneBvh,
    pub sky: Sky,
    pub spacing: f32,
}

/// Generates level `seed`, writes it to a temporary GLB, imports it.
pub fn bake_level(seed: u64) -> Result<Baked> {
    let level = lpnn_tests::procedural::level(seed);
    let dir = tempfile::tempdir()?;
    let path = dir.path().join("level.glb");
    level.gltf.write(&path)?;
    let scene = lpnn_bake::scene::import::load(&path)?;
    let bvh = SceneBvh::build(&scene);
    let sky = if level.sky == [0.0; 3] {
        Sky::None
    } else {
        Sky::Constant(glam::Vec3::from_array(level.sky))
    };
    let ext = (scene.bounds_max - scene.bounds_min).as_dvec3();
    let spacing = lpnn_tests::procedural::lattice_spacing(ext, seed);
    Ok(Baked {
        level,
        scene,
        bvh,
        sky,
        spacing,
    })
}

/// The chain settings of a dataset level.
pub fn chain(spacing: f32, samples: u32, seed: u64) -> ChainSettings {
    let mut c = ChainSettings::default().with_seed(seed);
    c.density = Density::Spacing(spacing);
    c.radiance.samples = samples;
    c
}

fn generate(a: GenerateArgs) -> Result<()> {
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("{}: cannot create", a.out.display()))?;
    let mut entries = Vec::new();
    let mut timings = Vec::new();
    let t_all = Instant::now();
    for i in 0..a.levels {
        let t0 = Instant::now();
        let seed = level_seed(a.seed, i);
        let b = bake_level(seed)?;
        let job = a
            .baking
            .job(chain(b.spacing, a.baking.samples, seed), seed, false);
        let needs = Needs {
            eval_points: true,
            features: true,
            triangles: false,
        };
        let tracer = Tracer::new(&b.scene, &b.bvh, &b.sky);
        let p = prepare(&tracer, &CpuBackend, &job, needs, &Progress::quiet())
            .with_context(|| format!("level {i} (seed {seed})"))?;
        let n = p.positions.len();
        if n < 16 {
            eprintln!("level {i}: {n} free candidates, skipped");
            continue;
        }
        let out = place(
            &tracer,
            &p,
            &Greedy,
            JobTarget::Budget(4),
            CostMode::Display,
            seed,
        )?;
        let order = &out.placement.order;
        if order.len() != n {
            bail!(
                "level {i}: greedy ordered {} of {n} candidates",
                order.len()
            );
        }
        let mut rank = vec![0f32; n];
        for (j, c) in order.iter().enumerate() {
            rank[*c as usize] = j as f32 / (n - 1) as f32;
        }
        let keep_counts: Vec<usize> = RT_LEVELS
            .iter()
            .map(|rt| keep_count(*rt, n))
            .collect::<Result<_, _>>()?;
        let mut keep = vec![0f32; n * RT_LEVELS.len()];
        for (j, c) in order.iter().enumerate() {
            for (r, k) in keep_counts.iter().enumerate() {
                if j >= n - k {
                    keep[*c as usize * RT_LEVELS.len() + r] = 1.0;
                }
            }
        }
        let prefix = format!("level_{i:04}");
        let feats: Vec<f32> = p.features.iter().flatten().copied().collect();
        let pos: Vec<f32> = p
            .positions
            .iter()
            .flat_map(|q: &DVec3| [q.x as f32, q.y as f32, q.z as f32])
            .collect();
        for (name, rows, cols, data) in [
            ("features", n, 30, &feats),
            ("rank", n, 1, &rank),
            ("keep", n, RT_LEVELS.len(), &keep),
            ("positions", n, 3, &pos),
        ] {
            write_atomic(
                &a.out.join(format!("{prefix}_{name}.npy")),
                &npy_f32(rows, cols, data),
            )?;
        }
        let l = &b.level;
        entries.push(LevelEntry {
            index: i,
            seed,
            kind: l.kind.name(),
            split: split(i),
            size_m: l.size.to_array(),
            open: l.open,
            night: l.night,
            sky: l.sky,
            lights: LightCounts {
                sun: l.lights.0,
                point: l.lights.1,
                spot: l.lights.2,
                panels: l.lights.3,
            },
            triangles: b.scene.stats.triangles,
            spacing_m: b.spacing,
            candidates: p.set.counts.total,
            free: n,
            inside_geometry: p.set.counts.inside_geometry,
            at_light: p.set.counts.at_light,
            keep_counts,
            prefix,
        });
        let secs = t0.elapsed().as_secs_f64();
        timings.push(
            serde_json::json!({"index": i, "seconds": secs, "greedy_s": out.placement.seconds}),
        );
        eprintln!(
            "level {i:4} {:<10} {:>5} free of {:>5}, {:>6} tris, {:5.1}s ({:.0}s in all)",
            l.kind.name(),
            n,
            p.set.counts.total,
            b.scene.stats.triangles,
            secs,
            t_all.elapsed().as_secs_f64()
        );
    }
    let manifest = serde_json::json!({
        "generator": lpnn_tests::procedural::GENERATOR_VERSION,
        "dataset_seed": a.seed,
        "levels": a.levels,
        "feature_layout": {
            "name": FeatureLayout::LPNN_UNITY_30_V1.name,
            "version": FeatureLayout::LPNN_UNITY_30_V1.version,
            "len": FeatureLayout::LPNN_UNITY_30_V1.len,
        },
        "settings": {
            "samples": a.baking.samples,
            "bounces": 2,
            "teacher": "greedy",
            "teacher_cost": CostMode::Display.name(),
            "teacher_eps": a.baking.eps,
            "teacher_ref_samples": a.baking.samples * 4,
            "max_cells": lpnn_tests::procedural::MAX_CELLS,
            "light_clearance_spacings": ChainSettings::default().classify.light_clearance,
        },
        "rt_levels": RT_LEVELS,
        "files": ["features (N x 30)", "rank (N x 1, 1 = most important)", "keep (N x 3, 1 = kept at R_t 0.5, 0.75, 0.9)", "positions (N x 3, world metres)"],
        "split_rule": "index % 10: 0 test, 1 validation, else train",
        "level_entries": entries,
    });
    write_atomic(
        &a.out.join("manifest.json"),
        &serde_json::to_vec_pretty(&manifest)?,
    )?;
    write_atomic(
        &a.out.join("timings.json"),
        &serde_json::to_vec_pretty(&timings)?,
    )?;
    eprintln!(
        "wrote {} levels to {} in {:.0}s",
        entries_len(&manifest),
        a.out.display(),
        t_all.elapsed().as_secs_f64()
    );
    Ok(())
}

fn entries_len(m: &serde_json::Value) -> usize {
    m["level_entries"].as_array().map_or(0, Vec::len)
}

/// Reads a dataset's manifest.
pub fn read_manifest(dir: &Path) -> Result<serde_json::Value> {
    let p = dir.join("manifest.json");
    let bytes = std::fs::read(&p).with_context(|| format!("{}: cannot read", p.display()))?;
    serde_json::from_slice(&bytes).with_context(|| format!("{}: not JSON", p.display()))
}

fn main() -> Result<()> {
    match Cli::parse().command {
        Command::Generate(a) => generate(a),
        Command::Quality(a) => quality::run(a),
    }
}

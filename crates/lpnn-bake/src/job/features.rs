//! `lpnn features`: the candidates of a level with their SH and features, for training and
//! inspection, and the summary the command prints.

use crate::backend::BakeBackend;
use crate::chain::{CandidateSet, ChainError, ChainSettings, bake_candidates};
use crate::io::{Outputs, candidates_files};
use crate::job::error::RunError;
use crate::job::level::{Level, warn_fell_back};
use crate::job::options::{BackendOptions, LatticeOptions, SceneOptions};
use crate::scene::ImportStats;
use lpnn_core::progress::Progress;
use std::path::PathBuf;
use std::time::Instant;

/// The candidates of one level, and what the summary says of the level and the stages.
pub struct FeaturesRun {
    pub set: CandidateSet,
    pub scene: PathBuf,
    pub stats: ImportStats,
    pub import_s: f64,
    pub bvh_s: f64,
    /// Import to the end of the features, seconds.
    pub total_s: f64,
}

/// `lpnn features`: a level's candidates, written as JSON with the feature matrix beside it.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "clap", derive(clap::Args))]
pub struct FeaturesOptions {
    #[cfg_attr(feature = "clap", command(flatten))]
    pub scene: SceneOptions,
    #[cfg_attr(feature = "clap", command(flatten))]
    pub backend: BackendOptions,
    #[cfg_attr(feature = "clap", command(flatten))]
    pub lattice: LatticeOptions,
    /// Output JSON; the feature matrix goes beside it with the extension .npy.
    #[cfg_attr(feature = "clap", arg(long))]
    pub out: PathBuf,
}

impl FeaturesOptions {
    /// The `.npy` beside [`FeaturesOptions::out`].
    pub fn npy(&self) -> PathBuf {
        self.out.with_extension("npy")
    }

    /// Checks both outputs, loads the level, bakes the candidates and writes the two files.
    pub fn run(&self, progress: &Progress) -> Result<FeaturesRun, RunError> {
        let (npy, backend) = (self.npy(), self.backend.backend);
        let files = [self.out.clone(), npy.clone()];
        self.scene.one_lighting("features")?;
        self.lattice.lattice_only("features")?;
        let source = self.scene.source()?;
        let mut outputs = Outputs::check(&source.files_read(), &files, &[])?;
        let settings = self.lattice.chain(&self.scene)?;
        let level = source.load(backend, progress)?;
        let opened = level.open(backend, progress)?;
        let done = bake_features(&level, opened.backend(), &settings, progress)?;
        warn_fell_back(&opened, progress);
        let name = npy.file_name().map(|n| n.to_string_lossy().into_owned());
        let (json, matrix) =
            candidates_files(&done.set, &settings, &self.scene.scene, name.as_deref());
        outputs.set(&npy, matrix)?;
        outputs.set(&self.out, json)?;
        outputs.commit()?;
        Ok(done)
    }
}

/// Classifies, bakes and featurizes `level`'s candidates with `settings`.
pub fn bake_features(
    level: &Level,
    backend: &dyn BakeBackend,
    settings: &ChainSettings,
    progress: &Progress,
) -> Result<FeaturesRun, ChainError> {
    let t0 = Instant::now();
    let tracer = level.tracer();
    let set = bake_candidates(&tracer, backend, settings, progress)?;
    Ok(FeaturesRun {
        set,
        scene: level.scene.source.clone(),
        stats: level.scene.stats,
        import_s: level.import_s,
        bvh_s: level.bvh_s,
        total_s: level.import_s + level.bvh_s + t0.elapsed().as_secs_f64(),
    })
}

impl std::fmt::Display for FeaturesRun {
    /// The level, the candidates by class, what the import skipped, the stage times.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (s, c, t) = (&self.stats, &self.set.counts, &self.set.timings);
        writeln!(
            f,
            "{}: {} triangles, {} lights; {} candidates: {} free, {} inside geometry, {} enclosed and {} at a light (left out)",
            self.scene.display(),
            s.triangles,
            s.lights,
            c.total,
            c.free,
            c.inside_geometry,
            c.enclosed,
            c.at_light
        )?;
        if c.unreachable > 0 {
            writeln!(
                f,
                "{} free candidates lie outside the reach region (left out, not baked)",
                c.unreachable
            )?;
        }
        if s.skipped_point_line_primitives + s.skipped_degenerate_triangles > 0 {
            writeln!(
                f,
                "skipped {} point/line primitives and {} zero-area triangles",
                s.skipped_point_line_primitives, s.skipped_degenerate_triangles
            )?;
        }
        write!(
            f,
            "import {:.2}s, bvh {:.2}s, classify {:.2}s, radiance {:.2}s, features {:.2}s, total {:.2}s",
            self.import_s, self.bvh_s, t.classify_s, t.radiance_s, t.features_s, self.total_s
        )
    }
}

//! `lpnn eval`: a layout file (or a candidates file) measured in its scene.

use crate::backend::open::Choice;
use crate::io::parse_probes;
use crate::job::error::RunError;
use crate::job::eval_points::EvalSettings;
use crate::job::level::warn_fell_back;
use crate::job::options::{BackendOptions, EvalOptions, SceneOptions};
use crate::job::{ProbeEvaluation, evaluate_probes};
use lpnn_core::progress::Progress;
use std::path::{Path, PathBuf};

/// `lpnn eval`: a layout and where to measure it.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "clap", derive(clap::Args))]
pub struct EvalFileOptions {
    #[cfg_attr(feature = "clap", command(flatten))]
    pub scene: SceneOptions,
    #[cfg_attr(feature = "clap", command(flatten))]
    pub backend: BackendOptions,
    /// The layout from `lpnn bake`, or a candidates file from `lpnn features` (its free
    /// candidates are the probes).
    #[cfg_attr(feature = "clap", arg(long))]
    pub layout: PathBuf,
    #[cfg_attr(feature = "clap", command(flatten))]
    pub eval: EvalOptions,
}

impl EvalFileOptions {
    pub fn run(&self, progress: &Progress) -> Result<ProbeEvaluation, RunError> {
        let (s, b) = (&self.scene, self.backend.backend);
        evaluate_file(s, b, &self.layout, &self.eval, progress)
    }
}

/// Reads `layout`, warns where it does not look like `scene`'s (another scene's name or
/// bounds), and measures it at `eval`'s points with references of the layout's bounces
/// unless `scene` sets them.
pub fn evaluate_file(
    scene: &SceneOptions,
    backend: Choice,
    layout: &Path,
    eval: &EvalOptions,
    progress: &Progress,
) -> Result<ProbeEvaluation, RunError> {
    // Without --reach, the layout is measured where it was placed: the reach it records.
    // Read once: for the reach here, for the probes once the scene is loaded (whose errors, if
    // any, come first).
    let bytes = crate::io::probe_file::read_bytes(layout);
    let recorded = match (&scene.reach, &bytes) {
        (None, Ok(bytes)) => crate::io::probes::recorded_reach(bytes),
        _ => None,
    };
    let scene = &match &recorded {
        Some(r) => SceneOptions {
            reach: Some(lpnn_core::reach::ReachSpec {
                reach: r.reach,
                node: r.node.clone(),
            }),
            ..scene.clone()
        },
        None => scene.clone(),
    };
    if recorded.is_some() {
        progress.warning(&format!(
            "{}: measured in the reach it was baked for ({}); --reach volume measures the whole free space",
            layout.display(),
            scene.reach()
        ));
    }
    let level = scene.source()?.load(backend, progress)?;
    let s = &level.scene;
    let bounds = (s.to_world(s.bounds_min), s.to_world(s.bounds_max));
    let probes = parse_probes(layout, &bytes?, bounds)?;
    for why in probes.mismatches(&scene.scene, bounds) {
        progress.warning(&format!(
            "{}: {why}; is it this scene's layout?",
            layout.display()
        ));
    }
    let settings = EvalSettings {
        bounces: scene.bounces.unwrap_or(probes.bounces),
        seed: scene.seed,
        ..eval.settings(probes.samples, scene)?
    };
    let opened = level.open(backend, progress)?;
    let done = evaluate_probes(
        &level.tracer(),
        opened.backend(),
        &probes,
        &settings,
        progress,
    )?;
    warn_fell_back(&opened, progress);
    Ok(done)
}

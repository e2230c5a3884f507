//! `lpnn eval`: a layout file (or a candidates file) measured in its scene.

use crate::backend::open::Choice;
use crate::io::parse_probes;
use crate::job::ProbeEvaluation;
use crate::job::error::RunError;
use crate::job::eval_points::EvalSettings;
use crate::job::level::warn_fell_back;
use crate::job::options::{BackendOptions, EvalOptions, SceneOptions};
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
    let mut level = scene.source()?.load(backend, progress)?;
    let s = &level.scene;
    let bounds = (s.to_world(s.bounds_min), s.to_world(s.bounds_max));
    let probes = parse_probes(layout, &bytes?, bounds)?;
    let names = scenarios_to_measure(&mut level, &probes, scene.scenarios.as_deref(), layout)?;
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
    let tracers = level.tracers();
    let refs: Vec<&crate::trace::Tracer> = tracers.iter().collect();
    let done = crate::job::evaluate_probes_lit(
        &refs,
        &names,
        opened.backend(),
        &probes,
        &settings,
        progress,
    )?;
    warn_fell_back(&opened, progress);
    Ok(done)
}

/// The lighting scenarios a layout is measured under, set on `level` in the layout's order:
/// those of `--scenarios` (`given`), which must hold every scenario the layout has, or else the
/// settings the layout recorded. Returns their names (empty for a layout of one lighting).
fn scenarios_to_measure(
    level: &mut crate::job::level::Level,
    probes: &crate::io::ProbeFile,
    given: Option<&Path>,
    layout: &Path,
) -> Result<Vec<String>, RunError> {
    use crate::trace::scenario::{ScenarioError, ScenarioSpec, Scenarios};
    let names: Vec<String> = probes.scenarios.iter().map(|(n, _, _)| n.clone()).collect();
    let fail = |message: String| {
        RunError::Level(crate::job::level::LevelError::Scenario(
            ScenarioError::Read {
                path: layout.to_path_buf(),
                message,
            },
        ))
    };
    if names.is_empty() {
        if given.is_some() {
            return Err(fail(
                "the layout holds one lighting; --scenarios measures a layout baked for scenarios (bake it with --scenarios)".into(),
            ));
        }
        return Ok(names);
    }
    let lit = match given {
        // Loaded with the level, in the file's order: put them in the layout's.
        Some(path) => {
            let mut by_name = std::mem::take(&mut level.lit);
            let mut out = Vec::new();
            for n in &names {
                let Some(k) = by_name.iter().position(|l| &l.spec.name == n) else {
                    return Err(fail(format!(
                        "scenario {n:?} of the layout is not in {}",
                        path.display()
                    )));
                };
                out.push(by_name.swap_remove(k));
            }
            out
        }
        None => {
            let specs = probes
                .scenarios
                .iter()
                .enumerate()
                .map(|(k, (_, settings, _))| {
                    serde_json::from_value::<ScenarioSpec>(settings.clone())
                        .map_err(|e| fail(format!("scenarios[{k}].settings: {e}")))
                })
                .collect::<Result<Vec<_>, _>>()?;
            Scenarios::new(layout, specs)
                .and_then(|s| s.resolve(&level.scene, &level.sky))
                .map_err(|e| RunError::Level(e.into()))?
        }
    };
    level.lit = lit;
    Ok(names)
}

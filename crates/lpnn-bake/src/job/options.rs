//! The options every run is described by, as a user names them: the scene and its light
//! ([`SceneOptions`]), the candidate lattice ([`LatticeOptions`]), the evaluation points
//! ([`EvalOptions`]), the backend ([`BackendOptions`]) and the target ([`TargetOptions`]).
//! Each turns into the settings of its stage, checked. With the cargo feature `clap` they are
//! also `clap::Args`, so that the `lpnn` binary's options and these docs are the same text.

use crate::backend::open::Choice;
use crate::chain::{ChainError, ChainSettings};
use crate::job::eval_points::EvalSettings;
use crate::job::level::{SceneSource, SkySource};
use crate::job::{BakeJob, JobTarget};
use crate::scene::import::ImportOptions;
use glam::DVec3;
use lpnn_core::candidates::Density;
use lpnn_core::reach::ReachSpec;
use std::path::PathBuf;

/// The `samples` limit, as clap's range takes it.
#[cfg(feature = "clap")]
const MAX_SAMPLES: i64 = lpnn_core::sphere::MAX_SAMPLES as i64;

/// An option given a value no run can take.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum OptionError {
    #[error("sky {0:?}: expected 3 finite comma-separated numbers (R,G,B)")]
    Sky(Vec<f64>),
    #[error(
        "--scenarios: {0} bakes the scene's own lighting; lighting scenarios are for bake, compare and eval"
    )]
    ScenariosUnsupported(&'static str),
    #[error(
        "--surface-candidates: {0} takes the lattice's candidates only; candidates beside surfaces are for bake and compare"
    )]
    SurfaceUnsupported(&'static str),
    #[error(
        "bounds {0:?}: expected 6 finite comma-separated numbers (minx,miny,minz,maxx,maxy,maxz)"
    )]
    Bounds(Vec<f64>),
    #[error("bounds {bounds:?}")]
    BadBounds {
        bounds: Vec<f64>,
        #[source]
        source: ChainError,
    },
    #[error("leak weight {0}: expected a finite number of at least 0")]
    LeakWeight(f64),
    #[error(transparent)]
    Chain(#[from] ChainError),
    #[error("evaluation points {eps}, reference samples {ref_samples}")]
    Eval {
        eps: usize,
        ref_samples: u32,
        #[source]
        source: ChainError,
    },
}

/// The level and its light.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::Args))]
pub struct SceneOptions {
    /// The level, glTF 2.0 (.gltf or .glb). Axes and units are glTF's: +Y up, metres.
    #[cfg_attr(feature = "clap", arg(long))]
    pub scene: PathBuf,
    /// Constant sky radiance for rays that leave the scene, "R,G,B" (default: no sky, black).
    #[cfg_attr(
        feature = "clap",
        arg(
            long,
            conflicts_with = "env",
            value_delimiter = ',',
            allow_hyphen_values = true
        )
    )]
    pub sky: Option<Vec<f64>>,
    /// Equirectangular OpenEXR environment for rays that leave the scene.
    #[cfg_attr(feature = "clap", arg(long))]
    pub env: Option<PathBuf>,
    /// Seed of every random choice (a whole number, 0 to 2^64 - 1).
    #[cfg_attr(feature = "clap", arg(long, default_value_t = 0, value_parser = parse_seed))]
    pub seed: u64,
    /// Surface bounces of light followed (default 2; `eval` defaults to the layout's).
    #[cfg_attr(feature = "clap", arg(long))]
    pub bounces: Option<u32>,
    /// Bake even a scene with no light at all (no lights, no emissive surface, no sky), whose
    /// probes are all zero and whose every error reads 0%.
    #[cfg_attr(feature = "clap", arg(long))]
    pub allow_unlit: bool,
    /// Read buffer and image URIs that leave the scene's folder (refused by default).
    #[cfg_attr(feature = "clap", arg(long))]
    pub allow_outside_uris: bool,
    /// Where the player goes: `volume` (all free space), `walkable[=H0,H1]` (H0 to H1 m above
    /// surfaces facing up within 45 degrees; default 0.1,2.5) or `mesh=NODE` (the inside of a
    /// closed mesh, or the band above an open one such as a navigation mesh; the node is not
    /// geometry). Candidates outside are not baked, and the error is measured inside.
    /// Default: `volume`; for `eval`, the reach the layout was baked for.
    #[cfg_attr(feature = "clap", arg(long, value_parser = parse_reach))]
    pub reach: Option<ReachSpec>,
    /// Lighting scenarios, a JSON file (see the README): one set of probes placed for all of
    /// them, each scenario's SH in the layout. Default: the scene's own lighting.
    #[cfg_attr(feature = "clap", arg(long))]
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scenarios: Option<PathBuf>,
}

/// A `--reach` value, or what it should look like.
#[cfg(feature = "clap")]
fn parse_reach(s: &str) -> Result<ReachSpec, String> {
    s.parse()
        .map_err(|e: lpnn_core::reach::ReachError| e.to_string())
}

/// A seed: any whole number from 0 to 2^64 - 1, said so when it is not one.
#[cfg(feature = "clap")]
fn parse_seed(s: &str) -> Result<u64, String> {
    s.trim()
        .parse::<u64>()
        .map_err(|_| format!("a seed is a whole number from 0 to {}", u64::MAX))
}

impl SceneOptions {
    /// Refuses `--scenarios` for a command (`what`) that bakes one lighting.
    pub fn one_lighting(&self, what: &'static str) -> Result<(), OptionError> {
        match self.scenarios {
            Some(_) => Err(OptionError::ScenariosUnsupported(what)),
            None => Ok(()),
        }
    }

    /// The reach asked for (`volume` when none is).
    pub fn reach(&self) -> ReachSpec {
        self.reach.clone().unwrap_or_default()
    }

    /// The scene, its sky and what the importer may read.
    pub fn source(&self) -> Result<SceneSource, OptionError> {
        let sky = match (&self.sky, &self.env) {
            (Some(c), _) if c.len() != 3 => return Err(OptionError::Sky(c.clone())),
            (Some(c), _) => SkySource::Constant([c[0], c[1], c[2]]),
            (None, Some(p)) => SkySource::Env(p.clone()),
            (None, None) => SkySource::None,
        };
        Ok(SceneSource {
            scene: self.scene.clone(),
            sky,
            import: ImportOptions {
                allow_outside_folder: self.allow_outside_uris,
            },
            allow_unlit: self.allow_unlit,
            region: self.reach().node,
            scenarios: self.scenarios.clone(),
        })
    }
}

/// The candidate lattice and its bake.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::Args))]
pub struct LatticeOptions {
    /// Candidate spacing, metres.
    #[cfg_attr(feature = "clap", arg(long, conflicts_with = "resolution"))]
    pub spacing: Option<f32>,
    /// Candidate cells along the longest axis of the bounds (default 16 when no spacing).
    #[cfg_attr(feature = "clap", arg(long))]
    pub resolution: Option<u32>,
    /// Candidate box in world metres, "minx,miny,minz,maxx,maxy,maxz" (default: the scene's bounds).
    #[cfg_attr(
        feature = "clap",
        arg(long, value_delimiter = ',', allow_hyphen_values = true)
    )]
    pub bounds: Option<Vec<f64>>,
    /// Directions per candidate (1 to 1048576).
    #[cfg_attr(feature = "clap", arg(long, default_value_t = 256, value_parser = clap::value_parser!(u32).range(1..=MAX_SAMPLES)))]
    pub samples: u32,
    /// Add candidates an eighth of a spacing in front of the floors and ceilings (`floors`,
    /// the default) or of every surface, walls too (`all`), that the lattice's candidates face
    /// within one spacing, so that probes can stand just above a floor or on each side of a
    /// slab. More candidates to bake (a fifth more in rooms with floors, about half with
    /// walls); not with tiles or `features`.
    #[cfg_attr(
        feature = "clap",
        arg(long, num_args = 0..=1, default_missing_value = "floors", value_name = "floors|all")
    )]
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub surface_candidates: Option<lpnn_core::candidates::SurfaceFaces>,
}

impl Default for LatticeOptions {
    fn default() -> Self {
        LatticeOptions {
            spacing: None,
            resolution: None,
            bounds: None,
            samples: 256,
            surface_candidates: None,
        }
    }
}

impl LatticeOptions {
    /// Refuses `--surface-candidates` for a command (`what`) that takes the lattice's
    /// candidates only (`features`).
    pub fn lattice_only(&self, what: &'static str) -> Result<(), OptionError> {
        match self.surface_candidates {
            Some(_) => Err(OptionError::SurfaceUnsupported(what)),
            None => Ok(()),
        }
    }

    /// The chain's settings for `scene`'s seed, bounces and unlit choice, checked.
    pub fn chain(&self, scene: &SceneOptions) -> Result<ChainSettings, OptionError> {
        let mut settings = ChainSettings::default().with_seed(scene.seed);
        settings.radiance.samples = self.samples;
        settings.radiance.bounces = scene.bounces.unwrap_or(2);
        settings.allow_unlit = scene.allow_unlit;
        settings.reach = scene.reach().reach;
        settings.surface = self.surface_candidates;
        settings.density = match (self.spacing, self.resolution) {
            (Some(sp), _) => Density::Spacing(sp),
            (None, r) => Density::Resolution(r.unwrap_or(16)),
        };
        if let Some(v) = &self.bounds {
            if v.len() != 6 || v.iter().any(|x| !x.is_finite()) {
                return Err(OptionError::Bounds(v.clone()));
            }
            settings.bounds = Some((DVec3::new(v[0], v[1], v[2]), DVec3::new(v[3], v[4], v[5])));
            settings.check().map_err(|source| OptionError::BadBounds {
                bounds: v.clone(),
                source,
            })?;
        }
        settings.check()?;
        Ok(settings)
    }
}

/// The evaluation points that measure a layout.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::Args))]
pub struct EvalOptions {
    /// Evaluation points (EPs).
    #[cfg_attr(feature = "clap", arg(long, default_value_t = 256))]
    pub eps: usize,
    /// Directions of the reference bake at the EPs (default: 4x the probes').
    #[cfg_attr(feature = "clap", arg(long, value_parser = clap::value_parser!(u32).range(1..=MAX_SAMPLES)))]
    pub ref_samples: Option<u32>,
}

impl Default for EvalOptions {
    fn default() -> Self {
        EvalOptions {
            eps: 256,
            ref_samples: None,
        }
    }
}

impl EvalOptions {
    /// EP settings for probes of `samples` directions (references at 4x by default, within
    /// the limit), checked.
    pub fn settings(
        &self,
        samples: u32,
        scene: &SceneOptions,
    ) -> Result<EvalSettings, OptionError> {
        let base = EvalSettings::for_probes(samples);
        let settings = EvalSettings {
            eps: self.eps,
            ref_samples: self.ref_samples.unwrap_or(base.ref_samples),
            allow_unlit: scene.allow_unlit,
            reach: scene.reach().reach,
            ..base
        };
        settings.check().map_err(|source| OptionError::Eval {
            eps: self.eps,
            ref_samples: settings.ref_samples,
            source,
        })?;
        Ok(settings)
    }
}

/// Where the bake runs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::Args))]
pub struct BackendOptions {
    /// Baking backend. `auto` leaves out software adapters such as lavapipe, which are slower
    /// than the CPU backend; `gpu` takes them.
    #[cfg_attr(feature = "clap", arg(long, value_enum, default_value_t = Choice::Auto))]
    pub backend: Choice,
}

/// How many probes to keep (at most one of the three; none: R_t 0.5).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::Args))]
pub struct TargetOptions {
    /// Share of the free candidates to remove, in [0, 1): keeps round((1 - R_t) N) [default: 0.5].
    #[cfg_attr(feature = "clap", arg(long, conflicts_with_all = ["budget", "max_error"], allow_negative_numbers = true))]
    pub rt: Option<f64>,
    /// Exact number of probes to keep.
    #[cfg_attr(feature = "clap", arg(long, conflicts_with = "max_error"))]
    pub budget: Option<usize>,
    /// Keep as few probes as hold the cost error (display error by default) at or below this
    /// percentage at the driving evaluation points (lpnn and greedy).
    #[cfg_attr(feature = "clap", arg(long))]
    pub max_error: Option<f64>,
}

impl TargetOptions {
    /// The target asked for, if any.
    pub fn target(&self) -> Option<JobTarget> {
        match (self.rt, self.budget, self.max_error) {
            (Some(rt), _, _) => Some(JobTarget::Rt(rt)),
            (_, Some(b), _) => Some(JobTarget::Budget(b)),
            (_, _, e) => e.map(JobTarget::MaxError),
        }
    }
}

/// Everything `lpnn bake` takes besides the method and the output files.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::Args))]
pub struct BakeOptions {
    #[cfg_attr(feature = "clap", command(flatten))]
    pub scene: SceneOptions,
    #[cfg_attr(feature = "clap", command(flatten))]
    pub backend: BackendOptions,
    #[cfg_attr(feature = "clap", command(flatten))]
    pub lattice: LatticeOptions,
    #[cfg_attr(feature = "clap", command(flatten))]
    pub target: TargetOptions,
    #[cfg_attr(feature = "clap", command(flatten))]
    pub eval: EvalOptions,
    /// The error greedy minimises and the maximum error bounds: display (the headline), rgb,
    /// luminance or chrominance (VVP21's own weights, weak in grey scenes).
    #[cfg_attr(feature = "clap", arg(long, default_value = "display"))]
    pub cost: lpnn_core::eval::CostMode,
    /// Skip the error at evaluation points (greedy needs them anyway).
    #[cfg_attr(feature = "clap", arg(long))]
    pub no_eval: bool,
    /// The price greedy and lpnn's polish put on light read through walls: each evaluation
    /// point's cost grows by this x its hidden weight x its cost read as black (0, the
    /// default: their cost alone; 1: an EP that reads all its light through walls costs as
    /// much as one that reads none).
    #[cfg_attr(feature = "clap", arg(long, default_value_t = 0.0))]
    pub leak_weight: f64,
    /// Under `--scenarios`: how greedy and lpnn's polish fold the scenarios' costs at each
    /// evaluation point, `mean`, `worst` or `balanced` (the mean, each scenario's cost
    /// against what a layout placed for it alone reaches; one more decimation per scenario).
    #[cfg_attr(feature = "clap", arg(long, default_value = "mean"))]
    #[serde(default, skip_serializing_if = "is_default")]
    pub scenario_cost: lpnn_core::placement::ScenarioCost,
    /// Bake the kept probes again with this many directions each after placement (1 to
    /// 1048576): the layout's SH carry less noise than the candidates' (`--samples`), which
    /// still rank them. Costs the kept probes x these directions; default: no final bake.
    #[cfg_attr(feature = "clap", arg(long, value_parser = clap::value_parser!(u32).range(1..=MAX_SAMPLES)))]
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub final_samples: Option<u32>,
    /// Greedy and lpnn's polish keep or drop lattice neighbours with a wall between them
    /// together (a probe kept on one side of a thin wall without its neighbour on the other
    /// is read through the wall); off by default.
    #[cfg_attr(feature = "clap", arg(long))]
    #[serde(default, skip_serializing_if = "is_default")]
    pub lattice_twins: bool,
}

fn is_default<T: Default + PartialEq>(x: &T) -> bool {
    *x == T::default()
}

impl BakeOptions {
    /// The library's job for these options, checked: the chain, the evaluation points, the
    /// cost, the seed and the leak weight. Its target is [`BakeJob::default`]'s: the caller's
    /// is [`TargetOptions::target`], else [`crate::job::default_target`] of its method.
    pub fn job(&self) -> Result<BakeJob, OptionError> {
        let chain = self.lattice.chain(&self.scene)?;
        crate::job::final_bake::check_final_samples(self.final_samples)?;
        Ok(BakeJob {
            eval: self.eval.settings(chain.radiance.samples, &self.scene)?,
            chain,
            evaluate: !self.no_eval,
            cost: self.cost,
            seed: self.scene.seed,
            leak_weight: self.leak_weight()?,
            scenario_cost: self.scenario_cost,
            final_samples: self.final_samples,
            lattice_twins: self.lattice_twins,
            ..BakeJob::default()
        })
    }

    /// The leak weight, checked: finite and at least 0.
    pub fn leak_weight(&self) -> Result<f64, OptionError> {
        match self.leak_weight {
            w if w.is_finite() && w >= 0.0 => Ok(w),
            w => Err(OptionError::LeakWeight(w)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn options_become_checked_settings() {
        let scene = SceneOptions {
            sky: Some(vec![1.0, 2.0]),
            ..SceneOptions::default()
        };
        assert!(matches!(scene.source(), Err(OptionError::Sky(_))));
        let l = LatticeOptions {
            bounds: Some(vec![-1.0, 0.0, 0.0]),
            ..LatticeOptions::default()
        };
        assert!(matches!(l.chain(&scene), Err(OptionError::Bounds(_))));
        let l = LatticeOptions {
            spacing: Some(0.5),
            ..LatticeOptions::default()
        };
        assert_eq!(l.chain(&scene).unwrap().density, Density::Spacing(0.5));
        let e = EvalOptions::default().settings(64, &scene).unwrap();
        assert_eq!(e.ref_samples, 256);
        assert!(
            EvalOptions {
                eps: 0,
                ..EvalOptions::default()
            }
            .settings(64, &scene)
            .is_err()
        );
        let t = TargetOptions {
            budget: Some(8),
            ..TargetOptions::default()
        };
        assert_eq!(t.target(), Some(JobTarget::Budget(8)));
        assert_eq!(TargetOptions::default().target(), None);
    }
}

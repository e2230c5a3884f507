//! A level ready to trace: what every run does first. [`SceneSource`] names the glTF file, its
//! sky and what the importer may read; [`SceneSource::load`] imports it, refuses a scene that
//! nothing lights (unless allowed), warns of a scale that is not a level's in metres, and builds
//! the BVH, each step reported as a stage ("import", "bvh") with its time.

use crate::backend::open::{Choice, OpenError, Opened, open, scene_bvh};
use crate::bvh::SceneBvh;
use crate::chain::{ChainError, check_lit};
use crate::scene::Scene;
use crate::scene::import::error::ImportError;
use crate::scene::import::{ImportOptions, files_read, load_with};
use crate::trace::sky::{Sky, SkyError};
use lpnn_core::progress::Progress;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// A level larger than this (metres) is probably authored in millimetres or centimetres.
const LARGEST_LEVEL_M: f32 = 2000.0;
/// A level smaller than this (metres) is probably not in metres.
const SMALLEST_LEVEL_M: f32 = 0.05;

/// The sky rays that leave the scene see.
#[derive(Clone, Debug, Default, PartialEq)]
pub enum SkySource {
    /// Black (closed levels lit by their own lights).
    #[default]
    None,
    /// Constant linear RGB radiance, in the units of the scene's emission (f64, so that a
    /// value beyond f32's range is refused as too bright rather than read as infinite).
    Constant([f64; 3]),
    /// An equirectangular OpenEXR map ([`Sky::from_exr`]).
    Env(PathBuf),
}

/// Where a run's geometry and light come from.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SceneSource {
    /// glTF 2.0 (.gltf or .glb): right-handed, +Y up, metres.
    pub scene: PathBuf,
    pub sky: SkySource,
    pub import: ImportOptions,
    /// Bake a scene with no light at all instead of refusing it.
    pub allow_unlit: bool,
    /// The name of the nodes whose mesh marks the reach region (`--reach mesh=NAME`): taken
    /// out of the geometry at load ([`Scene::take_region`]).
    pub region: Option<String>,
    /// A lighting scenarios file ([`crate::trace::scenario`]): the level is baked under each.
    pub scenarios: Option<PathBuf>,
}

/// Why a level cannot be loaded.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LevelError {
    #[error(transparent)]
    Import(#[from] ImportError),
    #[error(transparent)]
    Sky(#[from] SkyError),
    #[error("sky radiance ({}, {}, {}): {why}", .rgb[0], .rgb[1], .rgb[2])]
    SkyRadiance { rgb: [f64; 3], why: &'static str },
    #[error("{}", .scene.display())]
    Unlit {
        scene: PathBuf,
        #[source]
        source: ChainError,
    },
    #[error(transparent)]
    Region(#[from] crate::scene::RegionError),
    #[error(transparent)]
    Scenario(#[from] crate::trace::scenario::ScenarioError),
    #[error(transparent)]
    Cancelled(#[from] lpnn_core::progress::Cancelled),
}

/// An imported level, its sky and its BVH, with the seconds each took.
pub struct Level {
    pub scene: Scene,
    pub sky: Sky,
    pub bvh: SceneBvh,
    /// Its lighting scenarios, resolved (empty without a scenarios file: the scene as it is).
    pub lit: Vec<crate::trace::scenario::Lit>,
    /// Import and sky, seconds.
    pub import_s: f64,
    pub bvh_s: f64,
}

impl Level {
    /// The backend `choice` asks for, for this level; why `Auto` stays on the CPU is told to
    /// the observer as a warning.
    pub fn open(&self, choice: Choice, progress: &Progress) -> Result<Opened, OpenError> {
        let tracer = self.tracer();
        let opened = open(choice, &tracer)?;
        opened.warnings.iter().for_each(|w| progress.warning(w));
        Ok(opened)
    }

    pub fn tracer(&self) -> crate::trace::Tracer<'_> {
        crate::trace::Tracer::new(&self.scene, &self.bvh, &self.sky)
    }

    /// One tracer per lighting scenario (sharing the BVH), or the scene's own without
    /// scenarios.
    pub fn tracers(&self) -> Vec<crate::trace::Tracer<'_>> {
        match self.lit.is_empty() {
            true => vec![self.tracer()],
            false => self
                .lit
                .iter()
                .map(|l| crate::trace::Tracer::new(&l.scene, &self.bvh, &l.sky))
                .collect(),
        }
    }

    /// Each scenario's name and settings as the layout records them (empty without
    /// scenarios).
    pub fn scenario_records(&self) -> Vec<(String, serde_json::Value)> {
        self.lit
            .iter()
            .map(|l| {
                let settings = serde_json::to_value(&l.spec).expect("a scenario serialises");
                (l.spec.name.clone(), settings)
            })
            .collect()
    }
}

/// Tells the observer that the GPU failed during a bake and the CPU finished it, if it did.
pub fn warn_fell_back(opened: &Opened, progress: &Progress) {
    if let Some(why) = opened.fell_back() {
        progress.warning(&format!(
            "the GPU failed ({why}); the CPU finished the bake"
        ));
    }
}

impl SceneSource {
    pub fn new(scene: impl AsRef<Path>) -> SceneSource {
        SceneSource {
            scene: scene.as_ref().to_path_buf(),
            ..SceneSource::default()
        }
    }

    /// Every file a run reads: the scene with the buffers and images it names, and the
    /// environment map (outputs are checked against them before any work).
    pub fn files_read(&self) -> Vec<PathBuf> {
        let mut v = files_read(&self.scene);
        if let SkySource::Env(p) = &self.sky {
            v.push(p.clone());
        }
        if let Some(p) = &self.scenarios {
            match crate::trace::scenario::Scenarios::read(p) {
                Ok(s) => v.extend(s.files_read()),
                Err(_) => v.push(p.clone()),
            }
        }
        v
    }

    /// The sky, checked: a constant one finite, not negative, and at most
    /// [`crate::scene::MAX_RADIANCE`] ([`Sky::constant`]).
    pub fn load_sky(&self) -> Result<Sky, LevelError> {
        match &self.sky {
            SkySource::None => Ok(Sky::None),
            SkySource::Constant(rgb) => {
                Sky::constant(*rgb).map_err(|why| LevelError::SkyRadiance { rgb: *rgb, why })
            }
            SkySource::Env(p) => Ok(Sky::from_exr(p)?),
        }
    }

    /// Imports the level and builds its BVH; `backend` says whether a GPU may upload it (then
    /// the binary tree is kept for the upload rather than built twice).
    pub fn load(&self, backend: Choice, progress: &Progress) -> Result<Level, LevelError> {
        let t0 = Instant::now();
        // A scenarios file's syntax is checked before the scene is read, its names after.
        let scenarios = self
            .scenarios
            .as_ref()
            .map(|p| crate::trace::scenario::Scenarios::read(p))
            .transpose()?;
        let (scene, sky) = self.import(progress)?;
        let lit = match &scenarios {
            Some(s) => s.resolve(&scene, &sky)?,
            None => Vec::new(),
        };
        let import_s = t0.elapsed().as_secs_f64();
        progress.check()?;
        let t1 = Instant::now();
        let stage = progress.start("bvh", None);
        let bvh = scene_bvh(&scene, backend);
        drop(stage);
        Ok(Level {
            scene,
            sky,
            bvh,
            lit,
            import_s,
            bvh_s: t1.elapsed().as_secs_f64(),
        })
    }

    /// What [`SceneSource::load`] does before the BVH: the scene imported (its region nodes
    /// taken out), its sky, both checked.
    pub fn import(&self, progress: &Progress) -> Result<(Scene, Sky), LevelError> {
        let stage = progress.start("import", None);
        let sky = self.load_sky()?;
        let mut scene = load_with(&self.scene, self.import)?;
        if let Some(name) = &self.region {
            scene.take_region(name)?;
        }
        drop(stage);
        // With scenarios each is checked for light instead (the scene's own light may be none:
        // every scenario adds its sun).
        check_lit(&scene, &sky, self.allow_unlit || self.scenarios.is_some()).map_err(
            |source| LevelError::Unlit {
                scene: self.scene.clone(),
                source,
            },
        )?;
        warn_scale(&scene, &self.scene, progress);
        Ok((scene, sky))
    }
}

/// Warns of a scene whose size is not a level's in metres.
fn warn_scale(scene: &Scene, path: &Path, progress: &Progress) {
    let size = (scene.bounds_max - scene.bounds_min).max_element();
    if size > LARGEST_LEVEL_M {
        progress.warning(&format!(
            "{} is {size:.0} m across. glTF is in metres: a level authored in millimetres or \
             centimetres reads 1000 or 100 times too large. Rescale it at export; the lattice's \
             spacing and bounds are read in the scene's units, as metres",
            path.display()
        ));
    } else if size < SMALLEST_LEVEL_M {
        progress.warning(&format!(
            "{} is {:.1} mm across: is it a level in metres? The lattice's spacing and bounds are \
             read in the scene's units, as metres",
            path.display(),
            size * 1000.0
        ));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    #[test]
    fn a_constant_sky_is_checked() {
        let with = |rgb| SceneSource {
            sky: SkySource::Constant(rgb),
            ..SceneSource::new("x.glb")
        };
        assert_eq!(
            with([0.5, 1.0, 2.0]).load_sky().unwrap(),
            Sky::Constant(Vec3::new(0.5, 1.0, 2.0))
        );
        for (rgb, why) in [
            ([-1.0, 0.0, 0.0], "negative"),
            ([f64::NAN, 0.0, 0.0], "finite"),
            ([2e15, 0.0, 0.0], "overflows"),
        ] {
            let e = with(rgb).load_sky().unwrap_err().to_string();
            assert!(e.contains(why), "{e}");
        }
    }
}

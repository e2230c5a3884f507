//! Lighting scenarios: several lightings of one level's geometry (day and night, lamps on and
//! off), baked together so that one set of probe positions serves them all and an engine can
//! blend their SH.
//!
//! A scenarios file is JSON (`--scenarios FILE`; TOML is not read: no TOML parser is among the
//! project's pinned crates):
//!
//! ```json
//! { "scenarios": [
//!     { "name": "day", "sky": [0.8, 0.9, 1.2], "lights": ["sun"] },
//!     { "name": "night", "sky": [0, 0, 0], "exclude": ["sun"], "scale": { "lamp_*": 2 },
//!       "emissive": { "window_glow": 0 } },
//!     { "name": "dusk", "exclude": ["sun"], "sun": { "direction": [1, -0.2, 0],
//!       "color": [1, 0.6, 0.4], "illuminance": 2000 } }
//! ] }
//! ```
//!
//! Per scenario: `name` (unique); the sky, `sky` (constant linear RGB radiance) or `env` (an
//! equirectangular OpenEXR map, relative to the scenarios file), the run's own sky when neither
//! is given; `lights`, the node-name patterns of the `KHR_lights_punctual` lights that are on
//! (all when absent; `*` any run of characters, `?` one), then `exclude`, patterns of lights
//! turned off; `scale`, a factor per light pattern (every matching pattern multiplies);
//! `emissive`, a factor per material-name pattern (0 turns an emissive material off); `sun`, a
//! directional light added to the scenario: `direction` the way its light travels (world
//! axes: glTF's, +Y up), `color` linear RGB (white by default), `illuminance` in lux.
//!
//! Everything is checked before any work ([`Scenarios::resolve`]): a pattern that matches no
//! light or material (the names there are listed), two scenarios of one name, a factor that is
//! negative or not finite, a scenario that lights nothing.
//!
//! Each scenario is the scene with its lights and emission changed ([`Lit::scene`]): geometry
//! is shared by value (each scenario holds its own copy of the triangle arrays; the BVH, the
//! candidates, their classes and the evaluation points are built once and shared).
//!
//! Pattern matching is written here: `*` and `?` over node names need no crate (none is
//! pinned), and the rules are the few above.

use crate::scene::{Light, LightKind, MAX_RADIANCE, Scene};
use crate::trace::sky::{Sky, SkyError};
use glam::{DVec3, Vec3};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The most scenarios one file may hold (each is a radiance bake of every candidate).
pub const MAX_SCENARIOS: usize = 64;

/// One scenario as the file gives it (and as the layout records it).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioSpec {
    pub name: String,
    /// Constant sky radiance, linear RGB.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sky: Option<[f64; 3]>,
    /// An equirectangular OpenEXR sky, relative to the scenarios file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub env: Option<PathBuf>,
    /// Node-name patterns of the lights that are on; all when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lights: Option<Vec<String>>,
    /// Node-name patterns of lights turned off.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub exclude: Vec<String>,
    /// Intensity factor per light pattern.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub scale: BTreeMap<String, f64>,
    /// Emission factor per material-name pattern.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub emissive: BTreeMap<String, f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sun: Option<SunSpec>,
}

/// A directional light a scenario adds.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SunSpec {
    /// The way the light travels, world axes (normalised here).
    pub direction: [f64; 3],
    #[serde(default = "white")]
    pub color: [f64; 3],
    /// Lux.
    pub illuminance: f64,
}

fn white() -> [f64; 3] {
    [1.0; 3]
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileBody {
    scenarios: Vec<ScenarioSpec>,
}

/// A scenarios file, read.
#[derive(Clone, Debug, PartialEq)]
pub struct Scenarios {
    /// Where it was read from (skies' paths are relative to it).
    pub path: PathBuf,
    pub specs: Vec<ScenarioSpec>,
}

/// A scenario ready to bake: the scene as it lights it, and its sky.
#[derive(Clone, Debug)]
pub struct Lit {
    pub spec: ScenarioSpec,
    pub scene: Scene,
    pub sky: Sky,
}

/// A scenarios file that cannot be used; every variant names the file, and the scenario and
/// field where there is one.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ScenarioError {
    #[error("{}: {message}", .path.display())]
    Read { path: PathBuf, message: String },
    #[error("{}: scenarios[{index}] {name:?}: {message}", .path.display())]
    Scenario {
        path: PathBuf,
        index: usize,
        name: String,
        message: String,
    },
    #[error("{}: scenarios[{index}] {name:?}: env", .path.display())]
    Sky {
        path: PathBuf,
        index: usize,
        name: String,
        #[source]
        source: SkyError,
    },
}

/// Whether `name` matches `pattern` (`*` any run of characters, `?` one character).
pub fn matches(pattern: &str, name: &str) -> bool {
    let (p, n): (Vec<char>, Vec<char>) = (pattern.chars().collect(), name.chars().collect());
    // The classic two-pointer match with backtracking to the last star: linear in practice.
    let (mut i, mut j, mut star, mut mark) = (0, 0, None, 0);
    while j < n.len() {
        if i < p.len() && (p[i] == '?' || p[i] == n[j]) {
            i += 1;
            j += 1;
        } else if i < p.len() && p[i] == '*' {
            star = Some(i);
            mark = j;
            i += 1;
        } else if let Some(s) = star {
            i = s + 1;
            mark += 1;
            j = mark;
        } else {
            return false;
        }
    }
    p[i..].iter().all(|c| *c == '*')
}

impl Scenarios {
    /// Reads and parses `path` (its syntax only; [`Scenarios::resolve`] checks it against a
    /// scene).
    pub fn read(path: &Path) -> Result<Scenarios, ScenarioError> {
        let fail = |message: String| ScenarioError::Read {
            path: path.to_path_buf(),
            message,
        };
        if let Some(why) = lpnn_core::files::not_regular(path) {
            return Err(fail(why.to_string()));
        }
        let bytes = std::fs::read(path).map_err(|e| fail(format!("cannot read: {e}")))?;
        let body: FileBody = serde_json::from_slice(&bytes).map_err(|e| {
            fail(format!(
                "line {}, column {}: {e} (a scenarios file is JSON: {{\"scenarios\": [{{\"name\": ...}}, ...]}})",
                e.line(),
                e.column()
            ))
        })?;
        Scenarios::new(path, body.scenarios)
    }

    /// Scenarios given in code (`path` names them in errors and anchors relative skies).
    pub fn new(path: &Path, specs: Vec<ScenarioSpec>) -> Result<Scenarios, ScenarioError> {
        let s = Scenarios {
            path: path.to_path_buf(),
            specs,
        };
        if s.specs.is_empty() {
            return Err(ScenarioError::Read {
                path: s.path,
                message: "\"scenarios\" is empty: give at least one".into(),
            });
        }
        if s.specs.len() > MAX_SCENARIOS {
            return Err(ScenarioError::Read {
                path: s.path.clone(),
                message: format!(
                    "{} scenarios: at most {MAX_SCENARIOS} (each is a bake of every candidate)",
                    s.specs.len()
                ),
            });
        }
        for (i, spec) in s.specs.iter().enumerate() {
            if spec.name.trim().is_empty() {
                return Err(s.err(i, "the name is empty".into()));
            }
            if let Some(j) = s.specs[..i].iter().position(|o| o.name == spec.name) {
                return Err(s.err(
                    i,
                    format!("the name is already scenarios[{j}]'s: names must be unique"),
                ));
            }
        }
        Ok(s)
    }

    fn err(&self, index: usize, message: String) -> ScenarioError {
        ScenarioError::Scenario {
            path: self.path.clone(),
            index,
            name: self.specs[index].name.clone(),
            message,
        }
    }

    /// Each scenario applied to `scene`, whose own sky is `sky` (the run's `--sky`/`--env`),
    /// all checked before anything is baked.
    pub fn resolve(&self, scene: &Scene, sky: &Sky) -> Result<Vec<Lit>, ScenarioError> {
        (0..self.specs.len())
            .map(|i| self.resolve_one(i, scene, sky))
            .collect()
    }

    fn resolve_one(&self, i: usize, scene: &Scene, base_sky: &Sky) -> Result<Lit, ScenarioError> {
        let spec = &self.specs[i];
        let err = |m: String| self.err(i, m);
        let light_name = |l: &Light| {
            l.node
                .and_then(|n| scene.node_names.get(n).cloned().flatten())
                .unwrap_or_default()
        };
        let names: Vec<String> = scene.lights.iter().map(light_name).collect();
        let listed = |v: &[String]| match v.is_empty() {
            true => "none".to_string(),
            false => v
                .iter()
                .map(|n| match n.is_empty() {
                    true => "(unnamed)".to_string(),
                    false => n.clone(),
                })
                .collect::<Vec<_>>()
                .join(", "),
        };
        let check_light_pattern = |field: &str, p: &str| {
            if names.iter().any(|n| matches(p, n)) {
                Ok(())
            } else {
                Err(err(format!(
                    "{field}: {p:?} matches no light; the scene's lights are on nodes: {}",
                    listed(&names)
                )))
            }
        };
        let factor = |field: &str, p: &str, x: f64| {
            if x.is_finite() && x >= 0.0 {
                Ok(())
            } else {
                Err(err(format!(
                    "{field}: {p:?} has factor {x}: it must be finite and at least 0"
                )))
            }
        };
        for p in spec.lights.iter().flatten() {
            check_light_pattern("lights", p)?;
        }
        for p in &spec.exclude {
            check_light_pattern("exclude", p)?;
        }
        for (p, x) in &spec.scale {
            check_light_pattern("scale", p)?;
            factor("scale", p, *x)?;
        }
        let materials: Vec<String> = scene
            .materials
            .iter()
            .map(|m| m.name.clone().unwrap_or_default())
            .collect();
        for (p, x) in &spec.emissive {
            if !materials.iter().any(|n| matches(p, n)) {
                return Err(err(format!(
                    "emissive: {p:?} matches no material; the scene's materials are: {}",
                    listed(&materials)
                )));
            }
            factor("emissive", p, *x)?;
        }

        let mut lit = scene.clone();
        lit.lights = Vec::new();
        for (l, name) in scene.lights.iter().zip(&names) {
            let on = spec
                .lights
                .as_ref()
                .is_none_or(|v| v.iter().any(|p| matches(p, name)))
                && !spec.exclude.iter().any(|p| matches(p, name));
            let k = factor_of(&spec.scale, name);
            let intensity = l.intensity.as_dvec3() * k;
            if intensity.max_element() > MAX_RADIANCE as f64 {
                return Err(err(format!(
                    "scale: the light on node {name:?} comes to {intensity} ({}), above the {MAX_RADIANCE:e} the bake's f32 sums hold",
                    unit(l.kind)
                )));
            }
            // A light scaled to zero is off: nothing is traced toward it.
            if on && intensity != DVec3::ZERO {
                lit.lights.push(Light {
                    intensity: intensity.as_vec3(),
                    ..*l
                });
            }
        }
        for (m, name) in lit.materials.iter_mut().zip(&materials) {
            let k = factor_of(&spec.emissive, name);
            let e = m.emissive.as_dvec3() * k;
            if e.max_element() > MAX_RADIANCE as f64 {
                return Err(err(format!(
                    "emissive: material {name:?} comes to {e}, above the {MAX_RADIANCE:e} the bake's f32 sums hold"
                )));
            }
            m.emissive = e.as_vec3();
        }
        if let Some(sun) = &spec.sun {
            let d = DVec3::from_array(sun.direction);
            if !(d.is_finite() && d.length() > 1e-9) {
                return Err(err(format!(
                    "sun: direction {d} is not a finite, non-zero vector"
                )));
            }
            let c = DVec3::from_array(sun.color);
            if !(c.is_finite() && c.min_element() >= 0.0) {
                return Err(err(format!("sun: color {c} must be finite and at least 0")));
            }
            if !(sun.illuminance.is_finite() && sun.illuminance >= 0.0) {
                return Err(err(format!(
                    "sun: illuminance {} lux must be finite and at least 0",
                    sun.illuminance
                )));
            }
            let intensity = c * sun.illuminance;
            if intensity.max_element() > MAX_RADIANCE as f64 {
                return Err(err(format!(
                    "sun: color x illuminance is {intensity} lux, above the {MAX_RADIANCE:e} the bake's f32 sums hold"
                )));
            }
            if intensity != DVec3::ZERO {
                lit.lights.push(Light {
                    kind: LightKind::Directional,
                    position: Vec3::ZERO,
                    direction: d.normalize().as_vec3(),
                    intensity: intensity.as_vec3(),
                    range: None,
                    node: None,
                });
            }
        }
        let sky = match (&spec.sky, &spec.env) {
            (Some(_), Some(_)) => {
                return Err(err("gives both sky and env: one sky per scenario".into()));
            }
            (Some(rgb), None) => Sky::constant(*rgb)
                .map_err(|why| err(format!("sky ({}, {}, {}): {why}", rgb[0], rgb[1], rgb[2])))?,
            (None, Some(env)) => {
                Sky::from_exr(&self.beside(env)).map_err(|source| ScenarioError::Sky {
                    path: self.path.clone(),
                    index: i,
                    name: spec.name.clone(),
                    source,
                })?
            }
            (None, None) => base_sky.clone(),
        };
        if lit.lights.is_empty() && !lit.has_emission() && sky.is_black() {
            return Err(err(
                "lights nothing: no light is on, no surface emits and the sky is black, so every probe would be zero"
                    .into(),
            ));
        }
        // Recorded with an environment map's path absolute (a layout's scenarios are baked
        // again by `lpnn eval` from wherever it runs).
        let mut spec = spec.clone();
        if let Some(env) = &spec.env {
            let at = self.beside(env);
            spec.env = Some(std::path::absolute(&at).unwrap_or(at));
        }
        Ok(Lit {
            spec,
            scene: lit,
            sky,
        })
    }

    /// Every file the scenarios read besides the scene (their environment maps), for the
    /// checks that no output overwrites an input.
    pub fn files_read(&self) -> Vec<PathBuf> {
        let mut v = vec![self.path.clone()];
        v.extend(
            self.specs
                .iter()
                .filter_map(|s| s.env.as_ref().map(|e| self.beside(e))),
        );
        v
    }

    /// A path the file gives, relative to the file's folder (absolute ones stay).
    fn beside(&self, p: &Path) -> PathBuf {
        self.path.parent().unwrap_or(Path::new(".")).join(p)
    }
}

/// The factor of every pattern of `factors` that matches `name`, multiplied (1 when none does).
fn factor_of(factors: &BTreeMap<String, f64>, name: &str) -> f64 {
    factors
        .iter()
        .filter(|(p, _)| matches(p, name))
        .map(|(_, x)| *x)
        .product()
}

fn unit(kind: LightKind) -> &'static str {
    match kind {
        LightKind::Directional => "lux",
        _ => "cd",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn patterns_match_stars_and_question_marks() {
        for (p, n, m) in [
            ("lamp_*", "lamp_0", true),
            ("lamp_*", "lamp_", true),
            ("lamp_*", "lam", false),
            ("*", "", true),
            ("sun", "sun", true),
            ("sun", "sun2", false),
            ("?un", "sun", true),
            ("*a*b*", "xxaxxbxx", true),
            ("*a*b", "xxaxxbxxc", false),
            ("", "", true),
            ("", "a", false),
        ] {
            assert_eq!(matches(p, n), m, "{p:?} ~ {n:?}");
        }
    }
}

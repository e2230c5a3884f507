//! The candidates file of `lpnn features` (JSON, with the feature matrix in a `.npy` beside
//! it): written from a candidate set, read back as probes.

use super::npy::npy_f32;
use super::probe_file::{ProbeFile, ReadError};
use crate::chain::{CandidateSet, ChainSettings};
use lpnn_core::candidates::CandidateClass;
use lpnn_core::features::{FEATURES, FeatureLayout};
use serde::Serialize;
use std::path::Path;

#[derive(Serialize)]
struct Conventions {
    axes: &'static str,
    units: &'static str,
    sh_basis: &'static str,
    sh_layout: &'static str,
    sh_quantity: &'static str,
}

/// The conventions every lpnn file states.
const CONVENTIONS: Conventions = Conventions {
    axes: "glTF: right-handed, +Y up, -Z forward",
    units: "metres; radiance in the scene's emissive units, punctual lights in candela and lux",
    sh_basis: "real orthonormal L2 spherical harmonics, index l(l+1)+m, no Condon-Shortley phase, world axes",
    sh_layout: "27 floats, coefficient-major, RGB innermost: c0.r c0.g c0.b c1.r ...",
    sh_quantity: "incoming radiance (not convolved); irradiance = band l times pi, 2pi/3, pi/4",
};

#[derive(Serialize)]
struct CandidateOut<'a> {
    index: usize,
    position: [f64; 3],
    class: CandidateClass,
    #[serde(skip_serializing_if = "Option::is_none")]
    row: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    sh: Option<Vec<f32>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    features: Option<&'a [f32]>,
}

#[derive(Serialize)]
struct CandidatesFile<'a> {
    format: &'static str,
    version: u32,
    scene: String,
    conventions: Conventions,
    feature_layout: FeatureLayout,
    settings: SettingsOut,
    lattice: LatticeOut,
    counts: lpnn_core::candidates::ClassCounts,
    timings: crate::chain::Timings,
    npy: Option<String>,
    candidates: Vec<CandidateOut<'a>>,
}

#[derive(Serialize)]
struct LatticeOut {
    origin: [f64; 3],
    spacing: f32,
    dims: [u32; 3],
}

#[derive(Serialize)]
struct SettingsOut {
    samples: u32,
    bounces: u32,
    seed: u64,
    classify: crate::chain::classify::ClassifySettings,
    features: lpnn_core::features::FeatureParams,
}

/// The candidates JSON and the `.npy` of the free candidates' features (rows in candidate index
/// order; each free candidate's `row` names its row).
pub fn candidates_files(
    set: &CandidateSet,
    settings: &ChainSettings,
    scene: &Path,
    npy_name: Option<&str>,
) -> (Vec<u8>, Vec<u8>) {
    let mut rows = Vec::new();
    let mut candidates = Vec::with_capacity(set.classes.len());
    for i in 0..set.classes.len() {
        let row = set.features[i].as_ref().map(|f| {
            rows.extend_from_slice(f);
            rows.len() / FEATURES - 1
        });
        let free = set.classes[i] == CandidateClass::Free;
        candidates.push(CandidateOut {
            index: i,
            position: set.world_position(i).to_array(),
            class: set.classes[i],
            row,
            sh: free.then(|| set.sh[i].to_flat().to_vec()),
            features: set.features[i].as_ref().map(|f| f.as_slice()),
        });
    }
    let origin = set.origin + set.lattice.origin.as_dvec3();
    let file = CandidatesFile {
        format: "lpnn-candidates",
        version: 1,
        scene: scene.display().to_string(),
        conventions: CONVENTIONS,
        feature_layout: FeatureLayout::LPNN_UNITY_30_V1,
        settings: SettingsOut {
            samples: settings.radiance.samples,
            bounces: settings.radiance.bounces,
            seed: settings.radiance.seed,
            classify: settings.classify,
            features: settings.features,
        },
        lattice: LatticeOut {
            origin: origin.to_array(),
            spacing: set.lattice.spacing,
            dims: set.lattice.dims.to_array(),
        },
        counts: set.counts,
        timings: set.timings,
        npy: npy_name.map(str::to_owned),
        candidates,
    };
    let json = serde_json::to_vec_pretty(&file).expect("candidates serialise");
    let npy = npy_f32(rows.len() / FEATURES, FEATURES, &rows);
    (json, npy)
}

/// Reads the free candidates of an `lpnn features` file as probes.
pub fn read_candidates(path: &Path) -> Result<ProbeFile, ReadError> {
    let bytes =
        lpnn_core::files::read_input(path, lpnn_core::files::MAX_INPUT_BYTES).map_err(|e| {
            ReadError {
                path: path.to_path_buf(),
                part: "file".into(),
                message: lpnn_core::error::chain(&e),
            }
        })?;
    parse_candidates(path, &bytes)
}

/// [`read_candidates`] on bytes already read from `path`.
pub(super) fn parse_candidates(path: &Path, bytes: &[u8]) -> Result<ProbeFile, ReadError> {
    let fail = |part: &str, message: String| ReadError {
        path: path.to_path_buf(),
        part: part.to_string(),
        message,
    };
    let v: serde_json::Value =
        serde_json::from_slice(bytes).map_err(|e| fail("file", format!("not JSON: {e}")))?;
    if v["format"] != "lpnn-candidates" {
        return Err(fail(
            "format",
            format!(
                "expected \"lpnn-layout\" or \"lpnn-candidates\", found {}",
                v["format"]
            ),
        ));
    }
    let num = |part: &str, x: &serde_json::Value| {
        x.as_f64().ok_or_else(|| fail(part, "not a number".into()))
    };
    let vec3 = |part: &str, x: &serde_json::Value| -> Result<glam::DVec3, ReadError> {
        let a = x
            .as_array()
            .filter(|a| a.len() == 3)
            .ok_or_else(|| fail(part, "expected 3 numbers".into()))?;
        let p = glam::DVec3::new(num(part, &a[0])?, num(part, &a[1])?, num(part, &a[2])?);
        if !p.is_finite() {
            return Err(fail(part, "not finite".into()));
        }
        Ok(p)
    };
    use lpnn_core::sphere::{MAX_BOUNCES, MAX_SAMPLES};
    // Counts are checked as the u64 they are written as: 2^32 samples must not wrap to 0.
    let samples = v["settings"]["samples"]
        .as_u64()
        .ok_or_else(|| fail("settings.samples", "missing or not a whole number".into()))?;
    if !(1..=MAX_SAMPLES as u64).contains(&samples) {
        return Err(fail(
            "settings.samples",
            format!("is {samples}: a bake takes 1 to {MAX_SAMPLES} directions per probe"),
        ));
    }
    let bounces = v["settings"]["bounces"]
        .as_u64()
        .ok_or_else(|| fail("settings.bounces", "missing or not a whole number".into()))?;
    if bounces > MAX_BOUNCES as u64 {
        return Err(fail(
            "settings.bounces",
            format!("is {bounces}: a bake follows at most {MAX_BOUNCES}"),
        ));
    }
    let (samples, bounces) = (samples as u32, bounces as u32);
    let origin = vec3("lattice.origin", &v["lattice"]["origin"])?;
    if origin.abs().max_element() > lpnn_core::layout::MAX_COORDINATE {
        return Err(fail(
            "lattice.origin",
            format!(
                "lies beyond {:e} m of the origin",
                lpnn_core::layout::MAX_COORDINATE
            ),
        ));
    }
    let spacing = num("lattice.spacing", &v["lattice"]["spacing"])?;
    let max_extent = crate::scene::import::MAX_EXTENT;
    if !(spacing.is_finite() && spacing > 0.0 && spacing <= max_extent) {
        return Err(fail(
            "lattice.spacing",
            format!("is {spacing} m: a lattice's spacing is above 0 and at most {max_extent:e} m"),
        ));
    }
    let dims = vec3("lattice.dims", &v["lattice"]["dims"])?;
    if dims.min_element() < 1.0 || dims.fract() != glam::DVec3::ZERO {
        return Err(fail(
            "lattice.dims",
            format!("is {dims}: a lattice has a whole number of at least 1 candidates per axis"),
        ));
    }
    let size = (dims - glam::DVec3::ONE) * spacing;
    if size.max_element() > max_extent {
        return Err(fail(
            "lattice",
            format!(
                "spans {:e} m, beyond the {max_extent:e} m a scene may span",
                size.max_element()
            ),
        ));
    }
    let half = glam::DVec3::splat(spacing * 0.5);
    let bounds = (origin - half, origin + size + half);
    let list = v["candidates"]
        .as_array()
        .ok_or_else(|| fail("candidates", "missing".into()))?;
    let (mut positions, mut sh) = (Vec::new(), Vec::new());
    for (i, c) in list.iter().enumerate() {
        if c["class"] != "free" {
            continue;
        }
        let at = format!("candidates[{i}].position");
        let position = vec3(&at, &c["position"])?;
        if let Some(why) = lpnn_core::layout::check_probe(&position.to_array(), &[]) {
            return Err(fail(&at, why));
        }
        positions.push(position);
        let part = format!("candidates[{i}].sh");
        let a = c["sh"]
            .as_array()
            .filter(|a| a.len() == 27)
            .ok_or_else(|| fail(&part, "expected 27 numbers".into()))?;
        let mut flat = [0.0f32; 27];
        for (k, x) in a.iter().enumerate() {
            flat[k] = num(&part, x)? as f32;
        }
        if let Some(why) = lpnn_core::layout::check_probe(&[], &flat) {
            return Err(fail(&part, why));
        }
        sh.push(lpnn_core::sh::Sh9Rgb::from_flat(&flat));
    }
    if positions.is_empty() {
        return Err(fail(
            "candidates",
            "no free candidate to use as a probe".into(),
        ));
    }
    Ok(ProbeFile {
        positions,
        sh,
        samples,
        bounces,
        bounds,
        scene: v["scene"].as_str().map(str::to_string),
    })
}

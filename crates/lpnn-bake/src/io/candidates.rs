//! The candidates file of `lpnn features` (JSON, with the feature matrix in a `.npy` beside
//! it): written from a candidate set, read back as probes.

use super::npy::npy_f32;
use super::probe_file::{ProbeFile, ReadError};
use crate::chain::{CandidateSet, ChainSettings};
use lpnn_core::candidates::CandidateClass;
use lpnn_core::features::{FEATURES, FeatureLayout};
use serde::{Deserialize, Serialize};
use std::borrow::Cow;
use std::path::Path;

/// The `format` of a candidates file.
pub const FORMAT: &str = "lpnn-candidates";

/// The conventions every lpnn file states.
#[derive(Serialize, Deserialize)]
struct Conventions<'a> {
    axes: Cow<'a, str>,
    units: Cow<'a, str>,
    sh_basis: Cow<'a, str>,
    sh_layout: Cow<'a, str>,
    sh_quantity: Cow<'a, str>,
}

const CONVENTIONS: Conventions<'static> = Conventions {
    axes: Cow::Borrowed("glTF: right-handed, +Y up, -Z forward"),
    units: Cow::Borrowed(
        "metres; radiance in the scene's emissive units, punctual lights in candela and lux",
    ),
    sh_basis: Cow::Borrowed(
        "real orthonormal L2 spherical harmonics, index l(l+1)+m, no Condon-Shortley phase, world axes",
    ),
    sh_layout: Cow::Borrowed(
        "27 floats, coefficient-major, RGB innermost: c0.r c0.g c0.b c1.r ...",
    ),
    sh_quantity: Cow::Borrowed(
        "incoming radiance (not convolved); irradiance = band l times pi, 2pi/3, pi/4",
    ),
};

/// One candidate: SH and a feature row when free.
#[derive(Serialize, Deserialize)]
struct Candidate<'a> {
    index: usize,
    position: [f64; 3],
    class: CandidateClass,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    row: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    sh: Option<Vec<f32>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    features: Option<Cow<'a, [f32]>>,
}

/// The file, as written and as read: one definition both ways.
#[derive(Serialize, Deserialize)]
struct CandidatesFile<'a> {
    format: Cow<'a, str>,
    version: u32,
    scene: String,
    conventions: Conventions<'a>,
    feature_layout: Layout<'a>,
    settings: Settings,
    lattice: LatticeFile,
    counts: lpnn_core::candidates::ClassCounts,
    timings: crate::chain::Timings,
    npy: Option<String>,
    candidates: Vec<Candidate<'a>>,
}

/// [`FeatureLayout`] as the file holds it (a name read back is not `'static`).
#[derive(Serialize, Deserialize)]
struct Layout<'a> {
    name: Cow<'a, str>,
    version: u32,
    len: usize,
}

#[derive(Serialize, Deserialize)]
struct LatticeFile {
    /// World position of candidate (0, 0, 0), metres.
    origin: [f64; 3],
    /// Read through f64, so that a spacing past f32's range reaches the check that names it.
    #[serde(deserialize_with = "f32_through_f64")]
    spacing: f32,
    /// Read as u64 so that a count past u32 is refused, not wrapped.
    dims: [u64; 3],
}

fn f32_through_f64<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f32, D::Error> {
    f64::deserialize(d).map(|x| x as f32)
}

#[derive(Serialize, Deserialize)]
struct Settings {
    /// Written from u32; read as u64 so that 2^32 samples cannot wrap to 0.
    samples: u64,
    bounces: u64,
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
        candidates.push(Candidate {
            index: i,
            position: set.world_position(i).to_array(),
            class: set.classes[i],
            row,
            sh: free.then(|| set.sh[i].to_flat().to_vec()),
            features: set.features[i].as_ref().map(|f| Cow::Borrowed(&f[..])),
        });
    }
    let origin = set.origin + set.lattice.origin.as_dvec3();
    let layout = FeatureLayout::LPNN_UNITY_30_V1;
    let file = CandidatesFile {
        format: Cow::Borrowed(FORMAT),
        version: 1,
        scene: scene.display().to_string(),
        conventions: CONVENTIONS,
        feature_layout: Layout {
            name: Cow::Borrowed(layout.name),
            version: layout.version,
            len: layout.len,
        },
        settings: Settings {
            samples: settings.radiance.samples.into(),
            bounces: settings.radiance.bounces.into(),
            seed: settings.radiance.seed,
            classify: settings.classify,
            features: settings.features,
        },
        lattice: LatticeFile {
            origin: origin.to_array(),
            spacing: set.lattice.spacing,
            dims: set.lattice.dims.to_array().map(u64::from),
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
    let bytes = super::probe_file::read_bytes(path)?;
    let format = super::probe_file::format_of(path, &bytes)?;
    parse_candidates(path, &bytes, format)
}

/// [`read_candidates`] on bytes already read from `path`, whose `format` the caller has read
/// ([`super::probe_file::format_of`]).
pub(super) fn parse_candidates(
    path: &Path,
    bytes: &[u8],
    format: Option<String>,
) -> Result<ProbeFile, ReadError> {
    let fail = |part: &str, message: String| ReadError::new(path, part, message);
    if format.as_deref() != Some(FORMAT) {
        return Err(fail(
            "format",
            format!(
                "expected \"{}\" or \"{FORMAT}\", found {}",
                lpnn_core::layout::FORMAT,
                format.map_or("none".into(), |f| format!("{f:?}"))
            ),
        ));
    }
    // serde names the field and the line of anything of the wrong type.
    let v: CandidatesFile = serde_json::from_slice(bytes)
        .map_err(|e| fail("file", format!("not a candidates file: {e}")))?;
    use lpnn_core::sphere::{MAX_BOUNCES, MAX_SAMPLES};
    let samples = v.settings.samples;
    if !(1..=MAX_SAMPLES as u64).contains(&samples) {
        return Err(fail(
            "settings.samples",
            format!("is {samples}: a bake takes 1 to {MAX_SAMPLES} directions per probe"),
        ));
    }
    let bounces = v.settings.bounces;
    if bounces > MAX_BOUNCES as u64 {
        return Err(fail(
            "settings.bounces",
            format!("is {bounces}: a bake follows at most {MAX_BOUNCES}"),
        ));
    }
    let (samples, bounces) = (samples as u32, bounces as u32);
    let origin = glam::DVec3::from_array(v.lattice.origin);
    if origin.abs().max_element() > lpnn_core::layout::MAX_COORDINATE {
        return Err(fail(
            "lattice.origin",
            format!(
                "lies beyond {:e} m of the origin",
                lpnn_core::layout::MAX_COORDINATE
            ),
        ));
    }
    let spacing = f64::from(v.lattice.spacing);
    let max_extent = crate::scene::import::MAX_EXTENT;
    if !(spacing.is_finite() && spacing > 0.0 && spacing <= max_extent) {
        return Err(fail(
            "lattice.spacing",
            format!("is {spacing} m: a lattice's spacing is above 0 and at most {max_extent:e} m"),
        ));
    }
    let dims = glam::DVec3::from_array(v.lattice.dims.map(|d| d as f64));
    if dims.min_element() < 1.0 {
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
    let (mut positions, mut sh) = (Vec::new(), Vec::new());
    for (i, c) in v.candidates.iter().enumerate() {
        if c.class != CandidateClass::Free {
            continue;
        }
        let at = format!("candidates[{i}].position");
        if let Some(why) = lpnn_core::layout::check_probe(&c.position, &[]) {
            return Err(fail(&at, why));
        }
        positions.push(glam::DVec3::from_array(c.position));
        let part = format!("candidates[{i}].sh");
        let flat: &[f32; 27] =
            c.sh.as_deref()
                .and_then(|a| a.try_into().ok())
                .ok_or_else(|| fail(&part, "expected 27 numbers".into()))?;
        if let Some(why) = lpnn_core::layout::check_probe(&[], flat) {
            return Err(fail(&part, why));
        }
        sh.push(lpnn_core::sh::Sh9Rgb::from_flat(flat));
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
        scene: Some(v.scene),
        scenarios: Vec::new(),
    })
}

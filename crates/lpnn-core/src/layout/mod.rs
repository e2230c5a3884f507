//! The probe layout an engine loads: versioned JSON, schema in `docs/layout.schema.json`.
//!
//! Everything an engine needs without guessing: the frame (glTF: right-handed, +Y up,
//! metres), the SH convention, the probes (world position, 27 SH floats, score), and the
//! tetrahedralization to interpolate with: tetrahedra as four probe indices, positively
//! oriented (`det[v1−v0, v2−v0, v3−v0] > 0`), with four neighbours, neighbour k across the face
//! opposite vertex k as in CGAL and −1 on the hull, and the hull triangles (counter-clockwise
//! seen from outside). Degenerate probe sets (coplanar, collinear, one probe) have `kind` saying
//! so and no tetrahedra.

use crate::sh::Sh9Rgb;
use crate::tetra::delaunay3::INFINITE;
use crate::tetra::{Kind, Tetrahedralization};
use serde::{Deserialize, Serialize};

pub mod glb;

/// The format name and the newest version this code writes and reads.
pub const FORMAT: &str = "lpnn-layout";
pub const VERSION: u32 = 2;
/// The version of a layout of one lighting: version 2 adds `scenarios` and nothing else, so
/// a layout without them is written as version 1, which every reader of version 1 reads.
pub const VERSION_ONE_LIGHTING: u32 = 1;

/// Conventions stated in every file.
/// What the probes span, and so how a point is interpolated: tetrahedra (`volume`), or the
/// degenerate cases of the tetrahedralization (coplanar, collinear, one position).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LayoutKind {
    Volume,
    Plane,
    Line,
    Point,
}

impl std::fmt::Display for LayoutKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            LayoutKind::Volume => "volume",
            LayoutKind::Plane => "plane",
            LayoutKind::Line => "line",
            LayoutKind::Point => "point",
        })
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Conventions {
    pub axes: String,
    pub units: String,
    pub sh_basis: String,
    pub sh_layout: String,
    pub sh_quantity: String,
    pub tetrahedra: String,
}

impl Default for Conventions {
    fn default() -> Self {
        Conventions {
            axes: "glTF: right-handed, +Y up, -Z forward".into(),
            units: "metres; radiance in the scene's emissive units, punctual lights in candela and lux".into(),
            sh_basis: "real orthonormal L2 spherical harmonics, index l(l+1)+m, no Condon-Shortley phase, world axes".into(),
            sh_layout: "27 floats, coefficient-major, RGB innermost: c0.r c0.g c0.b c1.r ...".into(),
            sh_quantity: "incoming radiance (not convolved); irradiance = band l times pi, 2pi/3, pi/4".into(),
            tetrahedra: "det[v1-v0, v2-v0, v3-v0] > 0; neighbor k is across the face opposite vertex k, -1 on the hull".into(),
        }
    }
}

/// One probe.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Probe {
    /// World position, metres.
    pub position: [f64; 3],
    /// 27 floats (see `conventions.sh_layout`).
    pub sh: Vec<f32>,
    /// The placement method's importance (higher matters more).
    pub score: f32,
}

/// One tetrahedron.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Tetrahedron {
    pub vertices: [u32; 4],
    pub neighbors: [i64; 4],
}

/// Seconds per stage.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StageTimes {
    pub import_s: f64,
    /// Building the BVH (absent from layouts written before it was recorded).
    #[serde(default)]
    pub bvh_s: f64,
    pub classify_s: f64,
    pub radiance_s: f64,
    pub features_s: f64,
    pub eval_points_s: f64,
    pub placement_s: f64,
    pub tetrahedralize_s: f64,
    /// Baking the kept probes again (`final_samples`; 0 without, and in layouts written
    /// before it existed).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub final_bake_s: f64,
    pub total_s: f64,
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

/// Where the layout came from.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    pub scene: String,
    pub method: String,
    pub rt: Option<f64>,
    pub budget: Option<usize>,
    pub seed: u64,
    pub candidates: usize,
    pub free_candidates: usize,
    /// Candidates beside surfaces (`--surface-candidates`), when asked for: which surfaces,
    /// and the free candidates baked there besides the lattice's (`candidates` and
    /// `free_candidates` count the lattice's only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub surface: Option<crate::candidates::SurfaceRecord>,
    /// Where the player goes, when not the whole volume: the region and the free candidates
    /// it left out (`free_candidates` counts those inside only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reach: Option<crate::reach::ReachRecord>,
    /// The price greedy and the polish put on leaks (`lpnn_core::placement::Leak`), when
    /// asked for (`--leak-weight`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub leak_weight: Option<f64>,
    /// When greedy and the polish kept lattice neighbours across a wall together
    /// (`--lattice-twins`): how many such pairs the candidates held.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lattice_twins: Option<usize>,
    /// Under lighting scenarios, how greedy and the polish folded their costs
    /// (`--scenario-cost`); absent for one lighting.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scenario_cost: Option<crate::placement::ScenarioCost>,
    /// Directions per candidate: what the placement ranked them by, and the probes' SH unless
    /// `final_samples` is given.
    pub samples: u32,
    /// Directions per probe of the final bake, when the kept probes were baked again after
    /// placement (`--final-samples`): the probes' SH are that bake's. [`Provenance::probe_samples`]
    /// gives whichever holds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub final_samples: Option<u32>,
    pub bounces: u32,
    pub timings: StageTimes,
    /// The error report at the EPs, when evaluated. Written with its keys in alphabetical
    /// order, as every version of the file has had them.
    #[serde(serialize_with = "keys_sorted")]
    pub metrics: Option<crate::eval::Report>,
    /// What the method itself records (the scorer: its model's file, hash and feature layout,
    /// the selection rule, inference time).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub method_details: Option<serde_json::Value>,
    /// Where the probes were baked: `"cpu"`, or `"gpu: ADAPTER (Vulkan, KIND)"`, or
    /// `"cpu (after GPU failed)"` when `--backend auto` fell back.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub backend: Option<String>,
    /// Stages this run left out because the scene or the method does not need them, each with
    /// the reason ("features: uniform does not use them").
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub skipped: Vec<String>,
}

impl Provenance {
    /// The directions each probe's SH were baked with: the final bake's, else the candidates'.
    pub fn probe_samples(&self) -> u32 {
        self.final_samples.unwrap_or(self.samples)
    }
}

/// `value` with every object's keys in alphabetical order (through `serde_json::Value`, whose
/// maps are sorted), whatever the order of its struct's fields.
fn keys_sorted<T: Serialize, S: serde::Serializer>(value: &T, s: S) -> Result<S::Ok, S::Error> {
    serde_json::to_value(value)
        .map_err(serde::ser::Error::custom)?
        .serialize(s)
}

/// The file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Layout {
    pub format: String,
    pub version: u32,
    pub conventions: Conventions,
    pub kind: LayoutKind,
    pub probes: Vec<Probe>,
    pub tetrahedra: Vec<Tetrahedron>,
    pub hull: Vec<[u32; 3]>,
    pub provenance: Provenance,
    /// Lighting scenarios (version 2): the same probes' SH under each, in probe order, for an
    /// engine to blend. The probes' own `sh` is the first scenario's, so a reader of version 1
    /// gets a valid layout of it. Empty for a layout of one lighting.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub scenarios: Vec<Scenario>,
}

/// One lighting scenario's SH for a layout's probes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Scenario {
    pub name: String,
    /// The scenario as its file gave it (lights, sky, emission, sun).
    pub settings: serde_json::Value,
    /// SHA-256, lowercase hex, of the positions it was baked for ([`positions_sha256`]): an
    /// engine blends only scenarios whose hash is its layout's.
    pub positions_sha256: String,
    /// 27 floats per probe (`conventions.sh_layout`), in probe order. In a binary layout an
    /// accessor holds them instead (`arrays.scenario_sh`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub sh: Vec<f32>,
    /// The layout's error under this scenario, when evaluated.
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        serialize_with = "keys_sorted"
    )]
    pub metrics: Option<crate::eval::Report>,
}

/// SHA-256, lowercase hex, of probe positions: x, y, z of each probe in order, as f64
/// little-endian.
pub fn positions_sha256(positions: &[[f64; 3]]) -> String {
    use sha2::Digest;
    let mut h = sha2::Sha256::new();
    for p in positions {
        for x in p {
            h.update(x.to_le_bytes());
        }
    }
    h.finalize().iter().map(|b| format!("{b:02x}")).collect()
}

/// A layout that cannot be read.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LayoutError {
    #[error("not a layout")]
    Json(#[from] serde_json::Error),
    #[error("format {0:?} version {1} is not lpnn-layout version 1 or 2")]
    Version(String, u32),
    #[error("probes[{0}]: {1}")]
    Probe(usize, String),
    #[error("tetrahedra[{0}]: {1}")]
    Tetrahedron(usize, String),
    #[error("{0}")]
    Structure(String),
    /// A binary glTF layout whose container or accessors are wrong: the part (`GLB`,
    /// `extras.lpnn.arrays.sh: accessors[5]`) and why.
    #[error("{part}: {message}")]
    Binary { part: String, message: String },
}

/// The farthest a probe may lie from the origin in a file that is read, metres (what the glTF
/// import allows for geometry): past it the tetrahedralization's predicates cannot be exact
/// (a layout at 1e300 m made it panic).
pub const MAX_COORDINATE: f64 = 1e10;

/// The largest SH coefficient a file that is read may hold: past it the irradiance and the
/// error metrics, summed and squared, leave f32's range. No bake comes near it (light is
/// limited to 1e15 at import).
pub const MAX_SH: f32 = 1e30;

/// Why a probe's position or SH read from a file cannot be used, or `None`.
pub fn check_probe(position: &[f64], sh: &[f32]) -> Option<String> {
    if !position.iter().all(|x| x.is_finite()) || !sh.iter().all(|x| x.is_finite()) {
        return Some("not finite".into());
    }
    if let Some(x) = position.iter().find(|x| x.abs() > MAX_COORDINATE) {
        return Some(format!(
            "position coordinate {x:e} m lies beyond {MAX_COORDINATE:e} m of the origin"
        ));
    }
    if let Some(c) = sh.iter().find(|c| c.abs() > MAX_SH) {
        return Some(format!(
            "SH coefficient {c:e} is beyond {MAX_SH:e}, past what the error can be computed for"
        ));
    }
    None
}

impl Layout {
    /// The layout of probes `positions` / `sh` / `scores`, triangulated by `t` (built over
    /// those positions, which must be distinct).
    pub fn new(
        positions: &[glam::DVec3],
        sh: &[Sh9Rgb],
        scores: &[f32],
        t: &Tetrahedralization,
        provenance: Provenance,
    ) -> Layout {
        let probes = positions
            .iter()
            .zip(sh)
            .zip(scores)
            .map(|((p, s), score)| Probe {
                position: p.to_array(),
                sh: s.to_flat().to_vec(),
                score: *score,
            })
            .collect();
        let (kind, tetrahedra, hull) = match &t.kind {
            Kind::Volume(d) => {
                let mut renum = vec![-1i64; d.cells.len()];
                let mut next = 0i64;
                for (i, c) in d.cells.iter().enumerate() {
                    if !c.is_infinite() {
                        renum[i] = next;
                        next += 1;
                    }
                }
                let map = |v: u32| t.unique_to_input[v as usize];
                let tets = d
                    .finite_cells()
                    .map(|(_, c)| Tetrahedron {
                        vertices: c.vertices.map(map),
                        neighbors: c.neighbors.map(|n| renum[n as usize]),
                    })
                    .collect();
                let hull = d.hull.iter().map(|(f, _)| f.map(map)).collect();
                (LayoutKind::Volume, tets, hull)
            }
            Kind::Plane(_) => (LayoutKind::Plane, Vec::new(), Vec::new()),
            Kind::Line { .. } => (LayoutKind::Line, Vec::new(), Vec::new()),
            Kind::Point => (LayoutKind::Point, Vec::new(), Vec::new()),
        };
        debug_assert!(!hull.iter().flatten().any(|v: &u32| *v == INFINITE));
        Layout {
            format: FORMAT.into(),
            version: VERSION_ONE_LIGHTING,
            conventions: Conventions::default(),
            kind,
            probes,
            tetrahedra,
            hull,
            provenance,
            scenarios: Vec::new(),
        }
    }

    /// The same layout with the SH of several lighting scenarios, `(name, settings, SH per
    /// probe, report)` each, the first's also the probes' own (version 2). One scenario or
    /// none leaves it a layout of one lighting.
    pub fn with_scenarios(
        mut self,
        scenarios: Vec<(
            String,
            serde_json::Value,
            Vec<Sh9Rgb>,
            Option<crate::eval::Report>,
        )>,
    ) -> Layout {
        if scenarios.len() < 2 {
            return self;
        }
        let positions: Vec<[f64; 3]> = self.probes.iter().map(|p| p.position).collect();
        let hash = positions_sha256(&positions);
        for (p, s) in self.probes.iter_mut().zip(&scenarios[0].2) {
            p.sh = s.to_flat().to_vec();
        }
        self.scenarios = scenarios
            .into_iter()
            .map(|(name, settings, sh, metrics)| Scenario {
                name,
                settings,
                positions_sha256: hash.clone(),
                sh: sh.iter().flat_map(|s| s.to_flat()).collect(),
                metrics,
            })
            .collect();
        self.version = VERSION;
        self
    }

    /// The probes' positions, world metres, in probe order.
    pub fn positions(&self) -> Vec<glam::DVec3> {
        self.probes
            .iter()
            .map(|p| glam::DVec3::from_array(p.position))
            .collect()
    }

    /// The same probes with new SH (a final bake): `sh[k]` is scenario `k`'s per probe (the
    /// first's also the probes' own) and `reports[k]` its error, where measured. The positions,
    /// and so the scenarios' hashes, stay.
    pub fn replace_sh(&mut self, sh: &[Vec<Sh9Rgb>], reports: &[crate::eval::Report]) {
        if let Some(first) = sh.first() {
            for (p, s) in self.probes.iter_mut().zip(first) {
                p.sh = s.to_flat().to_vec();
            }
        }
        for (k, (s, sh)) in self.scenarios.iter_mut().zip(sh).enumerate() {
            s.sh = sh.iter().flat_map(|x| x.to_flat()).collect();
            s.metrics = reports.get(k).copied();
        }
    }

    /// The SH of the scenario named `name` (of the probes' own SH for a layout of one
    /// lighting, whatever the name), per probe.
    pub fn scenario_sh(&self, name: &str) -> Result<Vec<Sh9Rgb>, LayoutError> {
        if self.scenarios.is_empty() {
            return self.sh();
        }
        let Some(s) = self.scenarios.iter().find(|s| s.name == name) else {
            return Err(LayoutError::Structure(format!(
                "no scenario is named {name:?}; the layout's scenarios are: {}",
                self.scenarios
                    .iter()
                    .map(|s| s.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            )));
        };
        Ok(s.sh
            .chunks_exact(27)
            .map(|c| Sh9Rgb::from_flat(c.try_into().expect("27 floats")))
            .collect())
    }

    /// The probes' SH blended between scenarios: `sum w_k SH_k` over `weights` (scenario name,
    /// weight), what an engine does between two bakes (weights 0 and 1 give the scenarios'
    /// own SH). The weights are used as given (they need not sum to 1).
    pub fn blend(&self, weights: &[(&str, f32)]) -> Result<Vec<Sh9Rgb>, LayoutError> {
        let mut out = vec![Sh9Rgb::ZERO; self.probes.len()];
        for (name, w) in weights {
            for (o, s) in out.iter_mut().zip(self.scenario_sh(name)?) {
                o.lerp_add(&s, *w);
            }
        }
        Ok(out)
    }

    /// Reads and checks a layout.
    pub fn from_json(bytes: &[u8]) -> Result<Layout, LayoutError> {
        serde_json::from_slice::<Layout>(bytes)?.checked()
    }

    /// Reads and checks a layout in either form: JSON, or binary glTF (a `.glb` layout file
    /// or a scene written with `--gltf-out`, see [`glb`]).
    pub fn read(bytes: &[u8]) -> Result<Layout, LayoutError> {
        if bytes.starts_with(&glb::MAGIC) {
            Layout::from_glb(bytes)
        } else {
            Layout::from_json(bytes)
        }
    }

    /// The checks every layout read from a file passes: format and version, 27 finite SH
    /// floats per probe within range, the bake's settings in range, indices in range.
    fn checked(self) -> Result<Layout, LayoutError> {
        let l = self;
        if l.format != FORMAT || !(VERSION_ONE_LIGHTING..=VERSION).contains(&l.version) {
            return Err(LayoutError::Version(l.format, l.version));
        }
        let n = l.probes.len();
        if !l.scenarios.is_empty() {
            if l.version < VERSION {
                return Err(LayoutError::Structure(format!(
                    "scenarios are a version {VERSION} field; this file says version {}",
                    l.version
                )));
            }
            let positions: Vec<[f64; 3]> = l.probes.iter().map(|p| p.position).collect();
            let hash = positions_sha256(&positions);
            for (i, s) in l.scenarios.iter().enumerate() {
                let part =
                    |m: String| LayoutError::Structure(format!("scenarios[{i}] {:?}: {m}", s.name));
                if l.scenarios[..i].iter().any(|o| o.name == s.name) {
                    return Err(part("the name is used twice".into()));
                }
                if s.positions_sha256 != hash {
                    return Err(part(format!(
                        "positions_sha256 is {}, but this layout's positions hash to {hash}: the scenario belongs to other probes and cannot be blended with these",
                        s.positions_sha256
                    )));
                }
                if s.sh.len() != 27 * n {
                    return Err(part(format!(
                        "sh has {} floats, expected 27 x {n} probes",
                        s.sh.len()
                    )));
                }
                let bad = s.sh.chunks_exact(27).enumerate();
                if let Some((k, why)) = bad
                    .filter_map(|(k, c)| check_probe(&[0.0; 3], c).map(|why| (k, why)))
                    .next()
                {
                    return Err(part(format!("sh of probe {k}: {why}")));
                }
            }
        }
        for (i, p) in l.probes.iter().enumerate() {
            if p.sh.len() != 27 {
                return Err(LayoutError::Probe(
                    i,
                    format!("sh has {} floats, expected 27", p.sh.len()),
                ));
            }
            if let Some(why) = check_probe(&p.position, &p.sh) {
                return Err(LayoutError::Probe(i, why));
            }
        }
        let final_samples = l.provenance.final_samples.map(|n| ("final_samples", n));
        for (name, samples) in [("samples", l.provenance.samples)]
            .into_iter()
            .chain(final_samples)
        {
            if !(1..=crate::sphere::MAX_SAMPLES).contains(&samples) {
                return Err(LayoutError::Structure(format!(
                    "provenance.{name} is {samples}: a bake takes 1 to {} directions per probe",
                    crate::sphere::MAX_SAMPLES
                )));
            }
        }
        if l.provenance.bounces > crate::sphere::MAX_BOUNCES {
            return Err(LayoutError::Structure(format!(
                "provenance.bounces is {}: a bake follows at most {}",
                l.provenance.bounces,
                crate::sphere::MAX_BOUNCES
            )));
        }
        for (i, t) in l.tetrahedra.iter().enumerate() {
            if t.vertices.iter().any(|v| *v as usize >= n) {
                return Err(LayoutError::Tetrahedron(
                    i,
                    "vertex index out of range".into(),
                ));
            }
            if t.neighbors
                .iter()
                .any(|x| *x < -1 || *x >= l.tetrahedra.len() as i64)
            {
                return Err(LayoutError::Tetrahedron(
                    i,
                    "neighbour index out of range".into(),
                ));
            }
        }
        Ok(l)
    }

    /// Checks that the file's tetrahedra, neighbours and hull are exactly the Delaunay
    /// tetrahedralization of its probes (rebuilt with the provenance's seed, which breaks ties):
    /// what an engine loads is then what `lpnn eval` measures. A flat or flipped tetrahedron,
    /// a missing or extra one, a wrong neighbour or hull face is named with its index.
    pub fn check_tetrahedra(&self) -> Result<(), LayoutError> {
        let p = self.positions();
        for (i, t) in self.tetrahedra.iter().enumerate() {
            let v = t.vertices.map(|k| p[k as usize]);
            if (v[1] - v[0]).dot((v[2] - v[0]).cross(v[3] - v[0])) <= 0.0 {
                return Err(LayoutError::Tetrahedron(
                    i,
                    "flat or negatively oriented (v0..v3 must have det[v1-v0, v2-v0, v3-v0] > 0)"
                        .into(),
                ));
            }
        }
        let t = Tetrahedralization::new(&p, self.provenance.seed)
            .map_err(|e| LayoutError::Structure(format!("probes: {e}")))?;
        let sh = self.sh()?;
        let scores: Vec<f32> = self.probes.iter().map(|p| p.score).collect();
        let fresh = Layout::new(&p, &sh, &scores, &t, Provenance::default());
        if fresh.kind != self.kind {
            return Err(LayoutError::Structure(format!(
                "kind is {:?}, but the probes span a {}",
                self.kind, fresh.kind
            )));
        }
        if fresh.tetrahedra.len() != self.tetrahedra.len() {
            return Err(LayoutError::Structure(format!(
                "{} tetrahedra, but the Delaunay tetrahedralization of the probes has {}",
                self.tetrahedra.len(),
                fresh.tetrahedra.len()
            )));
        }
        for (i, (a, b)) in self.tetrahedra.iter().zip(&fresh.tetrahedra).enumerate() {
            if a != b {
                return Err(LayoutError::Tetrahedron(
                    i,
                    format!(
                        "{:?} / neighbours {:?}, expected {:?} / {:?} (the Delaunay tetrahedralization of the probes)",
                        a.vertices, a.neighbors, b.vertices, b.neighbors
                    ),
                ));
            }
        }
        if let Some(i) = (0..self.hull.len().max(fresh.hull.len()))
            .find(|i| self.hull.get(*i) != fresh.hull.get(*i))
        {
            return Err(LayoutError::Structure(format!(
                "hull[{i}] is {:?}, expected {:?}",
                self.hull.get(i),
                fresh.hull.get(i)
            )));
        }
        Ok(())
    }

    /// Pretty JSON bytes.
    pub fn to_json(&self) -> Vec<u8> {
        serde_json::to_vec_pretty(self).expect("a layout serialises")
    }

    /// The probes' SH; a probe without exactly 27 coefficients (a layout built by hand, not
    /// read by [`Layout::from_json`], which refuses it) is an error naming it.
    pub fn sh(&self) -> Result<Vec<Sh9Rgb>, LayoutError> {
        self.probes
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let f: &[f32; 27] = p.sh.as_slice().try_into().map_err(|_| {
                    LayoutError::Probe(i, format!("has {} SH coefficients, not 27", p.sh.len()))
                })?;
                Ok(Sh9Rgb::from_flat(f))
            })
            .collect()
    }
}

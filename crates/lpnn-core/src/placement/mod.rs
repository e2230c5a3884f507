//! Placement methods: from the free candidates, which probes to keep. All behind
//! [`PlacementMethod`]; each reports its own time, apart from the bake.
//!
//! - [`Dense`]: every free candidate.
//! - [`Uniform`]: the regular sub-lattice (a stride per axis) whose size is closest to the
//!   budget, what a designer would lay by hand.
//! - [`Random`]: a seeded random subset.
//! - [`Geometric`]: Godot LightmapGI's rule (see [`geometric`]).
//! - [`greedy::Greedy`]: VVP21's illumination-driven decimation, incremental.
//! - [`polish`]: greedy decimation of a scored pool, the learned method's optional last step.
//!
//! The learned method, `lpnn_score::Lpnn`, implements the same trait in its own crate (it loads
//! onnxruntime, which this crate must not depend on). Each method declares what the job must
//! prepare for it ([`Needs`]) and which targets it honours.

pub mod geometric;
pub mod greedy;
pub mod polish;

pub use geometric::Geometric;

use crate::eval::EpCost;
use crate::sh::Sh9Rgb;
use glam::{DVec3, UVec3};
use rand::seq::SliceRandom;
use std::time::Instant;

/// The fewest probes a layout the job writes may have: four span a tetrahedron, the least that
/// interpolates in 3D. Fewer (a budget of 3, or R_t 0.9 of 20 candidates) is refused by the job,
/// never written as a layout whose error means nothing.
pub const MIN_PROBES: usize = 4;

/// What a method may look at.
pub struct PlacementInput<'a> {
    /// Free candidates: world positions (metres) and baked SH.
    pub positions: &'a [DVec3],
    pub sh: &'a [Sh9Rgb],
    /// Their lattice coordinates and the lattice's size.
    pub coords: &'a [UVec3],
    pub dims: UVec3,
    /// Lattice spacing, metres, and the world position of lattice point (0, 0, 0).
    pub spacing: f64,
    pub origin: DVec3,
    /// Scene triangles, world metres (empty unless the method [`Needs::triangles`]).
    pub triangles: &'a [[DVec3; 3]],
    /// The free candidates' features, layout `lpnn-unity-30` v1 (empty unless the method
    /// [`Needs::features`]).
    pub features: &'a [crate::features::FeatureVector],
    /// Evaluation points and their reference SH (empty unless the method
    /// [`Needs::eval_points`]).
    pub eps: &'a [DVec3],
    pub reference: &'a [Sh9Rgb],
    /// The per-EP cost error-driven methods minimise (with its exposure, from `reference`).
    pub cost: EpCost,
    pub seed: u64,
    /// Where slow methods (greedy, the polish) report their steps, and look for a
    /// cancellation between them.
    pub progress: crate::progress::Progress<'a>,
    /// Make error-driven methods (greedy, the polish) see leaks ([`Leak`]); `None`: their
    /// cost alone.
    pub leak: Option<Leak<'a>>,
    /// Lighting scenarios past the first (whose lighting is `sh`, `features`, `reference` and
    /// `cost` above): one set of probes is placed for all of them. Empty: one lighting.
    pub scenarios: &'a [Lighting<'a>],
    /// How error-driven methods fold the scenarios' costs at an EP.
    pub scenario_cost: ScenarioCost,
    /// Per lighting (the first, then `scenarios`), the weight of its cost in the fold; empty:
    /// all 1 (folded as the plain mean). [`ScenarioCost::Balanced`] sets them itself.
    pub scenario_weights: &'a [f64],
    /// Decimating methods (greedy, the polish) asked for a count go on ranking this many
    /// removals on each side of it ([`Placement::ranking`]), for a caller that shares one
    /// count among several placements (a tiled bake's merge); 0: no ranking. The kept set is
    /// the count's all the same.
    pub ranked: usize,
    /// Per candidate, the candidate that stands facing it across a thin wall or slab (its
    /// *twin*), or [`NO_TWIN`]; empty: none has one. Greedy and the polish keep or drop twins
    /// together ([`greedy`]'s module doc says why), other methods ignore them.
    pub twins: &'a [u32],
}

/// [`PlacementInput::twins`]: no twin.
pub const NO_TWIN: u32 = u32::MAX;

/// The pairs of `twins` ([`PlacementInput::twins`]), each once, as `(lower, higher)` indices.
pub fn twin_pairs(twins: &[u32]) -> impl Iterator<Item = (usize, usize)> + '_ {
    twins
        .iter()
        .enumerate()
        .filter(|(i, t)| **t != NO_TWIN && *i < **t as usize)
        .map(|(i, t)| (i, *t as usize))
}

/// Another lighting scenario of the same candidates and EPs: its SH at the candidates, their
/// features, its reference at the EPs and its cost (with its own exposure).
#[derive(Clone, Copy)]
pub struct Lighting<'a> {
    pub sh: &'a [Sh9Rgb],
    pub features: &'a [crate::features::FeatureVector],
    pub reference: &'a [Sh9Rgb],
    pub cost: EpCost,
}

/// How greedy and the polish fold the scenarios' costs at one EP into the cost they minimise
/// (each scenario's cost is in its own exposure's units, so a dim night counts as much as a
/// bright day).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ScenarioCost {
    /// The mean over the scenarios: the reported figure of the fold is then the scenarios'
    /// root mean square display error.
    #[default]
    Mean,
    /// The largest of the scenarios' costs at each EP.
    Worst,
    /// A weighted mean, the weights chosen so that no scenario ends far above what a layout
    /// placed for it alone reaches: greedy and the polish decimate for each scenario alone,
    /// then for all in [`greedy::BALANCE_ROUNDS`] rounds, the first by the plain mean, each
    /// next one reweighing the scenarios by their ratios to their own layouts; the round with
    /// the lowest worst ratio (at the driving points) is kept. Decimations: one per scenario
    /// and one per round.
    Balanced,
}

impl std::str::FromStr for ScenarioCost {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "mean" => Ok(ScenarioCost::Mean),
            "worst" => Ok(ScenarioCost::Worst),
            "balanced" => Ok(ScenarioCost::Balanced),
            _ => Err(format!(
                "{s:?} is not a scenario cost: mean, worst or balanced"
            )),
        }
    }
}

impl<'a> PlacementInput<'a> {
    /// Every lighting, the first included, in order.
    pub fn lightings(&self) -> impl Iterator<Item = Lighting<'a>> + '_ {
        std::iter::once(Lighting {
            sh: self.sh,
            features: self.features,
            reference: self.reference,
            cost: self.cost,
        })
        .chain(self.scenarios.iter().copied())
    }
}

/// A price on light read through walls, added to each EP's cost by greedy and the polish:
/// `weight` x the EP's hidden weight (the share of its interpolation weight on probes that
/// `blocked` says geometry hides from it, [`crate::eval::hidden_share`]) x the cost of the EP
/// read as black. So at weight 1 an EP that reads all its light through a wall costs what
/// reading no light at all costs, in the cost's own units, whatever the scene's brightness.
/// The display error already prices the leaks that show (an EP lit by the other room's lamp
/// reads the wrong colour); this also prices those that happen not to show at that EP.
#[derive(Clone, Copy)]
pub struct Leak<'a> {
    pub weight: f64,
    /// Whether the segment between an EP and a probe (world metres) crosses geometry.
    pub blocked: &'a (dyn Fn(DVec3, DVec3) -> bool + Sync),
}

/// How many probes to keep.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Target {
    /// Exactly this many (methods that cannot hit it exactly say how many they kept).
    Count(usize),
    /// Remove probes while the cost (as [`EpCost::percent`] reports it) stays at or below this
    /// percentage, but keep at least
    /// `min` (error-driven methods only; others treat it as `Count(min)`).
    MaxError { percent: f64, min: usize },
}

impl Target {
    /// The count a method that only keeps counts keeps: `Count`'s, or `MaxError`'s minimum.
    pub fn count(&self) -> usize {
        match self {
            Target::Count(n) => *n,
            Target::MaxError { min, .. } => *min,
        }
    }
}

/// A method's result.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Placement {
    /// Kept candidate indices (into the input's candidates), ascending.
    pub kept: Vec<u32>,
    /// A score per kept probe (higher is more important), for the layout file.
    pub scores: Vec<f32>,
    /// Seconds spent placing.
    pub seconds: f64,
    /// Every candidate from least to most important, for methods that rank them all (greedy:
    /// its removal order, then the survivors by the cost of removing them); empty otherwise.
    pub order: Vec<u32>,
    /// What the method records in the layout's provenance (`method_details`).
    pub details: Option<serde_json::Value>,
    /// Asked for ([`PlacementInput::ranked`]) and made (by greedy and the polish, under a
    /// count): the removals around the count.
    pub ranking: Option<Ranking>,
}

/// A decimation's removals around its target count, in the order it made them: what the kept
/// set is at nearby counts, and what each removal cost. At `kept.len() + before_target - j`
/// probes (for `j` up to `removals.len()`) the kept set is `kept` with the first
/// `before_target` removals added back and the first `j` removed.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Ranking {
    pub removals: Vec<Removal>,
    /// How many of `removals` were made before the target count was reached (they are not in
    /// `kept`; the others are).
    pub before_target: usize,
}

/// One removal of a [`Ranking`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Removal {
    /// The candidate removed (an index into the input's candidates).
    pub index: u32,
    /// The rise of the mean EP cost that removing it made, as the method estimated it when it
    /// chose it (in the units of the input's cost: for the display error, its exposure's).
    pub cost: f64,
    /// The score the probe has as a kept one ([`Placement::scores`]).
    pub score: f32,
}

/// A placement that cannot be made.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlacementError {
    #[error("no free candidates")]
    NoCandidates,
    #[error("the method needs evaluation points")]
    NoEvalPoints,
    #[error("the method needs the candidates' features")]
    NoFeatures,
    /// The scorer failed; its own error (the learned method's `ModelError`) is the source.
    #[error("scoring failed")]
    Score(#[source] Box<dyn std::error::Error + Send + Sync>),
    #[error("tetrahedralization failed")]
    Tetra(#[from] crate::tetra::TetraError),
    #[error(transparent)]
    Cancelled(#[from] crate::progress::Cancelled),
}

/// What a method needs prepared besides the candidates' positions and SH, so that a job bakes
/// and converts only that.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Needs {
    /// Evaluation points with a reference bake (error-driven methods).
    pub eval_points: bool,
    /// The scene's triangles in world metres.
    pub triangles: bool,
    /// The candidates' feature vectors.
    pub features: bool,
}

/// A placement method.
pub trait PlacementMethod: Sync {
    /// The name in reports and layouts.
    fn name(&self) -> &str;
    fn place(&self, input: &PlacementInput, target: Target) -> Result<Placement, PlacementError>;
    /// What the job must prepare for it.
    fn needs(&self) -> Needs {
        Needs::default()
    }
    /// Whether it honours [`Target::MaxError`] (the others treat it as a count).
    fn supports_max_error(&self) -> bool {
        false
    }
    /// The fewest probes it can keep.
    fn min_probes(&self) -> usize {
        1
    }
    /// Whether it keeps every candidate whatever the target (so a target is refused).
    fn keeps_all(&self) -> bool {
        false
    }
    /// Whether it places on the lattice's structure ([`PlacementInput::coords`]): candidates
    /// off the lattice (beside surfaces) are then not offered to it.
    fn lattice_only(&self) -> bool {
        false
    }
}

/// A placement of the candidates `kept` (sorted and deduplicated here), each scored by
/// `scores_of`, timed from `t0`; no order, no details.
pub fn finish(mut kept: Vec<u32>, scores_of: impl Fn(u32) -> f32, t0: Instant) -> Placement {
    kept.sort_unstable();
    kept.dedup();
    Placement {
        scores: kept.iter().map(|i| scores_of(*i)).collect(),
        kept,
        seconds: t0.elapsed().as_secs_f64(),
        order: Vec::new(),
        details: None,
        ranking: None,
    }
}

/// Every free candidate.
pub struct Dense;

impl PlacementMethod for Dense {
    fn name(&self) -> &str {
        "dense"
    }
    fn keeps_all(&self) -> bool {
        true
    }
    fn place(&self, input: &PlacementInput, _: Target) -> Result<Placement, PlacementError> {
        let t0 = Instant::now();
        if input.positions.is_empty() {
            return Err(PlacementError::NoCandidates);
        }
        Ok(finish(
            (0..input.positions.len() as u32).collect(),
            |_| 1.0,
            t0,
        ))
    }
}

/// A seeded random subset.
pub struct Random;

impl PlacementMethod for Random {
    fn name(&self) -> &str {
        "random"
    }
    fn place(&self, input: &PlacementInput, target: Target) -> Result<Placement, PlacementError> {
        let t0 = Instant::now();
        if input.positions.is_empty() {
            return Err(PlacementError::NoCandidates);
        }
        let mut order: Vec<u32> = (0..input.positions.len() as u32).collect();
        let mut rng = crate::rng::stream(input.seed, crate::rng::stage::PLACEMENT, 0);
        order.shuffle(&mut rng);
        order.truncate(target.count().clamp(1, order.len()));
        Ok(finish(order, |_| 1.0, t0))
    }
}

/// The regular sub-lattice closest to the budget.
pub struct Uniform;

impl PlacementMethod for Uniform {
    fn name(&self) -> &str {
        "uniform"
    }
    fn lattice_only(&self) -> bool {
        true
    }
    fn place(&self, input: &PlacementInput, target: Target) -> Result<Placement, PlacementError> {
        let t0 = Instant::now();
        let n = input.positions.len();
        if n == 0 {
            return Err(PlacementError::NoCandidates);
        }
        let want = target.count().clamp(1, n);
        let d = input.dims;
        // Strides per axis; each sub-lattice is centred (equal margins).
        let mut best: Option<(usize, f64, Vec<u32>, UVec3)> = None;
        let max_s = d.max_element().max(1);
        for s in 1..=max_s {
            for (sx, sy, sz) in [
                (s, s, s),
                (s, s + 1, s),
                (s + 1, s, s + 1),
                (s, s, s + 1),
                (s + 1, s, s),
                (s, s + 1, s + 1),
            ] {
                let st = UVec3::new(sx.min(d.x.max(1)), sy.min(d.y.max(1)), sz.min(d.z.max(1)));
                let off = ((d - UVec3::ONE) % st) / 2;
                let kept: Vec<u32> = (0..n as u32)
                    .filter(|i| {
                        let c = input.coords[*i as usize];
                        c.cmpge(off).all() && ((c - off) % st) == UVec3::ZERO
                    })
                    .collect();
                if kept.is_empty() {
                    continue;
                }
                let miss = (kept.len() as i64 - want as i64).unsigned_abs() as usize;
                // Prefer the closest count, then the most even strides.
                let aniso = (st.max_element() - st.min_element()) as f64;
                if best
                    .as_ref()
                    .is_none_or(|(m, a, _, _)| miss < *m || (miss == *m && aniso < *a))
                {
                    best = Some((miss, aniso, kept, st));
                }
            }
            if best.as_ref().is_some_and(|(_, _, k, _)| k.len() < want) {
                break;
            }
        }
        let Some((_, _, kept, st)) = best else {
            return Err(PlacementError::NoCandidates);
        };
        let count = kept.len();
        let mut p = finish(kept, |_| 1.0, t0);
        // Sub-lattices come in steps: say why the count is not the one asked.
        let mut details = serde_json::json!({ "strides": [st.x, st.y, st.z] });
        if count != want {
            details["count_reason"] = format!(
                "the regular sub-lattice closest to {want} probes (strides {}, {}, {} cells) has {count}",
                st.x, st.y, st.z
            )
            .into();
        }
        p.details = Some(details);
        Ok(p)
    }
}

/// What the methods' unit tests place on.
#[cfg(test)]
pub(crate) mod fixture {
    use super::*;
    use crate::eval::CostMode;

    /// A cube lattice of `n` cells a side, 1 m apart from the origin, with zero SH.
    pub struct Cube {
        dims: UVec3,
        coords: Vec<UVec3>,
        pub positions: Vec<DVec3>,
        pub sh: Vec<Sh9Rgb>,
    }

    impl Cube {
        pub fn new(n: u32) -> Cube {
            let coords: Vec<UVec3> = (0..n * n * n)
                .map(|i| UVec3::new(i % n, (i / n) % n, i / (n * n)))
                .collect();
            let positions: Vec<DVec3> = coords.iter().map(|c| c.as_dvec3()).collect();
            Cube {
                dims: UVec3::splat(n),
                sh: vec![Sh9Rgb::ZERO; positions.len()],
                coords,
                positions,
            }
        }

        /// The same lattice with each probe's SH `light(position)`.
        pub fn lit(self, light: impl Fn(DVec3) -> Sh9Rgb) -> Cube {
            let sh = self.positions.iter().map(|p| light(*p)).collect();
            Cube { sh, ..self }
        }

        /// The lattice as a placement input, with `triangles` for geometry.
        pub fn input<'a>(&'a self, triangles: &'a [[DVec3; 3]]) -> PlacementInput<'a> {
            PlacementInput {
                positions: &self.positions,
                sh: &self.sh,
                coords: &self.coords,
                dims: self.dims,
                spacing: 1.0,
                origin: DVec3::ZERO,
                triangles,
                features: &[],
                eps: &[],
                reference: &[],
                cost: EpCost::new(CostMode::Display, &[]),
                seed: 0,
                progress: crate::progress::Progress::quiet(),
                leak: None,
                scenarios: &[],
                scenario_cost: ScenarioCost::Mean,
                scenario_weights: &[],
                ranked: 0,
                twins: &[],
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Uniform hits a count its lattice has exactly and says why when it cannot.
    #[test]
    fn uniform_says_why_its_count_differs() {
        let cube = fixture::Cube::new(5);
        let input = cube.input(&[]);
        // Strides 2, 2, 2 from (0, 0, 0): 27 probes exactly.
        let p = Uniform.place(&input, Target::Count(27)).unwrap();
        assert_eq!(p.kept.len(), 27);
        assert!(p.details.as_ref().unwrap()["count_reason"].is_null());
        // No regular sub-lattice of 5^3 has 25 points.
        let p = Uniform.place(&input, Target::Count(25)).unwrap();
        assert_ne!(p.kept.len(), 25);
        let why = p.details.as_ref().unwrap()["count_reason"]
            .as_str()
            .unwrap();
        assert!(why.contains("closest to 25") && why.contains(&format!("has {}", p.kept.len())));
    }
}

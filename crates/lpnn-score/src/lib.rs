//! # lpnn-score
//!
//! The paper's method: an ONNX network scores every free candidate from its 30 features (and,
//! for lpnn's own model, what its nearest neighbours' features and positions say; see
//! [`model`]), and the selection keeps `round((1 − R_t) · N)` of them. It lives apart from `lpnn-core` (which
//! has no native dependencies) because it loads onnxruntime's shared library at run time; see
//! [`runtime`] for where it is looked for.
//!
//! ```no_run
//! use lpnn_score::{Lpnn, MethodSpec};
//! use lpnn_core::select::SelectRule;
//!
//! // The model built into the binary, 2 threads, the coverage-keeping selection.
//! let method = MethodSpec::parse("lpnn", None, SelectRule::Spread)?.build(2)?;
//! assert_eq!(method.name(), "lpnn");
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! Placement then goes through `lpnn_bake::bake_job` like every other method. Scores are the
//! same bits on any number of threads (a test checks 1 against 2).

pub mod model;
pub mod runtime;

use glam::DVec3;
use lpnn_core::eval::EpCost;
use lpnn_core::placement::{
    Dense, Geometric, Needs, Placement, PlacementError, PlacementInput, PlacementMethod, Random,
    Target, Uniform, greedy::Greedy,
};
use lpnn_core::select::{SelectRule, select};
use lpnn_core::sh::Sh9Rgb;
use lpnn_core::tetra::Tetrahedralization;
pub use model::{Convention, Model, ModelError, ModelInfo};
use std::path::PathBuf;
use std::time::Instant;

/// The shipped model (`models/lpnn.onnx`), built into every binary so that `lpnn bake` works
/// from any folder.
pub const BUILTIN_MODEL: &[u8] = include_bytes!("../../../models/lpnn.onnx");
/// How the built-in model is named in provenance.
pub const BUILTIN_NAME: &str = "lpnn.onnx (built in)";

/// The LPNN method: a model's scores, then a selection rule.
pub struct Lpnn {
    pub model: Model,
    pub rule: SelectRule,
    name: String,
}

impl Lpnn {
    pub fn new(model: Model, rule: SelectRule) -> Lpnn {
        let name = match model.info.convention {
            Convention::Lpnn => "lpnn",
            Convention::Prototype => "lpnn-prototype",
        };
        Lpnn {
            model,
            rule,
            name: name.to_string(),
        }
    }

    /// The built-in model on `threads` threads.
    pub fn builtin(rule: SelectRule, threads: usize) -> Result<Lpnn, ModelError> {
        Ok(Lpnn::new(
            Model::from_bytes(BUILTIN_MODEL, BUILTIN_NAME, threads)?,
            rule,
        ))
    }

    /// Kept indices (best first) at `count` probes.
    fn kept(&self, scores: &[f32], positions: &[DVec3], count: usize) -> Vec<u32> {
        select(self.rule, scores, positions, count)
    }

    /// The smallest count, in the model's order, whose cost at the driving EPs is at most
    /// `percent` (bisection over counts: the error falls as probes are added), with its cost
    /// (when even every candidate misses it, every candidate and that cost).
    fn search(
        &self,
        input: &PlacementInput,
        scores: &[f32],
        percent: f64,
        min: usize,
    ) -> Result<(usize, f64), PlacementError> {
        if input.eps.is_empty() {
            return Err(PlacementError::NoEvalPoints);
        }
        let n = input.positions.len();
        let cost_at = |count: usize| -> Result<f64, PlacementError> {
            let kept = self.kept(scores, input.positions, count);
            let pos: Vec<DVec3> = kept.iter().map(|i| input.positions[*i as usize]).collect();
            let sh: Vec<Sh9Rgb> = kept.iter().map(|i| input.sh[*i as usize]).collect();
            let t = Tetrahedralization::new(&pos, input.seed)?;
            let cost: &EpCost = &input.cost;
            let mean = t
                .weights_batch(input.eps)
                .iter()
                .zip(input.reference)
                .map(|(w, r)| cost.cost(&w.interpolate(&sh), r))
                .sum::<f64>()
                / input.eps.len() as f64;
            Ok(cost.percent(mean))
        };
        let (mut lo, mut hi) = (min.clamp(1, n), n);
        let at_lo = cost_at(lo)?;
        if at_lo <= percent {
            return Ok((lo, at_lo));
        }
        let mut at_hi = cost_at(hi)?;
        // Invariant: cost(lo) > percent; hi is the answer if nothing smaller is.
        while hi - lo > 1 {
            let mid = lo + (hi - lo) / 2;
            let c = cost_at(mid)?;
            if c <= percent {
                (hi, at_hi) = (mid, c);
            } else {
                lo = mid;
            }
        }
        Ok((hi, at_hi))
    }
}

impl PlacementMethod for Lpnn {
    fn name(&self) -> &str {
        &self.name
    }

    fn needs(&self) -> Needs {
        Needs {
            features: true,
            ..Default::default()
        }
    }

    fn supports_max_error(&self) -> bool {
        true
    }

    fn place(&self, input: &PlacementInput, target: Target) -> Result<Placement, PlacementError> {
        let t0 = Instant::now();
        let n = input.positions.len();
        if n == 0 {
            return Err(PlacementError::NoCandidates);
        }
        if input.features.len() != n {
            return Err(PlacementError::NoFeatures);
        }
        let positions: Vec<[f32; 3]> = input
            .positions
            .iter()
            .map(|p| p.as_vec3().to_array())
            .collect();
        let scores = self
            .model
            .score(input.features, &positions)
            .map_err(|e| PlacementError::Score(e.to_string()))?;
        let inference_s = t0.elapsed().as_secs_f64();
        let (count, search) = match target {
            Target::Count(k) => (k.clamp(1, n), None),
            Target::MaxError { percent, min } => {
                let (k, driving) = self.search(input, &scores, percent, min)?;
                (
                    k,
                    Some(serde_json::json!({
                        "max_error_percent": percent,
                        "driving_error_percent": driving,
                        "met_at_driving_eps": driving <= percent,
                    })),
                )
            }
        };
        let mut kept = self.kept(&scores, input.positions, count);
        kept.sort_unstable();
        Ok(Placement {
            scores: kept.iter().map(|i| scores[*i as usize]).collect(),
            kept,
            seconds: t0.elapsed().as_secs_f64(),
            order: Vec::new(),
            details: Some(serde_json::json!({
                "model": self.model.info,
                "select": self.rule,
                "max_error_search": search,
                "inference_s": inference_s,
            })),
        })
    }
}

/// A placement method as the command line names it, with what its name cannot carry.
#[derive(Clone, Debug, PartialEq)]
pub enum MethodSpec {
    Dense,
    Uniform,
    Random,
    Geometric,
    Greedy,
    /// The scorer: a model file (the built-in one when `None`) and the selection rule.
    Lpnn {
        model: Option<PathBuf>,
        rule: SelectRule,
    },
}

/// Every method's command-line name.
pub const METHODS: [&str; 6] = ["lpnn", "greedy", "uniform", "random", "geometric", "dense"];

impl MethodSpec {
    /// The method `name`; `model` and `rule` go to `lpnn` (a model given to another method is
    /// refused rather than ignored).
    pub fn parse(
        name: &str,
        model: Option<PathBuf>,
        rule: SelectRule,
    ) -> Result<MethodSpec, String> {
        let spec = match name {
            "dense" => MethodSpec::Dense,
            "uniform" => MethodSpec::Uniform,
            "random" => MethodSpec::Random,
            "geometric" => MethodSpec::Geometric,
            "greedy" => MethodSpec::Greedy,
            "lpnn" => return Ok(MethodSpec::Lpnn { model, rule }),
            _ => {
                return Err(format!(
                    "unknown method {name:?}; methods: {}",
                    METHODS.join(", ")
                ));
            }
        };
        match model {
            Some(m) => Err(format!(
                "--model {} is for the lpnn method, not {name}",
                m.display()
            )),
            None => Ok(spec),
        }
    }

    /// The method, loading its model (on `threads` onnxruntime threads) if it has one.
    pub fn build(&self, threads: usize) -> Result<Box<dyn PlacementMethod>, ModelError> {
        Ok(match self {
            MethodSpec::Dense => Box::new(Dense),
            MethodSpec::Uniform => Box::new(Uniform),
            MethodSpec::Random => Box::new(Random),
            MethodSpec::Geometric => Box::new(Geometric),
            MethodSpec::Greedy => Box::new(Greedy),
            MethodSpec::Lpnn { model: None, rule } => Box::new(Lpnn::builtin(*rule, threads)?),
            MethodSpec::Lpnn {
                model: Some(p),
                rule,
            } => Box::new(Lpnn::new(Model::from_file(p, threads)?, *rule)),
        })
    }
}

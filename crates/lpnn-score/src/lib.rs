//! # lpnn-score
//!
//! The paper's method: an ONNX network scores every free candidate from its 30 features (and,
//! for lpnn's own model, what its nearest neighbours' features and positions say; see
//! [`model`]), and the selection keeps `round((1 − R_t) · N)` of them, by default polished
//! ([`lpnn_core::placement::polish`]). It lives apart from `lpnn-core` (which
//! has no native dependencies) because it loads onnxruntime's shared library at run time; see
//! [`runtime`] for where it is looked for.
//!
//! ```no_run
//! use lpnn_score::{Lpnn, MethodSpec};
//! use lpnn_core::select::SelectRule;
//!
//! // The model built into the binary, 2 threads, the coverage-keeping selection, then the
//! // polish (greedy decimation of a larger scored pool; `with_polish(false)` leaves it out).
//! let method = MethodSpec::parse("lpnn", None, SelectRule::Spread)?.build(2)?;
//! assert_eq!(method.name(), "lpnn+polish");
//! let fast = MethodSpec::parse("lpnn", None, SelectRule::Spread)?
//!     .with_polish(false)?
//!     .build(2)?;
//! assert_eq!(fast.name(), "lpnn");
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! Placement then goes through `lpnn_bake::job` like every other method. Scores are the
//! same bits on any number of threads (a test checks 1 against 2).

pub mod model;
pub mod runtime;

use glam::DVec3;
use lpnn_core::placement::greedy::Updates;
use lpnn_core::placement::polish::{Polished, polish, polish_with, pool_size};
use lpnn_core::placement::{
    Dense, Geometric, Needs, Placement, PlacementError, PlacementInput, PlacementMethod, Random,
    Ranking, Target, Uniform, finish, greedy::Greedy,
};
use lpnn_core::select::{SelectRule, select};
use lpnn_core::sh::Sh9Rgb;
use lpnn_core::tetra::cost_at;
pub use model::{Convention, Model, ModelError, ModelInfo};
use std::path::PathBuf;
use std::time::Instant;

/// The shipped model (`models/lpnn.onnx`), built into every binary so that `lpnn bake` works
/// from any folder.
pub const BUILTIN_MODEL: &[u8] = include_bytes!("../../../models/lpnn.onnx");
/// How the built-in model is named in provenance.
pub const BUILTIN_NAME: &str = "lpnn.onnx (built in)";

/// The LPNN method: a model's scores, then a selection rule, then optionally a polish
/// ([`lpnn_core::placement::polish`]: the rule keeps a larger pool, which greedy decimation
/// with the candidates as evaluation points brings down to the budget).
pub struct Lpnn {
    pub model: Model,
    pub rule: SelectRule,
    pub polish: bool,
    /// How the polish's decimation keeps its estimates: `None` (the default) as
    /// [`polish`] chooses by the pool's size; `Some` to compare (`benches/`, the scaling
    /// table: the eager polish as it was before lazy updates).
    pub polish_updates: Option<Updates>,
    /// How the scores of several lighting scenarios fold into one per candidate.
    pub scenario_scores: ScenarioScores,
    /// Which candidates the polish decimates.
    pub pool: PolishPool,
}

/// Which candidates lpnn's polish decimates to the budget.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PolishPool {
    /// A pool the scores choose, up to three times the budget
    /// ([`lpnn_core::placement::polish::pool_size`]): the default.
    #[default]
    Scores,
    /// Every candidate: the scores then choose nothing, and the polish is greedy decimation
    /// with the candidates as evaluation points, at the cost of decimating all of them.
    /// Measured between thin walls with candidates before every wall
    /// (`--surface-candidates all`, `docs/reach.md`): at a quarter of the candidates the
    /// layouts read 63 to 66% less light through walls than the default's on the lattice
    /// alone, at the same or a lower display error; the scored pool leaves out the candidates
    /// beside the walls that keep the light apart. On the lattice alone it measured 0.95 to
    /// 1.09x the scored pool's display error.
    All,
}

impl std::str::FromStr for PolishPool {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "scores" => Ok(PolishPool::Scores),
            "all" => Ok(PolishPool::All),
            _ => Err(format!("unknown polish pool {s:?}: scores or all")),
        }
    }
}

/// How a candidate's scores under several lighting scenarios (each scenario's features
/// scored by the model) become the one that selects it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ScenarioScores {
    /// The largest: a candidate that matters in any scenario is kept.
    Max,
    /// The mean over the scenarios.
    Mean,
    /// The polish's pool is every scenario's own pool (each selected by that scenario's
    /// scores) together, and the polish chooses among them for all; without the polish, the
    /// maximum. The default: measured in `docs/scenarios.md`, it came closest to each
    /// scenario's own layout.
    #[default]
    Pools,
}

impl Lpnn {
    /// `model`'s scores and `rule`, polished: the method `lpnn bake` places with by default
    /// ([`Lpnn::with_polish`]`(false)` for the scores and the selection alone).
    pub fn new(model: Model, rule: SelectRule) -> Lpnn {
        Lpnn {
            model,
            rule,
            polish: true,
            polish_updates: None,
            scenario_scores: ScenarioScores::default(),
            pool: PolishPool::default(),
        }
    }

    /// The same method with the polish on or off.
    pub fn with_polish(self, polish: bool) -> Lpnn {
        Lpnn { polish, ..self }
    }

    /// The same method with the polish decimating `pool`.
    pub fn with_pool(self, pool: PolishPool) -> Lpnn {
        Lpnn { pool, ..self }
    }

    /// The built-in model on `threads` threads, polished as [`Lpnn::new`] is.
    pub fn builtin(rule: SelectRule, threads: usize) -> Result<Lpnn, ModelError> {
        Ok(Lpnn::new(
            Model::from_bytes(BUILTIN_MODEL, BUILTIN_NAME, threads)?,
            rule,
        ))
    }

    /// Kept indices at `count` probes, whether the polish made them (it is asked for and
    /// applies: see [`polish`]; where it does not, the rule's own selection at `count`), and
    /// its ranking where it made one.
    fn kept(
        &self,
        input: &PlacementInput,
        scores: &[f32],
        per_scenario: &[Vec<f32>],
        count: usize,
    ) -> Result<(Vec<u32>, bool, Option<Ranking>), PlacementError> {
        if self.polish {
            let n = input.positions.len();
            let size = pool_size(count, n);
            let pool = match (self.pool, self.scenario_scores) {
                (PolishPool::All, _) => (0..n as u32).collect(),
                (PolishPool::Scores, ScenarioScores::Pools) if per_scenario.len() > 1 => {
                    joined_pools(
                        per_scenario
                            .iter()
                            .map(|s| select(self.rule, s, input.positions, size)),
                        n,
                    )
                }
                (PolishPool::Scores, _) => select(self.rule, scores, input.positions, size),
            };
            let kept = match self.polish_updates {
                None => polish(input, &pool, count)?,
                Some(u) => polish_with(input, &pool, count, u)?,
            };
            if let Some(Polished { kept, ranking }) = kept {
                return Ok((kept, true, ranking));
            }
        }
        Ok((
            select(self.rule, scores, input.positions, count),
            false,
            None,
        ))
    }

    /// The smallest count, in the model's order (the selection without the polish), whose cost
    /// at the driving EPs is at most `percent` (doubling, then bisection over counts: the error
    /// falls as probes are added), with its cost (when even every candidate misses it, every candidate
    /// and that cost). The polish comes once, after the search: polishing every step would
    /// cost a dozen polishes.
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
            driving_cost(input, &select(self.rule, scores, input.positions, count))
        };
        let first = min.clamp(1, n);
        let at_first = cost_at(first)?;
        if at_first <= percent {
            return Ok((first, at_first));
        }
        // Doubling first, to an upper bound, so that no step tetrahedralizes more than twice
        // the answer's count (bisecting from every candidate made the first steps the
        // dearest); then bisection from the minimum, as before, where the error is not
        // monotone in the count.
        let mut hi = first;
        let mut at_hi = loop {
            hi = (2 * hi).min(n);
            let c = cost_at(hi)?;
            if c <= percent || hi == n {
                break c;
            }
        };
        let mut lo = first;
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

/// The scenarios' pools (each candidate indices below `n`, in its selection's order) as one:
/// every member once, by its best rank in any pool, ties by index.
///
/// Why this order: the polish depends on its pool's order (its tetrahedra's symbolic
/// perturbation and its ties follow it), and #24 asks both that two equal scenarios place
/// exactly as one and that the scenarios' order moves no probe. Ranks give both by
/// construction: equal pools join into that pool in its own order, and the best rank does not
/// depend on which scenario comes first. Index order (before 2026-12-25) kept the scenarios'
/// order but not the first: two equal scenarios placed differently from one on three of six
/// generated day/night levels, and on five of six with candidates beside floors (the first
/// scenario's pool, then what each next one adds, had the opposite flaw).
fn joined_pools(pools: impl Iterator<Item = Vec<u32>>, n: usize) -> Vec<u32> {
    let mut best = vec![u32::MAX; n];
    for pool in pools {
        for (rank, i) in pool.iter().enumerate() {
            best[*i as usize] = best[*i as usize].min(rank as u32);
        }
    }
    let mut out: Vec<u32> = (0..n as u32)
        .filter(|i| best[*i as usize] != u32::MAX)
        .collect();
    out.sort_unstable_by_key(|i| (best[*i as usize], *i));
    out
}

/// The cost of the probes `kept` at the driving EPs of `input`, as [`lpnn_core::eval::EpCost::percent`] reports
/// it; under several scenarios the worst scenario's.
fn driving_cost(input: &PlacementInput, kept: &[u32]) -> Result<f64, PlacementError> {
    let pos: Vec<DVec3> = kept.iter().map(|i| input.positions[*i as usize]).collect();
    let mut worst = 0.0f64;
    for l in input.lightings() {
        let sh: Vec<Sh9Rgb> = kept.iter().map(|i| l.sh[*i as usize]).collect();
        worst = worst.max(cost_at(
            &pos,
            &sh,
            input.eps,
            l.reference,
            &l.cost,
            input.seed,
        )?);
    }
    Ok(worst)
}

impl PlacementMethod for Lpnn {
    /// `lpnn` (or `lpnn-prototype` for the prototype's model), `+polish` when polished.
    fn name(&self) -> &str {
        match (self.model.info.convention, self.polish) {
            (Convention::Lpnn, false) => "lpnn",
            (Convention::Lpnn, true) => "lpnn+polish",
            (Convention::Prototype, false) => "lpnn-prototype",
            (Convention::Prototype, true) => "lpnn-prototype+polish",
        }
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
        if input.lightings().any(|l| l.features.len() != n) {
            return Err(PlacementError::NoFeatures);
        }
        let positions: Vec<[f32; 3]> = input
            .positions
            .iter()
            .map(|p| p.as_vec3().to_array())
            .collect();
        let per_scenario: Vec<Vec<f32>> = input
            .lightings()
            .map(|l| {
                self.model
                    .score(l.features, &positions)
                    .map_err(|e| PlacementError::Score(Box::new(e)))
            })
            .collect::<Result<_, _>>()?;
        let mut scores = per_scenario[0].clone();
        for more in &per_scenario[1..] {
            for (s, m) in scores.iter_mut().zip(more) {
                *s = match self.scenario_scores {
                    ScenarioScores::Max | ScenarioScores::Pools => s.max(*m),
                    ScenarioScores::Mean => *s + m,
                };
            }
        }
        if self.scenario_scores == ScenarioScores::Mean && per_scenario.len() > 1 {
            let k = per_scenario.len() as f32;
            scores.iter_mut().for_each(|s| *s /= k);
        }
        let inference_s = t0.elapsed().as_secs_f64();
        let mut ranking = None;
        let (kept, polished, search) = match target {
            Target::Count(k) => {
                let (kept, polished, r) =
                    self.kept(input, &scores, &per_scenario, k.clamp(1, n))?;
                // The polish's removals, scored as kept probes are: by the model.
                ranking = r.map(|mut r| {
                    for m in &mut r.removals {
                        m.score = scores[m.index as usize];
                    }
                    r
                });
                (kept, polished, None)
            }
            Target::MaxError { percent, min } => {
                let (k, plain_cost) = self.search(input, &scores, percent, min)?;
                // The polished set is kept unless it is worse at the driving EPs than the
                // unpolished one the search found (the polish minimises the error at the
                // candidates, not at those EPs), so the target the search met stays met.
                let (kept, driving, polished) = match self.kept(input, &scores, &per_scenario, k)? {
                    (p, true, _) => match driving_cost(input, &p)? {
                        c if c <= plain_cost => (p, c, true),
                        _ => (
                            select(self.rule, &scores, input.positions, k),
                            plain_cost,
                            false,
                        ),
                    },
                    (plain, false, _) => (plain, plain_cost, false),
                };
                (
                    kept,
                    polished,
                    Some(serde_json::json!({
                        "max_error_percent": percent,
                        "driving_error_percent": driving,
                        "met_at_driving_eps": driving <= percent,
                    })),
                )
            }
        };
        let mut out = finish(kept, |i| scores[i as usize], t0);
        out.ranking = ranking;
        out.details = Some(serde_json::json!({
                "model": self.model.info,
                "select": self.rule,
                "polish": self.polish,
                "polished": polished,
                "max_error_search": search,
                "inference_s": inference_s,
        }));
        if let Some(d) = out.details.as_mut() {
            if self.polish {
                d["pool"] = serde_json::json!(self.pool);
            }
            if !input.scenarios.is_empty() {
                d["scenario_scores"] = serde_json::json!(self.scenario_scores);
            }
        }
        Ok(out)
    }
}

/// The method as a user names it (the `lpnn` binary's `--method`, `--model`, `--select`,
/// `--no-polish`); [`MethodOptions::spec`] checks it.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::Args))]
#[serde(default)]
pub struct MethodOptions {
    /// Placement method: lpnn (the paper's network), greedy, uniform, random, geometric, dense.
    #[cfg_attr(feature = "clap", arg(long, default_value = "lpnn", value_parser = clap::builder::PossibleValuesParser::new(METHODS)))]
    pub method: String,
    /// The scoring model of lpnn (ONNX; default: the shipped models/lpnn.onnx, built in). The
    /// published prototype's model runs too, on its raw-feature convention.
    #[cfg_attr(feature = "clap", arg(long))]
    pub model: Option<PathBuf>,
    /// How lpnn keeps probes from its scores: spread (score order, neighbours suppressed, so
    /// that every region keeps probes) or top (the paper's plain top-k).
    #[cfg_attr(feature = "clap", arg(long, default_value = "spread"))]
    pub select: SelectRule,
    /// lpnn only: leave out the polish. By default lpnn's selection keeps a larger pool by the
    /// scores and decimates it greedily to the budget, with the free candidates as evaluation
    /// points (within a few percent of greedy's error); without it, the scores and the
    /// selection alone.
    #[cfg_attr(feature = "clap", arg(long))]
    pub no_polish: bool,
    /// lpnn only: which candidates the polish decimates: scores (a pool the scores choose, up
    /// to three times the budget) or all (every candidate: greedy decimation with the
    /// candidates as evaluation points; with --surface-candidates all, between thin walls, it
    /// reads far less light through them).
    #[cfg_attr(feature = "clap", arg(long, default_value = "scores"))]
    pub polish_pool: PolishPool,
}

impl Default for MethodOptions {
    fn default() -> Self {
        MethodOptions {
            method: "lpnn".into(),
            model: None,
            select: SelectRule::Spread,
            no_polish: false,
            polish_pool: PolishPool::Scores,
        }
    }
}

impl MethodOptions {
    /// The method these options name, checked (a model or `no_polish` for a method that has
    /// neither is refused rather than ignored).
    pub fn spec(&self) -> Result<MethodSpec, MethodError> {
        let spec = MethodSpec::parse(&self.method, self.model.clone(), self.select)?;
        let spec = match self.no_polish {
            true => spec.with_polish(false)?,
            false => spec,
        };
        match self.polish_pool {
            PolishPool::Scores => Ok(spec),
            pool => spec.with_pool(pool),
        }
    }
}

/// The methods of a comparison as a user names them ([`MethodSpec::compare_set`]).
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "clap", derive(clap::Args))]
pub struct MethodSetOptions {
    /// Methods, comma-separated.
    #[cfg_attr(
        feature = "clap",
        arg(
            long,
            value_delimiter = ',',
            default_value = "dense,uniform,random,geometric,greedy,lpnn"
        )
    )]
    pub methods: Vec<String>,
    /// Also place with this model as a second scorer (for example the published prototype's
    /// lightprobe_model.onnx), in its own rows.
    #[cfg_attr(feature = "clap", arg(long))]
    pub model: Option<PathBuf>,
    /// Selection rule of the lpnn rows: spread or top.
    #[cfg_attr(feature = "clap", arg(long, default_value = "spread"))]
    pub select: SelectRule,
    /// Leave out the polished lpnn rows (`lpnn+polish`, what `lpnn bake` places by default).
    #[cfg_attr(feature = "clap", arg(long))]
    pub no_polish: bool,
    /// Which candidates the polished lpnn rows decimate: scores or all (as `bake`'s).
    #[cfg_attr(feature = "clap", arg(long, default_value = "scores"))]
    pub polish_pool: PolishPool,
}

impl MethodSetOptions {
    /// The methods, built (models loaded on `threads` onnxruntime threads).
    pub fn build(&self, threads: usize) -> Result<Vec<Box<dyn PlacementMethod>>, MethodSetError> {
        let (model, polish) = (self.model.clone(), !self.no_polish);
        if !polish && self.polish_pool != PolishPool::Scores {
            return Err(MethodError::PoolWithoutPolish.into());
        }
        let specs = MethodSpec::compare_set(&self.methods, model, self.select, polish)?
            .into_iter()
            .map(|s| match s {
                MethodSpec::Lpnn { polish: true, .. } => s.with_pool(self.polish_pool),
                s => Ok(s),
            })
            .collect::<Result<Vec<_>, _>>()?;
        if specs.is_empty() {
            return Err(MethodSetError::Empty);
        }
        Ok(specs
            .iter()
            .map(|s| s.build(threads))
            .collect::<Result<_, _>>()?)
    }
}

/// Why a comparison's methods cannot be made.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MethodSetError {
    #[error(transparent)]
    Method(#[from] MethodError),
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error("name at least one method of {}", METHODS.join(", "))]
    Empty,
}

/// A placement method as the command line names it, with what its name cannot carry.
#[derive(Clone, Debug, PartialEq)]
pub enum MethodSpec {
    Dense,
    Uniform,
    Random,
    Geometric,
    Greedy,
    /// The scorer: a model file (the built-in one when `None`), the selection rule, whether
    /// the selection is polished ([`Lpnn::polish`]) and what the polish decimates
    /// ([`Lpnn::pool`]).
    Lpnn {
        model: Option<PathBuf>,
        rule: SelectRule,
        polish: bool,
        pool: PolishPool,
    },
}

/// Every method's name, as [`MethodSpec::parse`] takes it (and the command line's `--method`).
pub const METHODS: [&str; 6] = ["lpnn", "greedy", "uniform", "random", "geometric", "dense"];

/// A method that cannot be made as asked.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum MethodError {
    #[error("unknown method {name:?}; methods: {}", METHODS.join(", "))]
    Unknown { name: String },
    #[error("a model ({}) is for the lpnn method, not {method}", .model.display())]
    Model {
        model: PathBuf,
        method: &'static str,
    },
    #[error("the polish is lpnn's; {method} has none to leave out")]
    Polish { method: &'static str },
    #[error("the polish pool is lpnn's polish's; {method} has no polish")]
    Pool { method: &'static str },
    #[error("a polish pool is for the polish, which --no-polish leaves out")]
    PoolWithoutPolish,
}

impl MethodError {
    /// The command-line option ([`MethodOptions`]) that asked for what is refused.
    pub fn flag(&self) -> &'static str {
        match self {
            MethodError::Unknown { .. } => "--method",
            MethodError::Model { .. } => "--model",
            MethodError::Polish { .. } => "--no-polish",
            MethodError::Pool { .. } | MethodError::PoolWithoutPolish => "--polish-pool",
        }
    }
}

impl MethodSpec {
    /// The method `name`; `model` and `rule` go to `lpnn` (a model given to another method is
    /// refused rather than ignored).
    pub fn parse(
        name: &str,
        model: Option<PathBuf>,
        rule: SelectRule,
    ) -> Result<MethodSpec, MethodError> {
        let spec = match name {
            "dense" => MethodSpec::Dense,
            "uniform" => MethodSpec::Uniform,
            "random" => MethodSpec::Random,
            "geometric" => MethodSpec::Geometric,
            "greedy" => MethodSpec::Greedy,
            // Polished by default, as `lpnn bake` places (`with_polish(false)`: scores and
            // selection alone).
            "lpnn" => {
                return Ok(MethodSpec::Lpnn {
                    model,
                    rule,
                    polish: true,
                    pool: PolishPool::Scores,
                });
            }
            _ => {
                return Err(MethodError::Unknown {
                    name: name.to_string(),
                });
            }
        };
        match model {
            Some(model) => Err(MethodError::Model {
                model,
                method: spec.name(),
            }),
            None => Ok(spec),
        }
    }

    /// The method's name, one of [`METHODS`].
    pub fn name(&self) -> &'static str {
        match self {
            MethodSpec::Dense => "dense",
            MethodSpec::Uniform => "uniform",
            MethodSpec::Random => "random",
            MethodSpec::Geometric => "geometric",
            MethodSpec::Greedy => "greedy",
            MethodSpec::Lpnn { .. } => "lpnn",
        }
    }

    /// The same spec with lpnn's polish on or off; another method has no polish, and asking
    /// for it there is refused rather than ignored.
    pub fn with_polish(mut self, polish: bool) -> Result<MethodSpec, MethodError> {
        match &mut self {
            MethodSpec::Lpnn { polish: p, .. } => *p = polish,
            s => return Err(MethodError::Polish { method: s.name() }),
        }
        Ok(self)
    }

    /// The same spec with lpnn's polish decimating `pool`; refused for another method, and
    /// for `pool` all where the polish is left out.
    pub fn with_pool(mut self, pool: PolishPool) -> Result<MethodSpec, MethodError> {
        match &mut self {
            MethodSpec::Lpnn { polish: false, .. } if pool != PolishPool::Scores => {
                return Err(MethodError::PoolWithoutPolish);
            }
            MethodSpec::Lpnn { pool: p, .. } => *p = pool,
            s => return Err(MethodError::Pool { method: s.name() }),
        }
        Ok(self)
    }

    /// The methods of a comparison: each of `names` (lpnn twice, its scores and selection alone
    /// and, with `polish`, polished as `lpnn bake` places), then `model` as a second scorer in
    /// the same two rows.
    pub fn compare_set(
        names: &[String],
        model: Option<PathBuf>,
        rule: SelectRule,
        polish: bool,
    ) -> Result<Vec<MethodSpec>, MethodError> {
        let mut out = Vec::new();
        let lpnn = |spec: MethodSpec, out: &mut Vec<MethodSpec>| -> Result<(), MethodError> {
            out.push(spec.clone().with_polish(false)?);
            if polish {
                out.push(spec.with_polish(true)?);
            }
            Ok(())
        };
        for name in names.iter().map(|n| n.trim()).filter(|n| !n.is_empty()) {
            match MethodSpec::parse(name, None, rule)? {
                s @ MethodSpec::Lpnn { .. } => lpnn(s, &mut out)?,
                s => out.push(s),
            }
        }
        if let Some(m) = model {
            lpnn(MethodSpec::parse("lpnn", Some(m), rule)?, &mut out)?;
        }
        Ok(out)
    }

    /// The method, loading its model (on `threads` onnxruntime threads) if it has one.
    pub fn build(&self, threads: usize) -> Result<Box<dyn PlacementMethod>, ModelError> {
        Ok(match self {
            MethodSpec::Dense => Box::new(Dense),
            MethodSpec::Uniform => Box::new(Uniform),
            MethodSpec::Random => Box::new(Random),
            MethodSpec::Geometric => Box::new(Geometric),
            MethodSpec::Greedy => Box::new(Greedy),
            MethodSpec::Lpnn {
                model,
                rule,
                polish,
                pool,
            } => {
                let lpnn = match model {
                    None => Lpnn::builtin(*rule, threads)?,
                    Some(p) => Lpnn::new(Model::from_file(p, threads)?, *rule),
                };
                Box::new(lpnn.with_polish(*polish).with_pool(*pool))
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::joined_pools;

    /// Equal pools join into that pool in its own order, whichever comes first; different
    /// pools join the same way in either order, each member once, by its best rank.
    #[test]
    fn pools_join_by_best_rank() {
        let a = vec![7, 2, 9, 4];
        assert_eq!(joined_pools([a.clone(), a.clone()].into_iter(), 10), a);
        assert_eq!(joined_pools([a.clone()].into_iter(), 10), a);
        let b = vec![4, 8, 2, 1];
        let ab = joined_pools([a.clone(), b.clone()].into_iter(), 10);
        assert_eq!(ab, joined_pools([b, a].into_iter(), 10));
        // Best ranks: 0 for 4 and 7 (by index), 1 for 2 and 8, 2 for 9, 3 for 1.
        assert_eq!(ab, vec![4, 7, 2, 8, 9, 1]);
    }
}

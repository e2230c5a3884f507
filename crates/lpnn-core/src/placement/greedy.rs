//! VVP21 / LumiProbes illumination-driven decimation, made incremental.
//!
//! From the dense set, repeatedly remove the probe whose removal raises the EP cost least,
//! until the budget, the maximum error, or 4 probes. LumiProbes re-tetrahedralizes everything
//! for every trial removal (about O(N³ E)). Here:
//! - Removing probe v changes only the EPs whose weights use v. The others keep their cell, or
//!   their nearest hull face, which survives the removal and stays the nearest.
//! - Their new weights come from the Delaunay tetrahedralization of v's *link* (the vertices of
//!   the cells around v), built with the same index order as the global one, so the symbolic
//!   perturbation agrees. For an interior v its cells inside the hole are exactly the global
//!   re-triangulation. For a hull vertex, EPs left outside take the nearest point of the
//!   link's hull: a local estimate, used for ranking only.
//! - Estimates sit in a priority queue: after a removal only the link of the removed probe is
//!   out of date, since nothing else changed. [`Greedy`] re-estimates it at once
//!   ([`Updates::Eager`]); the polish marks it stale and re-estimates a candidate only when
//!   it reaches the top of the queue ([`Updates::Lazy`]).
//! - Removals are committed locally the same way. [`Greedy`]'s link vertices gain every edge
//!   of the link's tetrahedralization (a superset of their true links), with an exact rebuild
//!   every 16 removals and after every removal under an error target (whose stopping rule
//!   needs the exact cost). The polish's gain only the edges of the cells that fill the hole,
//!   which keeps the links exact, and never rebuilds.
//!   The layout's reported error is always measured afresh on the final tetrahedralization.
//! - Twins ([`PlacementInput::twins`]: candidates facing each other across a thin wall) are
//!   removed together, ranked by the sum of their two estimates (each made with the other
//!   present), so that no kept probe stands before one side of a wall without its twin on the
//!   other, where the points just beyond the wall would read it through the wall. Only the
//!   count's last removal may split a pair. Measured in docs/reach.md: greedy's layouts of
//!   thin-walled rooms leak 3 to 15% less with twins together among candidates before every
//!   wall, and about half as much with lattice neighbours across a wall as twins too.
//!
//! Lazy updates and exact links, measured on a generated flat at R_t 0.9 (the README's scaling
//! table): at 158k candidates the polish took 0.11x of the eager polish's time, with display
//! error and relative RMSE 1.003x and 1.002x of its at the same evaluation points. Lazy
//! refreshes made 1.7 estimates a removal where eager ones made about 19.

use super::{
    NO_TWIN, Placement, PlacementError, PlacementInput, PlacementMethod, Ranking, Removal,
    ScenarioCost, Target, finish,
};
use crate::sh::Sh9Rgb;
use crate::tetra::predicates::in_sphere;
use crate::tetra::{Kind, Tetrahedralization};
use glam::DVec3;
use rayon::prelude::*;
use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::time::Instant;

/// See the module doc.
pub struct Greedy;

/// Local removals between exact rebuilds (an error target rebuilds after every removal).
pub const REBUILD_EVERY: usize = 16;

/// [`Updates::Lazy`]: how many stale estimates from the top of the queue are refreshed
/// together (in parallel) before the next removal.
pub const REFRESH_BATCH: usize = 16;

struct State {
    /// Active candidate ids, ascending (the tetrahedralization's input order).
    ids: Vec<u32>,
    /// Per EP: weights as (candidate id, weight).
    ep_weights: Vec<[(u32, f64); 4]>,
    /// Per EP: current cost (fraction).
    ep_cost: Vec<f64>,
    /// Per candidate: the EPs whose weights use it.
    users: Vec<Vec<u32>>,
    /// Per candidate: its link (neighbouring active candidates), ascending; empty when the
    /// triangulation is degenerate (then estimates rebuild).
    link: Vec<Vec<u32>>,
}

/// How decimation keeps its estimates of what each removal costs up to date.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Updates {
    /// Re-estimate every candidate a removal touches at once (in parallel), with an exact
    /// rebuild every `rebuild_every` local removals (at least 1; `usize::MAX`: only where a
    /// removal's link is degenerate), links a superset of the true ones between rebuilds.
    /// [`Greedy`], the teacher, with [`REBUILD_EVERY`]; the polish before lazy updates with
    /// `usize::MAX`.
    Eager { rebuild_every: usize },
    /// Eager re-estimates, no rebuilds, and exact links (each removal adds only the edges of
    /// the cells that fill its hole): smaller links, so cheaper estimates. The polish of small
    /// pools ([`super::polish`]).
    EagerExact,
    /// Mark the touched candidates stale, requeue them at their estimate less how much their
    /// EPs' costs have risen since, and re-estimate one only when it reaches the top of the
    /// queue (lazy greedy), a batch at a time ([`REFRESH_BATCH`]); most are touched again
    /// before they reach it. Exact links, no rebuilds. The polish of large pools.
    Lazy,
}

fn interpolate(w: &[(u32, f64); 4], sh: &[Sh9Rgb]) -> Sh9Rgb {
    let mut s = Sh9Rgb::ZERO;
    for (i, x) in w {
        if *x > 0.0 {
            s.lerp_add(&sh[*i as usize], *x as f32);
        }
    }
    s
}

impl State {
    fn build(input: &PlacementInput, active: &[bool]) -> Result<State, PlacementError> {
        let ids: Vec<u32> = (0..active.len() as u32)
            .filter(|i| active[*i as usize])
            .collect();
        let pts: Vec<DVec3> = ids.iter().map(|i| input.positions[*i as usize]).collect();
        let t = Tetrahedralization::new(&pts, input.seed)?;
        let ep_weights: Vec<[(u32, f64); 4]> = t
            .weights_batch(input.eps)
            .iter()
            .map(|w| std::array::from_fn(|k| (ids[w.indices[k] as usize], w.weights[k])))
            .collect();
        let ep_cost: Vec<f64> = ep_weights
            .par_iter()
            .enumerate()
            .map(|(e, w)| cost_at(input, w, e))
            .collect();
        let n = active.len();
        let mut users = vec![Vec::new(); n];
        for (e, w) in ep_weights.iter().enumerate() {
            for (i, x) in w {
                if *x > 0.0 && users[*i as usize].last() != Some(&(e as u32)) {
                    users[*i as usize].push(e as u32);
                }
            }
        }
        let mut link = vec![Vec::new(); n];
        if let Kind::Volume(d) = &t.kind {
            for (_, c) in d.finite_cells() {
                for a in c.vertices {
                    for b in c.vertices {
                        if a != b {
                            // Unique indices to input (= position in `ids`, no duplicates among
                            // lattice candidates) to candidate ids.
                            let (ca, cb) =
                                (t.unique_to_input[a as usize], t.unique_to_input[b as usize]);
                            link[ids[ca as usize] as usize].push(ids[cb as usize]);
                        }
                    }
                }
            }
            for l in &mut link {
                l.sort_unstable();
                l.dedup();
            }
        }
        Ok(State {
            ids,
            ep_weights,
            ep_cost,
            users,
            link,
        })
    }

    /// The mean EP cost (fraction).
    fn total(&self) -> f64 {
        self.ep_cost.iter().sum::<f64>() / self.ep_cost.len().max(1) as f64
    }

    /// New weights of the EPs that use `v`, were `v` removed: from the Delaunay of `v`'s link
    /// (ascending candidate ids, so the perturbation agrees with the global one), or from a
    /// rebuild without `v` when the link is too small to span a volume.
    fn reweigh(&self, input: &PlacementInput, v: u32) -> Option<Vec<[(u32, f64); 4]>> {
        let users = &self.users[v as usize];
        let local: Vec<u32> = if self.link[v as usize].len() >= 4 {
            self.link[v as usize]
                .iter()
                .copied()
                .filter(|u| *u != v)
                .collect()
        } else {
            self.ids.iter().copied().filter(|i| *i != v).collect()
        };
        if local.is_empty() {
            return None;
        }
        let pts: Vec<DVec3> = local.iter().map(|i| input.positions[*i as usize]).collect();
        let t = Tetrahedralization::new(&pts, input.seed).ok()?;
        let mut hint = 0;
        Some(
            users
                .iter()
                .map(|e| {
                    let w = t.weights(input.eps[*e as usize], &mut hint);
                    std::array::from_fn(|k| (local[w.indices[k] as usize], w.weights[k]))
                })
                .collect(),
        )
    }

    /// The change of the mean EP cost if candidate `v` were removed.
    fn delta(&self, input: &PlacementInput, v: u32) -> f64 {
        let users = &self.users[v as usize];
        if users.is_empty() {
            return 0.0;
        }
        let Some(weights) = self.reweigh(input, v) else {
            return f64::INFINITY;
        };
        let change: f64 = users
            .iter()
            .zip(&weights)
            .map(|(e, w)| cost_at(input, w, *e as usize) - self.ep_cost[*e as usize])
            .sum();
        change / self.ep_cost.len() as f64
    }

    /// Removes `v` locally: its EPs take their weights from the Delaunay tetrahedralization of
    /// its link, and the link vertices gain that tetrahedralization's edges as neighbours.
    /// With `exact_links` only the edges of the cells that fill the hole, so that the links
    /// stay the true ones; otherwise (the teacher, as it has always been) every edge, a
    /// superset, which gives the same cells inside each hole. Where `rise` is given (lazy
    /// updates: per candidate, how much the costs of the EPs it serves have risen since its
    /// estimate), the EPs' new costs add to it. Returns the candidates whose estimates changed.
    fn remove_local(
        &mut self,
        input: &PlacementInput,
        v: u32,
        exact_links: bool,
        mut rise: Option<&mut [f64]>,
    ) -> Vec<u32> {
        let link: Vec<u32> = std::mem::take(&mut self.link[v as usize])
            .into_iter()
            .filter(|u| *u != v)
            .collect();
        let users = std::mem::take(&mut self.users[v as usize]);
        if let Ok(at) = self.ids.binary_search(&v) {
            self.ids.remove(at);
        }
        let mut dirty: Vec<u32> = link.clone();
        for u in &link {
            self.link[*u as usize].retain(|x| *x != v);
        }
        let pts: Vec<DVec3> = link.iter().map(|i| input.positions[*i as usize]).collect();
        let Ok(t) = Tetrahedralization::new(&pts, input.seed) else {
            return dirty;
        };
        if let Kind::Volume(d) = &t.kind {
            let at = input.positions[v as usize].to_array();
            for (_, c) in d.finite_cells() {
                let ids = c
                    .vertices
                    .map(|a| link[t.unique_to_input[a as usize] as usize]);
                // Exact links: only the cells that fill the hole, those whose circumsphere held
                // v (perturbed as the global tetrahedralization is, by candidate order). The
                // others lie outside it, and their edges would grow links past the true ones.
                if exact_links && !in_sphere(c.vertices.map(|a| &d.points[a as usize]), ids, &at, v)
                {
                    continue;
                }
                for (ka, a) in c.vertices.iter().enumerate() {
                    for (kb, b) in c.vertices.iter().enumerate() {
                        if a != b {
                            let (ca, cb) = (ids[ka], ids[kb]);
                            let l = &mut self.link[ca as usize];
                            if let Err(pos) = l.binary_search(&cb) {
                                l.insert(pos, cb);
                            }
                        }
                    }
                }
            }
        }
        let mut hint = 0;
        for e in users {
            let w = t.weights(input.eps[e as usize], &mut hint);
            let w: [(u32, f64); 4] =
                std::array::from_fn(|k| (link[w.indices[k] as usize], w.weights[k]));
            let new = cost_at(input, &w, e as usize);
            if let Some(rise) = rise.as_deref_mut() {
                let risen = (new - self.ep_cost[e as usize]).max(0.0);
                for (u, x) in w {
                    if x > 0.0 {
                        rise[u as usize] += risen;
                    }
                }
            }
            self.ep_cost[e as usize] = new;
            // Drop the EP from its old vertices, add it to the new ones.
            for (u, x) in self.ep_weights[e as usize] {
                if u != v && x > 0.0 {
                    self.users[u as usize].retain(|f| *f != e);
                    dirty.push(u);
                }
            }
            for (u, x) in w {
                if x > 0.0 && !self.users[u as usize].contains(&e) {
                    self.users[u as usize].push(e);
                    dirty.push(u);
                }
            }
            self.ep_weights[e as usize] = w;
        }
        dirty.sort_unstable();
        dirty.dedup();
        dirty
    }
}

/// The cost of EP `ep` at weights `w`, with the input's price on leaks, if any; under
/// several lighting scenarios, their costs folded as `input.scenario_cost` says.
fn cost_at(input: &PlacementInput, w: &[(u32, f64); 4], ep: usize) -> f64 {
    // The share of the EP's weight read through walls: the same in every scenario.
    let hidden = input.leak.as_ref().map_or(0.0, |leak| {
        let at = input.eps[ep];
        crate::eval::hidden_share(w, |i| (leak.blocked)(at, input.positions[i as usize]))
    });
    let weight = input.leak.as_ref().map_or(0.0, |l| l.weight);
    let lit_cost = |sh: &[Sh9Rgb], reference: &[Sh9Rgb], cost: &crate::eval::EpCost| {
        let reference = &reference[ep];
        let c = cost.cost(&interpolate(w, sh), reference);
        match hidden == 0.0 {
            true => c,
            false => c + weight * hidden * cost.cost(&Sh9Rgb::ZERO, reference),
        }
    };
    let first = lit_cost(input.sh, input.reference, &input.cost);
    if input.scenarios.is_empty() {
        return first;
    }
    let rest = input
        .scenarios
        .iter()
        .map(|l| lit_cost(l.sh, l.reference, &l.cost));
    let weights = input.scenario_weights;
    if weights.is_empty() {
        return match input.scenario_cost {
            ScenarioCost::Mean | ScenarioCost::Balanced => {
                (first + rest.sum::<f64>()) / (1 + input.scenarios.len()) as f64
            }
            ScenarioCost::Worst => rest.fold(first, f64::max),
        };
    }
    let weighted = std::iter::once(first)
        .chain(rest)
        .zip(weights)
        .map(|(c, w)| c * w);
    match input.scenario_cost {
        ScenarioCost::Mean | ScenarioCost::Balanced => {
            weighted.sum::<f64>() / weights.iter().sum::<f64>()
        }
        ScenarioCost::Worst => weighted.fold(0.0, f64::max),
    }
}

/// [`ScenarioCost::Balanced`]'s rounds: the first folds by the plain mean, each next one
/// reweighs the lightings by their ratios to their own layouts in the round before (and none
/// follows a weighted round that leaves the weights as they were).
pub const BALANCE_ROUNDS: usize = 4;

/// [`ScenarioCost::Balanced`]: decimates for each lighting alone at `target`, then for all of
/// them in [`BALANCE_ROUNDS`] rounds of weighted means, and keeps the round whose worst ratio
/// of a lighting's mean cost at the driving points to its own layout's is lowest (the first
/// of equals; so never worse there than the plain mean, the first round).
fn balanced(
    input: &PlacementInput,
    target: Target,
    updates: Updates,
) -> Result<Placement, PlacementError> {
    let t0 = Instant::now();
    let alone: Vec<PlacementInput> = input
        .lightings()
        .map(|l| PlacementInput {
            sh: l.sh,
            features: l.features,
            reference: l.reference,
            cost: l.cost,
            scenarios: &[],
            scenario_weights: &[],
            ranked: 0,
            ..*input
        })
        .collect();
    let cost_of = |k: usize, kept: &[u32]| -> Result<f64, PlacementError> {
        let mut active = vec![false; input.positions.len()];
        kept.iter().for_each(|i| active[*i as usize] = true);
        Ok(State::build(&alone[k], &active)?.total())
    };
    let own = (0..alone.len())
        .map(|k| cost_of(k, &decimate(&alone[k], target, updates)?.kept))
        .collect::<Result<Vec<f64>, PlacementError>>()?;
    let mut weights = vec![1.0; alone.len()];
    let mut best: Option<(f64, Placement, Vec<f64>, Vec<f64>)> = None;
    for round in 0..BALANCE_ROUNDS {
        let out = match round {
            // The plain mean, bit for bit.
            0 => decimate(
                &PlacementInput {
                    scenario_cost: ScenarioCost::Mean,
                    scenario_weights: &[],
                    ..*input
                },
                target,
                updates,
            )?,
            _ => decimate(
                &PlacementInput {
                    scenario_weights: &weights,
                    ..*input
                },
                target,
                updates,
            )?,
        };
        // A lighting its own layout fits exactly still counts, at a large finite ratio.
        let ratios = (0..alone.len())
            .map(|k| Ok(cost_of(k, &out.kept)? / own[k].max(1e-12)))
            .collect::<Result<Vec<f64>, PlacementError>>()?;
        let worst = ratios.iter().copied().fold(0.0, f64::max);
        if best.as_ref().is_none_or(|b| worst < b.0) {
            best = Some((worst, out, weights.clone(), ratios.clone()));
        }
        let next: Vec<f64> = weights.iter().zip(&ratios).map(|(w, r)| w * r).collect();
        let mean = next.iter().sum::<f64>() / next.len() as f64;
        let next: Vec<f64> = next.iter().map(|x| x / mean).collect();
        // A weighted round whose ratios leave its weights as they were would be repeated bit
        // for bit (equal ratios: equal scenarios).
        if round > 0 && next == weights {
            break;
        }
        weights = next;
    }
    let (_, mut out, weights, ratios) = best.expect("at least one round");
    out.seconds = t0.elapsed().as_secs_f64();
    let details = out.details.get_or_insert_with(|| serde_json::json!({}));
    details["scenario_weights"] = serde_json::json!(weights);
    details["driving_ratio_to_own_layout"] = serde_json::json!(ratios);
    Ok(out)
}

/// The figure an error target bounds, at the EPs' current weights: the reported percentage of
/// the mean cost, and under several scenarios the worst scenario's.
fn driving_percent(input: &PlacementInput, state: &State) -> f64 {
    if input.scenarios.is_empty() {
        return input.cost.percent(state.total());
    }
    let n = state.ep_weights.len().max(1) as f64;
    input
        .lightings()
        .map(|l| {
            let mean = state
                .ep_weights
                .par_iter()
                .enumerate()
                .map(|(e, w)| l.cost.cost(&interpolate(w, l.sh), &l.reference[e]))
                .sum::<f64>()
                / n;
            l.cost.percent(mean)
        })
        .fold(0.0, f64::max)
}

/// A total order on f64 for the heap (NaN last).
#[derive(Clone, Copy, PartialEq)]
struct Key(f64);
impl Eq for Key {}
impl PartialOrd for Key {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Key {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        self.0.total_cmp(&o.0)
    }
}

impl PlacementMethod for Greedy {
    fn needs(&self) -> super::Needs {
        super::Needs {
            eval_points: true,
            ..Default::default()
        }
    }

    fn supports_max_error(&self) -> bool {
        true
    }

    /// Its local re-tetrahedralizations need a volume.
    fn min_probes(&self) -> usize {
        4
    }
    fn name(&self) -> &str {
        "greedy"
    }

    fn place(&self, input: &PlacementInput, target: Target) -> Result<Placement, PlacementError> {
        decimate(
            input,
            target,
            Updates::Eager {
                rebuild_every: REBUILD_EVERY,
            },
        )
    }
}

/// `v`'s twin ([`PlacementInput::twins`]) while it is active.
fn twin_of(twins: &[u32], active: &[bool], v: u32) -> Option<u32> {
    match twins.get(v as usize) {
        Some(&t) if t != NO_TWIN && active[t as usize] => Some(t),
        _ => None,
    }
}

/// `ids` and their active twins, ascending, once each.
fn with_twins_of(twins: &[u32], active: &[bool], mut ids: Vec<u32>) -> Vec<u32> {
    if !twins.is_empty() {
        let more: Vec<u32> = ids
            .iter()
            .filter_map(|u| twin_of(twins, active, *u))
            .collect();
        ids.extend(more);
    }
    ids.sort_unstable();
    ids.dedup();
    ids
}

/// Where `u` is queued: its estimate (under lazy updates less what its EPs' costs have risen
/// since, per EP of `eps`), plus its active twin's so reckoned.
fn queue_key(u: u32, estimate: &[f64], rise: &[f64], eps: f64, twin: Option<u32>) -> f64 {
    let own = |i: u32| estimate[i as usize] - rise.get(i as usize).map_or(0.0, |r| r / eps);
    match twin {
        Some(t) => own(u) + own(t),
        None => own(u),
    }
}

/// [`Greedy`]'s decimation, its estimates kept up to date as `updates` says: [`Greedy`]
/// eagerly, the polish of a scored pool ([`super::polish`]) lazily.
pub fn decimate(
    input: &PlacementInput,
    target: Target,
    updates: Updates,
) -> Result<Placement, PlacementError> {
    let t0 = Instant::now();
    let n = input.positions.len();
    if n == 0 {
        return Err(PlacementError::NoCandidates);
    }
    if input.eps.is_empty() {
        return Err(PlacementError::NoEvalPoints);
    }
    if input.scenario_cost == ScenarioCost::Balanced
        && !input.scenarios.is_empty()
        && input.scenario_weights.is_empty()
    {
        return balanced(input, target, updates);
    }
    let (target_keep, max_cost) = match target {
        Target::Count(k) => (k.clamp(1, n), None),
        Target::MaxError { percent, min } => (min.clamp(1, n), Some(percent)),
    };
    let target_keep = target_keep.max(4.min(n));
    // Under a count, ranked removals past it: the path to the count is the same, so is its set.
    let ranked = match max_cost {
        None => input.ranked,
        Some(_) => 0,
    };
    let min_keep = target_keep.saturating_sub(ranked).max(4.min(n));
    let (rebuild_every, lazy, exact_links) = match updates {
        Updates::Eager { rebuild_every } => (rebuild_every.max(1), false, false),
        Updates::EagerExact => (usize::MAX, false, true),
        Updates::Lazy => (usize::MAX, true, true),
    };
    let mut active = vec![true; n];
    let mut state = State::build(input, &active)?;
    let mut estimate: Vec<f64> = (0..n as u32)
        .into_par_iter()
        .map(|v| state.delta(input, v))
        .collect();
    let mut version = vec![0u32; n];
    // Lazy updates: estimates a removal has made out of date, refreshed when popped, and how
    // much their EPs' costs have risen since they were made (kept across rebuilds, which
    // refresh no estimate).
    let mut stale = vec![false; n];
    let mut rise = if lazy { vec![0.0; n] } else { Vec::new() };
    // Twins are queued under each member at the sum of both members' estimates (each made
    // with the other present), and whichever comes up first takes its twin with it.
    let twins = input.twins;
    let eps = input.eps.len() as f64;
    let mut heap: BinaryHeap<Reverse<(Key, u32, u32)>> = (0..n as u32)
        .map(|v| {
            let key = queue_key(v, &estimate, &rise, eps, twin_of(twins, &active, v));
            Reverse((Key(key), v, 0))
        })
        .collect();
    let mut count = n;
    let mut since_rebuild = 0usize;
    let mut removed: Vec<u32> = Vec::new();
    let stage = input
        .progress
        .start("decimation", Some((n - min_keep) as u64));
    'removals: while count > min_keep {
        let Some(Reverse((_, v, ver))) = heap.pop() else {
            break;
        };
        if !active[v as usize] || ver != version[v as usize] {
            continue;
        }
        let needs_refresh = |u: u32, active: &[bool], stale: &[bool]| {
            stale[u as usize] || twin_of(twins, active, u).is_some_and(|t| stale[t as usize])
        };
        if needs_refresh(v, &active, &stale) {
            // Refresh the stale estimates at the top of the queue (and their twins'), from up
            // to REFRESH_BATCH entries, in parallel. The batch is cut by the queue alone, never
            // by the threads, so the result does not depend on their number.
            let mut popped = vec![v];
            while popped.len() < REFRESH_BATCH {
                match heap.peek() {
                    Some(Reverse((_, u, uv)))
                        if !active[*u as usize] || *uv != version[*u as usize] =>
                    {
                        heap.pop();
                    }
                    Some(Reverse((_, u, _))) if needs_refresh(*u, &active, &stale) => {
                        popped.push(*u);
                        heap.pop();
                    }
                    _ => break,
                }
            }
            let mut todo: Vec<u32> = popped
                .iter()
                .flat_map(|u| std::iter::once(*u).chain(twin_of(twins, &active, *u)))
                .filter(|u| stale[*u as usize])
                .collect();
            todo.sort_unstable();
            todo.dedup();
            let fresh: Vec<f64> = todo.par_iter().map(|u| state.delta(input, *u)).collect();
            for (u, d) in todo.iter().zip(fresh) {
                stale[*u as usize] = false;
                rise[*u as usize] = 0.0;
                estimate[*u as usize] = d;
            }
            popped.extend_from_slice(&todo);
            let requeue = with_twins_of(twins, &active, popped);
            for u in requeue {
                version[u as usize] += 1;
                let key = queue_key(u, &estimate, &rise, eps, twin_of(twins, &active, u));
                heap.push(Reverse((Key(key), u, version[u as usize])));
            }
            continue;
        }
        // A twin goes too, unless the count would pass the target.
        let group: Vec<u32> = match twin_of(twins, &active, v) {
            Some(t) if count - 1 > min_keep => vec![v, t],
            _ => vec![v],
        };
        for u in &group {
            active[*u as usize] = false;
            removed.push(*u);
            count -= 1;
            stage.tick(1);
        }
        // An atomic load a removal, which costs far more: a cancelled run stops at once.
        input.progress.check()?;
        let mut dirty: Vec<u32> = Vec::new();
        for (k, u) in group.iter().enumerate() {
            since_rebuild += 1;
            if max_cost.is_none()
                && since_rebuild < rebuild_every
                && !state.link[*u as usize].is_empty()
            {
                dirty.extend(state.remove_local(
                    input,
                    *u,
                    exact_links,
                    lazy.then_some(&mut rise[..]),
                ));
                continue;
            }
            // A rebuild, without the members of the group not yet removed too.
            let left = &group[k..];
            let any_unlinked = left.iter().any(|w| state.link[*w as usize].is_empty());
            let links: Vec<u32> = left
                .iter()
                .flat_map(|w| state.link[*w as usize].iter().copied())
                .collect();
            let next = State::build(input, &active)?;
            if let Some(m) = max_cost
                && driving_percent(input, &next) > m
            {
                // Under an error target every removal rebuilds: the group is the first's.
                for w in &group {
                    active[*w as usize] = true;
                    removed.pop();
                }
                break 'removals;
            }
            state = next;
            since_rebuild = 0;
            match any_unlinked {
                true => dirty = (0..n as u32).filter(|i| active[*i as usize]).collect(),
                false => dirty.extend(links),
            }
            break;
        }
        let mut dirty: Vec<u32> = dirty.into_iter().filter(|i| active[*i as usize]).collect();
        dirty.sort_unstable();
        dirty.dedup();
        if lazy {
            // Requeued at the estimate less what its EPs' costs rose since it was made: an
            // estimate falls as its neighbourhood worsens, and one left high would come up too
            // late for its refresh.
            for u in &dirty {
                stale[*u as usize] = true;
            }
        } else {
            let fresh: Vec<f64> = dirty.par_iter().map(|u| state.delta(input, *u)).collect();
            for (u, d) in dirty.iter().zip(fresh) {
                estimate[*u as usize] = d;
            }
        }
        for u in with_twins_of(twins, &active, dirty) {
            version[u as usize] += 1;
            let key = queue_key(u, &estimate, &rise, eps, twin_of(twins, &active, u));
            heap.push(Reverse((Key(key), u, version[u as usize])));
        }
    }
    // A removed candidate's estimate is the one it was chosen by (fresh: a stale one is
    // refreshed first), and stays so: only active candidates are re-estimated. The removals
    // past the target count (ranked ones) are in its kept set, scored by that estimate too.
    let before_target = removed.len().min(n - target_keep);
    let mut kept: Vec<u32> = (0..n as u32).filter(|i| active[*i as usize]).collect();
    // The full order: removals first, then the survivors by what removing them would cost.
    let mut survivors = kept.clone();
    survivors.sort_by(|a, b| {
        Key(estimate[*a as usize])
            .cmp(&Key(estimate[*b as usize]))
            .then(a.cmp(b))
    });
    kept.extend_from_slice(&removed[before_target..]);
    let ranking = (ranked > 0).then(|| {
        let first = before_target.saturating_sub(ranked);
        Ranking {
            removals: removed[first..]
                .iter()
                .map(|v| Removal {
                    index: *v,
                    cost: estimate[*v as usize],
                    score: (100.0 * estimate[*v as usize]) as f32,
                })
                .collect(),
            before_target: before_target - first,
        }
    });
    removed.extend(survivors);
    // Score: the cost (percent) its removal would add now; the most important score highest.
    let mut out = finish(kept, |i| (100.0 * estimate[i as usize]) as f32, t0);
    out.order = removed;
    out.ranking = ranking;
    if let Some(target) = max_cost {
        // Exact: under an error target every removal rebuilt the state, and a refused one
        // left the state of the kept set.
        let driving = driving_percent(input, &state);
        out.details = Some(serde_json::json!({
            "max_error_percent": target,
            "driving_error_percent": driving,
            "met_at_driving_eps": driving <= target,
            "stopped_at_min_probes": count <= min_keep,
        }));
    }
    Ok(out)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::eval::{CostMode, EpCost};
    use crate::placement::Lighting;
    use crate::placement::fixture::Cube;

    /// A 7 x 7 x 7 lattice lit by waves with a step (no layout of a few probes is exact), as a
    /// decimation input whose EPs are its own candidates (what the polish gives greedy).
    fn lit_cube() -> Cube {
        Cube::new(7).lit(|p| {
            let mut s = Sh9Rgb::ZERO;
            let (x, y, z) = (p.x as f32, p.y as f32, p.z as f32);
            let v = 1.0 + (1.3 * x).sin() * (0.9 * z).cos() + if x >= 4.0 { 2.0 } else { 0.0 };
            s.coeffs[0] = [v, v * 0.5 + 0.2 * (y * 0.7).sin(), 0.6];
            s.coeffs[1] = [0.3 * (y * 1.1).cos(), 0.0, 0.05 * z];
            s
        })
    }

    fn with_eps<'a>(cube: &'a Cube, positions: &'a [DVec3]) -> PlacementInput<'a> {
        PlacementInput {
            positions,
            eps: positions,
            reference: &cube.sh,
            cost: EpCost::new(CostMode::Display, &cube.sh),
            ..cube.input(&[])
        }
    }

    /// Links after local removals, against a fresh build of what is left: exact with exact
    /// links, on a lattice (every point cospherical with others: the perturbation decides)
    /// and on the same points jittered.
    #[test]
    fn exact_links_stay_the_true_links_through_local_removals() {
        let cube = lit_cube();
        let jittered: Vec<DVec3> = cube
            .positions
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let h = |k: u64| ((i as u64 * 2654435761 + k * 40503) % 1000) as f64 / 1000.0;
                *p + 0.3 * DVec3::new(h(1) - 0.5, h(2) - 0.5, h(3) - 0.5)
            })
            .collect();
        for positions in [&cube.positions, &jittered] {
            let input = with_eps(&cube, positions);
            let n = positions.len();
            let mut active = vec![true; n];
            let mut state = State::build(&input, &active).unwrap();
            let mut removed = 0;
            // Interior and hull vertices alike, in a scattered order.
            for v in (0..n as u32).map(|i| (i * 97) % n as u32) {
                if removed == n / 2 || state.link[v as usize].is_empty() {
                    continue;
                }
                state.remove_local(&input, v, true, None);
                active[v as usize] = false;
                removed += 1;
            }
            assert!(removed > n / 3, "{removed} of {n} removed locally");
            let fresh = State::build(&input, &active).unwrap();
            for v in (0..n).filter(|v| active[*v]) {
                assert_eq!(state.link[v], fresh.link[v], "link of {v}");
            }
            // Without exact links they grow past the true ones (why the flag exists).
            let mut loose = State::build(&input, &vec![true; n]).unwrap();
            let mut grew = false;
            for v in (0..n as u32).map(|i| (i * 97) % n as u32).take(n / 3) {
                if !loose.link[v as usize].is_empty() {
                    loose.remove_local(&input, v, false, None);
                }
            }
            let mut act = vec![true; n];
            (0..n as u32)
                .map(|i| (i * 97) % n as u32)
                .take(n / 3)
                .for_each(|v| act[v as usize] = false);
            let truth = State::build(&input, &act).unwrap();
            for v in (0..n).filter(|v| act[*v]) {
                assert!(truth.link[v].iter().all(|u| loose.link[v].contains(u)));
                grew |= loose.link[v].len() > truth.link[v].len();
            }
            assert!(grew, "superset links grew");
        }
    }

    /// The polish's updates against the eager ones it had: exact links choose the same, lazy
    /// updates keep the budget at a cost not far off (this deep decimation, 343 to 40, is
    /// their worst case: 1.14x; the polish removes at most two thirds), and both give the same
    /// bits on 1, 2 and 3 threads.
    #[test]
    fn the_polish_updates_decimate_about_as_well_as_eager_ones_on_any_thread_count() {
        let cube = lit_cube();
        let input = with_eps(&cube, &cube.positions);
        let keep = 40;
        let run = |updates: Updates| decimate(&input, Target::Count(keep), updates).unwrap();
        let cost = |kept: &[u32]| {
            let p: Vec<DVec3> = kept.iter().map(|i| cube.positions[*i as usize]).collect();
            let s: Vec<Sh9Rgb> = kept.iter().map(|i| cube.sh[*i as usize]).collect();
            crate::tetra::cost_at(&p, &s, &cube.positions, &cube.sh, &input.cost, 0).unwrap()
        };
        let lazy = run(Updates::Lazy);
        let eager = run(Updates::Eager {
            rebuild_every: usize::MAX,
        });
        let exact = run(Updates::EagerExact);
        assert_eq!(exact.kept, eager.kept);
        assert_eq!(lazy.kept.len(), keep);
        let (l, e) = (cost(&lazy.kept), cost(&eager.kept));
        assert!(l <= 1.2 * e, "lazy {l} vs eager {e}");
        assert!(
            lazy.kept != eager.kept,
            "lazy updates choose for themselves"
        );
        for threads in [1, 2, 3] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            for (updates, first) in [(Updates::Lazy, &lazy), (Updates::EagerExact, &exact)] {
                let again = pool.install(|| run(updates));
                assert_eq!(again.kept, first.kept, "{updates:?}, {threads} threads");
                assert_eq!(again.order, first.order, "{updates:?}, {threads} threads");
            }
        }
    }
    /// A ranking is the decimation's own path: the target's set is the unranked one's, and
    /// the sets it gives at nearby counts are those decimating to them keeps, for every kind
    /// of update; each removal's cost is the estimate it was chosen by.
    #[test]
    fn a_ranking_gives_the_sets_of_nearby_counts() {
        let cube = lit_cube();
        let plain = with_eps(&cube, &cube.positions);
        let ranked = PlacementInput {
            ranked: 12,
            ..with_eps(&cube, &cube.positions)
        };
        let keep = 60;
        for updates in [
            Updates::Eager {
                rebuild_every: REBUILD_EVERY,
            },
            Updates::EagerExact,
            Updates::Lazy,
        ] {
            let at = |input: &PlacementInput, k: usize| {
                decimate(input, Target::Count(k), updates).unwrap()
            };
            let (one, r) = (at(&plain, keep), at(&ranked, keep));
            assert_eq!(r.kept, one.kept, "{updates:?}");
            assert!(one.ranking.is_none());
            let rk = r.ranking.expect("ranked");
            assert_eq!((rk.removals.len(), rk.before_target), (24, 12));
            for j in [0, 5, 12, 13, 24usize] {
                let mut set: Vec<u32> = r
                    .kept
                    .iter()
                    .copied()
                    .chain(rk.removals[..12].iter().map(|m| m.index))
                    .filter(|i| !rk.removals[..j].iter().any(|m| m.index == *i))
                    .collect();
                set.sort_unstable();
                assert_eq!(set, at(&plain, keep + 12 - j).kept, "{updates:?}, {j}");
            }
            assert!(rk.removals.iter().all(|m| m.cost.is_finite()));
            // Past the target, a removal's score is its cost, as a kept probe's is.
            let m = rk.removals[12];
            let k = r.kept.iter().position(|i| *i == m.index).unwrap();
            assert_eq!(r.scores[k], m.score);
            assert_eq!(m.score, (100.0 * m.cost) as f32);
            // No ranking under an error target.
            let e = decimate(
                &ranked,
                Target::MaxError {
                    percent: 0.0,
                    min: 4,
                },
                updates,
            )
            .unwrap();
            assert!(e.ranking.is_none());
        }
    }

    /// A second lighting of the cube: waves across z with no step, so that each lighting's
    /// own layout differs from the other's.
    fn second_light(cube: &Cube) -> Vec<Sh9Rgb> {
        cube.positions
            .iter()
            .map(|p| {
                let mut s = Sh9Rgb::ZERO;
                let v = 1.0 + 0.8 * (2.1 * p.z as f32).sin() * (0.7 * p.y as f32).cos();
                s.coeffs[0] = [0.4, v, 0.3 * v];
                s.coeffs[2] = [0.0, 0.2 * (p.x as f32 * 0.9).sin(), 0.0];
                s
            })
            .collect()
    }

    /// The mean cost at the driving EPs of `kept` as probes, under `light` (SH and reference).
    fn cost_of(cube: &Cube, light: &[Sh9Rgb], kept: &[u32]) -> f64 {
        let kp: Vec<DVec3> = kept.iter().map(|i| cube.positions[*i as usize]).collect();
        let ks: Vec<Sh9Rgb> = kept.iter().map(|i| light[*i as usize]).collect();
        let cost = EpCost::new(CostMode::Display, light);
        let at = crate::tetra::interpolate_at(&kp, &ks, &cube.positions, 0).unwrap();
        at.iter()
            .zip(light)
            .map(|(a, r)| cost.cost(a, r))
            .sum::<f64>()
            / at.len() as f64
    }

    /// Balanced folding: equal lightings place exactly as one; different ones end with a
    /// worst ratio to their own layouts (at the driving points) no higher than the plain
    /// mean's, and here lower; the details say the weights and ratios of the round kept.
    #[test]
    fn balanced_scenarios_are_weighed_by_their_own_layouts() {
        let cube = lit_cube();
        let keep = 50;
        let one = with_eps(&cube, &cube.positions);
        let twin = [Lighting {
            sh: &cube.sh,
            features: &[],
            reference: &cube.sh,
            cost: one.cost,
        }];
        let fold = |scenarios, fold| PlacementInput {
            scenarios,
            scenario_cost: fold,
            ..with_eps(&cube, &cube.positions)
        };
        for updates in [
            Updates::Eager {
                rebuild_every: REBUILD_EVERY,
            },
            Updates::Lazy,
        ] {
            let alone = decimate(&one, Target::Count(keep), updates).unwrap();
            let both = decimate(
                &fold(&twin, ScenarioCost::Balanced),
                Target::Count(keep),
                updates,
            )
            .unwrap();
            assert_eq!(both.kept, alone.kept, "{updates:?}");
            assert_eq!(both.scores, alone.scores, "{updates:?}");
            let d = both.details.unwrap();
            assert_eq!(d["scenario_weights"], serde_json::json!([1.0, 1.0]));
            assert_eq!(
                d["driving_ratio_to_own_layout"],
                serde_json::json!([1.0, 1.0])
            );
        }

        let night = second_light(&cube);
        let other = [Lighting {
            sh: &night,
            features: &[],
            reference: &night,
            cost: EpCost::new(CostMode::Display, &night),
        }];
        let updates = Updates::Eager {
            rebuild_every: REBUILD_EVERY,
        };
        let own = |light: &[Sh9Rgb]| {
            let input = PlacementInput {
                sh: light,
                reference: light,
                cost: EpCost::new(CostMode::Display, light),
                ..with_eps(&cube, &cube.positions)
            };
            let kept = decimate(&input, Target::Count(keep), updates).unwrap().kept;
            cost_of(&cube, light, &kept)
        };
        let (own_a, own_b) = (own(&cube.sh), own(&night));
        let ratios = |kept: &[u32]| {
            [
                cost_of(&cube, &cube.sh, kept) / own_a,
                cost_of(&cube, &night, kept) / own_b,
            ]
        };
        let mean = decimate(
            &fold(&other, ScenarioCost::Mean),
            Target::Count(keep),
            updates,
        )
        .unwrap();
        let balanced = decimate(
            &fold(&other, ScenarioCost::Balanced),
            Target::Count(keep),
            updates,
        )
        .unwrap();
        let (rm, rb) = (ratios(&mean.kept), ratios(&balanced.kept));
        let d = balanced.details.unwrap();
        for (k, r) in rb.iter().enumerate() {
            let said = d["driving_ratio_to_own_layout"][k].as_f64().unwrap();
            assert!((said - r).abs() <= 1e-9 * r, "{said} against {r}");
        }
        let worst = |r: [f64; 2]| r[0].max(r[1]);
        assert!(
            worst(rb) < worst(rm),
            "balanced {rb:?} against the mean's {rm:?}"
        );
        assert!(rb.iter().all(|r| *r >= 1.0), "{rb:?}");
        assert_ne!(d["scenario_weights"], serde_json::json!([1.0, 1.0]));
    }

    /// Pairs of neighbours along x on an `n`-wide lattice (x = 0 with 1, 2 with 3, ...) as
    /// twins.
    pub(crate) fn x_pairs(positions: &[DVec3], n: usize) -> Vec<u32> {
        let mut twins = vec![NO_TWIN; positions.len()];
        for i in 0..positions.len() {
            let x = i % n;
            if x.is_multiple_of(2) && x + 1 < n {
                twins[i] = (i + 1) as u32;
                twins[i + 1] = i as u32;
            }
        }
        twins
    }

    /// How many pairs of `twins` have one member in `kept` and the other not.
    pub(crate) fn split_pairs(twins: &[u32], kept: &[u32]) -> usize {
        let mut on = vec![false; twins.len()];
        kept.iter().for_each(|i| on[*i as usize] = true);
        crate::placement::twin_pairs(twins)
            .filter(|(a, b)| on[*a] != on[*b])
            .count()
    }

    /// Twins are removed together under every kind of update and under an error target (a
    /// pair may split only at the count's last removal); without them the same decimations
    /// split many pairs, and twins that are all `NO_TWIN` decimate as no twins do.
    #[test]
    fn twins_are_kept_or_dropped_together() {
        let cube = lit_cube();
        let plain = with_eps(&cube, &cube.positions);
        let twins = x_pairs(&cube.positions, 7);
        let paired = PlacementInput {
            twins: &twins,
            ..plain
        };
        let none = vec![NO_TWIN; twins.len()];
        let unpaired = PlacementInput {
            twins: &none,
            ..plain
        };
        let targets = [
            Target::Count(100),
            Target::Count(51),
            Target::MaxError {
                percent: 6.0,
                min: 4,
            },
        ];
        for updates in [
            Updates::Eager {
                rebuild_every: REBUILD_EVERY,
            },
            Updates::EagerExact,
            Updates::Lazy,
        ] {
            for target in targets {
                let out = decimate(&paired, target, updates).unwrap();
                if let Target::Count(k) = target {
                    assert_eq!(out.kept.len(), k);
                }
                assert!(
                    split_pairs(&twins, &out.kept) <= 1,
                    "{updates:?} {target:?}: {} split",
                    split_pairs(&twins, &out.kept)
                );
                let alone = decimate(&plain, target, updates).unwrap();
                assert!(
                    split_pairs(&twins, &alone.kept) > 5,
                    "{updates:?} {target:?}"
                );
                let same = decimate(&unpaired, target, updates).unwrap();
                assert_eq!((&same.kept, &same.order), (&alone.kept, &alone.order));
            }
        }
    }
}

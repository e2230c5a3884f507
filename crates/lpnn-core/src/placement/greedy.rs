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
//! - Estimates sit in a priority queue with lazy updates: after a removal only the link of
//!   the removed probe is re-estimated, since nothing else changed.
//! - Removals are committed locally the same way (the link vertices gain the edges of the
//!   link's tetrahedralization), with an exact rebuild every 16 removals and
//!   after every removal under an error target (whose stopping rule needs the exact cost).
//!   The layout's reported error is always measured afresh on the final tetrahedralization.

use super::{Placement, PlacementError, PlacementInput, PlacementMethod, Target, finish};
use crate::sh::Sh9Rgb;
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
    total: f64,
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
            .zip(input.reference.par_iter())
            .map(|(w, r)| input.cost.cost(&interpolate(w, input.sh), r))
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
        let total = ep_cost.iter().sum::<f64>() / ep_cost.len().max(1) as f64;
        Ok(State {
            ids,
            ep_weights,
            ep_cost,
            users,
            link,
            total,
        })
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
            .map(|(e, w)| {
                input
                    .cost
                    .cost(&interpolate(w, input.sh), &input.reference[*e as usize])
                    - self.ep_cost[*e as usize]
            })
            .sum();
        change / self.ep_cost.len() as f64
    }

    /// Removes `v` locally: its EPs take their weights from the Delaunay tetrahedralization of
    /// its link, and the link vertices gain that tetrahedralization's edges as neighbours (a
    /// superset of their true links, which gives the same cells inside each hole). Returns the
    /// candidates whose estimates changed.
    fn remove_local(&mut self, input: &PlacementInput, v: u32) -> Vec<u32> {
        let link: Vec<u32> = std::mem::take(&mut self.link[v as usize])
            .into_iter()
            .filter(|u| *u != v)
            .collect();
        let users = std::mem::take(&mut self.users[v as usize]);
        self.ids.retain(|i| *i != v);
        let mut dirty: Vec<u32> = link.clone();
        for u in &link {
            self.link[*u as usize].retain(|x| *x != v);
        }
        let pts: Vec<DVec3> = link.iter().map(|i| input.positions[*i as usize]).collect();
        let Ok(t) = Tetrahedralization::new(&pts, input.seed) else {
            return dirty;
        };
        if let Kind::Volume(d) = &t.kind {
            for (_, c) in d.finite_cells() {
                for a in c.vertices {
                    for b in c.vertices {
                        if a != b {
                            let (ca, cb) = (
                                link[t.unique_to_input[a as usize] as usize],
                                link[t.unique_to_input[b as usize] as usize],
                            );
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
            self.ep_cost[e as usize] = input
                .cost
                .cost(&interpolate(&w, input.sh), &input.reference[e as usize]);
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
        self.total = self.ep_cost.iter().sum::<f64>() / self.ep_cost.len().max(1) as f64;
        dirty.sort_unstable();
        dirty.dedup();
        dirty
    }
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
        decimate(input, target, REBUILD_EVERY)
    }
}

/// [`Greedy`]'s decimation with an exact rebuild every `rebuild_every` local removals (at
/// least 1; `usize::MAX`: only where a removal's link is degenerate): [`Greedy`] rebuilds every
/// [`REBUILD_EVERY`], the polish of a scored pool ([`super::polish`]) only where it must.
pub fn decimate(
    input: &PlacementInput,
    target: Target,
    rebuild_every: usize,
) -> Result<Placement, PlacementError> {
    let t0 = Instant::now();
    let n = input.positions.len();
    if n == 0 {
        return Err(PlacementError::NoCandidates);
    }
    if input.eps.is_empty() {
        return Err(PlacementError::NoEvalPoints);
    }
    let (min_keep, max_cost) = match target {
        Target::Count(k) => (k.clamp(1, n), None),
        Target::MaxError { percent, min } => (min.clamp(1, n), Some(percent)),
    };
    let min_keep = min_keep.max(4.min(n));
    let mut active = vec![true; n];
    let mut state = State::build(input, &active)?;
    let mut estimate: Vec<f64> = (0..n as u32)
        .into_par_iter()
        .map(|v| state.delta(input, v))
        .collect();
    let mut version = vec![0u32; n];
    let mut heap: BinaryHeap<Reverse<(Key, u32, u32)>> = (0..n as u32)
        .map(|v| Reverse((Key(estimate[v as usize]), v, 0)))
        .collect();
    let mut count = n;
    let mut since_rebuild = 0usize;
    let mut removed: Vec<u32> = Vec::new();
    let stage = input
        .progress
        .start("decimation", Some((n - min_keep) as u64));
    while count > min_keep {
        let Some(Reverse((_, v, ver))) = heap.pop() else {
            break;
        };
        if !active[v as usize] || ver != version[v as usize] {
            continue;
        }
        active[v as usize] = false;
        removed.push(v);
        count -= 1;
        stage.tick(1);
        // An atomic load a removal, which costs far more: a cancelled run stops at once.
        input.progress.check()?;
        since_rebuild += 1;
        let dirty: Vec<u32> = if max_cost.is_none()
            && since_rebuild < rebuild_every.max(1)
            && !state.link[v as usize].is_empty()
        {
            state.remove_local(input, v)
        } else {
            let link = state.link[v as usize].clone();
            let next = State::build(input, &active)?;
            if let Some(m) = max_cost
                && input.cost.percent(next.total) > m
            {
                active[v as usize] = true;
                removed.pop();
                break;
            }
            state = next;
            since_rebuild = 0;
            if link.is_empty() {
                (0..n as u32).filter(|i| active[*i as usize]).collect()
            } else {
                link
            }
        };
        let dirty: Vec<u32> = dirty.into_iter().filter(|i| active[*i as usize]).collect();
        let fresh: Vec<f64> = dirty.par_iter().map(|u| state.delta(input, *u)).collect();
        for (u, d) in dirty.into_iter().zip(fresh) {
            estimate[u as usize] = d;
            version[u as usize] += 1;
            heap.push(Reverse((Key(d), u, version[u as usize])));
        }
    }
    let kept: Vec<u32> = (0..n as u32).filter(|i| active[*i as usize]).collect();
    // The full order: removals first, then the survivors by what removing them would cost.
    let mut survivors = kept.clone();
    survivors.sort_by(|a, b| {
        Key(estimate[*a as usize])
            .cmp(&Key(estimate[*b as usize]))
            .then(a.cmp(b))
    });
    removed.extend(survivors);
    // Score: the cost (percent) its removal would add now; the most important score highest.
    let mut out = finish(kept, |i| (100.0 * estimate[i as usize]) as f32, t0);
    out.order = removed;
    if let Some(target) = max_cost {
        // Exact: under an error target every removal rebuilt the state, and a refused one
        // left the state of the kept set.
        let driving = input.cost.percent(state.total);
        out.details = Some(serde_json::json!({
            "max_error_percent": target,
            "driving_error_percent": driving,
            "met_at_driving_eps": driving <= target,
            "stopped_at_min_probes": count <= min_keep,
        }));
    }
    Ok(out)
}

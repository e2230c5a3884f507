//! Polishing a scored selection: keep a larger pool than the budget by the scores, then let
//! greedy decimation ([`super::greedy::decimate`]) remove the pool's least useful probes down to
//! the budget, with every free candidate as an evaluation point (its own baked SH the
//! reference), so no reference bake is needed. Where leaks are priced, the points beside the
//! walls the candidates face are EPs too ([`wall_points`]).
//!
//! Why: a score per candidate cannot say that a probe matters once its neighbours are gone,
//! and the spread selection that keeps coverage also overrides the scores where they cluster.
//! Measured on the training data's validation levels (models/README.md), the teacher's own
//! ranks behind the spread selection came to 1.10x and 1.14x of greedy's display error at R_t
//! 0.75 and 0.9, about where the model already was: the selection, not the scores, was the
//! limit. Decimating the pool puts the set-dependent choice back, at a fraction of greedy's
//! cost (the pool is at most three times the budget, and no evaluation points are baked).
//!
//! The pool is the budget plus 30% of the candidates the budget leaves out, at most three times
//! the budget ([`pool_size`]): 1.3 times at R_t 0.5, 1.9 times at 0.75, 3 times at 0.9. Measured
//! on the validation levels (models/README.md): larger pools help where few are kept, and at R_t
//! 0.5 a pool of 1.6 times did worse than 1.3 times, the candidates-as-EPs objective choosing
//! worse than the scores there. With candidates before every wall the scored pool is the limit
//! instead: there every candidate as the pool (lpnn's `--polish-pool all`) kept the pairs
//! before thin walls that keep the rooms' light apart (`docs/reach.md`).

use super::greedy::{Updates, decimate};
use super::{Leak, Lighting, NO_TWIN, PlacementError, PlacementInput, Ranking, Target};
use crate::eval::EpCost;
use crate::sh::Sh9Rgb;
use crate::tetra::{Kind, Tetrahedralization};
use glam::DVec3;
use std::borrow::Cow;

/// Pools larger than this are polished with lazy updates ([`Updates::Lazy`]), smaller ones
/// eagerly with exact links ([`Updates::EagerExact`]), which there costs little (a pool of
/// 4,096 is about 13.6k candidates at R_t 0.9) and chooses as the eager polish always did.
pub const LAZY_FROM: usize = 4096;

/// How many candidates the scores keep before decimation to `keep` of `n`: `keep + min(2 keep,
/// 0.3 (n - keep))`, at least `keep`, at most `n`.
pub fn pool_size(keep: usize, n: usize) -> usize {
    let left_out = n.saturating_sub(keep);
    let extra = ((0.3 * left_out as f64).round() as usize).min(2 * keep);
    (keep + extra).clamp(keep.min(n), n)
}

/// A polished selection: kept candidates (indices into the input), ascending, and the
/// decimation's [`Ranking`] where the input asked for one ([`PlacementInput::ranked`]; its
/// removals index the input too, and reach at most `pool.len() - keep` above the budget).
#[derive(Clone, Debug, PartialEq)]
pub struct Polished {
    pub kept: Vec<u32>,
    pub ranking: Option<Ranking>,
}

/// Decimates `pool` (candidate indices into `input`, any order) to `keep`, by the cost mode of
/// `input.cost` at every candidate of `input`; returns the kept set ([`Polished`]), or
/// `None` where it does not apply, and the caller keeps its unpolished selection: pools no
/// larger than `keep`, budgets under 4, and pools that span no volume (a lattice one layer
/// thick: greedy's local updates need cells, and without them every removal rebuilds, which
/// is quadratic). Deterministic: greedy's order is.
pub fn polish(
    input: &PlacementInput,
    pool: &[u32],
    keep: usize,
) -> Result<Option<Polished>, PlacementError> {
    let updates = match pool.len() <= LAZY_FROM {
        true => Updates::EagerExact,
        false => Updates::Lazy,
    };
    polish_with(input, pool, keep, updates)
}

/// [`polish`] with its decimation's estimates kept up to date as `updates` says
/// ([`Updates::Eager`] without rebuilds is the polish as it was before lazy updates and exact
/// links, kept for comparison).
pub fn polish_with<'a>(
    input: &PlacementInput<'a>,
    pool: &[u32],
    keep: usize,
    updates: Updates,
) -> Result<Option<Polished>, PlacementError> {
    if pool.len() <= keep || keep < 4 {
        return Ok(None);
    }
    // Twins enter the pool together (appended, so a pool without twins keeps its order), and
    // are the sub-problem's twins by their places in it.
    let (pool, twins) = with_twins(pool, input.twins);
    let pool = &pool[..];
    let positions: Vec<_> = pool.iter().map(|i| input.positions[*i as usize]).collect();
    if !matches!(
        Tetrahedralization::new(&positions, input.seed)?.kind,
        Kind::Volume(_)
    ) {
        return Ok(None);
    }
    let sh: Vec<_> = pool.iter().map(|i| input.sh[*i as usize]).collect();
    // The EPs: every candidate, and where leaks are priced the points beside its walls, each
    // with the SH of the candidate it stands beside as its reference.
    let beside = match &input.leak {
        Some(leak) => wall_points(input.positions, input.spacing, leak),
        None => Vec::new(),
    };
    // Borrowed where there are none: copying every candidate's position and SH (132 bytes a
    // candidate) raised a 130k-candidate tile task's peak memory by 16 MB (docs/tiles.md).
    let eps: Cow<[DVec3]> = match beside.is_empty() {
        true => Cow::Borrowed(input.positions),
        false => input
            .positions
            .iter()
            .copied()
            .chain(beside.iter().map(|(q, _)| *q))
            .collect(),
    };
    let with_beside = |sh: &'a [Sh9Rgb]| -> Cow<'a, [Sh9Rgb]> {
        match beside.is_empty() {
            true => Cow::Borrowed(sh),
            false => sh
                .iter()
                .copied()
                .chain(beside.iter().map(|(_, i)| sh[*i as usize]))
                .collect(),
        }
    };
    let reference = with_beside(input.sh);
    // Each further scenario: its SH on the pool, its own SH at every EP the reference.
    let pool_sh: Vec<Vec<_>> = input
        .scenarios
        .iter()
        .map(|l| pool.iter().map(|i| l.sh[*i as usize]).collect())
        .collect();
    let references: Vec<Cow<[Sh9Rgb]>> =
        input.scenarios.iter().map(|l| with_beside(l.sh)).collect();
    let scenarios: Vec<Lighting> = input
        .scenarios
        .iter()
        .zip(&pool_sh)
        .zip(&references)
        .map(|((l, sh), reference)| Lighting {
            sh,
            features: &[],
            reference,
            cost: EpCost::new(input.cost.mode, l.sh),
        })
        .collect();
    let sub = PlacementInput {
        positions: &positions,
        sh: &sh,
        coords: &[],
        dims: input.dims,
        spacing: input.spacing,
        origin: input.origin,
        triangles: &[],
        features: &[],
        eps: &eps,
        reference: &reference,
        cost: EpCost::new(input.cost.mode, input.sh),
        seed: input.seed,
        progress: input.progress,
        leak: input.leak,
        scenarios: &scenarios,
        scenario_cost: input.scenario_cost,
        scenario_weights: input.scenario_weights,
        ranked: input.ranked,
        twins: &twins,
    };
    // No periodic rebuilds (greedy's every REBUILD_EVERY removals): each costs a
    // tetrahedralization of the pool and the weights of every EP, two thirds of the polish's
    // time at 3,000 candidates, and on the 25 validation levels the errors came out the same
    // (to 0.02%) without them. A removal whose link is degenerate still rebuilds.
    let out = decimate(&sub, Target::Count(keep), updates)?;
    let mut kept: Vec<u32> = out.kept.iter().map(|k| pool[*k as usize]).collect();
    kept.sort_unstable();
    let ranking = out.ranking.map(|mut r| {
        for m in &mut r.removals {
            m.index = pool[m.index as usize];
        }
        r
    });
    Ok(Some(Polished { kept, ranking }))
}

/// `pool` with the twins of its members that it lacks appended, and the twins of the result
/// by their places in it (empty where `twins` is).
fn with_twins(pool: &[u32], twins: &[u32]) -> (Vec<u32>, Vec<u32>) {
    if twins.is_empty() {
        return (pool.to_vec(), Vec::new());
    }
    let mut place = vec![NO_TWIN; twins.len()];
    let mut out = pool.to_vec();
    for (k, i) in pool.iter().enumerate() {
        place[*i as usize] = k as u32;
    }
    for i in pool {
        let t = twins[*i as usize];
        if t != NO_TWIN && place[t as usize] == NO_TWIN {
            place[t as usize] = out.len() as u32;
            out.push(t);
        }
    }
    let local = out
        .iter()
        .map(|i| match twins[*i as usize] {
            NO_TWIN => NO_TWIN,
            t => place[t as usize],
        })
        .collect();
    (out, local)
}

/// Where a polish prices leaks, the points beside the walls its candidates face, as more EPs:
/// for each candidate `positions[i]` (world metres, on a lattice of `spacing`) and each of the
/// six lattice directions in which geometry lies within one spacing, the point a quarter of a
/// spacing that way, if it is on the candidate's side; `(point, i)`, by candidate then
/// direction.
///
/// Why: the candidates alone never sample the gap between the last row of candidates and a
/// wall, and that is where the leaks are: an EP there reads the probes on the wall's far side
/// however many are kept (in the thin-walled rooms of docs/reach.md, keeping every candidate
/// still left 1.7% of the weight hidden).
pub fn wall_points(positions: &[DVec3], spacing: f64, leak: &Leak) -> Vec<(DVec3, u32)> {
    use rayon::prelude::*;
    let directions = crate::candidates::AXIS_DIRECTIONS.map(|d| d.as_dvec3());
    positions
        .par_iter()
        .enumerate()
        .flat_map_iter(|(i, p)| {
            directions.iter().filter_map(move |d| {
                let q = *p + 0.25 * spacing * *d;
                ((leak.blocked)(*p, *p + spacing * *d) && !(leak.blocked)(*p, q))
                    .then_some((q, i as u32))
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points beside walls: a quarter spacing toward geometry within one spacing, on the
    /// candidate's own side only, none where no wall is near.
    #[test]
    fn wall_points_stand_in_the_gap_before_a_wall() {
        // A wall as a plane x = `at`: a segment that crosses it is blocked.
        let wall = |at: f64| move |a: DVec3, b: DVec3| (a.x - at) * (b.x - at) < 0.0;
        let candidates = [
            DVec3::ZERO,
            DVec3::new(0.5, 0.0, 0.0),
            DVec3::new(5.0, 0.0, 0.0),
        ];
        let blocked = wall(0.3);
        let leak = Leak {
            weight: 1.0,
            blocked: &blocked,
        };
        let points = wall_points(&candidates, 0.5, &leak);
        assert_eq!(
            points,
            vec![
                (DVec3::new(0.125, 0.0, 0.0), 0),
                (DVec3::new(0.375, 0.0, 0.0), 1)
            ]
        );
        // A wall closer than a quarter spacing to the first candidate: no point beside it
        // (it would lie behind the wall); the second candidate still has its own.
        let blocked = wall(0.1);
        let leak = Leak {
            weight: 1.0,
            blocked: &blocked,
        };
        let points = wall_points(&candidates, 0.5, &leak);
        assert_eq!(points, vec![(DVec3::new(0.375, 0.0, 0.0), 1)]);
    }
    use crate::eval::CostMode;
    use crate::placement::fixture::Cube;
    use crate::sh::Sh9Rgb;
    use glam::DVec3;

    #[test]
    fn pool_is_three_times_the_budget_when_few_are_kept_and_never_past_n() {
        assert_eq!(pool_size(10, 100), 30);
        assert_eq!(pool_size(50, 100), 65);
        assert_eq!(pool_size(25, 100), 48);
        assert_eq!(pool_size(5, 100), 15);
        assert_eq!(pool_size(100, 100), 100);
        assert_eq!(pool_size(0, 100), 0);
        assert_eq!(pool_size(3, 3), 3);
        assert_eq!(pool_size(7, 3), 3);
    }

    /// A 6 x 6 x 6 lattice lit by a ramp along x with a sharp step at x = 3.5.
    fn lattice() -> Cube {
        Cube::new(6).lit(|p| {
            let mut s = Sh9Rgb::ZERO;
            let v = 0.1 * p.x as f32 + if p.x >= 4.0 { 2.0 } else { 0.0 };
            s.coeffs[0] = [v, v * 0.5, 0.2];
            s
        })
    }

    fn error_at_candidates(pos: &[DVec3], sh: &[Sh9Rgb], kept: &[u32], cost: &EpCost) -> f64 {
        let kp: Vec<DVec3> = kept.iter().map(|i| pos[*i as usize]).collect();
        let ks: Vec<Sh9Rgb> = kept.iter().map(|i| sh[*i as usize]).collect();
        crate::tetra::interpolate_at(&kp, &ks, pos, 0)
            .unwrap()
            .iter()
            .zip(sh)
            .map(|(a, r)| cost.cost(a, r))
            .sum()
    }

    #[test]
    fn polish_keeps_the_budget_from_the_pool_and_lowers_the_error_of_the_pool_prefix() {
        let cube = lattice();
        let (pos, sh) = (&cube.positions, &cube.sh);
        let n = pos.len() as u32;
        let cost = EpCost::new(CostMode::Display, sh);
        let input = cube.input(&[]);
        // A pool in a scrambled order, its first 30 a poor set (all from the low side).
        let pool: Vec<u32> = (0..n).rev().filter(|i| i % 3 != 1).collect();
        let kept = polish(&input, &pool, 30)
            .unwrap()
            .expect("a volume: polished")
            .kept;
        assert_eq!(kept.len(), 30);
        assert!(kept.windows(2).all(|w| w[0] < w[1]));
        assert!(kept.iter().all(|k| pool.contains(k)));
        let prefix: Vec<u32> = pool[..30].to_vec();
        let (e_kept, e_prefix) = (
            error_at_candidates(pos, sh, &kept, &cost),
            error_at_candidates(pos, sh, &prefix, &cost),
        );
        assert!(e_kept < e_prefix, "{e_kept} vs {e_prefix}");
        // The same bits again (greedy is deterministic); small budgets and pools no larger
        // than the budget are left to the caller.
        assert_eq!(
            polish(&input, &pool, 30).unwrap().map(|p| p.kept),
            Some(kept)
        );
        assert_eq!(polish(&input, &pool, 3).unwrap(), None);
        assert_eq!(polish(&input, &pool[..20], 20).unwrap(), None);
    }

    #[test]
    fn a_ranked_polish_keeps_the_same_set_and_ranks_within_the_pool() {
        let cube = lattice();
        let n = cube.positions.len() as u32;
        let pool: Vec<u32> = (0..n).rev().filter(|i| i % 3 != 1).collect();
        let plain = polish(&cube.input(&[]), &pool, 30).unwrap().unwrap();
        assert!(plain.ranking.is_none());
        let input = PlacementInput {
            ranked: 200,
            ..cube.input(&[])
        };
        let ranked = polish(&input, &pool, 30).unwrap().unwrap();
        assert_eq!(ranked.kept, plain.kept);
        let r = ranked.ranking.unwrap();
        // Above the budget, the pool is all there is; below it, down to four probes.
        assert_eq!(r.before_target, pool.len() - 30);
        assert_eq!(r.removals.len() - r.before_target, 30 - 4);
        assert!(r.removals.iter().all(|m| pool.contains(&m.index)));
        assert!(
            r.removals[r.before_target..]
                .iter()
                .all(|m| ranked.kept.contains(&m.index))
        );
    }

    #[test]
    fn a_pool_past_lazy_from_is_polished_lazily_and_still_beats_its_prefix() {
        let cube = Cube::new(17).lit(|p| {
            let mut s = Sh9Rgb::ZERO;
            let v = 1.0 + (0.7 * p.x as f32).sin() * (0.4 * p.z as f32).cos();
            s.coeffs[0] = [v, 0.5 * v, 0.3 + 0.02 * p.y as f32];
            s
        });
        let (pos, sh) = (&cube.positions, &cube.sh);
        let n = pos.len() as u32;
        assert!(n as usize > LAZY_FROM);
        let cost = EpCost::new(CostMode::Display, sh);
        let input = cube.input(&[]);
        let pool: Vec<u32> = (0..n).rev().collect();
        let kept = polish(&input, &pool, 400).unwrap().expect("polished").kept;
        assert_eq!(kept.len(), 400);
        let prefix: Vec<u32> = pool[..400].to_vec();
        let (e_kept, e_prefix) = (
            error_at_candidates(pos, sh, &kept, &cost),
            error_at_candidates(pos, sh, &prefix, &cost),
        );
        assert!(e_kept < 0.5 * e_prefix, "{e_kept} vs {e_prefix}");
        // Lazy refreshes come in batches cut by the queue, never by the threads.
        for threads in [1, 3] {
            let pool_of = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let again = pool_of.install(|| polish(&input, &pool, 400).unwrap().map(|p| p.kept));
            assert_eq!(again.as_ref(), Some(&kept), "{threads} threads");
        }
    }

    #[test]
    fn a_pool_that_spans_no_volume_is_left_to_the_caller() {
        // One layer of the lattice (z = 0): coplanar.
        let cube = lattice();
        let input = cube.input(&[]);
        let layer: Vec<u32> = (0..36).collect();
        assert_eq!(polish(&input, &layer, 10).unwrap(), None);
        // Two layers span a volume.
        let two: Vec<u32> = (0..72).collect();
        assert_eq!(
            polish(&input, &two, 10).unwrap().map(|p| p.kept.len()),
            Some(10)
        );
    }

    /// The polish takes a pool member's twin into the pool and keeps or drops twins together.
    #[test]
    fn the_polish_keeps_twins_together_and_pools_them() {
        use crate::placement::greedy::tests::{split_pairs, x_pairs};
        let cube = lattice();
        let twins = x_pairs(&cube.positions, 6);
        let input = PlacementInput {
            twins: &twins,
            ..cube.input(&[])
        };
        // Every third candidate: most pool members' twins are not in it.
        let pool: Vec<u32> = (0..cube.positions.len() as u32).step_by(3).collect();
        let (grown, local) = with_twins(&pool, &twins);
        assert_eq!(&grown[..pool.len()], &pool[..]);
        assert!(grown.len() > pool.len());
        assert_eq!(
            split_pairs(&local, &(0..grown.len() as u32).collect::<Vec<_>>()),
            0
        );
        let kept = polish(&input, &pool, 30).unwrap().expect("polished").kept;
        assert_eq!(kept.len(), 30);
        assert!(split_pairs(&twins, &kept) <= 1, "{kept:?}");
        let alone = polish(&cube.input(&[]), &pool, 30).unwrap().unwrap().kept;
        assert!(split_pairs(&twins, &alone) > 1);
    }
}

//! The paper's selection rule: scores min-max remapped to [0, 1], the top
//! `round((1 − R_t) · N)` kept ([`select_top`]), and the rule lpnn uses by default,
//! [`select_spread`]: the same count, in score order, but no kept probe within a radius of
//! another, the radius the largest that still yields the count. Plain top-k clusters probes
//! where the lighting changes and leaves smooth regions empty, so that hull weights and long
//! tetrahedra fill them in; the suppression keeps coverage and lets the score choose within it.
//!
//! Unlike the published prototype (which looks positions up by score value and so duplicates
//! probes with tied scores), ties are broken by candidate index, lowest first, so every kept
//! index is distinct. Non-finite scores rank below every finite one and are counted; constant
//! scores are reported and keep the lowest indices, never divide by zero.

use serde::Serialize;

/// A selection that cannot be made.
#[derive(Debug, thiserror::Error, PartialEq)]
#[non_exhaustive]
pub enum SelectError {
    #[error("R_t must be in [0, 1), got {0}")]
    Rt(f64),
    #[error("budget {budget} is more than the {candidates} candidates")]
    BudgetTooLarge { budget: usize, candidates: usize },
    #[error("budget must be at least 1")]
    BudgetZero,
    #[error("there are no candidates")]
    NoCandidates,
}

/// `rt` if it is a removal rate, in [0, 1): the one check of R_t, which the job and the CLI
/// call before baking.
pub fn check_rt(rt: f64) -> Result<f64, SelectError> {
    if (0.0..1.0).contains(&rt) {
        Ok(rt)
    } else {
        Err(SelectError::Rt(rt))
    }
}

/// How many of `n` candidates R_t keeps: `round((1 − R_t) · n)`, at least 1.
pub fn keep_count(rt: f64, n: usize) -> Result<usize, SelectError> {
    check_rt(rt)?;
    if n == 0 {
        return Err(SelectError::NoCandidates);
    }
    Ok((((1.0 - rt) * n as f64).round() as usize).clamp(1, n))
}

/// Checks an exact budget against the candidate count.
pub fn check_budget(budget: usize, n: usize) -> Result<usize, SelectError> {
    match (budget, n) {
        (_, 0) => Err(SelectError::NoCandidates),
        (0, _) => Err(SelectError::BudgetZero),
        (b, n) if b > n => Err(SelectError::BudgetTooLarge {
            budget: b,
            candidates: n,
        }),
        (b, _) => Ok(b),
    }
}

/// What the selection found in the scores.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Selection {
    /// Kept candidate indices, best first.
    pub kept: Vec<u32>,
    /// Every candidate's remapped score in [0, 1] (0 for non-finite, 1 for all when constant).
    pub remapped: Vec<f32>,
    pub non_finite_scores: usize,
    pub constant_scores: bool,
}

/// Keeps the `keep` best of `scores`.
pub fn select_top(scores: &[f32], keep: usize) -> Selection {
    let finite: Vec<f32> = scores.iter().copied().filter(|s| s.is_finite()).collect();
    let (lo, hi) = finite
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), s| {
            (a.min(*s), b.max(*s))
        });
    let constant = finite.is_empty() || hi <= lo;
    let remapped: Vec<f32> = scores
        .iter()
        .map(|s| match (s.is_finite(), constant) {
            (false, _) => 0.0,
            (true, true) => 1.0,
            (true, false) => ((*s - lo) / (hi - lo)).clamp(0.0, 1.0),
        })
        .collect();
    let mut order: Vec<u32> = (0..scores.len() as u32).collect();
    // Finite first, then by remapped score descending, then by index.
    order.sort_by(|a, b| {
        let (sa, sb) = (scores[*a as usize], scores[*b as usize]);
        sb.is_finite()
            .cmp(&sa.is_finite())
            .then(remapped[*b as usize].total_cmp(&remapped[*a as usize]))
            .then(a.cmp(b))
    });
    order.truncate(keep.min(scores.len()));
    Selection {
        kept: order,
        remapped,
        non_finite_scores: scores.len() - finite.len(),
        constant_scores: constant,
    }
}

/// How scored candidates are turned into a layout.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SelectRule {
    /// The paper's: the top-scored, wherever they are.
    Top,
    /// Score order with neighbour suppression ([`select_spread`]).
    #[default]
    Spread,
}

impl std::str::FromStr for SelectRule {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "top" => Ok(SelectRule::Top),
            "spread" => Ok(SelectRule::Spread),
            _ => Err(format!("unknown selection {s:?}: top or spread")),
        }
    }
}

/// Keeps `keep` of the candidates at `positions` by `scores` under `rule`; indices best first.
pub fn select(
    rule: SelectRule,
    scores: &[f32],
    positions: &[glam::DVec3],
    keep: usize,
) -> Vec<u32> {
    match rule {
        SelectRule::Top => select_top(scores, keep).kept,
        SelectRule::Spread => select_spread(scores, positions, keep),
    }
}

/// The candidates of [`select_spread`] in score order, ready for suppression passes: positions
/// relative to the bounds' minimum in f32 (a pass reads them in order, and the accepted ones
/// from a compact arena, so that a 100k-candidate pass stays in the second-level cache) and
/// each one's radius factor.
struct Suppression {
    points: Vec<[f32; 3]>,
    factors: Vec<f32>,
    extent: glam::Vec3,
}

impl Suppression {
    /// Accepts the candidates in order unless one accepted before lies within the current
    /// one's radius `r * factors[k]`; stops at `limit` accepted and returns their ranks. A dense
    /// grid of cells at least the largest radius wide (so the 27 around a point hold every
    /// neighbour in range; coarser when there would be more than 4 cells per candidate) holds
    /// the accepted in linked lists through the arena.
    fn pass(&self, r: f32, limit: usize) -> Vec<u32> {
        let n = self.points.len();
        if r <= 0.0 {
            return (0..limit.min(n) as u32).collect();
        }
        let mut cell = r * self.factors.iter().copied().fold(1.0, f32::max);
        let max_cells = 4.0 * n.max(2) as f64 + 64.0;
        let dims = |c: f32| (self.extent / c).floor().as_dvec3() + glam::DVec3::ONE;
        while dims(cell).element_product() > max_cells {
            cell *= ((dims(cell).element_product() / max_cells).cbrt() as f32).max(1.01);
        }
        let d = dims(cell).as_ivec3();
        let inv = 1.0 / cell;
        let at = |p: [f32; 3]| {
            (glam::Vec3::from_array(p) * inv)
                .floor()
                .as_ivec3()
                .clamp(glam::IVec3::ZERO, d - 1)
        };
        const NONE: u32 = u32::MAX;
        let mut head = vec![NONE; (d.x * d.y * d.z) as usize];
        // Accepted points and the next in their cell's list.
        let mut arena: Vec<([f32; 3], u32)> = Vec::with_capacity(limit.min(n));
        let mut out = Vec::with_capacity(limit.min(n));
        for (k, &p) in self.points.iter().enumerate() {
            let ri = r * self.factors[k];
            let r2 = ri * ri;
            let c = at(p);
            let own = ((c.z * d.y + c.y) * d.x + c.x) as usize;
            let within = |mut j: u32| {
                while j != NONE {
                    let (q, next) = arena[j as usize];
                    let dd = [q[0] - p[0], q[1] - p[1], q[2] - p[2]];
                    if dd[0] * dd[0] + dd[1] * dd[1] + dd[2] * dd[2] < r2 {
                        return true;
                    }
                    j = next;
                }
                false
            };
            // The own cell first (where a neighbour most often is), then the cells the ball of
            // radius ri reaches (at most the 27 around).
            let pv = glam::Vec3::from_array(p);
            let (lo, hi) = (at((pv - ri).to_array()), at((pv + ri).to_array()));
            let near = within(head[own])
                || (lo.z..=hi.z).any(|z| {
                    (lo.y..=hi.y).any(|y| {
                        let row = ((z * d.y + y) * d.x) as usize;
                        (lo.x..=hi.x)
                            .any(|x| row + x as usize != own && within(head[row + x as usize]))
                    })
                });
            if !near {
                let h = &mut head[own];
                arena.push((p, *h));
                *h = arena.len() as u32 - 1;
                out.push(k as u32);
                if out.len() >= limit {
                    break;
                }
            }
        }
        out
    }
}

/// Keeps `keep` candidates in score order ([`select_top`]'s, ties by index), each accepted only
/// if no candidate accepted before it lies within its radius; radii grow from the best score to
/// the worst ([`SPREAD_CONTRAST`]), so probes stay denser where the model scores high. The
/// scale `r` starts at the spacing `keep` points would have in the bounds and is found by
/// secant steps on log count against log r (the count falls about as r^-3), then regula falsi
/// once bracketed: it stops at a radius that accepts `keep` to at most 0.2% more (the first
/// `keep` kept), or at the largest found (to 1e-4 in log r) that accepts more, of which the
/// first `keep` are kept. About 5 passes for 100k candidates, where bisection to the exact
/// count took 16. Indices best first. Deterministic: each pass is one sequential loop, in f32
/// relative to the bounds' minimum.
pub fn select_spread(scores: &[f32], positions: &[glam::DVec3], keep: usize) -> Vec<u32> {
    select_spread_with(scores, positions, keep, SPREAD_CONTRAST)
}

/// The density contrast of [`select_spread`]: the best-scored candidate suppresses within
/// `r / sqrt 2`, the worst within `r sqrt 2`. Measured on the 20 test levels of the training
/// data (see models/README.md): 0 (one radius) and 2 were worse on the relative RMSE than 1.
pub const SPREAD_CONTRAST: f64 = 1.0;

/// [`select_spread`] with the density contrast `beta` (0: one radius for all; each unit
/// doubles the ratio of the worst candidate's radius to the best's).
pub fn select_spread_with(
    scores: &[f32],
    positions: &[glam::DVec3],
    keep: usize,
    beta: f64,
) -> Vec<u32> {
    assert_eq!(scores.len(), positions.len(), "one position per score");
    let n = scores.len();
    let keep = keep.min(n);
    let order = select_top(scores, n).kept;
    if keep == 0 || keep == n {
        return order.into_iter().take(keep).collect();
    }
    let (lo_b, hi_b) = positions.iter().fold(
        (glam::DVec3::INFINITY, glam::DVec3::NEG_INFINITY),
        |(a, b), p| (a.min(*p), b.max(*p)),
    );
    let diag = (hi_b - lo_b).length();
    if !(diag > 0.0 && diag.is_finite()) {
        return order.into_iter().take(keep).collect();
    }
    // The k-th of n in score order suppresses within r * 2^(beta (k / (n - 1) - 1/2)): the best
    // keep neighbours closer, the worst farther.
    let sup = Suppression {
        points: order
            .iter()
            .map(|i| (positions[*i as usize] - lo_b).as_vec3().to_array())
            .collect(),
        factors: (0..n)
            .map(|k| 2f64.powf(beta * (k as f64 / (n.max(2) - 1) as f64 - 0.5)) as f32)
            .collect(),
        extent: (hi_b - lo_b).as_vec3(),
    };
    let ranked =
        |ranks: Vec<u32>| -> Vec<u32> { ranks.iter().map(|k| order[*k as usize]).collect() };
    // Counts above `cap` are not needed exactly: a pass stops there (cheap at small radii).
    let cap = 2 * keep + 1;
    let count = |r: f64| sup.pass(r as f32, cap);
    // The count falls about as r^-3 in a filled box (r^-2 on a plane): the root of
    // f(x) = ln count(e^x) - ln keep is approached by secant steps, then by regula falsi with
    // the Illinois step on the bracket [lo, hi] (at lo more than `keep` are accepted, at hi
    // fewer; r = 0 accepts all), a few passes where bisection took about 16. It stops at a
    // radius that accepts `keep` to 0.2% more, or when the bracket is within 1e-4, at lo's
    // first `keep`.
    let f = |got: usize| (got.max(1) as f64 / keep as f64).ln();
    let ext = (hi_b - lo_b).max(glam::DVec3::splat(diag * 1e-3));
    let mut r = (ext.element_product() / keep as f64).cbrt().min(diag);
    // (ln r, f) at the ends of the bracket, once known, and which end moved last.
    let mut lo: Option<(f64, f64)> = None;
    let mut hi: Option<(f64, f64)> = None;
    let mut last = 0i8;
    let mut prev: Option<(f64, f64)> = None;
    // What lo accepted (more than `keep`; none yet).
    let mut lo_got: Vec<u32> = Vec::new();
    let r_max = diag * 1.01;
    for _ in 0..80 {
        let got = count(r);
        // Exactly `keep`, or at most 0.2% more (of which the lowest-scored are dropped: a
        // few probes fewer than the radius allows, where the last passes to the exact count
        // would cost a third of the selection).
        if (keep..=keep + keep / 500).contains(&got.len()) {
            let mut got = got;
            got.truncate(keep);
            return ranked(got);
        }
        let end = (r.ln(), f(got.len()));
        // Illinois: when the same end moves twice in a row, the other end's f is halved, so
        // that the next step does not creep towards the root from one side only.
        if got.len() > keep {
            lo = Some(end);
            // A pass stopped at `limit` is the prefix of the full one: lo's first `keep`.
            lo_got = got;
            if last == 1
                && let Some(h) = hi.as_mut()
            {
                h.1 *= 0.5;
            }
            last = 1;
        } else {
            hi = Some(end);
            if last == -1
                && let Some(l) = lo.as_mut()
            {
                l.1 *= 0.5;
            }
            last = -1;
        }
        // Not bracketed yet: aim at the root along the slope of the last two passes (the r^-3
        // law before there are two), 5% past it so that the next pass likely brackets it.
        let slope = prev
            .map_or(-3.0, |(x0, f0): (f64, f64)| {
                if (end.0 - x0).abs() > 1e-12 {
                    (end.1 - f0) / (end.0 - x0)
                } else {
                    -3.0
                }
            })
            .clamp(-6.0, -1.0);
        prev = Some(end);
        let aim = |r: f64| (end.0 - 1.05 * end.1 / slope).exp().clamp(r / 8.0, r * 8.0);
        r = match (lo, hi) {
            (Some(_), None) => aim(r).max(r * 1.001).min(r_max),
            (None, Some(_)) => aim(r).min(r * 0.999),
            (Some((xl, fl)), Some((xh, fh))) => {
                if xh - xl <= 1e-4 {
                    break;
                }
                let x = xl - fl * (xh - xl) / (fh - fl);
                // Strictly inside, off the ends (the count is a step function of r).
                let w = 0.01 * (xh - xl);
                x.clamp(xl + w, xh - w).exp()
            }
            (None, None) => unreachable!("every pass sets one end"),
        };
    }
    if lo_got.is_empty() {
        // Never bracketed from below: r = 0 accepts every candidate, in order.
        lo_got = sup.pass(0.0, keep);
    }
    lo_got.truncate(keep);
    ranked(lo_got)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(n: usize) -> Vec<glam::DVec3> {
        (0..n * n)
            .map(|i| glam::DVec3::new((i % n) as f64, (i / n) as f64, 0.0))
            .collect()
    }

    #[test]
    fn spread_keeps_the_count_covers_and_follows_the_score() {
        // A 10 x 10 grid whose scores peak in one corner: top-k keeps the corner only.
        let pos = grid(10);
        let scores: Vec<f32> = pos.iter().map(|p| -(p.x + p.y) as f32).collect();
        let top = select_top(&scores, 10).kept;
        let spread = select_spread_with(&scores, &pos, 10, 0.0);
        assert_eq!(spread.len(), 10);
        let mut dedup = spread.clone();
        dedup.sort_unstable();
        dedup.dedup();
        assert_eq!(dedup.len(), 10, "distinct");
        let far = |k: &[u32]| {
            k.iter()
                .map(|i| pos[*i as usize].x + pos[*i as usize].y)
                .fold(0.0, f64::max)
        };
        assert!(
            far(&top) <= 4.0 && far(&spread) >= 9.0,
            "{} {}",
            far(&top),
            far(&spread)
        );
        assert_eq!(spread[0], 0, "the best score is kept first");
        // No two kept closer than the grid's spacing times 2 (10 of 100 on a 10 x 10 grid).
        for (a, i) in spread.iter().enumerate() {
            for j in &spread[a + 1..] {
                assert!((pos[*i as usize] - pos[*j as usize]).length() >= 2.0);
            }
        }
        assert_eq!(
            spread,
            select_spread_with(&scores, &pos, 10, 0.0),
            "deterministic"
        );
        // With contrast the kept set leans towards the high scores, and still covers (a finer
        // grid, so that radii between the lattice steps matter).
        let pos = grid(30);
        let scores: Vec<f32> = pos.iter().map(|p| -(p.x + p.y) as f32).collect();
        let mean = |k: &[u32]| k.iter().map(|i| scores[*i as usize] as f64).sum::<f64>() / 40.0;
        let (top, spread) = (
            select_top(&scores, 40).kept,
            select_spread_with(&scores, &pos, 40, 0.0),
        );
        let dense = select_spread(&scores, &pos, 40);
        assert_eq!(dense.len(), 40);
        let reach = dense
            .iter()
            .map(|i| pos[*i as usize].x + pos[*i as usize].y)
            .fold(0.0, f64::max);
        assert!(reach >= 40.0, "{reach}");
        assert!(
            mean(&dense) > mean(&spread) && mean(&dense) < mean(&top),
            "{} {} {}",
            mean(&dense),
            mean(&spread),
            mean(&top)
        );
    }

    /// A pass on the grid accepts exactly what the rule says, checked against every pair, on
    /// random points in a flat box (cells clamp on the thin axis) at several radii.
    #[test]
    fn a_suppression_pass_equals_the_brute_force_rule() {
        let mut x = 7u64;
        let mut u = || {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (x >> 40) as f32 / (1u64 << 24) as f32
        };
        let n = 2000;
        let points: Vec<[f32; 3]> = (0..n).map(|_| [u() * 10.0, u() * 0.3, u() * 7.0]).collect();
        let factors: Vec<f32> = (0..n).map(|k| 0.7 + 0.7 * k as f32 / n as f32).collect();
        let sup = Suppression {
            points: points.clone(),
            factors: factors.clone(),
            extent: glam::Vec3::new(10.0, 0.3, 7.0),
        };
        for r in [0.05f32, 0.2, 0.5, 1.3, 4.0] {
            let mut want: Vec<u32> = Vec::new();
            for (k, p) in points.iter().enumerate() {
                let r2 = (r * factors[k]) * (r * factors[k]);
                let near = want.iter().any(|j| {
                    let q = points[*j as usize];
                    let d = [q[0] - p[0], q[1] - p[1], q[2] - p[2]];
                    d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < r2
                });
                if !near {
                    want.push(k as u32);
                }
            }
            assert_eq!(sup.pass(r, n), want, "r {r}");
            assert_eq!(
                sup.pass(r, 10),
                want[..10.min(want.len())],
                "r {r}, stopped at 10"
            );
        }
    }

    #[test]
    fn spread_edge_cases() {
        let pos = grid(4);
        let s = vec![1.0f32; 16];
        assert_eq!(select_spread(&s, &pos, 16).len(), 16);
        assert!(select_spread(&s, &pos, 0).is_empty());
        assert_eq!(select_spread(&s, &pos, 1), vec![0]);
        // Every candidate at one point: the radius shrinks to 0 and the count still holds.
        let same = vec![glam::DVec3::ONE; 5];
        assert_eq!(
            select_spread(&[0.1, 0.5, f32::NAN, 0.2, 0.3], &same, 3),
            vec![1, 4, 3]
        );
    }

    #[test]
    fn rt_rule_and_validation() {
        assert_eq!(keep_count(0.0, 250).unwrap(), 250);
        assert_eq!(keep_count(0.5, 250).unwrap(), 125);
        assert_eq!(keep_count(0.999, 250).unwrap(), 1, "never empty");
        assert!(
            keep_count(1.0, 10).is_err()
                && keep_count(-0.1, 10).is_err()
                && keep_count(f64::NAN, 10).is_err()
        );
        assert_eq!(check_rt(0.0), Ok(0.0));
        assert_eq!(check_rt(1.0), Err(SelectError::Rt(1.0)));
        assert!(check_rt(f64::NAN).is_err() && check_rt(f64::INFINITY).is_err());
        assert!(check_budget(11, 10).is_err() && check_budget(0, 10).is_err());
        assert_eq!(check_budget(10, 10), Ok(10));
    }

    #[test]
    fn ties_never_duplicate_and_break_by_index() {
        let s = select_top(&[0.5, 0.9, 0.5, 0.5, 0.1], 3);
        assert_eq!(s.kept, vec![1, 0, 2]);
        let s = select_top(&[2.0; 6], 4);
        assert!(s.constant_scores);
        assert_eq!(s.kept, vec![0, 1, 2, 3]);
    }

    #[test]
    fn non_finite_scores_rank_last_and_are_counted() {
        let s = select_top(&[f32::NAN, 0.2, f32::INFINITY, 0.7], 3);
        assert_eq!(s.kept, vec![3, 1, 0]);
        assert_eq!(s.non_finite_scores, 2);
        assert_eq!(s.remapped, vec![0.0, 0.0, 0.0, 1.0]);
    }
}

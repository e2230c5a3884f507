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

/// Accepts candidates in `order` unless one accepted before lies within its radius; stops at
/// `limit` accepted. A dense grid over the bounds `[origin, origin + extent]` (cells of at least
/// the largest radius, so that the 27 around a point hold every neighbour in range; coarser when
/// there would be more cells than 4 per candidate) holds the accepted in linked lists.
fn suppress(
    order: &[u32],
    positions: &[glam::DVec3],
    (origin, extent): (glam::DVec3, glam::DVec3),
    r: f64,
    factors: &[f64],
    limit: usize,
) -> Vec<u32> {
    let mut out = Vec::new();
    if r <= 0.0 {
        out.extend(order.iter().take(limit));
        return out;
    }
    // The k-th in score order suppresses within r * factors[k].
    let n = order.len().max(2) as f64;
    let mut cell = r * factors.iter().copied().fold(1.0, f64::max);
    let max_cells = 4.0 * n + 64.0;
    let dims = |c: f64| (extent / c).floor() + glam::DVec3::ONE;
    while dims(cell).element_product() > max_cells {
        cell *= (dims(cell).element_product() / max_cells).cbrt().max(1.01);
    }
    let d = dims(cell).as_i64vec3();
    let at = |p: glam::DVec3| {
        ((p - origin) / cell)
            .floor()
            .as_i64vec3()
            .clamp(glam::I64Vec3::ZERO, d - 1)
    };
    let index = |c: glam::I64Vec3| (c.x + d.x * (c.y + d.y * c.z)) as usize;
    const NONE: u32 = u32::MAX;
    let mut head = vec![NONE; d.element_product() as usize];
    let mut next = vec![NONE; positions.len()];
    for (k, &i) in order.iter().enumerate() {
        let ri = r * factors[k];
        let r2 = ri * ri;
        let p = positions[i as usize];
        let c = at(p);
        let (lo, hi) = ((c - 1).max(glam::I64Vec3::ZERO), (c + 1).min(d - 1));
        let mut near = false;
        'scan: for z in lo.z..=hi.z {
            for y in lo.y..=hi.y {
                for x in lo.x..=hi.x {
                    let mut j = head[index(glam::I64Vec3::new(x, y, z))];
                    while j != NONE {
                        if (positions[j as usize] - p).length_squared() < r2 {
                            near = true;
                            break 'scan;
                        }
                        j = next[j as usize];
                    }
                }
            }
        }
        if !near {
            let h = &mut head[index(c)];
            next[i as usize] = *h;
            *h = i;
            out.push(i);
            if out.len() >= limit {
                break;
            }
        }
    }
    out
}

/// Keeps `keep` candidates in score order ([`select_top`]'s, ties by index), each accepted only
/// if no candidate accepted before it lies within its radius; radii grow from the best score to
/// the worst ([`SPREAD_CONTRAST`]), so probes stay denser where the model scores high. The
/// scale `r` is bracketed from the spacing `keep` points would have in the bounds, then
/// bisected: it stops at a radius that accepts exactly `keep`, or at the largest found (to 1e-4)
/// that accepts at least `keep`, of which the first `keep` are kept. Indices best first. Deterministic: one sequential pass per
/// step.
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
    let bounds = (lo_b, hi_b - lo_b);
    // The k-th of n in score order suppresses within r * 2^(beta (k / (n - 1) - 1/2)): the best
    // keep neighbours closer, the worst farther.
    let factors: Vec<f64> = (0..n)
        .map(|k| 2f64.powf(beta * (k as f64 / (n.max(2) - 1) as f64 - 0.5)))
        .collect();
    let count = |r: f64| suppress(&order, positions, bounds, r, &factors, keep + 1);
    // Bracket from the spacing `keep` points would have filling the box (its flat axes count
    // as one spacing), doubling or halving; then bisect. Invariant: at lo at least `keep` are
    // accepted (r = 0 accepts all), at hi fewer.
    let ext = (hi_b - lo_b).max(glam::DVec3::splat(diag * 1e-3));
    let mut r = (ext.element_product() / keep as f64).cbrt().min(diag);
    let (mut lo, mut hi) = (0.0f64, diag * 1.01);
    for _ in 0..40 {
        let got = count(r);
        if got.len() == keep {
            return got;
        }
        if got.len() > keep {
            lo = r;
            r *= 2.0;
            if r >= hi {
                break;
            }
        } else {
            hi = r;
            r *= 0.5;
            if r <= lo {
                break;
            }
        }
        if lo > 0.0 && hi < diag * 1.01 {
            break;
        }
    }
    for _ in 0..40 {
        if hi - lo <= hi * 1e-4 {
            break;
        }
        let mid = 0.5 * (lo + hi);
        let got = count(mid);
        match got.len() {
            k if k == keep => return got,
            k if k > keep => lo = mid,
            _ => hi = mid,
        }
    }
    suppress(&order, positions, bounds, lo, &factors, keep)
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

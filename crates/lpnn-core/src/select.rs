//! The paper's selection rule: scores min-max remapped to [0, 1], the top
//! `round((1 − R_t) · N)` kept.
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

/// How many of `n` candidates R_t keeps: `round((1 − R_t) · n)`, at least 1.
pub fn keep_count(rt: f64, n: usize) -> Result<usize, SelectError> {
    if !(0.0..1.0).contains(&rt) {
        return Err(SelectError::Rt(rt));
    }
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

#[cfg(test)]
mod tests {
    use super::*;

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

//! The world's probe count shared among the tiles, by what removing each probe costs.
//!
//! Each tile places over its halo box at the plan's R_t, so alone it keeps its own share of
//! probes; a single bake moves probes between regions as the light asks. Decimating tiles
//! (greedy, the polish) therefore hand the merge more than their share: their core's probes a
//! little above their own count, each with its place in the tile's removal order and the cost
//! its removal made ([`super::file::TileFile::removal_cost`]). [`share`] removes, across all
//! tiles, the cheapest removals first until the world's count is left, each tile's in its own
//! order.
//!
//! A decimation's costs rise with noise: a removal may cost less than the one before it. Each
//! tile's costs are replaced by the slopes of the lower convex hull of their running sum (the
//! cheapest average cost at which a run of removals can be made), which rise, so that taking
//! the smallest slopes across tiles takes a prefix of every tile's order and spends the count
//! where the sums say it buys the most.

use crate::tiles::file::{NOT_RANKED, TileFile};

/// Which probes of each tile the merge keeps so that `count` are left in all (or as close as
/// the tiles' offers allow: probes without a rank always stay, ranked ones go at most all):
/// per tile, per probe of its file, whether it stays. Ties go to the lower tile index, then the
/// earlier removal, so the result is a function of the files alone.
pub fn share(tiles: &[&TileFile], count: usize) -> Vec<Vec<bool>> {
    let mut keep: Vec<Vec<bool>> = tiles.iter().map(|t| vec![true; t.rank.len()]).collect();
    let total: usize = tiles.iter().map(|t| t.rank.len()).sum();
    let mut remove = total.saturating_sub(count);
    if remove == 0 {
        return keep;
    }
    // Every ranked probe's slope: (slope, tile, position in the tile's order, probe).
    let mut offers: Vec<(f64, usize, usize, usize)> = Vec::new();
    for (t, file) in tiles.iter().enumerate() {
        let mut order: Vec<usize> = (0..file.rank.len())
            .filter(|i| file.rank[*i] != NOT_RANKED)
            .collect();
        order.sort_unstable_by_key(|i| file.rank[*i]);
        let costs: Vec<f64> = order.iter().map(|i| file.removal_cost[*i]).collect();
        for (j, (probe, slope)) in order.iter().zip(hull_slopes(&costs)).enumerate() {
            offers.push((slope, t, j, *probe));
        }
    }
    offers.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then((a.1, a.2).cmp(&(b.1, b.2))));
    for (_, t, _, probe) in offers {
        if remove == 0 {
            break;
        }
        keep[t][probe] = false;
        remove -= 1;
    }
    keep
}

/// Per cost, the slope of the lower convex hull of the running sums `(0, 0), (1, c0), (2, c0 +
/// c1), ...` over the segment it lies in: non-decreasing, equal to the costs where they rise.
/// Costs that are not finite count as the largest.
fn hull_slopes(costs: &[f64]) -> Vec<f64> {
    let costs: Vec<f64> = costs
        .iter()
        .map(|c| if c.is_finite() { *c } else { f64::MAX })
        .collect();
    // The hull's vertices as (index into the running sums, running sum).
    let mut hull: Vec<(usize, f64)> = vec![(0, 0.0)];
    let mut sum = 0.0;
    for (i, c) in costs.iter().enumerate() {
        sum += c;
        let p = (i + 1, sum);
        // Drop the last vertex while it lies on or above the chord from the one before it.
        while hull.len() >= 2 {
            let (a, b) = (hull[hull.len() - 2], hull[hull.len() - 1]);
            let (ab, ap) = (
                (b.1 - a.1) / (b.0 - a.0) as f64,
                (p.1 - a.1) / (p.0 - a.0) as f64,
            );
            if ab >= ap {
                hull.pop();
            } else {
                break;
            }
        }
        hull.push(p);
    }
    let mut slopes = Vec::with_capacity(costs.len());
    for w in hull.windows(2) {
        let s = (w[1].1 - w[0].1) / (w[1].0 - w[0].0) as f64;
        slopes.extend(std::iter::repeat_n(s, w[1].0 - w[0].0));
    }
    slopes
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tiles::file::test_header;

    fn tile(rank: Vec<u32>, cost: Vec<f64>) -> TileFile {
        let n = rank.len();
        TileFile {
            header: test_header(n),
            positions: vec![glam::DVec3::ZERO; n],
            sh: vec![lpnn_core::sh::Sh9Rgb::ZERO; n],
            scores: vec![0.0; n],
            lattice_index: (0..n as u64).collect(),
            rank,
            removal_cost: cost,
        }
    }

    #[test]
    fn hull_slopes_rise_and_keep_the_sum() {
        assert_eq!(hull_slopes(&[1.0, 2.0, 3.0]), vec![1.0, 2.0, 3.0]);
        // A dip averages with what comes before it.
        assert_eq!(hull_slopes(&[1.0, 3.0, 1.0, 4.0]), vec![1.0, 2.0, 2.0, 4.0]);
        let c = [0.5, -0.25, 2.0, 1.0, 1.0, 7.0, 0.0];
        let s = hull_slopes(&c);
        assert!(s.windows(2).all(|w| w[0] <= w[1]), "{s:?}");
        let (a, b): (f64, f64) = (c.iter().sum(), s.iter().sum());
        assert!((a - b).abs() < 1e-12);
        assert!(hull_slopes(&[]).is_empty());
        assert_eq!(hull_slopes(&[f64::NAN, 1.0]), vec![f64::MAX / 2.0; 2]);
    }

    #[test]
    fn the_cheapest_removals_go_first_each_tile_in_its_order() {
        // Tile 0's removals are cheap, tile 1's dear; unranked probes always stay.
        let a = tile(vec![1, NOT_RANKED, 0, 2], vec![0.2, 0.0, 0.1, 0.3]);
        let b = tile(vec![0, 1, NOT_RANKED], vec![5.0, 6.0, 0.0]);
        let keep = share(&[&a, &b], 5);
        assert_eq!(keep, vec![vec![false, true, false, true], vec![true; 3]]);
        // Past tile 0's offer, tile 1's first removal, then its second.
        assert_eq!(share(&[&a, &b], 3)[1], vec![false, true, true]);
        assert_eq!(
            share(&[&a, &b], 0),
            vec![vec![false, true, false, false], vec![false, false, true]]
        );
        // More than the tiles hold: all kept.
        assert_eq!(share(&[&a, &b], 9), vec![vec![true; 4], vec![true; 3]]);
        // A dear removal before a cheap one counts at their average: tile 0's 4 then 0 go
        // before tile 1's 3 (the next cost alone would have taken tile 1's first).
        let c = tile(vec![0, 1], vec![4.0, 0.0]);
        let d = tile(vec![0], vec![3.0]);
        assert_eq!(share(&[&c, &d], 2), vec![vec![false, true], vec![true]]);
        assert_eq!(share(&[&c, &d], 1), vec![vec![false, false], vec![true]]);
    }
}

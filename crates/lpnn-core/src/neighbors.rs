//! Each candidate's `k` nearest other candidates: what the scorer's network reads of a
//! candidate's neighbourhood (the `neighbors` input of `models/lpnn.onnx`).
//!
//! ```
//! use lpnn_core::neighbors::nearest;
//!
//! // Four points on a line, 1 m apart: each one's two nearest, nearest first, ties by index.
//! let p = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0], [3.0, 0.0, 0.0]];
//! assert_eq!(nearest(&p, 2), vec![1, 2, 0, 2, 1, 3, 2, 1]);
//! ```
//!
//! The rule is fixed, because the trainer computes the same indices in numpy
//! (`neighbors_np` in `models/train/train.py`) and a model is trained on them: squared
//! distances in f64 from the f32 positions, as `(dx² + dy²) + dz²`; ordered by (distance,
//! index); the point itself excluded; with `k` or fewer points, the missing neighbours are the
//! point itself. Hand-written rather than a k-d tree crate's query, because those leave the
//! order of equal distances unspecified, and on a candidate lattice most distances are equal.
//!
//! A uniform grid of about one point per cell (sized from the bounding box's volume), searched
//! in growing shells of cells, skipping slabs and cells beyond the k-th found: linear in the
//! candidates where they fill their bounding box, as the chain's lattices and most of their
//! free subsets do. A sparse subset (a few small rooms far apart in a large box) puts more
//! points in each cell and costs more per query. Non-finite positions give an unspecified
//! order but no panic; the answer does not depend on the number of threads.

use rayon::prelude::*;

/// Cell width over the mean spacing (about one point a cell). On a 101,614-point lattice,
/// 0.7 took 3 times as long as 1.0 (more shells per query), 1.25 and 1.5 1.5 times (more points
/// per cell).
const CELL_SCALE: f64 = 1.0;

/// Squared distance with the trainer's operation order.
fn dist2(a: &[f32; 3], b: &[f32; 3]) -> f64 {
    let d = [0, 1, 2].map(|c| a[c] as f64 - b[c] as f64);
    (d[0] * d[0] + d[1] * d[1]) + d[2] * d[2]
}

/// The `k` nearest other points of every point, flat (`positions.len() × k`, row `i` for point
/// `i`, nearest first, ties by lower index), padded with `i` itself when there are not `k`.
pub fn nearest(positions: &[[f32; 3]], k: usize) -> Vec<u32> {
    let n = positions.len();
    if n == 0 || k == 0 {
        return Vec::new();
    }
    let grid = Grid::new(positions);
    // Queries in cell order (neighbouring queries read the same cells), then put in place.
    let mut by_cell = vec![0u32; n * k];
    by_cell
        .par_chunks_mut(k * 256)
        .enumerate()
        .for_each(|(chunk, rows)| {
            let mut best = Vec::with_capacity(k + 1);
            for (r, row) in rows.chunks_mut(k).enumerate() {
                let slot = chunk * 256 + r;
                grid.nearest(slot, k, &mut best);
                for (o, b) in row.iter_mut().zip(&best) {
                    *o = b.1;
                }
                row[best.len()..].fill(grid.items[slot]);
            }
        });
    let mut out = vec![0u32; n * k];
    for (slot, row) in by_cell.chunks(k).enumerate() {
        let i = grid.items[slot] as usize;
        out[i * k..(i + 1) * k].copy_from_slice(row);
    }
    out
}

/// Points bucketed by cell, cells in x-fastest order.
struct Grid {
    min: [f64; 3],
    cell: f64,
    dims: [usize; 3],
    /// `items[start[c]..start[c + 1]]` are the points of cell `c`, by index, and `at` their
    /// positions (in the same order, so that a cell is read from one place).
    start: Vec<usize>,
    items: Vec<u32>,
    at: Vec<[f32; 3]>,
}

impl Grid {
    fn new(positions: &[[f32; 3]]) -> Grid {
        let n = positions.len();
        let mut min = [f64::INFINITY; 3];
        let mut max = [f64::NEG_INFINITY; 3];
        for p in positions {
            for c in 0..3 {
                min[c] = min[c].min(p[c] as f64);
                max[c] = max[c].max(p[c] as f64);
            }
        }
        // Cells over the d axes the points extend along (a flat lattice has one cell across
        // its thin axis).
        let extent = [0, 1, 2].map(|c| (max[c] - min[c]).max(0.0));
        let spread: Vec<f64> = extent.iter().copied().filter(|e| *e > 0.0).collect();
        let cell = if spread.is_empty() {
            1.0
        } else {
            let volume: f64 = spread.iter().product();
            CELL_SCALE
                * (volume / n as f64)
                    .powf(1.0 / spread.len() as f64)
                    .max(f64::MIN_POSITIVE)
        };
        let dims = extent.map(|e| ((e / cell) as usize).clamp(0, 1 << 20) + 1);
        let mut grid = Grid {
            min,
            cell,
            dims,
            start: Vec::new(),
            items: Vec::new(),
            at: Vec::new(),
        };
        let cells: Vec<usize> = positions
            .iter()
            .map(|p| grid.index(grid.coords(p)))
            .collect();
        let mut start = vec![0usize; dims[0] * dims[1] * dims[2] + 1];
        for c in &cells {
            start[c + 1] += 1;
        }
        for c in 0..start.len() - 1 {
            start[c + 1] += start[c];
        }
        let mut fill = start.clone();
        let mut items = vec![0u32; n];
        for (i, c) in cells.iter().enumerate() {
            items[fill[*c]] = i as u32;
            fill[*c] += 1;
        }
        grid.at = items.iter().map(|i| positions[*i as usize]).collect();
        grid.start = start;
        grid.items = items;
        grid
    }

    fn coords(&self, p: &[f32; 3]) -> [usize; 3] {
        [0, 1, 2].map(|c| {
            let x = ((p[c] as f64 - self.min[c]) / self.cell).floor();
            (x.max(0.0) as usize).min(self.dims[c] - 1)
        })
    }

    fn index(&self, c: [usize; 3]) -> usize {
        (c[2] * self.dims[1] + c[1]) * self.dims[0] + c[0]
    }

    /// The up to `k` nearest others of the point in `slot` (of `items`), in order, into
    /// `best` as (squared distance, index).
    fn nearest(&self, slot: usize, k: usize, best: &mut Vec<(f64, u32)>) {
        let i = self.items[slot];
        let p = &self.at[slot];
        let at = self.coords(p);
        let pd = p.map(f64::from);
        // The point's distance to the low and high faces of its own cell, per axis.
        let offset = [0, 1, 2].map(|c| {
            let lo = (pd[c] - self.min[c]) - at[c] as f64 * self.cell;
            (lo, self.cell - lo)
        });
        best.clear();
        let reach = *self.dims.iter().max().expect("three axes");
        for r in 0..reach {
            let lo = at.map(|a| a.saturating_sub(r));
            let hi = [0, 1, 2].map(|c| (at[c] + r).min(self.dims[c] - 1));
            // The squared gap from the point to a cell's slab along an axis (0 in its own).
            let gap2 = |c: usize, v: usize| {
                let g = match v.cmp(&at[c]) {
                    std::cmp::Ordering::Less => offset[c].0 + (at[c] - v - 1) as f64 * self.cell,
                    std::cmp::Ordering::Greater => offset[c].1 + (v - at[c] - 1) as f64 * self.cell,
                    std::cmp::Ordering::Equal => 0.0,
                };
                g * g
            };
            // Cells wholly beyond the k-th found are skipped, a slab or a row at a time.
            let beyond = |best: &Vec<(f64, u32)>, g: f64| {
                best.len() == k && g * (1.0 - 1e-9) > best[k - 1].0
            };
            for z in lo[2]..=hi[2] {
                let gz = gap2(2, z);
                if beyond(best, gz) {
                    continue;
                }
                for y in lo[1]..=hi[1] {
                    let gy = gz + gap2(1, y);
                    if beyond(best, gy) {
                        continue;
                    }
                    let on_shell = z.abs_diff(at[2]) == r || y.abs_diff(at[1]) == r;
                    for x in lo[0]..=hi[0] {
                        // Only the shell's cells: the inner ones were read before.
                        if !on_shell && x.abs_diff(at[0]) != r {
                            continue;
                        }
                        if beyond(best, gy + gap2(0, x)) {
                            continue;
                        }
                        let c = self.index([x, y, z]);
                        let range = self.start[c]..self.start[c + 1];
                        for (&j, q) in self.items[range.clone()].iter().zip(&self.at[range]) {
                            if j == i {
                                continue;
                            }
                            let key = (dist2(p, q), j);
                            if best.len() == k && !less(key, best[k - 1]) {
                                continue;
                            }
                            let at = best.partition_point(|b| less(*b, key));
                            best.insert(at, key);
                            best.truncate(k);
                        }
                    }
                }
            }
            // Every point not yet seen is in a cell beyond the block of shells 0..=r, so at
            // least as far as the block's nearest face that is not the grid's edge (a margin
            // for the rounding of the cell coordinates): done when the k-th is nearer.
            let bound = [0, 1, 2]
                .map(|c| {
                    let below = if lo[c] > 0 {
                        offset[c].0
                    } else {
                        f64::INFINITY
                    };
                    let above = if hi[c] + 1 < self.dims[c] {
                        offset[c].1
                    } else {
                        f64::INFINITY
                    };
                    below.min(above) + r as f64 * self.cell
                })
                .into_iter()
                .fold(f64::INFINITY, f64::min)
                * (1.0 - 1e-9);
            if best.len() == k && best[k - 1].0 < bound * bound {
                break;
            }
        }
    }
}

/// (distance, index) order.
fn less(a: (f64, u32), b: (f64, u32)) -> bool {
    a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).is_lt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn brute(p: &[[f32; 3]], k: usize) -> Vec<u32> {
        let mut out = Vec::new();
        for i in 0..p.len() {
            let mut o: Vec<(f64, u32)> = (0..p.len())
                .filter(|j| *j != i)
                .map(|j| (dist2(&p[i], &p[j]), j as u32))
                .collect();
            o.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            let mut row: Vec<u32> = o.iter().take(k).map(|x| x.1).collect();
            row.resize(k, i as u32);
            out.extend(row);
        }
        out
    }

    #[test]
    fn a_full_lattice_gives_the_six_axis_neighbours() {
        let s = 0.7f32;
        let mut p = Vec::new();
        for z in 0..5 {
            for y in 0..4 {
                for x in 0..6 {
                    p.push([x as f32 * s + 0.35, y as f32 * s, z as f32 * s - 3.0]);
                }
            }
        }
        let nb = nearest(&p, 6);
        assert_eq!(nb, brute(&p, 6));
        // An interior point: its six neighbours are one spacing away.
        let i = (2 * 4 + 1) * 6 + 2;
        for j in &nb[i * 6..i * 6 + 6] {
            assert!((dist2(&p[i], &p[*j as usize]).sqrt() - s as f64).abs() < 1e-5);
        }
    }

    #[test]
    fn small_flat_and_coincident_clouds() {
        assert!(nearest(&[], 6).is_empty());
        assert_eq!(nearest(&[[1.0, 2.0, 3.0]], 3), vec![0, 0, 0]);
        let two = [[0.0, 0.0, 0.0], [0.0, 0.0, 1.0]];
        assert_eq!(nearest(&two, 3), vec![1, 0, 0, 0, 1, 1]);
        let same = [[0.5f32; 3]; 4];
        assert_eq!(nearest(&same, 2), brute(&same, 2));
        let flat: Vec<[f32; 3]> = (0..50)
            .map(|i| [(i % 10) as f32, 2.0, (i / 10) as f32 * 0.5])
            .collect();
        assert_eq!(nearest(&flat, 6), brute(&flat, 6));
        // Non-finite positions: an answer of the right shape, no panic.
        let bad = [
            [0.0, 0.0, 0.0],
            [f32::NAN, 1.0, 0.0],
            [f32::INFINITY, 0.0, 2.0],
            [1.0; 3],
        ];
        let nb = nearest(&bad, 2);
        assert_eq!(nb.len(), 8);
        assert!(nb.iter().all(|j| (*j as usize) < bad.len()));
    }

    proptest! {
        #[test]
        fn equals_the_brute_force_rule(
            pts in prop::collection::vec((0u8..12, 0u8..6, 0u8..9, any::<bool>()), 1..300),
            k in 1usize..9,
        ) {
            // Free subsets of a lattice (many equal distances) and some scattered points.
            let p: Vec<[f32; 3]> = pts
                .iter()
                .map(|&(x, y, z, off)| {
                    let j = if off { 0.37 } else { 0.0 };
                    [x as f32 * 1.5 + j, y as f32 * 1.5, z as f32 * 1.5 - j * 0.5]
                })
                .collect();
            prop_assert_eq!(nearest(&p, k), brute(&p, k));
        }
    }
}

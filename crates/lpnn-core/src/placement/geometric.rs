//! Godot LightmapGI's rule: an octree over the candidate lattice subdivides the cells that touch
//! geometry down to one lattice cell. Probes go at the corners of its leaves (dense next to
//! geometry, sparse in open space) and at the bounds' corners, and are then thinned to the
//! budget by farthest-point sampling (starting from the bounds' corners), or topped up to it the
//! same way from the other free candidates when there are fewer. A triangle touches a
//! cell when its bounding box overlaps the cell (conservative, as Godot's voxelisation is). A
//! corner inside geometry is left out.

use super::{Placement, PlacementError, PlacementInput, PlacementMethod, Target, finish};
use glam::{DVec3, IVec3, UVec3};
use std::collections::HashMap;
use std::time::Instant;

/// See the module doc.
pub struct Geometric;

impl PlacementMethod for Geometric {
    fn lattice_only(&self) -> bool {
        true
    }
    fn needs(&self) -> super::Needs {
        super::Needs {
            triangles: true,
            ..Default::default()
        }
    }
    fn name(&self) -> &str {
        "geometric"
    }

    fn place(&self, input: &PlacementInput, target: Target) -> Result<Placement, PlacementError> {
        let t0 = Instant::now();
        let n = input.positions.len();
        if n == 0 {
            return Err(PlacementError::NoCandidates);
        }
        let d = input.dims.as_ivec3();
        let cells = (d - IVec3::ONE).max(IVec3::ONE);
        // Touched cells, as a summed-volume table for O(1) box counts.
        let (cx, cy, cz) = (cells.x as usize, cells.y as usize, cells.z as usize);
        let mut touched = vec![0u32; cx * cy * cz];
        let s = input.spacing;
        for t in input.triangles {
            let lo = t[0].min(t[1]).min(t[2]);
            let hi = t[0].max(t[1]).max(t[2]);
            let a = ((lo - input.origin) / s)
                .floor()
                .as_ivec3()
                .clamp(IVec3::ZERO, cells - IVec3::ONE);
            let b = ((hi - input.origin) / s)
                .floor()
                .as_ivec3()
                .clamp(IVec3::ZERO, cells - IVec3::ONE);
            if ((hi - input.origin) / s).cmplt(DVec3::ZERO).any()
                || ((lo - input.origin) / s).cmpgt(cells.as_dvec3()).any()
            {
                continue;
            }
            for z in a.z..=b.z {
                for y in a.y..=b.y {
                    for x in a.x..=b.x {
                        touched[x as usize + cx * (y as usize + cy * z as usize)] = 1;
                    }
                }
            }
        }
        let sat = SummedVolume::new(&touched, cx, cy, cz);
        let by_coord: HashMap<UVec3, u32> = input
            .coords
            .iter()
            .enumerate()
            .map(|(i, c)| (*c, i as u32))
            .collect();
        let mut score: HashMap<u32, f32> = HashMap::new();
        let size0 = cells.max_element().max(1) as u32;
        let root = size0.next_power_of_two() as i32;
        let mut stack = vec![(IVec3::ZERO, root)];
        while let Some((lo, size)) = stack.pop() {
            if lo.cmpge(cells).any() {
                continue;
            }
            let hi = (lo + IVec3::splat(size)).min(cells);
            let hits = sat.count(lo, hi);
            if hits > 0 && size > 1 {
                let h = size / 2;
                for k in 0..8 {
                    let o = IVec3::new(k & 1, (k >> 1) & 1, (k >> 2) & 1) * h;
                    stack.push((lo + o, h));
                }
                continue;
            }
            let w = if hits > 0 { 1.0 } else { 0.5 };
            for k in 0..8 {
                let c = IVec3::new(
                    if k & 1 == 0 { lo.x } else { hi.x },
                    if k & 2 == 0 { lo.y } else { hi.y },
                    if k & 4 == 0 { lo.z } else { hi.z },
                )
                .min(d - IVec3::ONE);
                if let Some(i) = by_coord.get(&c.as_uvec3()) {
                    let e = score.entry(*i).or_insert(0.0);
                    *e = e.max(w);
                }
            }
        }
        // The bounds' corners: the nearest free candidate to each.
        let corners: Vec<u32> = (0..8)
            .filter_map(|k| {
                let c = IVec3::new(
                    (k & 1) * (d.x - 1),
                    ((k >> 1) & 1) * (d.y - 1),
                    ((k >> 2) & 1) * (d.z - 1),
                );
                let p = input.origin + c.as_dvec3() * s;
                (0..n as u32).min_by(|a, b| {
                    (input.positions[*a as usize] - p)
                        .length_squared()
                        .total_cmp(&(input.positions[*b as usize] - p).length_squared())
                })
            })
            .collect();
        for c in &corners {
            score.insert(*c, 1.0);
        }
        let mut pool: Vec<u32> = score.keys().copied().collect();
        pool.sort_unstable();
        let want = target.count().clamp(1, n);
        let kept = if pool.len() < want {
            // Fewer corners than the budget (a level with little geometry): the rest of the
            // budget goes to the free candidates farthest from them, so that every method is
            // compared at the same count. Their score is 0.25.
            let all: Vec<u32> = (0..n as u32).collect();
            farthest_point(input.positions, &all, &pool, want)
        } else {
            farthest_point(input.positions, &pool, &corners, want)
        };
        Ok(finish(kept, |i| score.get(&i).copied().unwrap_or(0.25), t0))
    }
}

/// `want` of `pool`, each next one the farthest from those taken, starting from `seeds`.
fn farthest_point(p: &[DVec3], pool: &[u32], seeds: &[u32], want: usize) -> Vec<u32> {
    let mut taken: Vec<u32> = Vec::with_capacity(want);
    let mut dist = vec![f64::INFINITY; pool.len()];
    let take = |i: usize, taken: &mut Vec<u32>, dist: &mut Vec<f64>| {
        let q = p[pool[i] as usize];
        taken.push(pool[i]);
        for (k, d) in dist.iter_mut().enumerate() {
            *d = d.min((p[pool[k] as usize] - q).length_squared());
        }
    };
    for s in seeds {
        if taken.len() < want
            && let Ok(i) = pool.binary_search(s)
            && !taken.contains(s)
        {
            take(i, &mut taken, &mut dist);
        }
    }
    if taken.is_empty() {
        take(0, &mut taken, &mut dist);
    }
    while taken.len() < want {
        let (i, _) = dist
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1).then(b.0.cmp(&a.0)))
            .expect("pool is not empty");
        if dist[i] == 0.0 {
            break;
        }
        take(i, &mut taken, &mut dist);
    }
    taken
}

struct SummedVolume {
    s: Vec<u32>,
    nx: usize,
    ny: usize,
}

impl SummedVolume {
    fn new(v: &[u32], cx: usize, cy: usize, cz: usize) -> SummedVolume {
        let (nx, ny, nz) = (cx + 1, cy + 1, cz + 1);
        let mut s = vec![0u32; nx * ny * nz];
        let at = |x: usize, y: usize, z: usize| x + nx * (y + ny * z);
        for z in 1..nz {
            for y in 1..ny {
                for x in 1..nx {
                    s[at(x, y, z)] = v[(x - 1) + cx * ((y - 1) + cy * (z - 1))]
                        + s[at(x - 1, y, z)]
                        + s[at(x, y - 1, z)]
                        + s[at(x, y, z - 1)]
                        - s[at(x - 1, y - 1, z)]
                        - s[at(x - 1, y, z - 1)]
                        - s[at(x, y - 1, z - 1)]
                        + s[at(x - 1, y - 1, z - 1)];
                }
            }
        }
        SummedVolume { s, nx, ny }
    }

    /// Sum over cells `[lo, hi)`.
    fn count(&self, lo: IVec3, hi: IVec3) -> u32 {
        let at = |x: i32, y: i32, z: i32| {
            self.s[x as usize + self.nx * (y as usize + self.ny * z as usize)] as i64
        };
        let (a, b) = (lo, hi);
        (at(b.x, b.y, b.z) - at(a.x, b.y, b.z) - at(b.x, a.y, b.z) - at(b.x, b.y, a.z)
            + at(a.x, a.y, b.z)
            + at(a.x, b.y, a.z)
            + at(b.x, a.y, a.z)
            - at(a.x, a.y, a.z)) as u32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reaches_the_budget_in_a_level_with_little_geometry() {
        // A 6 x 6 x 6 lattice at 1 m with one small triangle in a corner: few octree corners.
        let cube = crate::placement::fixture::Cube::new(6);
        let triangles = [[
            DVec3::new(0.2, 0.2, 0.2),
            DVec3::new(0.6, 0.2, 0.2),
            DVec3::new(0.2, 0.6, 0.2),
        ]];
        let input = cube.input(&triangles);
        for want in [4usize, 30, 100, 216] {
            let p = Geometric.place(&input, Target::Count(want)).unwrap();
            let mut k = p.kept.clone();
            k.sort_unstable();
            k.dedup();
            assert_eq!(k.len(), want, "budget {want}");
        }
    }
}

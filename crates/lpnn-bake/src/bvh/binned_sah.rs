//! A top-down binned-SAH builder for obvhs's binary BVH (`Bvh2`), which obvhs then converts to
//! its compressed wide BVH and traverses.
//!
//! Why our own builder: obvhs 0.4 builds with PLOC (agglomerative clustering in Morton order),
//! which is fast to build but, on levels made of finely tessellated coplanar surfaces (walls,
//! floors, terrain), groups tiles of different walls into large overlapping boxes. Measured
//! here on a 40 x 12 x 30 m room whose walls are tiled into 4,800 triangles, with 50k
//! incoherent rays from inside: PLOC 1.5 M rays/s, this builder 7.4 M rays/s; on the generated
//! 915k-triangle atrium, 0.17 against 2.1 M rays/s. The top-down sweep over 16 centroid bins
//! per axis is Wald's (2007) standard method.
//!
//! The result is deterministic and independent of the number of threads: ties are broken by
//! axis then bin, and every subtree writes a block of nodes whose place follows from its
//! primitive count alone (a full binary tree over `m` primitives has `2m - 1` nodes), so the two
//! halves of a large range can be built on two threads. Every leaf holds one primitive;
//! obvhs's converter collapses subtrees into CWBVH leaves of up to 3.

use obvhs::aabb::Aabb;
use obvhs::bvh2::Bvh2;
use obvhs::bvh2::node::Bvh2Node;

const BINS: usize = 16;

/// Ranges of at least this many primitives build their two halves in parallel.
const PARALLEL_MIN: usize = 16_384;

/// Parallel splits nest at most this deep (the call stack stays shallow whatever the tree).
const PARALLEL_DEPTH: u32 = 16;

/// The BVH2 over the given primitive bounds.
pub fn build(aabbs: &[Aabb]) -> Bvh2 {
    let n = aabbs.len();
    if n == 0 {
        return Bvh2::default();
    }
    let centres: Vec<_> = aabbs.iter().map(|a| a.center()).collect();
    let mut order: Vec<u32> = (0..n as u32).collect();
    let mut nodes = vec![Bvh2Node::default(); 2 * n - 1];
    let (root, block) = nodes.split_at_mut(1);
    let input = Input {
        aabbs,
        centres: &centres,
    };
    root[0] = input.subtree(&mut order, 0, block, 1, 0);
    Bvh2 {
        nodes,
        primitive_indices: order,
        ..Default::default()
    }
}

struct Input<'a> {
    aabbs: &'a [Aabb],
    centres: &'a [glam::Vec3A],
}

impl Input<'_> {
    /// Builds the subtree over `order` (the primitives at positions `base..`) and returns its
    /// root. Its other `2m - 2` nodes fill `block`, node `block_start` onward: the root's
    /// children, then the left child's block, then the right child's.
    fn subtree(
        &self,
        order: &mut [u32],
        base: usize,
        block: &mut [Bvh2Node],
        block_start: usize,
        depth: u32,
    ) -> Bvh2Node {
        if order.len() < PARALLEL_MIN || depth >= PARALLEL_DEPTH {
            return self.serial(order, base, block, block_start);
        }
        let (bounds, Some(mid)) = self.split(order) else {
            unreachable!("a range of {} primitives splits", order.len())
        };
        let (left, right) = order.split_at_mut(mid);
        let (pair, rest) = block.split_at_mut(2);
        let (left_block, right_block) = rest.split_at_mut(2 * mid - 2);
        let right_start = block_start + 2 + 2 * mid - 2;
        let (l, r) = rayon::join(
            || self.subtree(left, base, left_block, block_start + 2, depth + 1),
            || self.subtree(right, base + mid, right_block, right_start, depth + 1),
        );
        pair[0] = l;
        pair[1] = r;
        Bvh2Node::new(bounds, 0, block_start as u32)
    }

    /// [`Self::subtree`] on one thread, with an explicit stack (no recursion).
    fn serial(
        &self,
        order: &mut [u32],
        base: usize,
        block: &mut [Bvh2Node],
        block_start: usize,
    ) -> Bvh2Node {
        let mut root = Bvh2Node::default();
        // (range of `order`, the node's slot in `block` or None for the root, the local start
        // of the range's block).
        let mut stack = vec![(0, order.len(), None, 0)];
        while let Some((start, end, slot, first)) = stack.pop() {
            let (bounds, mid) = self.split(&mut order[start..end]);
            let node = match mid {
                None => Bvh2Node::new(bounds, 1, (base + start) as u32),
                Some(mid) => {
                    let right_first = first + 2 + 2 * mid - 2;
                    stack.push((start, start + mid, Some(first), first + 2));
                    stack.push((start + mid, end, Some(first + 1), right_first));
                    Bvh2Node::new(bounds, 0, (block_start + first) as u32)
                }
            };
            match slot {
                None => root = node,
                Some(i) => block[i] = node,
            }
        }
        root
    }

    /// The bounds of the primitives in `order` and, unless there is only one, where they split:
    /// `order` is partitioned so that the left side is `..mid`.
    fn split(&self, order: &mut [u32]) -> (Aabb, Option<usize>) {
        let (aabbs, centres) = (self.aabbs, self.centres);
        let mut bounds = Aabb::empty();
        let mut cbounds = Aabb::empty();
        for &i in order.iter() {
            bounds = bounds.union(&aabbs[i as usize]);
            cbounds.extend(centres[i as usize]);
        }
        let n = order.len();
        if n == 1 {
            return (bounds, None);
        }
        let extent = cbounds.diagonal();
        let bin_of = |i: u32, axis: usize| {
            let t = (centres[i as usize][axis] - cbounds.min[axis]) / extent[axis];
            ((t * BINS as f32) as usize).min(BINS - 1)
        };
        // Best (cost, axis, last bin of the left side).
        let mut best: Option<(f32, usize, usize)> = None;
        for axis in 0..3 {
            if extent[axis] <= 0.0 || extent[axis].is_nan() {
                continue;
            }
            let mut count = [0usize; BINS];
            let mut bin_bounds = [Aabb::empty(); BINS];
            for &i in order.iter() {
                let b = bin_of(i, axis);
                count[b] += 1;
                bin_bounds[b] = bin_bounds[b].union(&aabbs[i as usize]);
            }
            let mut right_cost = [0.0f32; BINS];
            let (mut acc, mut c) = (Aabb::empty(), 0usize);
            for b in (1..BINS).rev() {
                acc = acc.union(&bin_bounds[b]);
                c += count[b];
                right_cost[b] = if c > 0 {
                    acc.half_area() * c as f32
                } else {
                    0.0
                };
            }
            let (mut acc, mut c) = (Aabb::empty(), 0usize);
            for b in 0..BINS - 1 {
                acc = acc.union(&bin_bounds[b]);
                c += count[b];
                if c == 0 || c == n {
                    continue;
                }
                let cost = acc.half_area() * c as f32 + right_cost[b + 1];
                if best.is_none_or(|(bc, _, _)| cost < bc) {
                    best = Some((cost, axis, b));
                }
            }
        }
        let mid = match best {
            Some((_, axis, last)) => {
                let (mut l, mut r) = (0, n);
                while l < r {
                    if bin_of(order[l], axis) <= last {
                        l += 1;
                    } else {
                        r -= 1;
                        order.swap(l, r);
                    }
                }
                l
            }
            // All centres coincide: split the range in half.
            None => n / 2,
        };
        (bounds, Some(mid))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3A;

    fn key(b: &Bvh2) -> Vec<(Vec3A, Vec3A, u32, u32)> {
        b.nodes
            .iter()
            .map(|n| (n.aabb().min, n.aabb().max, n.prim_count, n.first_index))
            .collect()
    }

    #[test]
    fn the_tree_is_the_same_on_one_thread_and_two() {
        // Enough primitives for the parallel split, in clusters of very different sizes.
        let aabbs: Vec<Aabb> = (0..60_000u32)
            .map(|i| {
                let h = i.wrapping_mul(2_654_435_761);
                let p = Vec3A::new(
                    (h % 1000) as f32,
                    ((h >> 10) % 1000) as f32 * if i % 3 == 0 { 0.01 } else { 1.0 },
                    ((h >> 20) % 1000) as f32,
                );
                Aabb::new(p, p + Vec3A::splat(0.5 + (i % 7) as f32))
            })
            .collect();
        let pool = |n| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .unwrap()
        };
        let one = pool(1).install(|| build(&aabbs));
        let two = pool(2).install(|| build(&aabbs));
        assert_eq!(key(&one), key(&two));
        assert_eq!(one.primitive_indices, two.primitive_indices);
        assert_eq!(one.nodes.len(), 2 * aabbs.len() - 1);
        check(&one, &aabbs);
    }

    /// Every primitive sits in exactly one leaf, and every box holds its children's.
    fn check(bvh: &Bvh2, aabbs: &[Aabb]) {
        let mut seen = vec![0; aabbs.len()];
        let mut stack = vec![0usize];
        while let Some(n) = stack.pop() {
            let node = &bvh.nodes[n];
            if node.prim_count > 0 {
                let prim = bvh.primitive_indices[node.first_index as usize] as usize;
                seen[prim] += 1;
                let a = aabbs[prim];
                assert!(node.aabb().min.cmple(a.min).all() && node.aabb().max.cmpge(a.max).all());
            } else {
                for c in [node.first_index as usize, node.first_index as usize + 1] {
                    let (p, q) = (node.aabb(), bvh.nodes[c].aabb());
                    assert!(p.min.cmple(q.min).all() && p.max.cmpge(q.max).all());
                    stack.push(c);
                }
            }
        }
        assert!(seen.iter().all(|s| *s == 1));
    }

    #[test]
    fn every_primitive_is_in_exactly_one_leaf_and_bounds_nest() {
        let aabbs: Vec<Aabb> = (0..500)
            .map(|i| {
                let p = Vec3A::new((i % 7) as f32, (i % 11) as f32 * 0.5, (i / 77) as f32);
                Aabb::new(p, p + Vec3A::splat(0.3))
            })
            .chain(std::iter::repeat_n(Aabb::new(Vec3A::ZERO, Vec3A::ONE), 5))
            .collect();
        check(&build(&aabbs), &aabbs);
    }
}

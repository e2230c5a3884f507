//! A top-down builder of obvhs's compressed 8-wide BVH (CWBVH), straight from the primitives:
//! each node takes its range, splits it by the binned surface area heuristic
//! ([`binned_sah::split`]), then keeps splitting the child with the largest surface area until
//! it has eight children (Wald et al. 2008, the way Embree builds its BVH8). Ranges of up to
//! three primitives become leaves, the most a CWBVH leaf holds.
//!
//! Why not a binary tree collapsed afterwards (obvhs's `bvh2_to_cwbvh`, Ylitie et al. 2017):
//! the collapse is serial and wants one primitive per binary leaf, so the binary builder splits
//! every range down to single primitives and the collapse then walks twice as many nodes; on
//! the generated 1M-triangle atrium that was a quarter of a one-thread build and a third of a
//! two-thread one. Built directly, the tree costs no second pass, the subtrees of large nodes
//! are built on other threads, and rays traverse it at least as fast (the comparison with
//! Embree measures both, `docs/rays.md`).
//!
//! The layout is the collapse's: a node's internal children are consecutive nodes, its leaves'
//! primitives consecutive indices, and subtrees follow in depth-first order. It follows from the
//! splits alone, which do not depend on the threads, so the tree is the same on any number of
//! them. Children are in the order of their primitives; the CPU traversal orders them per ray.

use super::binned_sah::{self, Extent, PrimRef, half_area};
use glam::{Vec3, Vec3A};
use obvhs::aabb::Aabb;
use obvhs::cwbvh::CwBvh;
use obvhs::cwbvh::node::CwBvhNode;

/// The most primitives a CWBVH leaf holds (its count is 3 bits, in unary).
const LEAF_MAX: usize = 3;

/// Nodes with at least this many primitives build their children's subtrees in parallel.
const PARALLEL_MIN: usize = 16_384;

/// A child of a node being built: its range of the node's records and their extent.
#[derive(Clone, Copy)]
struct Child {
    start: usize,
    end: usize,
    extent: Extent,
}

impl Child {
    fn len(&self) -> usize {
        self.end - self.start
    }

    fn area(&self) -> f32 {
        half_area(self.extent.lo, self.extent.hi)
    }
}

/// A tree in the making: nodes and primitive indices, the subtree's root first.
#[derive(Default)]
struct Out {
    nodes: Vec<CwBvhNode>,
    primitives: Vec<u32>,
}

/// The CWBVH over the given primitive bounds.
pub fn build(aabbs: &[Aabb]) -> CwBvh {
    if aabbs.is_empty() {
        return CwBvh::default();
    }
    let mut refs = PrimRef::of(aabbs);
    let extent = Extent::of(&refs);
    let mut out = Out {
        nodes: Vec::with_capacity(aabbs.len() / 3),
        primitives: Vec::with_capacity(aabbs.len()),
    };
    out.nodes.push(CwBvhNode::default());
    node(&mut refs, extent, 0, &mut out);
    CwBvh {
        nodes: out.nodes,
        primitive_indices: out.primitives,
        total_aabb: extent.aabb(),
        exact_node_aabbs: None,
        uses_spatial_splits: false,
    }
}

/// Splits a node's range into up to eight children: ranges of more than [`LEAF_MAX`] first,
/// then, while slots are free, small ones (tighter boxes for free); each time the child with
/// the largest area, the first of equals. Returns them in the order of their ranges.
fn children(refs: &mut [PrimRef], extent: Extent) -> Vec<Child> {
    let mut kids = vec![Child {
        start: 0,
        end: refs.len(),
        extent,
    }];
    while kids.len() < 8 {
        let pick = |min_len: usize| {
            kids.iter()
                .enumerate()
                .filter(|(_, c)| c.len() >= min_len)
                .fold(None, |best: Option<(usize, f32)>, (i, c)| match best {
                    Some((_, a)) if a >= c.area() => best,
                    _ => Some((i, c.area())),
                })
                .map(|(i, _)| i)
        };
        let Some(i) = pick(LEAF_MAX + 1).or_else(|| pick(2)) else {
            break;
        };
        let c = kids[i];
        let (mid, le, re) = binned_sah::split(&mut refs[c.start..c.end], &c.extent)
            .expect("a range of two or more primitives splits");
        kids[i] = Child {
            start: c.start,
            end: c.start + mid,
            extent: le,
        };
        kids.push(Child {
            start: c.start + mid,
            end: c.end,
            extent: re,
        });
    }
    kids.sort_by_key(|c| c.start);
    kids
}

/// Builds the node over `refs` into `out.nodes[slot]`, its subtree appended to `out`.
fn node(refs: &mut [PrimRef], extent: Extent, slot: usize, out: &mut Out) {
    let kids = children(refs, extent);
    let inner = kids.iter().filter(|c| c.len() > LEAF_MAX).count();
    let mut n = encode(&extent, &kids);
    n.child_base_idx = out.nodes.len() as u32;
    n.primitive_base_idx = out.primitives.len() as u32;
    for c in kids.iter().filter(|c| c.len() <= LEAF_MAX) {
        out.primitives
            .extend(refs[c.start..c.end].iter().map(PrimRef::index));
    }
    out.nodes[slot] = n;
    let first = out.nodes.len();
    out.nodes.resize(first + inner, CwBvhNode::default());
    let mut inner_kids = Vec::with_capacity(inner);
    let mut rest = &mut *refs;
    let mut taken = 0;
    for c in &kids {
        let (_, tail) = rest.split_at_mut(c.start - taken);
        let (mine, tail) = tail.split_at_mut(c.len());
        rest = tail;
        taken = c.end;
        if c.len() > LEAF_MAX {
            inner_kids.push((mine, c.extent));
        }
    }
    if refs_len(&inner_kids) >= PARALLEL_MIN && inner_kids.len() > 1 {
        use rayon::prelude::*;
        let subtrees: Vec<Out> = inner_kids
            .into_par_iter()
            .map(|(r, e)| {
                let mut sub = Out::default();
                sub.nodes.push(CwBvhNode::default());
                node(r, e, 0, &mut sub);
                sub
            })
            .collect();
        for (k, sub) in subtrees.into_iter().enumerate() {
            splice(out, first + k, sub);
        }
    } else {
        for (k, (r, e)) in inner_kids.into_iter().enumerate() {
            node(r, e, first + k, out);
        }
    }
}

fn refs_len(kids: &[(&mut [PrimRef], Extent)]) -> usize {
    kids.iter().map(|(r, _)| r.len()).sum()
}

/// Appends a subtree built on its own (its root at 0) as if it had been built in place, its
/// root going to `slot`: the same nodes at the same indices as a serial build.
fn splice(out: &mut Out, slot: usize, sub: Out) {
    // Local node j >= 1 lands at `offset + j - 1`; the root is never a child.
    let offset = out.nodes.len() as u32;
    let prim_offset = out.primitives.len() as u32;
    let moved = |mut n: CwBvhNode| {
        n.child_base_idx = n.child_base_idx + offset - 1;
        n.primitive_base_idx += prim_offset;
        n
    };
    let mut nodes = sub.nodes.into_iter();
    out.nodes[slot] = moved(nodes.next().expect("a subtree has a root"));
    out.nodes.extend(nodes.map(moved));
    out.primitives.extend(sub.primitives);
}

/// A node's box and its children's, quantized (everything but the two base indices). A child's
/// quantized box holds its exact one: the planes are rounded outward and checked.
fn encode(extent: &Extent, kids: &[Child]) -> CwBvhNode {
    let lo = Vec3A::from_vec4(extent.lo);
    let size = Vec3A::from_vec4(extent.hi) - lo;
    // The smallest power of two per axis with 255 steps covering the box.
    let step = |x: f32| (x.max(1e-20) / 255.0).log2().ceil().exp2();
    let e = Vec3A::new(step(size.x), step(size.y), step(size.z));
    let mut n = CwBvhNode {
        p: Vec3::from(lo),
        e: [
            (e.x.to_bits() >> 23) as u8,
            (e.y.to_bits() >> 23) as u8,
            (e.z.to_bits() >> 23) as u8,
        ],
        ..CwBvhNode::default()
    };
    let q_lo = |x: f32, p: f32, e: f32| {
        let mut q = ((x - p) / e).floor().clamp(0.0, 255.0);
        while q > 0.0 && p + q * e > x {
            q -= 1.0;
        }
        q as u8
    };
    let q_hi = |x: f32, p: f32, e: f32| {
        let mut q = ((x - p) / e).ceil().clamp(0.0, 255.0);
        while q < 255.0 && p + q * e < x {
            q += 1.0;
        }
        q as u8
    };
    let mut leaf_offset = 0u8;
    let mut inner = 0u8;
    for (i, c) in kids.iter().enumerate() {
        let (clo, chi) = (c.extent.lo, c.extent.hi);
        n.child_min_x[i] = q_lo(clo.x, lo.x, e.x);
        n.child_min_y[i] = q_lo(clo.y, lo.y, e.y);
        n.child_min_z[i] = q_lo(clo.z, lo.z, e.z);
        n.child_max_x[i] = q_hi(chi.x, lo.x, e.x);
        n.child_max_y[i] = q_hi(chi.y, lo.y, e.y);
        n.child_max_z[i] = q_hi(chi.z, lo.z, e.z);
        if c.len() > LEAF_MAX {
            // Internal: 001 and the slot plus 24, as obvhs writes it.
            n.imask |= 1 << i;
            n.child_meta[i] = 0b0010_0000 | (24 + i as u8);
            inner += 1;
        } else {
            // Leaf: the count in unary in the top 3 bits, the first primitive's offset below.
            let unary = [0, 0b0010_0000, 0b0110_0000, 0b1110_0000][c.len()];
            n.child_meta[i] = unary | leaf_offset;
            leaf_offset += c.len() as u8;
        }
    }
    debug_assert!(inner as usize <= kids.len() && leaf_offset <= 24);
    n
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3A;

    fn soup(n: u32) -> Vec<[Vec3A; 3]> {
        (0..n)
            .map(|i| {
                let h = i.wrapping_mul(2_654_435_761);
                let p = Vec3A::new(
                    (h % 997) as f32 * 0.1,
                    ((h >> 10) % 991) as f32 * if i % 3 == 0 { 0.001 } else { 0.1 },
                    ((h >> 20) % 983) as f32 * 0.1,
                );
                let s = 0.05 + (i % 5) as f32 * 0.2;
                [
                    p,
                    p + Vec3A::new(s, 0.0, 0.0),
                    p + Vec3A::new(0.0, s, s * 0.5),
                ]
            })
            .collect()
    }

    fn aabbs(tris: &[[Vec3A; 3]]) -> Vec<Aabb> {
        tris.iter()
            .map(|t| Aabb::new(t[0].min(t[1]).min(t[2]), t[0].max(t[1]).max(t[2])))
            .collect()
    }

    /// Every primitive in exactly one leaf, every quantized child box holding its subtree's
    /// primitives, leaves of 1 to 3.
    fn check(bvh: &CwBvh, boxes: &[Aabb]) {
        let mut seen = vec![0u32; boxes.len()];
        let mut stack = vec![(0usize, bvh.total_aabb)];
        while let Some((n, outer)) = stack.pop() {
            let node = &bvh.nodes[n];
            let e = |k: usize| f32::from_bits((node.e[k] as u32) << 23);
            let p = Vec3A::from(node.p);
            for i in 0..8 {
                let meta = node.child_meta[i];
                if meta == 0 {
                    continue;
                }
                let lo = p + Vec3A::new(
                    node.child_min_x[i] as f32 * e(0),
                    node.child_min_y[i] as f32 * e(1),
                    node.child_min_z[i] as f32 * e(2),
                );
                let hi = p + Vec3A::new(
                    node.child_max_x[i] as f32 * e(0),
                    node.child_max_y[i] as f32 * e(1),
                    node.child_max_z[i] as f32 * e(2),
                );
                let holds = |a: &Aabb| lo.cmple(a.min).all() && hi.cmpge(a.max).all();
                assert!(outer.min.cmple(outer.max).all());
                if node.imask & (1 << i) != 0 {
                    let rank = (node.imask & ((1u8 << i) - 1)).count_ones();
                    stack.push(((node.child_base_idx + rank) as usize, Aabb::new(lo, hi)));
                } else {
                    let count = (meta >> 5).count_ones();
                    assert!((1..=3).contains(&count));
                    let first = node.primitive_base_idx + (meta & 31) as u32;
                    for k in first..first + count {
                        let prim = bvh.primitive_indices[k as usize] as usize;
                        seen[prim] += 1;
                        assert!(holds(&boxes[prim]), "leaf box holds primitive {prim}");
                    }
                }
            }
        }
        assert!(seen.iter().all(|s| *s == 1), "each primitive once");
    }

    fn pool(n: usize) -> rayon::ThreadPool {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap()
    }

    #[test]
    fn the_tree_holds_every_primitive_once_and_is_the_same_on_one_thread_and_two() {
        let tris = soup(60_000);
        let boxes = aabbs(&tris);
        let one = pool(1).install(|| build(&boxes));
        let two = pool(2).install(|| build(&boxes));
        assert_eq!(one, two);
        check(&one, &boxes);
        for n in [1, 2, 3, 4, 9, 25] {
            check(&build(&boxes[..n]), &boxes[..n]);
        }
        let same = vec![Aabb::new(Vec3A::ZERO, Vec3A::ONE); 40];
        check(&build(&same), &same);
        assert!(build(&[]).nodes.is_empty());
    }
}

//! The cost-optimal collapse of a binary BVH into 8-wide nodes (Ylitie, Karras and Laine 2017,
//! "Efficient incoherent ray traversal on GPUs through compressed wide BVHs", section 4.1),
//! with a cost model for this CPU kernel.
//!
//! Why our own collapse rather than obvhs's `bvh2_to_cwbvh`: obvhs prices a leaf by its
//! triangles (0.3 of a node test each, the GPU's cost, where a thread tests one triangle after
//! another) and encodes at most three. Here a leaf's triangles are tested four lanes at once
//! ([`super::float8::LeafTriangles`]), so a leaf of four costs what a leaf of one does. Priced
//! so, the collapse fills leaves (about three triangles each instead of two) and spends the
//! freed child slots on subtrees, so rays visit fewer nodes. It is also parallel (the cost
//! table of the two halves of a large subtree is filled on two threads), where obvhs's was a
//! fifth of the build of a million triangles on one.
//!
//! The dynamic program: for each binary node `n` and `i` in 1..=8, `cost[n][i]` is the least
//! cost of `n`'s subtree when it may take `i` child slots of a wide node: either one slot (a
//! leaf of its triangles, or a wide node of its own), or its slots shared between its two
//! children. Costs are surface-area weighted: a wide node costs its area, a leaf its area times
//! `LEAF_COST`. The tree is then read off the decisions from the root, top down. The result
//! depends only on the binary tree (ties go to the first option), not on the threads.

use super::float8::{LEAF, LeafTriangles, Node8, PreparedTriangle, WORDS, leaf_range, write_leaf};
use glam::Vec3;
use obvhs::bvh2::Bvh2;
use obvhs::bvh2::node::Bvh2Node;

/// The most triangles a leaf holds: one four-wide test.
pub const MAX_LEAF: usize = 4;

/// The most primitives a leaf of the binary tree holds when it is built for this collapse
/// ([`super::binned_sah::build_with_leaves`]): splitting a range of three into leaves of their
/// own almost never pays (see that module).
pub const BINARY_LEAF: usize = 3;

/// A leaf's cost per unit of area, against a wide node's 1: a four-wide triangle test against
/// an eight-wide box test. Measured on `cornell_box.glb` and the 100k atrium (`docs/rays.md`).
const LEAF_COST: f32 = 1.0;

/// The first levels of the binary tree fill their two halves' costs on two threads, as many
/// levels as leave subtrees of about [`PARALLEL_NODES`] nodes (at most [`PARALLEL_DEPTH`]).
/// Measured on two threads (`docs/rays.md`): `cornell_box.glb`'s build, which filled on one
/// thread before, 1.39 to 1.23 ms.
const PARALLEL_DEPTH: u32 = 10;
const PARALLEL_NODES: usize = 2048;

/// The leaves' words are written in tasks of this many leaves, handed out while the tree is
/// read off (on one thread, after it). Measured on two threads against writing them all after
/// the reading-off (`docs/rays.md`, builds alternating): `cornell_box.glb` 1.07 to 1.03 ms,
/// the 100k atrium 31.1 to 28.7 ms, the 1M atrium 282 to 260 ms; one thread the same within
/// the noise. Tasks of 64 leaves: the 100k atrium 29.9 ms.
const LEAVES_PER_TASK: usize = 256;

/// What a binary node decided, kept for reading the tree off (9 bytes a node).
#[derive(Clone, Copy, Default)]
struct Entry {
    /// With `i` slots (index `i - 1`). With one: 0 a leaf, 1 a wide node of its own. With
    /// more: 0 to take one slot fewer, else the slots given to the left child (the right
    /// takes the rest). A binary leaf's are all 0: a leaf, in one slot.
    decision: [u8; 8],
    /// The slots its left child takes when it is a wide node of its own.
    wide_split: u8,
}

/// A subtree's costs with 1..=8 slots and its triangle count, handed up to its parent.
#[derive(Clone, Copy)]
struct Costs {
    cost: [f32; 8],
    count: u32,
}

/// The wide nodes (root first) and, for each leaf-order triangle, the binary tree's primitive
/// (an index into `bvh2.primitive_indices`).
pub struct Collapsed {
    pub nodes: Vec<Node8>,
    pub primitives: Vec<u32>,
    /// The leaves' references in the order of their primitives (each leaf's follow the one
    /// before's).
    pub leaves: Vec<u32>,
    /// Levels of wide nodes (0 for an empty tree).
    pub depth: usize,
}

/// The CPU's tree: float nodes and their leaves' triangles.
pub struct WideTree {
    pub nodes: Vec<Node8>,
    pub leaves: LeafTriangles,
    /// Levels of wide nodes, counted as the tree was read off (walking it again to find them
    /// was serial work at the end of each build: 0.23 ms of the 100k atrium's, 2.1 ms of the
    /// 1M atrium's).
    pub depth: usize,
}

impl WideTree {
    /// Collapses `bvh2` (leaves of one primitive; `primitive_indices` are the scene's
    /// triangle indices) over the triangles `triangle` gives for a scene index. An empty tree
    /// gives no nodes.
    pub fn new(bvh2: &Bvh2, triangle: impl Fn(u32) -> PreparedTriangle + Sync) -> WideTree {
        let prims = bvh2.primitive_indices.len();
        // Three words more, so that a column's four-lane load from the last leaf stays inside.
        let mut words = vec![0.0; WORDS * prims + 3];
        let mut normals = vec![Vec3::ZERO; prims];
        // Each leaf's words and normals, in leaf order: consecutive, so the leaves are written
        // straight from the scene's triangles, in tasks handed out as the reading-off (serial)
        // reaches them, which the other threads take up meanwhile.
        let c = rayon::scope(|scope| {
            let mut writer = LeafWriter {
                scope,
                // On one thread a task would only wait for the reading-off to end.
                per_task: if rayon::current_num_threads() > 1 {
                    LEAVES_PER_TASK
                } else {
                    usize::MAX
                },
                words: &mut words[..WORDS * prims],
                normals: &mut normals,
                handed: 0,
                bvh2,
                triangle: &triangle,
            };
            let c = collapse_with(bvh2, &mut writer);
            writer.finish(&c);
            c
        });
        WideTree {
            nodes: c.nodes,
            leaves: LeafTriangles { words, normals },
            depth: c.depth,
        }
    }

    /// Every triangle as a row, in the scene's order.
    pub fn triangles(&self) -> Vec<PreparedTriangle> {
        let mut out = vec![None; self.leaves.words.len() / WORDS];
        for n in &self.nodes {
            for &r in n.child.iter().filter(|&&r| r & LEAF != 0) {
                for lane in 0..leaf_range(r).len() {
                    let t = self.leaves.triangle(r, lane);
                    out[t.original as usize] = Some(t);
                }
            }
        }
        out.into_iter()
            .map(|t| t.expect("every triangle is in a leaf"))
            .collect()
    }
}

/// Told of each leaf as the reading-off appends it.
trait LeafSink {
    fn leaf_added(&mut self, out: &Collapsed);
}

impl LeafSink for () {
    fn leaf_added(&mut self, _: &Collapsed) {}
}

/// Hands the leaves' words out to tasks on `scope`, [`LEAVES_PER_TASK`] leaves at a time, each
/// task with its own part of the words and normals (the leaves' primitives are consecutive,
/// in leaf order).
struct LeafWriter<'s, 'w, F> {
    scope: &'s rayon::Scope<'w>,
    per_task: usize,
    words: &'w mut [f32],
    normals: &'w mut [Vec3],
    /// Leaves handed out so far.
    handed: usize,
    bvh2: &'w Bvh2,
    triangle: &'w F,
}

impl<'w, F: Fn(u32) -> PreparedTriangle + Sync> LeafWriter<'_, 'w, F> {
    /// The leaves not yet handed out, where their primitives start, and their words and
    /// normals (split off the front of what is left).
    #[allow(clippy::type_complexity)]
    fn take<'c>(
        &mut self,
        out: &'c Collapsed,
    ) -> (&'c [u32], usize, &'w mut [f32], &'w mut [Vec3]) {
        let leaves = &out.leaves[self.handed..];
        self.handed = out.leaves.len();
        let (start, end) = match (leaves.first(), leaves.last()) {
            (Some(&first), Some(&last)) => (leaf_range(first).start, leaf_range(last).end),
            _ => (0, 0),
        };
        let (words, rest) = std::mem::take(&mut self.words).split_at_mut(WORDS * (end - start));
        self.words = rest;
        let (normals, rest) = std::mem::take(&mut self.normals).split_at_mut(end - start);
        self.normals = rest;
        (leaves, start, words, normals)
    }

    /// Writes the leaves left over, here.
    fn finish(mut self, out: &Collapsed) {
        let (leaves, start, words, normals) = self.take(out);
        let primitives = &out.primitives[start..];
        write_leaves(
            leaves,
            primitives,
            start,
            words,
            normals,
            self.bvh2,
            self.triangle,
        );
    }
}

impl<F: Fn(u32) -> PreparedTriangle + Sync> LeafSink for LeafWriter<'_, '_, F> {
    /// Hands the leaves not yet handed out to a task, once there are enough of them.
    fn leaf_added(&mut self, out: &Collapsed) {
        if out.leaves.len() - self.handed < self.per_task {
            return;
        }
        let (leaves, start, words, normals) = self.take(out);
        // Copied: the reading-off goes on appending to `out`.
        let leaves = leaves.to_vec();
        let primitives = out.primitives[start..].to_vec();
        let (bvh2, triangle) = (self.bvh2, self.triangle);
        self.scope.spawn(move |_| {
            write_leaves(&leaves, &primitives, start, words, normals, bvh2, triangle)
        });
    }
}

/// Writes `leaves` (consecutive, their primitives from `start` on in `primitives`) into their
/// words and normals.
fn write_leaves(
    leaves: &[u32],
    primitives: &[u32],
    start: usize,
    mut words: &mut [f32],
    mut normals: &mut [Vec3],
    bvh2: &Bvh2,
    triangle: &(impl Fn(u32) -> PreparedTriangle + Sync),
) {
    for &r in leaves {
        let range = leaf_range(r);
        let len = range.len();
        let (leaf, tail) = std::mem::take(&mut words).split_at_mut(WORDS * len);
        let (leaf_normals, tail_normals) = std::mem::take(&mut normals).split_at_mut(len);
        (words, normals) = (tail, tail_normals);
        write_leaf(
            leaf,
            leaf_normals,
            primitives[range.start - start..range.end - start]
                .iter()
                .map(|&p| triangle(bvh2.primitive_indices[p as usize])),
        );
    }
}

/// Collapses `bvh2`, whose leaves each hold one primitive (as [`super::binned_sah`] builds
/// them). Child boxes are the binary nodes' boxes.
pub fn collapse(bvh2: &Bvh2) -> Collapsed {
    collapse_with(bvh2, &mut ())
}

/// [`collapse`], telling `sink` of each leaf as it is appended.
fn collapse_with(bvh2: &Bvh2, sink: &mut impl LeafSink) -> Collapsed {
    let n = bvh2.nodes.len();
    if n == 0 {
        return Collapsed {
            nodes: vec![],
            primitives: vec![],
            leaves: vec![],
            depth: 0,
        };
    }
    let mut table = vec![Entry::default(); n];
    let shared = Shared(table.as_mut_ptr());
    // As many parallel levels as leave subtrees of about PARALLEL_NODES nodes each.
    let levels = (n / PARALLEL_NODES).max(1).ilog2() + u32::from(n >= PARALLEL_NODES);
    let first_depth = PARALLEL_DEPTH.saturating_sub(levels);
    fill(&bvh2.nodes, 0, first_depth, &shared);
    let prims = bvh2.primitive_indices.len();
    let mut out = Collapsed {
        // About a node for every 4 triangles and a leaf for every 3 (`docs/rays.md`).
        nodes: Vec::with_capacity(prims / 4 + 1),
        primitives: Vec::with_capacity(prims),
        leaves: Vec::with_capacity(prims / 2 + 1),
        depth: 1,
    };
    let root = &bvh2.nodes[0];
    if table[0].decision[0] == 0 {
        // The whole scene is one leaf: a root node with that leaf in one slot.
        let mut node = Node8::EMPTY;
        set_slot(&mut node, 0, root, leaf(bvh2, 0, &mut out));
        sink.leaf_added(&out);
        out.nodes.push(node);
    } else {
        emit(bvh2, &table, 0, 1, &mut out, sink);
    }
    out
}

/// The cost table, written by several threads, each in its own subtree's entries.
struct Shared(*mut Entry);
// SAFETY: a `Bvh2` is a tree (every node but the root is the child of exactly one node), so
// `fill` writes each entry once, from the one task that owns its subtree.
unsafe impl Sync for Shared {}

/// Fills the entries of `n`'s subtree (`n` at `depth` below the root); returns `n`'s costs.
fn fill(nodes: &[Bvh2Node], n: usize, depth: u32, table: &Shared) -> Costs {
    let node = &nodes[n];
    let area = node.aabb().half_area();
    let mut e = Entry::default();
    assert!(
        node.prim_count as usize <= MAX_LEAF,
        "binary leaves hold at most {MAX_LEAF} primitives (node {n}: {})",
        node.prim_count
    );
    let mut c = Costs {
        cost: [area * LEAF_COST; 8],
        count: node.prim_count,
    };
    if node.prim_count == 0 {
        let (l, r) = (node.first_index as usize, node.first_index as usize + 1);
        let (a, b) = if depth < PARALLEL_DEPTH {
            rayon::join(
                || fill(nodes, l, depth + 1, table),
                || fill(nodes, r, depth + 1, table),
            )
        } else {
            (
                fill(nodes, l, depth + 1, table),
                fill(nodes, r, depth + 1, table),
            )
        };
        c.count = a.count + b.count;
        let mut best = [f32::INFINITY; 8];
        let mut split = [0u8; 8];
        for j in 2..=8 {
            for k in 1..j {
                let c = a.cost[k - 1] + b.cost[j - k - 1];
                if c < best[j - 1] {
                    best[j - 1] = c;
                    split[j - 1] = k as u8;
                }
            }
        }
        let as_leaf = if c.count as usize <= MAX_LEAF {
            area * LEAF_COST
        } else {
            f32::INFINITY
        };
        let as_node = area + best[7];
        e.wide_split = split[7];
        (c.cost[0], e.decision[0]) = if as_leaf <= as_node {
            (as_leaf, 0)
        } else {
            (as_node, 1)
        };
        for i in 2..=8 {
            (c.cost[i - 1], e.decision[i - 1]) = if c.cost[i - 2] <= best[i - 1] {
                (c.cost[i - 2], 0)
            } else {
                (best[i - 1], split[i - 1])
            };
        }
    }
    // SAFETY: `n` is in this task's subtree, and `table` has an entry for every node.
    unsafe { *table.0.add(n) = e };
    c
}

/// Writes wide node for binary node `n` (which decided to be one) and those below it; returns
/// its index.
fn emit(
    bvh2: &Bvh2,
    table: &[Entry],
    n: usize,
    level: usize,
    out: &mut Collapsed,
    sink: &mut impl LeafSink,
) -> u32 {
    let index = out.nodes.len() as u32;
    out.depth = out.depth.max(level);
    out.nodes.push(Node8::EMPTY);
    let node = &bvh2.nodes[n];
    let mut slots = Slots::default();
    let (l, r) = (node.first_index as usize, node.first_index as usize + 1);
    // The node's 8 slots, shared by its two children as it decided.
    let k = table[n].wide_split as usize;
    gather(bvh2, table, l, k, &mut slots);
    gather(bvh2, table, r, 8 - k, &mut slots);
    let mut flat = Node8::EMPTY;
    for (s, &child) in slots.nodes[..slots.len].iter().enumerate() {
        let c = &bvh2.nodes[child];
        let reference = if table[child].decision[0] == 0 {
            let reference = leaf(bvh2, child, out);
            sink.leaf_added(out);
            reference
        } else {
            emit(bvh2, table, child, level + 1, out, sink)
        };
        set_slot(&mut flat, s, c, reference);
    }
    out.nodes[index as usize] = flat;
    index
}

/// The binary nodes that fill (at most) `slots` slots for `n`'s subtree, as it decided: each
/// becomes a leaf or a wide node, one slot each.
fn gather(bvh2: &Bvh2, table: &[Entry], n: usize, slots: usize, out: &mut Slots) {
    // Taking a slot fewer goes down to one slot at most (always, for a binary leaf).
    let mut i = slots;
    while i > 1 && table[n].decision[i - 1] == 0 {
        i -= 1;
    }
    if i == 1 {
        out.nodes[out.len] = n;
        out.len += 1;
        return;
    }
    let k = table[n].decision[i - 1] as usize;
    let first = bvh2.nodes[n].first_index as usize;
    gather(bvh2, table, first, k, out);
    gather(bvh2, table, first + 1, i - k, out);
}

/// Appends the primitives under binary node `n` (at most [`MAX_LEAF`]) as a leaf; returns its
/// reference.
fn leaf(bvh2: &Bvh2, n: usize, out: &mut Collapsed) -> u32 {
    /// The primitives under `m`, left child first (at most three levels for four primitives).
    fn below(bvh2: &Bvh2, m: usize, primitives: &mut Vec<u32>) {
        let node = &bvh2.nodes[m];
        if node.prim_count != 0 {
            let start = node.first_index as usize;
            primitives.extend((start..start + node.prim_count as usize).map(|p| p as u32));
        } else {
            below(bvh2, node.first_index as usize, primitives);
            below(bvh2, node.first_index as usize + 1, primitives);
        }
    }
    let first = out.primitives.len() as u32;
    below(bvh2, n, &mut out.primitives);
    let count = out.primitives.len() as u32 - first;
    debug_assert!((1..=MAX_LEAF as u32).contains(&count));
    let reference = LEAF | (first << 2) | (count - 1);
    out.leaves.push(reference);
    reference
}

/// The binary nodes that fill a wide node's slots, in slot order.
#[derive(Default)]
struct Slots {
    nodes: [usize; 8],
    len: usize,
}

/// Puts binary node `c`'s box and `reference` into slot `s`.
fn set_slot(node: &mut Node8, s: usize, c: &Bvh2Node, reference: u32) {
    for axis in 0..3 {
        node.planes[2 * axis][s] = c.aabb.min[axis];
        node.planes[2 * axis + 1][s] = c.aabb.max[axis];
    }
    node.child[s] = reference;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bvh::binned_sah;
    use glam::Vec3A;
    use obvhs::aabb::Aabb;

    fn boxes(n: u32) -> Vec<Aabb> {
        (0..n)
            .map(|i| {
                let h = i.wrapping_mul(2_654_435_761);
                let p = Vec3A::new(
                    (h % 997) as f32 * 0.1,
                    ((h >> 10) % 991) as f32 * if i % 3 == 0 { 0.001 } else { 0.1 },
                    ((h >> 20) % 983) as f32 * 0.1,
                );
                Aabb::new(p, p + Vec3A::splat(0.05 + (i % 5) as f32 * 0.1))
            })
            .collect()
    }

    /// Every primitive in exactly one leaf of 1 to 4; every slot's box holds all the boxes
    /// below it; the root first, every node reached once. Returns the leaves' sizes.
    fn check(c: &Collapsed, bvh2: &Bvh2, aabbs: &[Aabb]) -> Vec<usize> {
        let mut seen = vec![0; aabbs.len()];
        let mut reached = vec![0; c.nodes.len()];
        let mut sizes = vec![];
        // (node, the box its parent's slot gives it)
        let mut stack = vec![(0usize, None::<(Vec3A, Vec3A)>)];
        while let Some((n, outer)) = stack.pop() {
            reached[n] += 1;
            let node = &c.nodes[n];
            for s in 0..8 {
                let lo = Vec3A::new(node.planes[0][s], node.planes[2][s], node.planes[4][s]);
                let hi = Vec3A::new(node.planes[1][s], node.planes[3][s], node.planes[5][s]);
                if lo.x == f32::INFINITY {
                    assert_eq!(hi.x, f32::NEG_INFINITY, "an empty slot is inverted");
                    continue;
                }
                if let Some((olo, ohi)) = outer {
                    assert!(
                        olo.cmple(lo).all() && ohi.cmpge(hi).all(),
                        "node {n} slot {s}"
                    );
                }
                let r = node.child[s];
                if r & LEAF != 0 {
                    let range = leaf_range(r);
                    sizes.push(range.len());
                    assert!((1..=MAX_LEAF).contains(&range.len()));
                    for &p in &c.primitives[range] {
                        let prim = bvh2.primitive_indices[p as usize] as usize;
                        seen[prim] += 1;
                        let a = aabbs[prim];
                        assert!(lo.cmple(a.min).all() && hi.cmpge(a.max).all());
                    }
                } else {
                    assert!(r as usize > n, "children follow their parent");
                    stack.push((r as usize, Some((lo, hi))));
                }
            }
        }
        assert!(seen.iter().all(|&s| s == 1), "every primitive once");
        assert!(reached.iter().all(|&r| r == 1), "every node once");
        assert_eq!(c.primitives.len(), aabbs.len());
        sizes
    }

    #[test]
    fn every_primitive_in_one_leaf_and_boxes_nest() {
        for n in [1, 2, 3, 4, 5, 9, 33, 1000, 20_000] {
            let aabbs = boxes(n);
            let bvh2 = binned_sah::build(&aabbs);
            let c = collapse(&bvh2);
            let sizes = check(&c, &bvh2, &aabbs);
            if n <= MAX_LEAF as u32 {
                assert_eq!(
                    (c.nodes.len(), sizes.len()),
                    (1, 1),
                    "{n}: one leaf at the root"
                );
            }
        }
        let empty = collapse(&Bvh2::default());
        assert!(empty.nodes.is_empty() && empty.primitives.is_empty());
    }

    /// A wall tiled into small quads (two triangles each, as levels are made): priced for a
    /// four-wide leaf test, leaves fill up and nodes are fewer than obvhs's collapse of the
    /// same tree makes (priced per triangle, at most three a leaf).
    #[test]
    fn leaves_fill_up_on_tiled_walls() {
        let aabbs: Vec<Aabb> = (0..200 * 100)
            .flat_map(|i| {
                let p = Vec3A::new((i % 200) as f32 * 0.05, (i / 200) as f32 * 0.05, 0.0);
                let quad = Aabb::new(p, p + Vec3A::new(0.05, 0.05, 0.0));
                [quad, quad]
            })
            .collect();
        let bvh2 = binned_sah::build(&aabbs);
        let ours = collapse(&bvh2);
        let sizes = check(&ours, &bvh2, &aabbs);
        let theirs = obvhs::cwbvh::bvh2_to_cwbvh::bvh2_to_cwbvh(&bvh2, 3, true, false);
        let their_leaves: usize = theirs
            .nodes
            .iter()
            .map(|n| {
                (0..8)
                    .filter(|&i| n.child_meta[i] != 0 && n.imask & (1 << i) == 0)
                    .count()
            })
            .sum();
        let mean = aabbs.len() as f64 / sizes.len() as f64;
        let their_mean = aabbs.len() as f64 / their_leaves as f64;
        assert!(
            mean > 3.0 && mean > 1.3 * their_mean,
            "{mean} against {their_mean}"
        );
        assert!(
            ours.nodes.len() < theirs.nodes.len(),
            "{} nodes against {}",
            ours.nodes.len(),
            theirs.nodes.len()
        );
    }

    /// The binary tree over `tris`, as the bake builds it, and each triangle as the traversal
    /// holds it (by its index).
    fn triangle_tree(tris: &[[Vec3A; 3]]) -> (Bvh2, impl Fn(u32) -> PreparedTriangle + Sync) {
        let aabbs: Vec<Aabb> = tris
            .iter()
            .map(|t| Aabb::new(t[0].min(t[1]).min(t[2]), t[0].max(t[1]).max(t[2])))
            .collect();
        let bvh2 = binned_sah::build_with_leaves_of(aabbs.len(), |i| aabbs[i], BINARY_LEAF);
        let tris = tris.to_vec();
        (bvh2, move |i: u32| {
            let [a, b, c] = tris[i as usize];
            PreparedTriangle::new(a, b, c, i)
        })
    }

    /// The normals stored at the build are, bit for bit, those a hit computes from its leaf's
    /// words (unit length, zero for a degenerate triangle), lane by lane in every leaf.
    #[test]
    fn stored_normals_are_the_words_normals() {
        let tris: Vec<[Vec3A; 3]> = (0..5_000u32)
            .map(|i| {
                let h = i.wrapping_mul(2_654_435_761);
                let p = Vec3A::new((h % 997) as f32, ((h >> 10) % 991) as f32, (i % 83) as f32);
                let a = p + Vec3A::new(0.3, (i % 7) as f32 * 0.1, 0.05);
                // Every tenth is degenerate: its third vertex on the line of the first two.
                let b = if i % 10 == 0 {
                    p + (a - p) * 2.0
                } else {
                    p + Vec3A::new(0.02, 0.4, 0.1)
                };
                [p, a, b]
            })
            .collect();
        let (bvh2, triangle) = triangle_tree(&tris);
        let wide = WideTree::new(&bvh2, triangle);
        let (mut lanes, mut zero) = (0, 0);
        for n in &wide.nodes {
            for &r in n.child.iter().filter(|&&r| r & LEAF != 0) {
                for lane in 0..leaf_range(r).len() {
                    let (stored, computed) = (
                        wide.leaves.normal(r, lane),
                        wide.leaves.normal_from_words(r, lane),
                    );
                    assert_eq!(
                        stored.to_array().map(f32::to_bits),
                        computed.to_array().map(f32::to_bits)
                    );
                    if stored == Vec3::ZERO {
                        zero += 1;
                    } else {
                        assert!((stored.length() - 1.0).abs() < 1e-6, "{stored}");
                    }
                    lanes += 1;
                }
            }
        }
        assert_eq!((lanes, zero), (5_000, 500));
    }

    /// The leaves' words, written by tasks handed out during the reading-off, are bit for bit
    /// those of writing every leaf in order after it, on one thread and on two, for trees of
    /// one leaf, of fewer leaves than a task takes, and of many tasks.
    #[test]
    fn leaves_written_during_the_reading_off_are_written_in_order() {
        for n in [1u32, 3, 40, 5_000] {
            let tris: Vec<[Vec3A; 3]> = (0..n)
                .map(|i| {
                    let h = i.wrapping_mul(2_654_435_761);
                    let p = Vec3A::new((h % 997) as f32, ((h >> 10) % 991) as f32, (i % 83) as f32);
                    [
                        p,
                        p + Vec3A::new(0.3, 0.1, 0.05),
                        p + Vec3A::new(0.02, 0.4, 0.1),
                    ]
                })
                .collect();
            let (bvh2, triangle) = triangle_tree(&tris);
            let c = collapse(&bvh2);
            let mut words = vec![0.0f32; WORDS * n as usize + 3];
            let mut normals = vec![Vec3::ZERO; n as usize];
            let (mut at, mut lane) = (0, 0);
            for &r in &c.leaves {
                let len = leaf_range(r).len();
                write_leaf(
                    &mut words[at..at + WORDS * len],
                    &mut normals[lane..lane + len],
                    c.primitives[leaf_range(r)]
                        .iter()
                        .map(|&p| triangle(bvh2.primitive_indices[p as usize])),
                );
                (at, lane) = (at + WORDS * len, lane + len);
            }
            assert_eq!(lane, n as usize);
            for threads in [1, 2] {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap();
                let wide = pool.install(|| WideTree::new(&bvh2, &triangle));
                assert_eq!(wide.nodes.len(), c.nodes.len());
                let bits = |w: &[f32]| w.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&wide.leaves.words), bits(&words), "{n} triangles");
                let nbits = |v: &[Vec3]| {
                    v.iter()
                        .map(|x| x.to_array().map(f32::to_bits))
                        .collect::<Vec<_>>()
                };
                assert_eq!(
                    nbits(&wide.leaves.normals),
                    nbits(&normals),
                    "{n} triangles"
                );
            }
        }
    }

    /// The depth counted while reading off is the depth a walk of the wide nodes finds.
    #[test]
    fn the_depth_read_off_is_the_trees() {
        use crate::bvh::traverse::{stack_len, stack_len_of_depth};
        for n in [1, 2, 9, 5_000, 60_000] {
            for leaves in [1, BINARY_LEAF] {
                let c = collapse(&binned_sah::build_with_leaves(&boxes(n), leaves));
                assert_eq!(
                    stack_len_of_depth(c.depth),
                    stack_len(&c.nodes),
                    "{n} boxes"
                );
            }
        }
        assert_eq!(collapse(&Bvh2::default()).depth, 0);
        assert_eq!(stack_len_of_depth(0), stack_len(&[]));
    }

    #[test]
    fn the_same_tree_on_one_thread_and_two() {
        let aabbs = boxes(60_000);
        let bvh2 = binned_sah::build(&aabbs);
        let pool = |n| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .unwrap()
        };
        let one = pool(1).install(|| collapse(&bvh2));
        let two = pool(2).install(|| collapse(&bvh2));
        assert_eq!(one.primitives, two.primitives);
        assert_eq!(one.nodes.len(), two.nodes.len());
        for (a, b) in one.nodes.iter().zip(&two.nodes) {
            assert_eq!(a.child, b.child);
            assert_eq!(
                a.planes.map(|r| r.map(f32::to_bits)),
                b.planes.map(|r| r.map(f32::to_bits))
            );
        }
    }
}

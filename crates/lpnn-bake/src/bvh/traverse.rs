//! Closest-hit and any-hit traversal of the float 8-wide nodes ([`super::float8`]): our own
//! CPU kernel.
//!
//! Why not obvhs's `ray_traverse`: it ports the GPU algorithm of Ylitie et al. (2017). Children
//! are visited in an order fixed by the ray's octant and a node group taken from the stack is
//! never compared with the closest hit found so far, so every pending subtree costs a node test.
//! On a CPU it pays to do what Embree does instead: test the eight children at once (AVX2 when
//! the CPU has it, chosen at run time), keep each hit child's entry distance on the stack, visit
//! the nearest first and drop stack entries that start beyond the closest hit. One hit child
//! (the common case) is taken without the stack; two are ordered with one comparison. Leaf
//! children (up to 4 triangles, tested four lanes at once) go on the same stack, so leaves are
//! also tested nearest first.
//!
//! In a large scene a ray waits for memory far more than it computes: on the 1M-triangle
//! atrium an incoherent ray's nodes are nearly all cache misses. So the batched queries on
//! trees beyond the cache ([`interleaves`]) traverse [`LANES`] rays in turn, one stack entry
//! per ray per turn, prefetching every hit child's memory when it is pushed, so that an
//! entry's memory arrives while the other rays work (in the spirit of asynchronous memory
//! access chaining). Measured there (criterion, 2 cores, 200k rays, `README.md`): 2.2 times
//! obvhs's traversal of the same binary tree batched, 1.6 times ray by ray. Batching 16 rays
//! (see [`LANES`]) and prefetching every hit child rather than only the entry each lane
//! visits next measured best; transparent huge pages for the triangles gained nothing. Rays
//! traced one after another prefetch their hit children too where the tree is beyond the
//! cache (on the 100k atrium, 5.6 MB, closest hits and occlusion 7 to 9% faster; 6 to 12% on
//! the 1M atrium), but not within it, where the prefetches only cost: without them batched
//! closest hits on `cornell_box.glb` and the 25k and 50k atria ran 1.00 to 1.07x, the
//! radiance stage 1.02 to 1.03x (`docs/rays.md`).
//!
//! Boxes are widened by a bound on the rounding of their planes' distances (see
//! [`TraversalRay::new`]), so no box a ray touches is skipped: every traversal
//! finds exactly the hit that testing every triangle finds, and ties in `t` go to the lower
//! triangle index in the scene. The hit then depends neither on the order of visits nor on the
//! tree, nor on the kernel: the AVX2 one computes distances with fused multiply-adds, the
//! portable one without, and the two may visit slightly different nodes but find the same hits
//! bit for bit (the triangle test is the same code in both, with no fused operations).
//! The widening, folded into each node's offsets, cost nothing measurable against Embree and
//! about 4% of a bake's radiance stage; without it the atrium's rays found, now and then, a
//! slightly farther triangle than the nearest (`docs/rays.md`).

use super::collapse::WideTree;
pub use super::float8::PreparedTriangle;
use super::float8::{LEAF, LeafTriangles, Node8};
use glam::Vec3A;

/// The most triangles a tree can index: leaves pack the first triangle into 29 bits.
pub use crate::scene::MAX_TRIANGLES;

/// The closest hit of `ray` among all `triangles`, each tested (ties to the lower scene index):
/// what every traversal must find, bit for bit. For tests; linear in the triangles.
pub fn brute_force(
    triangles: &[PreparedTriangle],
    ray: &TraversalRay,
    t_max: f32,
) -> Option<TriangleHit> {
    let mut best = TriangleHit::none(t_max);
    for (k, tri) in triangles.iter().enumerate() {
        let Some((t, u, v)) = tri.intersect(ray.origin, ray.dir) else {
            continue;
        };
        if best.beaten_by(t, tri.original) {
            best = TriangleHit {
                t,
                triangle: tri.original,
                u,
                v,
                leaf: 0,
                lane: k as u32,
            };
        }
    }
    best.found()
}

/// A ray with what every node test needs precomputed.
#[derive(Clone, Copy, Debug)]
pub struct TraversalRay {
    pub(super) origin: Vec3A,
    pub(super) dir: Vec3A,
    /// Reciprocal direction, large but finite along axis-parallel directions.
    inv_dir: Vec3A,
    /// Per axis, the term a near plane's distance adds to `plane * inv_dir`: `-origin *
    /// inv_dir`, less the pad (see [`TraversalRay::new`]).
    near_offset: Vec3A,
    /// The same for far planes, plus the pad.
    far_offset: Vec3A,
    /// Per axis, the row of [`Node8::planes`] that holds the near planes (the maxima when the
    /// direction is negative), and the far ones.
    near_row: [u8; 3],
    far_row: [u8; 3],
}

impl TraversalRay {
    /// The ray from `origin` along `dir` through a tree whose boxes lie within `reach` of the
    /// origin of coordinates (per axis).
    ///
    /// Every box is widened so that no box the ray touches is skipped. A plane's distance is
    /// rounded (`plane * (1 / d) - o / d`, each term rounded, or one multiply-add), off by up
    /// to about `2^-22 (reach + |o|) / |d|` per axis; and the triangle test's `t` is rounded
    /// too, so a triangle lying on its box's face (walls, floors) could be pruned when another
    /// hit at the same `t` was found first. The pad, `2^-16 (reach + |o|) / |d|` per axis,
    /// covers both: no plane of the tree is farther than `(reach + |o|) / |d|` along that axis,
    /// so it is at least `2^-16` of any distance.
    #[inline]
    pub fn new(origin: Vec3A, dir: Vec3A, reach: f32) -> TraversalRay {
        let tiny = dir.abs().cmple(Vec3A::splat(f32::EPSILON));
        let huge = Vec3A::splat(f32::EPSILON.recip()).copysign(dir);
        let inv_dir = Vec3A::select(tiny, huge, Vec3A::ONE / dir);
        let scale = (reach + origin.abs().max_element()) * (1.0 / 65536.0);
        let pad = inv_dir.abs() * scale;
        let start = -origin * inv_dir;
        // From the reciprocal, so that -0.0 counts as negative in both.
        let neg = |x: f32| (x < 0.0) as u8;
        let near_row = [neg(inv_dir.x), 2 + neg(inv_dir.y), 4 + neg(inv_dir.z)];
        TraversalRay {
            origin,
            dir,
            inv_dir,
            near_offset: start - pad,
            far_offset: start + pad,
            near_row,
            far_row: near_row.map(|r| r ^ 1),
        }
    }
}

/// The closest hit of a traversal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriangleHit {
    pub t: f32,
    /// The triangle's index in the scene.
    pub triangle: u32,
    pub u: f32,
    pub v: f32,
    /// Where the tree holds it: its leaf's reference and its lane there ([`brute_force`]: 0
    /// and the index in the slice it was given).
    pub leaf: u32,
    pub lane: u32,
}

impl TriangleHit {
    /// No hit yet: `triangle` is `u32::MAX` and `t` the limit, `t_max`.
    const fn none(t_max: f32) -> TriangleHit {
        TriangleHit {
            t: t_max,
            triangle: u32::MAX,
            u: 0.0,
            v: 0.0,
            leaf: 0,
            lane: 0,
        }
    }

    /// The hit, unless there is none.
    fn found(self) -> Option<TriangleHit> {
        (self.triangle != u32::MAX).then_some(self)
    }

    /// Whether a crossing at `t` of the triangle with scene index `original` is the closer
    /// hit. Within the limit, a first hit may lie on it; a tie (an edge shared by two
    /// triangles) goes to the lower scene index, so the hit is the same whatever tree holds
    /// the triangles.
    #[inline(always)]
    fn beaten_by(&self, t: f32, original: u32) -> bool {
        t < self.t || (t == self.t && (self.triangle == u32::MAX || original < self.triangle))
    }
}

/// Tests the eight children of a node, widened by the ray's pad: a bit per hit child slot, and
/// the entry distances.
trait NodeTest {
    fn hits(node: &Node8, ray: &TraversalRay, t_max: f32, t_near: &mut [f32; 8]) -> u32;
}

struct Portable;

impl NodeTest for Portable {
    #[inline(always)]
    fn hits(node: &Node8, ray: &TraversalRay, t_max: f32, t_near: &mut [f32; 8]) -> u32 {
        let p = &node.planes;
        let [nx, ny, nz] = ray.near_row.map(|r| &p[r as usize]);
        let [fx, fy, fz] = ray.far_row.map(|r| &p[r as usize]);
        let (s, lo, hi) = (ray.inv_dir, ray.near_offset, ray.far_offset);
        let mut mask = 0;
        for i in 0..8 {
            let tn = (nx[i] * s.x + lo.x)
                .max(ny[i] * s.y + lo.y)
                .max((nz[i] * s.z + lo.z).max(0.0));
            let tf = (fx[i] * s.x + hi.x)
                .min(fy[i] * s.y + hi.y)
                .min((fz[i] * s.z + hi.z).min(t_max));
            t_near[i] = tn;
            mask |= ((tn <= tf) as u32) << i;
        }
        mask
    }
}

#[cfg(target_arch = "x86_64")]
struct Avx2;

#[cfg(target_arch = "x86_64")]
impl NodeTest for Avx2 {
    #[inline(always)]
    fn hits(node: &Node8, ray: &TraversalRay, t_max: f32, t_near: &mut [f32; 8]) -> u32 {
        // SAFETY: this kernel is only instantiated inside `#[target_feature(enable =
        // "avx2,fma")]` entry points, which are only called after both are detected.
        unsafe { avx2_hits(node, ray, t_max, t_near) }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
fn avx2_hits(node: &Node8, ray: &TraversalRay, t_max: f32, t_near: &mut [f32; 8]) -> u32 {
    use std::arch::x86_64::*;
    let (tn, tf) = avx2_entry_exit(node, ray, t_max);
    // SAFETY: the store writes 8 floats to `[f32; 8]`.
    unsafe { _mm256_storeu_ps(t_near.as_mut_ptr(), tn) };
    _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(tn, tf)) as u32
}

/// A bit per child slot of `node` that the ray enters before `t_max` (AVX2 and FMA): the
/// test of [`avx2_hits`] without the entry distances, which any-hit queries have no use for.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
pub(super) fn avx2_hit_mask(node: &Node8, ray: &TraversalRay, t_max: f32) -> u32 {
    use std::arch::x86_64::*;
    let (tn, tf) = avx2_entry_exit(node, ray, t_max);
    _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(tn, tf)) as u32
}

/// The eight children's entry and exit distances, widened by the ray's pad, clipped to
/// `[0, t_max]`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
fn avx2_entry_exit(
    node: &Node8,
    ray: &TraversalRay,
    t_max: f32,
) -> (std::arch::x86_64::__m256, std::arch::x86_64::__m256) {
    use std::arch::x86_64::*;
    let p = &node.planes;
    let (s, lo, hi) = (ray.inv_dir, ray.near_offset, ray.far_offset);
    // SAFETY: every load reads a 32-byte-aligned `[f32; 8]` row (nodes are 64-byte aligned).
    unsafe {
        let t = |row: u8, s: f32, o: f32| {
            let plane = _mm256_load_ps(p.get_unchecked(row as usize).as_ptr());
            _mm256_fmadd_ps(plane, _mm256_set1_ps(s), _mm256_set1_ps(o))
        };
        let [nx, ny, nz] = ray.near_row;
        let [fx, fy, fz] = ray.far_row;
        let tn = _mm256_max_ps(
            _mm256_max_ps(t(nx, s.x, lo.x), t(ny, s.y, lo.y)),
            _mm256_max_ps(t(nz, s.z, lo.z), _mm256_setzero_ps()),
        );
        let tf = _mm256_min_ps(
            _mm256_min_ps(t(fx, s.x, hi.x), t(fy, s.y, hi.y)),
            _mm256_min_ps(t(fz, s.z, hi.z), _mm256_set1_ps(t_max)),
        );
        (tn, tf)
    }
}

/// Asks for the memory of a stack entry early: hit siblings load while the nearest is visited.
#[inline(always)]
fn prefetch(nodes: &[Node8], tris: &LeafTriangles, r: u32) {
    let (p, lines) = if r & LEAF != 0 {
        let (p, bytes) = tris.leaf_bytes(r);
        // A 3-triangle leaf (120 bytes) can start anywhere in a line and span three.
        (p, (p as usize % 64 + bytes).div_ceil(64))
    } else {
        // The planes (192 bytes) and the references: four lines.
        (nodes.as_ptr().wrapping_add(r as usize) as *const i8, 4)
    };
    prefetch_lines(p, lines);
}

/// Asks for `lines` cache lines from `p` on (nothing on other architectures).
#[inline(always)]
fn prefetch_lines(p: *const i8, lines: usize) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        // SAFETY: prefetching is a hint and never faults, whatever the address.
        unsafe {
            for l in 0..lines {
                _mm_prefetch::<_MM_HINT_T0>(p.wrapping_add(64 * l));
            }
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (p, lines);
}

/// The triangles of leaf `r` against the ray: updates `best` with a closer hit (with `ANY`, any
/// hit before `t_max`); true when `ANY` found one. With `PREFETCH_NORMAL` a closer hit asks for
/// its stored normal (batched closest hits, which read it after the batch; a single ray
/// computes it from the words instead, `SceneBvh::closest_hit`).
#[inline(always)]
fn test_leaf<const ANY: bool, const PREFETCH_NORMAL: bool>(
    leaves: &LeafTriangles,
    r: u32,
    ray: &TraversalRay,
    t_max: f32,
    best: &mut TriangleHit,
) -> bool {
    let x = leaves.intersect(r, ray.origin, ray.dir);
    let mut mask = x.mask;
    while mask != 0 {
        let lane = mask.trailing_zeros() as usize;
        mask &= mask - 1;
        let t = x.t[lane];
        if ANY {
            if t < t_max {
                best.triangle = leaves.original(r, lane);
                return true;
            }
            continue;
        }
        // The lane's scene index is read only for a hit that is at least as near.
        if t <= best.t {
            let original = leaves.original(r, lane);
            if best.beaten_by(t, original) {
                *best = TriangleHit {
                    t,
                    triangle: original,
                    u: x.u[lane],
                    v: x.v[lane],
                    leaf: r,
                    lane: lane as u32,
                };
                if PREFETCH_NORMAL {
                    prefetch_lines(leaves.normal_address(r, lane), 1);
                }
            }
        }
    }
    false
}

/// Visits internal node `r`: pushes its hit children but the nearest, which it returns (any of
/// them with `ANY`); `None` when none is hit. With `PREFETCH` it asks for every hit child's
/// memory (trees beyond the cache; see [`Tree::beyond_cache`]).
#[inline(always)]
fn visit_node<K: NodeTest, const ANY: bool, const PREFETCH: bool>(
    nodes: &[Node8],
    tris: &LeafTriangles,
    r: u32,
    ray: &TraversalRay,
    t_best: f32,
    stack: &mut [(u32, f32)],
    sp: &mut usize,
) -> Option<u32> {
    let node = &nodes[r as usize];
    let mut t_near = [0.0f32; 8];
    let mut mask = K::hits(node, ray, t_best, &mut t_near);
    if mask == 0 {
        return None;
    }
    let i = mask.trailing_zeros() as usize;
    mask &= mask - 1;
    let first = (node.child[i], t_near[i]);
    if mask == 0 {
        // One child hit (the common case): no stack, no sort.
        if PREFETCH {
            prefetch(nodes, tris, first.0);
        }
        return Some(first.0);
    }
    let j = mask.trailing_zeros() as usize;
    mask &= mask - 1;
    let second = (node.child[j], t_near[j]);
    if PREFETCH {
        prefetch(nodes, tris, first.0);
        prefetch(nodes, tris, second.0);
    }
    // Any-hit rays need no order.
    let (near, far) = if !ANY && second.1 < first.1 {
        (second, first)
    } else {
        (first, second)
    };
    if mask == 0 {
        stack[*sp] = far;
        *sp += 1;
        return Some(near.0);
    }
    // Three or more: push them all, farthest at the bottom of the run (insertion sort; three
    // or four on average), and take the nearest from the top.
    let base = *sp;
    stack[base] = far;
    stack[base + 1] = near;
    let mut n = base + 2;
    while mask != 0 {
        let k = mask.trailing_zeros() as usize;
        mask &= mask - 1;
        let item = (node.child[k], t_near[k]);
        if PREFETCH {
            prefetch(nodes, tris, item.0);
        }
        let mut m = n;
        while !ANY && m > base && stack[m - 1].1 < item.1 {
            stack[m] = stack[m - 1];
            m -= 1;
        }
        stack[m] = item;
        n += 1;
    }
    *sp = n - 1;
    Some(stack[n - 1].0)
}

/// The next stack entry that starts no farther than `t_best` (the others are dropped); `None`
/// when the stack runs out.
#[inline(always)]
fn pop(stack: &[(u32, f32)], sp: &mut usize, t_best: f32) -> Option<u32> {
    while *sp > 0 {
        *sp -= 1;
        let (r, t_entry) = stack[*sp];
        if t_entry <= t_best {
            return Some(r);
        }
    }
    None
}

/// Rays a batched query traverses in turn. On the first machine (4 MiB of L2 a core) 8
/// measured best, against 4 and 16. On the second (1 MiB of L2, 32 MiB of L3 shared), 16
/// against 8, batch by batch in one process (closest hits, one thread, incoherent and probe
/// rays, two processes each): the 100k atrium 1.06 to 1.10x, 200k 1.08 to 1.14x, 1M 1.11 to
/// 1.18x; the radiance stage of the 100k atrium 1.03 to 1.06x, 400k 1.08x; 12, 24 and 32
/// about as 16, 4 and 6 worse than 8 (0.78 to 0.94x). The second machine is the one the
/// comparison with Embree runs on, so 16.
pub const LANES: usize = 16;

/// One ray's traversal in progress, for the interleaved batches.
#[derive(Clone, Copy)]
struct Lane {
    /// The ray's index in the batch; `usize::MAX` when the lane is idle.
    ray: usize,
    /// The closest hit so far; `triangle == u32::MAX` for none, `t` the current limit.
    best: TriangleHit,
    /// Entries on this lane's stack.
    sp: usize,
    /// The reference to visit next, before the stack.
    next: Option<u32>,
}

impl Lane {
    const IDLE: Lane = Lane {
        ray: usize::MAX,
        best: TriangleHit::none(0.0),
        sp: 0,
        next: None,
    };

    fn start(ray: usize, t_max: f32) -> Lane {
        Lane {
            ray,
            best: TriangleHit::none(t_max),
            sp: 0,
            next: Some(0),
        }
    }

    /// Visits one stack entry. Returns true when the traversal is over: the stack is empty,
    /// or with `ANY` a hit before `t_max` was found.
    #[inline(always)]
    fn step<K: NodeTest, const ANY: bool, const PREFETCH_NORMAL: bool>(
        &mut self,
        nodes: &[Node8],
        tris: &LeafTriangles,
        ray: &TraversalRay,
        t_max: f32,
        stack: &mut [(u32, f32)],
    ) -> bool {
        // Entries beyond the closest hit cost no memory: skip them within the turn.
        let Some(r) = self
            .next
            .take()
            .or_else(|| pop(stack, &mut self.sp, self.best.t))
        else {
            return true;
        };
        if r & LEAF != 0 {
            return test_leaf::<ANY, PREFETCH_NORMAL>(tris, r, ray, t_max, &mut self.best);
        }
        self.next =
            visit_node::<K, ANY, true>(nodes, tris, r, ray, self.best.t, stack, &mut self.sp);
        false
    }
}

/// One ray from the root to its answer: the closest hit (with `ANY`, the first before
/// `t_max`), `triangle == u32::MAX` for none.
#[inline(always)]
fn trace_one<K: NodeTest, const ANY: bool, const PREFETCH_NORMAL: bool, const PREFETCH: bool>(
    nodes: &[Node8],
    tris: &LeafTriangles,
    ray: &TraversalRay,
    t_max: f32,
    stack: &mut [(u32, f32)],
) -> TriangleHit {
    let mut best = TriangleHit::none(t_max);
    let mut sp = 0;
    let mut r = 0u32;
    loop {
        let next = if r & LEAF == 0 {
            visit_node::<K, ANY, PREFETCH>(nodes, tris, r, ray, best.t, stack, &mut sp)
        } else {
            if test_leaf::<ANY, PREFETCH_NORMAL>(tris, r, ray, t_max, &mut best) {
                return best;
            }
            None
        };
        let Some(n) = next.or_else(|| pop(stack, &mut sp, best.t)) else {
            return best;
        };
        r = n;
    }
}

/// The stack length that no traversal of `nodes` can exceed: at most 7 siblings wait per level.
/// Walks the tree; [`stack_len_of_depth`] takes its depth where it is known
/// ([`WideTree::depth`]).
pub fn stack_len(nodes: &[Node8]) -> usize {
    fn depth(nodes: &[Node8], n: usize) -> usize {
        nodes[n]
            .child
            .iter()
            .enumerate()
            .filter(|&(i, &r)| r & LEAF == 0 && nodes[n].planes[0][i] != f32::INFINITY)
            .map(|(_, &r)| depth(nodes, r as usize))
            .max()
            .unwrap_or(0)
            + 1
    }
    stack_len_of_depth(if nodes.is_empty() { 0 } else { depth(nodes, 0) })
}

/// [`stack_len`] of a tree `depth` levels of wide nodes deep (0: empty).
pub fn stack_len_of_depth(depth: usize) -> usize {
    if depth == 0 { 1 } else { 7 * depth + 8 }
}

/// Which node-test kernel runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kernel {
    /// AVX2 and FMA where the CPU has them, else portable.
    Auto,
    /// Scalar code on every CPU (what other architectures run; tests compare the two).
    Portable,
}

impl Kernel {
    /// Whether this kernel runs with AVX2 and FMA on this CPU.
    pub fn avx2(self) -> bool {
        #[cfg(target_arch = "x86_64")]
        {
            self == Kernel::Auto
                && std::is_x86_feature_detected!("avx2")
                && std::is_x86_feature_detected!("fma")
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            false
        }
    }
}

/// A tree to traverse, and how.
#[derive(Clone, Copy)]
pub struct Tree<'a> {
    pub tree: &'a WideTree,
    pub kernel: Kernel,
    /// Whether the tree is beyond the cache ([`interleaves`]): batches interleave their rays,
    /// and every traversal asks for its hit children's memory ahead of the visits. Within the
    /// cache neither pays.
    pub beyond_cache: bool,
}

/// Bytes a traversal of `tree` reads: the wide nodes and the leaves' words (the stored
/// normals, 12 bytes a triangle more, are read once per closest hit).
pub fn tree_bytes(tree: &WideTree) -> usize {
    tree.nodes.len() * size_of::<Node8>() + tree.leaves.bytes()
}

/// Whether interleaving rays pays for the closest hits of a tree of `bytes` ([`tree_bytes`]):
/// when the tree is more than four times one CPU's share of the second-level cache
/// ([`l2_bytes`]). Measured on the generated atrium, interleaved against one ray after another
/// batch by batch in one process (closest hits, one thread; incoherent rays, then probe rays),
/// on 2 cores with 1 MiB of L2 each (an AMD EPYC, family 26): 50k triangles (2.8 MB) 1.00x and
/// 0.94x, then 1.09x and 0.95x; 75k (4.1 MB) 1.20x and 1.00x, then 0.98x and 0.97x; 100k (5.6
/// MB) 1.28x and 1.09x, then 1.32x and 1.08x; 200k 1.51x and 1.20x; 400k 1.57x and 1.32x;
/// `cornell_box.glb` (0.25 MB) 0.60 to 0.63x. On the first machine (4 MiB of L2 a core) one ray
/// at a time was faster up to 200k triangles (about 11 MB) and slower from 300k (17 MB) on:
/// there four times the L2 is the 16 MiB this rule was first written with.
pub fn interleaves(bytes: usize) -> bool {
    bytes > 4 * l2_bytes()
}

/// The second-level cache of one CPU, in bytes, as Linux reports it for the first CPU
/// (`/sys/devices/system/cpu/cpu0/cache`): its size over the CPUs that share it (two
/// hardware threads of a core, or a cluster of cores, each run a bake thread), read once; 4
/// MiB where nothing says (other systems, or no such file). Only the speed of batched
/// traversals depends on it, never their answers. Measured on CPUs with an L2 each.
pub fn l2_bytes() -> usize {
    static L2: std::sync::OnceLock<usize> = std::sync::OnceLock::new();
    *L2.get_or_init(|| read_l2_bytes().unwrap_or(4 << 20))
}

/// The level-2 data or unified cache's share of one CPU, from sysfs.
fn read_l2_bytes() -> Option<usize> {
    let dir = std::path::Path::new("/sys/devices/system/cpu/cpu0/cache");
    std::fs::read_dir(dir).ok()?.flatten().find_map(|entry| {
        let read = |name: &str| std::fs::read_to_string(entry.path().join(name)).ok();
        let level = read("level")?;
        let kind = read("type")?;
        if level.trim() != "2" || kind.trim() == "Instruction" {
            return None;
        }
        let size = parse_cache_size(read("size")?.trim())?;
        let sharers = read("shared_cpu_list")
            .and_then(|list| count_cpus(list.trim()))
            .unwrap_or(1);
        Some(size / sharers)
    })
}

/// How many CPUs a sysfs CPU list names (`0`, `0-3`, `0,64` or `0-1,8-9`).
fn count_cpus(list: &str) -> Option<usize> {
    let mut n = 0usize;
    for part in list.split(',') {
        let (a, b) = part.split_once('-').unwrap_or((part, part));
        let (a, b): (usize, usize) = (a.parse().ok()?, b.parse().ok()?);
        n += b.checked_sub(a)? + 1;
    }
    (n > 0).then_some(n)
}

/// A sysfs cache size: `1024K`, `2M` or a plain count of bytes.
fn parse_cache_size(text: &str) -> Option<usize> {
    let (digits, unit) = match text.strip_suffix(['K', 'M', 'G']) {
        Some(d) => (d, &text[d.len()..]),
        None => (text, ""),
    };
    let n: usize = digits.parse().ok()?;
    let shift = match unit {
        "K" => 10,
        "M" => 20,
        "G" => 30,
        _ => 0,
    };
    n.checked_mul(1 << shift).filter(|&b| b > 0)
}

impl Tree<'_> {
    /// The closest hit with `t` in `(0, t_max]`; `stack` at least [`stack_len`] long.
    #[inline]
    pub fn closest(
        &self,
        ray: &TraversalRay,
        t_max: f32,
        stack: &mut [(u32, f32)],
    ) -> Option<TriangleHit> {
        self.one::<false>(ray, t_max, stack)
    }

    /// Whether a triangle crosses the ray with `t` in `(0, t_max)`.
    #[inline]
    pub fn any(&self, ray: &TraversalRay, t_max: f32, stack: &mut [(u32, f32)]) -> bool {
        self.one::<true>(ray, t_max, stack).is_some()
    }

    /// [`Self::closest`] for every ray, traversed together; `stack` at least
    /// `LANES * stack_len` long.
    pub fn closest_batch(
        &self,
        rays: &[TraversalRay],
        t_max: &[f32],
        stack: &mut [(u32, f32)],
        out: &mut [Option<TriangleHit>],
    ) {
        self.batch::<false, true>(rays, t_max, stack, |i, h| out[i] = h);
    }

    /// [`Self::any`] for every ray, traversed together (with AVX2, `SceneBvh::occluded_many`
    /// takes [`super::any_hit`]'s branch-free steps instead).
    pub fn any_batch(
        &self,
        rays: &[TraversalRay],
        t_max: &[f32],
        stack: &mut [(u32, f32)],
        out: &mut [bool],
    ) {
        self.batch::<true, false>(rays, t_max, stack, |i, h| out[i] = h.is_some());
    }

    fn one<const ANY: bool>(
        &self,
        ray: &TraversalRay,
        t_max: f32,
        stack: &mut [(u32, f32)],
    ) -> Option<TriangleHit> {
        let mut out = None;
        self.batch::<ANY, false>(std::slice::from_ref(ray), &[t_max], stack, |_, h| out = h);
        out
    }

    fn batch<const ANY: bool, const PREFETCH_NORMAL: bool>(
        &self,
        rays: &[TraversalRay],
        t_max: &[f32],
        stack: &mut [(u32, f32)],
        out: impl FnMut(usize, Option<TriangleHit>),
    ) {
        assert_eq!(rays.len(), t_max.len(), "one t_max per ray");
        if self.tree.nodes.is_empty() {
            let mut out = out;
            (0..rays.len()).for_each(|i| out(i, None));
            return;
        }
        #[cfg(target_arch = "x86_64")]
        if self.kernel.avx2() {
            // SAFETY: the CPU has AVX2 and FMA.
            return unsafe { self.batch_avx2::<ANY, PREFETCH_NORMAL>(rays, t_max, stack, out) };
        }
        self.run::<Portable, ANY, PREFETCH_NORMAL>(rays, t_max, stack, out)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn batch_avx2<const ANY: bool, const PREFETCH_NORMAL: bool>(
        &self,
        rays: &[TraversalRay],
        t_max: &[f32],
        stack: &mut [(u32, f32)],
        out: impl FnMut(usize, Option<TriangleHit>),
    ) {
        self.run::<Avx2, ANY, PREFETCH_NORMAL>(rays, t_max, stack, out)
    }

    /// Traverses up to [`LANES`] rays in turn, one stack entry each per turn, on trees that
    /// interleave; otherwise, and for a single ray, one ray after another.
    #[inline(always)]
    fn run<K: NodeTest, const ANY: bool, const PREFETCH_NORMAL: bool>(
        &self,
        rays: &[TraversalRay],
        t_max: &[f32],
        stack: &mut [(u32, f32)],
        mut out: impl FnMut(usize, Option<TriangleHit>),
    ) {
        let (nodes, tris) = (&self.tree.nodes[..], &self.tree.leaves);
        if !self.beyond_cache {
            // In the cache: no prefetches.
            for (i, ray) in rays.iter().enumerate() {
                let hit =
                    trace_one::<K, ANY, PREFETCH_NORMAL, false>(nodes, tris, ray, t_max[i], stack);
                out(i, hit.found());
            }
            return;
        }
        if let [ray] = rays {
            let hit = trace_one::<K, ANY, PREFETCH_NORMAL, true>(nodes, tris, ray, t_max[0], stack);
            out(0, hit.found());
            return;
        }
        let depth = stack.len() / LANES;
        let mut lanes = [Lane::IDLE; LANES];
        let mut fed = 0;
        for lane in lanes.iter_mut().take(rays.len()) {
            *lane = Lane::start(fed, t_max[fed]);
            fed += 1;
        }
        let mut active = fed;
        while active > 0 {
            for (l, lane) in lanes.iter_mut().enumerate() {
                let i = lane.ray;
                if i == usize::MAX {
                    continue;
                }
                let stack = &mut stack[l * depth..(l + 1) * depth];
                if lane.step::<K, ANY, PREFETCH_NORMAL>(nodes, tris, &rays[i], t_max[i], stack) {
                    out(i, lane.best.found());
                    if fed < rays.len() {
                        *lane = Lane::start(fed, t_max[fed]);
                        fed += 1;
                    } else {
                        *lane = Lane::IDLE;
                        active -= 1;
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cache_sizes_parse_as_sysfs_writes_them() {
        assert_eq!(parse_cache_size("1024K"), Some(1 << 20));
        assert_eq!(parse_cache_size("2M"), Some(2 << 20));
        assert_eq!(parse_cache_size("1G"), Some(1 << 30));
        assert_eq!(parse_cache_size("65536"), Some(65536));
        for bad in ["", "K", "0K", "12Q", "-4K", "99999999999999999999G"] {
            assert_eq!(parse_cache_size(bad), None, "{bad:?}");
        }
        assert!(l2_bytes() > 0);
    }

    #[test]
    fn cpu_lists_count_as_sysfs_writes_them() {
        assert_eq!(count_cpus("0"), Some(1));
        assert_eq!(count_cpus("0-1"), Some(2));
        assert_eq!(count_cpus("0,64"), Some(2));
        assert_eq!(count_cpus("0-1,8-9"), Some(4));
        for bad in ["", "a", "3-1", "0,,1"] {
            assert_eq!(count_cpus(bad), None, "{bad:?}");
        }
    }
}

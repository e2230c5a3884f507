//! Closest-hit and any-hit traversal of obvhs's compressed wide BVH nodes: our own CPU kernel.
//!
//! Why not obvhs's `ray_traverse`: it ports the GPU algorithm of Ylitie et al. (2017). Children
//! are visited in an order fixed by the ray's octant and a node group taken from the stack is
//! never compared with the closest hit found so far, so every pending subtree costs a node test.
//! On a CPU it pays to do what Embree does instead: test the eight children at once (AVX2 when
//! the CPU has it, chosen at run time), keep each hit child's entry distance on the stack, visit
//! the nearest first and drop stack entries that start beyond the closest hit. Leaf children
//! (up to 3 triangles) go on the same stack, so triangles are also tested nearest first.
//!
//! In a large scene a ray waits for memory far more than it computes: on the 1M-triangle
//! atrium an incoherent ray visits about 8 nodes and 2 triangles, nearly all cache misses. So
//! every hit child's memory is prefetched when it is pushed, and the batched queries traverse
//! [`LANES`] rays in turn, one stack entry per ray per turn, so that an entry's memory arrives
//! while the other rays work (in the spirit of asynchronous memory access chaining). Measured
//! there (criterion, 2 cores, 200k rays): obvhs's traversal of the same tree 2.3 M closest hits
//! per second, this one 3.5 M ray by ray and 4.4 M batched. Batching 8 rays, not 4 or 16, and
//! prefetching every hit child rather than only the entry each lane visits next measured best;
//! transparent huge pages for the 40 MB of triangles gained nothing.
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

use glam::{Vec3, Vec3A};
use obvhs::cwbvh::CwBvh;
use obvhs::cwbvh::node::CwBvhNode;

/// Stack references with this bit are leaves: `(first triangle << 2) | count`.
const LEAF: u32 = 1 << 31;

/// The most triangles a tree can index: leaves pack the first triangle into 29 bits.
pub use crate::scene::MAX_TRIANGLES;

/// A triangle prepared for Möller-Trumbore: a vertex and the two edges leaving it.
/// Unaligned `Vec3`s (40 bytes with the index, not 64): at a million triangles the leaves' cache
/// misses dominate.
#[derive(Clone, Copy, Debug)]
pub struct PreparedTriangle {
    pub v0: Vec3,
    pub e1: Vec3,
    pub e2: Vec3,
    /// The triangle's index in the scene, next to the data the hit has just loaded.
    pub original: u32,
}

impl PreparedTriangle {
    pub fn new(v0: Vec3A, v1: Vec3A, v2: Vec3A, original: u32) -> PreparedTriangle {
        PreparedTriangle {
            v0: v0.into(),
            e1: (v1 - v0).into(),
            e2: (v2 - v0).into(),
            original,
        }
    }

    /// `(t, u, v)` of the crossing with `t > 0`, edges included; `u`, `v` weigh vertices 1, 2.
    #[inline(always)]
    fn intersect(&self, o: Vec3A, d: Vec3A) -> Option<(f32, f32, f32)> {
        let (v0, e1, e2) = (
            Vec3A::from(self.v0),
            Vec3A::from(self.e1),
            Vec3A::from(self.e2),
        );
        let p = d.cross(e2);
        let inv = 1.0 / e1.dot(p);
        let s = o - v0;
        let u = s.dot(p) * inv;
        let q = s.cross(e1);
        let v = d.dot(q) * inv;
        let t = e2.dot(q) * inv;
        // NaN from a ray in the triangle's plane fails every comparison.
        (u >= 0.0 && v >= 0.0 && u + v <= 1.0 && t > 0.0).then_some((t, u, v))
    }
}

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
        if best.beaten_by(t, tri.original, triangles) {
            best = TriangleHit {
                t,
                triangle: k as u32,
                u,
                v,
            };
        }
    }
    best.found()
}

/// A ray with what every node test needs precomputed.
#[derive(Clone, Copy, Debug)]
pub struct TraversalRay {
    origin: Vec3A,
    dir: Vec3A,
    /// Reciprocal direction, large but finite along axis-parallel directions.
    inv_dir: Vec3A,
    /// Per axis, how much every plane's distance along the ray is widened by: taken from near
    /// planes, added to far ones (see [`TraversalRay::new`]).
    pad: Vec3A,
    /// Per axis: the near planes are the children's maxima (the direction is negative).
    negative: [bool; 3],
}

impl TraversalRay {
    /// The ray from `origin` along `dir` through a tree whose boxes lie within `reach` of the
    /// origin of coordinates (per axis).
    ///
    /// Every box is widened so that no box the ray touches is skipped. A plane's distance is
    /// two rounded terms summed, `q * (2^e / d) + (p - o) / d`, so near the ray's origin it
    /// can be off by far more than its own size (about `2^-23 (reach + |o|) / |d|` per axis);
    /// and the triangle test's `t` is rounded too, so a triangle lying on its box's face
    /// (walls, floors) could be pruned when another hit at the same `t` was found first. The
    /// pad, `2^-16 (reach + |o|) / |d|` per axis, covers both: no plane of the tree is farther
    /// than `(reach + |o|) / |d|` along that axis, so it is at least `2^-16` of any distance.
    pub fn new(origin: Vec3A, dir: Vec3A, reach: f32) -> TraversalRay {
        let inv = |x: f32| {
            if x.abs() <= f32::EPSILON {
                f32::EPSILON.recip().copysign(x)
            } else {
                x.recip()
            }
        };
        let inv_dir = Vec3A::new(inv(dir.x), inv(dir.y), inv(dir.z));
        let scale = (reach + origin.abs().max_element()) * (1.0 / 65536.0);
        TraversalRay {
            origin,
            dir,
            inv_dir,
            pad: inv_dir.abs() * scale,
            // From the reciprocal, so that -0.0 counts as negative in both.
            negative: [inv_dir.x < 0.0, inv_dir.y < 0.0, inv_dir.z < 0.0],
        }
    }
}

/// The closest hit of a traversal, in the BVH's triangle order.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriangleHit {
    pub t: f32,
    pub triangle: u32,
    pub u: f32,
    pub v: f32,
}

impl TriangleHit {
    /// No hit yet: `triangle` is `u32::MAX` and `t` the limit, `t_max`.
    const fn none(t_max: f32) -> TriangleHit {
        TriangleHit {
            t: t_max,
            triangle: u32::MAX,
            u: 0.0,
            v: 0.0,
        }
    }

    /// The hit, unless there is none.
    fn found(self) -> Option<TriangleHit> {
        (self.triangle != u32::MAX).then_some(self)
    }

    /// Whether a crossing at `t` of the triangle with scene index `original` is the closer
    /// hit (`self`'s triangle indexes `triangles`). Within the limit, a first hit may lie on
    /// it; a tie (an edge shared by two triangles) goes to the lower scene index, so the hit
    /// is the same whatever tree holds the triangles.
    #[inline(always)]
    fn beaten_by(&self, t: f32, original: u32, triangles: &[PreparedTriangle]) -> bool {
        t < self.t
            || (t == self.t
                && (self.triangle == u32::MAX
                    || original < triangles[self.triangle as usize].original))
    }
}

/// A node's child planes for this ray, near and far per axis, and how they turn into
/// distances: `q * scale + offset`.
#[inline(always)]
fn planes<'a>(node: &'a CwBvhNode, ray: &TraversalRay) -> ([&'a [u8; 8]; 6], Vec3A, Vec3A) {
    let pick = |neg: bool, lo: &'a [u8; 8], hi: &'a [u8; 8]| if neg { (hi, lo) } else { (lo, hi) };
    let (nx, fx) = pick(ray.negative[0], &node.child_min_x, &node.child_max_x);
    let (ny, fy) = pick(ray.negative[1], &node.child_min_y, &node.child_max_y);
    let (nz, fz) = pick(ray.negative[2], &node.child_min_z, &node.child_max_z);
    // Child plane = p + q * 2^e; its distance = q * (2^e / d) + (p - o) / d.
    let extent = Vec3A::new(
        f32::from_bits((node.e[0] as u32) << 23),
        f32::from_bits((node.e[1] as u32) << 23),
        f32::from_bits((node.e[2] as u32) << 23),
    );
    let scale = extent * ray.inv_dir;
    let offset = (Vec3A::from(node.p) - ray.origin) * ray.inv_dir;
    ([nx, ny, nz, fx, fy, fz], scale, offset)
}

/// Tests the eight children of a node, widened by the ray's pad: a bit per hit child slot, and
/// the entry distances.
trait NodeTest {
    fn hits(node: &CwBvhNode, ray: &TraversalRay, t_max: f32, t_near: &mut [f32; 8]) -> u32;
}

struct Portable;

impl NodeTest for Portable {
    #[inline(always)]
    fn hits(node: &CwBvhNode, ray: &TraversalRay, t_max: f32, t_near: &mut [f32; 8]) -> u32 {
        let ([nx, ny, nz, fx, fy, fz], s, o) = planes(node, ray);
        let (lo, hi) = (o - ray.pad, o + ray.pad);
        let mut mask = 0;
        for i in 0..8 {
            let tn = (nx[i] as f32 * s.x + lo.x)
                .max(ny[i] as f32 * s.y + lo.y)
                .max((nz[i] as f32 * s.z + lo.z).max(0.0));
            let tf = (fx[i] as f32 * s.x + hi.x)
                .min(fy[i] as f32 * s.y + hi.y)
                .min((fz[i] as f32 * s.z + hi.z).min(t_max));
            t_near[i] = tn;
            mask |= ((tn <= tf && node.child_meta[i] != 0) as u32) << i;
        }
        mask
    }
}

#[cfg(target_arch = "x86_64")]
struct Avx2;

#[cfg(target_arch = "x86_64")]
impl NodeTest for Avx2 {
    #[inline(always)]
    fn hits(node: &CwBvhNode, ray: &TraversalRay, t_max: f32, t_near: &mut [f32; 8]) -> u32 {
        // SAFETY: this kernel is only instantiated inside `#[target_feature(enable =
        // "avx2,fma")]` entry points, which are only called after both are detected.
        unsafe { avx2_hits(node, ray, t_max, t_near) }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
fn avx2_hits(node: &CwBvhNode, ray: &TraversalRay, t_max: f32, t_near: &mut [f32; 8]) -> u32 {
    use std::arch::x86_64::*;
    let ([nx, ny, nz, fx, fy, fz], s, o) = planes(node, ray);
    // The pad goes into the offsets: the same number of broadcasts, one add more per axis.
    let (lo, hi) = (o - ray.pad, o + ray.pad);
    // SAFETY: every load reads 8 bytes from an `[u8; 8]`; the store writes 8 floats to `[f32; 8]`.
    unsafe {
        let q = |b: &[u8; 8]| {
            _mm256_cvtepi32_ps(_mm256_cvtepu8_epi32(_mm_loadl_epi64(
                b.as_ptr() as *const __m128i
            )))
        };
        let t = |b: &[u8; 8], s: f32, o: f32| {
            _mm256_fmadd_ps(q(b), _mm256_set1_ps(s), _mm256_set1_ps(o))
        };
        let tn = _mm256_max_ps(
            _mm256_max_ps(t(nx, s.x, lo.x), t(ny, s.y, lo.y)),
            _mm256_max_ps(t(nz, s.z, lo.z), _mm256_setzero_ps()),
        );
        let tf = _mm256_min_ps(
            _mm256_min_ps(t(fx, s.x, hi.x), t(fy, s.y, hi.y)),
            _mm256_min_ps(t(fz, s.z, hi.z), _mm256_set1_ps(t_max)),
        );
        _mm256_storeu_ps(t_near.as_mut_ptr(), tn);
        let hit = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(tn, tf)) as u32;
        let meta = _mm_loadl_epi64(node.child_meta.as_ptr() as *const __m128i);
        let empty = _mm_movemask_epi8(_mm_cmpeq_epi8(meta, _mm_setzero_si128())) as u32;
        hit & !empty & 0xff
    }
}

/// The stack reference of child slot `i` of `node` (an internal node index, or a leaf).
#[inline(always)]
fn child_ref(node: &CwBvhNode, i: u32) -> u32 {
    let meta = node.child_meta[i as usize] as u32;
    let imask = node.imask as u32;
    let inner = node.child_base_idx + (imask & ((1 << i) - 1)).count_ones();
    let leaf = LEAF | ((node.primitive_base_idx + (meta & 31)) << 2) | (meta >> 5).count_ones();
    // A select, not a branch: leaf and inner children mix unpredictably.
    if imask & (1 << i) != 0 { inner } else { leaf }
}

/// Asks for the memory of a stack entry early: hit siblings load while the nearest is visited.
#[inline(always)]
fn prefetch(nodes: &[CwBvhNode], tris: &[PreparedTriangle], r: u32) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        let (p, bytes) = if r & LEAF != 0 {
            let first = ((r & !LEAF) >> 2) as usize;
            (
                tris.as_ptr().wrapping_add(first) as *const i8,
                (r & 3) as usize * size_of::<PreparedTriangle>(),
            )
        } else {
            (
                nodes.as_ptr().wrapping_add(r as usize) as *const i8,
                size_of::<CwBvhNode>(),
            )
        };
        // SAFETY: prefetching is a hint and never faults, whatever the address.
        unsafe {
            // First and last line; a 3-triangle leaf (120 bytes) can span a third between.
            _mm_prefetch::<_MM_HINT_T0>(p);
            _mm_prefetch::<_MM_HINT_T0>(p.wrapping_add(bytes - 1));
            if bytes > 64 {
                _mm_prefetch::<_MM_HINT_T0>(p.wrapping_add(64));
            }
        }
    }
}

/// Rays a batched query traverses in turn (8 measured best, against 4 and 16).
pub const LANES: usize = 8;

/// One ray's traversal in progress.
#[derive(Clone, Copy)]
struct Lane {
    /// The ray's index in the batch; `usize::MAX` when the lane is idle.
    ray: usize,
    /// The closest hit so far; `triangle == u32::MAX` for none, `t` the current limit.
    best: TriangleHit,
    /// Entries on this lane's stack.
    sp: usize,
    /// The entry to visit next, before the stack.
    next: Option<(u32, f32)>,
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
            next: Some((0, 0.0)),
        }
    }

    fn hit(&self) -> Option<TriangleHit> {
        self.best.found()
    }

    /// Visits one stack entry. Returns true when the traversal is over: the stack is empty,
    /// or with `ANY` a hit before `t_max` was found.
    #[inline(always)]
    fn step<K: NodeTest, const ANY: bool>(
        &mut self,
        nodes: &[CwBvhNode],
        tris: &[PreparedTriangle],
        ray: &TraversalRay,
        t_max: f32,
        stack: &mut [(u32, f32)],
    ) -> bool {
        // Entries beyond the closest hit cost no memory: skip them within the turn.
        let r = loop {
            let Some((r, t_entry)) = self.next.take().or_else(|| {
                (self.sp > 0).then(|| {
                    self.sp -= 1;
                    stack[self.sp]
                })
            }) else {
                return true;
            };
            if t_entry <= self.best.t {
                break r;
            }
        };
        if r & LEAF != 0 {
            let first = ((r & !LEAF) >> 2) as usize;
            for (k, tri) in tris[first..first + (r & 3) as usize].iter().enumerate() {
                let Some((t, u, v)) = tri.intersect(ray.origin, ray.dir) else {
                    continue;
                };
                let triangle = (first + k) as u32;
                let closer = if ANY {
                    t < t_max
                } else {
                    self.best.beaten_by(t, tri.original, tris)
                };
                if closer {
                    self.best = TriangleHit { t, triangle, u, v };
                    if ANY {
                        return true;
                    }
                }
            }
            return false;
        }
        let node = &nodes[r as usize];
        let mut t_near = [0.0f32; 8];
        let mut mask = K::hits(node, ray, self.best.t, &mut t_near);
        // The hit children, nearest first (insertion sort; two or three on average).
        let mut kids = [(0u32, 0.0f32); 8];
        let mut n = 0;
        while mask != 0 {
            let i = mask.trailing_zeros();
            mask &= mask - 1;
            let item = (child_ref(node, i), t_near[i as usize]);
            prefetch(nodes, tris, item.0);
            let mut j = n;
            while !ANY && j > 0 && kids[j - 1].1 > item.1 {
                kids[j] = kids[j - 1];
                j -= 1;
            }
            kids[j] = item;
            n += 1;
        }
        if n > 0 {
            for k in kids[1..n].iter().rev() {
                stack[self.sp] = *k;
                self.sp += 1;
            }
            self.next = Some(kids[0]);
        }
        false
    }
}

/// The stack length that no traversal of `bvh` can exceed: at most 7 siblings wait per level.
pub fn stack_len(bvh: &CwBvh) -> usize {
    fn depth(bvh: &CwBvh, n: usize) -> usize {
        let node = &bvh.nodes[n];
        (0..8u32)
            .filter(|i| node.imask & (1 << i) != 0)
            .map(|i| depth(bvh, child_ref(node, i) as usize))
            .max()
            .unwrap_or(0)
            + 1
    }
    if bvh.nodes.is_empty() {
        1
    } else {
        7 * depth(bvh, 0) + 8
    }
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
    fn avx2(self) -> bool {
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

/// A tree to traverse: obvhs's nodes and the triangles in their leaf order.
#[derive(Clone, Copy)]
pub struct Tree<'a> {
    pub bvh: &'a CwBvh,
    pub triangles: &'a [PreparedTriangle],
    pub kernel: Kernel,
    /// Whether batches interleave rays; see [`interleaves`].
    pub interleave: bool,
}

/// Whether interleaving rays pays for a tree: only when it is well beyond the per-core cache.
/// Measured on the generated atrium (2 cores with 4 MiB of L2 each): one ray at a time is
/// faster up to 100k triangles (5.9 against 5.1 M closest hits per second), even at 200k
/// (about 9 MiB), and slower from 300k on (4.0 against 4.4 M).
pub fn interleaves(bvh: &CwBvh, triangles: usize) -> bool {
    let bytes =
        bvh.nodes.len() * size_of::<CwBvhNode>() + triangles * size_of::<PreparedTriangle>();
    bytes > 8 << 20
}

impl Tree<'_> {
    /// The closest hit with `t` in `(0, t_max]`; `stack` at least [`stack_len`] long.
    pub fn closest(
        &self,
        ray: &TraversalRay,
        t_max: f32,
        stack: &mut [(u32, f32)],
    ) -> Option<TriangleHit> {
        self.one::<false>(ray, t_max, stack)
    }

    /// Whether a triangle crosses the ray with `t` in `(0, t_max)`.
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
        self.batch::<false>(rays, t_max, stack, |i, h| out[i] = h);
    }

    /// [`Self::any`] for every ray, traversed together.
    pub fn any_batch(
        &self,
        rays: &[TraversalRay],
        t_max: &[f32],
        stack: &mut [(u32, f32)],
        out: &mut [bool],
    ) {
        self.batch::<true>(rays, t_max, stack, |i, h| out[i] = h.is_some());
    }

    fn one<const ANY: bool>(
        &self,
        ray: &TraversalRay,
        t_max: f32,
        stack: &mut [(u32, f32)],
    ) -> Option<TriangleHit> {
        let mut out = None;
        self.batch::<ANY>(std::slice::from_ref(ray), &[t_max], stack, |_, h| out = h);
        out
    }

    fn batch<const ANY: bool>(
        &self,
        rays: &[TraversalRay],
        t_max: &[f32],
        stack: &mut [(u32, f32)],
        out: impl FnMut(usize, Option<TriangleHit>),
    ) {
        assert_eq!(rays.len(), t_max.len(), "one t_max per ray");
        if self.bvh.nodes.is_empty() {
            let mut out = out;
            (0..rays.len()).for_each(|i| out(i, None));
            return;
        }
        #[cfg(target_arch = "x86_64")]
        if self.kernel.avx2() {
            // SAFETY: the CPU has AVX2 and FMA.
            return unsafe { self.batch_avx2::<ANY>(rays, t_max, stack, out) };
        }
        self.run::<Portable, ANY>(rays, t_max, stack, out)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn batch_avx2<const ANY: bool>(
        &self,
        rays: &[TraversalRay],
        t_max: &[f32],
        stack: &mut [(u32, f32)],
        out: impl FnMut(usize, Option<TriangleHit>),
    ) {
        self.run::<Avx2, ANY>(rays, t_max, stack, out)
    }

    /// Traverses up to [`LANES`] rays in turn, one stack entry each per turn; a single ray
    /// runs alone in one lane.
    #[inline(always)]
    fn run<K: NodeTest, const ANY: bool>(
        &self,
        rays: &[TraversalRay],
        t_max: &[f32],
        stack: &mut [(u32, f32)],
        mut out: impl FnMut(usize, Option<TriangleHit>),
    ) {
        let (nodes, tris) = (&self.bvh.nodes[..], self.triangles);
        if rays.len() == 1 || !self.interleave {
            for (i, ray) in rays.iter().enumerate() {
                let mut lane = Lane::start(i, t_max[i]);
                while !lane.step::<K, ANY>(nodes, tris, ray, t_max[i], stack) {}
                out(i, lane.hit());
            }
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
                if lane.step::<K, ANY>(nodes, tris, &rays[i], t_max[i], stack) {
                    out(i, lane.hit());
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

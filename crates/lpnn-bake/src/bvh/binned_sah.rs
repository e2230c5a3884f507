//! A top-down binned-SAH builder for obvhs's binary BVH (`Bvh2`), which [`super::collapse`]
//! turns into the CPU's 8-wide nodes and the GPU backend uploads as it is.
//!
//! Why our own builder: obvhs 0.4 builds with PLOC (agglomerative clustering in Morton order),
//! which is fast to build but, on levels made of finely tessellated coplanar surfaces (walls,
//! floors, terrain), groups tiles of different walls into large overlapping boxes. Measured
//! here on a 40 x 12 x 30 m room whose walls are tiled into 4,800 triangles, with 50k
//! incoherent rays from inside: PLOC 1.5 M rays/s, this builder 7.4 M rays/s; on the generated
//! 915k-triangle atrium, 0.17 against 2.1 M rays/s. The top-down sweep over 16 centroid bins
//! per axis is Wald's (2007) standard method; ranges of up to 8 primitives are split exactly
//! (every split along each axis, in centre order). Partitioning moves 32-byte records that
//! carry the boxes rather than an index array into them, so each pass reads memory in order;
//! the three axes are binned in one pass, and large ranges by several threads at once.
//!
//! The result is deterministic and independent of the number of threads: ties are broken by
//! axis then bin, bins are counts and box unions (exact in any order), and every subtree
//! writes a block of nodes whose place follows from its primitive count alone (a full binary
//! tree over `m` primitives has `2m - 1` nodes), so the two halves of a large range can be
//! built on two threads. Every leaf of [`build`] holds one primitive (the GPU's tree, and
//! obvhs's converter collapses subtrees into CWBVH leaves of up to 3); the CPU's tree stops at
//! ranges of up to three ([`build_with_leaves`]), which the collapse would almost always keep
//! whole: on the generated 100k and 1M atria the 8-wide nodes came out bit for bit the same as
//! from single leaves (each leaf the same triangles, in another lane order), on
//! `cornell_box.glb` 304 nodes instead of 301 at 1.00026 times the cost; and the build took
//! 0.87x the time, the splits of the smallest ranges and the collapse's table of their nodes
//! left out (`docs/rays.md`).

use glam::{Vec3A, Vec4};
use obvhs::aabb::Aabb;
use obvhs::bvh2::Bvh2;
use obvhs::bvh2::node::Bvh2Node;
use rayon::prelude::*;

const BINS: usize = 16;

/// Ranges of at least this many primitives build their two halves in parallel. Measured on
/// two threads (`docs/rays.md`): from 16,384 down to 1,024, `cornell_box.glb` (4,410
/// triangles, which built on one thread before) 2.7 ms to 1.4 ms, the 100k atrium 38 to 27 ms;
/// from 1,024 to 256, the Cornell box 0.88 to 0.95x the time (three sets of 400 to 600 builds),
/// the 100k atrium 0.89 to 0.98x (finer tasks even out the two threads' shares); 128 and 64
/// gained less. One thread unchanged.
const PARALLEL_MIN: usize = 256;

/// Parallel splits nest at most this deep (the call stack stays shallow whatever the tree).
const PARALLEL_DEPTH: u32 = 16;

/// Ranges of at least this many primitives are binned by several threads at once, in pieces of
/// [`BIN_PIECE`]: counts and box unions are exact whatever the order they are combined in, so
/// the bins (and the tree) do not depend on the number of threads.
const PARALLEL_BINNING: usize = 131_072;
const BIN_PIECE: usize = 32_768;

/// Ranges of at most this many primitives are split by sorting their centres on each axis and
/// trying every split (exact, and cheaper than filling and sweeping the bins).
const SMALL: usize = 8;

/// Ranges below this many primitives are binned into one table (see [`Bins::of`]): there,
/// clearing and merging a second table costs more than the stores that wait.
const SINGLE_TABLE: usize = 256;

/// A primitive's box with its index in the `w` of `lo` (as bits). Partitioning moves these
/// 32-byte records themselves rather than indices into the boxes, so every pass over a range
/// reads memory in order: at a million primitives the gathers through an index array were
/// most of the build.
#[derive(Clone, Copy)]
#[repr(C)]
struct PrimRef {
    lo: Vec4,
    hi: Vec4,
}

impl PrimRef {
    /// The records of primitives `0..n`, in order.
    fn of(n: usize, aabb_of: impl Fn(usize) -> Aabb + Sync) -> Vec<PrimRef> {
        (0..n)
            .into_par_iter()
            .map(|i| {
                let a = aabb_of(i);
                PrimRef {
                    lo: a.min.extend(f32::from_bits(i as u32)),
                    hi: a.max.extend(0.0),
                }
            })
            .collect()
    }

    fn index(&self) -> u32 {
        self.lo.w.to_bits()
    }

    /// Twice the centre (the bins only need an affine image of it); `w` is meaningless.
    #[inline(always)]
    fn centre2(&self) -> Vec4 {
        self.lo + self.hi
    }
}

/// A range's box and the box of its doubled centres, accumulated as records go by.
#[derive(Clone, Copy)]
struct Extent {
    lo: Vec4,
    hi: Vec4,
    clo: Vec4,
    chi: Vec4,
}

impl Extent {
    const EMPTY: Extent = Extent {
        lo: Vec4::splat(f32::INFINITY),
        hi: Vec4::splat(f32::NEG_INFINITY),
        clo: Vec4::splat(f32::INFINITY),
        chi: Vec4::splat(f32::NEG_INFINITY),
    };

    #[inline(always)]
    fn add(&mut self, r: &PrimRef) {
        self.lo = self.lo.min(r.lo);
        self.hi = self.hi.max(r.hi);
        let c = r.centre2();
        self.clo = self.clo.min(c);
        self.chi = self.chi.max(c);
    }

    fn union(self, o: Extent) -> Extent {
        Extent {
            lo: self.lo.min(o.lo),
            hi: self.hi.max(o.hi),
            clo: self.clo.min(o.clo),
            chi: self.chi.max(o.chi),
        }
    }

    fn of(refs: &[PrimRef]) -> Extent {
        let fold = |mut e: Extent, r: &PrimRef| {
            e.add(r);
            e
        };
        if refs.len() >= PARALLEL_BINNING {
            refs.par_chunks(BIN_PIECE)
                .map(|c| c.iter().fold(Extent::EMPTY, fold))
                .reduce(|| Extent::EMPTY, Extent::union)
        } else {
            refs.iter().fold(Extent::EMPTY, fold)
        }
    }

    fn aabb(&self) -> Aabb {
        Aabb::new(Vec3A::from_vec4(self.lo), Vec3A::from_vec4(self.hi))
    }
}

fn half_area(lo: Vec4, hi: Vec4) -> f32 {
    let d = hi - lo;
    (d.x + d.y) * d.z + d.x * d.y
}

/// Maps doubled centres to bins, all three axes at once.
#[derive(Clone, Copy)]
struct Binner {
    origin: Vec4,
    scale: Vec4,
}

impl Binner {
    fn new(e: &Extent) -> Binner {
        let extent = e.chi - e.clo;
        let s = |x: f32| if x > 0.0 { BINS as f32 / x } else { 0.0 };
        Binner {
            origin: e.clo,
            scale: Vec4::new(s(extent.x), s(extent.y), s(extent.z), 0.0),
        }
    }

    /// The bin on each axis.
    #[inline(always)]
    fn bins(&self, r: &PrimRef) -> [usize; 3] {
        let b = ((r.centre2() - self.origin) * self.scale).min(Vec4::splat((BINS - 1) as f32));
        // Truncation of values in [0, BINS - 1]; SSE2 is part of x86_64, so no detection.
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::x86_64::{__m128, _mm_cvttps_epi32, _mm_storeu_si128};
            let mut out = [0u32; 4];
            // SAFETY: SSE2 is always present on x86_64; the store writes 16 bytes to `out`.
            unsafe {
                let v = _mm_cvttps_epi32(__m128::from(b));
                _mm_storeu_si128(out.as_mut_ptr().cast(), v);
            }
            [out[0] as usize, out[1] as usize, out[2] as usize]
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            [b.x as usize, b.y as usize, b.z as usize]
        }
    }
}

/// The union of one bin's boxes, with `hi` negated so that both halves merge with one
/// minimum: a single 8-wide instruction where AVX is at hand (the binning is the largest part
/// of a large build: with it the builds took 0.91 to 0.93x the time on the 1M atrium and 0.89x
/// on the 100k atrium, one thread). `-max(a, b) = min(-a, -b)` exactly, so the bins are the
/// same either way (tested).
#[derive(Clone, Copy)]
#[repr(C, align(32))]
struct BinBox {
    lo: Vec4,
    neg_hi: Vec4,
}

/// Per axis and bin: how many centres fall in it and the union of their boxes.
#[derive(Clone, Copy)]
struct Bins {
    count: [[u32; BINS]; 3],
    boxes: [[BinBox; BINS]; 3],
}

impl Bins {
    const EMPTY: Bins = Bins {
        count: [[0; BINS]; 3],
        boxes: [[BinBox {
            lo: Vec4::splat(f32::INFINITY),
            neg_hi: Vec4::splat(f32::INFINITY),
        }; BINS]; 3],
    };

    /// Adds one record; `AVX` only from [`Bins::serial_avx`].
    #[inline(always)]
    fn add<const AVX: bool>(&mut self, binner: &Binner, r: &PrimRef) {
        #[cfg(target_arch = "x86_64")]
        if AVX {
            // SAFETY: `AVX` is true only inside `serial_avx`, which runs where AVX was detected.
            unsafe { self.add_avx(binner, r) };
            return;
        }
        let neg_hi = -r.hi;
        for (axis, b) in binner.bins(r).into_iter().enumerate() {
            self.count[axis][b] += 1;
            let bin = &mut self.boxes[axis][b];
            bin.lo = bin.lo.min(r.lo);
            bin.neg_hi = bin.neg_hi.min(neg_hi);
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    #[inline]
    unsafe fn add_avx(&mut self, binner: &Binner, r: &PrimRef) {
        use std::arch::x86_64::*;
        // `PrimRef` is `lo` then `hi`, 32 bytes: flip the signs of the upper four lanes.
        let sign = _mm256_set_ps(-0.0, -0.0, -0.0, -0.0, 0.0, 0.0, 0.0, 0.0);
        // SAFETY: a `PrimRef` is 32 readable bytes (unaligned load).
        let v = _mm256_xor_ps(
            unsafe { _mm256_loadu_ps((r as *const PrimRef).cast()) },
            sign,
        );
        for (axis, b) in binner.bins(r).into_iter().enumerate() {
            self.count[axis][b] += 1;
            let bin: *mut f32 = (&mut self.boxes[axis][b] as *mut BinBox).cast();
            // SAFETY: a `BinBox` is 32 bytes aligned to 32, owned through `&mut self`.
            unsafe { _mm256_store_ps(bin, _mm256_min_ps(_mm256_load_ps(bin), v)) };
        }
    }

    fn union(mut self, o: &Bins) -> Bins {
        for a in 0..3 {
            for b in 0..BINS {
                self.count[a][b] += o.count[a][b];
                let (bin, other) = (&mut self.boxes[a][b], &o.boxes[a][b]);
                bin.lo = bin.lo.min(other.lo);
                bin.neg_hi = bin.neg_hi.min(other.neg_hi);
            }
        }
        self
    }

    /// Two tables, for the even and the odd records, so that neighbours (which often share
    /// a bin) do not wait for each other's stores; one below [`SINGLE_TABLE`].
    #[inline(always)]
    fn serial<const AVX: bool>(binner: &Binner, refs: &[PrimRef]) -> Bins {
        let mut even = Bins::EMPTY;
        if refs.len() < SINGLE_TABLE {
            for r in refs {
                even.add::<AVX>(binner, r);
            }
            return even;
        }
        let mut odd = Bins::EMPTY;
        let mut pairs = refs.chunks_exact(2);
        for p in &mut pairs {
            even.add::<AVX>(binner, &p[0]);
            odd.add::<AVX>(binner, &p[1]);
        }
        for r in pairs.remainder() {
            even.add::<AVX>(binner, r);
        }
        even.union(&odd)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    unsafe fn serial_avx(binner: &Binner, refs: &[PrimRef]) -> Bins {
        Bins::serial::<true>(binner, refs)
    }

    fn of(binner: &Binner, refs: &[PrimRef]) -> Bins {
        let serial = |refs: &[PrimRef]| {
            #[cfg(target_arch = "x86_64")]
            if std::is_x86_feature_detected!("avx") {
                // SAFETY: AVX is present.
                return unsafe { Bins::serial_avx(binner, refs) };
            }
            Bins::serial::<false>(binner, refs)
        };
        if refs.len() >= PARALLEL_BINNING {
            refs.par_chunks(BIN_PIECE)
                .map(serial)
                .reduce(|| Bins::EMPTY, |a, b| a.union(&b))
        } else {
            serial(refs)
        }
    }

    /// The cheapest split by the surface area heuristic: `(axis, last bin of the left side)`.
    /// Ties go to the lower axis, then the lower bin.
    ///
    /// The three axes are swept side by side, bin by bin: each axis's running union is a chain
    /// of dependent minima, and three independent chains overlap where one after another
    /// waited on each (`cornell_box.glb`'s build, where small ranges make the sweeps a larger
    /// share, measured in `docs/rays.md`). Every cost is the same expression as an axis-by-axis
    /// sweep's, and the choice is made after, in axis then bin order.
    fn best(&self, n: usize, binner: &Binner) -> Option<(usize, usize)> {
        let lo = |a: usize, b: usize| self.boxes[a][b].lo;
        let hi = |a: usize, b: usize| -self.boxes[a][b].neg_hi;
        let mut right_cost = [[0.0f32; BINS]; 3];
        let mut alo = [0, 1, 2].map(|a| lo(a, BINS - 1));
        let mut ahi = [0, 1, 2].map(|a| hi(a, BINS - 1));
        let mut c = [0usize; 3];
        for b in (1..BINS).rev() {
            for a in 0..3 {
                alo[a] = alo[a].min(lo(a, b));
                ahi[a] = ahi[a].max(hi(a, b));
                c[a] += self.count[a][b] as usize;
                right_cost[a][b] = if c[a] > 0 {
                    half_area(alo[a], ahi[a]) * c[a] as f32
                } else {
                    0.0
                };
            }
        }
        // A split that leaves one side empty is no split: its cost stays NaN, which no
        // comparison takes.
        let mut cost = [[f32::NAN; BINS]; 3];
        let mut alo = [0, 1, 2].map(|a| lo(a, 0));
        let mut ahi = [0, 1, 2].map(|a| hi(a, 0));
        let mut c = [0usize; 3];
        for b in 0..BINS - 1 {
            for a in 0..3 {
                alo[a] = alo[a].min(lo(a, b));
                ahi[a] = ahi[a].max(hi(a, b));
                c[a] += self.count[a][b] as usize;
                if c[a] != 0 && c[a] != n {
                    cost[a][b] = half_area(alo[a], ahi[a]) * c[a] as f32 + right_cost[a][b + 1];
                }
            }
        }
        let mut best: Option<(f32, usize, usize)> = None;
        for (axis, costs) in cost.iter().enumerate() {
            if binner.scale[axis] == 0.0 {
                continue;
            }
            for (b, &cost) in costs.iter().enumerate().take(BINS - 1) {
                if !cost.is_nan() && best.is_none_or(|(bc, _, _)| cost < bc) {
                    best = Some((cost, axis, b));
                }
            }
        }
        best.map(|(_, axis, last)| (axis, last))
    }
}

/// The BVH2 over the given primitive bounds, one primitive a leaf (what the GPU uploads).
pub fn build(aabbs: &[Aabb]) -> Bvh2 {
    build_with_leaves(aabbs, 1)
}

/// The BVH2 over the given primitive bounds, with ranges of up to `max_leaf` (at least 1)
/// primitives left as leaves. With `max_leaf > 1` the tree keeps the node array of the full
/// tree (`2n - 1` nodes, each subtree's block where [`build`] puts it), so some nodes are
/// unused: they are all zero and no node reaches them. Only [`super::collapse`], which reads
/// the tree from its root, should take such a tree; [`super::SceneBvh`] builds its CPU tree
/// with leaves of up to [`super::collapse::BINARY_LEAF`].
pub fn build_with_leaves(aabbs: &[Aabb], max_leaf: usize) -> Bvh2 {
    build_with_leaves_of(aabbs.len(), |i| aabbs[i], max_leaf)
}

/// [`build_with_leaves`] over primitives `0..n` whose bounds `aabb_of` gives, so that a caller
/// need not gather them into an array first (at a million triangles, 32 MB written and read
/// once more).
pub fn build_with_leaves_of(
    n: usize,
    aabb_of: impl Fn(usize) -> Aabb + Sync,
    max_leaf: usize,
) -> Bvh2 {
    let max_leaf = max_leaf.max(1);
    if n == 0 {
        return Bvh2::default();
    }
    let mut refs = PrimRef::of(n, aabb_of);
    let extent = Extent::of(&refs);
    // Zeroed pages straight from the allocator: the slots a tree with larger leaves leaves
    // unused are never written, so their memory is never touched.
    let mut nodes: Vec<Bvh2Node> = bytemuck::zeroed_vec(2 * n - 1);
    let (root, rest) = nodes.split_at_mut(1);
    let block = Block {
        nodes: rest,
        start: 1,
    };
    root[0] = subtree(&mut refs, extent, 0, block, 0, max_leaf);
    Bvh2 {
        nodes,
        primitive_indices: refs.par_iter().map(PrimRef::index).collect(),
        ..Default::default()
    }
}

/// Where a subtree's nodes go: its block of the node array, which starts at node `start`.
struct Block<'a> {
    nodes: &'a mut [Bvh2Node],
    start: usize,
}

/// Builds the subtree over `refs` (the primitives at positions `base..`, whose extent is
/// `extent`) and returns its root. Its other `2m - 2` nodes fill `block`: the root's children,
/// then the left child's block, then the right child's.
fn subtree(
    refs: &mut [PrimRef],
    extent: Extent,
    base: usize,
    block: Block,
    depth: u32,
    max_leaf: usize,
) -> Bvh2Node {
    if refs.len() < PARALLEL_MIN || depth >= PARALLEL_DEPTH {
        return serial(refs, extent, base, block, max_leaf);
    }
    let Some((mid, le, re)) = split(refs, &extent, max_leaf) else {
        unreachable!("a range of {} primitives splits", refs.len())
    };
    let (left, right) = refs.split_at_mut(mid);
    let (pair, rest) = block.nodes.split_at_mut(2);
    let (left_nodes, right_nodes) = rest.split_at_mut(2 * mid - 2);
    let left_block = Block {
        nodes: left_nodes,
        start: block.start + 2,
    };
    let right_block = Block {
        nodes: right_nodes,
        start: block.start + 2 + 2 * mid - 2,
    };
    let (l, r) = rayon::join(
        || subtree(left, le, base, left_block, depth + 1, max_leaf),
        || subtree(right, re, base + mid, right_block, depth + 1, max_leaf),
    );
    pair[0] = l;
    pair[1] = r;
    Bvh2Node::new(extent.aabb(), 0, block.start as u32)
}

/// [`subtree`] on one thread, with an explicit stack (no recursion).
fn serial(
    refs: &mut [PrimRef],
    extent: Extent,
    base: usize,
    block: Block,
    max_leaf: usize,
) -> Bvh2Node {
    let mut root = Bvh2Node::default();
    // (range of `refs`, its extent, the node's slot in `block` or None for the root, the local
    // start of the range's block).
    let mut stack = vec![(0, refs.len(), extent, None, 0)];
    while let Some((start, end, extent, slot, first)) = stack.pop() {
        let node = match split(&mut refs[start..end], &extent, max_leaf) {
            None => Bvh2Node::new(extent.aabb(), (end - start) as u32, (base + start) as u32),
            Some((mid, le, re)) => {
                let right_first = first + 2 + 2 * mid - 2;
                stack.push((start, start + mid, le, Some(first), first + 2));
                stack.push((start + mid, end, re, Some(first + 1), right_first));
                Bvh2Node::new(extent.aabb(), 0, (block.start + first) as u32)
            }
        };
        match slot {
            None => root = node,
            Some(i) => block.nodes[i] = node,
        }
    }
    root
}

/// Where the primitives of `refs` split, unless there are at most `max_leaf`: `refs` is
/// partitioned so that the left side is `..mid`, and both sides' extents are returned with it.
fn split(
    refs: &mut [PrimRef],
    extent: &Extent,
    max_leaf: usize,
) -> Option<(usize, Extent, Extent)> {
    let n = refs.len();
    if n <= max_leaf {
        return None;
    }
    if n == 2 {
        // What `split_small` finds for two, without its sorts and sweeps (half of all splits):
        // every split costs the same, so the first axis wins, in centre order.
        if refs[1].centre2().x < refs[0].centre2().x {
            refs.swap(0, 1);
        }
        let one = |r: &PrimRef| {
            let mut e = Extent::EMPTY;
            e.add(r);
            e
        };
        return Some((1, one(&refs[0]), one(&refs[1])));
    }
    if n <= SMALL {
        return Some(split_small(refs));
    }
    let binner = Binner::new(extent);
    let Some((axis, last)) = Bins::of(&binner, refs).best(n, &binner) else {
        // All centres coincide: split the range in half.
        let (l, r) = refs.split_at(n / 2);
        return Some((n / 2, Extent::of(l), Extent::of(r)));
    };
    let (mut le, mut re) = (Extent::EMPTY, Extent::EMPTY);
    // `bins(r)[axis] <= last`, on the one axis: a bin index is the truncation of a value in
    // `[0, BINS)`, so it is at most `last` exactly when the value is below `last + 1`.
    let (o, scale, limit) = (binner.origin[axis], binner.scale[axis], (last + 1) as f32);
    let left_of = |r: &PrimRef| ((r.lo[axis] + r.hi[axis]) - o) * scale < limit;
    let (mut l, mut r) = (0, n);
    loop {
        while l < r && left_of(&refs[l]) {
            le.add(&refs[l]);
            l += 1;
        }
        while l < r && !left_of(&refs[r - 1]) {
            r -= 1;
            re.add(&refs[r]);
        }
        if l >= r {
            break;
        }
        // refs[l] goes right and refs[r - 1] left.
        refs.swap(l, r - 1);
        le.add(&refs[l]);
        l += 1;
        r -= 1;
        re.add(&refs[r]);
    }
    Some((l, le, re))
}

/// [`split`] of a small range: along each axis, the centres in order (ties by position), every
/// split point costed by the surface area heuristic; ties go to the lower axis, then the lower
/// point.
fn split_small(refs: &mut [PrimRef]) -> (usize, Extent, Extent) {
    let n = refs.len();
    // The centres' coordinates, axis by axis, read once (the sorts compare them often).
    let mut keys = [[0.0f32; SMALL]; 3];
    for (i, r) in refs.iter().enumerate() {
        let c = r.centre2();
        (keys[0][i], keys[1][i], keys[2][i]) = (c.x, c.y, c.z);
    }
    let mut orders = [[0u8; SMALL]; 3];
    let mut best: Option<(f32, usize, usize)> = None;
    for (axis, (key, order)) in keys.iter().zip(&mut orders).enumerate() {
        for (i, o) in order.iter_mut().enumerate().take(n) {
            *o = i as u8;
        }
        // Insertion sort: stable, and few items.
        for i in 1..n {
            let o = order[i];
            let k = key[o as usize];
            let mut j = i;
            while j > 0 && key[order[j - 1] as usize] > k {
                order[j] = order[j - 1];
                j -= 1;
            }
            order[j] = o;
        }
        // Only the boxes count here, not the centres' extent.
        let mut right = [0.0f32; SMALL];
        let (mut lo, mut hi) = (Extent::EMPTY.lo, Extent::EMPTY.hi);
        for k in (1..n).rev() {
            let r = &refs[order[k] as usize];
            (lo, hi) = (lo.min(r.lo), hi.max(r.hi));
            right[k] = half_area(lo, hi) * (n - k) as f32;
        }
        let (mut lo, mut hi) = (Extent::EMPTY.lo, Extent::EMPTY.hi);
        for k in 0..n - 1 {
            let r = &refs[order[k] as usize];
            (lo, hi) = (lo.min(r.lo), hi.max(r.hi));
            let cost = half_area(lo, hi) * (k + 1) as f32 + right[k + 1];
            if best.is_none_or(|(bc, _, _)| cost < bc) {
                best = Some((cost, k + 1, axis));
            }
        }
    }
    let (_, mid, axis) = best.expect("a range of 2 or more primitives has a split");
    let mut sorted = [refs[0]; SMALL];
    for (s, &o) in sorted.iter_mut().zip(&orders[axis][..n]) {
        *s = refs[o as usize];
    }
    refs.copy_from_slice(&sorted[..n]);
    let (l, r) = refs.split_at(mid);
    (mid, Extent::of(l), Extent::of(r))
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
                let first = node.first_index as usize;
                for &prim in &bvh.primitive_indices[first..first + node.prim_count as usize] {
                    seen[prim as usize] += 1;
                    let a = aabbs[prim as usize];
                    assert!(
                        node.aabb().min.cmple(a.min).all() && node.aabb().max.cmpge(a.max).all()
                    );
                }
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

    /// The AVX binning fills the same bins, bit for bit, as the portable one, in both the one-
    /// and the two-table forms.
    #[test]
    fn avx_and_portable_binning_agree_bit_for_bit() {
        let aabbs: Vec<Aabb> = (0..1_000u32)
            .map(|i| {
                let h = i.wrapping_mul(2_654_435_761);
                let p = Vec3A::new(
                    (h % 1000) as f32 - 500.0,
                    ((h >> 10) % 1000) as f32 * 0.01,
                    -(((h >> 20) % 1000) as f32),
                );
                Aabb::new(p, p + Vec3A::splat((i % 5) as f32))
            })
            .collect();
        let refs = PrimRef::of(aabbs.len(), |i| aabbs[i]);
        let binner = Binner::new(&Extent::of(&refs));
        let bits = |b: &Bins| {
            let boxes = b.boxes.map(|axis| {
                axis.map(|bin| {
                    [bin.lo, bin.neg_hi].map(|v| v.truncate().to_array().map(f32::to_bits))
                })
            });
            (b.count, boxes)
        };
        for n in [0, 1, 7, SINGLE_TABLE - 1, SINGLE_TABLE, refs.len()] {
            let portable = Bins::serial::<false>(&binner, &refs[..n]);
            assert_eq!(portable.count.iter().flatten().sum::<u32>(), 3 * n as u32);
            #[cfg(target_arch = "x86_64")]
            if std::is_x86_feature_detected!("avx") {
                // SAFETY: AVX is present.
                let avx = unsafe { Bins::serial_avx(&binner, &refs[..n]) };
                assert_eq!(bits(&portable), bits(&avx), "{n} records");
            }
        }
    }

    /// The sweep over the three axes at once chooses what costing every split on its own
    /// chooses: the cheapest, ties to the lower axis, then the lower bin.
    #[test]
    fn the_sweep_chooses_the_cheapest_split_of_all() {
        for seed in 0..300u32 {
            let n = 9 + (seed as usize * 7) % 200;
            let aabbs: Vec<Aabb> = (0..n as u32)
                .map(|i| {
                    let h = (i + 1000 * seed).wrapping_mul(2_654_435_761);
                    // Few distinct positions, so that ties and empty bins happen.
                    let p = Vec3A::new(
                        (h % 5) as f32,
                        ((h >> 8) % 3) as f32,
                        ((h >> 16) % 9) as f32,
                    );
                    let flat = if seed % 4 == 0 {
                        Vec3A::new(1.0, 1.0, 0.0)
                    } else {
                        Vec3A::ONE
                    };
                    Aabb::new(p, p + flat * (0.5 + (h >> 24) as f32 / 64.0))
                })
                .collect();
            let refs = PrimRef::of(n, |i| aabbs[i]);
            let binner = Binner::new(&Extent::of(&refs));
            let bins = Bins::serial::<false>(&binner, &refs);
            let mut expected: Option<(f32, usize, usize)> = None;
            for axis in 0..3 {
                if binner.scale[axis] == 0.0 {
                    continue;
                }
                for last in 0..BINS - 1 {
                    let side = |range: std::ops::Range<usize>| {
                        let (mut lo, mut hi, mut c) = (Extent::EMPTY.lo, Extent::EMPTY.hi, 0);
                        for b in range {
                            lo = lo.min(bins.boxes[axis][b].lo);
                            hi = hi.max(-bins.boxes[axis][b].neg_hi);
                            c += bins.count[axis][b] as usize;
                        }
                        (half_area(lo, hi) * c as f32, c)
                    };
                    let ((left, cl), (right, cr)) = (side(0..last + 1), side(last + 1..BINS));
                    if cl == 0 || cr == 0 {
                        continue;
                    }
                    let cost = left + right;
                    if expected.is_none_or(|(bc, _, _)| cost < bc) {
                        expected = Some((cost, axis, last));
                    }
                }
            }
            assert_eq!(
                bins.best(n, &binner),
                expected.map(|(_, axis, last)| (axis, last)),
                "seed {seed}"
            );
        }
    }

    /// The shortcut for two primitives splits exactly as the small-range sweep does.
    #[test]
    fn two_primitives_split_as_the_sweep_splits_them() {
        let aabbs = |i: u32| {
            let h = i.wrapping_mul(2_654_435_761);
            let p = Vec3A::new(
                (h % 7) as f32,
                ((h >> 8) % 5) as f32,
                ((h >> 16) % 3) as f32,
            );
            Aabb::new(p, p + Vec3A::splat(0.5 + (h % 3) as f32))
        };
        for i in 0..500 {
            let pair = [aabbs(2 * i), aabbs(2 * i + 1)];
            let mut fast = PrimRef::of(2, |i| pair[i]);
            let mut sweep = fast.clone();
            let extent = Extent::of(&fast);
            let (m, l, r) = split(&mut fast, &extent, 1).unwrap();
            let (ms, ls, rs) = split_small(&mut sweep);
            let bits =
                |e: &Extent| [e.lo, e.hi, e.clo, e.chi].map(|v| v.to_array().map(f32::to_bits));
            assert_eq!(
                (m, bits(&l), bits(&r)),
                (ms, bits(&ls), bits(&rs)),
                "pair {i}"
            );
            assert_eq!(
                fast.iter().map(PrimRef::index).collect::<Vec<_>>(),
                sweep.iter().map(PrimRef::index).collect::<Vec<_>>()
            );
        }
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

    /// With larger leaves, every primitive is still in exactly one leaf, no leaf holds more
    /// than asked, and ranges of at most that many are never split.
    #[test]
    fn leaves_of_up_to_three_hold_every_primitive_once() {
        let aabbs: Vec<Aabb> = (0..5_000u32)
            .map(|i| {
                let h = i.wrapping_mul(2_654_435_761);
                let p = Vec3A::new((h % 97) as f32, ((h >> 8) % 89) as f32, (i % 13) as f32);
                Aabb::new(p, p + Vec3A::splat(0.25 + (h % 5) as f32))
            })
            .collect();
        let bvh = build_with_leaves(&aabbs, 3);
        check(&bvh, &aabbs);
        let mut stack = vec![0usize];
        let mut leaves = 0;
        while let Some(n) = stack.pop() {
            let node = &bvh.nodes[n];
            if node.prim_count > 0 {
                assert!(node.prim_count <= 3);
                leaves += 1;
            } else {
                let left = node.first_index as usize;
                stack.extend([left, left + 1]);
                // A split range had more than three primitives: two leaves under one node
                // hold at least four between them.
                let (a, b) = (bvh.nodes[left].prim_count, bvh.nodes[left + 1].prim_count);
                assert!(a == 0 || b == 0 || a + b > 3, "node {n} split {a} + {b}");
            }
        }
        assert!(
            leaves < aabbs.len() / 2,
            "{leaves} leaves for {} primitives",
            aabbs.len()
        );
    }
}

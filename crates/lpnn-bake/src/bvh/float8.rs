//! The CPU's tree: 8-wide nodes ([`super::collapse`] of the binary tree) with every child box
//! stored as plain `f32` planes, as Embree's BVH8 stores them.
//!
//! Why not obvhs's compressed nodes (`CwBvhNode`, 80 bytes), which this kernel traversed
//! before: each of their planes is an 8-bit offset from the node's corner, so every node test
//! first widened 48 bytes to floats (six conversions, six multiply-adds on per-node scales)
//! before the six plane distances Embree computes with six multiply-adds alone; and the
//! quantized boxes are larger than the children's own, so rays visited more of them. Measured
//! against Embree on the same rays, that per-node work was most of the gap (`docs/rays.md`).
//! A node here is 256 bytes (four cache lines against one and a quarter).
//!
//! The boxes are the binary tree's, the exact bounds of the triangles below each child. Empty
//! slots hold an inverted box (`+inf` below, `-inf` above) that no ray enters, so the node test
//! needs no mask of used slots.
//!
//! A leaf's triangles (one to four) are stored as columns ([`LeafTriangles`]), so that one
//! four-wide Möller-Trumbore test takes them all at once, as Embree's `Triangle4` does, instead
//! of one shuffled cross product after another. Each column is as long as the leaf, not four,
//! so the columns take exactly the memory rows would (40 bytes a triangle). Each triangle's unit
//! normal is stored beside them, in leaf order (12 bytes a triangle), for the hits to report.

use glam::{BVec4A, Vec3, Vec3A, Vec4};

/// Child references with this bit are leaves: `(first triangle << 2) | (count - 1)`, for 1
/// to 4 triangles.
pub const LEAF: u32 = 1 << 31;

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
    /// The tree's leaves run the same test four lanes wide ([`LeafTriangles::intersect`]).
    #[inline(always)]
    pub(crate) fn intersect(&self, o: Vec3A, d: Vec3A) -> Option<(f32, f32, f32)> {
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

/// An 8-wide node: six planes per child slot and the slots' references.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
pub struct Node8 {
    /// Per slot: min x, max x, min y, max y, min z, max z (local frame, metres), in that row
    /// order, so that a ray picks its near and far rows per axis by index.
    pub planes: [[f32; 8]; 6],
    /// Per slot: an internal node's index, or a leaf (see [`LEAF`]); 0 for an empty slot.
    pub child: [u32; 8],
}

impl Node8 {
    pub(crate) const EMPTY: Node8 = Node8 {
        planes: [
            [f32::INFINITY; 8],
            [f32::NEG_INFINITY; 8],
            [f32::INFINITY; 8],
            [f32::NEG_INFINITY; 8],
            [f32::INFINITY; 8],
            [f32::NEG_INFINITY; 8],
        ],
        child: [0; 8],
    };
}

/// The triangles of a leaf reference.
#[inline(always)]
pub fn leaf_range(r: u32) -> std::ops::Range<usize> {
    let first = ((r & !LEAF) >> 2) as usize;
    first..first + (r & 3) as usize + 1
}

/// Words a triangle takes in [`LeafTriangles`]: nine coordinates and its scene index.
pub(crate) const WORDS: usize = 10;

/// The triangles of every leaf, in leaf order, each leaf as ten columns as long as the leaf:
/// `v0.x`, `v0.y`, `v0.z`, `e1.x` .. `e2.z` (the vertex and the two edges leaving it, local
/// frame, metres) and the scene indices (as `f32` bits). A leaf of `c` triangles starting at
/// triangle `first` takes words `10 first .. 10 (first + c)`; three words of padding at the end
/// let every column be read four lanes wide.
pub struct LeafTriangles {
    pub(crate) words: Vec<f32>,
    /// Each triangle's unit normal, `e1 x e2` normalized (zero for a degenerate triangle), in
    /// leaf order (triangle `first + lane`): what a hit reports. Computed once at the build
    /// instead of from the leaf's words at every hit, where the cross product, the square
    /// root and the division cost about a tenth of a closest hit on `cornell_box.glb`
    /// (`docs/rays.md`).
    pub(crate) normals: Vec<Vec3>,
}

/// The four-wide test of a leaf: a bit per lane that crosses the ray with `t > 0`, and every
/// lane's `t`, `u`, `v`.
pub struct LeafCrossings {
    pub mask: u32,
    pub t: [f32; 4],
    pub u: [f32; 4],
    pub v: [f32; 4],
}

/// The word of column `k`, lane `lane` of leaf `r`: the one place the layout is spelled out.
#[inline(always)]
fn word(r: u32, k: usize, lane: usize) -> usize {
    let range = leaf_range(r);
    WORDS * range.start + k * range.len() + lane
}

/// A bit per lane of leaf `r` that holds a triangle.
#[inline(always)]
fn lanes(r: u32) -> u32 {
    (1u32 << leaf_range(r).len()) - 1
}

/// The index in [`LeafTriangles::normals`] of lane `lane` of leaf `r`: the normals' one place,
/// as [`word`] is the words'.
#[inline(always)]
fn normal_index(r: u32, lane: usize) -> usize {
    leaf_range(r).start + lane
}

impl LeafTriangles {
    /// Column `k` of leaf `r`, four lanes (those past the leaf's count belong to the next).
    #[inline(always)]
    fn column(&self, r: u32, k: usize) -> Vec4 {
        let at = word(r, k, 0);
        // SAFETY: `at + 4 <= words.len()`: the leaf's last column starts at most 4 words from
        // its end, and three words of padding follow the last leaf.
        unsafe { Vec4::from_slice(self.words.get_unchecked(at..at + 4)) }
    }

    /// Möller-Trumbore on every triangle of leaf `r` at once. Lane by lane the same operations
    /// in the same order as `PreparedTriangle::intersect` (no fused ones), so the same bits.
    #[inline(always)]
    pub fn intersect(&self, r: u32, o: Vec3A, d: Vec3A) -> LeafCrossings {
        let (hit, t, u, v) = self.crossings(r, o, d);
        LeafCrossings {
            mask: hit.bitmask() & lanes(r),
            t: t.to_array(),
            u: u.to_array(),
            v: v.to_array(),
        }
    }

    /// The lanes of leaf `r` that cross the ray with `t` in `(0, t_max)`: the any-hit answer,
    /// with the same `t` as [`Self::intersect`] (the `u` and `v` it has no use for are
    /// compiled away).
    #[inline(always)]
    pub fn crossings_before(&self, r: u32, o: Vec3A, d: Vec3A, t_max: f32) -> u32 {
        let (hit, t, _, _) = self.crossings(r, o, d);
        (hit & t.cmplt(Vec4::splat(t_max))).bitmask() & lanes(r)
    }

    /// The four-wide test: which lanes cross with `t > 0` (those past the leaf's count
    /// included), and every lane's `t`, `u`, `v`.
    #[inline(always)]
    fn crossings(&self, r: u32, o: Vec3A, d: Vec3A) -> (BVec4A, Vec4, Vec4, Vec4) {
        let c = |k| self.column(r, k);
        let (v0x, v0y, v0z) = (c(0), c(1), c(2));
        let (e1x, e1y, e1z) = (c(3), c(4), c(5));
        let (e2x, e2y, e2z) = (c(6), c(7), c(8));
        let s = |x: f32| Vec4::splat(x);
        let (dx, dy, dz) = (s(d.x), s(d.y), s(d.z));
        // p = d x e2
        let px = dy * e2z - dz * e2y;
        let py = dz * e2x - dx * e2z;
        let pz = dx * e2y - dy * e2x;
        let inv = Vec4::ONE / ((e1x * px + e1y * py) + e1z * pz);
        let (sx, sy, sz) = (s(o.x) - v0x, s(o.y) - v0y, s(o.z) - v0z);
        let u = ((sx * px + sy * py) + sz * pz) * inv;
        // q = s x e1
        let qx = sy * e1z - sz * e1y;
        let qy = sz * e1x - sx * e1z;
        let qz = sx * e1y - sy * e1x;
        let v = ((dx * qx + dy * qy) + dz * qz) * inv;
        let t = ((e2x * qx + e2y * qy) + e2z * qz) * inv;
        // NaN from a ray in a triangle's plane fails every comparison.
        let hit = u.cmpge(Vec4::ZERO)
            & v.cmpge(Vec4::ZERO)
            & (u + v).cmple(Vec4::ONE)
            & t.cmpgt(Vec4::ZERO);
        (hit, t, u, v)
    }

    /// The scene index of lane `lane` of leaf `r`.
    #[inline(always)]
    pub fn original(&self, r: u32, lane: usize) -> u32 {
        self.words[word(r, 9, lane)].to_bits()
    }

    /// Lane `lane` of leaf `r` as a row.
    #[inline]
    pub fn triangle(&self, r: u32, lane: usize) -> PreparedTriangle {
        let w = |k: usize| self.words[word(r, k, lane)];
        PreparedTriangle {
            v0: Vec3::new(w(0), w(1), w(2)),
            e1: Vec3::new(w(3), w(4), w(5)),
            e2: Vec3::new(w(6), w(7), w(8)),
            original: w(9).to_bits(),
        }
    }

    /// The unit normal of lane `lane` of leaf `r` (`e1 x e2` normalized, zero when
    /// degenerate), as stored.
    #[inline(always)]
    pub fn normal(&self, r: u32, lane: usize) -> Vec3 {
        self.normals[normal_index(r, lane)]
    }

    /// The same normal, bit for bit, computed from the leaf's words: what a single ray's hit
    /// takes, whose leaf has just been loaded, where the stored normal of a large scene would
    /// be a cache miss with nothing else to do meanwhile (a fifth of single closest hits on
    /// the 1M-triangle atrium).
    #[inline(always)]
    pub fn normal_from_words(&self, r: u32, lane: usize) -> Vec3 {
        let t = self.triangle(r, lane);
        unit_normal(t.e1, t.e2)
    }

    /// Where the normal of lane `lane` of leaf `r` is stored (for prefetching: a closest hit's
    /// normal, once found, arrives while the traversal goes on).
    #[inline(always)]
    pub(crate) fn normal_address(&self, r: u32, lane: usize) -> *const i8 {
        self.normals.as_ptr().wrapping_add(normal_index(r, lane)) as *const i8
    }

    /// Where leaf `r`'s words start, and how many bytes they take.
    #[inline(always)]
    pub fn leaf_bytes(&self, r: u32) -> (*const i8, usize) {
        let p = self.words.as_ptr().wrapping_add(word(r, 0, 0)) as *const i8;
        (p, WORDS * leaf_range(r).len() * size_of::<f32>())
    }

    /// Bytes of the words, what traversals read (the normals, 12 bytes a triangle more, are
    /// read once per closest hit).
    pub fn bytes(&self) -> usize {
        self.words.len() * size_of::<f32>()
    }
}

/// A triangle's unit normal from its edges, zero when degenerate: the one expression both
/// [`LeafTriangles::normal`] and [`LeafTriangles::normal_from_words`] come from.
#[inline(always)]
fn unit_normal(e1: Vec3, e2: Vec3) -> Vec3 {
    e1.cross(e2).normalize_or_zero()
}

/// Writes a leaf's triangles as columns into its own words (`WORDS` times its triangles), and
/// their unit normals.
pub(crate) fn write_leaf(
    words: &mut [f32],
    normals: &mut [Vec3],
    triangles: impl ExactSizeIterator<Item = PreparedTriangle>,
) {
    let len = triangles.len();
    debug_assert_eq!(words.len(), WORDS * len);
    debug_assert_eq!(normals.len(), len);
    for (lane, t) in triangles.enumerate() {
        normals[lane] = unit_normal(t.e1, t.e2);
        let row = [
            t.v0.x,
            t.v0.y,
            t.v0.z,
            t.e1.x,
            t.e1.y,
            t.e1.z,
            t.e2.x,
            t.e2.y,
            t.e2.z,
            f32::from_bits(t.original),
        ];
        for (k, w) in row.into_iter().enumerate() {
            words[k * len + lane] = w;
        }
    }
}

//! Any-hit batches traversed in steps with few branches, [`WAYS`] rays in turn (AVX2).
//!
//! Why: on trees that fit the caches a ray's any-hit traversal is a few node tests and a leaf
//! test (on `cornell_box.glb` about two nodes and one leaf), and the kernel of
//! [`super::traverse`] branches on each of their results: is the entry a leaf, how many
//! children were hit, does the leaf answer. Those branches follow the rays, not a pattern, and
//! a mispredicted one throws away the work after it. Here every hit child of a node is pushed
//! at once (a permutation of the eight references, from a table by the hit mask, stored eight
//! wide), so a step branches only on whether its entry is a node or a leaf, and on the end of
//! its ray. Each step of a ray waits on the one before (its stack), so several rays take steps
//! in turn and their chains overlap.
//!
//! Measured (the contender's batched occlusion, one thread; `docs/rays.md`). The first form
//! had no branch on the entry's kind either: each step tested its entry both as a node (a
//! leaf tested an empty node that no ray enters) and as a leaf (a node tested no lanes).
//! Against the branching kernel, medians over 18 to 36 processes: `cornell_box.glb`
//! incoherent rays 1.17x and probe rays 1.13x, the 100k atrium 1.39x and 1.13x. One ray alone
//! in that form was 0.86 to 1.0x (its chain has nothing to overlap with), 2 rays about 1.1x, 4
//! the best, 6 and 8 less; AVX-512's compress instruction instead of the table, the same. Then
//! the branch on the kind, one test a step, against those steps batch by batch in one process
//! (so that both meet the same machine): `cornell_box.glb` 1.11 to 1.16x (incoherent and probe
//! rays), the 100k atrium 1.03 to 1.06x, the 1M-triangle atrium (both prefetching) 1.00 to
//! 1.02x. In the cache the test a step did not need cost more than the mispredicted branch it
//! saved; beyond it, the step waits for memory either way.
//!
//! On trees beyond the cache (the 1M-triangle atrium), where the branching kernel interleaves
//! its rays (8 then) and prefetches, each step asks for the memory of the entry its ray takes
//! next: 1.14x that kernel on incoherent rays and 1.29x on probe rays (without the prefetch,
//! 1.02x and 1.22x); on trees in the cache the prefetch costs a fifth, so only trees beyond
//! 16 MiB take it ([`prefetches`]). The answers are the same bit for bit: whether any
//! triangle crosses the ray before its limit does not depend on the order of visits (tested
//! against every triangle and against the other kernels).

use super::float8::{LEAF, LeafTriangles, Node8};
use super::traverse::{TraversalRay, avx2_hit_mask};

/// Whether the steps prefetch on a tree of `bytes` ([`super::traverse::tree_bytes`]): beyond
/// 16 MiB. Measured against the steps without, batch by batch in one process (one thread, 1
/// MiB of L2 a core): the generated atrium's incoherent rays 1.04x at 100k triangles, 1.09x at
/// 200k and 400k, 1.14x at 1M, but its probe rays 0.93x, 0.94x, 0.98x and 1.01x. So not at the
/// sizes where closest hits start to interleave ([`super::traverse::interleaves`]).
pub fn prefetches(bytes: usize) -> bool {
    bytes > 16 << 20
}

/// Rays in flight (4 measured best, against 1, 2, 3, 5, 6 and 8; with the branch on the
/// entry's kind, against 2, 3, 6 and 8 on `cornell_box.glb`, and 6 the same as 4 on the 100k
/// and 1M atria, batch by batch in one process).
pub const WAYS: usize = 4;

/// References a ray's stack needs beyond [`super::traverse::stack_len`]: every push stores
/// eight.
pub const STACK_SLACK: usize = 8;

/// The length of the `stack` that [`any_batch`] takes for a tree of `stack_len`
/// ([`super::traverse::stack_len`]).
pub fn refs_len(stack_len: usize) -> usize {
    WAYS * (stack_len + STACK_SLACK)
}

/// Per 8-bit hit mask, the slots of its set bits from the highest down, then zeros: the
/// permutation that packs the hit children's references, so that the stack's top, taken
/// next, is the lowest hit slot.
///
/// Why that order: a node's slots hold its binary subtrees left first, and the binned SAH's
/// left side is the lower one along its split axis (`binned_sah`). Taking the lowest slot
/// first measured, against the highest first (in one process, batch by batch, one thread;
/// the single rays, whose kernel did not change, 0.99 to 1.00x): `cornell_box.glb` 1.04 to
/// 1.07x (incoherent rays) and 1.03 to 1.06x (probe rays), the 25k atrium 1.07 and 1.02x, the
/// 100k one 1.09 to 1.10x and 1.05x, the 1M one 1.12 and 1.09x. Probably the levels' own
/// shape: along Y the lower side is down, where floors and what stands on them are, so an
/// any-hit ray meets a blocker sooner there. Choosing the order per ray by the direction's
/// sign cost more than it could show (0.74 to 0.87x either way round). The answers do not
/// depend on the order.
#[repr(C, align(32))]
struct PackTable([[u32; 8]; 256]);

static PACK: PackTable = {
    let mut t = [[0u32; 8]; 256];
    let mut mask = 0;
    while mask < 256 {
        let (mut k, mut slot) = (0, 8);
        while slot > 0 {
            slot -= 1;
            if mask & (1 << slot) != 0 {
                t[mask][k] = slot as u32;
                k += 1;
            }
        }
        mask += 1;
    }
    PackTable(t)
};

/// Writes the references of the children of `node` that the ray enters before `t_max` from
/// `to` on, the highest slot first ([`PACK`]), with one 8-wide store (what follows them is
/// garbage above the stack's top), and returns how many.
///
/// # Safety
/// The CPU must have AVX2 and FMA; `to` must have room for 8 references.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn push_hit_children(node: &Node8, ray: &TraversalRay, t_max: f32, to: *mut u32) -> usize {
    use std::arch::x86_64::*;
    let mask = avx2_hit_mask(node, ray, t_max);
    // SAFETY: `child` is 32-byte aligned (at byte 192 of a 64-byte-aligned node), as is every
    // row of the table; the caller gives room for the store.
    unsafe {
        let refs = _mm256_load_si256(node.child.as_ptr() as *const __m256i);
        let order = _mm256_load_si256(PACK.0.as_ptr().add(mask as usize) as *const __m256i);
        _mm256_storeu_si256(to as *mut __m256i, _mm256_permutevar8x32_epi32(refs, order));
    }
    mask.count_ones() as usize
}

/// Whether each ray crosses a triangle with `t` in `(0, t_max)`, `out(i, blocked)` for ray `i`
/// (in the order rays finish), on a `stack` at least [`refs_len`] long. With `PREFETCH`
/// (trees far beyond the cache, see [`prefetches`]) each step asks for the memory of the entry
/// its ray takes next.
///
/// A `stack` shorter than [`refs_len`]`(`[`super::traverse::stack_len`]`(nodes))` may panic.
///
/// # Safety
/// The CPU must have AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
pub unsafe fn any_batch<const PREFETCH: bool>(
    nodes: &[Node8],
    leaves: &LeafTriangles,
    rays: &[TraversalRay],
    t_max: &[f32],
    stack: &mut [u32],
    mut out: impl FnMut(usize, bool),
) {
    use std::arch::x86_64::*;
    use std::hint::select_unpredictable as pick;
    assert_eq!(rays.len(), t_max.len(), "one t_max per ray");
    assert!(!nodes.is_empty(), "an empty tree");
    let depth = stack.len() / WAYS;
    // Room for a ray's first push (the root's children); every later push is checked.
    assert!(STACK_SLACK <= depth, "stack too short");
    let (base, st) = (nodes.as_ptr(), stack.as_mut_ptr());
    // Per way: the ray (`usize::MAX` when idle) and its stack's length.
    let mut ray = [usize::MAX; WAYS];
    let mut sp = [0usize; WAYS];
    let (mut fed, mut active) = (0, 0);
    // SAFETY: every stack access is below `depth` entries into its way's stack (a push, which
    // writes 8, is checked); a node is read only at an index the tree holds, a leaf's words
    // through `crossings_before`.
    unsafe {
        // A ray starts with the root's hit children on its stack: the root is a node, so its
        // step needs no leaf test.
        let start = |w: usize, ray: &mut [usize; WAYS], sp: &mut [usize; WAYS], fed: &mut usize| {
            if *fed < rays.len() {
                let i = *fed;
                ray[w] = i;
                *fed += 1;
                let (r, t) = (rays.get_unchecked(i), *t_max.get_unchecked(i));
                sp[w] = push_hit_children(&*base, r, t, st.add(w * depth));
                true
            } else {
                ray[w] = usize::MAX;
                false
            }
        };
        for w in 0..WAYS {
            active += start(w, &mut ray, &mut sp, &mut fed) as usize;
        }
        while active > 0 {
            for w in 0..WAYS {
                let i = ray[w];
                if i == usize::MAX {
                    continue;
                }
                let (r, t) = (rays.get_unchecked(i), *t_max.get_unchecked(i));
                let s = st.add(w * depth);
                let blocked = if sp[w] == 0 {
                    Some(false)
                } else {
                    sp[w] -= 1;
                    let entry = *s.add(sp[w]);
                    let answer = if entry & LEAF != 0 {
                        (leaves.crossings_before(entry, r.origin, r.dir, t) != 0).then_some(true)
                    } else {
                        // Never taken with a stack of `refs_len`; a shorter one panics here.
                        assert!(sp[w] + STACK_SLACK <= depth, "stack too short");
                        let node = &*base.add(entry as usize);
                        sp[w] += push_hit_children(node, r, t, s.add(sp[w]));
                        None
                    };
                    if PREFETCH && sp[w] > 0 {
                        // The entry this ray takes next, branch-free: a leaf's words or a node.
                        let top = *s.add(sp[w] - 1);
                        let (lp, _) = leaves.leaf_bytes(pick(top & LEAF != 0, top, LEAF));
                        let np = base.wrapping_add(top as usize) as *const i8;
                        let p = pick(top & LEAF != 0, lp, np);
                        for l in 0..4 {
                            _mm_prefetch::<_MM_HINT_T0>(p.wrapping_add(64 * l));
                        }
                    }
                    answer
                };
                if let Some(blocked) = blocked {
                    out(i, blocked);
                    if !start(w, &mut ray, &mut sp, &mut fed) {
                        active -= 1;
                    }
                }
            }
        }
    }
}

#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    use super::*;
    use crate::bvh::binned_sah;
    use crate::bvh::collapse::{BINARY_LEAF, WideTree};
    use crate::bvh::traverse::{Kernel, PreparedTriangle, Tree, brute_force, stack_len};
    use glam::Vec3A;
    use obvhs::aabb::Aabb;
    use rand::{Rng, SeedableRng};

    /// Random triangles of every size in a 10 m box, and axis-aligned walls on the box's faces
    /// (triangles lying on their boxes' faces).
    fn soup(rng: &mut impl Rng) -> Vec<[Vec3A; 3]> {
        let mut v = |s: f32| Vec3A::new(rng.random(), rng.random(), rng.random()) * s;
        let mut tris: Vec<[Vec3A; 3]> = (0..3_000)
            .map(|i| {
                let a = v(10.0);
                let size = [0.05, 0.5, 3.0][i % 3];
                [a, a + v(size), a + v(size)]
            })
            .collect();
        for axis in 0..3 {
            for side in [0.0, 10.0] {
                let corner = |u: f32, w: f32| {
                    let mut p = [u, w, u];
                    p[axis] = side;
                    p[(axis + 1) % 3] = w;
                    Vec3A::from_array(p)
                };
                tris.push([corner(0.0, 0.0), corner(10.0, 0.0), corner(0.0, 10.0)]);
            }
        }
        tris
    }

    /// The soup's tree, as the bake builds it, and its triangles in scene order.
    fn soup_tree(rng: &mut impl Rng) -> (WideTree, Vec<PreparedTriangle>) {
        let tris = soup(rng);
        let bvh2 = binned_sah::build_with_leaves_of(
            tris.len(),
            |i| {
                let [a, b, c] = tris[i];
                Aabb::new(a.min(b).min(c), a.max(b).max(c))
            },
            BINARY_LEAF,
        );
        let prepared = |i: u32| {
            let [a, b, c] = tris[i as usize];
            PreparedTriangle::new(a, b, c, i)
        };
        let all = (0..tris.len() as u32).map(prepared).collect();
        (WideTree::new(&bvh2, prepared), all)
    }

    /// Whether each ray is blocked, by testing every triangle: the closest crossing before the
    /// limit.
    fn blocked_by_brute_force(
        all: &[PreparedTriangle],
        rays: &[TraversalRay],
        t_max: &[f32],
    ) -> Vec<bool> {
        rays.iter()
            .zip(t_max)
            .map(|(r, &t)| brute_force(all, r, f32::INFINITY).is_some_and(|h| h.t < t))
            .collect()
    }

    /// The steps (prefetching or not) answer as testing every triangle does, and as the
    /// branching kernel does, for every batch size (fewer rays than ways too), with limits
    /// that fall exactly on a hit (not blocked: the limit is exclusive) and just beyond it
    /// (blocked).
    #[test]
    fn steps_answer_as_every_triangle_tested() {
        if !Kernel::Auto.avx2() {
            return;
        }
        let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
        let (wide, all) = soup_tree(&mut rng);
        let mut rays = Vec::new();
        let mut t_max = Vec::new();
        for i in 0..4_000 {
            let o = Vec3A::new(rng.random(), rng.random(), rng.random()) * 10.0;
            let d = if i % 4 == 0 {
                [Vec3A::X, Vec3A::NEG_Y, Vec3A::Z][i / 4 % 3]
            } else {
                Vec3A::new(rng.random(), rng.random(), rng.random()) * 2.0 - Vec3A::ONE
            }
            .normalize();
            let ray = TraversalRay::new(o, d, 10.0);
            let hit = brute_force(&all, &ray, f32::INFINITY).map_or(f32::INFINITY, |h| h.t);
            t_max.push(match i % 5 {
                0 => hit,
                1 => hit.next_up(),
                2 => 0.5,
                3 => 3.0,
                _ => f32::INFINITY,
            });
            rays.push(ray);
        }
        let want = blocked_by_brute_force(&all, &rays, &t_max);
        assert!(want.iter().filter(|b| **b).count() > 1_000);
        assert!(want.iter().filter(|b| !**b).count() > 1_000);
        let tree = Tree {
            tree: &wide,
            kernel: Kernel::Auto,
            beyond_cache: false,
        };
        let mut branching = vec![(0, 0.0); stack_len(&wide.nodes)];
        let mut refs = vec![0; refs_len(stack_len(&wide.nodes))];
        let mut start = 0;
        for len in (0..10).chain([255, 256, 257]).cycle() {
            if start >= rays.len() {
                break;
            }
            let end = (start + len).min(rays.len());
            let mut got = vec![None; end - start];
            let (batch, limits) = (&rays[start..end], &t_max[start..end]);
            let out = |i: usize, b| assert!(got[i].replace(b).is_none(), "ray {i} answered twice");
            // SAFETY: AVX2 and FMA were detected. With and without the prefetch, batch by batch.
            unsafe {
                if start % 2 == 0 {
                    any_batch::<true>(&wide.nodes, &wide.leaves, batch, limits, &mut refs, out)
                } else {
                    any_batch::<false>(&wide.nodes, &wide.leaves, batch, limits, &mut refs, out)
                }
            };
            for (k, g) in got.into_iter().enumerate() {
                let i = start + k;
                assert_eq!(
                    g,
                    Some(want[i]),
                    "ray {i}: {:?}, t_max {}",
                    rays[i],
                    t_max[i]
                );
                assert_eq!(
                    tree.any(&rays[i], t_max[i], &mut branching),
                    want[i],
                    "ray {i}"
                );
            }
            start = end;
        }
    }

    /// A stack too short for the tree panics instead of writing beyond it.
    #[test]
    fn a_short_stack_panics() {
        if !Kernel::Auto.avx2() {
            return;
        }
        let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
        let (wide, _) = soup_tree(&mut rng);
        let rays: Vec<_> = (0..64)
            .map(|_| {
                let o = Vec3A::new(rng.random(), rng.random(), rng.random()) * 10.0;
                TraversalRay::new(o, Vec3A::X, 10.0)
            })
            .collect();
        let t_max = [f32::INFINITY; 64];
        let run = |len: usize| {
            let mut refs = vec![0; len];
            // SAFETY: AVX2 and FMA were detected.
            let go = || unsafe {
                any_batch::<false>(
                    &wide.nodes,
                    &wide.leaves,
                    &rays,
                    &t_max,
                    &mut refs,
                    |_, _| {},
                )
            };
            std::panic::catch_unwind(std::panic::AssertUnwindSafe(go))
        };
        let message = run(WAYS * STACK_SLACK).expect_err("a stack of 8 references a ray");
        assert_eq!(message.downcast_ref::<&str>(), Some(&"stack too short"));
        // Long enough, the same rays run.
        assert!(run(refs_len(stack_len(&wide.nodes))).is_ok());
    }
}

//! The scene's BVH: 8-wide nodes with float boxes ([`float8`]) over the recentred triangles,
//! traversed on the CPU by our own kernel ([`traverse`], which says why). They are collapsed
//! ([`collapse`], priced for this kernel) from a binary tree that our binned-SAH builder
//! makes ([`binned_sah`], which says why) rather than obvhs's PLOC; the GPU backend traverses
//! that binary tree.
//!
//! Tried and not kept (`docs/rays.md`): building the 8-wide tree top down, splitting the child
//! with the largest area until there are eight (as Embree does). It built the 1M-triangle atrium
//! 1.4 (one thread) to 2 times (two) faster, with no collapse and no single-primitive leaves, but
//! its trees traversed up to 10% slower than the collapsed ones on `cornell_box.glb`; a bake
//! spends far more on rays than on its tree.
//!
//! Each leaf triangle carries its index in the scene. Rays start at `t = 0`: callers offset
//! their origins by [`SceneBvh::epsilon`] along the surface normal to avoid self-hits.

use crate::scene::Scene;
use collapse::WideTree;
use glam::{Vec3, Vec3A};
use lpnn_core::ray::{Hit, Ray, RayQuery};
use obvhs::aabb::Aabb;
use obvhs::triangle::Triangle;
use traverse::{Kernel, LANES, PreparedTriangle, TraversalRay, Tree, TriangleHit};

pub mod any_hit;
pub mod binned_sah;
pub mod collapse;
pub mod float8;
pub mod traverse;

/// A built BVH over a scene's triangles.
pub struct SceneBvh {
    wide: WideTree,
    stack_len: usize,
    kernel: Kernel,
    /// The tree is beyond the per-core cache ([`traverse::interleaves`]): batched closest hits
    /// interleave their rays, and the branching kernel asks for hit children's memory ahead.
    beyond_cache: bool,
    /// Batched occlusion's steps prefetch ([`any_hit::prefetches`]).
    prefetch_any: bool,
    epsilon: f32,
    /// See [`SceneBvh::reach`].
    reach: f32,
    /// The binary tree the wide one came from, kept only when a GPU will upload it.
    binary: Option<obvhs::bvh2::Bvh2>,
}

/// The scene's triangles as obvhs primitives, in scene order (local frame).
pub fn obvhs_triangles(scene: &Scene) -> Vec<Triangle> {
    scene
        .positions
        .iter()
        .map(|t| Triangle {
            v0: t[0].into(),
            v1: t[1].into(),
            v2: t[2].into(),
        })
        .collect()
}

/// The bounds of the scene's triangles, in scene order (local frame): what the binned-SAH
/// builder takes, for the CPU's tree and the GPU's alike.
pub fn triangle_aabbs(scene: &Scene) -> Vec<Aabb> {
    use rayon::prelude::*;
    scene.positions.par_iter().map(triangle_aabb).collect()
}

fn triangle_aabb(t: &[Vec3; 3]) -> Aabb {
    let [a, b, c] = t.map(Vec3A::from);
    Aabb::new(a.min(b).min(c), a.max(b).max(c))
}

/// The largest coordinate magnitude of the scene's bounds (see [`TraversalRay::new`]); 0 for an
/// empty scene, whose bounds are infinite and which has no boxes to widen.
fn reach(scene: &Scene) -> f32 {
    let r = scene
        .bounds_min
        .abs()
        .max(scene.bounds_max.abs())
        .max_element();
    if r.is_finite() { r } else { 0.0 }
}

impl SceneBvh {
    /// Builds the BVH. The importer refuses scenes beyond [`crate::scene::MAX_TRIANGLES`].
    pub fn build(scene: &Scene) -> SceneBvh {
        Self::build_with(scene, false)
    }

    /// Builds the BVH and keeps the binary tree it is converted from (32 bytes a node, about
    /// two nodes a triangle), which the GPU backend then uploads. Runs that stay on the CPU use
    /// [`SceneBvh::build`].
    pub fn build_keeping_binary(scene: &Scene) -> SceneBvh {
        Self::build_with(scene, true)
    }

    fn build_with(scene: &Scene, keep_binary: bool) -> SceneBvh {
        // The GPU traverses the binary tree itself, one triangle a leaf.
        let max_leaf = if keep_binary {
            1
        } else {
            collapse::BINARY_LEAF
        };
        let bvh2 = binned_sah::build_with_leaves_of(
            scene.positions.len(),
            |i| triangle_aabb(&scene.positions[i]),
            max_leaf,
        );
        let wide = WideTree::new(&bvh2, |i| {
            let [a, b, c] = scene.positions[i as usize].map(Vec3A::from);
            PreparedTriangle::new(a, b, c, i)
        });
        let extent = (scene.bounds_max - scene.bounds_min).max_element();
        let bytes = traverse::tree_bytes(&wide);
        SceneBvh {
            stack_len: traverse::stack_len_of_depth(wide.depth),
            beyond_cache: traverse::interleaves(bytes),
            prefetch_any: any_hit::prefetches(bytes),
            wide,
            kernel: Kernel::Auto,
            epsilon: 1e-5 * extent.max(1.0),
            reach: reach(scene),
            binary: keep_binary.then_some(bvh2),
        }
    }

    /// The binary tree, when built with [`SceneBvh::build_keeping_binary`] (one triangle per
    /// leaf, primitive indices into the scene's triangles).
    pub fn binary(&self) -> Option<&obvhs::bvh2::Bvh2> {
        self.binary.as_ref()
    }

    /// The same tree traversed by the given kernel (tests compare the portable one with AVX2).
    pub fn with_kernel(mut self, kernel: Kernel) -> SceneBvh {
        self.kernel = kernel;
        self
    }

    /// The same tree traversed as if it were beyond the cache or not, whatever its size:
    /// batched closest hits interleaving their rays, the branching kernel prefetching hit
    /// children, and batched occlusion prefetching
    /// (measurements and tests; the build chooses by [`traverse::interleaves`] and
    /// [`any_hit::prefetches`]). The answers are the same either way.
    pub fn with_interleave(mut self, beyond_cache: bool) -> SceneBvh {
        self.beyond_cache = beyond_cache;
        self.prefetch_any = beyond_cache;
        self
    }

    /// Whether batched closest hits interleave their rays (trees beyond the per-core cache).
    pub fn interleaves(&self) -> bool {
        self.beyond_cache
    }

    /// Whether batched occlusion prefetches (trees far beyond the per-core cache).
    pub fn prefetches_any(&self) -> bool {
        self.prefetch_any
    }

    fn tree(&self) -> Tree<'_> {
        Tree {
            tree: &self.wide,
            kernel: self.kernel,
            beyond_cache: self.beyond_cache,
        }
    }

    /// Runs `f` with the thread's scratch for batches (kept between queries: zeroing a fresh
    /// traversal stack cost about 3% of a single ray's traversal, and allocating the prepared
    /// rays of every batch about as much), its stack `lanes` rays deep. Its contents are never
    /// read before they are written.
    #[inline(always)]
    fn with_scratch<R>(&self, lanes: usize, f: impl FnOnce(&mut Scratch) -> R) -> R {
        thread_local! {
            static SCRATCH: std::cell::Cell<Scratch> = const { std::cell::Cell::new(Scratch::EMPTY) };
        }
        let len = self.stack_len * lanes;
        let mut scratch = SCRATCH.take();
        if scratch.stack.len() < len {
            scratch.stack.resize(len, (0, 0.0));
        }
        let refs = any_hit::refs_len(self.stack_len);
        if scratch.refs.len() < refs {
            scratch.refs.resize(refs, 0);
        }
        let r = f(&mut scratch);
        SCRATCH.set(scratch);
        r
    }

    /// Runs `f` with a traversal stack one ray deep: the thread's own (a single `Vec`, which
    /// is cheaper to take and put back for every ray than the batches' scratch).
    #[inline(always)]
    fn with_stack<R>(&self, f: impl FnOnce(&mut [(u32, f32)]) -> R) -> R {
        thread_local! {
            static STACK: std::cell::Cell<Vec<(u32, f32)>> = const { std::cell::Cell::new(Vec::new()) };
        }
        let mut stack = STACK.take();
        if stack.len() < self.stack_len {
            stack.resize(self.stack_len, (0, 0.0));
        }
        let r = f(&mut stack[..self.stack_len]);
        STACK.set(stack);
        r
    }

    /// The hit in the scene's terms.
    fn scene_hit(&self, hit: TriangleHit, dir: Vec3, normal: Vec3) -> Hit {
        Hit {
            t: hit.t,
            triangle: hit.triangle,
            u: hit.u,
            v: hit.v,
            normal,
            front_face: normal.dot(dir) < 0.0,
        }
    }

    /// Every triangle as the traversal holds it, in the scene's order (for the GPU's wide-tree
    /// measurement, which collapses the binary tree its own way).
    #[cfg_attr(not(feature = "gpu"), allow(dead_code))]
    pub(crate) fn prepared_triangles(&self) -> Vec<PreparedTriangle> {
        self.wide.triangles()
    }

    /// What [`TraversalRay::new`] takes for this tree: the largest coordinate magnitude of
    /// its triangles.
    pub fn reach(&self) -> f32 {
        self.reach
    }

    /// Offset for ray origins leaving a surface, metres (scaled with the scene's size).
    pub fn epsilon(&self) -> f32 {
        self.epsilon
    }
}

/// Batches are cut into pieces of this many rays (a traversal stack per lane and the prepared
/// rays stay in the first-level cache).
const BATCH: usize = 256;

impl RayQuery for SceneBvh {
    fn closest_hit(&self, origin: Vec3, dir: Vec3, t_max: f32) -> Option<Hit> {
        let ray = TraversalRay::new(origin.into(), dir.into(), self.reach);
        let hit = self.with_stack(|s| self.tree().closest(&ray, t_max, s))?;
        let normal = self
            .wide
            .leaves
            .normal_from_words(hit.leaf, hit.lane as usize);
        Some(self.scene_hit(hit, dir, normal))
    }

    fn occluded(&self, origin: Vec3, dir: Vec3, t_max: f32) -> bool {
        let ray = TraversalRay::new(origin.into(), dir.into(), self.reach);
        self.with_stack(|s| self.tree().any(&ray, t_max, s))
    }

    fn closest_hits(&self, rays: &[Ray], hits: &mut [Option<Hit>]) {
        assert_eq!(rays.len(), hits.len(), "one hit per ray");
        let len = self.stack_len * LANES;
        self.with_scratch(LANES, |s| {
            for (rays, hits) in rays.chunks(BATCH).zip(hits.chunks_mut(BATCH)) {
                s.prepare(rays, self.reach);
                s.found.resize(rays.len(), None);
                let stack = &mut s.stack[..len];
                self.tree()
                    .closest_batch(&s.rays, &s.t_max, stack, &mut s.found);
                for ((h, f), r) in hits.iter_mut().zip(&s.found).zip(rays) {
                    *h = f.map(|f| {
                        let normal = self.wide.leaves.normal(f.leaf, f.lane as usize);
                        self.scene_hit(f, r.dir, normal)
                    });
                }
            }
        })
    }

    fn occluded_many(&self, rays: &[Ray], blocked: &mut [bool]) {
        assert_eq!(rays.len(), blocked.len(), "one answer per ray");
        let len = self.stack_len * LANES;
        self.with_scratch(LANES, |s| {
            for (rays, blocked) in rays.chunks(BATCH).zip(blocked.chunks_mut(BATCH)) {
                s.prepare(rays, self.reach);
                #[cfg(target_arch = "x86_64")]
                if rays.len() > 1 && !self.wide.nodes.is_empty() && self.kernel.avx2() {
                    let (nodes, leaves) = (&self.wide.nodes[..], &self.wide.leaves);
                    let refs = &mut s.refs[..any_hit::refs_len(self.stack_len)];
                    let out = |i, b| blocked[i] = b;
                    // SAFETY: the CPU has AVX2 and FMA.
                    unsafe {
                        if self.prefetch_any {
                            any_hit::any_batch::<true>(nodes, leaves, &s.rays, &s.t_max, refs, out)
                        } else {
                            any_hit::any_batch::<false>(nodes, leaves, &s.rays, &s.t_max, refs, out)
                        }
                    };
                    continue;
                }
                let stack = &mut s.stack[..len];
                self.tree().any_batch(&s.rays, &s.t_max, stack, blocked);
            }
        })
    }
}

/// A thread's buffers for queries: the traversal stack, the branch-free any-hit's stacks
/// ([`any_hit`]), a batch's prepared rays, their limits and their hits.
#[derive(Default)]
struct Scratch {
    stack: Vec<(u32, f32)>,
    refs: Vec<u32>,
    rays: Vec<TraversalRay>,
    t_max: Vec<f32>,
    found: Vec<Option<TriangleHit>>,
}

impl Scratch {
    const EMPTY: Scratch = Scratch {
        stack: Vec::new(),
        refs: Vec::new(),
        rays: Vec::new(),
        t_max: Vec::new(),
        found: Vec::new(),
    };

    /// Prepares `rays` and their limits.
    fn prepare(&mut self, rays: &[Ray], reach: f32) {
        self.rays.clear();
        self.t_max.clear();
        for r in rays {
            self.rays
                .push(TraversalRay::new(r.origin.into(), r.dir.into(), reach));
            self.t_max.push(r.t_max);
        }
    }
}

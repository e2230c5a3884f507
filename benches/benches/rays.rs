//! Closest-hit and occlusion rays per second, multithreaded, on the same incoherent rays, on
//! cornell_box.glb and the generated 1M-triangle atrium:
//! - `SceneBvh` ray by ray (`closest_hit`, `occluded`) and batched (`closest_hits`,
//!   `occluded_many`, 256 rays per call as the integrator sends them);
//! - baselines in the same run: obvhs's own CWBVH traversal over obvhs's collapse of the same
//!   binary tree, and over the tree of obvhs's PLOC builder.
//!
//! And the BVH build (`bvh_build/`) on both scenes: `SceneBvh::build` (binned SAH, our collapse,
//! the leaves' columns) against, in the same run, obvhs's PLOC build at medium quality with its
//! collapse, and our binary tree with obvhs's collapse (what the bake built before).

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use lpnn_bake::bvh::{SceneBvh, binned_sah};
use lpnn_bake::scene::Scene;
use lpnn_benches::{atrium, incoherent_queries, shared_scene};
use lpnn_core::ray::{Ray, RayQuery};
use obvhs::cwbvh::CwBvh;
use obvhs::ray::RayHit;
use obvhs::triangle::Triangle;
use rayon::prelude::*;
use std::time::Duration;

const RAYS: usize = 200_000;
/// Rays per batched call, as the integrator sends a probe's directions.
const BATCH: usize = 256;

/// obvhs's traversal of a CWBVH, with its triangles in leaf order.
fn obvhs_closest(bvh: &CwBvh, tris: &[Triangle], rays: &[Ray]) -> usize {
    rays.par_iter()
        .filter(|r| {
            let mut hit = RayHit::none();
            let ray = obvhs::ray::Ray::new_inf(r.origin.into(), r.dir.into());
            bvh.ray_traverse(ray, &mut hit, |r, id| tris[id].intersect(r))
        })
        .count()
}

fn leaf_ordered(bvh: &CwBvh, tris: &[Triangle]) -> Vec<Triangle> {
    bvh.primitive_indices
        .iter()
        .map(|i| tris[*i as usize])
        .collect()
}

fn bench_scene(c: &mut Criterion, label: &str, scene: &Scene) {
    let bvh = SceneBvh::build(scene);
    let tris = lpnn_bake::bvh::obvhs_triangles(scene);
    let aabbs = lpnn_bake::bvh::triangle_aabbs(scene);
    let same_tree =
        obvhs::cwbvh::bvh2_to_cwbvh::bvh2_to_cwbvh(&binned_sah::build(&aabbs), 3, true, false);
    let same_tree_tris = leaf_ordered(&same_tree, &tris);
    let ploc = obvhs::cwbvh::builder::build_cwbvh_from_tris(
        &tris,
        obvhs::BvhBuildParams::medium_build(),
        &mut Duration::default(),
    );
    let ploc_tris = leaf_ordered(&ploc, &tris);
    let closest: Vec<Ray> = incoherent_queries(scene, RAYS, 1);
    let shadow: Vec<Ray> = closest.iter().map(|r| Ray { t_max: 5.0, ..*r }).collect();

    let mut g = c.benchmark_group(format!("rays/{label}"));
    g.throughput(Throughput::Elements(RAYS as u64));
    g.sample_size(10);
    g.bench_function(BenchmarkId::new("closest_hit", "ray_by_ray"), |b| {
        b.iter(|| {
            closest
                .par_iter()
                .filter(|r| bvh.closest_hit(r.origin, r.dir, r.t_max).is_some())
                .count()
        })
    });
    g.bench_function(BenchmarkId::new("closest_hit", "batched"), |b| {
        b.iter(|| {
            closest
                .par_chunks(BATCH)
                .map(|rays| {
                    let mut hits = vec![None; rays.len()];
                    bvh.closest_hits(rays, &mut hits);
                    hits.iter().flatten().count()
                })
                .sum::<usize>()
        })
    });
    g.bench_function(BenchmarkId::new("closest_hit", "obvhs_same_tree"), |b| {
        b.iter(|| obvhs_closest(&same_tree, &same_tree_tris, &closest))
    });
    g.bench_function(BenchmarkId::new("closest_hit", "obvhs_ploc"), |b| {
        b.iter(|| obvhs_closest(&ploc, &ploc_tris, &closest))
    });
    g.bench_function(BenchmarkId::new("occlusion", "ray_by_ray"), |b| {
        b.iter(|| {
            shadow
                .par_iter()
                .filter(|r| bvh.occluded(r.origin, r.dir, r.t_max))
                .count()
        })
    });
    g.bench_function(BenchmarkId::new("occlusion", "batched"), |b| {
        b.iter(|| {
            shadow
                .par_chunks(BATCH)
                .map(|rays| {
                    let mut blocked = vec![false; rays.len()];
                    bvh.occluded_many(rays, &mut blocked);
                    blocked.iter().filter(|b| **b).count()
                })
                .sum::<usize>()
        })
    });
    g.finish();
}

fn bench_build(c: &mut Criterion, label: &str, scene: &Scene) {
    let tris = lpnn_bake::bvh::obvhs_triangles(scene);
    let mut g = c.benchmark_group(format!("bvh_build/{label}"));
    g.sample_size(10);
    g.bench_function("scene_bvh", |b| b.iter(|| SceneBvh::build(scene)));
    g.bench_function("binned_sah_obvhs_collapse", |b| {
        b.iter(|| {
            let aabbs = lpnn_bake::bvh::triangle_aabbs(scene);
            obvhs::cwbvh::bvh2_to_cwbvh::bvh2_to_cwbvh(&binned_sah::build(&aabbs), 3, true, false)
        })
    });
    g.bench_function("obvhs_ploc_medium", |b| {
        b.iter(|| {
            obvhs::cwbvh::builder::build_cwbvh_from_tris(
                &tris,
                obvhs::BvhBuildParams::medium_build(),
                &mut Duration::default(),
            )
        })
    });
    g.finish();
}

fn rays(c: &mut Criterion) {
    let cornell = shared_scene("cornell_box.glb");
    let atrium = atrium(1_000_000);
    bench_scene(c, "cornell_box", &cornell);
    bench_scene(c, "atrium_1m", &atrium);
    bench_build(c, "cornell_box", &cornell);
    bench_build(c, "atrium_1m", &atrium);
}

criterion_group!(benches, rays);
criterion_main!(benches);

//! Closest-hit and occlusion rays per second, multithreaded, on the same incoherent rays:
//! `SceneBvh` (binned-SAH tree, obvhs CWBVH traversal) against the baseline of obvhs's own
//! PLOC-built CWBVH (same traversal, other builder), on cornell_box.glb and the generated
//! 1M-triangle atrium.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use glam::Vec3;
use lpnn_bake::bvh::SceneBvh;
use lpnn_bake::scene::Scene;
use lpnn_benches::{atrium, incoherent_rays, shared_scene};
use lpnn_core::ray::RayQuery;
use obvhs::ray::{Ray, RayHit};
use obvhs::triangle::Triangle;
use rayon::prelude::*;
use std::hint::black_box;
use std::time::Duration;

const RAYS: usize = 200_000;

fn bench_scene(c: &mut Criterion, label: &str, scene: &Scene) {
    let bvh = SceneBvh::build(scene);
    let tris = lpnn_bake::bvh::obvhs_triangles(scene);
    let ploc = obvhs::cwbvh::builder::build_cwbvh_from_tris(
        &tris,
        obvhs::BvhBuildParams::medium_build(),
        &mut Duration::default(),
    );
    let ploc_tris: Vec<Triangle> = ploc
        .primitive_indices
        .iter()
        .map(|i| tris[*i as usize])
        .collect();
    let rays = incoherent_rays(scene, RAYS, 1);
    let mut g = c.benchmark_group(format!("rays/{label}"));
    g.throughput(Throughput::Elements(RAYS as u64));
    g.sample_size(10);
    g.bench_function(BenchmarkId::new("closest_hit", "cwbvh"), |b| {
        b.iter(|| {
            rays.par_iter()
                .filter(|(o, d)| bvh.closest_hit(*o, *d, f32::INFINITY).is_some())
                .count()
        })
    });
    g.bench_function(BenchmarkId::new("closest_hit", "ploc_baseline"), |b| {
        b.iter(|| {
            rays.par_iter()
                .filter(|(o, d)| {
                    let mut hit = RayHit::none();
                    ploc.ray_traverse(Ray::new_inf((*o).into(), (*d).into()), &mut hit, |r, id| {
                        ploc_tris[id].intersect(r)
                    })
                })
                .count()
        })
    });
    g.bench_function(BenchmarkId::new("occlusion", "cwbvh"), |b| {
        b.iter(|| {
            rays.par_iter()
                .filter(|(o, d)| bvh.occluded(*o, *d, 5.0))
                .count()
        })
    });
    g.finish();
    black_box(Vec3::ZERO);
}

fn rays(c: &mut Criterion) {
    bench_scene(c, "cornell_box", &shared_scene("cornell_box.glb"));
    bench_scene(c, "atrium_1m", &atrium(1_000_000));
}

criterion_group!(benches, rays);
criterion_main!(benches);

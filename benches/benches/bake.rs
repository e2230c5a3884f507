//! The bake of 1,000 candidates at 256 directions and 2 bounces on cornell_box.glb, with the
//! 64-direction bake as the baseline in the same run (cost should scale with directions).

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use glam::Vec3;
use indicatif::ProgressBar;
use lpnn_bake::backend::{BakeBackend, CpuBackend};
use lpnn_bake::bvh::SceneBvh;
use lpnn_bake::radiance::{RadianceSettings, Tracer};
use lpnn_bake::sky::Sky;
use lpnn_benches::shared_scene;

fn bake(c: &mut Criterion) {
    let scene = shared_scene("cornell_box.glb");
    let bvh = SceneBvh::build(&scene);
    let tracer = Tracer::new(&scene, &bvh, &Sky::None);
    // 10 x 10 x 10 candidates inside the box (its bounds shrunk by 10%).
    let (lo, hi) = (scene.bounds_min * 0.9, scene.bounds_max * 0.9);
    let step = (hi - lo) / 9.0;
    let points: Vec<Vec3> = (0..1000u32)
        .map(|i| lo + step * Vec3::new((i % 10) as f32, ((i / 10) % 10) as f32, (i / 100) as f32))
        .collect();
    let ids: Vec<u64> = (0..1000).collect();
    let mut g = c.benchmark_group("bake/cornell_box_1000");
    g.sample_size(10);
    g.throughput(Throughput::Elements(1000));
    for samples in [64u32, 256] {
        let s = RadianceSettings {
            samples,
            bounces: 2,
            seed: 0,
        };
        g.bench_function(BenchmarkId::new("samples", samples), |b| {
            b.iter(|| CpuBackend.bake(&tracer, &points, &ids, &s, &ProgressBar::hidden()))
        });
    }
    g.finish();
}

criterion_group!(benches, bake);
criterion_main!(benches);

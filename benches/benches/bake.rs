//! The bake of 1,000 candidates at 256 directions and 2 bounces on cornell_box.glb, and of 100
//! candidates on the generated 1M-triangle atrium, each with the 64-direction bake as the
//! baseline in the same run (cost should scale with directions). And the whole job of
//! `lpnn bake --method lpnn --no-eval` on a generated 100k-triangle atrium with about 10k
//! candidates at 256 directions (target: 10 s on 2 cores), with and without the polish, beside
//! the same job with uniform placement (the bake alone) as its baseline.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use glam::Vec3;
use lpnn_bake::backend::{BakeBackend, CpuBackend};
use lpnn_bake::bvh::SceneBvh;
use lpnn_bake::scene::Scene;
use lpnn_bake::trace::radiance::{RadianceSettings, Tracer};
use lpnn_bake::trace::sky::Sky;
use lpnn_benches::{atrium, shared_scene};

/// `n` candidates on a regular grid inside the scene's bounds shrunk by 10%.
fn grid_points(scene: &Scene, per_axis: u32) -> Vec<Vec3> {
    let (lo, hi) = (scene.bounds_min * 0.9, scene.bounds_max * 0.9);
    let step = (hi - lo) / (per_axis - 1) as f32;
    (0..per_axis.pow(3))
        .map(|i| {
            let (x, y, z) = (
                i % per_axis,
                (i / per_axis) % per_axis,
                i / per_axis / per_axis,
            );
            lo + step * Vec3::new(x as f32, y as f32, z as f32)
        })
        .collect()
}

fn bake_scene(c: &mut Criterion, label: &str, scene: &Scene, per_axis: u32) {
    let bvh = SceneBvh::build(scene);
    let tracer = Tracer::new(scene, &bvh, &Sky::None);
    let points = grid_points(scene, per_axis);
    let ids: Vec<u64> = (0..points.len() as u64).collect();
    let mut g = c.benchmark_group(format!("bake/{label}_{}", points.len()));
    g.sample_size(10);
    g.throughput(Throughput::Elements(points.len() as u64));
    for samples in [64u32, 256] {
        let s = RadianceSettings {
            samples,
            bounces: 2,
            seed: 0,
        };
        g.bench_function(BenchmarkId::new("samples", samples), |b| {
            b.iter(|| {
                CpuBackend
                    .bake(&tracer, &points, &ids, &s, &|_| {})
                    .unwrap()
            })
        });
    }
    g.finish();
}

fn bake(c: &mut Criterion) {
    bake_scene(c, "cornell_box", &shared_scene("cornell_box.glb"), 10);
    // Candidates across the hall: some fall inside pillars and crates, as in a real lattice
    // before classification.
    bake_scene(c, "atrium_1m", &atrium(1_000_000), 5);
}

fn job(c: &mut Criterion) {
    use lpnn_bake::chain::ChainSettings;
    use lpnn_bake::job::{BakeJob, JobTarget, bake_layout};
    use lpnn_core::candidates::Density;
    use lpnn_core::progress::Progress;
    let scene = atrium(100_000);
    let bvh = SceneBvh::build(&scene);
    // 40 x 12 x 30 m at 0.75 m: 53 x 16 x 40 = 33,920 cells; 1.1 m gives 37 x 11 x 28 = 11,396.
    let mut chain = ChainSettings {
        density: Density::Spacing(1.1),
        ..Default::default()
    };
    chain.radiance.samples = 256;
    let j = BakeJob {
        chain,
        target: JobTarget::Rt(0.5),
        evaluate: false,
        ..Default::default()
    };
    let lpnn = lpnn_score::Lpnn::builtin(lpnn_core::select::SelectRule::Spread, 2)
        .unwrap()
        .with_polish(false);
    // What `lpnn bake` places by default.
    let polished = lpnn_score::Lpnn::builtin(lpnn_core::select::SelectRule::Spread, 2)
        .unwrap()
        .with_polish(true);
    let mut g = c.benchmark_group("job/atrium_100k");
    g.sample_size(10);
    for (name, m) in [
        ("lpnn", &lpnn as &dyn lpnn_core::placement::PlacementMethod),
        ("lpnn_polish", &polished),
        ("uniform_baseline", &lpnn_core::placement::Uniform),
    ] {
        g.bench_function(name, |b| {
            b.iter(|| {
                let out = bake_layout(
                    &Tracer::new(&scene, &bvh, &Sky::None),
                    &CpuBackend,
                    &j,
                    m,
                    &Progress::quiet(),
                )
                .unwrap();
                assert!(out.layout.provenance.free_candidates > 9_000);
                out
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bake, job);
criterion_main!(benches);

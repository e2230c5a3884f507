//! The GPU backend beside the CPU in the same run: closest hits of 1M incoherent rays on the
//! generated 1M-triangle atrium (rays per second; the BVH2 kernel the backend uses and the
//! CPU's 8-wide tree traversed by `closest_hit_cwbvh.wgsl`), and the bake of 1,000 candidates at 256
//! directions and 2 bounces on cornell_box.glb. Without a Vulkan adapter it says so and
//! measures the CPU only. On lavapipe (a software adapter) the GPU is slower than the CPU
//! path; the ratio is recorded as it is (README, "Speed").

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use glam::Vec3;
use lpnn_bake::backend::gpu::{AdapterChoice, GpuBackend, GpuDevice};
use lpnn_bake::backend::{BakeBackend, CpuBackend};
use lpnn_bake::bvh::SceneBvh;
use lpnn_bake::trace::radiance::{RadianceSettings, Tracer};
use lpnn_bake::trace::sky::Sky;
use lpnn_benches::{atrium, incoherent_queries, shared_scene};
use lpnn_core::ray::{Ray, RayQuery};

fn device() -> Option<GpuDevice> {
    match GpuDevice::open(AdapterChoice::Any) {
        Ok(d) => {
            eprintln!("GPU: {}", d.adapter());
            Some(d)
        }
        Err(e) => {
            eprintln!("GPU benches skipped: {e}");
            None
        }
    }
}

fn rays(c: &mut Criterion) {
    let scene = atrium(1_000_000);
    let bvh = SceneBvh::build_keeping_binary(&scene);
    let tracer = Tracer::new(&scene, &bvh, &Sky::None);
    let rays: Vec<Ray> = incoherent_queries(&scene, 1 << 20, 1);
    let mut g = c.benchmark_group("gpu/closest_hits_atrium_1m");
    g.sample_size(10);
    g.throughput(Throughput::Elements(rays.len() as u64));
    g.bench_function("cpu", |b| {
        let mut hits = vec![None; rays.len()];
        b.iter(|| {
            use rayon::prelude::*;
            rays.par_chunks(4096)
                .zip(hits.par_chunks_mut(4096))
                .for_each(|(r, h)| bvh.closest_hits(r, h))
        })
    });
    if let Some(dev) = device() {
        // obvhs's compressed wide tree of the same binary tree, on the same device.
        {
            let wide =
                lpnn_bake::backend::gpu::cwbvh::CwbvhTracer::new(&dev, &bvh).expect("upload");
            g.bench_function("gpu_cwbvh", |b| {
                b.iter(|| wide.trace_closest(&rays).expect("trace"))
            });
        }
        let gpu = GpuBackend::new(dev, &tracer).expect("upload");
        g.bench_function("gpu", |b| {
            b.iter(|| gpu.trace_closest(&tracer, &rays).expect("trace"))
        });
    }
    g.finish();
}

fn bake(c: &mut Criterion) {
    let scene = shared_scene("cornell_box.glb");
    let bvh = SceneBvh::build_keeping_binary(&scene);
    let tracer = Tracer::new(&scene, &bvh, &Sky::None);
    let (lo, hi) = (scene.bounds_min * 0.9, scene.bounds_max * 0.9);
    let points: Vec<Vec3> = (0..1000u32)
        .map(|i| {
            let (x, y, z) = (i % 10, (i / 10) % 10, i / 100);
            lo + (hi - lo) * Vec3::new(x as f32, y as f32, z as f32) / 9.0
        })
        .collect();
    let ids: Vec<u64> = (0..points.len() as u64).collect();
    let s = RadianceSettings {
        samples: 256,
        bounces: 2,
        seed: 0,
    };
    let mut g = c.benchmark_group("gpu/bake_cornell_box_1000");
    g.sample_size(10);
    g.throughput(Throughput::Elements(points.len() as u64));
    g.bench_function(BenchmarkId::new("backend", "cpu"), |b| {
        b.iter(|| {
            CpuBackend
                .bake(&tracer, &points, &ids, &s, &|_| {})
                .unwrap()
        })
    });
    if let Some(dev) = device() {
        let gpu = GpuBackend::new(dev, &tracer).expect("upload");
        g.bench_function(BenchmarkId::new("backend", "gpu"), |b| {
            b.iter(|| gpu.bake(&tracer, &points, &ids, &s, &|_| {}).unwrap())
        });
    }
    g.finish();
}

/// The 10k-candidate, 256-direction bake of a generated 100k-triangle level, on a hardware
/// GPU only (lavapipe would take minutes per sample): the goal is under 1 s.
fn bake_large(c: &mut Criterion) {
    let Some(dev) = device() else { return };
    if dev.is_software() {
        eprintln!("gpu/bake_atrium_100k: skipped on a software adapter");
        return;
    }
    let scene = atrium(100_000);
    let bvh = SceneBvh::build_keeping_binary(&scene);
    let tracer = Tracer::new(&scene, &bvh, &Sky::None);
    let (lo, hi) = (scene.bounds_min * 0.95, scene.bounds_max * 0.95);
    let points: Vec<Vec3> = (0..10_000u32)
        .map(|i| {
            let (x, y, z) = (i % 25, (i / 25) % 16, i / 400);
            lo + (hi - lo) * Vec3::new(x as f32 / 24.0, y as f32 / 15.0, z as f32 / 24.0)
        })
        .collect();
    let ids: Vec<u64> = (0..points.len() as u64).collect();
    let s = RadianceSettings {
        samples: 256,
        bounces: 2,
        seed: 0,
    };
    let gpu = GpuBackend::new(dev, &tracer).expect("upload");
    let mut g = c.benchmark_group("gpu/bake_atrium_100k_10000");
    g.sample_size(10);
    g.throughput(Throughput::Elements(points.len() as u64));
    g.bench_function(BenchmarkId::new("backend", "gpu"), |b| {
        b.iter(|| gpu.bake(&tracer, &points, &ids, &s, &|_| {}).unwrap())
    });
    g.bench_function(BenchmarkId::new("backend", "cpu"), |b| {
        b.iter(|| {
            CpuBackend
                .bake(&tracer, &points, &ids, &s, &|_| {})
                .unwrap()
        })
    });
    g.finish();
}

criterion_group!(benches, rays, bake, bake_large);
criterion_main!(benches);

//! Tetrahedralization and interpolation. Targets (2 cores): 10k random points in 0.06 s, the
//! 10x10x10 grid in 0.025 s, 100k random points in 1 s, 100k of a lattice's f32 points (what a
//! placement keeps; the same build on 100k random points is its baseline) in 1 s too; locating and interpolating 1M queries
//! in 0.5 s. The baseline in the same run is the same build on 1k random points (cost per
//! point should stay near-constant with size). `tetra/lookup`: an engine's lookups, 100k points
//! along a path through 10k probes (coherent, a hint kept between them), with the runtime
//! sampler on the stored layout against the tetrahedralization itself (the baseline, same run);
//! target: the sampler within 2x of it. `tetra/in_sphere`: the Delaunay's in-sphere test
//! (`tetra::exact`: filter, integers, then `robust`) against `robust::insphere` alone (the
//! baseline, same run), on 10k lattice cells' corners (f32 positions, the probes' case:
//! cospherical, so exactly zero) and on 10k random f32 quintuples; targets: no slower on random
//! points, and lattice ties at most a quarter of `robust`'s time.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use glam::DVec3;
use lpnn_core::rng::stream;
use lpnn_core::sh::Sh9Rgb;
use lpnn_core::tetra::Tetrahedralization;
use rand::Rng;
use rayon::prelude::*;

fn random_points(n: usize, seed: u64) -> Vec<DVec3> {
    let mut r = stream(seed, 77, 0);
    (0..n)
        .map(|_| DVec3::new(r.random(), r.random(), r.random()) * 10.0)
        .collect()
}

fn grid(n: usize) -> Vec<DVec3> {
    (0..n * n * n)
        .map(|i| DVec3::new((i % n) as f64, ((i / n) % n) as f64, (i / (n * n)) as f64))
        .collect()
}

/// `keep` of an `n`-cubed lattice's cell centres, f32 as candidates are (an origin and spacing
/// that f32 rounds), the others dropped by a seeded shuffle.
fn lattice_subset(n: usize, keep: usize, seed: u64) -> Vec<DVec3> {
    let (origin, spacing) = ([-12.37f32, 0.41, 3.9], 0.7f32);
    let mut all: Vec<DVec3> = (0..n * n * n)
        .map(|i| {
            let c = [i % n, (i / n) % n, i / (n * n)];
            let x: [f32; 3] = std::array::from_fn(|a| origin[a] + (c[a] as f32 + 0.5) * spacing);
            DVec3::new(x[0] as f64, x[1] as f64, x[2] as f64)
        })
        .collect();
    let mut r = stream(seed, 77, 0);
    for i in (1..all.len()).rev() {
        all.swap(i, r.random_range(0..=i));
    }
    all.truncate(keep);
    all
}

fn build(c: &mut Criterion) {
    let mut g = c.benchmark_group("tetra/build");
    g.sample_size(10);
    for n in [1_000usize, 10_000, 100_000] {
        let p = random_points(n, 1);
        g.throughput(Throughput::Elements(n as u64));
        g.bench_function(BenchmarkId::new("random", n), |b| {
            b.iter(|| Tetrahedralization::new(&p, 1).unwrap())
        });
    }
    let p = grid(10);
    g.throughput(Throughput::Elements(1000));
    g.bench_function(BenchmarkId::new("grid", "10x10x10"), |b| {
        b.iter(|| Tetrahedralization::new(&p, 1).unwrap())
    });
    // What a placement keeps of a lattice (and a tiled bake's merge tetrahedralizes): 100k of a
    // 50 x 50 x 50 lattice's f32 positions, the others dropped at random.
    let p = lattice_subset(50, 100_000, 6);
    g.throughput(Throughput::Elements(p.len() as u64));
    g.bench_function(BenchmarkId::new("lattice_subset", 100_000), |b| {
        b.iter(|| Tetrahedralization::new(&p, 1).unwrap())
    });
    g.finish();
}

fn interpolate(c: &mut Criterion) {
    let p = random_points(10_000, 2);
    let t = Tetrahedralization::new(&p, 1).unwrap();
    let sh: Vec<Sh9Rgb> = p
        .iter()
        .map(|x| {
            let mut s = Sh9Rgb::ZERO;
            s.coeffs[0] = [x.x as f32, x.y as f32, x.z as f32];
            s
        })
        .collect();
    let q = random_points(1_000_000, 3);
    let mut g = c.benchmark_group("tetra/interpolate");
    g.sample_size(10);
    g.throughput(Throughput::Elements(q.len() as u64));
    g.bench_function("locate_and_interpolate_1m", |b| {
        b.iter(|| {
            let w = t.weights_batch(&q);
            w.par_iter()
                .map(|w| {
                    let mut s = Sh9Rgb::ZERO;
                    for k in 0..4 {
                        s.lerp_add(&sh[w.indices[k] as usize], w.weights[k] as f32);
                    }
                    s.coeffs[0][0]
                })
                .sum::<f32>()
        })
    });
    g.finish();
}

fn lookup(c: &mut Criterion) {
    use lpnn_core::layout::{Layout, Provenance};
    use lpnn_core::sampler::{Hint, Sampler};
    let p = random_points(10_000, 4);
    let t = Tetrahedralization::new(&p, 1).unwrap();
    let sh = vec![Sh9Rgb::ZERO; p.len()];
    let layout = Layout::new(&p, &sh, &vec![0.0; p.len()], &t, Provenance::default());
    let sampler = Sampler::new(&layout).unwrap();
    // A path that winds through the volume, 1 cm per step.
    let path: Vec<DVec3> = (0..100_000)
        .map(|i| {
            let s = i as f64 * 0.01;
            DVec3::new(
                5.0 + 4.0 * (s * 0.07).sin(),
                5.0 + 4.0 * (s * 0.05).cos(),
                s % 10.0,
            )
        })
        .collect();
    let mut g = c.benchmark_group("tetra/lookup");
    g.sample_size(10);
    g.throughput(Throughput::Elements(path.len() as u64));
    g.bench_function("sampler_path_100k", |b| {
        b.iter(|| {
            let mut hint = Hint::default();
            path.iter()
                .map(|q| sampler.weights(*q, &mut hint).weights[0])
                .sum::<f64>()
        })
    });
    g.bench_function("tetrahedralization_path_100k", |b| {
        b.iter(|| {
            let mut hint = 0u32;
            path.iter()
                .map(|q| t.weights(*q, &mut hint).weights[0])
                .sum::<f64>()
        })
    });
    g.finish();
}

fn in_sphere(c: &mut Criterion) {
    use lpnn_core::tetra::exact;
    use robust::Coord3D;
    let mut r = stream(5, 77, 0);
    // A cube's corners from an f32 origin and spacing, as f32 arithmetic rounds them: four
    // corners of a positive tetrahedron and a fifth on their sphere.
    let lattice: Vec<[[f64; 3]; 5]> = (0..10_000)
        .map(|_| {
            let o: [f32; 3] = [r.random(), r.random(), r.random()].map(|x: f32| x * 100.0);
            let s = 0.25 + r.random::<f32>();
            let cells = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]];
            cells.map(|c: [u8; 3]| std::array::from_fn(|a| (o[a] + c[a] as f32 * s) as f64))
        })
        .collect();
    let random: Vec<[[f64; 3]; 5]> = (0..10_000)
        .map(|_| std::array::from_fn(|_| std::array::from_fn(|_| r.random::<f32>() as f64 * 10.0)))
        .collect();
    let c3 = |p: &[f64; 3]| Coord3D {
        x: p[0],
        y: p[1],
        z: p[2],
    };
    let mut g = c.benchmark_group("tetra/in_sphere");
    for (name, set) in [("lattice_10k", &lattice), ("random_10k", &random)] {
        g.throughput(Throughput::Elements(set.len() as u64));
        g.bench_function(BenchmarkId::new("exact", name), |b| {
            b.iter(|| {
                set.iter()
                    .map(|p| exact::insphere(&p[0], &p[1], &p[2], &p[3], &p[4]) as i64)
                    .sum::<i64>()
            })
        });
        g.bench_function(BenchmarkId::new("robust_baseline", name), |b| {
            b.iter(|| {
                set.iter()
                    .map(|p| {
                        let d =
                            robust::insphere(c3(&p[0]), c3(&p[1]), c3(&p[2]), c3(&p[3]), c3(&p[4]));
                        d.partial_cmp(&0.0).unwrap() as i64
                    })
                    .sum::<i64>()
            })
        });
    }
    g.finish();
}

criterion_group!(benches, build, interpolate, lookup, in_sphere);
criterion_main!(benches);

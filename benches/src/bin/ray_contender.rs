//! lpnn's side of the Embree comparison (`../shared/peers/embree/`, run by
//! `scripts/rays_vs_embree.sh`): the protocol of `compare.sh`, through [`SceneBvh`] and its
//! traversal, the code `lpnn bake` traces with.
//!
//! `ray_contender TRIS RAYS OCCL_TMAX MAX_THREADS REPS DUMP_PREFIX` reads a triangle soup
//! (`u32 n`, then `n * 9` f32) and rays (`u32 n`, then `n * 6` f32: origin, unit direction),
//! recentres both on the triangles' bounds as the importer does, and prints
//! `RESULT lpnn build T REP SECONDS` and `RESULT lpnn MODE T REP MRAYS_PER_S HITS SUM_OF_T` for
//! `closest_1` (ray by ray), `closest_batch` (256 rays a call, as the integrator sends them),
//! `occl_1` and `occl_batch`, on 1 to MAX_THREADS threads. The first 10,000 rays' closest `t`
//! (infinite on a miss) and occlusion flags go to `DUMP_PREFIX.lpnn.t` and `.occ`.
//!
//! With `RAY_CONTENDER_ONLY=MODE` in the environment only that mode runs (for profiling one
//! kind of query; `compare.sh` never sets it).
//!
//! `ray_contender --write-atrium TRIANGLES OUT.glb` writes the generated atrium of at least
//! that many triangles (the scenes of the comparison that are not in `../shared/scenes`).

use glam::Vec3;
use lpnn_bake::bvh::SceneBvh;
use lpnn_bake::scene::Scene;
use lpnn_core::ray::{Ray, RayQuery};
use rayon::prelude::*;
use std::time::Instant;

/// Rays per batched call: one bounce of a probe's 256 paths.
const BATCH: usize = 256;
/// Rays a thread takes at a time (as Embree's side does).
const CHUNK: usize = 4096;

fn read(path: &str, per: usize) -> Vec<f32> {
    let b = std::fs::read(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let n = u32::from_le_bytes(b[..4].try_into().unwrap()) as usize;
    let v: Vec<f32> = b[4..]
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
        .collect();
    assert_eq!(v.len(), n * per, "{path}: {n} records of {per} floats");
    v
}

fn pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
}

/// One mode's work on a chunk of rays: adds its hits and their `t` to the tally.
type Each<'a> = &'a (dyn Fn(&[Ray], &mut (u64, f64)) + Sync);

/// Hits and their summed `t` over `rays`, chunk by chunk on the current pool.
fn run(rays: &[Ray], each: Each) -> (u64, f64) {
    rays.par_chunks(CHUNK)
        .map(|c| {
            let mut acc = (0u64, 0f64);
            each(c, &mut acc);
            acc
        })
        .reduce(|| (0, 0.0), |a, b| (a.0 + b.0, a.1 + b.1))
}

fn main() {
    let a: Vec<String> = std::env::args().collect();
    if a.len() == 4 && a[1] == "--write-atrium" {
        lpnn_tests::levels::atrium(a[2].parse().unwrap())
            .write(std::path::Path::new(&a[3]))
            .unwrap();
        return;
    }
    if a.len() < 7 {
        eprintln!("usage: ray_contender TRIS RAYS OCCL_TMAX MAX_THREADS REPS DUMP_PREFIX");
        std::process::exit(2);
    }
    let (tv, rv) = (read(&a[1], 9), read(&a[2], 6));
    let tmax: f32 = a[3].parse().unwrap();
    let (max_t, reps): (usize, usize) = (a[4].parse().unwrap(), a[5].parse().unwrap());
    let v = |k: usize| Vec3::new(tv[k], tv[k + 1], tv[k + 2]);
    let world: Vec<[Vec3; 3]> = (0..tv.len() / 9)
        .map(|t| [v(9 * t), v(9 * t + 3), v(9 * t + 6)])
        .collect();
    let (lo, hi) = world.iter().flatten().fold(
        (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
        |(lo, hi), p| (lo.min(*p), hi.max(*p)),
    );
    let centre = (lo + hi) * 0.5;
    let scene = Scene {
        positions: world.iter().map(|t| t.map(|p| p - centre)).collect(),
        material: vec![0; world.len()],
        bounds_min: lo - centre,
        bounds_max: hi - centre,
        origin: centre.as_dvec3(),
        ..Scene::default()
    };
    println!(
        "tris {} rays {} occl_tmax {tmax}",
        world.len(),
        rv.len() / 6
    );
    for t in 1..=max_t {
        // The threads are started before the clock, as Embree's device is, and each makes an
        // untimed build first, as Embree's workers (which outlive its devices) make its
        // verbose build: a thread's first build also pays for its allocator's first pages
        // (glibc's malloc keeps an arena per thread, and the thread that runs a build makes
        // its large allocations). With one untimed build on the pool, the first timed build on
        // two threads took 0.27 ms more than the builds after it (the Cornell box, medians of
        // 16 processes), and 0.04 ms more with every thread in one arena (`MALLOC_ARENA_MAX=1`).
        let threads = pool(t);
        threads.broadcast(|_| drop(SceneBvh::build(&scene)));
        for r in 0..reps {
            // Every worker has run before the clock starts (a new thread's first wake-up is
            // not the build's cost; Embree's workers outlive its devices).
            threads.broadcast(|_| ());
            let t0 = Instant::now();
            let bvh = threads.install(|| SceneBvh::build(&scene));
            let s = t0.elapsed().as_secs_f64();
            drop(bvh);
            println!("RESULT lpnn build {t} {r} {s:.6}");
        }
    }
    let bvh = SceneBvh::build(&scene);
    let ray = |k: usize, t_max: f32| Ray {
        origin: Vec3::new(rv[6 * k], rv[6 * k + 1], rv[6 * k + 2]) - centre,
        dir: Vec3::new(rv[6 * k + 3], rv[6 * k + 4], rv[6 * k + 5]),
        t_max,
    };
    let n = rv.len() / 6;
    let closest: Vec<Ray> = (0..n).map(|k| ray(k, f32::INFINITY)).collect();
    let occl: Vec<Ray> = (0..n).map(|k| ray(k, tmax)).collect();
    // The correctness dump, ray by ray.
    let nd = n.min(10_000);
    let ts: Vec<u8> = closest[..nd]
        .iter()
        .flat_map(|r| {
            bvh.closest_hit(r.origin, r.dir, r.t_max)
                .map_or(f32::INFINITY, |h| h.t)
                .to_le_bytes()
        })
        .collect();
    let oc: Vec<u8> = occl[..nd]
        .iter()
        .map(|r| bvh.occluded(r.origin, r.dir, r.t_max) as u8)
        .collect();
    std::fs::write(format!("{}.lpnn.t", a[6]), ts).unwrap();
    std::fs::write(format!("{}.lpnn.occ", a[6]), oc).unwrap();
    let closest_1 = |c: &[Ray], acc: &mut (u64, f64)| {
        for r in c {
            if let Some(h) = bvh.closest_hit(r.origin, r.dir, r.t_max) {
                acc.0 += 1;
                acc.1 += h.t as f64;
            }
        }
    };
    let closest_batch = |c: &[Ray], acc: &mut (u64, f64)| {
        let mut hits = vec![None; BATCH];
        for b in c.chunks(BATCH) {
            bvh.closest_hits(b, &mut hits[..b.len()]);
            for h in hits[..b.len()].iter().flatten() {
                acc.0 += 1;
                acc.1 += h.t as f64;
            }
        }
    };
    let occl_1 = |c: &[Ray], acc: &mut (u64, f64)| {
        for r in c {
            acc.0 += bvh.occluded(r.origin, r.dir, r.t_max) as u64;
        }
    };
    let occl_batch = |c: &[Ray], acc: &mut (u64, f64)| {
        let mut blocked = vec![false; BATCH];
        for b in c.chunks(BATCH) {
            bvh.occluded_many(b, &mut blocked[..b.len()]);
            acc.0 += blocked[..b.len()].iter().filter(|x| **x).count() as u64;
        }
    };
    let modes: [(&str, &[Ray], Each); 4] = [
        ("closest_1", &closest, &closest_1),
        ("closest_batch", &closest, &closest_batch),
        ("occl_1", &occl, &occl_1),
        ("occl_batch", &occl, &occl_batch),
    ];
    // Warm-up, as Embree's side does.
    run(&closest[..n.min(100_000)], &closest_1);
    for (name, rays, each) in modes {
        if std::env::var("RAY_CONTENDER_ONLY").is_ok_and(|m| m != name) {
            continue;
        }
        for t in 1..=max_t {
            let p = pool(t);
            for r in 0..reps {
                let t0 = Instant::now();
                let (hits, sum) = p.install(|| run(rays, each));
                let s = t0.elapsed().as_secs_f64();
                println!(
                    "RESULT lpnn {name} {t} {r} {:.4} {hits} {sum:.6e}",
                    n as f64 / s / 1e6
                );
            }
        }
    }
}

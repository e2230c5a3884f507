//! The GPU backend against the CPU and against analytic answers, on whatever Vulkan adapter
//! there is (lavapipe on the CI machine). Without one every test says it skipped, unless an
//! adapter is expected: where lavapipe's driver is installed (the setup script installs
//! `mesa-vulkan-drivers`) or `LPNN_REQUIRE_GPU` is set, a device that does not open fails.

mod common;

use common::{level_scene, load, point_light_scene, shared_scene};
use glam::Vec3;
use lpnn_bake::backend::gpu::{AdapterChoice, GpuBackend, GpuDevice};
use lpnn_bake::backend::{BakeBackend, CpuBackend};
use lpnn_bake::bvh::SceneBvh;
use lpnn_bake::chain::{ChainSettings, bake_candidates};
use lpnn_bake::scene::Scene;
use lpnn_bake::scene::import;
use lpnn_bake::trace::radiance::{RadianceSettings, Tracer};
use lpnn_bake::trace::sky::Sky;
use lpnn_core::candidates::Density;
use lpnn_core::progress::Progress;
use lpnn_core::ray::{Ray, RayQuery};
use lpnn_core::sh::Sh9Rgb;
use lpnn_tests::{levels, procedural};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use std::f32::consts::PI;

/// Whether this machine should have an adapter.
fn expected() -> bool {
    std::env::var_os("LPNN_REQUIRE_GPU").is_some()
        || std::fs::read_dir("/usr/share/vulkan/icd.d").is_ok_and(|d| {
            d.flatten()
                .any(|e| e.file_name().to_string_lossy().starts_with("lvp_icd"))
        })
}

/// A device, or None after saying why the test is skipped.
fn device(test: &str) -> Option<GpuDevice> {
    match GpuDevice::open(AdapterChoice::Any) {
        Ok(d) => {
            eprintln!("{test}: on {}", d.adapter());
            Some(d)
        }
        Err(e) if expected() => {
            panic!(
                "{test}: a Vulkan adapter is expected here (lavapipe is installed or LPNN_REQUIRE_GPU is set), but {e}"
            )
        }
        Err(e) => {
            eprintln!("{test}: SKIPPED, {e}");
            None
        }
    }
}

fn level(seed: u64) -> (Scene, Sky) {
    level_scene(&procedural::level(seed))
}

/// Free points of a scene: the chain's candidates at a coarse resolution.
fn free_points(scene: &Scene, bvh: &SceneBvh, sky: &Sky, res: u32) -> Vec<Vec3> {
    let mut cs = ChainSettings {
        density: Density::Resolution(res),
        ..ChainSettings::default()
    };
    cs.radiance.samples = 1;
    let set = bake_candidates(
        &Tracer::new(scene, bvh, sky),
        &CpuBackend,
        &cs,
        &Progress::quiet(),
    )
    .unwrap();
    set.free()
        .into_iter()
        .map(|i| set.lattice.position(i))
        .collect()
}

#[test]
fn closest_hits_match_the_cpu_on_100k_rays() {
    let Some(dev) = device("closest_hits_match_the_cpu_on_100k_rays") else {
        return;
    };
    let (scene, sky) = level(11);
    let bvh = SceneBvh::build_keeping_binary(&scene);
    let tracer = Tracer::new(&scene, &bvh, &sky);
    let gpu = GpuBackend::new(dev, &tracer).unwrap();
    let rays = parity_rays(&scene);
    let got = gpu.trace_closest(&tracer, &rays).unwrap();
    let mut want = vec![None; rays.len()];
    bvh.closest_hits(&rays, &mut want);
    let (mut hits, mut ties, mut bad) = (0, 0, Vec::new());
    for (i, (g, w)) in got.iter().zip(&want).enumerate() {
        match (g, w) {
            (None, None) => {}
            (Some(g), Some(w)) => {
                hits += 1;
                let close = (g.t - w.t).abs() <= 1e-5 * w.t.max(1e-3);
                if g.triangle == w.triangle && close {
                    assert!(
                        (g.u - w.u).abs() < 1e-4 && (g.v - w.v).abs() < 1e-4,
                        "ray {i}"
                    );
                    assert_eq!(g.front_face, w.front_face, "ray {i}");
                } else if close {
                    // Two triangles at the same distance: a shared edge.
                    ties += 1;
                } else {
                    bad.push((i, *g, *w));
                }
            }
            _ => bad.push((i, g.unwrap_or_default_hit(), w.unwrap_or_default_hit())),
        }
    }
    eprintln!("{hits} hits, {ties} edge ties, {} disagreements", bad.len());
    assert!(hits > 50_000, "the rays must mostly hit: {hits}");
    // Rays through a shared edge or vertex may miss both triangles on one side by an ulp.
    assert!(
        bad.len() <= 10,
        "{} disagreements: {:?}",
        bad.len(),
        &bad[..bad.len().min(5)]
    );
    // Coplanar, abutting faces (walls built of slabs) and shared edges: both answers are at the
    // same distance, so both are the closest hit.
    assert!(ties <= hits / 50, "{ties} ties");
}

/// 100k rays for traversal parity: incoherent, axis-parallel, grazing and from a thousand
/// scene sizes away.
fn parity_rays(scene: &Scene) -> Vec<Ray> {
    let (lo, hi) = (scene.bounds_min, scene.bounds_max);
    let ext = (hi - lo).max_element();
    let mut rng = Pcg64Mcg::seed_from_u64(5);
    let mut inside = || lo + (hi - lo) * Vec3::new(rng.random(), rng.random(), rng.random());
    let mut rng2 = Pcg64Mcg::seed_from_u64(6);
    let mut unit = || {
        let z: f32 = 1.0 - 2.0 * rng2.random::<f32>();
        let phi = 2.0 * PI * rng2.random::<f32>();
        let r = (1.0 - z * z).max(0.0).sqrt();
        Vec3::new(r * phi.cos(), r * phi.sin(), z)
    };
    let axes = lpnn_core::candidates::AXIS_DIRECTIONS;
    let mut rays = Vec::new();
    for i in 0..100_000usize {
        let (origin, dir) = match i % 5 {
            // Incoherent rays from anywhere in the box.
            0 | 1 => (inside(), unit()),
            // Axis-parallel.
            2 => (inside(), axes[i % 6]),
            // Grazing the floors and walls: nearly in an axis plane.
            3 => {
                let d = unit();
                let k = i % 3;
                let mut d = d.to_array();
                d[k] *= 1e-4;
                (inside(), Vec3::from(d).normalize())
            }
            // From a thousand scene sizes away, aimed into the box.
            _ => {
                let target = inside();
                let origin = target + unit() * 1000.0 * ext;
                (origin, (target - origin).normalize())
            }
        };
        rays.push(Ray {
            origin,
            dir,
            t_max: f32::INFINITY,
        });
    }
    rays
}

trait OrDefault {
    fn unwrap_or_default_hit(&self) -> lpnn_core::ray::Hit;
}

impl OrDefault for Option<lpnn_core::ray::Hit> {
    fn unwrap_or_default_hit(&self) -> lpnn_core::ray::Hit {
        self.unwrap_or(lpnn_core::ray::Hit {
            t: f32::NAN,
            triangle: u32::MAX,
            u: 0.0,
            v: 0.0,
            normal: Vec3::ZERO,
            front_face: false,
        })
    }
}

#[test]
fn gpu_white_furnace_point_light_and_sky_are_analytic() {
    let Some(dev) = device("gpu_white_furnace_point_light_and_sky_are_analytic") else {
        return;
    };
    // Albedo 0.5, emission 2 inside a closed box: every path carries the series exactly.
    let (le, a) = (2.0f32, 0.5f32);
    let scene = load(&levels::furnace(Vec3::new(1.0, 1.5, 2.0), a, le));
    let bvh = SceneBvh::build_keeping_binary(&scene);
    let sky = Sky::None;
    let tracer = Tracer::new(&scene, &bvh, &sky).without_emitter_sampling();
    let gpu = GpuBackend::new(dev, &tracer).unwrap();
    let p = Vec3::new(0.2, -0.3, 0.4);
    for bounces in 0..=4u32 {
        let s = RadianceSettings {
            samples: 2048,
            bounces,
            seed: 3,
        };
        let sh = gpu.bake(&tracer, &[p], &[0], &s, &|_| {}).unwrap()[0];
        let expect: f32 = (0..=bounces).map(|k| le * a.powi(k as i32)).sum();
        let c0 = sh.coeffs[0][0] / (4.0 * PI).sqrt();
        // Exact up to two bounces; Russian roulette from the third on is unbiased but noisy.
        let tol = if bounces <= 2 { 1e-4 } else { 1e-2 };
        assert!(
            (c0 - expect).abs() < tol * expect,
            "bounces {bounces}: {c0} vs {expect}"
        );
    }
    drop(gpu);

    // A point light of 100 cd at 2 m, with the L2 truncation's factor facing it.
    let dev = device("point light").unwrap();
    let scene = point_light_scene(100.0, false);
    let bvh = SceneBvh::build_keeping_binary(&scene);
    let sky = Sky::Constant(Vec3::splat(0.5));
    let tracer = Tracer::new(&scene, &bvh, &sky);
    let gpu = GpuBackend::new(dev, &tracer).unwrap();
    let p = scene.to_local(glam::DVec3::ZERO);
    let sh = gpu
        .bake(&tracer, &[p], &[0], &RadianceSettings::default(), &|_| {})
        .unwrap()[0];
    let exact = 100.0 / 4.0;
    // Facing the light: 1.0625 × the delta's irradiance, plus the sky's π × 0.5.
    let e = sh.irradiance(Vec3::X);
    let want = 1.0625 * exact + 0.5 * PI;
    assert!((e.x - want).abs() < 1e-2 * want, "{e} vs {want}");
    let e = sh.irradiance(Vec3::NEG_X);
    let want = 0.0625 * exact + 0.5 * PI;
    assert!((e.x - want).abs() < 2e-2 * want, "{e} vs {want}");
    assert!((sh.irradiance(Vec3::X).y - (0.5 * 1.0625 * exact + 0.5 * PI)).abs() < 0.3);
}

/// Relative RMSE of irradiance over six normals.
fn rel(a: &[Sh9Rgb], b: &[Sh9Rgb]) -> f64 {
    let normals = [
        Vec3::X,
        Vec3::NEG_X,
        Vec3::Y,
        Vec3::NEG_Y,
        Vec3::Z,
        Vec3::NEG_Z,
    ];
    let (mut num, mut den) = (0.0f64, 0.0f64);
    for (x, y) in a.iter().zip(b) {
        for n in normals {
            let (ex, ey) = (x.irradiance(n), y.irradiance(n));
            num += (ex - ey).length_squared() as f64;
            den += ey.length_squared() as f64;
        }
    }
    (num / den.max(1e-30)).sqrt()
}

#[test]
fn zero_bounces_match_the_cpu_sample_by_sample() {
    let Some(dev) = device("zero_bounces_match_the_cpu_sample_by_sample") else {
        return;
    };
    // No emitter sampling and no bounce: each direction sees the sky or an emitter, with no
    // random number drawn but the probe's rotation, which both take from the same stream.
    let (scene, sky) = level(4);
    let bvh = SceneBvh::build_keeping_binary(&scene);
    let tracer = Tracer::new(&scene, &bvh, &sky).without_emitter_sampling();
    let points = free_points(&scene, &bvh, &sky, 8);
    let ids: Vec<u64> = (0..points.len() as u64).collect();
    let gpu = GpuBackend::new(dev, &tracer).unwrap();
    let s = RadianceSettings {
        samples: 128,
        bounces: 0,
        seed: 9,
    };
    let g = gpu.bake(&tracer, &points, &ids, &s, &|_| {}).unwrap();
    let c = CpuBackend
        .bake(&tracer, &points, &ids, &s, &|_| {})
        .unwrap();
    let r = rel(&g, &c);
    eprintln!("{} probes, relative difference {r:.2e}", points.len());
    assert!(r < 1e-3, "{r}");
}

/// GPU against CPU on one scene: at another seed their difference must be the Monte Carlo
/// noise, measured between two CPU bakes of different seeds; at the same seed it must be
/// rounding (the shared path streams).
fn within_noise(name: &str, scene: &Scene, sky: &Sky, res: u32, dev: GpuDevice) {
    let bvh = SceneBvh::build_keeping_binary(scene);
    let tracer = Tracer::new(scene, &bvh, sky);
    let points = free_points(scene, &bvh, sky, res);
    let ids: Vec<u64> = (0..points.len() as u64).collect();
    let gpu = GpuBackend::new(dev, &tracer).unwrap();
    let s = |seed| RadianceSettings {
        samples: 256,
        bounces: 2,
        seed,
    };
    let c1 = CpuBackend
        .bake(&tracer, &points, &ids, &s(1), &|_| {})
        .unwrap();
    let c2 = CpuBackend
        .bake(&tracer, &points, &ids, &s(2), &|_| {})
        .unwrap();
    let g = gpu.bake(&tracer, &points, &ids, &s(3), &|_| {}).unwrap();
    let noise = rel(&c2, &c1);
    let diff = rel(&g, &c1);
    // The fields' means: a bias shows here even where noise hides it per probe.
    let mean = |v: &[Sh9Rgb]| {
        v.iter()
            .map(|s| s.coeffs[0].iter().sum::<f32>() as f64)
            .sum::<f64>()
    };
    let (m1, m2, mg) = (mean(&c1), mean(&c2), mean(&g));
    eprintln!(
        "{name}: {} probes, GPU-CPU {diff:.4}, CPU-CPU {noise:.4}, means {mg:.4} vs {m1:.4} and {m2:.4}",
        points.len()
    );
    assert!(
        diff.is_finite()
            && g.iter()
                .all(|s| s.coeffs.iter().flatten().all(|c| c.is_finite()))
    );
    assert!(
        diff < 1.35 * noise + 1e-6,
        "{name}: GPU differs by {diff}, noise is {noise}"
    );
    // With the same seed the CPU draws the GPU's numbers: the same field, probe by probe, and
    // the same mean (a bias shows there even where noise hides it per probe). Against other
    // seeds the mean moves with the noise (4% in level 7, whose 24 probes have a few bright
    // ones), so it is printed, not bounded.
    let c3 = CpuBackend
        .bake(&tracer, &points, &ids, &s(3), &|_| {})
        .unwrap();
    let same = rel(&g, &c3);
    let m3 = mean(&c3);
    eprintln!("{name}: GPU against CPU at its seed {same:.2e}, means {mg:.4} vs {m3:.4}");
    assert!(same < 1e-4, "{name}: {same}");
    assert!(
        (mg - m3).abs() <= 1e-4 * m3.abs() + 1e-9,
        "{name}: means {mg} vs {m3}"
    );
}

#[test]
fn gpu_bake_matches_cpu_within_noise_on_generated_levels() {
    for seed in [2u64, 7] {
        let Some(dev) = device("gpu_bake_matches_cpu_within_noise_on_generated_levels") else {
            return;
        };
        let (scene, sky) = level(seed);
        within_noise(&format!("level {seed}"), &scene, &sky, 8, dev);
    }
}

#[test]
fn gpu_bake_matches_cpu_within_noise_on_shared_scenes() {
    for name in [
        "cornell_box.glb",
        "CornellBox.glb",
        "PCCMExample.glb",
        "MixedLightingExample/MixedLightingExample.gltf",
    ] {
        let Some(dev) = device("gpu_bake_matches_cpu_within_noise_on_shared_scenes") else {
            return;
        };
        let scene = import::load(&shared_scene(name)).unwrap();
        within_noise(name, &scene, &Sky::None, 6, dev);
    }
}

#[test]
fn gpu_chain_classifies_as_the_cpu_and_repeats_its_bits() {
    let Some(dev) = device("gpu_chain_classifies_as_the_cpu_and_repeats_its_bits") else {
        return;
    };
    let (scene, sky) = level(3);
    let bvh = SceneBvh::build_keeping_binary(&scene);
    let tracer = Tracer::new(&scene, &bvh, &sky);
    let gpu = GpuBackend::new(dev, &tracer).unwrap();
    let mut cs = ChainSettings {
        density: Density::Resolution(10),
        ..ChainSettings::default()
    };
    cs.radiance.samples = 64;
    let cpu = bake_candidates(&tracer, &CpuBackend, &cs, &Progress::quiet()).unwrap();
    let a = bake_candidates(&tracer, &gpu, &cs, &Progress::quiet()).unwrap();
    let b = bake_candidates(&tracer, &gpu, &cs, &Progress::quiet()).unwrap();
    let differ = cpu
        .classes
        .iter()
        .zip(&a.classes)
        .filter(|(x, y)| x != y)
        .count();
    eprintln!(
        "{} candidates, {differ} classed differently",
        cpu.classes.len()
    );
    assert!(
        differ <= cpu.classes.len() / 1000,
        "{differ} of {}",
        cpu.classes.len()
    );
    assert_eq!(a.classes, b.classes);
    let bits = |s: &[Sh9Rgb]| -> Vec<u32> {
        s.iter()
            .flat_map(|s| s.coeffs.iter().flatten().map(|c| c.to_bits()))
            .collect()
    };
    assert_eq!(bits(&a.sh), bits(&b.sh), "the GPU repeats its bits");
}

/// A device that fails every call, as a lost GPU does.
struct Lost;

impl BakeBackend for Lost {
    fn name(&self) -> String {
        "gpu: lost".into()
    }
    fn bake(
        &self,
        _: &Tracer,
        _: &[Vec3],
        _: &[u64],
        _: &RadianceSettings,
        _: lpnn_bake::backend::Tick,
    ) -> Result<Vec<Sh9Rgb>, lpnn_bake::backend::BakeError> {
        Err(lpnn_bake::backend::gpu::GpuError::DeviceLost("unplugged".into()).into())
    }
    fn closest_hits(
        &self,
        _: &Tracer,
        _: &[Ray],
    ) -> Result<Vec<Option<lpnn_core::ray::Hit>>, lpnn_bake::backend::BakeError> {
        Err(lpnn_bake::backend::gpu::GpuError::Timeout { seconds: 120 }.into())
    }
}

#[test]
fn a_failing_gpu_falls_back_to_the_cpu_with_the_same_result() {
    let (scene, sky) = level(5);
    let bvh = SceneBvh::build(&scene);
    let tracer = Tracer::new(&scene, &bvh, &sky);
    let cs = ChainSettings {
        density: Density::Resolution(6),
        ..ChainSettings::default()
    };
    let fb = lpnn_bake::backend::Fallback::new(Lost);
    let a = bake_candidates(&tracer, &fb, &cs, &Progress::quiet()).unwrap();
    let b = bake_candidates(&tracer, &CpuBackend, &cs, &Progress::quiet()).unwrap();
    assert_eq!(a.classes, b.classes);
    assert_eq!(a.sh, b.sh);
    let why = fb.fell_back().expect("it fell back");
    assert!(why.contains("took longer"), "{why}");
    assert!(
        fb.name().starts_with("cpu (after gpu: lost failed)"),
        "{}",
        fb.name()
    );
    // Without a fallback the failure is the caller's error.
    let e = bake_candidates(&tracer, &Lost, &cs, &Progress::quiet()).unwrap_err();
    assert!(e.to_string().contains("GPU backend"), "{e}");
}

/// The upload takes the binary tree the CPU kept instead of building it again, and the arrays
/// are the same either way (no device needed).
#[test]
fn the_upload_reuses_the_cpus_binary_tree() {
    use lpnn_bake::backend::gpu::upload::SceneArrays;
    let (scene, sky) = level(3);
    let plain = SceneBvh::build(&scene);
    let kept = SceneBvh::build_keeping_binary(&scene);
    assert!(plain.binary().is_none());
    let binary = kept.binary().expect("kept");
    assert_eq!(
        binary.primitive_indices.len(),
        scene.positions.len(),
        "one triangle per leaf"
    );
    let a = SceneArrays::new(&Tracer::new(&scene, &plain, &sky)).unwrap();
    let b = SceneArrays::new(&Tracer::new(&scene, &kept, &sky)).unwrap();
    assert!(a.nodes == b.nodes && a.tris == b.tris && a.tri_uv == b.tri_uv);
    assert_eq!(a.nodes.len(), binary.nodes.len());
}

/// The feature rays on the GPU: on the same field (the CPU's bake), the field's floats are the
/// same bits and the two ray features (normal variance, occlusion) agree but for a stated few
/// candidates, where a ray grazes an edge and the traversals pick different sides.
#[test]
fn feature_rays_on_the_gpu_give_the_cpus_features() {
    use lpnn_bake::chain::candidate_features;
    use lpnn_core::field::ShField;
    let test = "feature_rays_on_the_gpu_give_the_cpus_features";
    if device(test).is_none() {
        return;
    }
    let mut compared = 0;
    let mut differ = 0;
    let cornell = import::load(&shared_scene("cornell_box.glb")).unwrap();
    for (scene, sky) in [level(2), level(5), (cornell, Sky::None)] {
        let bvh = SceneBvh::build_keeping_binary(&scene);
        let tracer = Tracer::new(&scene, &bvh, &sky);
        let mut cs = ChainSettings {
            density: Density::Resolution(12),
            ..ChainSettings::default()
        };
        cs.radiance.samples = 16;
        let set = bake_candidates(&tracer, &CpuBackend, &cs, &Progress::quiet()).unwrap();
        let field = ShField::new(set.lattice, &set.classes, set.sh.clone()).unwrap();
        let points = set.lattice.positions();
        let free = set.free();
        let cpu: Vec<_> = free.iter().map(|i| set.features[*i].unwrap()).collect();
        let gpu = GpuBackend::new(device(test).unwrap(), &tracer).unwrap();
        let on_gpu = candidate_features(
            &tracer,
            &gpu,
            &field,
            &points,
            &free,
            &|i| i,
            &cs.features,
            &|_| {},
        )
        .unwrap();
        for (a, b) in cpu.iter().zip(&on_gpu) {
            for k in (0..25).chain(27..30) {
                assert_eq!(
                    a[k].to_bits(),
                    b[k].to_bits(),
                    "float {k} reads the field only"
                );
            }
            // Occlusion is a share of 50 rays: a grazing ray or two may flip. Normal variance is
            // over 10 hit normals, where one hit on the other side of an edge moves it by ~0.1.
            assert!((a[26] - b[26]).abs() <= 2.0 / 50.0 + 1e-6, "{a:?} {b:?}");
            differ += (a[25] != b[25] || a[26] != b[26]) as usize;
        }
        compared += free.len();
    }
    eprintln!("{differ} of {compared} candidates differ in a ray feature");
    assert!(
        compared > 1000 && differ * 200 <= compared,
        "{differ} of {compared}"
    );
}

/// With bounces, emitter sampling and Russian roulette: both backends draw every path's numbers
/// from the same 32-bit stream (`lpnn_core::rng::PathRng`), so they agree sample by sample up
/// to float rounding and the rare path that a grazing ray sends elsewhere: their difference is
/// rounding, far below the noise between two CPU seeds.
#[test]
fn bounced_paths_match_the_cpu_sample_by_sample() {
    let test = "bounced_paths_match_the_cpu_sample_by_sample";
    if device(test).is_none() {
        return;
    }
    let cornell = import::load(&shared_scene("cornell_box.glb")).unwrap();
    for (name, scene, sky) in [
        ("level 4", level(4).0, level(4).1),
        ("cornell_box.glb", cornell, Sky::None),
    ] {
        let bvh = SceneBvh::build_keeping_binary(&scene);
        let tracer = Tracer::new(&scene, &bvh, &sky);
        let points = free_points(&scene, &bvh, &sky, 8);
        let ids: Vec<u64> = (0..points.len() as u64).collect();
        let gpu = GpuBackend::new(device(test).unwrap(), &tracer).unwrap();
        let s = |seed| RadianceSettings {
            samples: 128,
            bounces: 4,
            seed,
        };
        let g = gpu.bake(&tracer, &points, &ids, &s(3), &|_| {}).unwrap();
        let c = CpuBackend
            .bake(&tracer, &points, &ids, &s(3), &|_| {})
            .unwrap();
        let c2 = CpuBackend
            .bake(&tracer, &points, &ids, &s(4), &|_| {})
            .unwrap();
        let (same, noise) = (rel(&g, &c), rel(&c2, &c));
        eprintln!(
            "{name}: {} probes, GPU against CPU {same:.2e}, CPU against CPU (another seed) {noise:.2e}",
            points.len()
        );
        // Measured on lavapipe: 1.8e-7 and 3.7e-7 against noises of 0.075 and 0.14.
        assert!(
            same < 1e-4 && same < 0.01 * noise,
            "{name}: {same} against a noise of {noise}"
        );
    }
}

/// The wide-tree kernel (measured against the BVH2 one in the `gpu` bench) finds the CPU's
/// closest hits: it traverses obvhs's compressed collapse of the same binary tree.
#[test]
fn wide_tree_kernel_matches_the_cpu_on_100k_rays() {
    use lpnn_bake::backend::gpu::cwbvh::CwbvhTracer;
    let Some(dev) = device("wide_tree_kernel_matches_the_cpu_on_100k_rays") else {
        return;
    };
    let (scene, _) = level(11);
    let bvh = SceneBvh::build_keeping_binary(&scene);
    let wide = CwbvhTracer::new(&dev, &bvh).unwrap();
    let rays = parity_rays(&scene);
    let got = wide.trace_closest(&rays).unwrap();
    let mut want = vec![None; rays.len()];
    bvh.closest_hits(&rays, &mut want);
    let (mut hits, mut ties, mut bad) = (0, 0, 0);
    for (g, w) in got.iter().zip(&want) {
        match (g, w) {
            (None, None) => {}
            (Some(g), Some(w)) => {
                hits += 1;
                let close = (g.t - w.t).abs() <= 1e-5 * w.t.max(1e-3);
                match (g.triangle == w.triangle, close) {
                    (true, true) => {}
                    (false, true) => ties += 1,
                    _ => bad += 1,
                }
            }
            _ => bad += 1,
        }
    }
    eprintln!("wide tree: {hits} hits, {ties} ties, {bad} disagreements");
    assert!(
        hits > 50_000 && bad <= 10 && ties <= hits / 50,
        "{hits} {ties} {bad}"
    );
}

/// A tile's window baked on the GPU is the whole GPU bake there, bit for bit (#23): the GPU
/// draws each candidate's paths from the stream its whole-lattice index names, as the CPU does.
#[test]
fn a_window_on_the_gpu_bakes_as_the_whole_lattice_on_the_gpu() {
    let test = "a_window_on_the_gpu_bakes_as_the_whole_lattice_on_the_gpu";
    let Some(dev) = device(test) else {
        return;
    };
    let scene = import::load(&shared_scene("cornell_box.glb")).unwrap();
    let bvh = SceneBvh::build_keeping_binary(&scene);
    let tracer = Tracer::new(&scene, &bvh, &Sky::None);
    let gpu = GpuBackend::new(dev, &tracer).unwrap();
    let mut cs = ChainSettings {
        density: Density::Resolution(10),
        ..ChainSettings::default()
    };
    cs.radiance.samples = 32;
    let q = Progress::quiet();
    let whole = bake_candidates(&tracer, &gpu, &cs, &q).unwrap();
    let window = lpnn_core::candidates::CellBox {
        lo: [2, 0, 3],
        hi: [9, whole.lattice.dims.y, 10],
    };
    cs.window = Some(window);
    let part = bake_candidates(&tracer, &gpu, &cs, &q).unwrap();
    assert_eq!(part.lattice.len(), window.len());
    for i in 0..part.lattice.len() {
        let g = part.whole_index(i);
        assert_eq!(part.classes[i], whole.classes[g], "candidate {g}");
        assert_eq!(part.sh[i], whole.sh[g], "candidate {g}: SH");
    }
}

/// Lighting scenarios on the GPU (#24): one backend, its geometry uploaded once and each
/// scenario's lights, emission and sky in turn, bakes each scenario's SH bit for bit as a
/// backend opened for that lighting alone; and the day and the night it bakes are near the
/// CPU's.
#[test]
fn scenarios_bake_on_one_upload_as_each_lighting_alone() {
    use lpnn_bake::backend::open::Choice;
    use lpnn_bake::chain::bake_scenarios;
    use lpnn_core::candidates::CandidateClass;
    let test = "scenarios_bake_on_one_upload_as_each_lighting_alone";
    let Some(dev) = device(test) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let q = Progress::quiet();
    let level = common::day_night_level(
        &lpnn_tests::scenarios::day_night(3),
        dir.path(),
        Choice::Gpu,
    );
    let tracers = level.tracers();
    let refs: Vec<&Tracer> = tracers.iter().collect();
    let names = vec!["day".to_string(), "night".to_string()];
    let mut cs = ChainSettings {
        density: Density::Resolution(14),
        ..ChainSettings::default()
    };
    cs.radiance.samples = 32;
    // The backend tells lightings apart by the tracers' hash of them.
    assert_ne!(tracers[0].lighting(), tracers[1].lighting());
    assert_eq!(level.tracers()[1].lighting(), tracers[1].lighting());
    let gpu = GpuBackend::new(dev, &tracers[0]).unwrap();
    let both = bake_scenarios(&refs, &names, &gpu, &cs, &q).unwrap();
    // Back to the day after the night: the lighting is uploaded again, and bakes the same.
    let again = bake_scenarios(&refs, &names, &gpu, &cs, &q).unwrap();
    assert_eq!(both.sh, again.sh);
    assert_eq!(both.more[0].sh, again.more[0].sh);
    for (k, tracer) in tracers.iter().enumerate() {
        let own = GpuBackend::new(GpuDevice::open(AdapterChoice::Any).unwrap(), tracer).unwrap();
        let alone = bake_candidates(tracer, &own, &cs, &q).unwrap();
        let joint = match k {
            0 => &both.sh,
            _ => &both.more[0].sh,
        };
        let mut compared = 0;
        // The day alone has no lamp to keep candidates from; compare where both bake.
        let free = |c: &CandidateClass| *c == CandidateClass::Free;
        for (i, (a, b)) in alone.classes.iter().zip(&both.classes).enumerate() {
            if free(a) && free(b) {
                assert_eq!(joint[i], alone.sh[i], "{}: candidate {i}", names[k]);
                compared += 1;
            }
        }
        assert!(compared > 50, "{compared} compared");
    }
    assert_ne!(both.sh, both.more[0].sh, "day and night differ");
    // Near the CPU's: the mean DC term within 3% in each scenario.
    let cpu = bake_scenarios(&refs, &names, &CpuBackend, &cs, &q).unwrap();
    let dc = |s: &[Sh9Rgb]| s.iter().map(|x| x.coeffs[0][1] as f64).sum::<f64>();
    for (g, c) in [(&both.sh, &cpu.sh), (&both.more[0].sh, &cpu.more[0].sh)] {
        let (g, c) = (dc(g), dc(c));
        assert!((g - c).abs() <= 0.03 * c.abs(), "GPU {g} vs CPU {c}");
    }
}

//! The integrator against analytic answers, the classification, and determinism.

mod common;

use common::{load, point_light_scene, shared_scene};
use glam::{UVec3, Vec3};
use lpnn_bake::backend::{BakeBackend, CpuBackend};
use lpnn_bake::bvh::SceneBvh;
use lpnn_bake::chain::{ChainSettings, bake_candidates};
use lpnn_bake::scene::Scene;
use lpnn_bake::scene::import;
use lpnn_bake::trace::radiance::{RadianceSettings, Tracer};
use lpnn_bake::trace::sky::Sky;
use lpnn_core::candidates::{CandidateClass, Density};
use lpnn_core::progress::Progress;
use lpnn_core::ray::RayQuery;
use lpnn_core::sh::Sh9Rgb;
use lpnn_tests::{Gltf, levels};
use serde_json::json;
use std::f32::consts::PI;

fn bake_one(scene: &Scene, sky: &Sky, p: Vec3, settings: RadianceSettings) -> Sh9Rgb {
    let bvh = SceneBvh::build(scene);
    let tracer = Tracer::new(scene, &bvh, sky);
    CpuBackend
        .bake(&tracer, &[p], &[0], &settings, &|_| {})
        .unwrap()[0]
}

/// The same, finding emitters only along the paths' own directions.
fn bake_one_paths_only(scene: &Scene, p: Vec3, settings: RadianceSettings) -> Sh9Rgb {
    let bvh = SceneBvh::build(scene);
    let sky = Sky::None;
    let tracer = Tracer::new(scene, &bvh, &sky).without_emitter_sampling();
    CpuBackend
        .bake(&tracer, &[p], &[0], &settings, &|_| {})
        .unwrap()[0]
}

#[test]
fn white_furnace_gives_the_geometric_series() {
    let (le, a) = (2.0f32, 0.5f32);
    let scene = load(&levels::furnace(Vec3::new(1.0, 1.5, 2.0), a, le));
    let p = Vec3::new(0.2, -0.3, 0.4);
    for bounces in 0..=2u32 {
        let settings = RadianceSettings {
            samples: 512,
            bounces,
            seed: 3,
        };
        let sh = bake_one_paths_only(&scene, p, settings);
        let expect: f32 = (0..=bounces).map(|k| le * a.powi(k as i32)).sum();
        let c0 = sh.coeffs[0][0] / (4.0 * PI).sqrt();
        // Every path carries exactly the series (uniform emission and albedo): no noise.
        assert!(
            (c0 - expect).abs() < 1e-4 * expect,
            "bounces {bounces}: {c0} vs {expect}"
        );
        for (i, c) in sh.coeffs.iter().enumerate().skip(1) {
            assert!(
                c[0].abs() < 2e-2 * sh.coeffs[0][0],
                "bounces {bounces}: band coefficient {i} = {}",
                c[0]
            );
        }
        let e = sh.irradiance(Vec3::new(0.3, 0.9, -0.3).normalize());
        assert!((e.x - PI * expect).abs() < 3e-2 * PI * expect);
    }
    // With emitters sampled too (multiple importance sampling), unbiased: close on average.
    for bounces in 0..=2u32 {
        let sh = bake_one(
            &scene,
            &Sky::None,
            p,
            RadianceSettings {
                samples: 4096,
                bounces,
                seed: 5,
            },
        );
        let expect: f32 = (0..=bounces).map(|k| le * a.powi(k as i32)).sum();
        let c0 = sh.coeffs[0][0] / (4.0 * PI).sqrt();
        assert!(
            (c0 - expect).abs() < 1e-2 * expect,
            "MIS, bounces {bounces}: {c0} vs {expect}"
        );
    }
    // Past the second bounce Russian roulette starts: unbiased, so close on average.
    let sh = bake_one_paths_only(
        &scene,
        p,
        RadianceSettings {
            samples: 8192,
            bounces: 4,
            seed: 1,
        },
    );
    let expect: f32 = (0..=4).map(|k| le * a.powi(k)).sum();
    let c0 = sh.coeffs[0][0] / (4.0 * PI).sqrt();
    assert!((c0 - expect).abs() < 1e-2 * expect, "{c0} vs {expect}");
}

#[test]
fn point_light_irradiance_is_inverse_square_with_l2_factor() {
    let (i, d) = (100.0f32, 2.0f32);
    let scene = point_light_scene(i, false);
    let p = scene.to_local(glam::DVec3::ZERO);
    let sh = bake_one(&scene, &Sky::None, p, RadianceSettings::default());
    let e = sh.irradiance(Vec3::X);
    let exact = i / (d * d);
    // The L2 truncation of a delta, reconstructed facing it: 1/4 + 1/2 + 5/16 = 1.0625.
    assert!(
        (e.x - 1.0625 * exact).abs() < 1e-4 * exact,
        "{e} vs {}",
        1.0625 * exact
    );
    assert!(
        (e.y - 0.5 * 1.0625 * exact).abs() < 1e-4 * exact,
        "colour is kept"
    );
    // Facing away: 1/4 - 1/2 + 5/16 = 1/16 (the truncation's ringing).
    assert!((sh.irradiance(Vec3::NEG_X).x - 0.0625 * exact).abs() < 1e-4 * exact);

    // A wall between them: the shadow ray is blocked and nothing arrives.
    let scene = point_light_scene(i, true);
    let p = scene.to_local(glam::DVec3::ZERO);
    let sh = bake_one(&scene, &Sky::None, p, RadianceSettings::default());
    assert!(sh.irradiance(Vec3::X).x.abs() < 1e-6);
}

#[test]
fn constant_sky_in_open_space() {
    let scene = point_light_scene(0.0, false);
    let p = scene.to_local(glam::DVec3::ZERO);
    let sh = bake_one(
        &scene,
        &Sky::Constant(Vec3::splat(0.5)),
        p,
        RadianceSettings::default(),
    );
    for n in [Vec3::X, Vec3::NEG_Y, Vec3::Z] {
        assert!(
            (sh.irradiance(n).x - 0.5 * PI).abs() < 1e-2,
            "{}",
            sh.irradiance(n)
        );
    }
}

#[test]
fn bvh_barycentrics_and_faces() {
    let mut g = Gltf::new();
    let m = g.mesh(
        &[[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 2.0, 0.0]],
        None,
        None,
        4,
    );
    g.instance(m);
    let scene = load(&g);
    let bvh = SceneBvh::build(&scene);
    let o = scene.to_local(glam::DVec3::new(0.5, 0.25, 3.0));
    let h = bvh.closest_hit(o, Vec3::NEG_Z, f32::INFINITY).unwrap();
    assert!((h.t - 3.0).abs() < 1e-5);
    assert!(
        (h.u - 0.25).abs() < 1e-5 && (h.v - 0.125).abs() < 1e-5,
        "{h:?}"
    );
    assert!(h.front_face && (h.normal - Vec3::Z).length() < 1e-6);
    let back = bvh
        .closest_hit(o - Vec3::Z * 6.0, Vec3::Z, f32::INFINITY)
        .unwrap();
    assert!(!back.front_face);
    assert!(bvh.occluded(o, Vec3::NEG_Z, 10.0));
    assert!(!bvh.occluded(o, Vec3::NEG_Z, 2.9));
    assert!(bvh.closest_hit(o, Vec3::Z, f32::INFINITY).is_none());
}

/// Paths traced together give, bit for bit, what each gives traced alone with the same stream
/// (the batch's bookkeeping loses and mixes nothing).
#[test]
fn paths_traced_together_match_paths_traced_alone() {
    use lpnn_bake::trace::radiance::PathStart;
    use rand::SeedableRng;
    use rand_pcg::Pcg64Mcg;
    let scene = import::load(&shared_scene("cornell_box.glb")).unwrap();
    let bvh = SceneBvh::build(&scene);
    let sky = Sky::Constant(Vec3::new(0.2, 0.3, 0.4));
    let tracer = Tracer::new(&scene, &bvh, &sky);
    let mut rng = lpnn_core::rng::stream(3, 0, 0);
    let (lo, hi) = (scene.bounds_min, scene.bounds_max);
    let starts: Vec<PathStart> = (0..200)
        .map(|i| {
            use rand::Rng;
            let t = Vec3::new(rng.random(), rng.random(), rng.random());
            PathStart {
                origin: lo + (hi - lo) * (0.1 + 0.8 * t),
                dir: lpnn_core::sphere::random_unit_vector(&mut rng),
                dir_pdf: (i % 2 == 0).then_some(1.0 / (4.0 * PI)),
            }
        })
        .collect();
    let streams = |i: usize| Pcg64Mcg::seed_from_u64(i as u64);
    let mut rngs: Vec<Pcg64Mcg> = (0..starts.len()).map(streams).collect();
    let together = tracer.trace_paths(&starts, 4, &mut rngs);
    let mut lit = 0;
    for (i, s) in starts.iter().enumerate() {
        let alone = tracer.path_radiance(*s, 4, &mut streams(i));
        assert_eq!(alone, together[i], "path {i}");
        lit += (alone != Vec3::ZERO) as usize;
    }
    assert!(lit > 100, "{lit}");
}

/// Axis-parallel rays, with both signs of zero in the other components, hit what they face.
#[test]
fn axis_parallel_rays_hit() {
    let scene = load(&levels::furnace(Vec3::splat(1.0), 0.5, 1.0));
    let bvh = SceneBvh::build(&scene);
    let world = glam::DVec3::new(0.1, 0.2, 0.3);
    let o = scene.to_local(world);
    for axis in 0..3 {
        for sign in [1.0f32, -1.0] {
            for zero in [0.0f32, -0.0] {
                let mut d = Vec3::splat(zero);
                d[axis] = sign;
                let h = bvh.closest_hit(o, d, f32::INFINITY);
                let t = 1.0 - sign * world[axis] as f32;
                assert!(h.is_some_and(|h| (h.t - t).abs() < 1e-4), "{d:?}: {h:?}");
                assert!(bvh.occluded(o, d, 2.0), "{d:?}");
            }
        }
    }
}

/// Möller-Trumbore over every triangle, in f64: the nearest `t`.
fn brute_force(scene: &Scene, o: Vec3, d: Vec3) -> f64 {
    let mut best = f64::INFINITY;
    for t in &scene.positions {
        let [a, b, c] = t.map(|p| p.as_dvec3());
        let (e1, e2) = (b - a, c - a);
        let pv = d.as_dvec3().cross(e2);
        let det = e1.dot(pv);
        if det.abs() < 1e-18 {
            continue;
        }
        let s = o.as_dvec3() - a;
        let u = s.dot(pv) / det;
        let q = s.cross(e1);
        let v = d.as_dvec3().dot(q) / det;
        let tt = e2.dot(q) / det;
        if u >= 0.0 && v >= 0.0 && u + v <= 1.0 && tt > 0.0 {
            best = best.min(tt);
        }
    }
    best
}

/// Degenerate geometry, far from the origin: 20k coplanar triangles (boxes of zero thickness),
/// 50 copies of one triangle, 200 slivers 10 µm wide, all 100 km out. Every query agrees with
/// brute force, batched or not, including rays that graze the plane.
#[test]
fn bvh_handles_degenerate_geometry() {
    let far = Vec3::new(1.0e5, 0.0, -1.0e5);
    let mut mesh = levels::MeshData::default();
    mesh.quad(far, Vec3::X * 10.0, Vec3::NEG_Z * 10.0, 100, 100);
    for _ in 0..50 {
        let base = mesh.positions.len() as u32;
        for p in [[2.0, 1.0, -2.0], [4.0, 1.0, -2.0], [2.0, 1.0, -4.0]] {
            mesh.positions.push((far + Vec3::from_array(p)).to_array());
        }
        mesh.indices.extend_from_slice(&[base, base + 1, base + 2]);
    }
    for i in 0..200 {
        let base = mesh.positions.len() as u32;
        let x = 0.05 * i as f32;
        for p in [[x, 2.0, -1.0], [x, 2.0, -9.0], [x + 1e-5, 2.0, -5.0]] {
            mesh.positions.push((far + Vec3::from_array(p)).to_array());
        }
        mesh.indices.extend_from_slice(&[base, base + 1, base + 2]);
    }
    let mut g = Gltf::new();
    let m = g.material([0.5; 3], [0.0; 3], None, true);
    mesh.add_to(&mut g, m);
    let scene = load(&g);
    let bvh = SceneBvh::build(&scene);
    let mut rng = lpnn_core::rng::stream(11, 0, 0);
    let (lo, hi) = (scene.bounds_min, scene.bounds_max + Vec3::Y);
    let rays: Vec<lpnn_core::ray::Ray> = (0..3_000)
        .map(|i| {
            use rand::Rng;
            let o = lo + (hi - lo) * Vec3::new(rng.random(), rng.random(), rng.random());
            let dir = lpnn_core::sphere::random_unit_vector(&mut rng);
            let (origin, dir) = if i % 3 == 0 {
                // Grazing: just above the plane, nearly parallel to it.
                let o = Vec3::new(o.x, lo.y + 1e-4, o.z);
                (o, Vec3::new(dir.x, -1e-3, dir.z).normalize())
            } else {
                (o, dir)
            };
            lpnn_core::ray::Ray {
                origin,
                dir,
                t_max: f32::INFINITY,
            }
        })
        .collect();
    let mut hits = vec![None; rays.len()];
    bvh.closest_hits(&rays, &mut hits);
    let mut n_hits = 0;
    for (r, h) in rays.iter().zip(&hits) {
        assert_eq!(*h, bvh.closest_hit(r.origin, r.dir, r.t_max));
        let best = brute_force(&scene, r.origin, r.dir);
        match h {
            Some(h) => assert!(
                (h.t as f64 - best).abs() < 1e-3 * best.max(1.0),
                "{} vs {best} for {r:?}",
                h.t
            ),
            None => assert!(best.is_infinite(), "missed a hit at {best} for {r:?}"),
        }
        n_hits += h.is_some() as usize;
    }
    assert!(n_hits > 1_000, "{n_hits}");
}

#[test]
fn bvh_agrees_with_brute_force() {
    let scene = load(&levels::atrium(20_000));
    let bvh = SceneBvh::build(&scene);
    let mut rng = lpnn_core::rng::stream(5, 0, 0);
    let (lo, hi) = (scene.bounds_min, scene.bounds_max);
    for _ in 0..2_000 {
        use rand::Rng;
        let o = lo + (hi - lo) * Vec3::new(rng.random(), rng.random(), rng.random());
        let d = lpnn_core::sphere::random_unit_vector(&mut rng);
        let best = brute_force(&scene, o, d);
        let hit = bvh.closest_hit(o, d, f32::INFINITY);
        match hit {
            Some(h) => assert!(
                (h.t as f64 - best).abs() < 1e-3 * best.max(1.0),
                "{} vs {best}",
                h.t
            ),
            None => assert!(best.is_infinite(), "missed a hit at {best}"),
        }
    }
}

/// Every way of asking gives the same answers, bit for bit: ray by ray or batched (interleaved
/// and prefetching, as for trees beyond the cache, or one ray at a time; the build chooses
/// by the tree's size and the machine's cache, both are tested on both scenes), AVX2 or
/// portable kernel.
#[test]
fn traversal_kernels_and_batches_agree_exactly() {
    use lpnn_bake::bvh::traverse::Kernel;
    use lpnn_core::ray::Ray;
    let atrium = load(&levels::atrium(300_000));
    let cornell = import::load(&shared_scene("cornell_box.glb")).unwrap();
    for scene in [&atrium, &cornell] {
        let mut auto = SceneBvh::build(scene);
        let mut portable = SceneBvh::build(scene).with_kernel(Kernel::Portable);
        let mut rng = lpnn_core::rng::stream(9, 0, 0);
        let (lo, hi) = (scene.bounds_min, scene.bounds_max);
        let rays: Vec<Ray> = (0..20_000)
            .map(|i| {
                use rand::Rng;
                let o = lo + (hi - lo) * Vec3::new(rng.random(), rng.random(), rng.random());
                let dir = lpnn_core::sphere::random_unit_vector(&mut rng);
                // Unlimited, and limited to a few metres (culls part of the tree).
                let t_max = if i % 2 == 0 { f32::INFINITY } else { 3.0 };
                Ray {
                    origin: o,
                    dir,
                    t_max,
                }
            })
            .collect();
        for beyond_cache in [true, false] {
            auto = auto.with_interleave(beyond_cache);
            portable = portable.with_interleave(beyond_cache);
            assert_eq!(auto.interleaves(), beyond_cache);
            assert_eq!(auto.prefetches_any(), beyond_cache);
            let mut hits = vec![None; rays.len()];
            auto.closest_hits(&rays, &mut hits);
            let mut hits_portable = vec![None; rays.len()];
            portable.closest_hits(&rays, &mut hits_portable);
            let mut blocked = vec![false; rays.len()];
            auto.occluded_many(&rays, &mut blocked);
            let mut blocked_portable = vec![false; rays.len()];
            portable.occluded_many(&rays, &mut blocked_portable);
            let mut n_hits = 0;
            for (i, r) in rays.iter().enumerate() {
                let one = auto.closest_hit(r.origin, r.dir, r.t_max);
                assert_eq!(one, hits[i], "ray {i}: batched");
                assert_eq!(one, hits_portable[i], "ray {i}: portable");
                assert_eq!(portable.closest_hit(r.origin, r.dir, r.t_max), one);
                let occ = auto.occluded(r.origin, r.dir, r.t_max);
                assert_eq!(occ, blocked[i], "ray {i}: batched occlusion");
                assert_eq!(occ, blocked_portable[i], "ray {i}: portable occlusion");
                assert_eq!(portable.occluded(r.origin, r.dir, r.t_max), occ);
                // Occlusion is the closest hit's existence, short of the limit.
                assert_eq!(occ, one.is_some_and(|h| h.t < r.t_max), "ray {i}");
                n_hits += one.is_some() as usize;
            }
            // Both kinds of ray occur.
            assert!(n_hits > 1_000 && n_hits < rays.len(), "{n_hits}");
        }
    }
}

/// Ray `i` of the exactness tests: from a uniform point of the scene's bounds, every other one
/// axis-parallel (those graze walls lying on their boxes' faces), the rest uniform.
fn grazing_ray(scene: &Scene, rng: &mut impl rand::Rng, i: usize) -> (Vec3, Vec3) {
    let (lo, hi) = (scene.bounds_min, scene.bounds_max);
    let o = lo + (hi - lo) * Vec3::new(rng.random(), rng.random(), rng.random());
    let dir = if i.is_multiple_of(2) {
        lpnn_core::sphere::random_unit_vector(rng)
    } else {
        [Vec3::X, Vec3::NEG_Y, Vec3::Z, Vec3::NEG_X][i / 2 % 4]
    };
    (o, dir)
}

/// The traversal finds exactly the hit that testing every triangle finds (same triangle, same
/// `t`, `u`, `v`): no box a ray touches is skipped, even where walls lie on box faces or the
/// hit is a few centimetres from the origin.
#[test]
fn traversal_finds_the_brute_force_hit_exactly() {
    use lpnn_bake::bvh::traverse::{PreparedTriangle, TraversalRay, brute_force};
    for (scene, n) in [
        (load(&levels::corridors(2, 6)), 20_000),
        (load(&levels::atrium(20_000)), 5_000),
        (
            import::load(&shared_scene("cornell_box.glb")).unwrap(),
            20_000,
        ),
    ] {
        let bvh = SceneBvh::build(&scene);
        let all: Vec<_> = scene
            .positions
            .iter()
            .enumerate()
            .map(|(i, t)| PreparedTriangle::new(t[0].into(), t[1].into(), t[2].into(), i as u32))
            .collect();
        let mut rng = lpnn_core::rng::stream(12, 0, 0);
        let mut n_hits = 0;
        for i in 0..n {
            let (o, dir) = grazing_ray(&scene, &mut rng, i);
            let ray = TraversalRay::new(o.into(), dir.into(), bvh.reach());
            let want = brute_force(&all, &ray, f32::INFINITY).map(|h| (h.t, h.triangle, h.u, h.v));
            let got = bvh
                .closest_hit(o, dir, f32::INFINITY)
                .map(|h| (h.t, h.triangle, h.u, h.v));
            assert_eq!(got, want, "ray {i} from {o} along {dir}");
            n_hits += got.is_some() as usize;
        }
        assert!(n_hits > n / 4, "{n_hits}");
    }
}

/// The traversal's answers depend on the triangles alone, not on how a tree holds them: the
/// bake's tree and obvhs's PLOC tree (very different boxes) give the same hits bit for bit,
/// through the same kernel. Walls lying on box faces (corridors), a large atrium, a real scene.
#[test]
fn two_different_trees_give_the_same_hits() {
    use lpnn_bake::bvh::collapse::WideTree;
    use lpnn_bake::bvh::traverse::{Kernel, PreparedTriangle, TraversalRay, Tree, stack_len};
    use lpnn_core::ray::Ray;
    for scene in [
        load(&levels::corridors(3, 8)),
        load(&levels::atrium(300_000)),
        import::load(&shared_scene("cornell_box.glb")).unwrap(),
    ] {
        let bvh = SceneBvh::build(&scene);
        let tris = lpnn_bake::bvh::obvhs_triangles(&scene);
        let ploc = obvhs::bvh2::builder::build_bvh2_from_tris(
            &tris,
            obvhs::BvhBuildParams {
                max_prims_per_leaf: 1,
                ..obvhs::BvhBuildParams::medium_build()
            },
            &mut std::time::Duration::default(),
        );
        let wide = WideTree::new(&ploc, |i| {
            let t = &tris[i as usize];
            PreparedTriangle::new(t.v0, t.v1, t.v2, i)
        });
        let other = Tree {
            tree: &wide,
            kernel: Kernel::Auto,
            beyond_cache: false,
        };
        let mut stack = vec![(0u32, 0.0f32); stack_len(&wide.nodes)];
        let mut rng = lpnn_core::rng::stream(11, 0, 0);
        let mut n_hits = 0;
        for i in 0..20_000 {
            let (o, dir) = grazing_ray(&scene, &mut rng, i);
            let r = Ray {
                origin: o,
                dir,
                t_max: if i % 3 == 0 { 2.0 } else { f32::INFINITY },
            };
            let ray = TraversalRay::new(o.into(), dir.into(), bvh.reach());
            let theirs = other
                .closest(&ray, r.t_max, &mut stack)
                .map(|h| (h.t, h.triangle, h.u, h.v));
            let ours = bvh
                .closest_hit(o, dir, r.t_max)
                .map(|h| (h.t, h.triangle, h.u, h.v));
            assert_eq!(ours, theirs, "ray {i}: {r:?}");
            assert_eq!(
                bvh.occluded(o, dir, r.t_max),
                other.any(&ray, r.t_max, &mut stack),
                "ray {i}: occlusion"
            );
            n_hits += ours.is_some() as usize;
        }
        assert!(n_hits > 1_000, "{n_hits}");
    }
}

#[test]
fn candidates_inside_solid_blocks_are_left_out() {
    let mut g = Gltf::new();
    let wall = g.material([0.8; 3], [0.0; 3], None, false);
    let mut room = levels::MeshData::default();
    room.cuboid(Vec3::splat(-4.0), Vec3::splat(4.0), true, 2);
    room.add_to(&mut g, wall);
    let mut block = levels::MeshData::default();
    block.cuboid(
        Vec3::new(-1.2, -4.0, -1.2),
        Vec3::new(1.2, 0.2, 1.2),
        false,
        2,
    );
    block.add_to(&mut g, wall);
    g.light(
        json!({"type": "point", "intensity": 50.0}),
        json!({"translation": [0.0, 3.0, 0.0]}),
    );
    let scene = load(&g);
    let bvh = SceneBvh::build(&scene);
    let mut settings = ChainSettings {
        density: Density::Spacing(1.0),
        ..Default::default()
    };
    settings.radiance.samples = 32;
    let set = bake_candidates(
        &Tracer::new(&scene, &bvh, &Sky::None),
        &CpuBackend,
        &settings,
        &Progress::quiet(),
    )
    .unwrap();
    assert_eq!(set.lattice.dims, UVec3::splat(8));
    for i in 0..set.classes.len() {
        let p = set.world_position(i).as_vec3();
        let inside = p.x.abs() < 1.2 && p.z.abs() < 1.2 && p.y < 0.2;
        let want = if inside {
            CandidateClass::InsideGeometry
        } else {
            CandidateClass::Free
        };
        assert_eq!(set.classes[i], want, "candidate {i} at {p}");
        assert_eq!(set.features[i].is_some(), !inside);
        if let Some(f) = set.features[i] {
            assert!(f.iter().all(|v| v.is_finite()));
            assert!((0.0..=1.0).contains(&f[26]));
            assert_eq!([f[3], f[7], f[11], f[15], f[19], f[23]], [1.0; 6]);
        }
    }
    // Lattice points at x, z in {-0.5, 0.5} and y in {-3.5, ..., -0.5}.
    assert_eq!(set.counts.inside_geometry, 2 * 2 * 4);
}

fn chain(threads: usize, seed: u64) -> (Vec<Sh9Rgb>, Vec<Option<[f32; 30]>>) {
    let scene = import::load(&shared_scene("cornell_box.glb")).unwrap();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let bvh = SceneBvh::build(&scene);
        let mut settings = ChainSettings::default().with_seed(seed);
        settings.density = Density::Resolution(8);
        settings.radiance.samples = 64;
        let set = bake_candidates(
            &Tracer::new(&scene, &bvh, &Sky::None),
            &CpuBackend,
            &settings,
            &Progress::quiet(),
        )
        .unwrap();
        (set.sh, set.features)
    })
}

#[test]
fn same_seed_same_bits_whatever_the_threads() {
    let one = chain(1, 7);
    let two = chain(2, 7);
    let bits = |v: &(Vec<Sh9Rgb>, Vec<Option<[f32; 30]>>)| -> Vec<u32> {
        v.0.iter()
            .flat_map(|s| s.to_flat())
            .chain(v.1.iter().flatten().flatten().copied())
            .map(f32::to_bits)
            .collect()
    };
    assert_eq!(bits(&one), bits(&two));
    assert_ne!(
        bits(&one),
        bits(&chain(2, 8)),
        "another seed gives other noise"
    );
}

#[test]
fn shared_scenes_bake_to_finite_lighting() {
    for name in [
        "CornellBox.glb",
        "PCCMExample.glb",
        "MixedLightingExample/MixedLightingExample.gltf",
    ] {
        let scene = import::load(&shared_scene(name)).unwrap();
        let bvh = SceneBvh::build(&scene);
        let mut settings = ChainSettings {
            density: Density::Resolution(6),
            ..Default::default()
        };
        settings.radiance.samples = 64;
        let sky = Sky::Constant(Vec3::splat(0.1));
        let set = bake_candidates(
            &Tracer::new(&scene, &bvh, &sky),
            &CpuBackend,
            &settings,
            &Progress::quiet(),
        )
        .unwrap();
        assert!(set.counts.free > 0, "{name}");
        let lit = set.sh.iter().filter(|s| s.coeffs[0][0] > 0.0).count();
        assert!(
            lit * 2 > set.counts.free,
            "{name}: most free candidates receive light"
        );
        assert!(set.sh.iter().all(|s| s.is_finite()), "{name}");
    }
}

#[test]
fn emitter_sampling_cuts_noise_without_bias() {
    let scene = import::load(&shared_scene("cornell_box.glb")).unwrap();
    let bvh = SceneBvh::build(&scene);
    let sky = Sky::None;
    let points: Vec<Vec3> = (0..24)
        .map(|i| {
            Vec3::new(
                -1.5 + 0.13 * i as f32,
                -0.5 + 0.04 * i as f32,
                1.0 - 0.08 * i as f32,
            )
        })
        .collect();
    let ids: Vec<u64> = (0..points.len() as u64).collect();
    let bake = |tracer: &Tracer, samples: u32, seed: u64| {
        let s = RadianceSettings {
            samples,
            bounces: 2,
            seed,
        };
        CpuBackend.bake(tracer, &points, &ids, &s, &|_| {}).unwrap()
    };
    let rel = |a: &[Sh9Rgb], b: &[Sh9Rgb]| {
        let (mut num, mut den) = (0.0f64, 0.0f64);
        for (x, y) in a.iter().zip(b) {
            let (ex, ey) = (x.irradiance(Vec3::Y), y.irradiance(Vec3::Y));
            num += (ex - ey).length_squared() as f64;
            den += ey.length_squared() as f64;
        }
        (num / den).sqrt()
    };
    let mis = Tracer::new(&scene, &bvh, &sky);
    let paths = Tracer::new(&scene, &bvh, &sky).without_emitter_sampling();
    let noise_mis = rel(&bake(&mis, 256, 1), &bake(&mis, 256, 2));
    let noise_paths = rel(&bake(&paths, 256, 1), &bake(&paths, 256, 2));
    eprintln!("noise: MIS {noise_mis:.4}, paths only {noise_paths:.4}");
    assert!(
        noise_mis < 0.5 * noise_paths,
        "MIS {noise_mis} vs paths only {noise_paths}"
    );
    // Both estimate the same field.
    let mean = |v: &[Sh9Rgb]| v.iter().map(|s| s.coeffs[0][0] as f64).sum::<f64>();
    let (a, b) = (mean(&bake(&mis, 2048, 3)), mean(&bake(&paths, 8192, 4)));
    eprintln!("means: MIS {a:.4}, paths only {b:.4}");
    assert!((a - b).abs() < 0.05 * b, "{a} vs {b}");
}

#[test]
fn unlit_pockets_in_double_sided_meshes_are_enclosed_not_free() {
    // cornell_box.glb's logo cube is closed and double-sided: its inside passes the back-face
    // test, and six candidates there used to be free with all-zero SH.
    let scene = import::load(&shared_scene("cornell_box.glb")).unwrap();
    let bvh = SceneBvh::build(&scene);
    let set = bake_candidates(
        &Tracer::new(&scene, &bvh, &Sky::None),
        &CpuBackend,
        &ChainSettings::default(),
        &Progress::quiet(),
    )
    .unwrap();
    assert_eq!(set.counts.enclosed, 6, "{:?}", set.counts);
    assert_eq!(
        set.counts.free + set.counts.inside_geometry + set.counts.enclosed,
        set.counts.total
    );
    for i in 0..set.classes.len() {
        if set.classes[i] == CandidateClass::Free {
            assert!(set.sh[i] != Sh9Rgb::ZERO, "free candidate {i} is unlit");
        }
    }
    // A closed room with no light at all is refused after its bake, saying what light it has;
    // allowed, nothing is lit, so nothing is called enclosed, and its candidates stay free.
    let dark = load(&levels::furnace(Vec3::splat(1.0), 0.5, 0.0));
    let bvh = SceneBvh::build(&dark);
    let mut c = ChainSettings {
        density: Density::Resolution(4),
        ..Default::default()
    };
    c.radiance.samples = 16;
    let e = bake_candidates(
        &Tracer::new(&dark, &bvh, &Sky::None),
        &CpuBackend,
        &c,
        &Progress::quiet(),
    )
    .unwrap_err();
    assert!(
        e.to_string()
            .contains("no light reached any of the 64 candidates"),
        "{e}"
    );
    c.allow_unlit = true;
    let set = bake_candidates(
        &Tracer::new(&dark, &bvh, &Sky::None),
        &CpuBackend,
        &c,
        &Progress::quiet(),
    )
    .unwrap();
    assert_eq!(
        (set.counts.enclosed, set.counts.free),
        (0, set.counts.total)
    );
}

/// A user box is checked once, in the library: inverted or non-finite bounds are refused with
/// the axis, never swapped; a box beside the scene is refused too.
#[test]
fn user_bounds_are_checked_never_swapped() {
    use glam::DVec3;
    use lpnn_bake::chain::ChainError;
    let scene = import::load(&shared_scene("PCCMExample.glb")).unwrap();
    let bvh = SceneBvh::build(&scene);
    let tracer = Tracer::new(&scene, &bvh, &Sky::None);
    let bake = |lo: DVec3, hi: DVec3| {
        let s = ChainSettings {
            bounds: Some((lo, hi)),
            density: Density::Resolution(3),
            ..Default::default()
        };
        bake_candidates(&tracer, &CpuBackend, &s, &Progress::quiet())
    };
    let e = bake(DVec3::new(1.0, 0.0, 0.0), DVec3::new(0.0, 1.0, 1.0)).unwrap_err();
    assert!(matches!(e, ChainError::Bounds(_)), "{e}");
    assert!(e.to_string().contains("on the x axis"), "{e}");
    let e = bake(DVec3::splat(f64::NAN), DVec3::ONE).unwrap_err();
    assert!(e.to_string().contains("not finite"), "{e}");
    let e = bake(DVec3::splat(1e6), DVec3::splat(1e6 + 1.0)).unwrap_err();
    assert!(matches!(e, ChainError::BoundsOutsideScene(..)), "{e}");
    let lo = scene.to_world(scene.bounds_min);
    let hi = scene.to_world(scene.bounds_max);
    assert!(bake(lo, (lo + hi) * 0.5).unwrap().counts.total > 0);
}

/// The chain's batched feature rays give the bits of the per-candidate function.
#[test]
fn batched_feature_rays_give_the_per_candidate_features() {
    use lpnn_core::features::features;
    use lpnn_core::field::ShField;
    let scene = import::load(&shared_scene("cornell_box.glb")).unwrap();
    let bvh = SceneBvh::build(&scene);
    let tracer = Tracer::new(&scene, &bvh, &Sky::None);
    let mut cs = ChainSettings {
        density: Density::Resolution(10),
        ..Default::default()
    };
    cs.radiance.samples = 16;
    let set = bake_candidates(&tracer, &CpuBackend, &cs, &Progress::quiet()).unwrap();
    let field = ShField::new(set.lattice, &set.classes, set.sh.clone()).unwrap();
    let points = set.lattice.positions();
    let mut n = 0;
    for (i, f) in set.features.iter().enumerate() {
        if let Some(f) = f {
            let one = features(i, points[i], &field, &bvh, &cs.features);
            assert!(
                f.iter().zip(&one).all(|(a, b)| a.to_bits() == b.to_bits()),
                "{i}"
            );
            n += 1;
        }
    }
    assert!(n > 500, "{n}");
}

/// A candidate a few centimetres from a point or spot light is at a light and left out (never
/// baked); one farther than a quarter spacing stays free, directional lights have no position,
/// and a clearance of 0 turns the test off.
#[test]
fn candidates_at_punctual_lights_are_left_out() {
    // Resolution 4 in a 2 m box: spacing 0.5 m, candidates at +-0.25 and +-0.75 on each axis.
    let mut g = levels::furnace(Vec3::splat(1.0), 0.5, 0.0);
    g.light(
        json!({"type": "point", "intensity": 5.0}),
        json!({"translation": [0.3, 0.25, 0.25]}),
    );
    g.light(
        json!({"type": "spot", "intensity": 5.0, "spot": {"outerConeAngle": 0.8}}),
        json!({"translation": [-0.25, -0.45, -0.25]}),
    );
    g.light(
        json!({"type": "directional", "intensity": 5.0}),
        json!({"translation": [0.75, 0.75, 0.75]}),
    );
    let scene = load(&g);
    let bvh = SceneBvh::build(&scene);
    let try_bake = |clearance: f32| {
        let mut c = ChainSettings {
            density: Density::Resolution(4),
            ..Default::default()
        };
        c.radiance.samples = 16;
        c.classify.light_clearance = clearance;
        bake_candidates(
            &Tracer::new(&scene, &bvh, &Sky::None),
            &CpuBackend,
            &c,
            &Progress::quiet(),
        )
    };
    let bake = |clearance: f32| try_bake(clearance).unwrap();
    for bad in [-0.1, f32::NAN, f32::INFINITY] {
        let e = try_bake(bad).unwrap_err().to_string();
        assert!(e.contains("light clearance"), "{bad}: {e}");
    }
    let set = bake(0.25);
    assert_eq!(set.counts.at_light, 1, "{:?}", set.counts);
    assert_eq!(
        set.counts.free + set.counts.inside_geometry + set.counts.enclosed + set.counts.at_light,
        set.counts.total
    );
    let at: Vec<usize> = (0..set.classes.len())
        .filter(|i| set.classes[*i] == CandidateClass::AtLight)
        .collect();
    let p = set.world_position(at[0]);
    assert!(
        (p - glam::DVec3::splat(0.25)).length() < 1e-6,
        "the candidate 5 cm from the point light, not {p}"
    );
    assert_eq!(set.sh[at[0]], Sh9Rgb::ZERO, "never baked");
    assert!(!set.free().contains(&at[0]));
    // The spot light is 0.2 m (0.4 spacings) from its nearest candidate: free.
    let off = bake(0.0);
    assert_eq!(off.counts.at_light, 0);
    assert_eq!(off.counts.free, set.counts.free + 1);
}

//! The stiff and extreme suite: scenes and inputs at the edges of what a level can be. Every
//! case asserts finite output, a valid tetrahedralization by the layout's independent checks
//! (`Layout::check_tetrahedra`) where a layout is made, a bounded error against an analytic
//! answer where one exists, and no panic.
//!
//! | case | what it checks |
//! | --- | --- |
//! | `far_from_origin_1e6_m` | a furnace room 1,000 km out: the series, a valid layout |
//! | `tiny_scene_1e-4_m`, `huge_scene_1e5_m` | the furnace series at 0.1 mm and 100 km |
//! | `light_of_1e9_candela_a_centimetre_from_a_wall` | direct light exact at 1e9 cd, finite |
//! | `sun_through_a_one_cell_slit` | a lit strip in a dark box, finite, valid layout |
//! | `albedo_one_furnace_at_many_bounces` | B + 1 with Russian roulette, 8 and 16 bounces |
//! | `hdr_sky_of_1e5` | irradiance π × 1e5 in the open |
//! | `emitter_of_1e-6_square_metres` | a tiny lamp against its small-source limit |
//! | `probes_exactly_on_walls` | a lattice whose centres lie in a wall's plane |
//! | `grids_with_duplicates` | repeated probe positions triangulate and interpolate |
//! | `coplanar_and_collinear_probes` | plane and line layouts, finite interpolation |
//! | `constant_and_non_finite_scores` | selection keeps the asked count, no panic |
//! | `zero_to_four_probes` | point, line, plane and volume layouts |

mod common;

use common::{load, point_light_scene};
use glam::{DVec3, Vec3};
use lpnn_bake::backend::{BakeBackend, CpuBackend};
use lpnn_bake::bvh::SceneBvh;
use lpnn_bake::chain::ChainSettings;
use lpnn_bake::job::{BakeJob, JobTarget, bake_layout};
use lpnn_bake::scene::Scene;
use lpnn_bake::trace::radiance::{RadianceSettings, Tracer};
use lpnn_bake::trace::sky::Sky;
use lpnn_core::candidates::Density;
use lpnn_core::layout::{Layout, Provenance};
use lpnn_core::placement::Uniform;
use lpnn_core::progress::Progress;
use lpnn_core::select::{SelectRule, select};
use lpnn_core::sh::Sh9Rgb;
use lpnn_core::tetra::Tetrahedralization;
use lpnn_tests::{Gltf, levels};
use serde_json::json;
use std::f32::consts::PI;

/// The same scene under one more root node moved by `t` metres.
fn moved(mut g: Gltf, t: [f64; 3]) -> Gltf {
    let roots = g.json["scenes"][0]["nodes"].take();
    let n = g.node(json!({"children": roots, "translation": t}));
    g.json["scenes"][0]["nodes"] = json!([n]);
    g
}

fn finite(sh: &Sh9Rgb) -> bool {
    sh.coeffs.iter().flatten().all(|c| c.is_finite())
}

fn bake_at(scene: &Scene, sky: &Sky, p: Vec3, s: RadianceSettings, paths_only: bool) -> Sh9Rgb {
    let bvh = SceneBvh::build(scene);
    let mut tracer = Tracer::new(scene, &bvh, sky);
    if paths_only {
        tracer = tracer.without_emitter_sampling();
    }
    let sh = CpuBackend.bake(&tracer, &[p], &[0], &s, &|_| {}).unwrap()[0];
    assert!(finite(&sh), "{sh:?}");
    sh
}

/// Mean radiance from the DC coefficient.
fn mean_radiance(sh: &Sh9Rgb) -> f32 {
    sh.coeffs[0][0] / (4.0 * PI).sqrt()
}

/// The whole job with uniform placement: finite SH, a valid layout, finite metrics.
fn job(scene: &Scene, sky: &Sky, res: u32) -> Layout {
    let bvh = SceneBvh::build(scene);
    let mut chain = ChainSettings {
        density: Density::Resolution(res),
        ..ChainSettings::default()
    };
    chain.radiance.samples = 32;
    let mut j = BakeJob {
        chain,
        target: JobTarget::Rt(0.5),
        ..BakeJob::default()
    };
    j.eval.eps = 32;
    j.eval.ref_samples = 32;
    let out = bake_layout(
        &Tracer::new(scene, &bvh, sky),
        &CpuBackend,
        &j,
        &Uniform,
        &Progress::quiet(),
    )
    .unwrap();
    out.layout
        .check_tetrahedra()
        .expect("a valid tetrahedralization");
    assert!(
        out.layout
            .probes
            .iter()
            .all(|p| p.sh.iter().all(|c| c.is_finite()))
    );
    let r = out.report.expect("evaluated");
    assert!(r.layout.display_percent.is_finite() && r.layout.relative_rmse.is_finite());
    assert!((0.0..=200.0).contains(&r.layout.display_percent));
    out.layout
}

fn furnace_series(half: f32, shift: [f64; 3]) {
    let (le, a) = (2.0f32, 0.5f32);
    let scene = load(&moved(levels::furnace(Vec3::splat(half), a, le), shift));
    let p = scene.to_local(DVec3::from(shift) + DVec3::splat(0.1 * half as f64));
    for bounces in 0..=2 {
        let s = RadianceSettings {
            samples: 256,
            bounces,
            seed: 1,
        };
        let got = mean_radiance(&bake_at(&scene, &Sky::None, p, s, true));
        let want: f32 = (0..=bounces).map(|k| le * a.powi(k as i32)).sum();
        assert!(
            (got - want).abs() < 1e-3 * want,
            "half {half}, bounces {bounces}: {got} vs {want}"
        );
    }
    job(&scene, &Sky::None, 4);
}

#[test]
fn far_from_origin_1e6_m() {
    furnace_series(2.0, [1e6, -3e5, 7e5]);
}

#[test]
#[allow(non_snake_case)]
fn tiny_scene_1e_4_m() {
    furnace_series(1e-4, [0.0; 3]);
}

#[test]
fn huge_scene_1e5_m() {
    furnace_series(1e5, [0.0; 3]);
}

#[test]
fn light_of_1e9_candela_a_centimetre_from_a_wall() {
    // A black wall at x = 0, a 1e9 cd light 1 cm in front of it, a probe 1 m out.
    let mut g = Gltf::new();
    let black = g.material([0.0; 3], [0.0; 3], None, true);
    let wall = g.mesh(
        &[[0.0, -5.0, -5.0], [0.0, 5.0, -5.0], [0.0, 0.0, 5.0]],
        None,
        Some(black),
        4,
    );
    g.instance(wall);
    g.light(
        json!({"type": "point", "intensity": 1e9}),
        json!({"translation": [0.01, 0.0, 0.0]}),
    );
    let scene = load(&g);
    let p = scene.to_local(DVec3::new(1.01, 0.0, 0.0));
    let sh = bake_at(&scene, &Sky::None, p, RadianceSettings::default(), false);
    let want = 1.0625 * 1e9f32; // facing the light, 1 m away: I / d², with the L2 factor
    let got = sh.irradiance(Vec3::NEG_X).x;
    assert!((got - want).abs() < 1e-4 * want, "{got} vs {want}");
}

#[test]
fn sun_through_a_one_cell_slit() {
    // A closed 4 m box of 0.2 m slabs with a 0.25 m slit across its roof; the sun overhead.
    let mut g = Gltf::new();
    let white = g.material([0.8; 3], [0.0; 3], None, false);
    let mut m = lpnn_tests::levels::MeshData::default();
    let (h, t) = (2.0f32, 0.2f32);
    m.cuboid(
        Vec3::new(-h - t, -h - t, -h - t),
        Vec3::new(h + t, -h, h + t),
        false,
        1,
    );
    m.cuboid(
        Vec3::new(-h - t, -h, -h - t),
        Vec3::new(-h, h, h + t),
        false,
        1,
    );
    m.cuboid(
        Vec3::new(h, -h, -h - t),
        Vec3::new(h + t, h, h + t),
        false,
        1,
    );
    m.cuboid(Vec3::new(-h, -h, -h - t), Vec3::new(h, h, -h), false, 1);
    m.cuboid(Vec3::new(-h, -h, h), Vec3::new(h, h, h + t), false, 1);
    m.cuboid(Vec3::new(-h, h, -h), Vec3::new(-0.125, h + t, h), false, 1);
    m.cuboid(Vec3::new(0.125, h, -h), Vec3::new(h, h + t, h), false, 1);
    m.add_to(&mut g, white);
    // Straight down: the node's −Z turned to −Y.
    let q = glam::Quat::from_rotation_x(-std::f32::consts::FRAC_PI_2);
    g.light(
        json!({"type": "directional", "intensity": 1e5}),
        json!({"rotation": [q.x, q.y, q.z, q.w]}),
    );
    let scene = load(&g);
    let layout = job(&scene, &Sky::None, 16);
    let lit = layout.probes.iter().filter(|p| p.sh[0] > 0.0).count();
    assert!(lit > 0, "light enters through the slit");
}

#[test]
fn albedo_one_furnace_at_many_bounces() {
    // Emission 1, albedo 1: B + 1 after B bounces, with Russian roulette from the third on.
    let scene = load(&levels::furnace(Vec3::new(1.0, 1.5, 2.0), 1.0, 1.0));
    for bounces in [8u32, 16] {
        let s = RadianceSettings {
            samples: 4096,
            bounces,
            seed: 2,
        };
        let got = mean_radiance(&bake_at(&scene, &Sky::None, Vec3::ZERO, s, true));
        let want = (bounces + 1) as f32;
        assert!(
            (got - want).abs() < 0.03 * want,
            "bounces {bounces}: {got} vs {want}"
        );
    }
}

#[test]
fn hdr_sky_of_1e5() {
    // Open space with a light of 0 cd: only the sky lights the probe.
    let scene = point_light_scene(0.0, false);
    let p = scene.to_local(DVec3::ZERO);
    let sky = Sky::Constant(Vec3::splat(1e5));
    let sh = bake_at(&scene, &sky, p, RadianceSettings::default(), false);
    for n in [Vec3::X, Vec3::NEG_Y, Vec3::Z] {
        let e = sh.irradiance(n).x;
        assert!((e - PI * 1e5).abs() < 1e-2 * PI * 1e5, "{e}");
    }
}

#[test]
#[allow(non_snake_case)]
fn emitter_of_1e_6_square_metres() {
    // A right triangle of 1e-6 m² and radiance 1e6 facing down at a probe 0.5 m below.
    let s = 2e-6f32.sqrt();
    let mut g = Gltf::new();
    let lamp = g.material([0.0; 3], [1.0; 3], Some(1e6), false);
    let tri = g.mesh(
        &[[0.0, 0.5, 0.0], [s, 0.5, 0.0], [0.0, 0.5, s]],
        None,
        Some(lamp),
        4,
    );
    g.instance(tri);
    let scene = load(&g);
    assert!(scene.positions.len() == 1, "the tiny triangle is kept");
    let area = 0.5 * s * s;
    let p = scene.to_local(DVec3::new(s as f64 / 3.0, 0.0, s as f64 / 3.0));
    let settings = RadianceSettings {
        samples: 1024,
        bounces: 0,
        seed: 3,
    };
    let sh = bake_at(&scene, &Sky::None, p, settings, false);
    // The projected DC term of a small source: L A / d² × Y0 (its solid angle times radiance).
    let want = 1e6 * area / 0.25 * 0.282_094_8;
    let got = sh.coeffs[0][0];
    assert!((got - want).abs() < 0.05 * want, "{got} vs {want}");
}

#[test]
fn probes_exactly_on_walls() {
    // Bounds [-1, 1] at 2 cells: centres at ±0.5, and a wall in the plane x = 0.5.
    let mut g = levels::furnace(Vec3::splat(1.0), 0.5, 1.0);
    let grey = g.material([0.5; 3], [0.0; 3], None, true);
    let wall = g.mesh(
        &[
            [0.5, -1.0, -1.0],
            [0.5, 1.0, -1.0],
            [0.5, -1.0, 1.0],
            [0.5, 1.0, 1.0],
        ],
        Some(&[0, 1, 2, 2, 1, 3]),
        Some(grey),
        4,
    );
    g.instance(wall);
    let scene = load(&g);
    let bvh = SceneBvh::build(&scene);
    let cs = ChainSettings {
        density: Density::Resolution(2),
        ..ChainSettings::default()
    };
    let set = lpnn_bake::chain::bake_candidates(
        &Tracer::new(&scene, &bvh, &Sky::None),
        &CpuBackend,
        &cs,
        &Progress::quiet(),
    )
    .unwrap();
    assert_eq!(set.classes.len(), 8);
    assert!(set.sh.iter().all(finite));
    assert!(
        set.features
            .iter()
            .flatten()
            .all(|f| f.iter().all(|x| x.is_finite()))
    );
}

fn layout_of(points: &[DVec3]) -> Layout {
    let t = Tetrahedralization::new(points, 1).unwrap();
    let sh: Vec<Sh9Rgb> = points
        .iter()
        .map(|p| {
            let mut s = Sh9Rgb::ZERO;
            s.coeffs[0] = [p.x as f32, p.y as f32, p.z as f32];
            s
        })
        .collect();
    let scores = vec![0.0; points.len()];
    let l = Layout::new(points, &sh, &scores, &t, Provenance::default());
    l.check_tetrahedra().expect("valid");
    // Interpolation inside and outside the hull is finite and within the values' range.
    let w = t.weights_batch(&[
        DVec3::splat(0.3),
        DVec3::splat(50.0),
        DVec3::new(-7.0, 2.0, 0.1),
    ]);
    for w in w {
        let v = w.interpolate(&sh);
        assert!(finite(&v));
        let s: f64 = w.weights.iter().sum();
        assert!(
            (s - 1.0).abs() < 1e-9 && w.weights.iter().all(|x| *x >= -1e-12),
            "{w:?}"
        );
    }
    l
}

#[test]
fn grids_with_duplicates() {
    let mut pts: Vec<DVec3> = (0..27)
        .map(|i| DVec3::new((i % 3) as f64, ((i / 3) % 3) as f64, (i / 9) as f64))
        .collect();
    pts.extend(pts.clone());
    pts.push(DVec3::splat(1.0));
    let t = Tetrahedralization::new(&pts, 1).unwrap();
    // Every query lands on original points with weights summing to 1.
    for w in t.weights_batch(&[
        DVec3::splat(0.5),
        DVec3::splat(1.0),
        DVec3::new(2.0, 0.0, 1.3),
    ]) {
        let s: f64 = w.weights.iter().sum();
        assert!((s - 1.0).abs() < 1e-9, "{w:?}");
    }
}

#[test]
fn coplanar_and_collinear_probes() {
    let plane: Vec<DVec3> = (0..25)
        .map(|i| DVec3::new((i % 5) as f64, 2.0, (i / 5) as f64))
        .collect();
    assert_eq!(layout_of(&plane).kind.to_string(), "plane");
    let line: Vec<DVec3> = (0..6)
        .map(|i| DVec3::new(i as f64, i as f64, 0.0))
        .collect();
    assert_eq!(layout_of(&line).kind.to_string(), "line");
}

#[test]
fn constant_and_non_finite_scores() {
    let positions: Vec<DVec3> = (0..64)
        .map(|i| DVec3::new((i % 4) as f64, ((i / 4) % 4) as f64, (i / 16) as f64))
        .collect();
    let constant = vec![0.5f32; 64];
    let mut broken = constant.clone();
    broken[3] = f32::NAN;
    broken[10] = f32::INFINITY;
    broken[11] = f32::NEG_INFINITY;
    for scores in [&constant, &broken] {
        for rule in [SelectRule::Top, SelectRule::Spread] {
            for keep in [1usize, 4, 32, 64] {
                let kept = select(rule, scores, &positions, keep);
                assert_eq!(kept.len(), keep, "{rule:?} keep {keep}");
                let mut k = kept.clone();
                k.sort_unstable();
                k.dedup();
                assert_eq!(k.len(), keep, "distinct");
            }
        }
    }
}

#[test]
fn zero_to_four_probes() {
    assert!(
        Tetrahedralization::new(&[], 1).is_err(),
        "no probes: an error, not a panic"
    );
    let all = [
        DVec3::ZERO,
        DVec3::new(1.0, 0.0, 0.0),
        DVec3::new(0.0, 1.0, 0.0),
        DVec3::new(0.0, 0.0, 1.0),
    ];
    let kinds = ["point", "line", "plane", "volume"];
    for n in 1..=4 {
        assert_eq!(
            layout_of(&all[..n]).kind.to_string(),
            kinds[n - 1],
            "{n} probes"
        );
    }
}

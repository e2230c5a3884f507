//! The error metric on a scene with a sharp shadow.

mod common;

use common::write;
use glam::{DVec3, UVec3, Vec3};
use lpnn_bake::backend::CpuBackend;
use lpnn_bake::bvh::SceneBvh;
use lpnn_bake::chain::{ChainSettings, bake_candidates};
use lpnn_bake::job::eval_points::{EvalSettings, bake_eval_points, evaluate};
use lpnn_bake::scene::import;
use lpnn_bake::trace::radiance::Tracer;
use lpnn_bake::trace::sky::Sky;
use lpnn_core::candidates::{CandidateClass, Density};
use lpnn_core::progress::Progress;
use lpnn_tests::{Gltf, levels::MeshData};
use serde_json::json;

/// An 8 x 4 x 8 m room split by a 3 m high wall at x = 0.5, lit by one point light on the -x side.
fn shadow_room() -> Gltf {
    let mut g = Gltf::new();
    let white = g.material([0.6; 3], [0.0; 3], None, false);
    let mut room = MeshData::default();
    room.cuboid(
        Vec3::new(-4.0, 0.0, -4.0),
        Vec3::new(4.0, 4.0, 4.0),
        true,
        4,
    );
    room.add_to(&mut g, white);
    let mut wall = MeshData::default();
    wall.cuboid(
        Vec3::new(0.4, 0.0, -4.0),
        Vec3::new(0.6, 3.0, 4.0),
        false,
        4,
    );
    wall.add_to(&mut g, white);
    g.light(
        json!({"type": "point", "intensity": 200.0, "color": [1.0, 0.9, 0.7]}),
        json!({"translation": [-2.0, 1.5, 0.0]}),
    );
    g
}

#[test]
fn error_is_zero_for_the_reference_and_grows_as_probes_go() {
    let dir = tempfile::tempdir().unwrap();
    let scene = import::load(&write(dir.path(), "shadow.glb", &shadow_room())).unwrap();
    let bvh = SceneBvh::build(&scene);
    let sky = Sky::None;
    let mut settings = ChainSettings {
        density: Density::Spacing(0.5),
        ..Default::default()
    };
    settings.radiance.samples = 128;
    let tracer = Tracer::new(&scene, &bvh, &sky);
    let set = bake_candidates(&tracer, &CpuBackend, &settings, &Progress::quiet()).unwrap();
    let eval = EvalSettings {
        eps: 96,
        ref_samples: 512,
        seed: 4,
        ..Default::default()
    };
    let lo = scene.to_world(scene.bounds_min);
    let hi = scene.to_world(scene.bounds_max);
    let eps = bake_eval_points(&tracer, &CpuBackend, lo, hi, &eval, &Progress::quiet()).unwrap();
    assert_eq!(eps.positions.len(), 96);

    // The reference itself as a layout: interpolation at the EPs returns it exactly.
    let r = evaluate(&tracer, &eps.positions, &eps.reference, &eps, 0).unwrap();
    assert_eq!(r.layout.vvp21_percent, 0.0);
    assert_eq!(r.layout.relative_rmse, 0.0);
    assert!(
        r.noise_floor.vvp21_percent > 0.0,
        "an independent bake differs by its noise"
    );

    // Sub-lattices of the free candidates: every one, every 2nd, every 4th, every 8th along each axis.
    let mut errors = Vec::new();
    for stride in [1u32, 2, 4, 8] {
        let keep: Vec<usize> = (0..set.classes.len())
            .filter(|i| {
                let c: UVec3 = set.lattice.coords(*i);
                set.classes[*i] == CandidateClass::Free
                    && c.x.is_multiple_of(stride)
                    && c.y.is_multiple_of(stride)
                    && c.z.is_multiple_of(stride)
            })
            .collect();
        let pos: Vec<DVec3> = keep.iter().map(|i| set.world_position(*i)).collect();
        let sh: Vec<_> = keep.iter().map(|i| set.sh[*i]).collect();
        let r = evaluate(&tracer, &pos, &sh, &eps, 0).unwrap();
        errors.push((
            stride,
            keep.len(),
            r.layout.relative_rmse,
            r.layout.vvp21_luminance_percent,
        ));
    }
    for w in errors.windows(2) {
        assert!(
            w[1].2 > w[0].2,
            "relative RMSE must grow as probes go: {errors:?}"
        );
    }
    assert!(errors[3].3 > errors[0].3, "{errors:?}");
}

/// Leaks: EPs beside a thin wall read probes on its other side, and say so; EPs whose
/// tetrahedra stay on their own side, or a room without the wall, hide nothing.
#[test]
fn hidden_weight_is_measured_where_interpolation_crosses_a_wall() {
    use lpnn_bake::job::eval_points::hidden_shares;
    use lpnn_core::eval::Leaks;
    use lpnn_core::tetra::Tetrahedralization;
    let room = |wall: bool| {
        let mut g = Gltf::new();
        let white = g.material([0.6; 3], [0.0; 3], None, false);
        let mut m = MeshData::default();
        m.cuboid(
            Vec3::new(-4.0, 0.0, -2.0),
            Vec3::new(4.0, 3.0, 2.0),
            true,
            2,
        );
        if wall {
            // 0.1 m thick, floor to ceiling, wall to wall.
            m.cuboid(
                Vec3::new(-0.05, 0.0, -2.0),
                Vec3::new(0.05, 3.0, 2.0),
                false,
                2,
            );
        }
        m.add_to(&mut g, white);
        g
    };
    // Probes on a 4 x 2 x 2 lattice, x in {-3, -1, 1, 3}: the middle cells straddle the wall.
    let probes: Vec<DVec3> = [-3.0, -1.0, 1.0, 3.0]
        .iter()
        .flat_map(|&x| {
            [0.5, 2.5]
                .iter()
                .flat_map(move |&y| [-1.5, 1.5].map(|z| DVec3::new(x, y, z)))
        })
        .collect();
    let tetra = Tetrahedralization::new(&probes, 0).unwrap();
    // Beside the wall (between x = -1 and 1), and far from it (between -3 and -1).
    let near: Vec<DVec3> = (0..16)
        .map(|i| DVec3::new(-0.5, 0.7 + 0.1 * i as f64, -1.0 + 0.1 * i as f64))
        .collect();
    let far: Vec<DVec3> = near.iter().map(|p| DVec3::new(-2.0, p.y, p.z)).collect();
    let dir = tempfile::tempdir().unwrap();
    for wall in [true, false] {
        let scene = import::load(&write(dir.path(), "room.glb", &room(wall))).unwrap();
        let bvh = SceneBvh::build(&scene);
        let tracer = Tracer::new(&scene, &bvh, &Sky::None);
        let at_wall = Leaks::of(&hidden_shares(&tracer, &tetra, &probes, &near));
        let away = Leaks::of(&hidden_shares(&tracer, &tetra, &probes, &far));
        assert_eq!(away.mean_share, 0.0, "wall {wall}: {away:?}");
        if wall {
            // At x = -0.5 the corners at x = 1 carry a quarter of the weight, all hidden.
            assert!((0.15..0.35).contains(&at_wall.mean_share), "{at_wall:?}");
            assert!(at_wall.p95_share > 0.0 && at_wall.above_half == 0.0);
        } else {
            assert_eq!(at_wall.mean_share, 0.0, "{at_wall:?}");
        }
    }
}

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
    let r = evaluate(&eps.positions, &eps.reference, &eps, 0).unwrap();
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
        let r = evaluate(&pos, &sh, &eps, 0).unwrap();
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

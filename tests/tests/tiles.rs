//! A tile's bake is the single bake's where it matters (#23): the candidates of a window of
//! the lattice classify and bake to the same SH, bit for bit, and those of a tile's core (the
//! features' reach from the window's border) get the same features.

mod common;

use common::shared_scene;
use glam::UVec3;
use lpnn_bake::backend::CpuBackend;
use lpnn_bake::bvh::SceneBvh;
use lpnn_bake::chain::{ChainSettings, bake_candidates};
use lpnn_bake::scene::import;
use lpnn_bake::tiles::plan::{feature_halo, split};
use lpnn_bake::trace::radiance::Tracer;
use lpnn_bake::trace::sky::Sky;
use lpnn_core::candidates::Density;
use lpnn_core::progress::Progress;

#[test]
fn a_window_bakes_as_the_whole_lattice_does() {
    let scene = import::load(&shared_scene("cornell_box.glb")).unwrap();
    let bvh = SceneBvh::build(&scene);
    let tracer = Tracer::new(&scene, &bvh, &Sky::None);
    let mut chain = ChainSettings {
        density: Density::Resolution(14),
        ..ChainSettings::default()
    }
    .with_seed(3);
    chain.radiance.samples = 16;
    let q = Progress::quiet();
    let whole = bake_candidates(&tracer, &CpuBackend, &chain, &q).unwrap();
    let f = &chain.features;
    // The features' part of the halo only: the windows stay smaller than the lattice.
    let halo = feature_halo(
        whole.lattice.spacing,
        f.variance_radius.max(f.normal_radius),
    );
    let tiles = split(whole.lattice.dims, [2, 2, 1], halo);
    let (mut same_features, mut deep) = (0, 0);
    for t in &tiles {
        chain.window = Some(t.halo);
        let part = bake_candidates(&tracer, &CpuBackend, &chain, &q).unwrap();
        assert_eq!(part.whole, whole.lattice);
        assert_eq!(part.lattice.len(), t.halo.len());
        for i in 0..part.lattice.len() {
            let g = part.whole_index(i);
            let c = whole.lattice.coords(g);
            assert!(t.halo.contains(c));
            assert_eq!(part.world_position(i), whole.world_position(g));
            assert_eq!(part.classes[i], whole.classes[g], "candidate {g}");
            assert_eq!(part.sh[i], whole.sh[g], "candidate {g}: SH");
            // Reads of the SH field stay inside the window deeper than the features' reach.
            if t.core.contains(c) && t.halo.depth(c, whole.lattice.dims) >= halo - 1 {
                deep += 1;
                same_features += (part.features[i] == whole.features[g]) as usize;
            }
        }
    }
    assert!(deep > 100, "{deep} candidates deep inside the halos");
    assert_eq!(same_features, deep, "features deep inside the halo");
    // A window past the lattice is refused.
    chain.window = Some(lpnn_core::candidates::CellBox {
        lo: [0; 3],
        hi: (whole.lattice.dims + UVec3::X).to_array(),
    });
    let e = bake_candidates(&tracer, &CpuBackend, &chain, &q).unwrap_err();
    assert!(e.to_string().contains("reaches past"), "{e}");
}

#[test]
fn the_town_has_streets_rooms_windows_a_sun_and_lamps() {
    use lpnn_bake::chain::classify::{ClassifySettings, classify_point};
    use lpnn_core::candidates::CandidateClass;
    let dir = tempfile::tempdir().unwrap();
    let path = common::write(
        dir.path(),
        "town.glb",
        &lpnn_tests::levels::town(2, 40.0, 10.0),
    );
    let scene = import::load(&path).unwrap();
    // A sun and a lamp at each of the 3 x 3 crossings.
    assert_eq!(scene.lights.len(), 10);
    let size = scene.bounds_max - scene.bounds_min;
    assert!(
        (size.x - 110.0).abs() < 0.1 && (size.z - 110.0).abs() < 0.1,
        "{size}"
    );
    let bvh = SceneBvh::build(&scene);
    let class = |p: glam::Vec3| {
        let local = scene.to_local(p.as_dvec3());
        classify_point(&bvh, local, &ClassifySettings::default(), 0)
    };
    // The street, a room on the ground floor and one upstairs are open space; so is the air
    // just inside a window, seen from the street through it.
    for p in [
        glam::Vec3::new(5.0, 1.5, 30.0),
        glam::Vec3::new(20.0, 1.5, 30.0),
        glam::Vec3::new(40.0, 5.0, 20.0),
    ] {
        assert_eq!(class(p), CandidateClass::Free, "{p}");
    }
    // A window's middle is a hole: a ray from the street reaches the room; beside it, the
    // wall stops it.
    use lpnn_core::ray::RayQuery;
    let from = |x: f32| scene.to_local(glam::DVec3::new(x as f64, 1.65, 5.0));
    assert!(bvh.closest_hit(from(12.0), glam::Vec3::Z, 10.0).is_none());
    assert!(bvh.closest_hit(from(13.5), glam::Vec3::Z, 10.0).is_some());
}

#[test]
fn a_merged_layout_validates_against_the_schema() {
    use lpnn_bake::job::options::BakeOptions;
    use lpnn_bake::tiles::{self, PlanRequest, Split, TileBake};
    let schema: serde_json::Value =
        serde_json::from_str(include_str!("../../docs/layout.schema.json")).unwrap();
    let validator = jsonschema::validator_for(&schema).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let mut o = BakeOptions::default();
    o.scene.scene = shared_scene("cornell_box.glb");
    o.lattice.resolution = Some(8);
    o.lattice.samples = 16;
    o.eval.eps = 16;
    o.target.rt = Some(0.6);
    // With a final bake: each tile bakes the probes it offers again.
    o.final_samples = Some(32);
    let q = Progress::quiet();
    let request = PlanRequest {
        split: Split::Tiles([2, 1, 2]),
        halo: None,
        method: serde_json::json!({"method": "greedy"}),
        method_inputs: vec![],
    };
    let plan = tiles::plan(&o, &request, &q).unwrap();
    let greedy = lpnn_core::placement::greedy::Greedy;
    for t in &plan.tiles {
        let how = TileBake {
            dir: dir.path(),
            scene: None,
            force: false,
        };
        tiles::bake_tile(&plan, t.index.into(), &greedy, &how, &q).unwrap();
    }
    let options = tiles::MergeOptions {
        eval: true,
        scene: None,
    };
    let merged = tiles::merge(&plan, dir.path(), &options, &q).unwrap();
    assert!(merged.report.is_some());
    let v: serde_json::Value = serde_json::from_slice(&merged.layout.to_json()).unwrap();
    let errors: Vec<String> = validator
        .iter_errors(&v)
        .map(|e| format!("{} at {}", e, e.instance_path))
        .collect();
    assert!(errors.is_empty(), "{errors:?}");
    assert_eq!(v["provenance"]["method"], "greedy");
    assert_eq!(
        v["provenance"]["method_details"]["tiles"]["plan_hash"],
        plan.hash.as_str()
    );
    let mut bad = v.clone();
    bad["provenance"]["method_details"]["tiles"]["counts"] = serde_json::json!([2, 2]);
    assert!(!validator.is_valid(&bad), "the schema checks the tiles");
    // A probe both the tiles and a single bake keep has the same final SH, bit for bit.
    let p = &merged.layout.provenance;
    assert_eq!((p.samples, p.final_samples), (16, Some(32)));
    assert!(p.timings.final_bake_s > 0.0);
    let single = lpnn_bake::Bake::from_options(&o)
        .unwrap()
        .method(Box::new(greedy))
        .threads(2)
        .run()
        .unwrap();
    let at: std::collections::HashMap<[u64; 3], &Vec<f32>> = single
        .output
        .layout
        .probes
        .iter()
        .map(|q| (q.position.map(f64::to_bits), &q.sh))
        .collect();
    let shared: Vec<_> = merged
        .layout
        .probes
        .iter()
        .filter_map(|q| at.get(&q.position.map(f64::to_bits)).map(|sh| (&q.sh, *sh)))
        .collect();
    assert!(shared.len() > 10, "{} probes in both", shared.len());
    assert!(shared.iter().all(|(a, b)| a == b));
}

#![allow(dead_code)]
//! Helpers shared by the end-to-end tests.

use std::path::{Path, PathBuf};

/// `../shared/scenes/NAME`, relative to the workspace root.
pub fn shared_scene(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/scenes")
        .join(name)
}

/// Writes a generated scene into `dir` and returns its path.
pub fn write(dir: &Path, name: &str, g: &lpnn_tests::Gltf) -> PathBuf {
    let p = dir.join(name);
    g.write(&p).expect("write scene");
    p
}

/// Loads a generated scene (through a GLB file, as a user's would be).
pub fn load(g: &lpnn_tests::Gltf) -> lpnn_bake::scene::Scene {
    let dir = tempfile::tempdir().unwrap();
    lpnn_bake::scene::import::load(&write(dir.path(), "scene.glb", g)).unwrap()
}

/// Open space: one point light of `intensity` cd at (2, 0, 0) with colour (1, 0.5, 0.25), a black
/// speck of geometry far away and, with `occluder`, a black wall between the light and the
/// origin.
pub fn point_light_scene(intensity: f32, occluder: bool) -> lpnn_bake::scene::Scene {
    use serde_json::json;
    let mut g = lpnn_tests::Gltf::new();
    let black = g.material([0.0; 3], [0.0; 3], None, false);
    let far = g.mesh(
        &[
            [500.0, 500.0, 500.0],
            [500.1, 500.0, 500.0],
            [500.0, 500.1, 500.0],
        ],
        None,
        Some(black),
        4,
    );
    g.instance(far);
    if occluder {
        let wall = g.mesh(
            &[[1.0, -5.0, -5.0], [1.0, 5.0, -5.0], [1.0, 0.0, 5.0]],
            None,
            Some(black),
            4,
        );
        g.instance(wall);
    }
    g.light(
        json!({"type": "point", "intensity": intensity, "color": [1.0, 0.5, 0.25]}),
        json!({"translation": [2.0, 0.0, 0.0]}),
    );
    load(&g)
}

/// A generated level's scene and its sky (black for closed levels).
pub fn level_scene(
    level: &lpnn_tests::procedural::Level,
) -> (lpnn_bake::scene::Scene, lpnn_bake::trace::sky::Sky) {
    let sky = if level.sky == [0.0; 3] {
        lpnn_bake::trace::sky::Sky::None
    } else {
        lpnn_bake::trace::sky::Sky::Constant(glam::Vec3::from_array(level.sky))
    };
    (load(&level.gltf), sky)
}

/// A day/night level (`lpnn_tests::scenarios::day_night`) written into `dir` and loaded with
/// its two scenarios and its sky, its BVH built for `backend`.
pub fn day_night_level(
    dn: &lpnn_tests::scenarios::DayNight,
    dir: &Path,
    backend: lpnn_bake::backend::open::Choice,
) -> lpnn_bake::job::level::Level {
    use lpnn_bake::job::level::{SceneSource, SkySource};
    let (scene, file) = dn.write(dir);
    SceneSource {
        sky: SkySource::Constant(dn.level.sky.map(f64::from)),
        scenarios: Some(file),
        ..SceneSource::new(&scene)
    }
    .load(backend, &lpnn_core::progress::Progress::quiet())
    .unwrap()
}

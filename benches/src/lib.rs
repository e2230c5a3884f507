//! Inputs shared by the benchmarks: scenes (shared and generated) and seeded ray sets.

use glam::Vec3;
use lpnn_bake::gltf_import;
use lpnn_bake::scene::Scene;
use lpnn_core::rng::stream;
use lpnn_core::sphere::random_unit_vector;
use rand::Rng;
use std::path::Path;

/// A scene of `../shared/scenes`.
pub fn shared_scene(name: &str) -> Scene {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/scenes")
        .join(name);
    gltf_import::load(&p).unwrap_or_else(|e| panic!("{e}"))
}

/// The generated atrium with at least `triangles` triangles, through a GLB file and the importer.
pub fn atrium(triangles: usize) -> Scene {
    let dir = tempfile::tempdir().expect("tempdir");
    let p = dir.path().join("atrium.glb");
    lpnn_tests::levels::atrium(triangles)
        .write(&p)
        .expect("write");
    gltf_import::load(&p).unwrap_or_else(|e| panic!("{e}"))
}

/// `n` incoherent rays: origins uniform in the scene's bounds, directions uniform on the sphere.
pub fn incoherent_rays(scene: &Scene, n: usize, seed: u64) -> Vec<(Vec3, Vec3)> {
    let mut rng = stream(seed, 99, 0);
    let (lo, hi) = (scene.bounds_min, scene.bounds_max);
    (0..n)
        .map(|_| {
            let t = Vec3::new(rng.random(), rng.random(), rng.random());
            (lo + (hi - lo) * t, random_unit_vector(&mut rng))
        })
        .collect()
}

/// [`incoherent_rays`] as closest-hit queries of unlimited length.
pub fn incoherent_queries(scene: &Scene, n: usize, seed: u64) -> Vec<lpnn_core::ray::Ray> {
    incoherent_rays(scene, n, seed)
        .into_iter()
        .map(|(origin, dir)| lpnn_core::ray::Ray {
            origin,
            dir,
            t_max: f32::INFINITY,
        })
        .collect()
}

//! Inputs shared by the benchmarks: scenes (shared and generated) and seeded ray sets; and
//! what the studies share: measuring EPs of their own.

use glam::{DVec3, UVec3, Vec3};
use lpnn_bake::scene::Scene;
use lpnn_bake::scene::import;
use lpnn_core::eval::{CostMode, EpCost};
use lpnn_core::features::FeatureVector;
use lpnn_core::placement::PlacementInput;
use lpnn_core::rng::stream;
use lpnn_core::sh::Sh9Rgb;
use lpnn_core::sphere::random_unit_vector;
use rand::Rng;
use std::path::Path;

/// A scene of `../shared/scenes`.
pub fn shared_scene(name: &str) -> Scene {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/scenes")
        .join(name);
    import::load(&p).unwrap_or_else(|e| panic!("{e}"))
}

/// The generated atrium with at least `triangles` triangles, through a GLB file and the importer.
pub fn atrium(triangles: usize) -> Scene {
    let dir = tempfile::tempdir().expect("tempdir");
    let p = dir.path().join("atrium.glb");
    lpnn_tests::levels::atrium(triangles)
        .write(&p)
        .expect("write");
    import::load(&p).unwrap_or_else(|e| panic!("{e}"))
}

/// The first procedural flat whose windows open to a daylit sky, written as `flat.glb` in
/// `dir`, as a scene source with its sky (the level of the placement-at-scale measurements).
pub fn daylit_flat(dir: &Path) -> lpnn_bake::job::level::SceneSource {
    let l = (0..)
        .map(lpnn_tests::procedural::level)
        .find(|l| l.kind == lpnn_tests::procedural::Kind::Flat && l.open && !l.night)
        .expect("a daylit flat");
    let path = dir.join("flat.glb");
    l.gltf.write(&path).expect("write");
    lpnn_bake::job::level::SceneSource {
        sky: lpnn_bake::job::level::SkySource::Constant(l.sky.map(f64::from)),
        ..lpnn_bake::job::level::SceneSource::new(&path)
    }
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

/// A synthetic candidate lattice for the scorer benches: the first `n` cells of a `dims`
/// lattice (x fastest) at `spacing` metres, cell (0, 0, 0) at the origin.
pub struct Lattice {
    pub dims: UVec3,
    pub spacing: f64,
    pub coords: Vec<UVec3>,
    pub positions: Vec<DVec3>,
}

impl Lattice {
    pub fn new(dims: UVec3, n: usize, spacing: f64) -> Lattice {
        let coords: Vec<UVec3> = (0..n as u32)
            .map(|i| UVec3::new(i % dims.x, (i / dims.x) % dims.y, i / dims.x / dims.y))
            .collect();
        let positions = coords.iter().map(|c| c.as_dvec3() * spacing).collect();
        Lattice {
            dims,
            spacing,
            coords,
            positions,
        }
    }

    /// A placement input over the lattice with these SH and features and no evaluation points
    /// (all that scoring reads).
    pub fn input<'a>(
        &'a self,
        sh: &'a [Sh9Rgb],
        features: &'a [FeatureVector],
    ) -> PlacementInput<'a> {
        PlacementInput {
            positions: &self.positions,
            sh,
            coords: &self.coords,
            dims: self.dims,
            spacing: self.spacing,
            origin: DVec3::ZERO,
            triangles: &[],
            features,
            eps: &[],
            reference: &[],
            cost: EpCost::new(CostMode::Display, &[]),
            seed: 0,
            progress: lpnn_core::progress::Progress::quiet(),
            leak: None,
            scenarios: &[],
            scenario_cost: lpnn_core::placement::ScenarioCost::Mean,
            scenario_weights: &[],
            ranked: 0,
            twins: &[],
        }
    }
}

/// A layout of `n` probes as a bake writes one, for the file-format benchmarks: a jittered
/// grid 1 m apart (seeded), SH and scores of every magnitude a bake gives, Delaunay tetrahedra.
pub fn synthetic_layout(n: usize, seed: u64) -> lpnn_core::layout::Layout {
    use rand::Rng;
    let side = (n as f64).cbrt().ceil() as usize;
    let mut r = lpnn_core::rng::stream(seed, 91, 0);
    let positions: Vec<glam::DVec3> = (0..n)
        .map(|i| {
            let cell = glam::DVec3::new(
                (i % side) as f64,
                ((i / side) % side) as f64,
                (i / (side * side)) as f64,
            );
            cell + glam::DVec3::new(r.random(), r.random(), r.random()) * 0.5
        })
        .collect();
    let sh: Vec<lpnn_core::sh::Sh9Rgb> = (0..n)
        .map(|_| {
            let f: [f32; 27] = std::array::from_fn(|_| r.random::<f32>() * 4.0 - 1.0);
            lpnn_core::sh::Sh9Rgb::from_flat(&f)
        })
        .collect();
    let scores: Vec<f32> = (0..n).map(|_| r.random()).collect();
    let t = lpnn_core::tetra::Tetrahedralization::new(&positions, seed).expect("distinct points");
    let provenance = lpnn_core::layout::Provenance {
        scene: "synthetic".into(),
        method: "uniform".into(),
        samples: 256,
        ..Default::default()
    };
    lpnn_core::layout::Layout::new(&positions, &sh, &scores, &t, provenance)
}

/// A study's measuring EPs: with `eps` or `ref_samples` given, `p`'s are replaced by EPs of that
/// count (default `job`'s) with references of that many directions (default `job`'s), baked
/// afresh under `tracers`' lightings with `job`'s seed; the EPs that drive the methods
/// (`p.train`) are kept. Without either, `p` is left as it is.
pub fn measure_at(
    p: &mut lpnn_bake::job::Prepared,
    tracers: &[&lpnn_bake::trace::Tracer],
    job: &lpnn_bake::job::BakeJob,
    eps: Option<usize>,
    ref_samples: Option<u32>,
    progress: &lpnn_core::progress::Progress,
) {
    if eps.is_none() && ref_samples.is_none() {
        return;
    }
    let settings = lpnn_bake::job::eval_points::EvalSettings {
        eps: eps.unwrap_or(job.eval.eps),
        ref_samples: ref_samples.unwrap_or(job.eval.ref_samples),
        ..job.eval
    };
    let measuring = lpnn_bake::job::lattice_eval_points(
        tracers,
        &lpnn_bake::backend::CpuBackend,
        &p.set,
        &p.chain,
        &settings,
        job.seed,
        progress,
    )
    .unwrap();
    p.eval = Some(measuring);
}

//! A tiled bake against the single bake of the same world (the baseline, same run): a
//! generated town of 5 x 5 blocks at 2 m spacing (118k candidates), the default method (lpnn
//! and its polish),
//! baked whole and as 2 x 2 tiles one after the other (`lpnn_bake::tiles::bake_tile`, each
//! importing the scene and building its BVH as a farm's task does). Target: the tiles' sum at
//! most 1.25x the single bake (the halo's overhead). Measured: 14.2 s against 12.7 s, 1.12x (the
//! default halo, 6 cells, around cores of 65 x 7 x 65); `scripts/town_tiles.sh` measures it on
//! the 1 km town through Slurm for docs/tiles.md: 1.09x.

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use lpnn_bake::job::options::BakeOptions;
use lpnn_bake::tiles::{self, PlanRequest, Split, TileBake};
use lpnn_core::progress::Progress;

fn tiled(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("town.glb");
    lpnn_tests::levels::town(5, 40.0, 10.0)
        .write(&scene)
        .unwrap();
    let mut o = BakeOptions::default();
    o.scene.scene = scene.clone();
    o.scene.sky = Some(vec![0.3, 0.4, 0.6]);
    o.lattice.spacing = Some(2.0);
    o.lattice.samples = 16;
    o.eval.eps = 64;
    o.target.rt = Some(0.8);
    o.no_eval = true;
    let q = Progress::quiet();
    let lpnn = || lpnn_score::Lpnn::builtin(Default::default(), rayon::current_num_threads());
    let method = lpnn().unwrap();
    let request = PlanRequest {
        split: Split::Tiles([2, 1, 2]),
        halo: None,
        method: serde_json::json!({"method": "lpnn"}),
        method_inputs: vec![],
    };
    let plan = tiles::plan(&o, &request, &q).unwrap();
    let mut g = c.benchmark_group("tiles");
    g.sample_size(10);
    // The model is loaded outside the timing, once per run, as the tiles' is.
    g.bench_function("single_bake", |b| {
        b.iter_batched(
            || {
                lpnn_bake::Bake::from_options(&o)
                    .unwrap()
                    .method(Box::new(lpnn().unwrap()))
            },
            |bake| bake.run().unwrap(),
            BatchSize::PerIteration,
        )
    });
    g.bench_function("four_tiles", |b| {
        b.iter(|| {
            for t in &plan.tiles {
                let how = TileBake {
                    dir: dir.path(),
                    scene: None,
                    force: true,
                };
                tiles::bake_tile(&plan, t.index.into(), &method, &how, &q).unwrap();
            }
        })
    });
}

criterion_group!(benches, tiled);
criterion_main!(benches);

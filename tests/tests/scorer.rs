//! The shipped model on generated levels it was not trained on: at equal budget it must beat
//! random placement on both the display error and the relative RMSE, and its polish
//! (`lpnn_core::placement::polish`) must lower its display error (fixed seeds; the dataset
//! seeds its levels from 1, these from 7001).

mod common;

use lpnn_bake::backend::CpuBackend;
use lpnn_bake::bvh::SceneBvh;
use lpnn_bake::chain::ChainSettings;
use lpnn_bake::job::eval_points::EvalSettings;
use lpnn_bake::job::{BakeJob, JobTarget, place, prepare};
use lpnn_bake::trace::radiance::Tracer;
use lpnn_core::candidates::Density;
use lpnn_core::eval::CostMode;
use lpnn_core::placement::{Needs, PlacementMethod, Random};
use lpnn_core::progress::Progress;
use lpnn_core::select::SelectRule;
use lpnn_score::Lpnn;

#[test]
fn the_shipped_model_beats_random_on_unseen_levels() {
    let lpnn = Lpnn::builtin(SelectRule::Spread, 2)
        .unwrap()
        .with_polish(false);
    let polished = Lpnn::builtin(SelectRule::Spread, 2)
        .unwrap()
        .with_polish(true);
    assert_eq!(polished.name(), "lpnn+polish");
    let (mut sum_lpnn, mut sum_random, mut sum_polished) = ([0.0f64; 2], [0.0f64; 2], 0.0);
    for seed in 7001u64..7009 {
        let level = lpnn_tests::procedural::level(seed);
        let (scene, sky) = common::level_scene(&level);
        let bvh = SceneBvh::build(&scene);
        // The dataset's lattice rule and sample count: the conditions the model card reports.
        let mut chain = ChainSettings::default().with_seed(seed);
        let ext = (scene.bounds_max - scene.bounds_min).as_dvec3();
        chain.density = Density::Spacing(lpnn_tests::procedural::lattice_spacing(ext, seed));
        chain.radiance.samples = 128;
        let job = BakeJob {
            chain,
            eval: EvalSettings {
                eps: 256,
                ref_samples: 512,
                ..Default::default()
            },
            seed,
            ..Default::default()
        };
        let needs = Needs {
            features: true,
            ..Default::default()
        };
        let tracer = Tracer::new(&scene, &bvh, &sky);
        let p = prepare(&tracer, &CpuBackend, &job, needs, &Progress::quiet()).unwrap();
        let budget = JobTarget::Rt(0.75);
        let err = |m: &dyn PlacementMethod| {
            let r = place(&tracer, &p, m, budget, CostMode::Display, seed)
                .unwrap()
                .report
                .unwrap();
            [r.layout.display_percent, r.layout.relative_rmse]
        };
        let (a, b, c) = (err(&lpnn), err(&Random), err(&polished));
        sum_polished += c[0];
        for k in 0..2 {
            sum_lpnn[k] += a[k];
            sum_random[k] += b[k];
        }
        eprintln!(
            "level {seed} ({}): lpnn {a:?}, random {b:?}, lpnn+polish {c:?}",
            level.kind.name()
        );
    }
    assert!(
        sum_lpnn[0] < sum_random[0] && sum_lpnn[1] < sum_random[1],
        "mean over 8 levels: lpnn {sum_lpnn:?}, random {sum_random:?}"
    );
    assert!(
        sum_polished < sum_lpnn[0],
        "display error over 8 levels: lpnn+polish {sum_polished}, lpnn {}",
        sum_lpnn[0]
    );
}

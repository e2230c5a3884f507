//! The LPNN method's placement time (inference through onnxruntime plus the selection) for
//! about 105, 832 and 100,000 candidates, against greedy on the same candidates in the same run
//! (105 and 832; greedy on 100k would take hours). Targets on 2 cores: 0.5 ms, 2.5 ms and 300 ms
//! (ten times the paper's 5.3 and 25.2 ms of inference alone on a laptop GPU), and 0.5 ms at
//! 832 and 100 ms at 100,000 for the narrow network.
//!
//! The polish (`lpnn bake --polish`) is measured beside them, at R_t 0.5 on the small sets and
//! at R_t 0.9 on the 100k one, against the spread selection alone at the same budget.
//!
//! The 105 and 832 sets are the shadow room's real candidates (features, SH, EPs baked); the
//! 100k set repeats the 832 features on a 47 x 47 x 46 lattice.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use lpnn_bake::backend::CpuBackend;
use lpnn_bake::bvh::SceneBvh;
use lpnn_bake::chain::ChainSettings;
use lpnn_bake::job::eval_points::EvalSettings;
use lpnn_bake::job::{BakeJob, Prepared, prepare};
use lpnn_bake::trace::radiance::Tracer;
use lpnn_bake::trace::sky::Sky;
use lpnn_core::candidates::Density;
use lpnn_core::eval::{CostMode, EpCost};
use lpnn_core::placement::{Needs, PlacementInput, PlacementMethod, Target, greedy::Greedy};
use lpnn_core::progress::Progress;
use lpnn_core::select::SelectRule;
use lpnn_score::Lpnn;

fn prepared(resolution: u32) -> Prepared<'static> {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("room.glb");
    lpnn_tests::levels::shadow_room().write(&p).unwrap();
    let scene = lpnn_bake::scene::import::load(&p).unwrap();
    let bvh = SceneBvh::build(&scene);
    let mut chain = ChainSettings {
        density: Density::Resolution(resolution),
        ..Default::default()
    };
    chain.radiance.samples = 64;
    let job = BakeJob {
        chain,
        eval: EvalSettings {
            eps: 128,
            ref_samples: 256,
            ..Default::default()
        },
        evaluate: false,
        ..Default::default()
    };
    let needs = Needs {
        eval_points: true,
        features: true,
        triangles: false,
    };
    prepare(
        &Tracer::new(&scene, &bvh, &Sky::None),
        &CpuBackend,
        &job,
        needs,
        &Progress::quiet(),
    )
    .unwrap()
}

fn input<'a>(p: &'a Prepared, cost: &'a EpCost) -> PlacementInput<'a> {
    let train = p.train.as_ref().unwrap();
    PlacementInput {
        positions: &p.positions,
        sh: &p.sh,
        coords: &p.coords,
        dims: p.set.lattice.dims,
        spacing: p.set.lattice.spacing as f64,
        origin: p.set.world_position(0),
        triangles: &[],
        features: &p.features,
        eps: &train.positions,
        reference: &train.reference,
        cost: *cost,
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

fn scorer(c: &mut Criterion) {
    let threads = rayon::current_num_threads();
    let spread = Lpnn::builtin(SelectRule::Spread, threads)
        .unwrap()
        .with_polish(false);
    let top = Lpnn::builtin(SelectRule::Top, threads)
        .unwrap()
        .with_polish(false);
    let polished = Lpnn::builtin(SelectRule::Spread, threads)
        .unwrap()
        .with_polish(true);
    let mut g = c.benchmark_group("lpnn");
    g.sample_size(20);
    let mut sets = Vec::new();
    for res in [6u32, 12] {
        sets.push(prepared(res));
    }
    for p in &sets {
        let cost = EpCost::new(CostMode::Display, &p.train.as_ref().unwrap().reference);
        let inp = input(p, &cost);
        let n = p.positions.len();
        let keep = Target::Count(n / 2);
        g.bench_function(BenchmarkId::new("spread", n), |b| {
            b.iter(|| spread.place(&inp, keep).unwrap())
        });
        g.bench_function(BenchmarkId::new("top", n), |b| {
            b.iter(|| top.place(&inp, keep).unwrap())
        });
        g.bench_function(BenchmarkId::new("polish", n), |b| {
            b.iter(|| polished.place(&inp, keep).unwrap())
        });
        g.bench_function(BenchmarkId::new("greedy_baseline", n), |b| {
            b.iter(|| Greedy.place(&inp, keep).unwrap())
        });
    }
    // 100k: the larger set's features on a bigger lattice.
    let base = &sets[1];
    let dims = glam::UVec3::new(47, 47, 46);
    let n = dims.element_product() as usize;
    let lattice = lpnn_benches::Lattice::new(dims, n, 0.5);
    let features: Vec<_> = (0..n)
        .map(|i| base.features[i % base.features.len()])
        .collect();
    let sh: Vec<_> = (0..n).map(|i| base.sh[i % base.sh.len()]).collect();
    let inp = lattice.input(&sh, &features);
    let at: Vec<[f32; 3]> = lattice
        .positions
        .iter()
        .map(|p| p.as_vec3().to_array())
        .collect();
    g.sample_size(10);
    g.bench_function(BenchmarkId::new("spread", n), |b| {
        b.iter(|| spread.place(&inp, Target::Count(n / 2)).unwrap())
    });
    g.bench_function(BenchmarkId::new("top", n), |b| {
        b.iter(|| top.place(&inp, Target::Count(n / 2)).unwrap())
    });
    g.bench_function(BenchmarkId::new("inference_only", n), |b| {
        b.iter(|| spread.model.score(&features, &at).unwrap())
    });
    // The polish where it is most useful, R_t 0.9 (a pool of twice the budget), against the
    // spread selection alone at the same budget.
    g.bench_function(BenchmarkId::new("spread_rt0.9", n), |b| {
        b.iter(|| spread.place(&inp, Target::Count(n / 10)).unwrap())
    });
    g.bench_function(BenchmarkId::new("polish_rt0.9", n), |b| {
        b.iter(|| polished.place(&inp, Target::Count(n / 10)).unwrap())
    });
    g.finish();
}

criterion_group!(benches, scorer);
criterion_main!(benches);

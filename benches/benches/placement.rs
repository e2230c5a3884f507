//! Selection, the greedy decimation and the default placement at scale. Targets: selection of 250 candidates in 0.05 ms and of
//! 100k in 10 ms; greedy from 264 to 53 probes with 128 EPs in 1 s (measured from the shadow
//! room's 9-cell lattice, a few more than 264), and from 2,000 candidates in a minute. Baseline
//! in the same run: random placement at the same budget (the cost of merely choosing).

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use glam::DVec3;
use lpnn_bake::backend::CpuBackend;
use lpnn_bake::bvh::SceneBvh;
use lpnn_bake::chain::{ChainSettings, bake_candidates};
use lpnn_bake::job::eval_points::{EvalSettings, bake_eval_points};
use lpnn_bake::trace::radiance::Tracer;
use lpnn_bake::trace::sky::Sky;
use lpnn_core::candidates::Density;
use lpnn_core::eval::{CostMode, EpCost};
use lpnn_core::placement::{PlacementInput, PlacementMethod, Random, Target, greedy::Greedy};
use lpnn_core::progress::Progress;
use lpnn_core::select::select_top;

fn selection(c: &mut Criterion) {
    let mut g = c.benchmark_group("select");
    for n in [250usize, 100_000] {
        let scores: Vec<f32> = (0..n)
            .map(|i| ((i * 7919) % 1000) as f32 / 1000.0)
            .collect();
        g.bench_function(BenchmarkId::new("top_half", n), |b| {
            b.iter(|| select_top(&scores, n / 2))
        });
    }
    g.finish();
}

struct Setup {
    positions: Vec<DVec3>,
    sh: Vec<lpnn_core::sh::Sh9Rgb>,
    coords: Vec<glam::UVec3>,
    dims: glam::UVec3,
    spacing: f64,
    origin: DVec3,
    eps: Vec<DVec3>,
    reference: Vec<lpnn_core::sh::Sh9Rgb>,
}

/// The shadow room baked at `resolution` cells along its longest side, with `eps` EPs.
fn setup(resolution: u32, eps: usize) -> Setup {
    let g = lpnn_tests::levels::shadow_room();
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("room.glb");
    g.write(&p).unwrap();
    let scene = lpnn_bake::scene::import::load(&p).unwrap();
    let bvh = SceneBvh::build(&scene);
    let mut chain = ChainSettings {
        density: Density::Resolution(resolution),
        ..Default::default()
    };
    chain.radiance.samples = 64;
    let tracer = Tracer::new(&scene, &bvh, &Sky::None);
    let set = bake_candidates(&tracer, &CpuBackend, &chain, &Progress::quiet()).unwrap();
    let es = EvalSettings {
        eps,
        ref_samples: 256,
        ..Default::default()
    };
    let e = bake_eval_points(
        &tracer,
        &CpuBackend,
        scene.to_world(scene.bounds_min),
        scene.to_world(scene.bounds_max),
        &es,
        &Progress::quiet(),
    )
    .unwrap();
    let free = set.free();
    Setup {
        positions: free.iter().map(|i| set.world_position(*i)).collect(),
        sh: free.iter().map(|i| set.sh[*i]).collect(),
        coords: free.iter().map(|i| set.lattice.coords(*i)).collect(),
        dims: set.lattice.dims,
        spacing: set.lattice.spacing as f64,
        origin: set.world_position(0),
        eps: e.positions,
        reference: e.reference,
    }
}

fn greedy(c: &mut Criterion) {
    let mut g = c.benchmark_group("greedy");
    g.sample_size(10);
    for (resolution, eps, keep) in [(9u32, 128usize, 53usize), (16, 256, 500)] {
        let s = setup(resolution, eps);
        let input = PlacementInput {
            positions: &s.positions,
            sh: &s.sh,
            coords: &s.coords,
            dims: s.dims,
            spacing: s.spacing,
            origin: s.origin,
            triangles: &[],
            features: &[],
            eps: &s.eps,
            reference: &s.reference,
            cost: EpCost::new(CostMode::Display, &s.reference),
            seed: 0,
            progress: lpnn_core::progress::Progress::quiet(),
            leak: None,
            scenarios: &[],
            scenario_cost: lpnn_core::placement::ScenarioCost::Mean,
            scenario_weights: &[],
            ranked: 0,
            twins: &[],
        };
        let label = format!("{}_to_{keep}", s.positions.len());
        g.bench_function(BenchmarkId::new("greedy", &label), |b| {
            b.iter(|| Greedy.place(&input, Target::Count(keep)).unwrap())
        });
        g.bench_function(BenchmarkId::new("random_baseline", &label), |b| {
            b.iter(|| Random.place(&input, Target::Count(keep)).unwrap())
        });
    }
    g.finish();
}

/// The default placement (scores, spread selection, polish) at 10k and 100k free candidates of
/// a generated flat under a daylit sky (16 directions a probe: the bake's noise does not change
/// the polish's work), at R_t 0.9. Baseline in the same run: the same scores and selection
/// without the polish; at 10k also the polish with eager updates, as it was before lazy ones
/// (at 100k that one takes minutes an iteration; `scripts/placement_scale.sh` measures it).
fn polish(c: &mut Criterion) {
    use lpnn_bake::job::{BakeJob, JobTarget};
    use lpnn_core::placement::greedy::Updates;
    let dir = tempfile::tempdir().unwrap();
    let source = lpnn_benches::daylit_flat(dir.path());
    let quiet = Progress::quiet();
    let level = source
        .load(lpnn_bake::backend::open::Choice::Cpu, &quiet)
        .unwrap();
    let tracer = level.tracer();
    let polished = lpnn_score::Lpnn::builtin(Default::default(), 2).unwrap();
    let unpolished = lpnn_score::Lpnn::builtin(Default::default(), 2)
        .unwrap()
        .with_polish(false);
    let mut eager = lpnn_score::Lpnn::builtin(Default::default(), 2).unwrap();
    eager.polish_updates = Some(Updates::Eager {
        rebuild_every: usize::MAX,
    });
    let mut g = c.benchmark_group("placement");
    g.sample_size(10);
    // Lattice resolutions that leave about 10k and 100k free candidates.
    for resolution in [45u32, 92] {
        let mut job = BakeJob::default().with_probe_samples(16);
        job.chain.density = Density::Resolution(resolution);
        job.target = JobTarget::Rt(0.9);
        let needs = lpnn_bake::job::needs_of(&[&polished], job.target);
        let p = lpnn_bake::job::prepare(&tracer, &CpuBackend, &job, needs, &quiet).unwrap();
        let label = format!("{}k", (p.positions.len() as f64 / 1000.0).round());
        let place = |m: &dyn PlacementMethod| {
            lpnn_bake::job::place(&tracer, &p, m, job.target, CostMode::Display, 0).unwrap()
        };
        g.bench_function(BenchmarkId::new("lpnn+polish", &label), |b| {
            b.iter(|| place(&polished))
        });
        g.bench_function(BenchmarkId::new("unpolished_baseline", &label), |b| {
            b.iter(|| place(&unpolished))
        });
        if p.positions.len() < 30_000 {
            g.bench_function(BenchmarkId::new("eager_polish", &label), |b| {
                b.iter(|| place(&eager))
            });
        }
    }
    g.finish();
}

criterion_group!(benches, selection, greedy, polish);
criterion_main!(benches);

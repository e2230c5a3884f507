//! The default placement at scale: bakes a generated level once at a lattice resolution and
//! places its free candidates with each method named, printing one tab-separated row per
//! method (candidates, kept, placement seconds, peak memory during the placement (with the
//! bake's data it starts from), display error, relative RMSE at
//! the bake's own evaluation points). `scripts/placement_scale.sh` runs it over the sizes of the
//! README's scaling table.
//!
//! `placement_scale LEVEL RESOLUTION SAMPLES (RT | max:PERCENT) METHOD...`, LEVEL one of `flat` (the first
//! procedural flat with windows to a daylit sky) or `corridors`; METHOD one of `lpnn+polish`, `lpnn`,
//! `lpnn+polish-eager` (the polish as it was before lazy updates), `greedy`, `uniform`.

use lpnn_bake::backend::CpuBackend;
use lpnn_bake::job::{BakeJob, JobTarget, level::SceneSource, place, prepare};
use lpnn_core::candidates::Density;
use lpnn_core::eval::CostMode;
use lpnn_core::placement::PlacementMethod;
use lpnn_core::progress::Progress;
use std::time::Instant;

/// Resets the peak resident memory to what is resident now (Linux: `clear_refs` 5), so that
/// the next reading is the peak of what runs in between, with the data it started from.
fn reset_peak() {
    let _ = std::fs::write("/proc/self/clear_refs", "5");
}

fn peak_rss_mb() -> f64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

fn main() {
    let a: Vec<String> = std::env::args().collect();
    if a.len() < 6 {
        eprintln!("usage: placement_scale LEVEL RESOLUTION SAMPLES RT METHOD...");
        std::process::exit(2);
    }
    let (level, res, samples) = (
        a[1].as_str(),
        a[2].parse::<u32>().unwrap(),
        a[3].parse::<u32>().unwrap(),
    );
    // `max:E`: the maximum display error E percent instead of R_t.
    let target = match a[4].strip_prefix("max:") {
        Some(e) => JobTarget::MaxError(e.parse().unwrap()),
        None => JobTarget::Rt(a[4].parse().unwrap()),
    };
    let dir = tempfile::tempdir().unwrap();
    let source = match level {
        "flat" => lpnn_benches::daylit_flat(dir.path()),
        "corridors" => {
            let path = dir.path().join("corridors.glb");
            lpnn_tests::levels::corridors(6, 4).write(&path).unwrap();
            SceneSource::new(&path)
        }
        other => panic!("unknown level {other}"),
    };
    let progress = Progress::quiet();
    let lvl = source
        .load(lpnn_bake::backend::open::Choice::Cpu, &progress)
        .unwrap();
    let tracer = lvl.tracer();
    let mut job = BakeJob::default().with_probe_samples(samples);
    job.chain.density = Density::Resolution(res);
    job.target = target;
    let methods: Vec<Box<dyn PlacementMethod>> = a[5..]
        .iter()
        .map(|m| -> Box<dyn PlacementMethod> {
            match m.as_str() {
                "lpnn+polish" => {
                    Box::new(lpnn_score::Lpnn::builtin(Default::default(), 2).unwrap())
                }
                "lpnn" => Box::new(
                    lpnn_score::Lpnn::builtin(Default::default(), 2)
                        .unwrap()
                        .with_polish(false),
                ),
                "lpnn+polish-eager" => {
                    let mut m = lpnn_score::Lpnn::builtin(Default::default(), 2).unwrap();
                    m.polish_updates = Some(lpnn_core::placement::greedy::Updates::Eager {
                        rebuild_every: usize::MAX,
                    });
                    Box::new(m)
                }
                "greedy" => Box::new(lpnn_core::placement::greedy::Greedy),
                "uniform" => Box::new(lpnn_core::placement::Uniform),
                other => panic!("unknown method {other}"),
            }
        })
        .collect();
    let refs: Vec<&dyn PlacementMethod> = methods.iter().map(|m| m.as_ref()).collect();
    let needs = lpnn_bake::job::needs_of(&refs, job.target);
    let t0 = Instant::now();
    let p = prepare(&tracer, &CpuBackend, &job, needs, &progress).unwrap();
    eprintln!(
        "{level} resolution {res}: {} free candidates, prepared in {:.1} s (radiance {:.1} s)",
        p.positions.len(),
        t0.elapsed().as_secs_f64(),
        p.set.timings.radiance_s
    );
    println!("level\tmethod\tfree\tkept\tplacement_s\tpeak_mb\tdisplay_percent\trelative_rmse");
    for (i, m) in refs.iter().enumerate() {
        reset_peak();
        let out = place(&tracer, &p, *m, job.target, CostMode::Display, job.seed).unwrap();
        let prov = &out.layout.provenance;
        let r = prov.metrics.expect("evaluated").layout;
        println!(
            "{level}\t{}\t{}\t{}\t{:.3}\t{:.0}\t{:.4}\t{:.5}",
            a[5 + i],
            p.positions.len(),
            out.layout.probes.len(),
            prov.timings.placement_s,
            peak_rss_mb(),
            r.display_percent,
            r.relative_rmse
        );
    }
}

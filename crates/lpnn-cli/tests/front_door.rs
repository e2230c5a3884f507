//! The library's front door, `lpnn_bake::Bake`: the same layout as `lpnn bake` with the same
//! settings, whatever the thread count; progress reported stage by stage; cancellation.

mod common;

use common::{lpnn, scene};
use lpnn_bake::Bake;
use lpnn_core::progress::{Cancel, Observer};
use std::sync::Mutex;

/// The layout's JSON without its timings (the only part that differs between runs).
fn without_timings(json: &[u8]) -> serde_json::Value {
    let mut v: serde_json::Value = serde_json::from_slice(json).unwrap();
    let p = v["provenance"].as_object_mut().unwrap();
    p.remove("timings");
    p.remove("scene");
    if let Some(d) = p.get_mut("method_details").and_then(|d| d.as_object_mut()) {
        d.retain(|k, _| !k.ends_with("_s"));
    }
    v
}

#[test]
fn the_builder_gives_the_layout_of_lpnn_bake_on_any_thread_count() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("layout.json");
    let r = lpnn()
        .args([
            "-q",
            "bake",
            "--resolution",
            "5",
            "--samples",
            "32",
            "--eps",
            "32",
        ])
        .args(["--rt", "0.75", "--scene"])
        .arg(scene("PCCMExample.glb"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let cli = without_timings(&std::fs::read(&out).unwrap());
    for threads in [1, 2, 3] {
        let run = Bake::new(scene("PCCMExample.glb"))
            .resolution(5)
            .samples(32)
            .eval_points(32)
            .rt(0.75)
            .threads(threads)
            .run()
            .unwrap();
        let lib = without_timings(&run.output.layout.to_json());
        assert_eq!(lib, cli, "{threads} threads");
        assert_eq!(run.output.layout.probes.len(), 31);
        let summary = run.to_string();
        assert!(summary.contains("kept 31 probes"), "{summary}");
        assert!(summary.contains("error at 32 EPs"), "{summary}");
    }
}

/// Records every call, and cancels the run at the first tick of `cancel_at`.
struct Recorder {
    log: Mutex<Vec<(String, Option<u64>, u64)>>,
    cancel_at: Option<&'static str>,
    cancel: Cancel,
}

impl Recorder {
    fn new(cancel_at: Option<&'static str>) -> Recorder {
        Recorder {
            log: Mutex::new(Vec::new()),
            cancel_at,
            cancel: Cancel::new(),
        }
    }
}

impl Observer for Recorder {
    fn start(&self, stage: &str, total: Option<u64>) {
        self.log.lock().unwrap().push((stage.to_string(), total, 0));
    }
    fn advance(&self, stage: &str, n: u64) {
        let mut log = self.log.lock().unwrap();
        let e = log.iter_mut().rev().find(|e| e.0 == stage).unwrap();
        e.2 += n;
        if self.cancel_at == Some(stage) {
            self.cancel.cancel();
        }
    }
}

#[test]
fn every_stage_is_reported_with_its_length() {
    let rec = Recorder::new(None);
    Bake::new(scene("PCCMExample.glb"))
        .resolution(5)
        .samples(16)
        .eval_points(32)
        .observer(&rec)
        .run()
        .unwrap();
    let log = rec.log.lock().unwrap();
    let names: Vec<&str> = log.iter().map(|e| e.0.as_str()).collect();
    for stage in [
        "import",
        "bvh",
        "classify",
        "radiance",
        "features",
        "reference",
        "noise",
    ] {
        assert!(names.contains(&stage), "{stage} missing from {names:?}");
    }
    assert!(
        names.iter().position(|n| *n == "import") < names.iter().position(|n| *n == "radiance")
    );
    // A stage of known length ticks exactly that far; 125 candidates, all free.
    for (name, total, done) in log.iter() {
        if let Some(t) = total {
            assert_eq!(done, t, "{name}");
        }
    }
    let radiance = log.iter().find(|e| e.0 == "radiance").unwrap();
    assert_eq!(radiance.1, Some(125));
    // The polish decimates with a stage of its own.
    assert!(names.contains(&"decimation"), "{names:?}");
}

#[test]
fn a_cancelled_bake_stops_with_cancelled() {
    for at in ["radiance", "reference", "decimation"] {
        let rec = Recorder::new(Some(at));
        let err = Bake::new(scene("PCCMExample.glb"))
            .resolution(5)
            .samples(16)
            .eval_points(32)
            .observer(&rec)
            .cancel(&rec.cancel)
            .run()
            .err()
            .unwrap_or_else(|| panic!("cancelled at {at}, the run finished"));
        let mut chain = Vec::new();
        let mut e: Option<&dyn std::error::Error> = Some(&err);
        while let Some(x) = e {
            chain.push(x.to_string());
            e = x.source();
        }
        assert!(chain.iter().any(|c| c == "cancelled"), "{at}: {chain:?}");
        // No stage after the one that cancelled did any work.
        let log = rec.log.lock().unwrap();
        let i = log.iter().position(|e| e.0 == at).unwrap();
        assert!(log[i + 1..].iter().all(|e| e.2 == 0), "{log:?}");
    }
    // A token set before the run stops it after the import.
    let cancel = Cancel::new();
    cancel.cancel();
    assert!(
        Bake::new(scene("PCCMExample.glb"))
            .resolution(5)
            .cancel(&cancel)
            .run()
            .is_err()
    );
}

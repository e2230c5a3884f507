//! `--reach` through the binary: the region recorded in the layout, bad values refused before
//! any work with the file and the part named, and an old output kept.

mod common;

use common::{assert_ok, lpnn, read_json};
use lpnn_tests::levels;

fn bake(scene: &std::path::Path, out: &std::path::Path, reach: &str) -> std::process::Output {
    bake_with(scene, out, "uniform", &["--reach", reach])
}

/// A quick bake of `scene` into `out` by `method` with `extra` options.
fn bake_with(
    scene: &std::path::Path,
    out: &std::path::Path,
    method: &str,
    extra: &[&str],
) -> std::process::Output {
    lpnn()
        .args([
            "-q",
            "bake",
            "--method",
            method,
            "--samples",
            "16",
            "--eps=16",
        ])
        .args(["--spacing", "1.0"])
        .args(extra)
        .arg("--scene")
        .arg(scene)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

#[test]
fn reach_is_recorded_and_bad_regions_are_refused_keeping_the_old_output() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("storeys.glb");
    levels::storeys(2, 3.0, 2, true).write(&scene).unwrap();
    let out = dir.path().join("layout.json");

    // `eval` measures a layout where it was placed unless told otherwise.
    let eval = |extra: &[&str]| {
        let r = lpnn()
            .args(["eval", "--eps", "16", "--ref-samples", "16", "--scene"])
            .arg(&scene)
            .arg("--layout")
            .arg(&out)
            .args(extra)
            .output()
            .unwrap();
        assert_ok(&r);
        String::from_utf8_lossy(&r.stderr).into_owned()
    };
    let r = bake(&scene, &out, "mesh=NavMesh");
    assert_ok(&r);
    let err = eval(&[]);
    assert!(err.contains("(mesh=NavMesh)"), "{err}");
    let reach = read_json(&out)["provenance"]["reach"].clone();
    assert_eq!(reach["mode"], "mesh");
    assert_eq!(reach["node"], "NavMesh");
    assert!(reach["unreachable_candidates"].as_u64().unwrap() > 0);
    let kept = std::fs::read(&out).unwrap();

    for (value, want) in [
        ("walkable=2,1", "height band 2..1 m"),
        ("walkable=1", "expected `volume`, `walkable`"),
        ("mesh=Nav", "no node is named \"Nav\""),
        ("mesh=Nav", "\"NavMesh\""),
        ("mesh=Nav", "storeys.glb"),
    ] {
        let r = bake(&scene, &out, value);
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(!r.status.success() && err.contains(want), "{value}: {err}");
        assert!(!err.contains("panicked"), "{err}");
        assert_eq!(
            std::fs::read(&out).unwrap(),
            kept,
            "{value} kept the old file"
        );
    }

    for weight in ["-1", "NaN", "inf"] {
        let r = bake_with(&scene, &out, "greedy", &["--leak-weight", weight]);
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(
            !r.status.success() && err.contains("leak weight"),
            "{weight}: {err}"
        );
        assert_eq!(std::fs::read(&out).unwrap(), kept);
    }

    let r = bake_with(&scene, &out, "greedy", &["--leak-weight", "0.5"]);
    assert_ok(&r);
    assert_eq!(read_json(&out)["provenance"]["leak_weight"], 0.5);

    let r = bake(&scene, &out, "walkable");
    assert_ok(&r);
    let reach = read_json(&out)["provenance"]["reach"].clone();
    assert_eq!(reach["mode"], "walkable");
    assert_eq!(reach["low"], 0.1);
    assert!(reach.get("node").is_none());
    let err = eval(&[]);
    assert!(
        err.contains("measured in the reach it was baked for (walkable=0.1,2.5)"),
        "{err}"
    );
    let err = eval(&["--reach", "volume"]);
    assert!(!err.contains("measured in the reach"), "{err}");
    // The whole volume writes no reach at all (files as before).
    let r = bake(&scene, &out, "volume");
    assert_ok(&r);
    assert!(read_json(&out)["provenance"].get("reach").is_none());
}

/// `--surface-candidates` through the binary: the layout counts them, some of its probes
/// stand off the lattice, a bake under scenarios places them, and `tiles plan` and
/// `features` refuse them before any work.
#[test]
fn surface_candidates_are_counted_and_refused_by_tiles() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("thin.glb");
    levels::thin_walls(2, 0.1, 3.0, 2).write(&scene).unwrap();
    let out = dir.path().join("layout.json");
    let r = bake_with(
        &scene,
        &out,
        "random",
        &["--surface-candidates", "--rt", "0.2"],
    );
    assert_ok(&r);
    let v = read_json(&out);
    assert_eq!(v["provenance"]["surface"]["faces"], "floors", "the default");
    let extra = v["provenance"]["surface"]["candidates"].as_u64().unwrap();
    assert!(extra > 0, "{v}");
    let probes = v["probes"].as_array().unwrap();
    let free = v["provenance"]["free_candidates"].as_u64().unwrap();
    // 80% of lattice and surface candidates: more than the lattice alone holds.
    assert!(
        probes.len() as u64 > free,
        "{} probes of {free} + {extra}",
        probes.len()
    );
    // Each refusal names the option and writes nothing.
    let refused = |r: std::process::Output| {
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(
            !r.status.success() && err.contains("--surface-candidates"),
            "{err}"
        );
    };
    let run = |command: &[&str], out: &std::path::Path| {
        lpnn()
            .arg("-q")
            .args(command)
            .args(["--spacing", "1.0", "--surface-candidates", "--scene"])
            .arg(&scene)
            .arg("--out")
            .arg(out)
            .output()
            .unwrap()
    };
    let plan = dir.path().join("plan.json");
    refused(run(
        &["tiles", "plan", "--tiles", "2,1,1", "--method", "random"],
        &plan,
    ));
    assert!(!plan.exists());
    let scenarios = dir.path().join("scenarios.json");
    std::fs::write(
        &scenarios,
        r#"{"scenarios": [{"name": "a"}, {"name": "b"}]}"#,
    )
    .unwrap();
    // Under scenarios they are placed, and each scenario has SH for every probe.
    let both = dir.path().join("both.json");
    assert_ok(&bake_with(
        &scene,
        &both,
        "greedy",
        &[
            "--surface-candidates",
            "--rt",
            "0.5",
            "--scenarios",
            scenarios.to_str().unwrap(),
        ],
    ));
    let v = read_json(&both);
    assert!(v["provenance"]["surface"]["candidates"].as_u64().unwrap() > 0);
    assert_eq!(v["scenarios"].as_array().unwrap().len(), 2, "{v}");
    let features = dir.path().join("features.json");
    refused(run(&["features"], &features));
    assert!(!features.exists());
}

/// `--lattice-twins`: the layout counts the pairs it kept together, a bake without the flag
/// records none, and `tiles plan` refuses it, naming it, writing nothing.
#[test]
fn lattice_twins_are_recorded_and_refused_by_tiles() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("thin.glb");
    levels::thin_walls(2, 0.1, 3.0, 2).write(&scene).unwrap();
    let (with, without) = (
        dir.path().join("with.json"),
        dir.path().join("without.json"),
    );
    assert_ok(&bake_with(
        &scene,
        &with,
        "greedy",
        &["--lattice-twins", "--rt", "0.8"],
    ));
    assert_ok(&bake_with(&scene, &without, "greedy", &["--rt", "0.8"]));
    let pairs = read_json(&with)["provenance"]["lattice_twins"]
        .as_u64()
        .unwrap();
    assert!(pairs > 0);
    assert!(
        read_json(&without)["provenance"]
            .get("lattice_twins")
            .is_none()
    );
    let plan = dir.path().join("plan.json");
    let r = lpnn()
        .args([
            "-q", "tiles", "plan", "--tiles", "2,1,1", "--method", "random",
        ])
        .args(["--spacing", "1.0", "--lattice-twins", "--scene"])
        .arg(&scene)
        .arg("--out")
        .arg(&plan)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        !r.status.success() && err.contains("--lattice-twins"),
        "{err}"
    );
    assert!(!plan.exists());
}

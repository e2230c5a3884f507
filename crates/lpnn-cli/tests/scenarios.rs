//! `--scenarios` through the binary: a layout with each scenario's SH (JSON, `.glb` and
//! `--gltf-out`, the glTF ones validated), `eval` measuring every scenario from what the layout
//! recorded, `compare` adding the layouts placed for one scenario alone, and bad files refused
//! before any work with the old output kept.

mod common;

use common::{assert_ok, lpnn, read_json, validate_gltf};
use std::path::Path;

fn bake(scene: &Path, scenarios: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    lpnn()
        .args([
            "-q",
            "bake",
            "--method",
            "greedy",
            "--samples",
            "16",
            "--eps=32",
        ])
        .args(["--resolution", "8", "--rt", "0.75"])
        .arg("--scene")
        .arg(scene)
        .arg("--scenarios")
        .arg(scenarios)
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .unwrap()
}

/// `lpnn eval --json` of `layout` in `scene` with `extra` options, run in folder `cwd`.
fn eval_json(scene: &Path, layout: &Path, extra: &[&str], cwd: &Path) -> serde_json::Value {
    let r = lpnn()
        .current_dir(cwd)
        .args([
            "eval",
            "--json",
            "--eps",
            "32",
            "--ref-samples",
            "32",
            "--scene",
        ])
        .arg(scene)
        .arg("--layout")
        .arg(layout)
        .args(extra)
        .output()
        .unwrap();
    assert_ok(&r);
    serde_json::from_slice(&r.stdout).unwrap()
}

#[test]
fn scenarios_are_baked_stored_measured_and_bad_files_refused_keeping_the_old_output() {
    let dir = tempfile::tempdir().unwrap();
    let dn = lpnn_tests::scenarios::day_night(3);
    let (scene, file) = dn.write(dir.path());
    let (json, glb, gltf) = (
        dir.path().join("layout.json"),
        dir.path().join("layout.glb"),
        dir.path().join("level_probes.glb"),
    );
    let r = bake(&scene, &file, &json, &[]);
    assert_ok(&r);
    let said = format!(
        "{}{}",
        String::from_utf8_lossy(&r.stdout),
        String::from_utf8_lossy(&r.stderr)
    );
    assert!(
        said.contains("scenario \"day\": error at") && said.contains("worst scenario"),
        "{said}"
    );
    let l = read_json(&json);
    assert_eq!(l["version"], 2);
    assert_eq!(l["scenarios"][0]["name"], "day");
    assert_eq!(l["scenarios"][1]["name"], "night");
    let n = l["probes"].as_array().unwrap().len();
    assert_eq!(l["scenarios"][1]["sh"].as_array().unwrap().len(), 27 * n);
    assert_eq!(
        l["scenarios"][0]["sh"],
        serde_json::json!(
            l["probes"]
                .as_array()
                .unwrap()
                .iter()
                .flat_map(|p| p["sh"].as_array().unwrap().clone())
                .collect::<Vec<_>>()
        )
    );
    assert_ok(&bake(
        &scene,
        &file,
        &glb,
        &["--gltf-out", gltf.to_str().unwrap()],
    ));
    validate_gltf(&[glb.clone(), gltf.clone()]);

    // eval bakes every scenario the layout recorded; all three forms read the same.
    let sky = dn.level.sky.map(|x| x.to_string()).join(",");
    let eval = |layout: &Path, extra: &[&str]| {
        let mut v = eval_json(
            &scene,
            layout,
            &[&["--sky", &sky], extra].concat(),
            dir.path(),
        );
        v["seconds"] = serde_json::Value::Null;
        v["layout"] = serde_json::Value::Null;
        v
    };
    let e = eval(&json, &[]);
    let s = e["scenarios"].as_array().unwrap();
    assert_eq!(s.len(), 2);
    let worst = s
        .iter()
        .map(|x| x["report"]["layout"]["display_percent"].as_f64().unwrap())
        .fold(0.0, f64::max);
    assert_eq!(
        e["report"]["layout"]["display_percent"].as_f64().unwrap(),
        worst
    );
    assert_eq!(eval(&glb, &[]), e);
    assert_eq!(eval(&gltf, &[]), e);
    assert_eq!(eval(&json, &["--scenarios", file.to_str().unwrap()]), e);

    // compare: the joint rows, each scenario's, and those placed for one scenario alone.
    let out = dir.path().join("cmp");
    let r = lpnn()
        .args([
            "-q",
            "compare",
            "--methods",
            "greedy,uniform",
            "--samples",
            "16",
        ])
        .args([
            "--eps",
            "32",
            "--resolution",
            "8",
            "--rt",
            "0.75",
            "--scene",
        ])
        .arg(&scene)
        .arg("--scenarios")
        .arg(&file)
        .arg("--out-dir")
        .arg(&out)
        .output()
        .unwrap();
    assert_ok(&r);
    let rows: Vec<String> = read_json(&out.join("compare.json"))["rows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["method"].as_str().unwrap().to_string())
        .collect();
    for m in [
        "greedy",
        "greedy @ day",
        "greedy @ night",
        "greedy for day",
        "greedy for day @ night",
        "greedy for night @ day",
        "uniform @ night",
    ] {
        assert!(rows.iter().any(|r| r == m), "{m} not in {rows:?}");
    }

    // Bad files: refused before any work, naming the file and the part; the old layout kept.
    let before = std::fs::read(&json).unwrap();
    for (name, body, wanted) in [
        (
            "nomatch.json",
            r#"{"scenarios": [{"name": "day", "lights": ["street_*"]}]}"#,
            "\"street_*\" matches no light",
        ),
        (
            "twice.json",
            r#"{"scenarios": [{"name": "a"}, {"name": "a"}]}"#,
            "names must be unique",
        ),
        (
            "dark.json",
            r#"{"scenarios": [{"name": "off", "lights": [], "emissive": {"*": 0}, "sky": [0, 0, 0]}]}"#,
            "lights nothing",
        ),
        ("broken.json", r#"{"scenarios": [{"name": "#, "line 1"),
    ] {
        let bad = dir.path().join(name);
        std::fs::write(&bad, body).unwrap();
        let r = bake(&scene, &bad, &json, &[]);
        assert!(!r.status.success(), "{name} baked");
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(err.contains(name) && err.contains(wanted), "{name}: {err}");
        assert!(!err.contains("panicked"), "{err}");
        assert_eq!(
            std::fs::read(&json).unwrap(),
            before,
            "{name}: the old layout"
        );
    }
    let r = bake(&scene, &dir.path().join("missing.json"), &json, &[]);
    assert!(!r.status.success());
    assert!(String::from_utf8_lossy(&r.stderr).contains("missing.json"));

    // Commands of one lighting refuse the option rather than ignore it.
    for (cmd, out) in [("features", "c.json"), ("preview", "p.png")] {
        let r = lpnn()
            .args([cmd, "--scene"])
            .arg(&scene)
            .arg("--scenarios")
            .arg(&file)
            .arg("--out")
            .arg(dir.path().join(out))
            .output()
            .unwrap();
        assert!(!r.status.success(), "{cmd}");
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(
            err.contains("--scenarios") && err.contains(cmd),
            "{cmd}: {err}"
        );
    }

    // A tiled bake places for one lighting: refused, naming the option.
    let r = lpnn()
        .args(["tiles", "plan", "--tiles", "2,1,1", "--scene"])
        .arg(&scene)
        .arg("--scenarios")
        .arg(&file)
        .arg("--out")
        .arg(dir.path().join("plan.json"))
        .output()
        .unwrap();
    assert!(!r.status.success());
    assert!(String::from_utf8_lossy(&r.stderr).contains("--scenarios"));
    assert!(!dir.path().join("plan.json").exists());
}

/// A scenario's environment map is found beside its scenarios file, recorded with its path
/// made absolute, and `eval` bakes it again from the layout alone.
#[test]
fn a_scenario_sky_map_is_read_beside_the_file_and_recorded_for_eval() {
    let dir = tempfile::tempdir().unwrap();
    let dn = lpnn_tests::scenarios::day_night(3);
    let (scene, _) = dn.write(dir.path());
    let lighting = dir.path().join("lighting");
    std::fs::create_dir(&lighting).unwrap();
    exr::prelude::write_rgb_file(lighting.join("overcast.exr"), 8, 4, |_, y| {
        let v = if y < 2 { 2.0f32 } else { 0.2 };
        (v, v, 1.1 * v)
    })
    .unwrap();
    let file = lighting.join("scenarios.json");
    std::fs::write(
        &file,
        r#"{"scenarios": [{"name": "overcast", "env": "overcast.exr", "lights": []},
                          {"name": "night", "exclude": ["sun"], "sky": [0, 0, 0]}]}"#,
    )
    .unwrap();
    let out = dir.path().join("layout.json");
    assert_ok(&bake(&scene, &file, &out, &[]));
    let l = read_json(&out);
    let env = l["scenarios"][0]["settings"]["env"].as_str().unwrap();
    assert!(
        Path::new(env).is_absolute() && env.ends_with("overcast.exr"),
        "{env}"
    );
    let v = eval_json(&scene, &out, &[], &lighting);
    let names: Vec<&str> = v["scenarios"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["overcast", "night"]);
    let overcast = &v["scenarios"][0]["report"]["layout"];
    assert!(overcast["display_percent"].as_f64().unwrap() > 0.0);
    // A map that is not there is named with the scenario.
    std::fs::remove_file(lighting.join("overcast.exr")).unwrap();
    let r = bake(&scene, &file, &out, &[]);
    assert!(!r.status.success());
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains("scenarios[0] \"overcast\"") && err.contains("overcast.exr"),
        "{err}"
    );
}

/// `--scenario-cost balanced` is recorded with the weights and ratios of the round it kept,
/// and a fold that does not exist is refused, naming those that do.
#[test]
fn a_balanced_fold_records_its_weights() {
    let dir = tempfile::tempdir().unwrap();
    let dn = lpnn_tests::scenarios::day_night(3);
    let (scene, file) = dn.write(dir.path());
    let out = dir.path().join("layout.json");
    assert_ok(&bake(&scene, &file, &out, &["--scenario-cost", "balanced"]));
    let l = read_json(&out);
    assert_eq!(l["provenance"]["scenario_cost"], "balanced");
    let details = &l["provenance"]["method_details"];
    let weights: Vec<f64> = details["scenario_weights"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| w.as_f64().unwrap())
        .collect();
    assert_eq!(weights.len(), 2);
    assert!(
        weights.iter().all(|w| w.is_finite() && *w > 0.0),
        "{weights:?}"
    );
    assert!(
        ((weights[0] + weights[1]) / 2.0 - 1.0).abs() < 1e-9,
        "{weights:?}"
    );
    let ratios = details["driving_ratio_to_own_layout"].as_array().unwrap();
    assert_eq!(ratios.len(), 2);
    assert!(ratios.iter().all(|r| r.as_f64().unwrap() > 0.0));

    let r = bake(&scene, &file, &out, &["--scenario-cost", "fairest"]);
    assert!(!r.status.success());
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(err.contains("balanced") && err.contains("fairest"), "{err}");
}

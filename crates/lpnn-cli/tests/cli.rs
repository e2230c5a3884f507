//! The `lpnn` binary: outputs, errors, and that a failed run keeps what was there.

mod common;

use common::{assert_ok, lpnn, read_json, scene};
use std::process::Command;

#[test]
fn features_writes_json_and_npy() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("cands.json");
    let r = lpnn()
        .args([
            "-q",
            "features",
            "--resolution",
            "6",
            "--samples",
            "32",
            "--scene",
        ])
        .arg(scene("cornell_box.glb"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert_ok(&r);
    let stderr = String::from_utf8_lossy(&r.stderr);
    assert!(
        stderr.contains("free") && stderr.contains("inside geometry"),
        "{stderr}"
    );
    let json = read_json(&out);
    let free = json["counts"]["free"].as_u64().unwrap() as usize;
    assert_eq!(json["feature_layout"]["len"], 30);
    let cands = json["candidates"].as_array().unwrap();
    assert_eq!(
        cands.len(),
        json["counts"]["total"].as_u64().unwrap() as usize
    );
    let first_free = cands.iter().find(|c| c["class"] == "free").unwrap();
    assert_eq!(first_free["sh"].as_array().unwrap().len(), 27);
    assert_eq!(first_free["features"].as_array().unwrap().len(), 30);
    let npy = std::fs::read(dir.path().join("cands.npy")).unwrap();
    assert!(npy.starts_with(b"\x93NUMPY"));
    let hlen = u16::from_le_bytes([npy[8], npy[9]]) as usize;
    assert_eq!(npy.len(), 10 + hlen + free * 30 * 4);
    // The row of a free candidate holds its features.
    let row = first_free["row"].as_u64().unwrap() as usize;
    let at = 10 + hlen + row * 120;
    let v = f32::from_le_bytes(npy[at..at + 4].try_into().unwrap());
    assert_eq!(v, first_free["features"][0].as_f64().unwrap() as f32);
}

#[test]
fn same_seed_same_files_with_one_or_two_threads() {
    let dir = tempfile::tempdir().unwrap();
    let run = |threads: &str, name: &str| {
        let out = dir.path().join(name);
        let r = lpnn()
            .args([
                "-q",
                "--threads",
                threads,
                "features",
                "--resolution",
                "5",
                "--samples",
                "16",
                "--seed",
                "11",
                "--scene",
            ])
            .arg(scene("PCCMExample.glb"))
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert_ok(&r);
        let mut json = read_json(&out);
        json["timings"] = serde_json::Value::Null;
        (json, std::fs::read(out.with_extension("npy")).unwrap())
    };
    let (j1, n1) = run("1", "a.json");
    let (j2, n2) = run("2", "b.json");
    assert_eq!(n1, n2, ".npy bit-identical");
    assert_eq!(j1["candidates"], j2["candidates"]);
}

#[test]
fn preview_writes_a_png() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("view.png");
    let r = lpnn()
        .args([
            "-q", "preview", "--width", "40", "--height", "30", "--spp", "2", "--scene",
        ])
        .arg(scene("PCCMExample.glb"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert_ok(&r);
    let img = image::open(&out).unwrap();
    assert_eq!((img.width(), img.height()), (40, 30));
    assert!(
        img.to_rgb8().pixels().any(|p| p.0 != [0, 0, 0]),
        "something is lit"
    );
}

#[test]
fn bad_input_is_a_clear_error_and_keeps_old_output() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("broken.glb");
    std::fs::write(&bad, b"glTF\x02\x00\x00\x00garbage").unwrap();
    let out = dir.path().join("keep.json");
    std::fs::write(&out, b"previous").unwrap();
    let r = lpnn()
        .args(["-q", "features", "--scene"])
        .arg(&bad)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(!r.status.success());
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains("broken.glb") && !err.contains("panicked"),
        "{err}"
    );
    assert_eq!(std::fs::read(&out).unwrap(), b"previous");

    for args in [
        vec!["--sky", "1,2"],
        vec!["--spacing", "0"],
        vec!["--bounds", "0,0,0,1,1"],
        vec!["--bounds", "100,100,100,101,101,101"],
    ] {
        let r = lpnn()
            .args(["-q", "features", "--scene"])
            .arg(scene("cornell_box.glb"))
            .args(&args)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert!(!r.status.success(), "{args:?}");
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(
            !err.contains("panicked") && err.len() > 10,
            "{args:?}: {err}"
        );
    }
    assert_eq!(std::fs::read(&out).unwrap(), b"previous");
}

#[test]
fn eval_reports_metrics_and_noise_floor() {
    let dir = tempfile::tempdir().unwrap();
    let cands = dir.path().join("c.json");
    let r = lpnn()
        .args([
            "-q",
            "features",
            "--resolution",
            "6",
            "--samples",
            "32",
            "--scene",
        ])
        .arg(scene("PCCMExample.glb"))
        .arg("--out")
        .arg(&cands)
        .output()
        .unwrap();
    assert_ok(&r);
    let r = lpnn()
        .args(["-q", "eval", "--eps", "32", "--json", "--scene"])
        .arg(scene("PCCMExample.glb"))
        .arg("--layout")
        .arg(&cands)
        .output()
        .unwrap();
    assert_ok(&r);
    let v: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    assert_eq!(v["eps"], 32);
    assert_eq!(v["ref_samples"], 128, "4x the layout's samples");
    let l = &v["report"]["layout"];
    let n = &v["report"]["noise_floor"];
    for m in [
        "vvp21_percent",
        "vvp21_luminance_percent",
        "vvp21_rgb_percent",
        "relative_rmse",
        "p95_percent",
        "max_percent",
    ] {
        assert!(
            l[m].as_f64().unwrap() >= 0.0 && n[m].as_f64().unwrap() >= 0.0,
            "{m}"
        );
    }
    // A point light in a closed box: the reference is well converged.
    assert!(n["relative_rmse"].as_f64().unwrap() < 0.2, "{n}");

    // A broken layout names the file and the part.
    let mut j = read_json(&cands);
    let i = j["candidates"]
        .as_array()
        .unwrap()
        .iter()
        .position(|c| c["class"] == "free")
        .unwrap();
    j["candidates"][i]["sh"] = serde_json::json!([1, 2, 3]);
    let bad = dir.path().join("bad.json");
    std::fs::write(&bad, serde_json::to_vec(&j).unwrap()).unwrap();
    let r = lpnn()
        .args(["-q", "eval", "--scene"])
        .arg(scene("PCCMExample.glb"))
        .arg("--layout")
        .arg(&bad)
        .output()
        .unwrap();
    assert!(!r.status.success());
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains("bad.json") && err.contains(&format!("candidates[{i}].sh")),
        "{err}"
    );
}

#[test]
fn bake_writes_layout_and_gltf_atomically() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("layout.json");
    let glb = dir.path().join("with.glb");
    let r = lpnn()
        .args([
            "-q",
            "bake",
            "--rt",
            "0.5",
            "--resolution",
            "5",
            "--samples",
            "32",
            "--eps",
            "32",
            "--scene",
        ])
        .arg(scene("PCCMExample.glb"))
        .arg("--out")
        .arg(&out)
        .arg("--gltf-out")
        .arg(&glb)
        .output()
        .unwrap();
    assert_ok(&r);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains("kept") && err.contains("error at 32 EPs") && err.contains("placement"),
        "{err}"
    );
    let v = read_json(&out);
    assert_eq!(v["format"], "lpnn-layout");
    assert_eq!(
        v["probes"].as_array().unwrap().len(),
        (v["provenance"]["free_candidates"].as_u64().unwrap() as f64 * 0.5).round() as usize
    );
    assert!(std::fs::read(&glb).unwrap().starts_with(b"glTF"));
    // Bad options fail cleanly and leave the previous layout alone.
    let before = std::fs::read(&out).unwrap();
    for args in [
        vec!["--rt", "1.5"],
        vec!["--method", "magic"],
        vec!["--budget", "0"],
        vec!["--max-error", "-1"],
        vec!["--method", "random", "--max-error", "3"],
        vec!["--rt", "-0.1"],
        vec!["--ref-samples", "0"],
        vec!["--final-samples", "0"],
        vec!["--final-samples", "2000000"],
        vec!["--threads", "100000"],
        vec!["--method", "dense", "--budget", "10"],
        vec!["--method", "greedy", "--budget", "2"],
    ] {
        let r = lpnn()
            .args([
                "-q",
                "bake",
                "--resolution",
                "4",
                "--samples",
                "8",
                "--eps",
                "8",
                "--scene",
            ])
            .arg(scene("PCCMExample.glb"))
            .args(&args)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert!(!r.status.success(), "{args:?}");
        assert!(
            !String::from_utf8_lossy(&r.stderr).contains("panicked"),
            "{args:?}"
        );
    }
    assert_eq!(std::fs::read(&out).unwrap(), before);
}

#[test]
fn compare_writes_table_plots_and_pictures() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("cmp");
    let r = lpnn()
        .args([
            "-q",
            "compare",
            "--resolution",
            "5",
            "--samples",
            "32",
            "--eps",
            "32",
            "--rt",
            "0.5,0.8",
            "--samples-sweep",
            "16,64",
            "--scene",
        ])
        .arg(scene("PCCMExample.glb"))
        .arg("--out-dir")
        .arg(&out)
        .output()
        .unwrap();
    assert_ok(&r);
    let stdout = String::from_utf8_lossy(&r.stdout);
    for m in [
        "dense",
        "uniform",
        "random",
        "geometric",
        "greedy",
        "\nlpnn ",
        "\nlpnn+polish ",
    ] {
        assert!(stdout.contains(m), "{m} in the table");
    }
    let csv = std::fs::read_to_string(out.join("compare.csv")).unwrap();
    assert_eq!(
        csv.lines().count(),
        1 + 1 + 6 * 2,
        "header, dense once, six methods (lpnn with and without the polish) at two R_t"
    );
    let json = read_json(&out.join("compare.json"));
    assert_eq!(json["samples_sweep"].as_array().unwrap().len(), 2);
    // Every method keeps the count its R_t asks for, or its row says why (uniform's 5^3 lattice
    // has no regular sub-lattice of 25 at R_t 0.8); the table says it below.
    let mut reasons = 0;
    for row in json["rows"].as_array().unwrap() {
        let same = row["probes"] == row["target"];
        assert_eq!(same, row["count_reason"].is_null(), "{row}");
        reasons += !same as usize;
    }
    let md = std::fs::read_to_string(out.join("compare.md")).unwrap();
    assert_eq!(md.matches(", not ").count(), reasons, "{md}");
    for f in [
        "error_vs_placement_time.svg",
        "error_vs_probes.svg",
        "bake_error_vs_time.svg",
    ] {
        let svg = std::fs::read_to_string(out.join(f)).unwrap();
        assert!(svg.contains("<svg") && svg.contains("display error"), "{f}");
    }
    // One picture per placement: dense once, six methods at two R_t.
    assert_eq!(std::fs::read_dir(out.join("layouts")).unwrap().count(), 13);
    for (methods, want) in [("", "name at least one"), (",", "name at least one")] {
        let r = lpnn()
            .args(["-q", "compare", "--methods", methods, "--scene"])
            .arg(scene("PCCMExample.glb"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(
            !r.status.success() && err.contains(want),
            "{methods:?}: {err}"
        );
    }
    let pic = image::open(out.join("layouts/greedy_rt0.50.png")).unwrap();
    assert_eq!(pic.width(), 640);
    let r = lpnn()
        .args(["-q", "compare", "--methods", "dense,bogus", "--scene"])
        .arg(scene("PCCMExample.glb"))
        .output()
        .unwrap();
    assert!(!r.status.success() && String::from_utf8_lossy(&r.stderr).contains("bogus"));
}

/// `--final-samples`: the kept probes baked again, said on stderr and in the file; `lpnn eval`
/// measures the layout against references of 4x the final bake's directions.
#[test]
fn a_final_bake_is_recorded_and_evaluated_at_its_directions() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("layout.json");
    let r = lpnn()
        .args([
            "-q",
            "bake",
            "--method",
            "uniform",
            "--rt",
            "0.5",
            "--resolution",
            "5",
            "--samples",
            "16",
            "--final-samples",
            "64",
            "--eps",
            "16",
            "--scene",
        ])
        .arg(scene("PCCMExample.glb"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert_ok(&r);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains("final bake") && err.contains("at 64 directions each"),
        "{err}"
    );
    let v = read_json(&out);
    assert_eq!(v["provenance"]["samples"], 16);
    assert_eq!(v["provenance"]["final_samples"], 64);
    assert!(v["provenance"]["timings"]["final_bake_s"].as_f64().unwrap() > 0.0);
    let r = lpnn()
        .args(["-q", "eval", "--eps", "16", "--json", "--scene"])
        .arg(scene("PCCMExample.glb"))
        .arg("--layout")
        .arg(&out)
        .output()
        .unwrap();
    assert_ok(&r);
    let v: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    assert_eq!(v["ref_samples"], 256);
}

#[test]
fn eval_reads_a_baked_layout() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("layout.json");
    let r = lpnn()
        .args([
            "-q",
            "bake",
            "--method",
            "uniform",
            "--rt",
            "0.5",
            "--resolution",
            "5",
            "--samples",
            "32",
            "--no-eval",
            "--scene",
        ])
        .arg(scene("PCCMExample.glb"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert_ok(&r);
    let r = lpnn()
        .args(["-q", "eval", "--eps", "16", "--json", "--scene"])
        .arg(scene("PCCMExample.glb"))
        .arg("--layout")
        .arg(&out)
        .output()
        .unwrap();
    assert_ok(&r);
    let v: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    let probes = read_json(&out)["probes"].as_array().unwrap().len();
    assert_eq!(v["probes"], probes);
    assert!(
        v["report"]["layout"]["relative_rmse"]
            .as_f64()
            .unwrap()
            .is_finite()
    );
    assert!(!String::from_utf8_lossy(&r.stderr).contains("warning"));
    // The same layout against another scene: evaluated, with a warning that names both.
    let r = lpnn()
        .args(["-q", "eval", "--eps", "16", "--scene"])
        .arg(scene("cornell_box.glb"))
        .arg("--layout")
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(r.status.success(), "{err}");
    assert!(
        err.contains("warning")
            && err.contains("PCCMExample.glb")
            && err.contains("cornell_box.glb"),
        "{err}"
    );
    assert!(err.contains("lie outside the bounds"), "{err}");
}

#[test]
fn bake_defaults_to_the_shipped_model_from_any_folder() {
    // The README's main job with no other setting, run from an unrelated folder.
    let dir = tempfile::tempdir().unwrap();
    let r = lpnn()
        .current_dir(dir.path())
        .args(["-q", "bake", "--rt", "0.5", "--scene"])
        .arg(scene("cornell_box.glb"))
        .output()
        .unwrap();
    assert_ok(&r);
    let v = read_json(&dir.path().join("layout.json"));
    let p = &v["provenance"];
    // The default: lpnn's scores, the spread selection, then the polish.
    assert_eq!(p["method"], "lpnn+polish");
    let d = &p["method_details"];
    assert_eq!(d["polish"], true);
    assert_eq!(d["polished"], true);
    assert_eq!(d["model"]["name"], "lpnn.onnx (built in)");
    assert_eq!(d["model"]["feature_layout"], "lpnn-unity-30 v1");
    assert_eq!(d["model"]["sha256"].as_str().unwrap().len(), 64);
    assert_eq!(d["select"], "spread");
    assert!(p["metrics"]["layout"]["display_percent"].as_f64().unwrap() > 0.0);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains("lpnn+polish kept") && err.contains("display"),
        "{err}"
    );
}

#[test]
fn scorer_errors_are_clear_and_touch_no_output() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("layout.json");
    std::fs::write(&out, b"previous").unwrap();
    let junk = dir.path().join("junk.onnx");
    std::fs::write(&junk, b"not onnx").unwrap();
    let data = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../lpnn-score/tests/data");
    let bake = |extra: &[&str], env: Option<&str>| {
        let mut c = lpnn();
        c.args([
            "-q",
            "bake",
            "--resolution",
            "4",
            "--samples",
            "8",
            "--eps",
            "8",
        ])
        .args(extra)
        .arg("--scene")
        .arg(scene("PCCMExample.glb"))
        .arg("--out")
        .arg(&out);
        if let Some(e) = env {
            c.env("ORT_DYLIB_PATH", e);
        }
        c.output().unwrap()
    };
    let junk_s = junk.display().to_string();
    let wrong = data.join("wrong_width.onnx").display().to_string();
    for (extra, env, want) in [
        (
            vec!["--model", junk_s.as_str()],
            None,
            "not a loadable ONNX model",
        ),
        (
            vec!["--model", wrong.as_str()],
            None,
            "expected [1 or dynamic, dynamic N, 30]",
        ),
        (
            vec![],
            Some("/nonexistent/libonnxruntime.so"),
            "scripts/setup.sh",
        ),
        (
            vec!["--method", "greedy", "--model", junk_s.as_str()],
            None,
            "is for the lpnn method",
        ),
        (
            vec!["--method", "uniform", "--no-polish"],
            None,
            "--no-polish: the polish is lpnn's; uniform has none to leave out",
        ),
        (
            vec!["--method", "greedy", "--polish-pool", "all"],
            None,
            "--polish-pool: the polish pool is lpnn's polish's; greedy has no polish",
        ),
        (
            vec!["--no-polish", "--polish-pool", "all"],
            None,
            "--polish-pool: a polish pool is for the polish, which --no-polish leaves out",
        ),
        (
            vec!["--polish-pool", "every"],
            None,
            "unknown polish pool \"every\": scores or all",
        ),
    ] {
        let r = bake(&extra, env);
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(!r.status.success(), "{extra:?}");
        assert!(err.contains(want), "{extra:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
        assert_eq!(std::fs::read(&out).unwrap(), b"previous", "{extra:?}");
    }
    // Methods that do not score need no runtime at all.
    let r = bake(
        &["--method", "uniform", "--no-eval"],
        Some("/nonexistent/libonnxruntime.so"),
    );
    assert_ok(&r);
}

#[test]
fn max_error_says_whether_the_target_was_met() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("layout.json");
    let run = |method: &str, target: &str| {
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
            .args(["--method", method, "--max-error", target, "--scene"])
            .arg(scene("PCCMExample.glb"))
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert_ok(&r);
        String::from_utf8_lossy(&r.stderr).into_owned()
    };
    for method in ["lpnn", "greedy"] {
        let err = run(method, "0.0001");
        assert!(
            err.contains("maximum error 0.0001%: not met"),
            "{method}: {err}"
        );
        let err = run(method, "150");
        assert!(err.contains("maximum error 150%: met"), "{method}: {err}");
        let v = read_json(&out);
        let d = &v["provenance"]["method_details"];
        let met = if method == "lpnn" {
            // The polish came after the search, kept only where it did not raise the error.
            assert!(d["polished"].is_boolean(), "{d}");
            &d["max_error_search"]["met_at_driving_eps"]
        } else {
            &d["met_at_driving_eps"]
        };
        assert_eq!(met, true, "{method}: {d}");
    }
}

#[test]
fn unlit_scenes_and_bad_outputs_are_refused_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    // A closed room with no light, no emission and no sky.
    let dark = dir.path().join("dark.glb");
    lpnn_tests::levels::furnace(glam::Vec3::splat(2.0), 0.5, 0.0)
        .write(&dark)
        .unwrap();
    let out = dir.path().join("layout.json");
    let run = |args: &[&str]| {
        let r = lpnn().arg("-q").args(args).output().unwrap();
        (
            r.status.success(),
            String::from_utf8_lossy(&r.stderr).into_owned(),
        )
    };
    let d = dark.display().to_string();
    let o = out.display().to_string();
    let (ok, err) = run(&[
        "bake",
        "--resolution",
        "4",
        "--samples",
        "8",
        "--scene",
        &d,
        "--out",
        &o,
    ]);
    assert!(
        !ok && err.contains("--sky") && err.contains("--env") && err.contains("no lights"),
        "{err}"
    );
    assert!(!out.exists());
    // A sky outside the closed room lights nothing either: refused after the bake, saying what
    // light the scene has.
    let (ok, err) = run(&[
        "bake",
        "--resolution",
        "4",
        "--samples",
        "8",
        "--eps",
        "8",
        "--sky",
        "1,1,1",
        "--scene",
        &d,
        "--out",
        &o,
    ]);
    assert!(
        !ok && err.contains("no light reached any of the")
            && err.contains("a constant sky of (1, 1, 1)")
            && err.contains("--allow-unlit"),
        "{err}"
    );
    assert!(!out.exists());
    // Asked for, it bakes.
    for extra in [
        &["--allow-unlit", "--no-eval"][..],
        &["--allow-unlit", "--sky", "1,1,1"][..],
    ] {
        let mut args = vec![
            "bake",
            "--resolution",
            "4",
            "--samples",
            "8",
            "--eps",
            "8",
            "--scene",
            &d,
            "--out",
            &o,
        ];
        args.extend(extra);
        let (ok, err) = run(&args);
        assert!(ok, "{extra:?}: {err}");
    }
    let pccm = scene("PCCMExample.glb").display().to_string();
    let missing = dir
        .path()
        .join("no/such/folder/layout.json")
        .display()
        .to_string();
    let npy = dir.path().join("x.npy").display().to_string();
    let jpg = dir.path().join("x.jpg").display().to_string();
    for (args, want) in [
        (
            vec!["bake", "--scene", &pccm, "--out", &pccm],
            "refusing to overwrite",
        ),
        (
            vec!["bake", "--scene", &pccm, "--out", &o, "--gltf-out", &o],
            "named for two outputs",
        ),
        (
            vec!["bake", "--scene", &pccm, "--out", &missing],
            "does not exist",
        ),
        (
            vec!["features", "--scene", &pccm, "--out", &npy],
            "named for two outputs",
        ),
        (
            vec!["preview", "--scene", &pccm, "--out", &jpg],
            "name the file .png",
        ),
        (
            vec!["bake", "--scene", &pccm, "--sky", "1e39,1,1", "--out", &o],
            "overflows",
        ),
        (
            vec![
                "bake",
                "--scene",
                &pccm,
                "--bounds",
                "1,0,0,0,1,1",
                "--out",
                &o,
            ],
            "above the maximum",
        ),
    ] {
        let (ok, err) = run(&args);
        assert!(!ok && err.contains(want), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    assert!(
        std::fs::read(scene("PCCMExample.glb"))
            .unwrap()
            .starts_with(b"glTF")
    );
}

#[test]
fn backend_is_chosen_and_recorded() {
    let dir = tempfile::tempdir().unwrap();
    let run = |backend: &str| {
        let out = dir.path().join(format!("{backend}.json"));
        let r = lpnn()
            .args([
                "-q",
                "bake",
                "--method",
                "uniform",
                "--resolution",
                "5",
                "--samples",
                "32",
                "--eps",
                "32",
                "--backend",
                backend,
                "--scene",
            ])
            .arg(scene("cornell_box.glb"))
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&r.stderr).into_owned();
        let json = std::fs::read(&out)
            .ok()
            .map(|b| serde_json::from_slice::<serde_json::Value>(&b).unwrap());
        (r.status.success(), stderr, json)
    };
    let (ok, err, json) = run("cpu");
    assert!(ok, "{err}");
    assert_eq!(json.unwrap()["provenance"]["backend"], "cpu");
    // The CI machine has no hardware GPU: auto is the CPU there, and says nothing about it.
    let (ok, err, json) = run("auto");
    assert!(ok, "{err}");
    let b = json.unwrap()["provenance"]["backend"]
        .as_str()
        .unwrap()
        .to_string();
    assert!(b == "cpu" || b.starts_with("gpu: "), "{b}");
    // `gpu` takes lavapipe where it is installed, and is an error naming the flag without one.
    let (ok, err, json) = run("gpu");
    if ok {
        let b = json.unwrap()["provenance"]["backend"]
            .as_str()
            .unwrap()
            .to_string();
        assert!(b.starts_with("gpu: ") && b.contains("Vulkan"), "{b}");
    } else {
        assert!(
            err.contains("--backend gpu") && err.contains("adapter"),
            "{err}"
        );
        assert!(json.is_none());
    }
}

#[cfg(unix)]
#[test]
fn an_interrupted_bake_keeps_the_old_output_and_leaves_no_temporary() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("layout.json");
    std::fs::write(&out, b"previous").unwrap();
    let mut child = lpnn()
        .args([
            "-q",
            "bake",
            "--method",
            "greedy",
            "--resolution",
            "24",
            "--samples",
            "512",
            "--scene",
        ])
        .arg(scene("cornell_box.glb"))
        .arg("--out")
        .arg(&out)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(1500));
    let killed = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(130), "{status:?}");
    assert_eq!(std::fs::read(&out).unwrap(), b"previous");
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, ["layout.json"]);
}

#[test]
fn gltf_out_writes_what_its_extension_names() {
    let dir = tempfile::tempdir().unwrap();
    let bake = |gltf_out: &str| {
        lpnn()
            .args([
                "-q",
                "bake",
                "--method",
                "uniform",
                "--resolution",
                "4",
                "--samples",
                "16",
            ])
            .args(["--no-eval", "--scene"])
            .arg(scene("cornell_box.glb"))
            .arg("--out")
            .arg(dir.path().join("l.json"))
            .arg("--gltf-out")
            .arg(dir.path().join(gltf_out))
            .output()
            .unwrap()
    };
    let r = bake("level.gltf");
    assert_ok(&r);
    let text = std::fs::read(dir.path().join("level.gltf")).unwrap();
    let doc: serde_json::Value = serde_json::from_slice(&text).expect("a .gltf is JSON glTF");
    assert!(doc["scenes"][0]["extras"]["lpnn"]["arrays"]["sh"].is_u64());
    assert!(
        doc["buffers"][0]["uri"]
            .as_str()
            .unwrap()
            .starts_with("data:")
    );
    let r = bake("level.glb");
    assert_ok(&r);
    assert!(
        std::fs::read(dir.path().join("level.glb"))
            .unwrap()
            .starts_with(b"glTF")
    );
    std::fs::remove_file(dir.path().join("l.json")).unwrap();
    let r = bake("level.obj");
    assert!(!r.status.success());
    let e = String::from_utf8_lossy(&r.stderr);
    assert!(e.contains("--gltf-out") && e.contains(".gltf"), "{e}");
    assert!(
        !dir.path().join("l.json").exists(),
        "refused before any work"
    );
}

#[cfg(unix)]
#[test]
fn a_read_only_output_is_refused_before_any_work() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("c.json");
    std::fs::write(&out, b"keep").unwrap();
    std::fs::set_permissions(&out, std::fs::Permissions::from_mode(0o444)).unwrap();
    let r = lpnn()
        .args([
            "-q",
            "features",
            "--resolution",
            "3",
            "--samples",
            "8",
            "--scene",
        ])
        .arg(scene("cornell_box.glb"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(!r.status.success());
    let e = String::from_utf8_lossy(&r.stderr);
    assert!(e.contains("read-only"), "{e}");
    assert_eq!(e.matches("read-only").count(), 1, "{e}");
    assert!(!e.contains("Caused by"), "{e}");
    assert_eq!(std::fs::read(&out).unwrap(), b"keep");
}

#[test]
fn a_one_layer_lattice_is_placed_without_the_polish() {
    // Bounds one cell thick: every candidate in one plane, where greedy's local updates have
    // no cells (it took 9.6 s at this size before the polish checked for a volume).
    let dir = tempfile::tempdir().unwrap();
    let bake = |name: &str, extra: &[&str]| -> serde_json::Value {
        let out = dir.path().join(name);
        let r = lpnn()
            .args([
                "-q",
                "bake",
                "--rt",
                "0.9",
                "--resolution",
                "24",
                "--bounds=-1,1,-1,1,1.001,1",
                "--no-eval",
            ])
            .args(extra)
            .arg("--scene")
            .arg(scene("cornell_box.glb"))
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert_ok(&r);
        read_json(&out)
    };
    let v = bake("flat.json", &[]);
    let d = &v["provenance"]["method_details"];
    assert_eq!(d["polish"], true);
    assert_eq!(d["polished"], false, "{d}");
    let free = v["provenance"]["free_candidates"].as_u64().unwrap();
    assert!(free > 400, "{free}");
    assert_eq!(
        v["probes"].as_array().unwrap().len() as u64,
        ((free as f64) * 0.1).round() as u64
    );
    // Left unpolished, it keeps exactly what --no-polish keeps.
    let w = bake("plain.json", &["--no-polish"]);
    assert_eq!(v["probes"], w["probes"]);
}

#[test]
fn every_cause_is_printed_once_in_order() {
    // Library errors leave their causes to `source()`: the binary prints the chain on one
    // line, so a missing model reads "<file>: cannot read: <the OS's reason>".
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing.onnx");
    let r = lpnn()
        .args([
            "-q",
            "bake",
            "--resolution",
            "3",
            "--samples",
            "8",
            "--scene",
        ])
        .arg(scene("cornell_box.glb"))
        .arg("--model")
        .arg(&missing)
        .arg("--out")
        .arg(dir.path().join("l.json"))
        .output()
        .unwrap();
    assert!(!r.status.success());
    let e = String::from_utf8_lossy(&r.stderr);
    let os = "No such file or directory";
    let file = missing.display().to_string();
    for part in [file.as_str(), "cannot read", os] {
        assert_eq!(e.matches(part).count(), 1, "{part} once: {e}");
    }
    let at = |s: &str| e.find(s).unwrap();
    assert!(
        at(&file) < at("cannot read") && at("cannot read") < at(os),
        "{e}"
    );
    assert!(!e.contains("Caused by"), "{e}");
}

#[test]
fn a_uri_outside_the_folder_is_refused_with_the_flag_that_allows_it() {
    // The library's message names no flag; the binary adds the one that reads the file.
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("in")).unwrap();
    std::fs::write(dir.path().join("outside.bin"), b"abcd").unwrap();
    let scene = dir.path().join("in/s.gltf");
    std::fs::write(
        &scene,
        r#"{"asset":{"version":"2.0"},"buffers":[{"uri":"../outside.bin","byteLength":4}],"scenes":[{"nodes":[]}],"scene":0}"#,
    )
    .unwrap();
    let r = lpnn()
        .args(["-q", "features", "--scene"])
        .arg(&scene)
        .arg("--out")
        .arg(dir.path().join("c.json"))
        .output()
        .unwrap();
    assert!(!r.status.success());
    let e = String::from_utf8_lossy(&r.stderr);
    assert!(e.contains("outside the scene's folder"), "{e}");
    assert_eq!(e.matches("--allow-outside-uris").count(), 1, "{e}");
}

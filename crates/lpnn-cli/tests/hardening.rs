//! Hostile and mistaken inputs to the binary: scenes that light nothing, outputs that would
//! destroy an input or leave a mix of old and new files, streams that fail, inputs that block,
//! and values that start with '-'. Each must end in a clear error (or, where it can, work),
//! never a panic, a hang or a success that reports 0% error.

mod common;

use common::{assert_ok, lpnn, read_json, scene};
use lpnn_tests::{Gltf, levels};
use serde_json::json;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// A small bake's arguments (uniform: no model, milliseconds to place).
const SMALL: [&str; 8] = [
    "-q",
    "bake",
    "--method",
    "uniform",
    "--samples",
    "16",
    "--eps=16",
    "--resolution=6",
];

/// Runs `c` with piped streams; a run past `secs` seconds is killed and fails the test (the
/// hangs this file guards against).
fn run_for(c: &mut Command, secs: u64) -> Output {
    use std::io::Read;
    let mut child = c
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Drained as it runs: a child whose output fills the pipe would otherwise wait for us.
    let drain = |mut r: Box<dyn Read + Send>| {
        std::thread::spawn(move || {
            let mut b = Vec::new();
            let _ = r.read_to_end(&mut b);
            b
        })
    };
    let out = drain(Box::new(child.stdout.take().unwrap()));
    let err = drain(Box::new(child.stderr.take().unwrap()));
    let t0 = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if t0.elapsed() > Duration::from_secs(secs) {
            let _ = child.kill();
            panic!("{c:?} still runs after {secs} s");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    Output {
        status,
        stdout: out.join().unwrap(),
        stderr: err.join().unwrap(),
    }
}

/// (success, stderr) of `lpnn args`, within 120 s.
fn run(args: &[&str]) -> (bool, String) {
    let r = run_for(lpnn().args(args), 120);
    let err = String::from_utf8_lossy(&r.stderr).into_owned();
    assert!(!err.contains("panicked"), "{args:?}: {err}");
    (r.status.success(), err)
}

/// Asserts that `lpnn args` fails saying `want`.
fn refused(args: &[&str], want: &str) {
    let (ok, err) = run(args);
    assert!(
        !ok && err.contains(want),
        "{args:?}: wanted {want:?}, got: {err}"
    );
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

/// A closed 4 m room (inward faces, grey, emitting nothing).
fn closed_room() -> Gltf {
    levels::furnace(glam::Vec3::splat(2.0), 0.5, 0.0)
}

/// A bake of `g` (written to `dir/name.glb`) with the small arguments and `extra`; returns the
/// run's (success, stderr) and whether the layout was written.
fn bake_level(dir: &Path, name: &str, g: &Gltf, extra: &[&str]) -> (bool, String, bool) {
    let glb = dir.join(format!("{name}.glb"));
    g.write(&glb).unwrap();
    let out = dir.join(format!("{name}.json"));
    let mut args: Vec<String> = SMALL.iter().map(|a| a.to_string()).collect();
    args.extend(["--scene".into(), s(&glb), "--out".into(), s(&out)]);
    args.extend(extra.iter().map(|a| a.to_string()));
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    let (ok, err) = run(&refs);
    (ok, err, out.exists())
}

#[test]
fn scenes_that_light_nothing_are_refused_not_reported_at_zero_error() {
    let dir = tempfile::tempdir().unwrap();
    let inside = json!({"translation": [0.0, 0.5, 0.0]});
    let lit = |light: serde_json::Value, node: serde_json::Value| {
        let mut g = closed_room();
        g.light(light, node);
        g
    };
    // A black PNG as the emissive texture of an emitting floor.
    let black_texture = {
        let mut g = closed_room();
        let png = dir.path().join("black.png");
        image::RgbImage::new(2, 2).save(&png).unwrap();
        g.json["images"] = json!([{"uri": "black.png"}]);
        g.json["textures"] = json!([{"source": 0}]);
        let m = g.material([0.5; 3], [1.0; 3], Some(10.0), true);
        g.json["materials"][m]["emissiveTexture"] = json!({"index": 0});
        let floor = g.mesh(
            &[[-1.0, -1.9, -1.0], [1.0, -1.9, -1.0], [0.0, -1.9, 1.0]],
            None,
            Some(m),
            4,
        );
        g.instance(floor);
        g
    };
    let unused_emitter = {
        let mut g = closed_room();
        g.material([0.5; 3], [5.0; 3], None, false);
        g
    };
    let points_emitter = {
        let mut g = closed_room();
        let m = g.material([0.5; 3], [5.0; 3], None, false);
        let p = g.mesh(&[[0.0, 0.0, 0.0], [0.5, 0.0, 0.0]], None, Some(m), 0);
        g.instance(p);
        g
    };
    let cases: Vec<(&str, Gltf, Vec<&str>)> = vec![
        (
            "intensity0",
            lit(json!({"type": "point", "intensity": 0.0}), inside.clone()),
            vec![],
        ),
        (
            "black",
            lit(
                json!({"type": "point", "intensity": 100.0, "color": [0.0, 0.0, 0.0]}),
                inside.clone(),
            ),
            vec![],
        ),
        (
            "range",
            lit(
                json!({"type": "point", "intensity": 100.0, "range": 1e-9}),
                inside.clone(),
            ),
            vec![],
        ),
        (
            "cone",
            lit(
                json!({"type": "spot", "intensity": 100.0, "spot": {"innerConeAngle": 0.0, "outerConeAngle": 1e-6}}),
                inside.clone(),
            ),
            vec![],
        ),
        (
            "sun_inside",
            lit(
                json!({"type": "directional", "intensity": 1000.0}),
                json!({"rotation": [-std::f64::consts::FRAC_1_SQRT_2, 0.0, 0.0, std::f64::consts::FRAC_1_SQRT_2]}),
            ),
            vec![],
        ),
        (
            "point_outside",
            lit(
                json!({"type": "point", "intensity": 1000.0}),
                json!({"translation": [0.0, 10.0, 0.0]}),
            ),
            vec![],
        ),
        ("texture", black_texture, vec![]),
        ("sky", closed_room(), vec!["--sky", "1e-45,1e-45,1e-45"]),
    ];
    for (name, g, extra) in cases {
        let (ok, err, wrote) = bake_level(dir.path(), name, &g, &extra);
        assert!(
            !ok && err.contains("no light reached any of the") && err.contains("--allow-unlit"),
            "{name}: {err}"
        );
        assert!(!wrote, "{name}: a layout was written");
    }
    // No source at all (an emissive material no triangle uses, or only a points primitive)
    // is refused before the bake.
    for (name, g) in [("unused", unused_emitter), ("points", points_emitter)] {
        let (ok, err, wrote) = bake_level(dir.path(), name, &g, &[]);
        assert!(
            !ok && err.contains("no lights, no emissive surfaces and a black sky"),
            "{name}: {err}"
        );
        assert!(!wrote);
    }
    // The message names the lights it has.
    let (_, err, _) = bake_level(
        dir.path(),
        "named",
        &lit(json!({"type": "point", "intensity": 0.0}), inside.clone()),
        &[],
    );
    assert!(err.contains("point light 0 at (0.00, 0.50, 0.00)"), "{err}");
    // A lit room with a lattice of one cell has no layout to make.
    let glb = dir.path().join("coarse.glb");
    levels::shadow_room().write(&glb).unwrap();
    let out = dir.path().join("coarse.json");
    for density in ["--resolution=1", "--spacing=1e30"] {
        refused(
            &[
                "-q",
                "bake",
                density,
                "--samples=16",
                "--scene",
                &s(&glb),
                "--out",
                &s(&out),
            ],
            "at least 4 probes",
        );
        assert!(!out.exists());
    }
    // Allowed, an unlit room bakes.
    let (ok, err, wrote) = bake_level(
        dir.path(),
        "allowed",
        &lit(json!({"type": "point", "intensity": 0.0}), inside),
        &["--allow-unlit"],
    );
    assert!(ok && wrote, "{err}");
}

#[test]
fn lights_past_f32_are_refused_at_import_and_no_report_is_nan() {
    let dir = tempfile::tempdir().unwrap();
    let mut g = closed_room();
    g.light(
        json!({"type": "point", "intensity": 1e38}),
        json!({"translation": [0.0, 0.5, 0.0]}),
    );
    let (ok, err, wrote) = bake_level(dir.path(), "bright", &g, &[]);
    assert!(!ok && err.contains("above the 1e15"), "{err}");
    assert!(!wrote);
    let g = levels::furnace(glam::Vec3::splat(2.0), 0.5, 1e30);
    let (ok, err, _) = bake_level(dir.path(), "emissive", &g, &[]);
    assert!(
        !ok && err.contains("materials[0]") && err.contains("1e15"),
        "{err}"
    );
    // The brightest light accepted bakes to finite figures.
    let mut g = closed_room();
    g.light(
        json!({"type": "point", "intensity": 1e15}),
        json!({"translation": [0.0, 0.5, 0.0]}),
    );
    let (ok, err, wrote) = bake_level(dir.path(), "limit", &g, &[]);
    assert!(!err.contains("NaN") && !err.contains("inf"), "{err}");
    if ok {
        assert!(wrote);
        let v = read_json(&dir.path().join("limit.json"));
        let m = &v["provenance"]["metrics"]["layout"];
        assert!(m["relative_rmse"].as_f64().unwrap().is_finite(), "{m}");
    } else {
        assert!(err.contains("not finite") && err.contains("scale"), "{err}");
    }
}

#[test]
fn an_output_is_never_an_input_nor_written_through_a_link() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // A JSON glTF with its buffer in level.bin and an image in tex.png.
    let g = levels::shadow_room();
    let mut doc = g.json.clone();
    std::fs::write(d.join("level.bin"), &g.bin).unwrap();
    doc["buffers"] = json!([{"byteLength": g.bin.len(), "uri": "level.bin"}]);
    image::RgbImage::new(1, 1).save(d.join("tex.png")).unwrap();
    doc["images"] = json!([{"uri": "tex.png"}]);
    let gltf = d.join("level.gltf");
    std::fs::write(&gltf, serde_json::to_vec(&doc).unwrap()).unwrap();
    let sky = d.join("sky.exr");
    exr::prelude::write_rgb_file(&sky, 4, 2, |_, _| (1.0f32, 1.0f32, 1.0f32)).unwrap();
    let model = d.join("model.onnx");
    std::fs::copy(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/lpnn.onnx"),
        &model,
    )
    .unwrap();
    let before: Vec<(PathBuf, Vec<u8>)> = ["level.gltf", "level.bin", "tex.png", "sky.exr"]
        .iter()
        .map(|n| (d.join(n), std::fs::read(d.join(n)).unwrap()))
        .collect();
    let scene_arg = s(&gltf);
    let bake = |out: &str, extra: &[&str]| {
        let mut a = vec!["-q", "bake", "--scene", &scene_arg, "--out", out];
        a.extend(extra);
        a.into_iter().map(String::from).collect::<Vec<_>>()
    };
    let dotdot = format!(
        "{}/../{}/level.bin",
        s(d),
        d.file_name().unwrap().to_string_lossy()
    );
    let env = s(&sky);
    let model_arg = s(&model);
    for (args, input) in [
        (bake(&s(&d.join("level.bin")), &[]), "level.bin"),
        (bake(&dotdot, &[]), "level.bin"),
        (bake(&s(&d.join("tex.png")), &[]), "tex.png"),
        (bake(&env, &["--env", &env]), "sky.exr"),
        (bake(&model_arg, &["--model", &model_arg]), "model.onnx"),
        (
            bake(
                &s(&d.join("l.json")),
                &["--gltf-out", &s(&d.join("level.bin"))],
            ),
            "level.bin",
        ),
    ] {
        let refs: Vec<&str> = args.iter().map(String::as_str).collect();
        refused(&refs, "refusing to overwrite");
        let (_, err) = run(&refs);
        assert!(err.contains(input), "{err}");
    }
    // A link to a file is refused, and neither it nor the file it names changes.
    #[cfg(unix)]
    {
        let link = d.join("link.json");
        std::os::unix::fs::symlink(&gltf, &link).unwrap();
        let args = bake(&s(&link), &[]);
        let refs: Vec<&str> = args.iter().map(String::as_str).collect();
        refused(&refs, "symbolic link");
        let out_dir = d.join("cmp");
        std::fs::create_dir(&out_dir).unwrap();
        let victim = d.join("victim.txt");
        std::fs::write(&victim, b"keep").unwrap();
        std::os::unix::fs::symlink(&victim, out_dir.join("compare.csv")).unwrap();
        refused(
            &[
                "-q",
                "compare",
                "--scene",
                &scene_arg,
                "--methods",
                "uniform",
                "--out-dir",
                &s(&out_dir),
            ],
            "symbolic link",
        );
        assert_eq!(std::fs::read(&victim).unwrap(), b"keep");
        assert!(!out_dir.join("layouts").exists());
    }
    for (p, b) in &before {
        assert_eq!(&std::fs::read(p).unwrap(), b, "{} changed", p.display());
    }
}

#[test]
fn every_output_is_checked_before_the_first_write_and_all_are_written_together() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cornell = s(&scene("cornell_box.glb"));
    let glb = d.join("g.glb");
    let folder = d.join("adir");
    std::fs::create_dir(&folder).unwrap();
    let small = |more: &[&str]| {
        let mut a: Vec<String> = SMALL.iter().map(|x| x.to_string()).collect();
        a.extend(["--scene".to_string(), cornell.clone()]);
        a.extend(more.iter().map(|x| x.to_string()));
        a
    };
    // A folder as --out: refused before the bake, and the glTF is not written.
    let args = small(&["--gltf-out", &s(&glb), "--out", &s(&folder)]);
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    refused(&refs, "is a folder");
    assert!(!glb.exists());
    // A full device takes nothing, so neither file changes.
    std::fs::write(&glb, b"old glb").unwrap();
    let args = small(&["--gltf-out", &s(&glb), "--out", "/dev/full"]);
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    refused(&refs, "/dev/full");
    assert_eq!(std::fs::read(&glb).unwrap(), b"old glb");
    // features: a folder as the JSON leaves the .npy unwritten.
    let f = d.join("f.json");
    std::fs::create_dir(&f).unwrap();
    refused(
        &[
            "-q",
            "features",
            "--resolution",
            "4",
            "--samples",
            "8",
            "--scene",
            &cornell,
            "--out",
            &s(&f),
        ],
        "is a folder",
    );
    assert!(!d.join("f.npy").exists());
    // A 250-character name has a temporary that fits beside it.
    let long = d.join(format!("{}.json", "l".repeat(245)));
    let args = small(&["--out", &s(&long)]);
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    let (ok, err) = run(&refs);
    assert!(ok, "{err}");
    assert_eq!(read_json(&long)["format"], "lpnn-layout");
    // A name too long for the file system is refused before the work.
    let too_long = d.join(format!("{}.json", "l".repeat(300)));
    let args = small(&["--out", &s(&too_long)]);
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    refused(&refs, "cannot write in");
    // /dev/stdout on a pipe takes the layout.
    let args = small(&["--out", "/dev/stdout"]);
    let r = run_for(lpnn().args(&args), 120);
    assert_ok(&r);
    let v: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    assert_eq!(v["format"], "lpnn-layout");
}

#[cfg(unix)]
#[test]
fn an_interrupted_compare_leaves_no_pictures_without_their_table() {
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("cmp");
    let mut child = lpnn()
        .args([
            "-q",
            "compare",
            "--methods",
            "uniform,random,greedy",
            "--resolution",
            "20",
            "--samples",
            "256",
            "--scene",
        ])
        .arg(scene("cornell_box.glb"))
        .arg("--out-dir")
        .arg(&out_dir)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    let killed = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(130), "{status:?}");
    // Nothing of the run is there: every file waits for the end.
    let left: Vec<_> = walk(&out_dir);
    assert!(left.is_empty(), "{left:?}");
}

/// Every file under `dir` (none when it does not exist).
fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    if let Ok(entries) = std::fs::read_dir(dir) {
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() {
                out.extend(walk(&p));
            } else {
                out.push(p);
            }
        }
    }
    out
}

#[cfg(unix)]
#[test]
fn failing_streams_are_errors_and_a_closed_pipe_ends_quietly() {
    let full = || {
        std::fs::OpenOptions::new()
            .write(true)
            .open("/dev/full")
            .unwrap()
    };
    // --version and --help to a full device: an error, not a success.
    for flag in ["--version", "--help"] {
        let r = lpnn().arg(flag).stdout(full()).output().unwrap();
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(1), "{flag}: {err}");
        assert!(
            err.contains("standard output") && !err.contains("panicked"),
            "{err}"
        );
    }
    // eval's report to a full device.
    let dir = tempfile::tempdir().unwrap();
    let layout = dir.path().join("l.json");
    let cornell = s(&scene("cornell_box.glb"));
    let mut a: Vec<&str> = SMALL.to_vec();
    a.extend(["--scene", &cornell, "--out"]);
    let l = s(&layout);
    a.push(&l);
    let (ok, err) = run(&a);
    assert!(ok, "{err}");
    let eval = [
        "-q", "eval", "--eps", "8", "--scene", &cornell, "--layout", &l,
    ];
    let r = lpnn().args(eval).stdout(full()).output().unwrap();
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(1), "{err}");
    assert!(
        err.contains("No space left") && !err.contains("panicked"),
        "{err}"
    );
    // A reader that went away: the run ends quietly, with status 0.
    let mut child = lpnn()
        .args(eval)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let r = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(0), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    // Stderr on a full device: no panic (status 101), and not a success.
    let r = lpnn()
        .args(["bake", "--scene", "/nonexistent.glb"])
        .stderr(full())
        .output()
        .unwrap();
    assert_eq!(r.status.code(), Some(1));
}

#[cfg(unix)]
#[test]
fn inputs_that_are_not_regular_files_are_refused_without_blocking() {
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("fifo");
    assert!(
        Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap()
            .success()
    );
    let f = s(&fifo);
    let cornell = s(&scene("cornell_box.glb"));
    let out = s(&dir.path().join("l.json"));
    for args in [
        vec!["bake", "--scene", &f, "--out", &out],
        vec!["bake", "--scene", &cornell, "--env", &f, "--out", &out],
        vec!["bake", "--scene", &cornell, "--model", &f, "--out", &out],
        vec!["eval", "--scene", &cornell, "--layout", &f],
        vec!["eval", "--scene", &cornell, "--layout", "/dev/zero"],
    ] {
        let r = run_for(lpnn().arg("-q").args(&args), 60);
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(
            !r.status.success() && err.contains("not a regular file"),
            "{args:?}: {err}"
        );
    }
    // A FIFO as an output with no reader is refused, not waited on.
    let mut a: Vec<&str> = SMALL.to_vec();
    a.extend(["--scene", &cornell, "--out", &f]);
    let r = run_for(lpnn().args(&a), 60);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        !r.status.success() && err.contains("no process reads"),
        "{err}"
    );
}

#[test]
fn values_that_start_with_a_minus_get_their_own_message() {
    let cornell = s(&scene("cornell_box.glb"));
    let dir = tempfile::tempdir().unwrap();
    let out = s(&dir.path().join("l.json"));
    // Refused before any work, so no small-bake settings are needed.
    let with = |more: &[&str]| {
        let mut a: Vec<String> = ["-q", "bake", "--method", "uniform"]
            .iter()
            .map(|x| x.to_string())
            .collect();
        a.extend([
            "--scene".into(),
            cornell.clone(),
            "--out".into(),
            out.clone(),
        ]);
        a.extend(more.iter().map(|x| x.to_string()));
        a
    };
    // A valid box with negative corners is taken as it is typed.
    let mut args = with(&["--bounds", "-1,0.2,-1,1,1.8,1"]);
    args.extend(SMALL[4..].iter().map(|x| x.to_string()));
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    let (ok, err) = run(&refs);
    assert!(ok, "{err}");
    for (value, want) in [
        (&["--sky", "-1,0,0"][..], "radiance cannot be negative"),
        (&["--seed", "-1"][..], "a seed is a whole number"),
        (&["--rt", "-0.5"][..], "R_t must be in [0, 1)"),
        (&["--bounds", "-1,0,0"][..], "expected 6 finite"),
        (
            &["--samples", "4294967295"][..],
            "4294967295 is not in 1..=1048576",
        ),
        (
            &["--ref-samples", "4294967295"][..],
            "4294967295 is not in 1..=1048576",
        ),
        (
            &["--bounces", "4294967295"][..],
            "a bake follows at most 64",
        ),
    ] {
        let args = with(value);
        let refs: Vec<&str> = args.iter().map(String::as_str).collect();
        refused(&refs, want);
    }
    refused(
        &[
            "-q",
            "bake",
            "--method",
            "greedy",
            "--max-error",
            "-1",
            "--scene",
            &cornell,
            "--out",
            &out,
        ],
        "give a positive percentage",
    );
    refused(
        &[
            "-q",
            "bake",
            "--spacing",
            "-1",
            "--scene",
            &cornell,
            "--out",
            &out,
        ],
        "spacing must be finite and positive, got -1",
    );
    refused(
        &["compare", "--rt", "-0.5,0.5", "--scene", &cornell],
        "R_t must be in [0, 1)",
    );
    refused(
        &[
            "-q",
            "bake",
            "--eps",
            "1099511627776",
            "--scene",
            &cornell,
            "--out",
            &out,
        ],
        "at most 1048576",
    );
}

#[test]
fn threads_past_the_cap_are_capped_and_said() {
    let cornell = s(&scene("cornell_box.glb"));
    let dir = tempfile::tempdir().unwrap();
    let out = s(&dir.path().join("l.json"));
    let mut a = vec!["--threads", "1024"];
    a.extend(SMALL);
    a.extend(["--scene", &cornell, "--out", &out]);
    let (ok, err) = run(&a);
    assert!(ok && err.contains("--threads 1024: using"), "{err}");
}

#[test]
fn eval_refuses_files_no_bake_could_have_written() {
    let dir = tempfile::tempdir().unwrap();
    let cornell = s(&scene("cornell_box.glb"));
    let cands = dir.path().join("c.json");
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
        .arg(&cornell)
        .arg("--out")
        .arg(&cands)
        .output()
        .unwrap();
    assert_ok(&r);
    let good = read_json(&cands);
    let bad = dir.path().join("bad.json");
    for (path, value, want) in [
        (&["lattice", "spacing"][..], json!(-1.0), "lattice.spacing"),
        (&["lattice", "spacing"][..], json!(1e300), "lattice.spacing"),
        (&["lattice", "dims"][..], json!([0, 0, 0]), "lattice.dims"),
        (
            &["settings", "samples"][..],
            json!(1_000_000_000u64),
            "settings.samples",
        ),
        (
            &["settings", "samples"][..],
            json!(4_294_967_296u64),
            "settings.samples",
        ),
    ] {
        let mut v = good.clone();
        v[path[0]][path[1]] = value;
        std::fs::write(&bad, serde_json::to_vec(&v).unwrap()).unwrap();
        refused(
            &["-q", "eval", "--scene", &cornell, "--layout", &s(&bad)],
            want,
        );
    }
}

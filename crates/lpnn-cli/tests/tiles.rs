//! Tiled bakes (#23): `lpnn tiles plan`, `bake`, `merge` and `status` on a shared scene. The
//! merged layout is the same, timings aside, whatever the order of the tiles, their retries
//! and the thread counts; bad plans, tiles and indices are refused by name, and nothing
//! already written is damaged.

mod common;

use common::{assert_ok, lpnn, read_json, scene};
use std::path::{Path, PathBuf};
use std::process::Output;

/// `lpnn -q tiles plan ARGS --scene SCENE --out OUT`.
fn plan_run(scene: &Path, args: &[&str], out: &Path) -> Output {
    lpnn()
        .args(["-q", "tiles", "plan"])
        .args(args)
        .arg("--scene")
        .arg(scene)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

/// A small plan of `scene`: 10 cells, 16 directions, 2 x 2 tiles across the ground.
fn plan(dir: &Path, scene: &Path, extra: &[&str]) -> PathBuf {
    let out = dir.join("plan.json");
    let mut args = vec!["--resolution", "10", "--samples", "16", "--eps", "32"];
    args.extend(["--rt", "0.7", "--tiles", "2,1,2"]);
    args.extend(extra);
    let r = plan_run(scene, &args, &out);
    assert_ok(&r);
    assert_eq!(
        String::from_utf8_lossy(&r.stdout).trim(),
        "4",
        "it prints the tiles"
    );
    out
}

fn tile(plan: &Path, dir: &Path, index: u32, extra: &[&str]) -> Output {
    lpnn()
        .args(["-q", "tiles", "bake", "--plan"])
        .arg(plan)
        .arg("--out-dir")
        .arg(dir)
        .args(["--index", &index.to_string()])
        .args(extra)
        .output()
        .unwrap()
}

fn merge(plan: &Path, dir: &Path, out: &Path, extra: &[&str]) -> Output {
    lpnn()
        .args(["-q", "tiles", "merge", "--plan"])
        .arg(plan)
        .arg("--in")
        .arg(dir)
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .unwrap()
}

/// What `tiles status` prints.
fn status(plan: &Path, dir: &Path) -> String {
    let r = lpnn()
        .args(["tiles", "status", "--plan"])
        .arg(plan)
        .arg("--in")
        .arg(dir)
        .output()
        .unwrap();
    assert_ok(&r);
    String::from_utf8_lossy(&r.stdout).into_owned()
}

fn err(r: &Output) -> String {
    assert!(!r.status.success(), "expected a failure");
    assert_ne!(r.status.code(), Some(101), "a panic");
    String::from_utf8_lossy(&r.stderr).into_owned()
}

/// A merged layout without what differs between two runs: its seconds and memory.
fn timeless(path: &Path) -> serde_json::Value {
    let mut v = read_json(path);
    let p = &mut v["provenance"];
    p["timings"] = serde_json::Value::Null;
    for t in p["method_details"]["tiles"]["tiles"]
        .as_array_mut()
        .unwrap()
    {
        t["timings"] = serde_json::Value::Null;
        t["peak_rss_bytes"] = serde_json::Value::Null;
    }
    v
}

#[test]
fn merged_layouts_do_not_depend_on_tile_order_retries_or_threads() {
    let d = tempfile::tempdir().unwrap();
    let plan = plan(d.path(), &scene("cornell_box.glb"), &[]);
    let (a, b) = (d.path().join("a"), d.path().join("b"));
    for i in 0..4 {
        assert_ok(&tile(&plan, &a, i, &["--threads", "2"]));
    }
    // Another order, one thread, a tile baked twice, one by its Slurm array index.
    for i in [3, 1, 0] {
        assert_ok(&tile(&plan, &b, i, &["--threads", "1"]));
    }
    assert_ok(&tile(&plan, &b, 1, &["--threads", "1", "--force"]));
    let slurm = lpnn()
        .args(["-q", "tiles", "bake", "--plan"])
        .arg(&plan)
        .arg("--out-dir")
        .arg(&b)
        .env_remove("JOB_COMPLETION_INDEX")
        .env("SLURM_ARRAY_TASK_ID", "2")
        .output()
        .unwrap();
    assert_ok(&slurm);
    // A finished tile again: a no-op, its file untouched.
    let before = std::fs::read(b.join("tile-00002.lpnn-tile")).unwrap();
    let again = tile(&plan, &b, 2, &[]);
    assert_ok(&again);
    assert!(String::from_utf8_lossy(&again.stderr).contains("already done"));
    assert_eq!(
        std::fs::read(b.join("tile-00002.lpnn-tile")).unwrap(),
        before
    );

    assert!(status(&plan, &b).contains("4 of 4 tiles done"));

    let (ma, mb) = (d.path().join("a.json"), d.path().join("b.glb"));
    assert_ok(&merge(&plan, &a, &ma, &["--eval"]));
    assert_ok(&merge(&plan, &b, &mb, &["--eval", "--threads", "1"]));
    let mb_json = d.path().join("b.json");
    assert_ok(&merge(&plan, &b, &mb_json, &["--eval"]));
    assert_eq!(timeless(&ma), timeless(&mb_json));
    // The binary layout holds the same.
    let mut from_glb = lpnn_bake::io::read_layout(&mb).unwrap();
    let mut from_json = lpnn_bake::io::read_layout(&ma).unwrap();
    from_glb.provenance.timings = Default::default();
    from_json.provenance.timings = Default::default();
    assert_eq!(from_glb.probes, from_json.probes);
    assert_eq!(from_glb.tetrahedra, from_json.tetrahedra);

    // The merged layout: the core counts add up to the single bake's, the probes are the
    // single bake's count (the polish ranks its removals, so the merge shares the world's
    // count), each tile's probes in its core, the error measured.
    let v = read_json(&ma);
    let p = &v["provenance"];
    let single = d.path().join("single.json");
    let r = lpnn()
        .args([
            "-q",
            "bake",
            "--resolution",
            "10",
            "--samples",
            "16",
            "--eps",
            "32",
        ])
        .args(["--rt", "0.7", "--out"])
        .arg(&single)
        .arg("--scene")
        .arg(scene("cornell_box.glb"))
        .output()
        .unwrap();
    assert_ok(&r);
    let s = read_json(&single);
    assert_eq!(p["candidates"], s["provenance"]["candidates"]);
    assert_eq!(p["free_candidates"], s["provenance"]["free_candidates"]);
    let (n, want) = (
        v["probes"].as_array().unwrap().len() as f64,
        s["probes"].as_array().unwrap().len() as f64,
    );
    assert_eq!(n, want, "probes merged against single");
    assert_eq!(p["method_details"]["tiles"]["shared_count"], true);
    let tiles = p["method_details"]["tiles"]["tiles"].as_array().unwrap();
    assert_eq!(tiles.len(), 4);
    let sum = |k: &str| tiles.iter().map(|t| t[k].as_u64().unwrap()).sum::<u64>() as f64;
    assert_eq!(sum("probes"), n);
    // Each tile's own count adds up to about the world's; each offered more.
    assert!((sum("probes_at_target") / want - 1.0).abs() < 0.1);
    assert!(
        tiles
            .iter()
            .all(|t| t["probes_offered"].as_u64() > t["probes_at_target"].as_u64())
    );
    // Same EPs as the single bake: the same noise floor.
    assert_eq!(
        p["metrics"]["noise_floor"],
        s["provenance"]["metrics"]["noise_floor"]
    );
    let display = |v: &serde_json::Value| {
        v["provenance"]["metrics"]["layout"]["display_percent"]
            .as_f64()
            .unwrap()
    };
    assert!(
        display(&v) < 1.25 * display(&s),
        "{} vs {}",
        display(&v),
        display(&s)
    );
}

#[test]
fn bad_plans_tiles_and_indices_are_refused_and_nothing_written_is_damaged() {
    let d = tempfile::tempdir().unwrap();
    // A scene of its own, to change later.
    let glb = d.path().join("level.glb");
    std::fs::copy(scene("cornell_box.glb"), &glb).unwrap();
    let plan = plan(d.path(), &glb, &[]);
    let t = d.path().join("t");

    // Merge before any tile: every missing tile listed.
    let e = err(&merge(&plan, &t, &d.path().join("m.json"), &[]));
    assert!(e.contains("tiles 0, 1, 2, 3 missing"), "{e}");
    // An index out of range, and none at all.
    let e = err(&tile(&plan, &t, 9, &[]));
    assert!(
        e.contains("tile 9 is not in the plan: its tiles are 0 to 3"),
        "{e}"
    );
    let none = lpnn()
        .args(["-q", "tiles", "bake", "--plan"])
        .arg(&plan)
        .arg("--out-dir")
        .arg(&t)
        .env_remove("JOB_COMPLETION_INDEX")
        .env_remove("SLURM_ARRAY_TASK_ID")
        .output()
        .unwrap();
    let e = err(&none);
    for name in ["--index", "JOB_COMPLETION_INDEX", "SLURM_ARRAY_TASK_ID"] {
        assert!(e.contains(name), "{e}");
    }
    let bad = lpnn()
        .args(["-q", "tiles", "bake", "--plan"])
        .arg(&plan)
        .arg("--out-dir")
        .arg(&t)
        .env("JOB_COMPLETION_INDEX", "two")
        .output()
        .unwrap();
    assert!(err(&bad).contains("JOB_COMPLETION_INDEX=\"two\" is not a tile index"));
    // A budget cannot be split before the candidates are known; more tiles than cells.
    let p2 = d.path().join("p2.json");
    let r = plan_run(&glb, &["--budget", "40", "--tiles", "2,1,2"], &p2);
    assert!(err(&r).contains("give --rt or --max-error"));
    let r = plan_run(&glb, &["--resolution", "4", "--tiles", "9,1,1"], &p2);
    assert!(err(&r).contains("9 tiles along x"));

    for i in 0..4 {
        assert_ok(&tile(&plan, &t, i, &[]));
    }
    let tile0 = t.join("tile-00000.lpnn-tile");
    let good = std::fs::read(&tile0).unwrap();

    // Another task holds tile 0's lock: refused, the file untouched.
    let lock = std::fs::OpenOptions::new()
        .write(true)
        .open(t.join(".tile-00000.lock"))
        .unwrap();
    lock.lock().unwrap();
    let e = err(&tile(&plan, &t, 0, &["--force"]));
    assert!(e.contains("tile 0 is being baked by another task"), "{e}");
    drop(lock);
    // A tile with no file yet whose lock a task holds is running.
    let u = d.path().join("u");
    std::fs::create_dir_all(&u).unwrap();
    let running = std::fs::File::create(u.join(".tile-00001.lock")).unwrap();
    running.lock().unwrap();
    let s = status(&plan, &u);
    assert!(
        s.contains("tile     1  running") && s.contains("tile     0  missing"),
        "{s}"
    );
    drop(running);
    assert_eq!(std::fs::read(&tile0).unwrap(), good);

    // A full disk (a file-size limit) while a tile is written: an error naming the file,
    // the old file whole, no temporary left.
    let full = std::process::Command::new("bash")
        .args(["-c", "ulimit -f 2; trap '' XFSZ; exec \"$@\"", "bash"])
        .arg(env!("CARGO_BIN_EXE_lpnn"))
        .args(["-q", "tiles", "bake", "--force", "--index", "0", "--plan"])
        .arg(&plan)
        .arg("--out-dir")
        .arg(&t)
        .output()
        .unwrap();
    let e = err(&full);
    assert!(e.contains("tile-00000.lpnn-tile: cannot write"), "{e}");
    assert_eq!(std::fs::read(&tile0).unwrap(), good);
    let names: Vec<String> = std::fs::read_dir(&t)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(!names.iter().any(|n| n.ends_with(".tmp")), "{names:?}");

    // A cut tile, and a tile of another plan: merge names both; status too.
    let tile1 = t.join("tile-00001.lpnn-tile");
    let b1 = std::fs::read(&tile1).unwrap();
    std::fs::write(&tile1, &b1[..b1.len() - 10]).unwrap();
    let other = plan_in(d.path(), &glb, &["--seed", "7"]);
    let o = d.path().join("o");
    assert_ok(&tile(&other, &o, 2, &[]));
    std::fs::copy(
        o.join("tile-00002.lpnn-tile"),
        t.join("tile-00002.lpnn-tile"),
    )
    .unwrap();
    let out = d.path().join("m.json");
    std::fs::write(&out, b"keep").unwrap();
    let e = err(&merge(&plan, &t, &out, &[]));
    assert!(e.contains("tile 1:") && e.contains("cut short"), "{e}");
    assert!(
        e.contains("tile 2:") && e.contains("of another plan"),
        "{e}"
    );
    assert_eq!(std::fs::read(&out).unwrap(), b"keep", "the output is kept");
    let s = status(&plan, &t);
    assert!(
        s.contains("2 of 4 tiles done") && s.contains("stale"),
        "{s}"
    );
    // Baking them again (no --force needed: they are not done) mends the folder.
    assert_ok(&tile(&plan, &t, 1, &[]));
    assert_ok(&tile(&plan, &t, 2, &[]));
    assert_ok(&merge(&plan, &t, &out, &[]));

    // An edited plan, a plan of another lpnn version, a changed scene.
    let mut v = read_json(&plan);
    v["bake"]["scene"]["seed"] = 5.into();
    let edited = d.path().join("edited.json");
    std::fs::write(&edited, serde_json::to_vec(&v).unwrap()).unwrap();
    let e = err(&tile(&edited, &t, 0, &["--force"]));
    assert!(e.contains("edited or damaged"), "{e}");
    v["lpnn"] = "0.0.1".into();
    std::fs::write(&edited, serde_json::to_vec(&v).unwrap()).unwrap();
    let e = err(&tile(&edited, &t, 0, &["--force"]));
    assert!(e.contains("planned by lpnn 0.0.1"), "{e}");
    let mut bytes = std::fs::read(&glb).unwrap();
    bytes.extend_from_slice(b"    ");
    std::fs::write(&glb, bytes).unwrap();
    let e = err(&tile(&plan, &t, 0, &["--force"]));
    assert!(e.contains("level.glb: changed since the plan"), "{e}");
    assert_eq!(std::fs::read(&tile0).unwrap(), good);
}

/// A plan in a folder of its own under `dir`.
fn plan_in(dir: &Path, scene: &Path, extra: &[&str]) -> PathBuf {
    let sub = dir.join(format!("plan{}", extra.join("").replace('-', "")));
    std::fs::create_dir_all(&sub).unwrap();
    plan(&sub, scene, extra)
}

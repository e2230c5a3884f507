//! The crates' cargo features: `lpnn-bake` without its default `gpu` feature is a CPU-only
//! library that pulls in none of wgpu's crates (nor onnxruntime's), and builds.

use std::path::Path;
use std::process::Command;

fn cargo(args: &[&str]) -> (bool, String) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let out = Command::new(env!("CARGO"))
        .args(args)
        .current_dir(&root)
        .output()
        .unwrap();
    let text =
        String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr);
    (out.status.success(), text)
}

#[test]
fn lpnn_bake_without_default_features_has_no_gpu_or_onnxruntime_crate_and_builds() {
    let (ok, tree) = cargo(&[
        "tree",
        "-p",
        "lpnn-bake",
        "--no-default-features",
        "-e",
        "normal",
        "--prefix",
        "none",
        "--locked",
        "--offline",
    ]);
    assert!(ok, "{tree}");
    let names: Vec<&str> = tree
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .collect();
    assert!(names.contains(&"obvhs"), "{tree}");
    for banned in ["wgpu", "wgpu-core", "wgpu-hal", "naga", "ort", "ort-sys"] {
        assert!(!names.contains(&banned), "{banned} in:\n{tree}");
    }
    // With the default features the GPU is there (the check above is not vacuous).
    let (ok, full) = cargo(&[
        "tree",
        "-p",
        "lpnn-bake",
        "-e",
        "normal",
        "--prefix",
        "none",
        "--locked",
        "--offline",
    ]);
    assert!(ok && full.lines().any(|l| l.starts_with("wgpu ")), "{full}");
    let (ok, log) = cargo(&[
        "check",
        "-p",
        "lpnn-bake",
        "--no-default-features",
        "--locked",
        "--offline",
        "--quiet",
    ]);
    assert!(ok, "{log}");
}

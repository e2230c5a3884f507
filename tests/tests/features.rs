//! The crates' cargo features: `lpnn-bake` without its default features `gpu` and `learned` is
//! a CPU-only library that pulls in none of wgpu's crates nor onnxruntime's, and builds.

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
    // The normal dependencies of lpnn-bake, one crate name a line.
    let tree = |features: &[&str]| {
        let mut args = vec![
            "tree",
            "-p",
            "lpnn-bake",
            "-e",
            "normal",
            "--prefix",
            "none",
        ];
        args.extend(features);
        args.extend(["--locked", "--offline"]);
        let (ok, text) = cargo(&args);
        assert!(ok, "{text}");
        text
    };
    let names = |text: &str| -> Vec<String> {
        text.lines()
            .filter_map(|l| l.split_whitespace().next())
            .map(str::to_string)
            .collect()
    };
    let cpu = tree(&["--no-default-features"]);
    let cpu_names = names(&cpu);
    assert!(cpu_names.iter().any(|n| n == "obvhs"), "{cpu}");
    for banned in ["wgpu", "wgpu-core", "wgpu-hal", "naga", "ort", "ort-sys"] {
        assert!(
            !cpu_names.iter().any(|n| n == banned),
            "{banned} in:\n{cpu}"
        );
    }
    // With the default features the GPU and the learned scorer are there (the check above is
    // not vacuous).
    let full = tree(&[]);
    for wanted in ["wgpu", "ort", "lpnn-score"] {
        assert!(
            names(&full).iter().any(|n| n == wanted),
            "{wanted} not in:\n{full}"
        );
    }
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

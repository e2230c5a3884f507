//! What the binary's test files share: running `lpnn`, reading what it wrote, the shared scenes.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

pub fn lpnn() -> Command {
    Command::new(env!("CARGO_BIN_EXE_lpnn"))
}

/// Asserts that a run succeeded, with its stderr when it did not.
pub fn assert_ok(r: &Output) {
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
}

/// A JSON file the binary wrote.
pub fn read_json(path: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

/// A scene of `../shared/scenes`.
pub fn scene(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/scenes")
        .join(name)
}

/// The Khronos glTF Validator's verdict on each of `files` (scripts/gltf_validate.mjs, one
/// run for all): no error and no warning.
pub fn validate_gltf(files: &[PathBuf]) {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    assert!(
        root.join(".tools/gltf-validator/node_modules/gltf-validator")
            .is_dir(),
        "the glTF Validator is not installed: run scripts/setup.sh"
    );
    let r = Command::new("node")
        .arg(root.join("scripts/gltf_validate.mjs"))
        .args(files)
        .output()
        .expect("node (scripts/setup.sh installs it)");
    let out = String::from_utf8_lossy(&r.stdout);
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(
        lines.len(),
        files.len(),
        "one verdict per file: {out} {}",
        String::from_utf8_lossy(&r.stderr)
    );
    for line in lines {
        let v: serde_json::Value =
            serde_json::from_str(line).unwrap_or_else(|e| panic!("{e}: {line}"));
        assert_eq!(v["errors"], 0, "{v}");
        assert_eq!(v["warnings"], 0, "{v}");
    }
    assert!(r.status.success(), "{out}");
}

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

/// The Khronos glTF Validator's verdict on `file` (scripts/gltf_validate.mjs): no error and
/// no warning.
pub fn validate_gltf(file: &Path) {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    assert!(
        root.join(".tools/gltf-validator/node_modules/gltf-validator")
            .is_dir(),
        "the glTF Validator is not installed: run scripts/setup.sh"
    );
    let r = std::process::Command::new("node")
        .arg(root.join("scripts/gltf_validate.mjs"))
        .arg(file)
        .output()
        .expect("node (scripts/setup.sh installs it)");
    let line = String::from_utf8_lossy(&r.stdout);
    let v: serde_json::Value = serde_json::from_str(line.trim()).unwrap_or_else(|e| {
        panic!(
            "{}: {e}: {line} {}",
            file.display(),
            String::from_utf8_lossy(&r.stderr)
        )
    });
    assert_eq!(v["errors"], 0, "{}: {v}", file.display());
    assert_eq!(v["warnings"], 0, "{}: {v}", file.display());
    assert!(r.status.success(), "{}: {v}", file.display());
}

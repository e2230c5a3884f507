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

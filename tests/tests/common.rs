#![allow(dead_code)]
//! Helpers shared by the end-to-end tests.

use std::path::{Path, PathBuf};

/// `../shared/scenes/NAME`, relative to the workspace root.
pub fn shared_scene(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/scenes")
        .join(name)
}

/// Writes a generated scene into `dir` and returns its path.
pub fn write(dir: &Path, name: &str, g: &lpnn_tests::Gltf) -> PathBuf {
    let p = dir.join(name);
    g.write(&p).expect("write scene");
    p
}

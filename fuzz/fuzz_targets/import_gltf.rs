//! Any bytes as a glTF or GLB file: an import error or a scene, never a panic or a hang.
#![no_main]

use libfuzzer_sys::fuzz_target;
use lpnn_bake::scene::import::{ImportOptions, load_slice};

fuzz_target!(|data: &[u8]| {
    // The folder of a file that does not exist: relative URIs find nothing.
    let _ = load_slice(
        data,
        "/nonexistent/fuzz.glb".as_ref(),
        ImportOptions::default(),
    );
});

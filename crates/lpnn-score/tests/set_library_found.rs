//! A library chosen from code is the one loaded (its own process: the choice is process-wide).

use lpnn_score::runtime::{candidates, set_library};
use lpnn_score::{BUILTIN_MODEL, Model};
use std::path::Path;

#[test]
fn the_chosen_library_scores() {
    // Where scripts/setup.sh puts it; a program would name its own copy.
    let lib =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../.tools/onnxruntime/libonnxruntime.so");
    set_library(&lib).unwrap();
    assert_eq!(candidates(), vec![lib.clone()]);
    let m = Model::from_bytes(BUILTIN_MODEL, "built in", 1).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(m.info.feature_layout, "lpnn-unity-30 v1");
}

//! Pointing the scorer at onnxruntime's library from code (its own process: the choice is
//! process-wide).

use lpnn_score::runtime::{candidates, environment, set_library};
use lpnn_score::{BUILTIN_MODEL, Model};
use std::path::Path;

#[test]
fn a_chosen_library_is_the_only_one_looked_at() {
    let p = Path::new("/nonexistent/lib/libonnxruntime.so");
    set_library(p).unwrap();
    assert_eq!(candidates(), vec![p.to_path_buf()]);
    let e = environment().unwrap_err();
    assert_eq!(e.tried, vec![p.to_path_buf()]);
    // A model then fails with that reason, naming the path.
    let m = Model::from_bytes(BUILTIN_MODEL, "built in", 1)
        .err()
        .unwrap()
        .to_string();
    assert!(m.contains("/nonexistent/lib/libonnxruntime.so"), "{m}");
    // The choice is made once.
    let again = set_library(Path::new("/elsewhere/libonnxruntime.so")).unwrap_err();
    assert!(again.detail.contains("already"), "{again}");
}

//! Any bytes as a layout file (JSON or binary glTF): an error or a layout whose tetrahedra are checked, never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use lpnn_core::layout::Layout;

fuzz_target!(|data: &[u8]| {
    if let Ok(l) = Layout::read(data) {
        let _ = l.check_tetrahedra();
        let _ = l.sh();
    }
});

//! Any bytes as the file given to `lpnn eval` (a layout or a candidates file): an error, or
//! probes whose interpolation at fixed evaluation points gives finite figures; never a panic.
#![no_main]

#[path = "eval_probes_check.rs"]
mod eval_probes_check;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    eval_probes_check::check(data);
});

//! Standard output and standard error that never panic.
//!
//! `println!` and `eprintln!` panic when the stream fails. Here a closed pipe on stdout (`lpnn
//! eval ... | head -1`) ends the run quietly with status 0, as ripgrep does, and any other
//! failure of stdout (`> /dev/full`) ends it with status 1 and the reason on stderr. Stderr has
//! nowhere to report its own failure: a failed write there is remembered and turns the exit
//! status into 1 ([`stderr_failed`]).

use std::io::Write;
use std::sync::atomic::{AtomicBool, Ordering};

/// Whether a write to stderr failed (for the exit status).
static STDERR_FAILED: AtomicBool = AtomicBool::new(false);

/// Writes `text` to stdout and flushes it. A closed pipe exits the process with status 0; any
/// other failure with status 1, saying why.
pub fn out(text: &str) {
    let mut o = std::io::stdout().lock();
    match o.write_all(text.as_bytes()).and_then(|()| o.flush()) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => std::process::exit(0),
        Err(e) => {
            err(&format!("Error: standard output: cannot write: {e}\n"));
            std::process::exit(1)
        }
    }
}

/// Writes `text` to stderr; a failure is remembered for the exit status ([`stderr_failed`]).
pub fn err(text: &str) {
    let mut e = std::io::stderr().lock();
    if e.write_all(text.as_bytes())
        .and_then(|()| e.flush())
        .is_err()
    {
        STDERR_FAILED.store(true, Ordering::Relaxed);
    }
}

/// Whether any write to stderr failed.
pub fn stderr_failed() -> bool {
    STDERR_FAILED.load(Ordering::Relaxed)
}

/// `println!` to stdout through [`out`].
#[macro_export]
macro_rules! outln {
    ($($t:tt)*) => {
        $crate::streams::out(&format!("{}\n", format_args!($($t)*)))
    };
}

/// `eprintln!` to stderr through [`err`].
#[macro_export]
macro_rules! errln {
    ($($t:tt)*) => {
        $crate::streams::err(&format!("{}\n", format_args!($($t)*)))
    };
}

//! Standard output and error that never panic (`println!` does when the stream fails): a
//! closed pipe on stdout (`lpnn eval ... | head -1`) ends the run quietly with status 0, as
//! ripgrep does; any other stdout failure (`> /dev/full`) ends it with status 1 and the reason.
//! A failed write to stderr is remembered and turns the exit status into 1.

use std::io::Write;
use std::sync::atomic::{AtomicBool, Ordering};

static STDERR_FAILED: AtomicBool = AtomicBool::new(false);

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

pub fn err(text: &str) {
    let mut e = std::io::stderr().lock();
    if e.write_all(text.as_bytes())
        .and_then(|()| e.flush())
        .is_err()
    {
        STDERR_FAILED.store(true, Ordering::Relaxed);
    }
}

pub fn stderr_failed() -> bool {
    STDERR_FAILED.load(Ordering::Relaxed)
}

macro_rules! outln {
    ($($t:tt)*) => { $crate::streams::out(&format!("{}\n", format_args!($($t)*))) };
}

macro_rules! errln {
    ($($t:tt)*) => { $crate::streams::err(&format!("{}\n", format_args!($($t)*))) };
}

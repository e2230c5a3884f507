//! Progress and cancellation, the one way every stage reports: the caller implements
//! [`Observer`] (the `lpnn` binary draws indicatif bars with it; a level editor would feed its
//! own status bar) and may hold a [`Cancel`] token; stages receive both in a [`Progress`].
//!
//! ```
//! use lpnn_core::progress::{Cancel, Observer, Progress};
//! use std::sync::atomic::{AtomicU64, Ordering};
//!
//! struct Count(AtomicU64);
//! impl Observer for Count {
//!     fn advance(&self, _stage: &str, n: u64) {
//!         self.0.fetch_add(n, Ordering::Relaxed);
//!     }
//! }
//! let seen = Count(AtomicU64::new(0));
//! let cancel = Cancel::new();
//! let progress = Progress::new(&seen).with_cancel(&cancel);
//! let stage = progress.start("radiance", Some(10));
//! stage.tick(4);
//! drop(stage); // the observer hears `finish`
//! assert_eq!(seen.0.load(Ordering::Relaxed), 4);
//! cancel.cancel();
//! assert!(progress.check().is_err());
//! ```

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// What a run tells its caller as it goes. Every method has a default that does nothing, and
/// any of them may be called from any thread.
pub trait Observer: Sync {
    /// A stage begins: `total` steps, or `None` where its length is unknown (an import, a
    /// BVH build).
    fn start(&self, _stage: &str, _total: Option<u64>) {}
    /// `n` more steps of `stage` are done.
    fn advance(&self, _stage: &str, _n: u64) {}
    /// `stage` has ended (finished, failed or cancelled).
    fn finish(&self, _stage: &str) {}
    /// Something the caller should know that does not stop the run (a scene whose scale is
    /// not a level's in metres, a GPU that failed and left the bake to the CPU).
    fn warning(&self, _text: &str) {}
}

/// The observer that hears nothing.
#[derive(Clone, Copy, Debug, Default)]
pub struct Silent;

impl Observer for Silent {}

/// A token the caller sets to stop a run: stages look at it between their batches and return
/// [`Cancelled`]; what they had done is dropped, and nothing is written.
#[derive(Clone, Debug, Default)]
pub struct Cancel(Arc<AtomicBool>);

impl Cancel {
    pub fn new() -> Cancel {
        Cancel::default()
    }

    /// Asks every run holding a clone of this token to stop.
    pub fn cancel(&self) {
        self.0.store(true, Ordering::Relaxed);
    }

    pub fn is_cancelled(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
}

/// The run was cancelled through its [`Cancel`] token.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("cancelled")]
pub struct Cancelled;

/// An observer and an optional cancellation token, handed to every stage.
#[derive(Clone, Copy)]
pub struct Progress<'a> {
    observer: &'a dyn Observer,
    cancel: Option<&'a Cancel>,
}

impl std::fmt::Debug for Progress<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Progress")
            .field("cancelled", &self.cancelled())
            .finish_non_exhaustive()
    }
}

impl Default for Progress<'_> {
    fn default() -> Self {
        Progress::quiet()
    }
}

impl<'a> Progress<'a> {
    /// Reports to nobody and is never cancelled.
    pub fn quiet() -> Progress<'static> {
        Progress {
            observer: &Silent,
            cancel: None,
        }
    }

    pub fn new(observer: &'a dyn Observer) -> Progress<'a> {
        Progress {
            observer,
            cancel: None,
        }
    }

    pub fn with_cancel(self, cancel: &'a Cancel) -> Progress<'a> {
        Progress {
            cancel: Some(cancel),
            ..self
        }
    }

    pub fn observer(&self) -> &'a dyn Observer {
        self.observer
    }

    /// A stage of `total` steps (or of unknown length) begins; it finishes when the returned
    /// [`Stage`] is dropped.
    pub fn start(&self, stage: &'a str, total: Option<u64>) -> Stage<'a> {
        self.observer.start(stage, total);
        Stage {
            observer: self.observer,
            name: stage,
        }
    }

    pub fn warning(&self, text: &str) {
        self.observer.warning(text);
    }

    pub fn cancelled(&self) -> bool {
        self.cancel.is_some_and(Cancel::is_cancelled)
    }

    /// `Err(Cancelled)` once the token is set.
    pub fn check(&self) -> Result<(), Cancelled> {
        if self.cancelled() {
            Err(Cancelled)
        } else {
            Ok(())
        }
    }
}

/// A stage under way: ticks go to the observer, and dropping it says the stage ended.
pub struct Stage<'a> {
    observer: &'a dyn Observer,
    name: &'a str,
}

impl Stage<'_> {
    /// `n` more steps done (from any thread).
    pub fn tick(&self, n: u64) {
        self.observer.advance(self.name, n);
    }
}

impl Drop for Stage<'_> {
    fn drop(&mut self) {
        self.observer.finish(self.name);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Mutex;

    #[derive(Default)]
    struct Log(Mutex<Vec<String>>);
    impl Observer for Log {
        fn start(&self, s: &str, t: Option<u64>) {
            self.0.lock().unwrap().push(format!("start {s} {t:?}"));
        }
        fn advance(&self, s: &str, n: u64) {
            self.0.lock().unwrap().push(format!("{s} +{n}"));
        }
        fn finish(&self, s: &str) {
            self.0.lock().unwrap().push(format!("finish {s}"));
        }
    }

    #[test]
    fn a_stage_starts_ticks_and_finishes_once() {
        let log = Log::default();
        let p = Progress::new(&log);
        {
            let s = p.start("bvh", None);
            s.tick(2);
            s.tick(3);
        }
        assert_eq!(
            *log.0.lock().unwrap(),
            ["start bvh None", "bvh +2", "bvh +3", "finish bvh"]
        );
        assert!(p.check().is_ok());
    }

    #[test]
    fn a_clone_of_the_token_cancels_the_run() {
        let c = Cancel::new();
        let p = Progress::quiet().with_cancel(&c);
        assert!(!p.cancelled());
        c.clone().cancel();
        assert_eq!(p.check(), Err(Cancelled));
        assert!(Progress::quiet().check().is_ok());
    }
}

//! The binary's [`Observer`]: an indicatif bar per stage on stderr (a spinner where the length
//! is unknown) and warnings as they come; `--quiet` hides the bars, not the warnings.

use indicatif::{ProgressBar, ProgressStyle};
use lpnn_core::progress::Observer;
use std::collections::HashMap;
use std::sync::Mutex;

pub struct Bars(pub bool, pub Mutex<HashMap<String, ProgressBar>>);

impl Bars {
    fn bars(&self) -> std::sync::MutexGuard<'_, HashMap<String, ProgressBar>> {
        self.1.lock().unwrap_or_else(|e| e.into_inner())
    }
}

impl Observer for Bars {
    fn start(&self, stage: &str, total: Option<u64>) {
        let (bar, template) = match total {
            _ if !self.0 => return,
            Some(n) => (
                ProgressBar::new(n),
                "{prefix:>10} [{elapsed_precise}] {wide_bar} {pos}/{len} ({eta})",
            ),
            None => (
                ProgressBar::new_spinner(),
                "{prefix:>10} [{elapsed_precise}] {spinner}",
            ),
        };
        ProgressStyle::with_template(template)
            .map(|s| bar.set_style(s))
            .ok();
        bar.set_prefix(stage.to_string());
        if total.is_none() {
            bar.enable_steady_tick(std::time::Duration::from_millis(200));
        }
        self.bars().insert(stage.into(), bar);
    }

    fn advance(&self, stage: &str, n: u64) {
        self.bars().get(stage).inspect(|b| b.inc(n));
    }

    fn finish(&self, stage: &str) {
        self.bars().remove(stage).inspect(|b| b.finish_and_clear());
    }

    fn warning(&self, text: &str) {
        errln!("warning: {text}");
    }
}

//! The binary's [`Observer`]: an indicatif bar per stage on stderr (a spinner where the
//! length is unknown), warnings printed as they come; `--quiet` hides the bars, not the
//! warnings.

use indicatif::{ProgressBar, ProgressStyle};
use lpnn_core::progress::Observer;
use std::collections::HashMap;
use std::sync::Mutex;

pub struct Bars {
    shown: bool,
    bars: Mutex<HashMap<String, ProgressBar>>,
}

impl Bars {
    pub fn new(shown: bool) -> Bars {
        Bars {
            shown,
            bars: Mutex::new(HashMap::new()),
        }
    }

    fn with(&self, stage: &str, f: impl FnOnce(&ProgressBar)) {
        if let Some(b) = self
            .bars
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .get(stage)
        {
            f(b);
        }
    }
}

impl Observer for Bars {
    fn start(&self, stage: &str, total: Option<u64>) {
        if !self.shown {
            return;
        }
        let (bar, template) = match total {
            Some(n) => (
                ProgressBar::new(n),
                "{prefix:>10} [{elapsed_precise}] {wide_bar} {pos}/{len} ({eta})",
            ),
            None => (
                ProgressBar::new_spinner(),
                "{prefix:>10} [{elapsed_precise}] {spinner}",
            ),
        };
        if let Ok(style) = ProgressStyle::with_template(template) {
            bar.set_style(style);
        }
        bar.set_prefix(stage.to_string());
        if total.is_none() {
            bar.enable_steady_tick(std::time::Duration::from_millis(200));
        }
        self.bars
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .insert(stage.to_string(), bar);
    }

    fn advance(&self, stage: &str, n: u64) {
        self.with(stage, |b| b.inc(n));
    }

    fn finish(&self, stage: &str) {
        if let Some(b) = self
            .bars
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .remove(stage)
        {
            b.finish_and_clear();
        }
    }

    fn warning(&self, text: &str) {
        crate::errln!("warning: {text}");
    }
}

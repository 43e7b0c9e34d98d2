//! Terminal progress bars (indicatif) behind the library's `Progress` trait.

use indicatif::{ProgressBar, ProgressStyle};
use thalweg::progress::Progress;

/// Shows phases as progress bars on stderr, and notes as `note:` lines.
pub struct Bar {
    enabled: bool,
    bar: Option<ProgressBar>,
}

impl Bar {
    /// A bar that draws only when `enabled` (notes are always printed).
    pub fn new(enabled: bool) -> Self {
        Self { enabled, bar: None }
    }
}

impl Progress for Bar {
    fn start(&mut self, phase: &str, total: u64) {
        self.finish();
        if !self.enabled {
            return;
        }
        let bar = if total > 0 {
            ProgressBar::new(total).with_style(
                ProgressStyle::with_template("{msg:>24} [{bar:40}] {pos}/{len} ({elapsed})")
                    .expect("static template")
                    .progress_chars("=> "),
            )
        } else {
            ProgressBar::new_spinner().with_style(
                ProgressStyle::with_template("{msg:>24} {spinner} {pos} ({elapsed})")
                    .expect("static template"),
            )
        };
        bar.set_message(phase.to_string());
        self.bar = Some(bar);
    }

    fn advance(&mut self, n: u64) {
        if let Some(b) = &self.bar {
            b.inc(n);
        }
    }

    fn finish(&mut self) {
        if let Some(b) = self.bar.take() {
            b.finish_and_clear();
        }
    }

    fn note(&mut self, message: &str) {
        match &self.bar {
            Some(b) => b.println(format!("note: {message}")),
            None => eprintln!("note: {message}"),
        }
    }
}

impl Drop for Bar {
    fn drop(&mut self) {
        self.finish();
    }
}

//! Progress display for the long phases of the tools. The pipelines report through the
//! [`PhaseProgress`] trait so tests run them silently; the CLI shows one indicatif bar per phase
//! (a spinner when the amount of work is unknown) on stderr, which indicatif leaves blank when
//! stderr is not a terminal.

use std::sync::Mutex;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};

/// Receives phase boundaries and progress within a phase.
pub trait PhaseProgress: Sync {
    /// A new phase starts (the previous one, if any, is finished).
    fn begin(&self, phase: &str, total: Option<u64>);
    /// `done` of `total` units of the current phase.
    fn update(&self, done: u64, total: u64);
    /// The current phase is finished.
    fn end(&self);
}

/// Reports nothing.
#[derive(Debug, Default)]
pub struct NoProgress;

impl PhaseProgress for NoProgress {
    fn begin(&self, _phase: &str, _total: Option<u64>) {}
    fn update(&self, _done: u64, _total: u64) {}
    fn end(&self) {}
}

/// One indicatif bar per phase on stderr; each finished phase leaves a line with its time.
#[derive(Debug, Default)]
pub struct Bars {
    current: Mutex<Option<(ProgressBar, String, Instant)>>,
}

impl Bars {
    pub fn new() -> Self {
        Self::default()
    }

    fn finish(slot: &mut Option<(ProgressBar, String, Instant)>) {
        if let Some((bar, phase, started)) = slot.take() {
            let secs = started.elapsed().as_secs_f64();
            bar.set_style(done_style());
            bar.finish_with_message(format!("{phase}: {secs:.1} s"));
            tracing::debug!(phase, secs, "phase finished");
        }
    }
}

fn done_style() -> ProgressStyle {
    ProgressStyle::with_template("  {msg}").unwrap_or_else(|_| ProgressStyle::default_spinner())
}

impl PhaseProgress for Bars {
    fn begin(&self, phase: &str, total: Option<u64>) {
        let Ok(mut slot) = self.current.lock() else {
            return;
        };
        Self::finish(&mut slot);
        let bar = match total {
            Some(total) => {
                let bar = ProgressBar::new(total);
                let style = ProgressStyle::with_template(
                    "{spinner} {msg:<24} [{bar:30}] {percent:>3}% {human_pos}/{human_len} \
                     {per_sec} {elapsed_precise} eta {eta}",
                )
                .map(|s| s.progress_chars("=> "))
                .unwrap_or_else(|_| ProgressStyle::default_bar());
                bar.set_style(style);
                bar
            }
            None => {
                let bar = ProgressBar::new_spinner();
                let style = ProgressStyle::with_template("{spinner} {msg:<20} {elapsed_precise}")
                    .unwrap_or_else(|_| ProgressStyle::default_spinner());
                bar.set_style(style);
                bar
            }
        };
        bar.set_message(phase.to_string());
        bar.enable_steady_tick(Duration::from_millis(120));
        *slot = Some((bar, phase.to_string(), Instant::now()));
    }

    fn update(&self, done: u64, total: u64) {
        if let Ok(slot) = self.current.lock()
            && let Some((bar, _, _)) = slot.as_ref()
        {
            if bar.length() != Some(total) {
                bar.set_length(total);
            }
            bar.set_position(done);
        }
    }

    fn end(&self) {
        if let Ok(mut slot) = self.current.lock() {
            Self::finish(&mut slot);
        }
    }
}

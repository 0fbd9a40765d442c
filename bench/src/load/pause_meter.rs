//! A pause meter for `load` (in the manner of a hiccup meter): one plain thread, outside the
//! async runtime, that sleeps [`TICK`] at a time and records how late each wake-up is. It does
//! almost no work, so when it is late the whole machine was not running it: a virtual machine
//! paused by its host, or every core busy. Those pauses stall the server and the sessions
//! alike, and they bound from below what any latency figure measured on the machine can be.
//! The thread keeps its core from idling deeply while it runs; that is the price of looking.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use serde::Serialize;

const TICK: Duration = Duration::from_millis(1);

#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct PauseReport {
    /// Wake-ups measured.
    pub pause_meter_ticks: usize,
    /// The latest wake-up, ms past its tick.
    pub pause_max_ms: f64,
    /// The 99th percentile of the wake-ups' lateness, ms.
    pub pause_p99_ms: f64,
    pub pauses_over_10_ms: usize,
    pub pauses_over_50_ms: usize,
}

/// Summarises the lateness of each wake-up, ms.
pub fn summarize(late_ms: &[f64]) -> PauseReport {
    let mut sorted = late_ms.to_vec();
    sorted.sort_by(f64::total_cmp);
    PauseReport {
        pause_meter_ticks: sorted.len(),
        pause_max_ms: sorted.last().copied().unwrap_or(0.0),
        pause_p99_ms: super::percentile(&sorted, 99.0),
        pauses_over_10_ms: sorted.iter().filter(|&&l| l > 10.0).count(),
        pauses_over_50_ms: sorted.iter().filter(|&&l| l > 50.0).count(),
    }
}

pub struct PauseMeter {
    stop: Arc<AtomicBool>,
    thread: JoinHandle<Vec<f64>>,
}

impl PauseMeter {
    pub fn start() -> std::io::Result<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = Arc::clone(&stop);
        let thread = std::thread::Builder::new()
            .name("pause-meter".into())
            .spawn(move || {
                let mut late_ms = Vec::new();
                while !flag.load(Ordering::Relaxed) {
                    let asleep = Instant::now();
                    std::thread::sleep(TICK);
                    let late = asleep.elapsed().saturating_sub(TICK);
                    late_ms.push(late.as_secs_f64() * 1e3);
                }
                late_ms
            })?;
        Ok(PauseMeter { stop, thread })
    }

    /// Stops the thread and summarises what it saw (nothing if it died).
    pub fn finish(self) -> PauseReport {
        self.stop.store(true, Ordering::Relaxed);
        self.thread
            .join()
            .map(|late| summarize(&late))
            .unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summarises_lateness_and_measures_while_running() {
        let mut late: Vec<f64> = vec![0.05; 98];
        late.extend([12.0, 80.0]);
        let r = summarize(&late);
        assert_eq!(r.pause_meter_ticks, 100);
        assert_eq!(
            (r.pause_max_ms, r.pauses_over_10_ms, r.pauses_over_50_ms),
            (80.0, 2, 1)
        );
        assert_eq!(r.pause_p99_ms, 12.0);
        assert_eq!(summarize(&[]), PauseReport::default());
        let meter = PauseMeter::start().unwrap();
        std::thread::sleep(Duration::from_millis(30));
        let seen = meter.finish();
        assert!(seen.pause_meter_ticks >= 1, "{seen:?}");
        assert!(seen.pause_max_ms >= 0.0);
    }
}

//! Telling a shared stall from a slow session in `load`'s latencies. When a whole process or
//! a virtual CPU pauses, every session's update in flight at that moment is late together;
//! when one session's update is expensive, it is late alone. So the send times are cut into
//! frame-long windows, and a window where at least half the updates sent took over
//! [`STALL_MS`] is a shared stall. The share of the slow updates (over [`SLOW_MS`], the
//! latency target) that were sent in such windows says which of the two made the tail.

use serde::Serialize;

/// An update this late counts towards the tail (the p99 target).
pub const SLOW_MS: f64 = 50.0;
/// An update this late counts towards a stall of its window.
pub const STALL_MS: f64 = 20.0;
/// Fewer updates than this in a window say nothing about the others.
const MIN_WINDOW_UPDATES: usize = 4;

/// One update: when its View was sent (seconds from the start) and how long it took.
#[derive(Clone, Copy, Debug)]
pub struct Sample {
    pub sent_s: f64,
    pub update_ms: f64,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct StallReport {
    /// Updates over [`SLOW_MS`].
    pub slow_updates: usize,
    /// Of those, the share sent in a shared-stall window (0 when there are none).
    pub slow_share_in_shared_stalls: f64,
    /// Windows where at least half the updates sent took over [`STALL_MS`].
    pub shared_stall_windows: usize,
    pub window_ms: f64,
}

/// Classifies `samples` with windows of `window_s` seconds (one frame interval).
pub fn analyse(samples: &[Sample], window_s: f64) -> StallReport {
    let mut report = StallReport {
        window_ms: window_s * 1e3,
        ..StallReport::default()
    };
    if samples.is_empty() || !(window_s > 0.0) {
        return report;
    }
    let window_of = |s: &Sample| (s.sent_s.max(0.0) / window_s) as usize;
    let windows = samples.iter().map(window_of).max().unwrap_or(0) + 1;
    // (updates sent, of them over STALL_MS) per window.
    let mut counts = vec![(0usize, 0usize); windows];
    for s in samples {
        let c = &mut counts[window_of(s)];
        c.0 += 1;
        c.1 += usize::from(s.update_ms > STALL_MS);
    }
    let stalled: Vec<bool> = counts
        .iter()
        .map(|&(n, late)| n >= MIN_WINDOW_UPDATES && 2 * late >= n)
        .collect();
    report.shared_stall_windows = stalled.iter().filter(|&&s| s).count();
    let slow: Vec<&Sample> = samples.iter().filter(|s| s.update_ms > SLOW_MS).collect();
    report.slow_updates = slow.len();
    if !slow.is_empty() {
        let shared = slow.iter().filter(|s| stalled[window_of(s)]).count();
        report.slow_share_in_shared_stalls = shared as f64 / slow.len() as f64;
    }
    report
}

#[cfg(test)]
mod tests {
    use super::*;

    fn samples(
        n_windows: usize,
        per_window: usize,
        ms: impl Fn(usize, usize) -> f64,
    ) -> Vec<Sample> {
        (0..n_windows)
            .flat_map(|w| {
                let ms = &ms;
                (0..per_window).map(move |i| Sample {
                    sent_s: (w as f64 + i as f64 / per_window as f64) * 0.1,
                    update_ms: ms(w, i),
                })
            })
            .collect()
    }

    #[test]
    fn a_pause_of_everyone_is_a_shared_stall() {
        // Window 3: every session waits 120 ms.
        let s = samples(10, 20, |w, _| if w == 3 { 120.0 } else { 1.0 });
        let r = analyse(&s, 0.1);
        assert_eq!((r.slow_updates, r.shared_stall_windows), (20, 1));
        assert_eq!(r.slow_share_in_shared_stalls, 1.0);
    }

    #[test]
    fn one_slow_session_is_not() {
        // One session in twenty is slow in every window.
        let s = samples(10, 20, |_, i| if i == 0 { 80.0 } else { 1.0 });
        let r = analyse(&s, 0.1);
        assert_eq!((r.slow_updates, r.shared_stall_windows), (10, 0));
        assert_eq!(r.slow_share_in_shared_stalls, 0.0);
        assert_eq!(
            analyse(&[], 0.1),
            StallReport {
                window_ms: 100.0,
                ..StallReport::default()
            }
        );
    }
}

//! Server-wide counters exported at `/metrics` in the Prometheus text format (written by hand:
//! a few atomics do not justify a metrics framework). Lock-free, shared by every session.

use std::fmt::Write as _;
use std::sync::atomic::{AtomicI64, AtomicU64, Ordering};
use std::time::Duration;

use cas_protocol::msg::ErrorCode;

/// Upper bounds of the update-latency histogram, seconds.
pub const LATENCY_BUCKETS_S: [f64; 12] = [
    0.0005, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5,
];

#[derive(Debug, Default)]
pub struct Metrics {
    sessions: AtomicI64,
    sessions_total: AtomicU64,
    bytes_sent: AtomicU64,
    bytes_received: AtomicU64,
    updates: AtomicU64,
    views_coalesced: AtomicU64,
    handshakes_refused: AtomicU64,
    tls_handshakes_failed: AtomicU64,
    errors: [AtomicU64; ErrorCode::ALL.len()],
    latency_buckets: [AtomicU64; LATENCY_BUCKETS_S.len()],
    latency_count: AtomicU64,
    latency_sum_us: AtomicU64,
}

/// Decrements the sessions gauge when a session ends, however it ends.
#[derive(Debug)]
pub struct SessionGuard<'a>(&'a Metrics);

impl Drop for SessionGuard<'_> {
    fn drop(&mut self) {
        self.0.sessions.fetch_sub(1, Ordering::Relaxed);
    }
}

impl Metrics {
    pub fn session_started(&self) -> SessionGuard<'_> {
        self.sessions.fetch_add(1, Ordering::Relaxed);
        self.sessions_total.fetch_add(1, Ordering::Relaxed);
        SessionGuard(self)
    }

    pub fn sessions(&self) -> i64 {
        self.sessions.load(Ordering::Relaxed)
    }

    pub fn add_sent(&self, bytes: usize) {
        self.bytes_sent.fetch_add(bytes as u64, Ordering::Relaxed);
    }

    pub fn add_received(&self, bytes: usize) {
        self.bytes_received
            .fetch_add(bytes as u64, Ordering::Relaxed);
    }

    pub fn view_coalesced(&self) {
        self.views_coalesced.fetch_add(1, Ordering::Relaxed);
    }

    pub fn views_coalesced(&self) -> u64 {
        self.views_coalesced.load(Ordering::Relaxed)
    }

    /// A connection closed at accept: its address had too many handshakes open.
    pub fn handshake_refused(&self) {
        self.handshakes_refused.fetch_add(1, Ordering::Relaxed);
    }

    /// A TLS handshake failed or stalled (plain text on a TLS port, an unknown certificate).
    pub fn tls_handshake_failed(&self) {
        self.tls_handshakes_failed.fetch_add(1, Ordering::Relaxed);
    }

    pub fn tls_handshakes_failed(&self) -> u64 {
        self.tls_handshakes_failed.load(Ordering::Relaxed)
    }

    pub fn handshakes_refused(&self) -> u64 {
        self.handshakes_refused.load(Ordering::Relaxed)
    }

    pub fn updates(&self) -> u64 {
        self.updates.load(Ordering::Relaxed)
    }

    pub fn error(&self, code: ErrorCode) {
        if let Some(i) = ErrorCode::ALL.iter().position(|c| *c == code) {
            self.errors[i].fetch_add(1, Ordering::Relaxed);
        }
    }

    pub fn errors(&self, code: ErrorCode) -> u64 {
        ErrorCode::ALL
            .iter()
            .position(|c| *c == code)
            .map_or(0, |i| self.errors[i].load(Ordering::Relaxed))
    }

    /// One Update sent; `latency` = from taking its View to the Update written.
    pub fn update_sent(&self, latency: Duration) {
        self.updates.fetch_add(1, Ordering::Relaxed);
        let secs = latency.as_secs_f64();
        for (bound, bucket) in LATENCY_BUCKETS_S.iter().zip(&self.latency_buckets) {
            if secs <= *bound {
                bucket.fetch_add(1, Ordering::Relaxed);
            }
        }
        self.latency_count.fetch_add(1, Ordering::Relaxed);
        let micros = u64::try_from(latency.as_micros()).unwrap_or(u64::MAX);
        self.latency_sum_us.fetch_add(micros, Ordering::Relaxed);
    }

    /// The Prometheus text exposition (format 0.0.4).
    pub fn render(&self) -> String {
        let load = |a: &AtomicU64| a.load(Ordering::Relaxed);
        let mut out = String::new();
        let mut counter = |name: &str, help: &str, value: u64| {
            let _ = writeln!(
                out,
                "# HELP {name} {help}\n# TYPE {name} counter\n{name} {value}"
            );
        };
        counter(
            "cas_sessions_total",
            "Sessions accepted since start.",
            load(&self.sessions_total),
        );
        counter(
            "cas_bytes_sent_total",
            "Bytes written to clients, framing included.",
            load(&self.bytes_sent),
        );
        counter(
            "cas_bytes_received_total",
            "Bytes of complete messages read from clients.",
            load(&self.bytes_received),
        );
        counter("cas_updates_total", "Updates sent.", load(&self.updates));
        counter(
            "cas_views_coalesced_total",
            "Views dropped by the rate limit because a newer one arrived.",
            load(&self.views_coalesced),
        );
        counter(
            "cas_handshakes_refused_total",
            "Connections closed at accept because their address had too many handshakes open.",
            load(&self.handshakes_refused),
        );
        counter(
            "cas_tls_handshakes_failed_total",
            "TLS handshakes that failed or timed out.",
            load(&self.tls_handshakes_failed),
        );
        let _ = writeln!(
            out,
            "# HELP cas_sessions Sessions open now.\n# TYPE cas_sessions gauge\ncas_sessions {}",
            self.sessions()
        );
        let _ = writeln!(
            out,
            "# HELP cas_errors_total Error messages sent, by code.\n# TYPE cas_errors_total counter"
        );
        for (code, count) in ErrorCode::ALL.iter().zip(&self.errors) {
            let _ = writeln!(
                out,
                "cas_errors_total{{code=\"{}\"}} {}",
                code.as_str(),
                load(count)
            );
        }
        let _ = writeln!(
            out,
            "# HELP cas_update_seconds Time from taking a View to its Update written.\n\
             # TYPE cas_update_seconds histogram"
        );
        for (bound, bucket) in LATENCY_BUCKETS_S.iter().zip(&self.latency_buckets) {
            let _ = writeln!(
                out,
                "cas_update_seconds_bucket{{le=\"{bound}\"}} {}",
                load(bucket)
            );
        }
        let count = load(&self.latency_count);
        let _ = writeln!(out, "cas_update_seconds_bucket{{le=\"+Inf\"}} {count}");
        let sum_s = load(&self.latency_sum_us) as f64 * 1e-6;
        let _ = writeln!(
            out,
            "cas_update_seconds_sum {sum_s}\ncas_update_seconds_count {count}"
        );
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn render_has_every_family_and_cumulative_buckets() {
        let m = Metrics::default();
        let guard = m.session_started();
        m.add_sent(100);
        m.update_sent(Duration::from_millis(3));
        m.update_sent(Duration::from_secs(10));
        m.error(ErrorCode::BadView);
        let text = m.render();
        assert!(text.contains("cas_sessions 1\n"), "{text}");
        assert!(text.contains("cas_bytes_sent_total 100\n"));
        assert!(text.contains("cas_updates_total 2\n"));
        assert!(text.contains("cas_errors_total{code=\"bad_view\"} 1\n"));
        assert!(text.contains("cas_update_seconds_bucket{le=\"0.002\"} 0\n"));
        assert!(text.contains("cas_update_seconds_bucket{le=\"0.005\"} 1\n"));
        assert!(text.contains("cas_update_seconds_bucket{le=\"2.5\"} 1\n"));
        assert!(text.contains("cas_update_seconds_bucket{le=\"+Inf\"} 2\n"));
        assert!(text.contains("cas_update_seconds_count 2\n"));
        drop(guard);
        assert!(m.render().contains("cas_sessions 0\n"));
    }
}

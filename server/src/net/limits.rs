//! Per-server and per-session limits that keep one misbehaving client from costing the others
//! memory or CPU: client count, frame size, how long a frame may stay half-sent (slowloris),
//! idle time, mirror memory, and token buckets for Views and for messages in general.

use std::time::Duration;

use tokio::time::Instant;

/// Every limit the transports and sessions enforce. `Default` gives production values.
#[derive(Clone, Debug)]
pub struct Limits {
    /// Concurrent sessions over all transports; one more is answered TooManyClients.
    pub max_clients: usize,
    /// Largest client payload accepted (TCP frame payload or WebSocket message).
    pub max_frame_bytes: usize,
    /// A TCP frame whose first byte arrived this long ago but which is still incomplete closes
    /// the connection (slowloris).
    pub frame_timeout: Duration,
    /// No complete message for this long closes the session (clients Ping to stay).
    pub idle_timeout: Duration,
    /// The stream header and Hello must arrive within this long of the connection; only a
    /// greeted client counts against `max_clients`, so silent sockets cannot lock others out.
    pub handshake_timeout: Duration,
    /// Connections from one IP address that may be in their handshake at once; more are
    /// closed at accept, so one address cannot hold the server's sockets and tasks. Behind a
    /// proxy every client has the proxy's address: raise it there (`--handshakes-per-ip`).
    pub handshakes_per_ip: usize,
    /// Greeted sessions from one IP address; one more is answered TooManyClients, so one host
    /// cannot take every place under `max_clients` (raise it behind a proxy too).
    pub sessions_per_ip: usize,
    /// OpenModel and Resume per second per session, sustained, after `open_burst`: each
    /// sends the model's codebooks and a first Update (~12 KB on the bunny from a 7-byte
    /// request), so reopening in a loop is refused with RateLimited instead.
    pub opens_per_sec: f64,
    pub open_burst: f64,
    /// Models of at most this many nodes are refined on the session's own task (a View of
    /// one costs about a millisecond or less); larger ones on the blocking pool, one per
    /// core at a time in arrival order, so an expensive View (or the rebuild of a Resume's
    /// mirror) never holds an async worker that other sessions' messages need.
    pub inline_refine_max_nodes: u64,
    /// Writing one message may take this long before the peer counts as gone.
    pub write_timeout: Duration,
    /// Cap on the session's cut mirror (`CutMirror::memory_bytes`).
    pub session_memory_bytes: usize,
    /// Views refined per second, sustained; more are coalesced (only the newest is kept).
    pub views_per_sec: f64,
    /// Views refined back to back before the rate applies.
    pub view_burst: f64,
    /// Messages of any kind per second; a client above this (after `message_burst`) is sent
    /// RateLimited and closed, so decoding a flood cannot eat a core.
    pub messages_per_sec: f64,
    pub message_burst: f64,
    /// How long shutdown waits for sessions to say Bye.
    pub shutdown_grace: Duration,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_clients: 256,
            // A Resume names the whole cut in 1–2 bytes an id (sorted gaps): 4 M nodes and more.
            max_frame_bytes: 8 << 20,
            frame_timeout: Duration::from_secs(10),
            idle_timeout: Duration::from_secs(300),
            handshake_timeout: Duration::from_secs(10),
            handshakes_per_ip: 32,
            sessions_per_ip: 64,
            inline_refine_max_nodes: 50_000,
            opens_per_sec: 0.5,
            open_burst: 4.0,
            write_timeout: Duration::from_secs(30),
            session_memory_bytes: 256 << 20,
            views_per_sec: 30.0,
            view_burst: 4.0,
            messages_per_sec: 500.0,
            message_burst: 2_000.0,
            shutdown_grace: Duration::from_secs(2),
        }
    }
}

/// Classic token bucket: `capacity` tokens, refilled at `rate_per_sec`.
#[derive(Clone, Debug)]
pub struct TokenBucket {
    capacity: f64,
    rate_per_sec: f64,
    tokens: f64,
    last: Instant,
}

impl TokenBucket {
    pub fn new(rate_per_sec: f64, capacity: f64) -> Self {
        // Guard against zero/negative/NaN settings: at least one token, a tiny positive rate.
        let capacity = if capacity >= 1.0 { capacity } else { 1.0 };
        let rate_per_sec = if rate_per_sec > 1e-6 {
            rate_per_sec
        } else {
            1e-6
        };
        Self {
            capacity,
            rate_per_sec,
            tokens: capacity,
            last: Instant::now(),
        }
    }

    fn refill(&mut self, now: Instant) {
        let dt = now.saturating_duration_since(self.last).as_secs_f64();
        self.tokens = (self.tokens + dt * self.rate_per_sec).min(self.capacity);
        self.last = now;
    }

    /// Takes one token if there is one.
    pub fn try_take(&mut self, now: Instant) -> bool {
        self.refill(now);
        if self.tokens >= 1.0 {
            self.tokens -= 1.0;
            true
        } else {
            false
        }
    }

    /// When the next token will be available (now if one is).
    /// Gives back a token taken for work that was not done.
    pub fn refund(&mut self) {
        self.tokens = (self.tokens + 1.0).min(self.capacity);
    }

    pub fn next_token_at(&mut self, now: Instant) -> Instant {
        self.refill(now);
        if self.tokens >= 1.0 {
            now
        } else {
            let wait_s = (1.0 - self.tokens) / self.rate_per_sec;
            now + Duration::from_secs_f64(wait_s.min(3600.0))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bucket_allows_burst_then_rate() {
        let start = Instant::now();
        let mut bucket = TokenBucket::new(10.0, 3.0);
        bucket.last = start;
        assert!((0..3).all(|_| bucket.try_take(start)));
        assert!(!bucket.try_take(start));
        let next = bucket.next_token_at(start);
        assert!(next > start && next <= start + Duration::from_millis(101));
        assert!(bucket.try_take(start + Duration::from_millis(100)));
        // Refill never exceeds capacity.
        let later = start + Duration::from_secs(100);
        assert!((0..3).all(|_| bucket.try_take(later)));
        assert!(!bucket.try_take(later));
    }

    #[test]
    fn degenerate_settings_are_clamped() {
        let now = Instant::now();
        let mut bucket = TokenBucket::new(f64::NAN, 0.0);
        assert!(bucket.try_take(now));
        assert!(!bucket.try_take(now));
    }
}

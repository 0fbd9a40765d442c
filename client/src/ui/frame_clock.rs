//! The UI's frame time, the same moving average in every front end.

/// Frame time in milliseconds as a moving average: each new frame counts for a tenth.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FrameClock {
    pub frame_ms: f64,
    pub frames: u64,
    last_ms: Option<f64>,
}

impl FrameClock {
    /// A frame starts at `now_ms` (any monotonic clock in milliseconds).
    pub fn tick(&mut self, now_ms: f64) {
        if let Some(last) = self.last_ms {
            let dt = now_ms - last;
            self.frame_ms = if self.frames <= 1 {
                dt
            } else {
                0.9 * self.frame_ms + 0.1 * dt
            };
        }
        self.last_ms = Some(now_ms);
        self.frames += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_interval_then_a_moving_average() {
        let mut c = FrameClock::default();
        c.tick(0.0);
        assert_eq!((c.frames, c.frame_ms), (1, 0.0));
        c.tick(20.0);
        assert_eq!(c.frame_ms, 20.0);
        c.tick(30.0);
        assert!((c.frame_ms - 19.0).abs() < 1e-9);
    }
}

//! The stale-image watchdog: every loop period brings the latest frame's time stamp; a frame already seen
//! is no new information, and when no new frame has come for `max_age_periods` periods the servo must stop.

/// What the latest frame is, for this period.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "frame", rename_all = "snake_case")]
pub enum Freshness {
    /// A frame newer than every one before.
    New,
    /// The same frame as before (or an older one), younger than the limit.
    Repeated {
        /// Time since the newest frame was taken (s).
        age_s: f64,
    },
    /// No new frame for longer than the limit.
    Expired {
        /// Time since the newest frame was taken (s).
        age_s: f64,
    },
}

/// Remembers the newest frame's time stamp.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameWatchdog {
    /// A frame older than this many control periods (and no newer one) stops the servo.
    pub max_age_periods: u32,
    newest_s: Option<f64>,
}

impl FrameWatchdog {
    /// A watchdog that has seen no frame yet.
    pub fn new(max_age_periods: u32) -> Self {
        Self { max_age_periods, newest_s: None }
    }

    /// The newest frame's time stamp so far (s).
    pub fn newest_s(&self) -> Option<f64> {
        self.newest_s
    }

    /// Classifies the frame stamped `frame_s` offered at loop time `now_s` (period `period_s`) and
    /// remembers it when new. A frame's age is counted from the newest frame seen, whatever is offered.
    pub fn observe(&mut self, frame_s: f64, now_s: f64, period_s: f64) -> Freshness {
        if self.newest_s.is_none_or(|t| frame_s > t) {
            self.newest_s = Some(frame_s);
            return Freshness::New;
        }
        let age_s = now_s - self.newest_s.unwrap_or(frame_s);
        // The slack absorbs the rounding of time stamps that are whole numbers of periods.
        if age_s > self.max_age_periods as f64 * period_s * (1.0 + 1e-9) {
            Freshness::Expired { age_s }
        } else {
            Freshness::Repeated { age_s }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_frame_repeated_beyond_the_limit_expires_and_a_new_one_revives() {
        let dt = 0.04;
        let mut w = FrameWatchdog::new(3);
        assert_eq!(w.observe(0.0, 0.0, dt), Freshness::New);
        assert_eq!(w.observe(0.04, 0.04, dt), Freshness::New);
        // The camera stalls at the frame of 0.04.
        for k in 2..=4 {
            let now = k as f64 * dt;
            assert!(matches!(w.observe(0.04, now, dt), Freshness::Repeated { .. }), "{k}");
        }
        match w.observe(0.04, 0.20, dt) {
            Freshness::Expired { age_s } => assert!((age_s - 0.16).abs() < 1e-12),
            f => panic!("{f:?}"),
        }
        // An older frame is no news either.
        assert!(matches!(w.observe(0.0, 0.24, dt), Freshness::Expired { .. }));
        assert_eq!(w.observe(0.24, 0.24, dt), Freshness::New);
        assert_eq!(w.newest_s(), Some(0.24));
    }
}

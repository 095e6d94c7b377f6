//! Latency compensation (a Smith predictor from the commanded twists): the arm carries out a command
//! `latency_s` seconds after it was issued, so the law acts on the pose predicted for that moment, not on
//! the pose of the frame.
//!
//! The command issued at `t_i` moves the gripper during `[t_i + L, t_{i+1} + L)` (`L` the latency, `t_{i+1}`
//! the next command's issue time), as the body twist `T_i` in G. From the pose `P(t_f)` tracked in a frame
//! taken at `t_f`, the pose when the command issued now (`t_now`) starts to act is
//! `P(t_now + L) = P(t_f) Π_i exp(T_i δ_i)`, `δ_i` the length of `[t_i + L, t_{i+1} + L) ∩ [t_f, t_now + L)`,
//! in issue order (body twists compose on the right). Any `L ≥ 0` in seconds, not only whole periods;
//! before the first recorded command the arm was at rest.
//!
//! Fixed size, no allocation: the last `H` commands in a ring buffer. `H` must cover the latency plus the
//! frame's age, in periods (the default `H = 16` covers 0.64 s at 25 Hz); older commands are forgotten.

use geometry::{Pose, Vec6, se3};

/// The commands issued recently, with their issue times (a fixed ring buffer of `H` entries).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SmithPredictor<const H: usize = 16> {
    /// Latency from a command's issue to its action (s).
    latency_s: f64,
    /// Issue times (s) and body twists (G), oldest first from `head`.
    times: [f64; H],
    twists: [Vec6; H],
    head: usize,
    len: usize,
}

/// Why a predictor could not be built.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum PredictorError {
    /// The latency is negative or not finite.
    #[error("latency {0} s: must be a finite number >= 0")]
    BadLatency(f64),
}

impl<const H: usize> SmithPredictor<H> {
    /// An empty history (the arm at rest) for a latency of `latency_s` seconds.
    pub fn new(latency_s: f64) -> Result<Self, PredictorError> {
        if !(latency_s.is_finite() && latency_s >= 0.0) {
            return Err(PredictorError::BadLatency(latency_s));
        }
        Ok(Self { latency_s, times: [0.0; H], twists: [Vec6::zeros(); H], head: 0, len: 0 })
    }

    /// The latency (s).
    pub fn latency_s(&self) -> f64 {
        self.latency_s
    }

    /// The number of commands remembered.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether no command is remembered.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Forgets every command (the arm at rest).
    pub fn clear(&mut self) {
        self.len = 0;
    }

    /// Records the command `twist` (body twist in G) issued at `time_s`; times must not decrease (a command
    /// stamped before the last one replaces the history from there).
    pub fn record(&mut self, time_s: f64, twist: &Vec6) {
        while self.len > 0 && self.times[(self.head + self.len - 1) % H] > time_s {
            self.len -= 1;
        }
        if H == 0 {
            return;
        }
        if self.len == H {
            self.head = (self.head + 1) % H;
            self.len -= 1;
        }
        let i = (self.head + self.len) % H;
        self.times[i] = time_s;
        self.twists[i] = *twist;
        self.len += 1;
    }

    /// The gripper's motion `P(t_f)⁻¹ P(t_now + L)` from the frame's time `frame_s` to the moment the
    /// command issued at `now_s` starts to act, from the recorded commands (identity when none acts in
    /// between; the last recorded command acts until then).
    pub fn motion(&self, frame_s: f64, now_s: f64) -> Pose {
        self.motion_between(frame_s, now_s + self.latency_s)
    }

    /// The gripper's motion `P(from)⁻¹ P(to)` under the recorded commands, the last one acting until `to`.
    pub fn motion_between(&self, from_s: f64, to_s: f64) -> Pose {
        let mut m = Pose::identity();
        for k in 0..self.len {
            let i = (self.head + k) % H;
            let next = if k + 1 < self.len { self.times[(self.head + k + 1) % H] } else { f64::INFINITY };
            let a = (self.times[i] + self.latency_s).max(from_s);
            let b = (next + self.latency_s).min(to_s);
            if b > a {
                m *= se3::exp(&(self.twists[i] * (b - a)));
            }
        }
        m
    }

    /// `camera_T_gripper` predicted for the moment the command issued at `now_s` acts, from the one tracked
    /// in the frame taken at `frame_s`.
    pub fn predict(&self, camera_T_gripper: &Pose, frame_s: f64, now_s: f64) -> Pose {
        camera_T_gripper * self.motion(frame_s, now_s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The reference: the motion integrated in many small steps, each applying the command in force at
    /// its midpoint (the command in force at time t is the last one issued at or before t − L).
    fn integrated(cmds: &[(f64, Vec6)], latency: f64, from: f64, to: f64) -> Pose {
        let n = 100_000;
        let h = (to - from) / n as f64;
        let mut m = Pose::identity();
        for s in 0..n {
            let t = from + (s as f64 + 0.5) * h;
            let active = cmds.iter().rev().find(|(ti, _)| ti + latency <= t);
            if let Some((_, tw)) = active {
                m *= se3::exp(&(tw * h));
            }
        }
        m
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        /// Midpoint steps of at most 3 µs: each switch between commands costs at most one step of the
        /// wrong twist (2e-6 m, 1e-5 rad), well within the tolerance over the ten switches; a prediction
        /// off by a mere millisecond of latency would be off by up to 0.3 mm.
        #[test]
        fn the_prediction_equals_the_delayed_motion(
            latency in 0.0..0.2f64,
            age in 0.0..0.1f64,
            raw in prop::collection::vec(prop::array::uniform6(-1.0..1.0f64), 1..10),
        ) {
            let dt = 0.04;
            let cmds: Vec<(f64, Vec6)> = raw
                .iter()
                .enumerate()
                .map(|(i, v)| (i as f64 * dt, Vec6::from(*v).component_mul(&Vec6::new(0.2, 0.2, 0.2, 1.0, 1.0, 1.0))))
                .collect();
            let now = cmds.len() as f64 * dt;
            let frame = (now - age).max(0.0);
            let mut p = SmithPredictor::<16>::new(latency).unwrap();
            for (t, tw) in &cmds {
                p.record(*t, tw);
            }
            let got = p.motion(frame, now);
            let want = integrated(&cmds, latency, frame, now + latency);
            let (rot, tr) = se3::distance(&got, &want);
            prop_assert!(tr < 5e-5 && rot < 2e-4, "{} m, {} rad", tr, rot);
        }
    }

    #[test]
    fn no_latency_and_a_fresh_frame_predict_nothing() {
        let mut p = SmithPredictor::<4>::new(0.0).unwrap();
        p.record(0.0, &Vec6::new(0.1, 0.0, 0.0, 0.0, 0.0, 0.5));
        p.record(0.04, &Vec6::new(0.1, 0.0, 0.0, 0.0, 0.0, 0.5));
        assert_eq!(p.motion(0.08, 0.08), Pose::identity());
    }

    #[test]
    fn a_fraction_of_a_period_moves_by_that_fraction() {
        // One command of 0.1 m/s along x, 0.05 s latency, issued at 0; now = 0.04, frame at 0.04: it acts
        // over [0.05, 0.09) ∩ [0.04, 0.09) = 0.04 s → 4 mm.
        let mut p = SmithPredictor::<4>::new(0.05).unwrap();
        p.record(0.0, &Vec6::new(0.1, 0.0, 0.0, 0.0, 0.0, 0.0));
        let m = p.motion(0.04, 0.04);
        assert!((m.translation.vector.x - 0.004).abs() < 1e-15, "{m}");
        // The frame taken at 0.07 has already seen 0.02 s of it.
        let m = p.motion(0.07, 0.04);
        assert!((m.translation.vector.x - 0.002).abs() < 1e-15, "{m}");
    }

    #[test]
    fn the_ring_buffer_keeps_the_last_commands() {
        let mut p = SmithPredictor::<3>::new(0.0).unwrap();
        for i in 0..5 {
            p.record(i as f64, &Vec6::new(i as f64, 0.0, 0.0, 0.0, 0.0, 0.0));
        }
        assert_eq!(p.len(), 3);
        // latency 0: commands 2, 3, 4 act over [2,3), [3,4), [4, now=4.5).
        let m = p.motion(2.0, 4.5);
        assert!((m.translation.vector.x - (2.0 + 3.0 + 2.0)).abs() < 1e-12, "{m}");
        assert!(SmithPredictor::<3>::new(-1.0).is_err());
        assert!(SmithPredictor::<3>::new(f64::NAN).is_err());
    }
}

//! The servo's refusals and its stop: non-finite inputs are refused with a typed error (never turned into
//! a twist), and lost marks get a deceleration to rest within the acceleration limits.

#[cfg(test)]
use crate::control::TwistLimits;
pub use crate::control::{decelerate_to_rest, steps_to_rest};
use crate::step::{Servo, ServoState, StepOutput};
use crate::tracking::PoseTracker;
#[cfg(test)]
use geometry::Vec6;
use geometry::{Point2, Pose};

/// Why a step refused its input (nothing was commanded; the caller keeps the previous state).
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum StepError {
    /// A measured pixel is NaN or infinite.
    #[error("mark {mark}: the measured pixel is not a finite number")]
    NonFiniteImage {
        /// Index of the mark.
        mark: usize,
    },
    /// A field of the servo's state is NaN or infinite.
    #[error("state.{field}: not a finite number")]
    NonFiniteState {
        /// The field's name.
        field: &'static str,
    },
    /// A servo parameter is out of range.
    #[error("config.{field}: invalid value")]
    Config {
        /// The parameter's name.
        field: &'static str,
    },
    /// A time stamp (the frame's or the loop's clock) is not finite.
    #[error("a time stamp is not a finite number")]
    NonFiniteTime,
    /// The frame's time stamp is later than the loop's clock.
    #[error("the frame is stamped {ahead_s} s after the loop's clock")]
    FrameFromTheFuture {
        /// By how much (s).
        ahead_s: f64,
    },
}

fn pose_finite(p: &Pose) -> bool {
    p.translation.vector.iter().chain(p.rotation.coords.iter()).all(|v| v.is_finite())
}

/// Checks that every number of `state` the step reads is finite (`best_px` may be `+∞`, "none yet").
pub fn check_state<const N: usize>(state: &ServoState<N>) -> Result<(), StepError> {
    let bad = |field| Err(StepError::NonFiniteState { field });
    if !pose_finite(&state.camera_T_gripper) {
        return bad("camera_T_gripper");
    }
    if state.initial.is_some_and(|p| !pose_finite(&p)) {
        return bad("initial");
    }
    if !state.twist.iter().all(|v| v.is_finite()) {
        return bad("twist");
    }
    if !state.filtered.iter().all(|v| v.x.is_finite() && v.y.is_finite()) {
        return bad("filtered");
    }
    if state.best_px.is_nan() || state.best_px < 0.0 {
        return bad("best_px");
    }
    if !state.filter_var.is_finite() || state.filter_var < 0.0 {
        return bad("filter_var");
    }
    if !state.start_depth_m.is_finite() {
        return bad("start_depth_m");
    }
    if !state.tau.is_finite() {
        return bad("tau");
    }
    if state.path.is_some_and(|p| !pose_finite(&p.at(0.0)) || !pose_finite(&p.at(1.0))) {
        return bad("path");
    }
    Ok(())
}

/// Checks that every measured pixel is finite.
pub fn check_image<const N: usize>(image: &[Point2; N]) -> Result<(), StepError> {
    match image.iter().position(|p| !p.x.is_finite() || !p.y.is_finite()) {
        Some(mark) => Err(StepError::NonFiniteImage { mark }),
        None => Ok(()),
    }
}

impl<const N: usize> Servo<N> {
    /// [`Servo::step`] that refuses a non-finite image, state or configuration with a typed error instead
    /// of commanding anything (the state is then left unchanged). Its twist is within the speed limits
    /// whatever the state, and within the acceleration limits of `state.twist` when that is within the
    /// speed limits.
    pub fn step_checked<P: PoseTracker<N>>(
        &self,
        state: &mut ServoState<N>,
        image: &[Point2; N],
        tracker: &mut P,
    ) -> Result<StepOutput, StepError> {
        self.config().validate().map_err(|field| StepError::Config { field })?;
        check_image(image)?;
        check_state(state)?;
        Ok(self.step(state, image, tracker))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn limits() -> TwistLimits {
        TwistLimits::default()
    }

    fn norms(t: &Vec6) -> (f64, f64) {
        (t.fixed_rows::<3>(0).norm(), t.fixed_rows::<3>(3).norm())
    }

    fn twist_within(lim: &TwistLimits) -> impl Strategy<Value = Vec6> {
        let (ls, as_) = (lim.linear_speed, lim.angular_speed);
        (prop::array::uniform3(-1.0..1.0f64), prop::array::uniform3(-1.0..1.0f64), 0.0..1.0f64, 0.0..1.0f64)
            .prop_map(move |(v, w, a, b)| {
                let v = nalgebra::Vector3::from(v);
                let w = nalgebra::Vector3::from(w);
                let v = if v.norm() > 0.0 { v / v.norm() * (a * ls) } else { v };
                let w = if w.norm() > 0.0 { w / w.norm() * (b * as_) } else { w };
                Vec6::new(v.x, v.y, v.z, w.x, w.y, w.z)
            })
    }

    /// Any twist, huge entries included.
    fn any_twist() -> impl Strategy<Value = Vec6> {
        (prop::array::uniform6(-1.0..1.0f64), -3i32..308).prop_map(|(v, e)| Vec6::from(v) * 10f64.powi(e))
    }

    proptest! {
        #[test]
        fn the_stop_reaches_rest_within_the_acceleration_limits(t in twist_within(&limits())) {
            let (lim, dt) = (limits(), 0.04);
            let n = steps_to_rest(&t, &lim, dt);
            let mut prev = t;
            for k in 0..n + 3 {
                let next = decelerate_to_rest(&prev, &lim, dt);
                let (dl, da) = norms(&(next - prev));
                prop_assert!(dl <= lim.linear_accel * dt * (1.0 + 1e-9) + 1e-15);
                prop_assert!(da <= lim.angular_accel * dt * (1.0 + 1e-9) + 1e-15);
                // Slower every period, same direction.
                let (l0, a0) = norms(&prev);
                let (l1, a1) = norms(&next);
                prop_assert!(l1 <= l0 + 1e-15 && a1 <= a0 + 1e-15);
                prop_assert!(next.dot(&t) >= 0.0);
                if k + 1 >= n {
                    prop_assert_eq!(next, Vec6::zeros(), "not at rest after {} of {} periods", k + 1, n);
                }
                prev = next;
            }
        }

        #[test]
        fn the_stop_is_within_the_speed_limits_from_any_twist(t in any_twist()) {
            let lim = limits();
            let next = decelerate_to_rest(&t, &lim, 0.04);
            prop_assert!(lim.admits(&next), "{next}");
        }
    }

    #[test]
    fn steps_to_rest_counts_the_slower_half() {
        let lim = limits();
        // 0.25 m/s at 1 m/s² and 0.04 s: 6.25 → 7 periods; 1 rad/s at 4 rad/s²: 6.25 → 7 too.
        assert_eq!(steps_to_rest(&Vec6::new(0.25, 0.0, 0.0, 0.0, 0.0, 0.0), &lim, 0.04), 7);
        assert_eq!(steps_to_rest(&Vec6::new(0.0, 0.0, 0.08, 0.0, 0.0, 0.0), &lim, 0.04), 2);
        assert_eq!(steps_to_rest(&Vec6::new(0.0, 0.0, 0.0, 0.0, 0.5, 0.0), &lim, 0.04), 4);
        assert_eq!(steps_to_rest(&Vec6::zeros(), &lim, 0.04), 0);
    }

    #[test]
    fn bad_numbers_in_the_state_are_named() {
        let mut s = ServoState::<4>::new(Pose::identity());
        assert_eq!(check_state(&s), Ok(()));
        s.twist[2] = f64::NAN;
        assert_eq!(check_state(&s), Err(StepError::NonFiniteState { field: "twist" }));
        let mut s = ServoState::<4>::new(Pose::identity());
        s.camera_T_gripper.translation.vector.x = f64::INFINITY;
        assert_eq!(check_state(&s), Err(StepError::NonFiniteState { field: "camera_T_gripper" }));
        let mut s = ServoState::<4>::new(Pose::identity());
        s.filtered[3].y = f64::NEG_INFINITY;
        assert_eq!(check_state(&s), Err(StepError::NonFiniteState { field: "filtered" }));
        let image = [Point2::new(1.0, 2.0), Point2::new(f64::NAN, 0.0), Point2::origin(), Point2::origin()];
        assert_eq!(check_image(&image), Err(StepError::NonFiniteImage { mark: 1 }));
    }
}

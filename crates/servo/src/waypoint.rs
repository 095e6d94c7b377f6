//! The pre-grasp as a pass-through waypoint: the servo heads for the pre-grasp's goal image until the marks
//! are within a few pixels of it, then blends into the approach by taking the grasp's goal image at once
//! (no averaging, no convergence test at the waypoint: it needs no sub-pixel accuracy, only to line the
//! jaws up with the approach corridor). The twist stays continuous through the switch: the acceleration
//! limits carry the motion over (`crate::control::TwistLimits::apply`).

use geometry::Point2;

/// The blending rule.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PassThrough {
    /// Pass the waypoint once the RMS of `s*_waypoint − s` is below this (px).
    pub blend_px: f64,
    /// Plus this many times the pixel noise (the raw error never falls below it): `blend_px + k σ`.
    pub noise_factor: f64,
}

impl Default for PassThrough {
    fn default() -> Self {
        Self { blend_px: 3.0, noise_factor: 3.0 }
    }
}

fn rms_error<const N: usize>(goal: &[Point2; N], measured: &[Point2; N]) -> f64 {
    let sum: f64 = goal.iter().zip(measured).map(|(g, s)| (g - s).norm_squared()).sum();
    (sum / N.max(1) as f64).sqrt()
}

impl PassThrough {
    /// The threshold on the RMS error to the waypoint for pixel noise `noise_px` (px).
    pub fn threshold_px(&self, noise_px: f64) -> f64 {
        self.blend_px + self.noise_factor * noise_px
    }

    /// Whether the marks `measured` are close enough to the waypoint's goal image to move on.
    pub fn reached<const N: usize>(
        &self,
        waypoint: &[Point2; N],
        measured: &[Point2; N],
        noise_px: f64,
    ) -> bool {
        rms_error(waypoint, measured) < self.threshold_px(noise_px)
    }

    /// The goal image to servo on this period: the waypoint's until it is reached, then the next one's for
    /// good (`passed` latches; the loop restarts the servo's phase when it turns true).
    pub fn goal<'a, const N: usize>(
        &self,
        waypoint: &'a [Point2; N],
        next: &'a [Point2; N],
        measured: &[Point2; N],
        noise_px: f64,
        passed: &mut bool,
    ) -> &'a [Point2; N] {
        if !*passed && self.reached(waypoint, measured, noise_px) {
            *passed = true;
        }
        if *passed { next } else { waypoint }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn the_waypoint_is_passed_exactly_when_the_marks_are_within_the_threshold_and_for_good(
            offsets in prop::array::uniform8(-6.0..6.0f64),
            noise in 0.0..1.0f64,
        ) {
            let rule = PassThrough::default();
            let wp: [Point2; 4] = std::array::from_fn(|j| Point2::new(100.0 * j as f64, 50.0));
            let next: [Point2; 4] = std::array::from_fn(|j| Point2::new(100.0 * j as f64, 80.0));
            let seen: [Point2; 4] = std::array::from_fn(|j| wp[j] + nalgebra::Vector2::new(offsets[2 * j], offsets[2 * j + 1]));
            // The RMS of the offsets, computed here from the raw numbers.
            let rms = (offsets.iter().map(|v| v * v).sum::<f64>() / 4.0).sqrt();
            let mut passed = false;
            let g = rule.goal(&wp, &next, &seen, noise, &mut passed);
            let expect = rms < 3.0 + 3.0 * noise;
            prop_assert_eq!(passed, expect);
            prop_assert_eq!(g == &next, expect);
            // Once passed, far marks do not bring the waypoint back.
            if passed {
                let far = wp.map(|p| p + nalgebra::Vector2::new(200.0, 0.0));
                prop_assert!(rule.goal(&wp, &next, &far, noise, &mut passed) == &next);
            }
        }
    }
}

//! A goal path in the image, planned from the interpolated goal pose (after Mezouar and Chaumette 2002):
//! the gripper turns along the rotation geodesic while the marks' centroid moves on a straight 3-D line,
//! so the centroid's image moves on a straight image line and the marks stay in view. A path may be bent
//! (a keep-out in the way, `cell::route`): the centroid then moves on the parabola
//! `c(τ) = (1 − τ) c₀ + τ c₁ + 4 τ (1 − τ) h`, offset from the line by `h` at its middle.

use crate::control::TwistLimits;
use geometry::{Point3, Pose, Vec3};
use nalgebra::{Translation3, UnitQuaternion};

/// The interpolated pose `camera_T_gripper(τ)`, `τ ∈ [0, 1]`, between a start and a goal pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PosePath {
    start: Pose,
    /// The rotation vector of `R_0ᵀ R*` (in G at the start).
    rotation: Vec3,
    /// The marks' centroid in G.
    centroid: Vec3,
    /// The centroid in C at the start and at the goal.
    c0: Vec3,
    c1: Vec3,
    /// The centroid's offset from the straight line at `τ = ½` (C, m); zero on a straight path.
    bend: Vec3,
    /// The travel of the straight path whose timing bounds this one's speed and acceleration (m).
    travel: f64,
}

/// The path's time scaling, the pose parameter `τ = 3σ² − 2σ³` of the time parameter `σ ∈ [0, 1]`: zero
/// speed at both ends (the planned mode's timing); `σ` is clamped to `[0, 1]`.
#[inline]
pub fn smoothstep(sigma: f64) -> f64 {
    let s = sigma.clamp(0.0, 1.0);
    s * s * (3.0 - 2.0 * s)
}

/// Samples of the time parameter over which a bent path's timing is bounded.
const TIMING_SAMPLES: u32 = 256;

impl PosePath {
    /// The path from `start` to `goal` (both `camera_T_gripper`) about the centroid of `marks` (in G).
    pub fn new(start: &Pose, goal: &Pose, marks: &[Point3]) -> Self {
        let centroid = marks.iter().fold(Vec3::zeros(), |a, p| a + p.coords) / marks.len().max(1) as f64;
        let rotation = (start.rotation.inverse() * goal.rotation).scaled_axis();
        let (c0, c1) = ((start * Point3::from(centroid)).coords, (goal * Point3::from(centroid)).coords);
        Self { start: *start, rotation, centroid, c0, c1, bend: Vec3::zeros(), travel: (c1 - c0).norm() }
    }

    /// The same path with the centroid's line bent by `bend` at its middle (C, m; see the module's doc).
    ///
    /// The path is timed as a straight one (`smoothstep` of a time parameter `σ`, peak speed `1.5 L/T`,
    /// peak acceleration `6 L/T²` for a travel `L`); its [`Self::length`] is the smallest travel whose
    /// straight timing bounds the bent centroid's speed `|c′(τ)| τ′(σ)` and acceleration
    /// `|c″ τ′² + c′ τ″|` at every `σ` (sampled).
    pub fn bent(&self, bend: Vec3) -> Self {
        let chord = self.c1 - self.c0;
        let travel = (0..=TIMING_SAMPLES)
            .map(|i| {
                let sigma = i as f64 / TIMING_SAMPLES as f64;
                let tau = smoothstep(sigma);
                let (d1, d2) = (6.0 * sigma * (1.0 - sigma), 6.0 - 12.0 * sigma);
                let velocity = chord + bend * (4.0 * (1.0 - 2.0 * tau));
                let accel = bend * (-8.0 * d1 * d1) + velocity * d2;
                ((velocity * d1).norm() / 1.5).max(accel.norm() / 6.0)
            })
            .fold(chord.norm(), f64::max);
        Self { bend, travel, ..*self }
    }

    /// The centroid's offset from the straight line at the middle (C, m).
    pub fn bend(&self) -> Vec3 {
        self.bend
    }

    /// The pose at `tau ∈ [0, 1]` (clamped).
    #[inline]
    pub fn at(&self, tau: f64) -> Pose {
        let tau = tau.clamp(0.0, 1.0);
        let q = self.start.rotation * UnitQuaternion::from_scaled_axis(self.rotation * tau);
        let c = self.c0 * (1.0 - tau) + self.c1 * tau + self.bend * (4.0 * tau * (1.0 - tau));
        Pose::from_parts(Translation3::from(c - q * self.centroid), q)
    }

    /// The duration of the path (s) when timed by [`smoothstep`] with its peak speed `1.5 L/T` and peak
    /// acceleration `6 L/T²` (for the rotation angle and the travel of [`Self::length`]) within `fraction`
    /// of `limits`.
    pub fn duration_s(&self, limits: &TwistLimits, fraction: f64) -> f64 {
        let (angle, travel) = self.length();
        let (f, l) = (fraction, limits);
        (1.5 * angle / (f * l.angular_speed))
            .max(1.5 * travel / (f * l.linear_speed))
            .max((6.0 * angle / (f * l.angular_accel)).sqrt())
            .max((6.0 * travel / (f * l.linear_accel)).sqrt())
    }

    /// The total rotation angle (rad) and the centroid's travel (m; bent, the straight travel that times
    /// it, [`Self::bent`]).
    pub fn length(&self) -> (f64, f64) {
        (self.rotation.norm(), self.travel)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use geometry::{Vec6, se3};

    /// Three marks (G, m) and the path's two ends, far apart in rotation.
    fn ends() -> ([Point3; 3], Pose, Pose) {
        let marks =
            [Point3::new(0.05, 0.0, -0.06), Point3::new(-0.05, 0.02, -0.1), Point3::new(0.0, -0.05, -0.08)];
        let a = se3::exp(&Vec6::new(0.1, -0.05, 0.6, 0.2, 0.1, 2.5));
        let b = se3::exp(&Vec6::new(-0.05, 0.05, 0.8, -0.1, 0.3, -0.5));
        (marks, a, b)
    }

    #[test]
    fn path_ends_at_start_and_goal_and_moves_the_centroid_straight() {
        let (marks, a, b) = ends();
        let p = PosePath::new(&a, &b, &marks);
        let (r0, t0) = se3::distance(&p.at(0.0), &a);
        let (r1, t1) = se3::distance(&p.at(1.0), &b);
        assert!(r0 < 1e-12 && t0 < 1e-12 && r1 < 1e-12 && t1 < 1e-12);
        let c = Point3::new(0.0, -0.01, -0.08);
        let mid = p.at(0.5) * c;
        assert!((mid.coords - ((a * c).coords + (b * c).coords) * 0.5).norm() < 1e-12);
        let half_angle = p.at(0.0).rotation.angle_to(&p.at(0.5).rotation);
        assert!((half_angle - 0.5 * p.length().0).abs() < 1e-12);
        assert!((p.length().1 - ((b * c).coords - (a * c).coords).norm()).abs() < 1e-3);
    }

    /// The centroid of the bent path at `sigma` (the smoothstep-timed parameter), by the path itself.
    fn centroid_at(p: &PosePath, marks: &[Point3], sigma: f64) -> Vec3 {
        let c = marks.iter().fold(Vec3::zeros(), |a, m| a + m.coords) / marks.len() as f64;
        (p.at(smoothstep(sigma)) * Point3::from(c)).coords
    }

    #[test]
    fn a_bent_path_keeps_its_ends_passes_its_offset_middle_and_is_timed_within_its_bounds() {
        let (marks, a, b) = ends();
        let straight = PosePath::new(&a, &b, &marks);
        let bend = Vec3::new(0.0, -0.08, 0.03);
        let p = straight.bent(bend);
        let (r0, t0) = se3::distance(&p.at(0.0), &a);
        let (r1, t1) = se3::distance(&p.at(1.0), &b);
        assert!(r0 < 1e-12 && t0 < 1e-12 && r1 < 1e-12 && t1 < 1e-12);
        let (m0, m1) = (centroid_at(&straight, &marks, 0.5), centroid_at(&p, &marks, 0.5));
        assert!((m1 - m0 - bend).norm() < 1e-12);
        assert_eq!(p.at(0.3).rotation, straight.at(0.3).rotation);
        // Finite differences of the centroid over σ (the duration T = 1): speed within 1.5 L and
        // acceleration within 6 L of the travel the timing uses, and that travel no more than needed.
        let (l, h) = (p.length().1, 1e-4);
        let (mut vmax, mut amax) = (0.0f64, 0.0f64);
        for i in 1..1000 {
            let s = i as f64 / 1000.0;
            let (cm, c, cp) =
                (centroid_at(&p, &marks, s - h), centroid_at(&p, &marks, s), centroid_at(&p, &marks, s + h));
            vmax = vmax.max(((cp - cm) / (2.0 * h)).norm());
            amax = amax.max(((cp - c * 2.0 + cm) / (h * h)).norm());
        }
        assert!(vmax <= 1.5 * l * (1.0 + 1e-3) && amax <= 6.0 * l * (1.0 + 1e-2), "{vmax} {amax} {l}");
        assert!(vmax >= 1.5 * l * 0.98 || amax >= 6.0 * l * 0.98, "{vmax} {amax} {l}");
        // No bend: the straight path.
        let none = straight.bent(Vec3::zeros());
        assert!(se3::distance(&none.at(0.4), &straight.at(0.4)).1 < 1e-15);
        assert!((none.length().1 - straight.length().1).abs() < 1e-12);
    }
}

//! A goal path in the image, planned from the interpolated goal pose (after Mezouar and Chaumette 2002):
//! the gripper turns along the rotation geodesic while the marks' centroid moves on a straight 3-D line,
//! so the centroid's image moves on a straight image line and the marks stay in view.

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
}

impl PosePath {
    /// The path from `start` to `goal` (both `camera_T_gripper`) about the centroid of `marks` (in G).
    pub fn new(start: &Pose, goal: &Pose, marks: &[Point3]) -> Self {
        let centroid = marks.iter().fold(Vec3::zeros(), |a, p| a + p.coords) / marks.len().max(1) as f64;
        let rotation = (start.rotation.inverse() * goal.rotation).scaled_axis();
        Self {
            start: *start,
            rotation,
            centroid,
            c0: (start * Point3::from(centroid)).coords,
            c1: (goal * Point3::from(centroid)).coords,
        }
    }

    /// The pose at `tau ∈ [0, 1]` (clamped).
    #[inline]
    pub fn at(&self, tau: f64) -> Pose {
        let tau = tau.clamp(0.0, 1.0);
        let q = self.start.rotation * UnitQuaternion::from_scaled_axis(self.rotation * tau);
        let c = self.c0 * (1.0 - tau) + self.c1 * tau;
        Pose::from_parts(Translation3::from(c - q * self.centroid), q)
    }

    /// The total rotation angle (rad) and the centroid's travel (m).
    pub fn length(&self) -> (f64, f64) {
        (self.rotation.norm(), (self.c1 - self.c0).norm())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use geometry::{Vec6, se3};

    #[test]
    fn path_ends_at_start_and_goal_and_moves_the_centroid_straight() {
        let marks =
            [Point3::new(0.05, 0.0, -0.06), Point3::new(-0.05, 0.02, -0.1), Point3::new(0.0, -0.05, -0.08)];
        let a = se3::exp(&Vec6::new(0.1, -0.05, 0.6, 0.2, 0.1, 2.5));
        let b = se3::exp(&Vec6::new(-0.05, 0.05, 0.8, -0.1, 0.3, -0.5));
        let p = PosePath::new(&a, &b, &marks);
        let (r0, t0) = se3::distance(&p.at(0.0), &a);
        let (r1, t1) = se3::distance(&p.at(1.0), &b);
        assert!(r0 < 1e-12 && t0 < 1e-12 && r1 < 1e-12 && t1 < 1e-12);
        let c = Point3::new(0.0, -0.01, -0.08);
        let mid = p.at(0.5) * c;
        assert!((mid.coords - ((a * c).coords + (b * c).coords) * 0.5).norm() < 1e-12);
        let half_angle = p.at(0.0).rotation.angle_to(&p.at(0.5).rotation);
        assert!((half_angle - 0.5 * p.length().0).abs() < 1e-12);
    }
}

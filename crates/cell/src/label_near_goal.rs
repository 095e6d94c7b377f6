//! Labelling the first image's marks without the arm's joint readings: near the goal pose.
//!
//! A camera-only cell (a node fed with images alone) knows where the gripper is to end, not where it
//! starts. Every assignment of the 4 image marks to the marks `B_j` gets a pose, warm-started from the goal
//! pose (`estimation::pose::track`: Levenberg–Marquardt from the goal, restarting from scratch with both
//! coplanar POSIT branches for flat mark sets when the warm start fails); the assignment whose pose
//! reprojects best wins, among poses in front of the camera within `max_angle_rad` of the goal's
//! orientation, if it fits (RMS below [`LABEL_MAX_RMS_PX`]) and the runner-up fits clearly worse
//! ([`LABEL_MIN_RATIO`]). Unlike `vision::marks::label_marks_near` this also labels coplanar marks (a
//! plate with 4 printed disks in an irregular quadrilateral): with 4 points a pose is 6 unknowns for 8
//! equations, so a wrong assignment leaves a residual.

use geometry::{Intrinsics, Point2, Point3, Pose};
use servo::{CheckedIntrinsics, ParaperspectiveTracker, PoseTracker};
use vision::marks::MarkError;

/// The largest RMS reprojection error (px) of an accepted labelling's pose.
pub const LABEL_MAX_RMS_PX: f64 = 3.0;

/// The runner-up's RMS error must be at least this many times the best one's (floored at
/// [`LABEL_RMS_FLOOR_PX`]).
pub const LABEL_MIN_RATIO: f64 = 4.0;

/// The error floor of the ratio test (px): below it, the best fit counts as this good.
pub const LABEL_RMS_FLOOR_PX: f64 = 0.25;

/// `order[j]`: the index of the image point that is mark `B_j`, for the marks `model` (G, m), the
/// controller's intrinsics `k` and the goal's `camera_T_gripper`. `NoPose` when no assignment fits within
/// the angle, or when two fit alike (the layout is too symmetric for this view).
pub fn label_near_goal(
    image: &[Point2; 4],
    model: &[Point3; 4],
    k: &Intrinsics,
    goal: &Pose,
    max_angle_rad: f64,
) -> Result<[usize; 4], MarkError> {
    let checked = CheckedIntrinsics::new(*k).map_err(|_| {
        MarkError::BadLabellingInput("the intrinsics are not finite or a focal length is not positive")
    })?;
    let mut tracker = ParaperspectiveTracker::default();
    let mut best = (f64::INFINITY, [0usize; 4]);
    let mut second = f64::INFINITY;
    for order in permutations() {
        let x = order.map(|i| image[i]);
        let Ok(pose) = tracker.track(&checked, model, &x, goal) else { continue };
        if pose.rotation.angle_to(&goal.rotation) > max_angle_rad {
            continue;
        }
        let Ok(r) = servo::project_marks(k, &pose, model) else { continue };
        let rms = ((0..4).map(|j| (r[j] - x[j]).norm_squared()).sum::<f64>() / 4.0).sqrt();
        if !rms.is_finite() {
            continue;
        }
        if rms < best.0 {
            second = best.0;
            best = (rms, order);
        } else if rms < second {
            second = rms;
        }
    }
    if best.0 > LABEL_MAX_RMS_PX || second < LABEL_MIN_RATIO * best.0.max(LABEL_RMS_FLOOR_PX) {
        return Err(MarkError::NoPose);
    }
    Ok(best.1)
}

/// The 24 orders of 4 indices.
fn permutations() -> impl Iterator<Item = [usize; 4]> {
    (0..64usize).filter_map(|n| {
        let (a, b, c) = (n / 16, (n / 4) % 4, n % 4);
        (a != b && a != c && b != c).then(|| [a, b, c, 6 - a - b - c])
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tests_support::{k, marks, pose_at};
    use geometry::Vec3;
    use nalgebra::UnitQuaternion;
    use proptest::prelude::*;
    use testkit::plates::irregular_plate as plate;

    /// The plate's layout on posts of different heights (not coplanar).
    fn posts() -> [Point3; 4] {
        plate().map(|p| p + Vec3::new(0.0, 0.0, 0.01 * (p.x + p.y + 0.08) / 0.08))
    }

    fn goal() -> Pose {
        pose_at(0.0, 0.0, 0.55, [0.0, 0.0, 0.0])
    }

    /// The gripper turned `angle` about `axis` from the goal (its own frame) and shifted by `shift` (m).
    fn start(axis: Vec3, angle: f64, shift: Vec3) -> Pose {
        let g = goal();
        let turn = UnitQuaternion::from_scaled_axis(axis.normalize() * angle);
        Pose::from_parts((g.translation.vector + shift).into(), g.rotation * turn)
    }

    #[test]
    fn there_are_24_distinct_orders() {
        let all: Vec<[usize; 4]> = permutations().collect();
        assert_eq!(all.len(), 24);
        for (i, a) in all.iter().enumerate() {
            let mut s = *a;
            s.sort_unstable();
            assert_eq!(s, [0, 1, 2, 3]);
            assert!(all[..i].iter().all(|b| b != a));
        }
    }

    #[test]
    fn a_symmetric_layout_is_refused_rather_than_mislabelled() {
        // 4 marks in a cross, nearly symmetric under a quarter turn about z: two labellings fit alike.
        let p = start(Vec3::z(), 0.3, Vec3::zeros());
        let s = servo::project_marks(&k(), &p, &marks()).unwrap();
        assert_eq!(label_near_goal(&s, &marks(), &k(), &goal(), 1.3), Err(MarkError::NoPose));
    }

    #[test]
    fn a_symmetric_square_turned_45_deg_is_refused() {
        let square = testkit::plates::symmetric_square();
        let p = start(Vec3::z(), std::f64::consts::FRAC_PI_4, Vec3::zeros());
        let s = servo::project_marks(&k(), &p, &square).unwrap();
        assert_eq!(label_near_goal(&s, &square, &k(), &goal(), 1.3), Err(MarkError::NoPose));
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]
        /// Shuffled marks of a start up to 60 deg about any axis and up to 8 cm off come back in order, for
        /// the plate and for non-coplanar marks.
        #[test]
        fn shuffled_marks_of_far_starts_are_labelled(
            ax in -1.0..1.0f64, ay in -1.0..1.0f64, az in 0.2..1.0f64, sign in prop::bool::ANY,
            angle_deg in 0.0..60.0f64,
            dx in -0.05..0.05f64, dy in -0.04..0.04f64, dz in -0.05..0.05f64,
            perm in 0usize..24, coplanar in prop::bool::ANY,
        ) {
            let axis = Vec3::new(ax, ay, if sign { az } else { -az });
            let model = if coplanar { plate() } else { posts() };
            let p = start(axis, angle_deg.to_radians(), Vec3::new(dx, dy, dz));
            let s = servo::project_marks(&k(), &p, &model).unwrap();
            let order = permutations().nth(perm).unwrap();
            // image[i] = s[order[i]]: mark B_j is at the index i where order[i] = j.
            let shuffled: [Point2; 4] = order.map(|j| s[j]);
            let got = label_near_goal(&shuffled, &model, &k(), &goal(), 75f64.to_radians()).unwrap();
            for j in 0..4 {
                prop_assert_eq!(order[got[j]], j);
            }
        }
    }
}

//! The planned path routed around the keep-out: a straight path (`servo::PosePath`, the marks' centroid
//! on a 3-D line) from a start that passes the object within the keep-out's margin would meet the guard
//! ([`crate::guard`]) on the way, and no speed clears a path that runs through the margin itself. So the
//! path is checked once, when it is planned, at [`SAMPLES`] poses: each pose, as an estimate with one
//! frame's RMS errors at that pose, and its motion at the path's speed followed by the stop, must be clear
//! of the keep-out grown [`ROUTE_SIGMAS`] times as much as the guard grows it for the pose's uncertainty
//! (the guard's margin holds the truth near the estimate; the estimate itself jitters by about as much
//! around the path), the object's box also by [`CLEARANCE_M`] for the tracking lag.
//! A path that is not clear is bent (`servo::PosePath::bent`): the centroid's line is offset at its middle
//! away from the object's box, or up from the table, or both, by the least of [`BENDS_M`] that makes it
//! clear with every mark at least [`IMAGE_MARGIN_PX`] inside the image. A start already within the grown
//! margin may move within it, never deeper (the guard's rule). No bend clears: the straight path stays.

use crate::guard::{KeepOutGuard, no_deeper};
use geometry::{Intrinsics, Point3, Pose, Vec3, Vec6, se3};
use servo::{KeepOut, PosePath, Servo, ServoState, project_marks, smoothstep};

/// Poses checked along a path.
pub const SAMPLES: u32 = 48;
/// The routed path's clearance in multiples of the guard's growth for the pose's uncertainty.
pub const ROUTE_SIGMAS: f64 = 3.0;
/// Extra clearance of the routed path (m): the tracking lag behind the path.
pub const CLEARANCE_M: f64 = 0.01;
/// The bends tried, smallest first (m, the centroid's offset at the path's middle).
pub const BENDS_M: [f64; 12] = [0.02, 0.04, 0.06, 0.08, 0.10, 0.12, 0.14, 0.16, 0.18, 0.20, 0.25, 0.30];
/// How far inside the image every mark stays on a bent path (px).
pub const IMAGE_MARGIN_PX: f64 = 10.0;

/// A planned path checked against the keep-out.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Routed {
    /// The path to follow: the one planned, or bent around the keep-out.
    pub path: PosePath,
    /// The time parameter `σ` (`servo::smoothstep`) by which the path has left the keep-out grown for
    /// routing, from a start inside it; 0 from a start outside, or when no path clears it.
    pub leaves_at: f64,
}

/// The path to follow instead of `path` (the servo's planned path, `camera_T_gripper(τ)`): `path` when it
/// is clear of the keep-out (see the module's doc) or when no bend clears it; from a start inside the
/// grown margin a bend that leaves it is preferred to the straight path.
pub fn route(guard: &KeepOutGuard, servo: &Servo<4>, path: &PosePath) -> Routed {
    let wide = KeepOutGuard {
        object_sigmas: guard.object_sigmas * ROUTE_SIGMAS,
        keep_out: KeepOut { object_margin_m: guard.keep_out.object_margin_m + CLEARANCE_M, ..guard.keep_out },
        ..guard.clone()
    };
    let straight = clear(&wide, servo, path, false);
    if straight == Some(0.0) {
        return Routed { path: *path, leaves_at: 0.0 };
    }
    // Not clear, or leaving the grown margin from a start inside it: a bend leaves sooner, and away.
    let directions = bend_directions(guard, path, servo.marks());
    BENDS_M
        .iter()
        .flat_map(|d| directions.iter().map(move |u| u * *d))
        .map(|bend| path.bent(bend))
        .find_map(|p| clear(&wide, servo, &p, true).map(|leaves_at| Routed { path: p, leaves_at }))
        .unwrap_or(Routed { path: *path, leaves_at: straight.unwrap_or(0.0) })
}

/// The directions a path may be bent in (C, unit, across the path): away from the object's box, up from
/// the table, between the two, and sideways both ways.
fn bend_directions(guard: &KeepOutGuard, path: &PosePath, marks: &[Point3; 4]) -> Vec<Vec3> {
    let centroid = Point3::from(marks.iter().fold(Vec3::zeros(), |a, p| a + p.coords) / 4.0);
    let camera_T_base = guard.base_T_camera.inverse();
    let (c0, c1) = ((path.at(0.0) * centroid).coords, (path.at(1.0) * centroid).coords);
    let chord = (c1 - c0).try_normalize(1e-9).unwrap_or_else(Vec3::zeros);
    let across = |v: Vec3| (v - chord * chord.dot(&v)).try_normalize(1e-6);
    let box_centre = (camera_T_base * guard.keep_out.object.world_T_box).translation.vector;
    let away = across((c0 + c1) / 2.0 - box_centre);
    let up = across(camera_T_base.rotation * guard.keep_out.table.normal);
    let side = up.map(|u| u.cross(&chord));
    let between = away.zip(up).and_then(|(a, u)| (a + u).try_normalize(1e-6));
    [away, up, between, side, side.map(|s| -s)].into_iter().flatten().collect()
}

/// When `path` is clear of the keep-out `wide` (grown for routing; its marks in view when `in_view` is
/// asked), the time `σ` by which it is out. Each sampled pose, with one frame's RMS errors there, and its
/// motion at the path's speed followed by the stop (`KeepOutGuard::check_estimated`) must be clear; from a
/// start inside the grown margin the path may only leave it, each pose no deeper than the one before, and
/// once out it stays out. `None` when not clear.
fn clear(wide: &KeepOutGuard, servo: &Servo<4>, path: &PosePath, in_view: bool) -> Option<f64> {
    let cfg = &servo.config();
    let step_s = path.duration_s(&cfg.limits, cfg.path_speed_fraction) / SAMPLES as f64;
    let pose_at = |i: u32| path.at(smoothstep(i as f64 / SAMPLES as f64));
    let std_at = |pose: &Pose| servo.filtered_pose_with_std(&ServoState::new(*pose)).1;
    let mut inside = wide.intrusion_at(&pose_at(0), &std_at(&pose_at(0)));
    let mut leaves_at = 0.0;
    for i in 0..=SAMPLES {
        let pose = pose_at(i);
        let std = std_at(&pose);
        let intrusion = wide.intrusion_at(&pose, &std);
        let leaving = match (&inside, &intrusion) {
            (_, None) => true,
            (Some(before), Some(x)) => no_deeper(&Some(*before), x),
            (None, Some(_)) => false,
        };
        let twist = if i < SAMPLES && step_s > 0.0 {
            se3::log(&(pose.inverse() * pose_at(i + 1))) / step_s
        } else {
            Vec6::zeros()
        };
        if !leaving
            || wide.check_estimated(&pose, &std, &twist, &cfg.limits, cfg.period_s, None).is_some()
            || (in_view && !marks_in_view(servo.intrinsics(), &pose, servo.marks()))
        {
            return None;
        }
        if intrusion.is_some() {
            leaves_at = (i + 1).min(SAMPLES) as f64 / SAMPLES as f64;
        }
        inside = intrusion;
    }
    Some(leaves_at)
}

/// Every mark projected in front of the camera and at least [`IMAGE_MARGIN_PX`] inside the image.
fn marks_in_view(k: &Intrinsics, camera_T_gripper: &Pose, marks: &[Point3; 4]) -> bool {
    project_marks(k, camera_T_gripper, marks).is_ok_and(|s| s.iter().all(|p| k.contains(p, IMAGE_MARGIN_PX)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tests_support::{corridor_down, down, k, marks};
    use nalgebra::Translation3;
    use servo::{Goal, JacobianMode, OrientedBox, ServoConfig};

    /// A 6 cm cube on the table (z = 0) under a camera looking straight down from 1 m; a gripper pointing
    /// down with a finger 4 cm long below G (G at 7 cm: the finger from 3 to 7 cm above the table); the
    /// grasp from above the cube.
    fn cell() -> (KeepOutGuard, Servo<4>) {
        let down = down();
        let keep_out = KeepOut::cube_on_table(0.03, 0.002, corridor_down(0.08, 0.1, 0.01));
        let finger = OrientedBox {
            world_T_box: Pose::translation(0.0, 0.0, 0.02),
            half_extents: Vec3::new(0.005, 0.005, 0.02),
        };
        let base_T_camera = Pose::from_parts(Translation3::new(0.0, 0.0, 1.0), down);
        let guard = KeepOutGuard {
            keep_out,
            base_T_camera,
            boxes: vec![finger],
            object_sigmas: 2.0,
            scale_error: 0.0,
        };
        let config = ServoConfig { mode: JacobianMode::Planned, noise_px: 0.05, ..ServoConfig::default() };
        let goal_pose = camera_at(&guard, 0.15, 0.0, 0.07);
        let goal =
            Goal { image: project_marks(&k(), &goal_pose, &marks()).unwrap(), camera_T_gripper: goal_pose };
        (guard, Servo::new(config, marks(), k(), goal).unwrap())
    }

    /// `camera_T_gripper` of the gripper pointing down with G at (x, y, z) in W.
    fn camera_at(guard: &KeepOutGuard, x: f64, y: f64, z: f64) -> Pose {
        let down = guard.keep_out.corridor.world_T_grasp.rotation;
        guard.base_T_camera.inverse() * Pose::from_parts(Translation3::new(x, y, z), down)
    }

    /// The deepest intrusion into the guard's own grown keep-out over `n` poses of `path` (m; 0 if clear).
    fn deepest(guard: &KeepOutGuard, servo: &Servo<4>, path: &PosePath, n: u32) -> f64 {
        (0..=n)
            .filter_map(|i| {
                let pose = path.at(i as f64 / n as f64);
                guard.intrusion_at(&pose, &servo.filtered_pose_with_std(&ServoState::new(pose)).1)
            })
            .map(|x| crate::guard::kind_and_depth(&x).1)
            .fold(0.0, f64::max)
    }

    #[test]
    fn a_path_through_the_grown_box_is_bent_around_it_and_a_clear_one_is_kept() {
        let (guard, servo) = cell();
        // From one side of the cube to the other, the finger's lower half at the cube's height: straight
        // through it.
        let start = camera_at(&guard, -0.15, 0.0, 0.07);
        let straight = PosePath::new(&start, &servo.goal().camera_T_gripper, servo.marks());
        assert!(deepest(&guard, &servo, &straight, 200) > 0.02);
        let routed = route(&guard, &servo, &straight);
        assert!(routed.path.bend().norm() > 0.0, "{routed:?}");
        assert_eq!(routed.leaves_at, 0.0);
        // Clear at 4 times the route's own samples, ends kept, marks in view all along.
        assert_eq!(deepest(&guard, &servo, &routed.path, 4 * SAMPLES), 0.0);
        assert!(se3::distance(&routed.path.at(0.0), &start).1 < 1e-12);
        assert!(se3::distance(&routed.path.at(1.0), &servo.goal().camera_T_gripper).1 < 1e-12);
        assert!((0..=100).all(|i| marks_in_view(&k(), &routed.path.at(i as f64 / 100.0), &marks())));
        // High above the cube the straight path stays.
        let high = PosePath::new(
            &camera_at(&guard, -0.15, 0.0, 0.3),
            &camera_at(&guard, 0.15, 0.0, 0.3),
            servo.marks(),
        );
        assert_eq!(route(&guard, &servo, &high), Routed { path: high, leaves_at: 0.0 });
    }

    #[test]
    fn a_start_inside_the_grown_margin_leaves_it_and_says_when() {
        let (guard, servo) = cell();
        // The finger (5 mm half width) beside the cube's side grown by its 2 mm, half as far out as the
        // margin the pose's uncertainty adds: inside the guard's grown keep-out, not in contact.
        let near = camera_at(&guard, -0.05, 0.0, 0.07);
        let grow = guard.growth_m(&near, &servo.filtered_pose_with_std(&ServoState::new(near)).1);
        assert!(grow > 0.002 && grow < 0.02, "{grow}");
        let start = camera_at(&guard, -(0.032 + 0.005 + grow / 2.0), 0.0, 0.07);
        let std = servo.filtered_pose_with_std(&ServoState::new(start)).1;
        assert!(guard.intrusion_at(&start, &std).is_some());
        let away = PosePath::new(&start, &camera_at(&guard, -0.2, 0.0, 0.07), servo.marks());
        let routed = route(&guard, &servo, &away);
        assert!(routed.leaves_at > 0.0 && routed.leaves_at < 1.0, "{routed:?}");
        // Once the route says it is out, every later pose is clear of the guard's margin.
        let later =
            PosePath::new(&routed.path.at(smoothstep(routed.leaves_at)), &routed.path.at(1.0), servo.marks());
        assert_eq!(deepest(&guard, &servo, &later, 100), 0.0);
    }
}

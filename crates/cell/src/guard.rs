//! The keep-out guard of the loop: before a twist is sent, the gripper's motion under it followed by the
//! stop (the deceleration to rest within the acceleration limits, `servo::decelerate_to_rest`) is
//! predicted from the pose the command acts on, and the loop stops instead when that motion would pass
//! below the table or into the object outside the planned approach corridor (`servo::KeepOut`). A pose
//! already inside (the estimate's noise puts a gripper resting at the grasp a few millimetres past it now
//! and then) may move out: only a motion that goes deeper than where it starts is refused.
//!
//! The pose is an estimate: outside the corridor the object's box is grown by `object_sigmas` times the
//! RMS error a gripper point carries (`servo::PoseStd::point_m` of the pose's covariance, at the farthest
//! outline point from G). With one frame's pose at 1 px of pixel noise that is a centimetre or more
//! (mostly along the camera's depth), the size of the relative error between the estimated gripper and
//! the estimated object found on the runs that touched the object with a 2 mm margin alone (2–16 mm,
//! 1–4°), plus `scale_error` times the gripper's distance from the grasp (the intrinsics' scale error,
//! which the pixel noise does not explain). The table's margin grows alike outside the corridor; in the
//! corridor neither grows: the approach to the grasp runs down it to 2 cm above the table. The gripper is
//! checked as its boxes (fingers, palm) whole, by the separating-axis test against the grown object box:
//! its corners alone miss an edge of the object entering a finger's or the palm's face.
//!
//! The stop is reachable: the loop that refuses a twist brakes from the twist last sent, at the
//! acceleration limits (`cell::Controller` after a stop), which is the motion this check predicted for it
//! a period before (that twist for one period, then the deceleration to rest).

use geometry::{Pose, Vec6, se3};
use servo::{Intrusion, KeepOut, OrientedBox, PoseStd, TwistLimits, decelerate_to_rest, steps_to_rest};

/// The keep-out in the arm's base frame W and what the controller needs to place the gripper in it.
#[derive(Debug, Clone, PartialEq)]
pub struct KeepOutGuard {
    /// The table, the object and the approach corridor, in W.
    pub keep_out: KeepOut,
    /// The camera's pose in W as the controller knows it, `base_T_camera`.
    pub base_T_camera: Pose,
    /// The gripper: its fingers and palm as boxes in G (`world_T_box` read as `G_T_box`), checked whole
    /// against the object's box (`servo::KeepOut::intrusion_of_boxes`).
    pub boxes: Vec<OrientedBox>,
    /// Outside the corridor the object's box grows by this many RMS errors of the estimated gripper's
    /// outline points ([`KeepOutGuard::check_estimated`]); 0: the margin of `keep_out` alone.
    pub object_sigmas: f64,
    /// Outside the corridor the object's box (and the table's margin) also grows by this fraction of the
    /// estimated gripper's distance from the grasp: the relative scale error of the controller's
    /// intrinsics, which moves the estimated gripper against the estimated object (both placed with
    /// them) by about that fraction of their distance; 0: none.
    pub scale_error: f64,
}

/// Checks per control period of the predicted motion.
const SUBSTEPS: u32 = 2;

impl KeepOutGuard {
    /// The first intrusion of the motion from `camera_T_gripper` (the pose the command acts on) under
    /// `twist` (G) for one period `dt`, then under the stop; `None` if the motion is clear.
    pub fn check(
        &self,
        camera_T_gripper: &Pose,
        twist: &Vec6,
        limits: &TwistLimits,
        dt: f64,
    ) -> Option<Intrusion> {
        self.check_grown(0.0, camera_T_gripper, twist, limits, dt, None)
    }

    /// [`Self::check`] from an estimated pose with RMS errors `std`: outside the corridor the object's box
    /// and the table's margin grow by [`Self::growth_m`] (a non-finite `std` refuses every motion: nothing
    /// is known of where the gripper is). The motion is also allowed within `allowed` (an intrusion of the
    /// grown keep-out it may stay in: of that kind and no deeper; `None`: nowhere), whether it starts
    /// there or not: a planned path from a start inside the grown margin that leaves it (`cell::route`),
    /// whose per-frame estimates jitter by the pose's noise around it.
    pub fn check_estimated(
        &self,
        camera_T_gripper: &Pose,
        std: &PoseStd,
        twist: &Vec6,
        limits: &TwistLimits,
        dt: f64,
        allowed: Option<Intrusion>,
    ) -> Option<Intrusion> {
        let grow = self.growth_m(camera_T_gripper, std);
        if !grow.is_finite() {
            let unknown = Intrusion::IntoObject { point: 0, depth_m: f64::INFINITY };
            return (*twist != Vec6::zeros()).then_some(unknown);
        }
        self.check_grown(grow, camera_T_gripper, twist, limits, dt, allowed)
    }

    /// The intrusion of the gripper resting at the estimated `camera_T_gripper` with RMS errors `std`,
    /// the keep-out grown outside the corridor by [`Self::growth_m`]; `None` if clear (a non-finite `std`
    /// is an intrusion of infinite depth).
    pub fn intrusion_at(&self, camera_T_gripper: &Pose, std: &PoseStd) -> Option<Intrusion> {
        let grow = self.growth_m(camera_T_gripper, std);
        if !grow.is_finite() {
            return Some(Intrusion::IntoObject { point: 0, depth_m: f64::INFINITY });
        }
        self.keep_out.intrusion_of_boxes_grown(&(self.base_T_camera * camera_T_gripper), &self.boxes, grow)
    }

    /// How much the object's box and the table's margin grow outside the corridor for a gripper estimated
    /// at `camera_T_gripper` with RMS errors `std` (m): `object_sigmas` times the error of the outline
    /// point farthest from G, plus `scale_error` times the estimated gripper's distance from the grasp.
    pub fn growth_m(&self, camera_T_gripper: &Pose, std: &PoseStd) -> f64 {
        let to_grasp = (self.base_T_camera * camera_T_gripper).translation.vector
            - self.keep_out.corridor.world_T_grasp.translation.vector;
        self.object_sigmas * std.point_m(self.reach_m()) + self.scale_error * to_grasp.norm()
    }

    /// The distance of the gripper's farthest corner from G (m).
    pub fn reach_m(&self) -> f64 {
        self.boxes.iter().flat_map(|b| b.corners()).map(|c| c.coords.norm()).fold(0.0, f64::max)
    }

    /// The motion's first intrusion, the keep-out grown by `grow_m` outside the corridor, deeper than
    /// where it starts and than `allowed`.
    fn check_grown(
        &self,
        grow_m: f64,
        camera_T_gripper: &Pose,
        twist: &Vec6,
        limits: &TwistLimits,
        dt: f64,
        allowed: Option<Intrusion>,
    ) -> Option<Intrusion> {
        let intrusion = |pose: &Pose| self.keep_out.intrusion_of_boxes_grown(pose, &self.boxes, grow_m);
        let mut pose = self.base_T_camera * camera_T_gripper;
        let start = deeper(intrusion(&pose), allowed);
        let mut t = *twist;
        let periods = steps_to_rest(twist, limits, dt) + 1;
        for _ in 0..periods {
            if t == Vec6::zeros() {
                break;
            }
            let step = se3::exp(&(t * (dt / SUBSTEPS as f64)));
            for _ in 0..SUBSTEPS {
                pose *= step;
                if let Some(i) = intrusion(&pose)
                    && !no_deeper(&start, &i)
                {
                    return Some(i);
                }
            }
            t = decelerate_to_rest(&t, limits, dt);
        }
        None
    }
}

/// The kind of an intrusion and how deep it is (m).
pub(crate) fn kind_and_depth(i: &Intrusion) -> (u8, f64) {
    match i {
        Intrusion::BelowTable { depth_m, .. } => (0, *depth_m),
        Intrusion::IntoObject { depth_m, .. } => (1, *depth_m),
        Intrusion::PastGrasp { past_m } => (2, *past_m),
    }
}

/// Of two intrusions the deeper one when they are of one kind, else the first (or the one there is).
fn deeper(a: Option<Intrusion>, b: Option<Intrusion>) -> Option<Intrusion> {
    match (a, b) {
        (Some(x), Some(y)) => {
            let ((kx, dx), (ky, dy)) = (kind_and_depth(&x), kind_and_depth(&y));
            Some(if kx == ky && dy > dx { y } else { x })
        }
        (x, y) => x.or(y),
    }
}

/// Whether `i` is of the kind the motion started in and no deeper (within 0.1 mm).
pub(crate) fn no_deeper(start: &Option<Intrusion>, i: &Intrusion) -> bool {
    let (kind, d) = kind_and_depth(i);
    start.as_ref().map(kind_and_depth).is_some_and(|(k0, d0)| k0 == kind && d <= d0 + 1e-4)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tests_support::{corridor_down, down};
    use geometry::Vec3;
    use nalgebra::Translation3;

    /// A 4 cm cube on the table at z = 0 under a camera looking straight down from 1 m; grasped from above.
    fn guard() -> KeepOutGuard {
        let down = down();
        let keep_out = KeepOut::cube_on_table(0.02, 0.003, corridor_down(0.03, 0.15, 0.005));
        let base_T_camera = Pose::from_parts(Translation3::new(0.0, 0.0, 1.0), down);
        // A fingertip 1 cm beyond G and a palm corner behind it (boxes of no extent: points).
        let point = |x: f64, y: f64, z: f64| OrientedBox {
            world_T_box: Pose::translation(x, y, z),
            half_extents: Vec3::zeros(),
        };
        let boxes = vec![point(0.0, 0.0, 0.01), point(0.03, 0.0, -0.05)];
        KeepOutGuard { keep_out, base_T_camera, boxes, object_sigmas: 2.0, scale_error: 0.0 }
    }

    #[test]
    fn a_motion_that_cannot_stop_before_the_table_is_refused_and_a_slow_one_is_not() {
        let g = guard();
        let lim = TwistLimits::default();
        let dt = 0.04;
        // G 5 cm beside the corridor, 3 cm above its grasp height: moving down (+z in G) at 0.25 m/s needs
        // 0.01 m in the first period and 0.031 m to stop: the fingertip (1 cm beyond G, 6 cm over the table)
        // passes into the object's box grown by 3 mm (top at 4.3 cm)...
        let camera_T_base = g.base_T_camera.inverse();
        let beside = camera_T_base
            * Pose::from_parts(
                Translation3::new(0.05, 0.0, 0.07),
                g.keep_out.corridor.world_T_grasp.rotation,
            );
        let fast = Vec6::new(0.0, 0.0, 0.25, 0.0, 0.0, 0.0);
        assert!(g.check(&beside, &fast, &lim, dt).is_none(), "5 cm beside the cube: clear");
        // ...over the cube's edge, outside the corridor (2 cm off its axis): into the object.
        let over_edge = camera_T_base
            * Pose::from_parts(
                Translation3::new(0.02, 0.0, 0.07),
                g.keep_out.corridor.world_T_grasp.rotation,
            );
        assert!(matches!(g.check(&over_edge, &fast, &lim, dt), Some(Intrusion::IntoObject { .. })));
        // The same start at 2 cm/s stops after 0.8 mm: clear.
        let slow = Vec6::new(0.0, 0.0, 0.02, 0.0, 0.0, 0.0);
        assert!(g.check(&over_edge, &slow, &lim, dt).is_none());
        // On the corridor's axis the jaws may enter the box, but not run past the grasp by 5 mm.
        let on_axis = camera_T_base * g.keep_out.corridor.world_T_grasp * Pose::translation(0.0, 0.0, -0.02);
        assert!(g.check(&on_axis, &slow, &lim, dt).is_none());
        assert!(matches!(g.check(&on_axis, &fast, &lim, dt), Some(Intrusion::PastGrasp { .. })));
        // Past the grasp already (a noisy estimate): backing out is allowed, going deeper is not.
        let past = camera_T_base * g.keep_out.corridor.world_T_grasp * Pose::translation(0.0, 0.0, 0.008);
        let back = Vec6::new(0.0, 0.0, -0.05, 0.0, 0.0, 0.0);
        assert!(g.check(&past, &back, &lim, dt).is_none());
        assert!(matches!(g.check(&past, &slow, &lim, dt), Some(Intrusion::PastGrasp { .. })));
        // At rest nothing moves.
        assert!(g.check(&over_edge, &Vec6::zeros(), &lim, dt).is_none());
    }

    #[test]
    fn an_uncertain_pose_keeps_the_gripper_farther_from_the_object_and_the_table_outside_the_corridor() {
        let g = guard();
        let (lim, dt) = (TwistLimits::default(), 0.04);
        let camera_T_base = g.base_T_camera.inverse();
        let down = g.keep_out.corridor.world_T_grasp.rotation;
        // The fingertip 4 mm beyond the cube's side grown by its 3 mm margin (at x = 0.027 against 0.023),
        // below the cube's top, moving toward it at 2 cm/s (it stops 0.9 mm nearer): clear when the pose
        // is exact.
        let beside = camera_T_base * Pose::from_parts(Translation3::new(0.027, 0.0, 0.03), down);
        let toward = Vec6::new(-0.02, 0.0, 0.0, 0.0, 0.0, 0.0);
        let slow = Vec6::new(0.0, 0.0, 0.02, 0.0, 0.0, 0.0);
        let exact = PoseStd::default();
        assert!(g.check_estimated(&beside, &exact, &toward, &lim, dt, None).is_none());
        // Known to 0.4 mm RMS (2 sigmas: 0.8 mm more margin): still clear of the 4 mm gap; to 3 mm:
        // refused (6 mm more).
        let mm = |t: f64| PoseStd { translation_m: t * 1e-3, rotation_rad: 0.0 };
        assert!(g.check_estimated(&beside, &mm(0.4), &toward, &lim, dt, None).is_none());
        assert!(matches!(
            g.check_estimated(&beside, &mm(3.0), &toward, &lim, dt, None),
            Some(Intrusion::IntoObject { .. })
        ));
        // The rotation's part: the palm corner 5.8 cm from G at 0.05 rad RMS is 2.9 mm, 5.8 mm at 2 sigmas.
        let rot = PoseStd { translation_m: 0.0, rotation_rad: 0.05 };
        assert!(g.check_estimated(&beside, &rot, &toward, &lim, dt, None).is_some());
        // Nothing known: every motion refused, rest allowed.
        let lost = PoseStd { translation_m: f64::NAN, rotation_rad: 0.0 };
        assert!(g.check_estimated(&beside, &lost, &slow, &lim, dt, None).is_some());
        assert!(g.check_estimated(&beside, &lost, &Vec6::zeros(), &lim, dt, None).is_none());
        // Far from the object over the table (the fingertip 3 cm above it) the table's margin grows alike
        // outside the corridor: known to 5 mm RMS (1 cm more margin) clear, to 20 mm (4 cm) refused.
        let over_table = camera_T_base * Pose::from_parts(Translation3::new(0.3, 0.0, 0.04), down);
        assert!(g.check_estimated(&over_table, &mm(5.0), &slow, &lim, dt, None).is_none());
        assert!(matches!(
            g.check_estimated(&over_table, &mm(20.0), &slow, &lim, dt, None),
            Some(Intrusion::BelowTable { .. })
        ));
        // On the corridor's axis the approach goes on whatever the uncertainty.
        let on_axis = camera_T_base * g.keep_out.corridor.world_T_grasp * Pose::translation(0.0, 0.0, -0.02);
        assert!(g.check_estimated(&on_axis, &mm(20.0), &slow, &lim, dt, None).is_none());
    }
}

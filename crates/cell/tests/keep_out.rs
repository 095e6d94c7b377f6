//! The keep-out in the loop, on a free-flying gripper whose marks are seen exactly (each sent twist acts
//! for one period, `camera_T_gripper · exp(T dt)`): over random starts around a cube on the table, every
//! twist the controller sends, braking after a keep-out stop included, is within the speed limits and
//! within the acceleration limits of the one before; a stop brakes to rest; and with an exact pose the
//! gripper never enters the keep-out (the boxes of its fingers against the object's box, the table).

use cell::{CellConfig, Controller, Frame, Goals, KeepOutGuard, Observation, Status, StopReason};
use geometry::{Intrinsics, Point2, Point3, Pose, Vec3, Vec6, se3};
use nalgebra::{Translation3, UnitQuaternion};
use proptest::prelude::*;
use servo::{Corridor, KeepOut, OrientedBox};

fn k() -> Intrinsics {
    Intrinsics::new(800.0, 800.0, 320.0, 240.0, 640, 480)
}

fn marks() -> [Point3; 4] {
    [
        Point3::new(0.04, 0.0, -0.06),
        Point3::new(0.0, 0.04, -0.06),
        Point3::new(-0.04, 0.0, -0.045),
        Point3::new(0.0, -0.04, -0.03),
    ]
}

fn project(camera_T_gripper: &Pose) -> [Point2; 4] {
    servo::project_marks(&k(), camera_T_gripper, &marks()).unwrap()
}

/// The camera 0.8 m above the table looking down (W: table top z = 0, up +z); a 4 cm cube at the origin,
/// grasped from above (G's +z down), its fingers 2 cm boxes 3 cm apart.
fn cell() -> (Pose, KeepOutGuard, Pose) {
    let down = UnitQuaternion::from_axis_angle(&Vec3::x_axis(), std::f64::consts::PI);
    let base_T_camera = Pose::from_parts(Translation3::new(0.0, 0.0, 0.8), down);
    let base_T_grasp = Pose::from_parts(Translation3::new(0.0, 0.0, 0.03), down);
    let finger = |y: f64| OrientedBox {
        world_T_box: Pose::translation(0.0, y, 0.0),
        half_extents: Vec3::new(0.01, 0.004, 0.01),
    };
    let keep_out = KeepOut::cube_on_table(
        0.02,
        0.002,
        Corridor {
            world_T_grasp: base_T_grasp,
            radius_m: 0.01,
            max_angle_rad: 0.1,
            length_m: 0.15,
            overshoot_m: 0.005,
        },
    );
    let guard = KeepOutGuard {
        keep_out,
        base_T_camera,
        boxes: vec![finger(0.03), finger(-0.03)],
        object_sigmas: 2.0,
        scale_error: 0.0,
    };
    (base_T_camera, guard, base_T_grasp)
}

fn norms(t: &Vec6) -> (f64, f64) {
    (t.fixed_rows::<3>(0).norm(), t.fixed_rows::<3>(3).norm())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn every_twist_is_within_the_limits_a_stop_brakes_to_rest_and_the_keep_out_holds(
        offset in prop::array::uniform3(-0.12..0.12f64),
        height in 0.03..0.2f64,
        turn in prop::array::uniform3(-0.6..0.6f64),
    ) {
        let (base_T_camera, guard, base_T_grasp) = cell();
        let camera_T_base = base_T_camera.inverse();
        let start_W = Pose::from_parts(
            Translation3::new(offset[0], offset[1], 0.03 + height + offset[2].abs()),
            base_T_grasp.rotation * UnitQuaternion::from_scaled_axis(Vec3::from(turn)),
        );
        prop_assume!(guard.keep_out.intrusion_of_boxes(&start_W, &guard.boxes).is_none());
        let goals = Goals::from_images(&k(), &marks(), None, &project(&(camera_T_base * base_T_grasp))).unwrap();
        let config = CellConfig::default();
        let (lim, dt) = (config.servo.limits, config.servo.period_s);
        let mut c = Controller::new(config, goals, k(), marks()).unwrap().with_keep_out(guard.clone());
        let mut g = camera_T_base * start_W;
        let mut previous = Vec6::zeros();
        let mut stopped_at = None;
        for i in 0..400 {
            let frame = Frame { stamp_s: i as f64 * dt, observation: Observation::Marks(project(&g).map(Some)), joints: None };
            let out = c.on_frame(&frame);
            let t = out.twist.to_vector();
            let (v, w) = norms(&t);
            let (dv, dw) = norms(&(t - previous));
            prop_assert!(v <= lim.linear_speed + 1e-12 && w <= lim.angular_speed + 1e-12, "frame {i}: {v} m/s, {w} rad/s");
            prop_assert!(dv <= lim.linear_accel * dt + 1e-9 && dw <= lim.angular_accel * dt + 1e-9,
                "frame {i}: {dv} m/s, {dw} rad/s in one period");
            if let Status::Stopped(r) = out.status {
                prop_assert!(matches!(r, StopReason::KeepOut(_) | StopReason::Servo(_)), "{r:?}");
                let at = *stopped_at.get_or_insert(i);
                // Braking, and at rest within the deceleration from the speed limits.
                let fastest = Vec6::new(lim.linear_speed, 0.0, 0.0, lim.angular_speed, 0.0, 0.0);
                prop_assert!(i - at <= servo::steps_to_rest(&fastest, &lim, dt) as usize, "{} periods", i - at);
                if t == Vec6::zeros() {
                    break;
                }
            } else if out.status == Status::Converged {
                break;
            }
            g *= se3::exp(&(t * dt));
            previous = t;
            let world_T_g = base_T_camera * g;
            prop_assert!(
                guard.keep_out.intrusion_of_boxes(&world_T_g, &guard.boxes).is_none(),
                "frame {i}: the gripper entered the keep-out at {world_T_g:?}"
            );
        }
    }
}

#[test]
fn a_goal_past_the_grasp_brakes_through_the_holds_then_stops_short_of_the_overshoot() {
    let (base_T_camera, guard, base_T_grasp) = cell();
    let camera_T_base = base_T_camera.inverse();
    // The goal 2 cm past the grasp along the approach (the corridor allows 5 mm); the start on the axis
    // 6 cm before it.
    let past = base_T_grasp * Pose::translation(0.0, 0.0, 0.02);
    let goals = Goals::from_images(&k(), &marks(), None, &project(&(camera_T_base * past))).unwrap();
    let config = CellConfig::default();
    let (lim, dt) = (config.servo.limits, config.servo.period_s);
    let mut c = Controller::new(config, goals, k(), marks()).unwrap().with_keep_out(guard.clone());
    let mut g = camera_T_base * base_T_grasp * Pose::translation(0.0, 0.0, -0.06);
    let (mut previous, mut braking, mut stop) = (Vec6::zeros(), 0, None);
    for i in 0..600 {
        let frame = Frame {
            stamp_s: i as f64 * dt,
            observation: Observation::Marks(project(&g).map(Some)),
            joints: None,
        };
        let out = c.on_frame(&frame);
        let t = out.twist.to_vector();
        let (dv, dw) = norms(&(t - previous));
        assert!(dv <= lim.linear_accel * dt + 1e-9 && dw <= lim.angular_accel * dt + 1e-9, "frame {i}");
        if let Status::Stopped(r) = out.status {
            stop.get_or_insert(r);
        } else if norms(&t).0 < norms(&previous).0 - 1e-12 {
            braking += 1;
        }
        if stop.is_some() && t == Vec6::zeros() {
            break;
        }
        g *= se3::exp(&(t * dt));
        previous = t;
        let along = (base_T_grasp.inverse() * base_T_camera * g).translation.z;
        assert!(along <= guard.keep_out.corridor.overshoot_m, "frame {i}: {along} m past the grasp");
    }
    assert!(matches!(stop, Some(StopReason::KeepOut(servo::Intrusion::PastGrasp { .. }))), "{stop:?}");
    assert!(braking >= cell::controller::PAST_GRASP_HOLDS, "{braking} braking periods before the stop");
}

//! A camera-only controller (no joint readings): a plate with 4 printed disks (coplanar, an irregular
//! quadrilateral) starting far from the goal is labelled near the goal pose and servoed there from images;
//! a missing mark gives a zero twist. The gripper flies free in the test (each twist acts for one period,
//! `camera_T_gripper · exp(T dt)`); images are drawn here.

use cell::{CameraOnly, CellConfig, Controller, Frame, Goals, Observation, Status, StopReason};
use geometry::{Intrinsics, Point2, Pose, Vec3, se3};
use nalgebra::{Translation3, UnitQuaternion};
use testkit::plates::irregular_plate as plate;
use vision::GrayImage;

fn k() -> Intrinsics {
    Intrinsics::new(800.0, 800.0, 319.5, 239.5, 640, 480)
}

fn goal_pose() -> Pose {
    Pose::translation(0.0, 0.0, 0.5)
}

fn controller(rules: Option<CameraOnly>) -> Controller {
    let s = servo::project_marks(&k(), &goal_pose(), &plate()).unwrap();
    let goals = Goals::from_images(&k(), &plate(), None, &s).unwrap();
    let c = Controller::new(CellConfig::default(), goals, k(), plate()).unwrap();
    match rules {
        Some(r) => c.camera_only(r),
        None => c,
    }
}

fn image_of(s: &[Point2; 4], r: f64) -> GrayImage {
    GrayImage::from_vec(640, 480, testkit::disks::draw_disks(640, 480, 25, 225, s, r)).unwrap()
}

fn start(axis: [f64; 3], angle_deg: f64, shift: [f64; 3]) -> Pose {
    let turn = UnitQuaternion::from_scaled_axis(Vec3::from(axis).normalize() * angle_deg.to_radians());
    let g = goal_pose();
    Pose::from_parts(Translation3::from(g.translation.vector + Vec3::from(shift)), g.rotation * turn)
}

#[test]
fn a_plate_60_deg_off_is_labelled_near_the_goal_and_servoed_there() {
    let dt = CellConfig::default().servo.period_s;
    for (axis, angle, shift) in [
        ([0.0, 0.0, 1.0], 60.0, [0.03, -0.02, 0.0]),
        ([1.0, 0.0, 0.0], 50.0, [-0.02, 0.03, 0.04]),
        ([0.5, -1.0, 0.3], 40.0, [0.04, 0.02, -0.03]),
    ] {
        let mut g = start(axis, angle, shift);
        // Without the camera-only rules there is no prior: coplanar marks cannot be labelled.
        let first = image_of(&servo::project_marks(&k(), &g, &plate()).unwrap(), 6.0);
        let frame = Frame { stamp_s: 0.0, observation: Observation::Image(&first), joints: None };
        assert_eq!(controller(None).on_frame(&frame).status, Status::Stopped(StopReason::MarksNotLabelled));
        let mut c = controller(Some(CameraOnly::default()));
        let mut status = Status::Running;
        for i in 0..600 {
            let s = servo::project_marks(&k(), &g, &plate()).unwrap();
            let img = image_of(&s, 6.0);
            let out = c.on_frame(&Frame {
                stamp_s: i as f64 * dt,
                observation: Observation::Image(&img),
                joints: None,
            });
            status = out.status;
            if status != Status::Running {
                break;
            }
            if i == 0 {
                for j in 0..4 {
                    let m = out.measured[j].expect("every mark found");
                    assert!(
                        (m - s[j]).norm() < 0.5,
                        "axis {axis:?}: mark {j} labelled at {m}, is at {}",
                        s[j]
                    );
                }
            }
            g *= se3::exp(&(out.twist.to_vector() * dt));
        }
        assert_eq!(status, Status::Converged, "axis {axis:?} {angle} deg");
        let (dr, dt_m) = se3::distance(&g, &goal_pose());
        assert!(dr < 0.01 && dt_m < 0.002, "axis {axis:?}: {dr} rad, {dt_m} m from the goal");
    }
}

#[test]
fn a_missing_mark_gives_a_zero_twist_in_a_camera_only_cell() {
    let g = start([0.0, 1.0, 0.0], 20.0, [0.02, 0.0, 0.0]);
    let s = servo::project_marks(&k(), &g, &plate()).unwrap();
    let mut hidden = s.map(Some);
    hidden[2] = None;
    for (rules, zero) in [(None, false), (Some(CameraOnly::default()), true)] {
        let mut c = controller(rules);
        let out =
            c.on_frame(&Frame { stamp_s: 0.0, observation: Observation::Marks(s.map(Some)), joints: None });
        let before = out.twist.to_vector().norm();
        assert!(before > 0.0);
        let out = c.on_frame(&Frame { stamp_s: 0.04, observation: Observation::Marks(hidden), joints: None });
        assert_eq!(out.status, Status::Running);
        let after = out.twist.to_vector().norm();
        if zero {
            assert_eq!(after, 0.0, "camera only: a zero twist");
        } else {
            // Otherwise the twist decelerates toward rest within the acceleration limits; it never grows.
            assert!(after <= before, "decelerating: {after} after {before}");
        }
    }
}

//! The controller on its own: a free-flying gripper integrated in the test (each twist acts for one
//! period, `camera_T_gripper · exp(T dt)`), marks projected through the test's pinhole, and images drawn
//! here (anti-aliased disks), with no simulator.

use cell::{CellConfig, Controller, Frame, Goals, Observation, Phase, Status, StopReason};
use geometry::{Intrinsics, Point2, Point3, Pose, Vec3, se3};
use nalgebra::{Translation3, UnitQuaternion};
use vision::GrayImage;

fn k() -> Intrinsics {
    Intrinsics::new(800.0, 790.0, 320.0, 240.0, 640, 480)
}

fn marks() -> [Point3; 4] {
    [
        Point3::new(0.04, 0.0, 0.0),
        Point3::new(0.0, 0.04, 0.0),
        Point3::new(-0.04, 0.0, 0.015),
        Point3::new(0.0, -0.04, 0.03),
    ]
}

fn pose(x: f64, y: f64, z: f64, r: [f64; 3]) -> Pose {
    Pose::from_parts(Translation3::new(x, y, z), UnitQuaternion::from_scaled_axis(Vec3::from(r)))
}

/// The pinhole projection of the marks at `camera_T_gripper`, written out here.
fn project(camera_T_gripper: &Pose) -> [Point2; 4] {
    let k = k();
    marks().map(|b| {
        let p = camera_T_gripper * b;
        Point2::new(k.fx * p.x / p.z + k.cx, k.fy * p.y / p.z + k.cy)
    })
}

fn marks_frame(t: f64, s: [Point2; 4]) -> Frame<'static> {
    Frame { stamp_s: t, observation: Observation::Marks(s.map(Some)), joints: None }
}

fn controller(pre: Option<&Pose>, grasp: &Pose, config: CellConfig) -> Controller {
    let pre_s = pre.map(project);
    let goals = Goals::from_images(&k(), &marks(), pre_s.as_ref(), &project(grasp)).unwrap();
    Controller::new(config, goals, k(), marks()).unwrap()
}

/// Runs the free-flying gripper from `start` until the controller leaves `Running`; the final pose and
/// status, and the phases seen.
fn fly(c: &mut Controller, start: Pose, frames: usize) -> (Pose, Status, Vec<Phase>) {
    let dt = CellConfig::default().servo.period_s;
    let mut g = start;
    let mut phases = Vec::new();
    for i in 0..frames {
        let out = c.on_frame(&marks_frame(i as f64 * dt, project(&g)));
        phases.push(out.phase);
        match out.status {
            Status::Running => g *= se3::exp(&(out.twist.to_vector() * dt)),
            Status::PreGraspReached => {}
            s => return (g, s, phases),
        }
    }
    (g, c.status(), phases)
}

#[test]
fn it_servos_to_the_pre_grasp_then_to_the_grasp() {
    let grasp = pose(0.0, 0.02, 0.55, [0.1, -0.2, 0.3]);
    let pre = grasp * Pose::translation(0.0, 0.0, -0.05);
    let mut c = controller(Some(&pre), &grasp, CellConfig::default());
    let start = pose(0.05, -0.03, 0.62, [0.4, 0.1, -0.2]);
    let (g, status, phases) = fly(&mut c, start, 5000);
    assert_eq!(status, Status::Converged);
    assert_eq!(c.phase(), Phase::Close);
    assert_eq!(phases.first(), Some(&Phase::PreGrasp));
    assert!(phases.contains(&Phase::Grasp));
    let (rot, trans) = se3::distance(&g, &grasp);
    assert!(trans < 1e-4 && rot < 1e-3, "final pose off by {trans} m, {rot} rad");
    // Converged: zero twist from now on, whatever comes in.
    let out = c.on_frame(&marks_frame(1e3, project(&start)));
    assert_eq!(out.status, Status::Converged);
    assert_eq!(out.twist.to_vector().norm(), 0.0);
}

#[test]
fn a_missing_mark_decelerates_to_rest_then_stops_the_loop() {
    let grasp = pose(0.0, 0.0, 0.5, [0.0, 0.0, 0.0]);
    let config = CellConfig { max_lost_frames: 3, ..CellConfig::default() };
    let limits = config.servo.limits;
    let dt = config.servo.period_s;
    let mut c = controller(None, &grasp, config);
    let start = pose(0.03, 0.0, 0.55, [0.0, 0.2, 0.0]);
    let first = c.on_frame(&marks_frame(0.0, project(&start)));
    assert_eq!(first.status, Status::Running);
    let mut previous = first.twist.to_vector();
    assert!(previous.norm() > 0.0);
    let mut partial = project(&start).map(Some);
    partial[2] = None;
    for i in 1..=3 {
        let out =
            c.on_frame(&Frame { stamp_s: i as f64, observation: Observation::Marks(partial), joints: None });
        assert_eq!(out.status, Status::Running);
        // The stop within the acceleration limits, not the last twist held (no dead reckoning at speed).
        let t = out.twist.to_vector();
        assert_eq!(t, servo::decelerate_to_rest(&previous, &limits, dt), "frame {i}");
        assert!(t.norm() < previous.norm() || t.norm() == 0.0);
        assert!(out.step.is_none());
        previous = t;
    }
    let out = c.on_frame(&Frame { stamp_s: 4.0, observation: Observation::Marks(partial), joints: None });
    assert_eq!(out.status, Status::Stopped(StopReason::MarksLost { frames: 4 }));
    assert_eq!(out.twist.to_vector().norm(), 0.0);
    assert_eq!(c.frames_with_lost_mark(), 4);
    assert_eq!(c.iterations(), 1);
}

#[test]
fn a_dropped_frame_decelerates_and_the_frame_budget_stops() {
    let grasp = pose(0.0, 0.0, 0.5, [0.0, 0.0, 0.0]);
    let config = CellConfig { max_frames: Some(3), ..CellConfig::default() };
    let mut c = controller(None, &grasp, config);
    let start = pose(0.03, 0.01, 0.55, [0.1, 0.0, 0.0]);
    let a = c.on_frame(&marks_frame(0.0, project(&start)));
    let b = c.on_frame(&Frame { stamp_s: 0.04, observation: Observation::Missing, joints: None });
    let d = CellConfig::default().servo;
    assert_eq!(b.twist.to_vector(), servo::decelerate_to_rest(&a.twist.to_vector(), &d.limits, d.period_s));
    assert_eq!(b.measured, [None; 4]);
    let last = c.on_frame(&marks_frame(0.08, project(&start)));
    // The third command is the last one the budget allows: it is sent, and the loop is stopped after it.
    assert_eq!(last.status, Status::Running);
    assert_eq!(c.status(), Status::Stopped(StopReason::FrameBudget));
    let after = c.on_frame(&marks_frame(0.12, project(&start)));
    assert_eq!(after.status, Status::Stopped(StopReason::FrameBudget));
    assert_eq!(after.twist.to_vector().norm(), 0.0);
}

#[test]
fn bad_parameters_are_refused_and_bad_marks_stop() {
    let grasp = pose(0.0, 0.0, 0.5, [0.0, 0.0, 0.0]);
    let goals = Goals::from_images(&k(), &marks(), None, &project(&grasp)).unwrap();
    let mut bad = CellConfig::default();
    bad.servo.period_s = -1.0;
    assert!(Controller::new(bad, goals, k(), marks()).is_err());
    let bad_k = Intrinsics { fx: 0.0, ..k() };
    assert!(Controller::new(CellConfig::default(), goals, bad_k, marks()).is_err());
    let mut nan = marks();
    nan[1].x = f64::NAN;
    assert!(Controller::new(CellConfig::default(), goals, k(), nan).is_err());
    // Measured marks at infinity: no pose to start from.
    let mut c = Controller::new(CellConfig::default(), goals, k(), marks()).unwrap();
    let out = c.on_frame(&marks_frame(0.0, [Point2::new(f64::INFINITY, 0.0); 4]));
    assert!(matches!(out.status, Status::Stopped(StopReason::NoInitialPose(_))));
}

/// A gray frame with the marks at `s` as bright disks of radius `r` px (4x4 supersampled edges) on a dark
/// background.
fn draw(s: &[Point2; 4], r: f64) -> GrayImage {
    let (w, h) = (k().width as usize, k().height as usize);
    let mut img = GrayImage::filled(w, h, 30);
    for p in s {
        let (u0, u1) = ((p.x - r - 2.0).floor() as usize, (p.x + r + 2.0).ceil() as usize);
        let (v0, v1) = ((p.y - r - 2.0).floor() as usize, (p.y + r + 2.0).ceil() as usize);
        for v in v0..=v1.min(h - 1) {
            for u in u0..=u1.min(w - 1) {
                let mut inside = 0;
                for a in 0..4 {
                    for b in 0..4 {
                        let du = u as f64 - 0.375 + 0.25 * a as f64 - p.x;
                        let dv = v as f64 - 0.375 + 0.25 * b as f64 - p.y;
                        inside += (du * du + dv * dv <= r * r) as u32;
                    }
                }
                img.set(u, v, (30 + inside * 200 / 16) as u8);
            }
        }
    }
    img
}

#[test]
fn in_images_it_finds_labels_and_tracks_the_marks() {
    let grasp = pose(0.0, 0.0, 0.5, [0.0, 0.0, 0.0]);
    let mut c = controller(None, &grasp, CellConfig::default());
    let dt = CellConfig::default().servo.period_s;
    let mut g = pose(0.02, -0.01, 0.52, [0.15, -0.1, 0.2]);
    for i in 0..40 {
        let s = project(&g);
        let img = draw(&s, 6.0);
        let out = c.on_frame(&Frame {
            stamp_s: i as f64 * dt,
            observation: Observation::Image(&img),
            joints: None,
        });
        if out.status == Status::Converged {
            // Tracked all the way: the servo reached the goal from the marks it found and followed.
            assert!(i >= 10, "converged at frame {i}");
            break;
        }
        assert_eq!(out.status, Status::Running, "frame {i}");
        for j in 0..4 {
            let m = out.measured[j].expect("every mark seen");
            assert!((m - s[j]).norm() < 0.3, "frame {i} mark {j}: {m} against {}", s[j]);
        }
        assert_eq!(out.timing.marks.detect_s.is_some(), i == 0);
        assert_eq!(out.timing.marks.track_s.is_some(), i > 0);
        g *= se3::exp(&(out.twist.to_vector() * dt));
    }
    let blank = GrayImage::filled(640, 480, 30);
    let mut fresh = controller(None, &grasp, CellConfig::default());
    let out = fresh.on_frame(&Frame { stamp_s: 0.0, observation: Observation::Image(&blank), joints: None });
    assert_eq!(out.status, Status::Stopped(StopReason::MarksNotFound));
}

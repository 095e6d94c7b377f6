//! The whole frame of the servo loop, 4 marks: the marks tracked in a 640×480 image (`vision::marks::Tracker`),
//! the gripper's pose tracked warm from them (`estimation::pose::track`) and the control law
//! (`servo::Servo::step`, `current`, the filtered stop). The frames are the servo's reference frame
//! (`testkit::servo_frame`): its marks drawn as disks of radius 8 px, alternating with the same marks one
//! control period earlier, so the tracker's constant-velocity prediction is off by the motion of a period.
//! Each target runs in wall time (`frame`) and in the thread's CPU time (`cpu/frame`).
//!
//! `cargo bench -p servograsp-cell --bench frame -- --warm-up-time 1 --measurement-time 3`

use benchtime::CpuTime;
use criterion::Criterion;
use criterion::measurement::Measurement;
use geometry::Point2;
use servo::{Goal, JacobianMode, ParaperspectiveTracker, Servo, ServoConfig, ServoState, project_marks};
use std::hint::black_box;
use testkit::servo_frame::{StepFrame, step_frame};
use vision::GrayImage;
use vision::marks::{Blob, Detector, MarkConfig, Tracker};

/// The marks at `centres` as disks (radius 8 px, 220 on 40).
fn frame(centres: &[Point2; 4]) -> GrayImage {
    let (w, h) = (640, 480);
    GrayImage::from_vec(w, h, testkit::disks::draw_disks(w, h, 40, 220, centres, 8.0))
        .expect("the frame's size")
}

/// The detected blobs in the marks' order (nearest to each expected pixel).
fn labelled(blobs: &[Blob], expected: &[Point2; 4]) -> Vec<Blob> {
    expected
        .iter()
        .map(|e| {
            *blobs
                .iter()
                .min_by(|a, b| (a.centre - e).norm().total_cmp(&(b.centre - e).norm()))
                .expect("4 marks detected")
        })
        .collect()
}

fn bench_wall(c: &mut Criterion) {
    bench(c, "");
}

fn bench_cpu(c: &mut Criterion<CpuTime>) {
    bench(c, "cpu/");
}

fn bench<M: Measurement + 'static>(c: &mut Criterion<M>, prefix: &str) {
    let StepFrame { intrinsics: k, marks, camera_T_goal, goal_image, image, previous, .. } = step_frame();
    let before = project_marks(&k, &previous, &marks).expect("the marks in front of the camera");
    let frames = [frame(&image), frame(&before)];
    let cfg = MarkConfig::default();
    let blobs = Detector::new(&cfg).expect("default mark configuration").detect(&frames[0]);
    let mut tracker = Tracker::new(&labelled(&blobs, &image), &cfg).expect("4 marks");
    let servo = Servo {
        config: ServoConfig { mode: JacobianMode::Current, noise_px: 0.5, ..Default::default() },
        marks,
        intrinsics: k,
        goal: Goal { image: goal_image, camera_T_gripper: camera_T_goal },
    };
    let mut warm = ServoState::new(previous);
    servo.step(&mut warm, &image, &mut ParaperspectiveTracker::default());
    warm.camera_T_gripper = previous;
    let mut pose_tracker = ParaperspectiveTracker::default();
    let mut group = c.benchmark_group(format!("{prefix}frame"));
    let mut flip = false;
    group.bench_function("track_marks_pose_law_4_marks", |b| {
        b.iter(|| {
            flip = !flip;
            let seen = tracker.update(black_box(&frames[usize::from(flip)]), None);
            let mut pixels = [Point2::origin(); 4];
            for (p, s) in pixels.iter_mut().zip(seen) {
                *p = s.expect("every mark tracked");
            }
            let mut state = warm;
            black_box(servo.step(&mut state, &pixels, &mut pose_tracker))
        })
    });
    group.bench_function("track_marks_4_marks", |b| {
        b.iter(|| {
            flip = !flip;
            black_box(tracker.update(black_box(&frames[usize::from(flip)]), None).iter().flatten().count())
        })
    });
    group.finish();
}

benchtime::wall_and_cpu_main!(bench_wall, bench_cpu);

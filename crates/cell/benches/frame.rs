//! The whole frame of the servo loop, 4 marks: the marks tracked in a 640×480 image (`vision::marks::Tracker`),
//! the gripper's pose tracked warm from them (`estimation::pose::track`) and the control law
//! (`servo::Servo::step`, `current`, the filtered stop). The frames are the servo's reference frame
//! (`testkit::servo_frame`): its marks drawn as noisy disks of radius 8 px, alternating with the same marks one
//! control period earlier; the tracker is given the loop's prediction of the marks' pixels, as the cell
//! runtime gives it.
//! Each target runs in wall time (`frame`) and in the thread's CPU time (`cpu/frame`).
//!
//! `cargo bench -p servograsp-cell --bench frame -- --warm-up-time 1 --measurement-time 3`

use criterion::Criterion;
use criterion::measurement::Measurement;
use geometry::Point2;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use servo::{Goal, JacobianMode, ParaperspectiveTracker, Servo, ServoConfig, ServoState, project_marks};
use std::hint::black_box;
use testkit::servo_frame::{StepFrame, step_frame};
use vision::GrayImage;
use vision::marks::{Blob, Detector, MarkConfig, Tracker};

/// The marks at `centres` as disks of radius 8 px (220 on 40, box-filtered by 8×8 supersampling) with
/// Gaussian noise of 5 gray levels: the frames of the mark tracker's own benchmark (docs/marks.md).
fn frame(centres: &[Point2; 4], seed: u64) -> GrayImage {
    let (w, h) = (640, 480);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut img = GrayImage::filled(w, h, 0);
    for v in 0..h {
        for u in 0..w {
            let mut val = 40.0;
            for c in centres {
                let (du, dv) = (u as f64 - c.x, v as f64 - c.y);
                if du.abs() <= 10.0 && dv.abs() <= 10.0 {
                    val += 180.0 * testkit::disk::subpixels_inside(du, dv, 8.0, 8) as f64 / 64.0;
                }
            }
            let noisy = val + 5.0 * testkit::pose_setup::gaussian(&mut rng);
            img.set(u, v, noisy.round().clamp(0.0, 255.0) as u8);
        }
    }
    img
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

fn bench<M: Measurement + 'static>(c: &mut Criterion<M>, prefix: &str) {
    let StepFrame { intrinsics: k, marks, camera_T_goal, goal_image, image, previous, .. } = step_frame();
    let before = project_marks(&k, &previous, &marks).expect("the marks in front of the camera");
    let shift = (0..4).map(|j| (image[j] - before[j]).norm()).fold(0.0, f64::max);
    eprintln!("the marks move by up to {shift:.2} px between the two frames");
    let frames = [frame(&image, 1), frame(&before, 2)];
    let cfg = MarkConfig::default();
    let mut detector = Detector::new(&cfg).expect("default mark configuration");
    let blobs = detector.detect(&frames[0]);
    let mut tracker = Tracker::new(&labelled(blobs, &image), &cfg).expect("4 marks");
    let servo = Servo::new(
        ServoConfig { mode: JacobianMode::Current, noise_px: 0.5, ..Default::default() },
        marks,
        k,
        Goal { image: goal_image, camera_T_gripper: camera_T_goal },
    )
    .unwrap();
    let mut warm = ServoState::new(previous);
    servo.step(&mut warm, &image, &mut ParaperspectiveTracker::default());
    warm.camera_T_gripper = previous;
    let mut pose_tracker = ParaperspectiveTracker::default();
    // What the loop predicts for each frame (the cell hands the tracker the marks' pixels at the predicted
    // pose): within a few tenths of a pixel of the drawn marks.
    let truth = project_marks(&k, &step_frame().camera_T_gripper, &marks).expect("in front");
    let predicted = [truth, before.map(|p| p + nalgebra::Vector2::new(0.3, -0.2))];
    let mut group = c.benchmark_group(format!("{prefix}frame"));
    let mut flip = false;
    group.bench_function("whole_frame_4_marks", |b| {
        b.iter(|| {
            flip = !flip;
            let f = usize::from(flip);
            let seen = tracker.update(black_box(&frames[f]), Some(&predicted[f]));
            let mut pixels = [Point2::origin(); 4];
            for (p, s) in pixels.iter_mut().zip(seen) {
                *p = s.expect("every mark tracked");
            }
            let mut state = warm;
            black_box(servo.step(&mut state, &pixels, &mut pose_tracker))
        })
    });
    group.bench_function("track_marks_4_marks_predicted", |b| {
        b.iter(|| {
            flip = !flip;
            let f = usize::from(flip);
            black_box(tracker.update(black_box(&frames[f]), Some(&predicted[f])).iter().flatten().count())
        })
    });
    // Without a prediction: the tracker's constant-velocity guess is off by twice the motion between the
    // two frames (the worst case of a back-and-forth).
    group.bench_function("track_marks_4_marks_unpredicted", |b| {
        b.iter(|| {
            flip = !flip;
            black_box(tracker.update(black_box(&frames[usize::from(flip)]), None).iter().flatten().count())
        })
    });
    group.finish();
}

benchtime::prefixed_main!(bench);

//! CPU time per call of the pose estimators, read from the kernel's per-thread run-time accounting
//! (`/proc/thread-self/schedstat`, Linux), so that the figure does not include time the thread spent waiting
//! for a core on a loaded machine (criterion measures wall time). Same problems as `benches/pose.rs`.
//! Run by hand, in release: `cargo run --release -p servograsp-estimation --example pose_cpu_time`.

use estimation::pose::reference::{gaussian, random_pose};
use estimation::pose::{self, PoseOptions, RobustOptions};
use geometry::{Intrinsics, Point2, Point3, Pose};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;

/// Nanoseconds this thread has run on a CPU.
fn cpu_ns() -> u64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|v| v.parse().ok()))
        .expect("/proc/thread-self/schedstat (Linux) is readable")
}

fn noisy(k: &Intrinsics, pose: &Pose, model: &[Point3], rng: &mut ChaCha8Rng) -> Vec<Point2> {
    model
        .iter()
        .map(|p| {
            let q = k.project(&(pose * p)).unwrap();
            Point2::new(q.x + 0.5 * gaussian(rng), q.y + 0.5 * gaussian(rng))
        })
        .collect()
}

/// Median over `rounds` of the CPU time per call of `f` over `calls` calls (cycling through problems).
fn measure(name: &str, calls: usize, mut f: impl FnMut(usize)) {
    let mut per_call: Vec<f64> = (0..7)
        .map(|_| {
            let t0 = cpu_ns();
            for i in 0..calls {
                f(i);
            }
            (cpu_ns() - t0) as f64 / calls as f64
        })
        .collect();
    per_call.sort_by(f64::total_cmp);
    println!("| {name} | {:.0} | {:.0} | {:.0} |", per_call[3], per_call[0], per_call[6]);
}

fn main() {
    let k = Intrinsics::centred(800.0, 640, 480);
    let s = 0.1 / (2.0 * 2f64.sqrt());
    let tetra =
        [Point3::new(s, s, s), Point3::new(s, -s, -s), Point3::new(-s, s, -s), Point3::new(-s, -s, s)];
    let square = [
        Point3::new(-0.05, -0.05, 0.0),
        Point3::new(0.05, -0.05, 0.0),
        Point3::new(0.05, 0.05, 0.0),
        Point3::new(-0.05, 0.05, 0.0),
    ];
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let step = geometry::se3::exp(&geometry::Vec6::new(0.002, -0.001, 0.003, 0.01, -0.008, 0.012));
    let tetra_problems: Vec<([Point2; 4], Pose)> = (0..256)
        .map(|_| {
            let truth = random_pose(&mut rng);
            let image = noisy(&k, &truth, &tetra, &mut rng);
            (std::array::from_fn(|i| image[i]), truth * step)
        })
        .collect();
    let square_images: Vec<Vec<Point2>> =
        (0..256).map(|_| noisy(&k, &random_pose(&mut rng), &square, &mut rng)).collect();
    let robust_sets: Vec<(Vec<Point3>, Vec<Point2>)> = (0..64)
        .map(|_| {
            let model: Vec<Point3> = (0..20)
                .map(|_| {
                    Point3::new(
                        rng.random_range(-0.05..0.05),
                        rng.random_range(-0.05..0.05),
                        rng.random_range(-0.05..0.05),
                    )
                })
                .collect();
            let truth = random_pose(&mut rng);
            let mut image = noisy(&k, &truth, &model, &mut rng);
            for q in image.iter_mut().take(6) {
                *q = Point2::new(rng.random_range(-0.5..639.5), rng.random_range(-0.5..479.5));
            }
            (model, image)
        })
        .collect();
    let options = PoseOptions::default();
    let robust_options = RobustOptions::default();
    println!("| call | CPU ns per call, median of 7 rounds | min | max |");
    println!("|---|---|---|---|");
    let n = tetra_problems.len();
    measure("estimate, tetrahedron (4 points)", 200_000, |i| {
        black_box(pose::estimate(&k, &tetra, &tetra_problems[i % n].0, black_box(&options)).unwrap());
    });
    measure("track, tetrahedron (4 points, warm)", 400_000, |i| {
        let (image, previous) = &tetra_problems[i % n];
        black_box(pose::track(&k, &tetra, image, black_box(previous)).unwrap());
    });
    let exact = PoseOptions { track_step_tolerance: options.step_tolerance, ..options };
    measure("track, tetrahedron (4 points, warm, track_step_tolerance = 1e-6)", 400_000, |i| {
        let (image, previous) = &tetra_problems[i % n];
        black_box(pose::track_with_options(&k, &tetra, image, black_box(previous), &exact).unwrap());
    });
    measure("estimate, square (coplanar, 4 points)", 50_000, |i| {
        black_box(pose::estimate(&k, &square, &square_images[i % 256], black_box(&options)).unwrap());
    });
    for npts in [6usize, 10, 20] {
        let sets: Vec<(Vec<Point3>, Vec<Point2>)> = (0..64)
            .map(|_| {
                let model: Vec<Point3> = (0..npts)
                    .map(|_| {
                        Point3::new(
                            rng.random_range(-0.05..0.05),
                            rng.random_range(-0.05..0.05),
                            rng.random_range(-0.05..0.05),
                        )
                    })
                    .collect();
                let image = noisy(&k, &random_pose(&mut rng), &model, &mut rng);
                (model, image)
            })
            .collect();
        measure(&format!("estimate, {npts} points in a 10 cm cube"), 100_000, |i| {
            let (m, q) = &sets[i % sets.len()];
            black_box(pose::estimate(&k, m, q, black_box(&options)).unwrap());
        });
    }
    measure("robust, 20 points, 30% outliers", 5_000, |i| {
        let (m, q) = &robust_sets[i % robust_sets.len()];
        black_box(pose::robust(&k, m, q, black_box(&robust_options)).unwrap());
    });
}

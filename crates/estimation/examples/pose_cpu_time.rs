//! CPU time per call of the pose estimators, read from the thread's CPU clock (`benchtime::thread_cpu_ns`), so
//! that the figure does not include time the thread spent waiting for a core on a loaded machine (criterion
//! measures wall time). Same problems as `benches/pose.rs`.
//! Run by hand, in release: `cargo run --release -p servograsp-estimation --example pose_cpu_time`.

use benchtime::thread_cpu_ns;
use estimation::pose::{self, PoseOptions, RobustOptions};
use geometry::{Intrinsics, Point2};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;
use testkit::pose_setup::{cube_problems, noisy, random_pose, square, tetrahedron, tracking_problems};

/// Calls per measurement are divided by this (1 for the figures; the test's smoke run sets more).
static CALL_DIVISOR: std::sync::OnceLock<usize> = std::sync::OnceLock::new();

/// Median over 7 rounds of the CPU time per call of `f` over `calls` calls (cycling through problems).
fn measure(name: &str, calls: usize, mut f: impl FnMut(usize)) {
    let calls = calls.div_ceil(*CALL_DIVISOR.get().unwrap_or(&1));
    let mut per_call: Vec<f64> = (0..7)
        .map(|_| {
            let t0 = thread_cpu_ns();
            for i in 0..calls {
                f(i);
            }
            (thread_cpu_ns() - t0) / calls as f64
        })
        .collect();
    per_call.sort_by(f64::total_cmp);
    println!("| {name} | {:.0} | {:.0} | {:.0} |", per_call[3], per_call[0], per_call[6]);
}

#[cfg_attr(test, allow(dead_code))]
fn main() {
    table();
}

/// The table of CPU times per call.
fn table() {
    let k = Intrinsics::centred(800.0, 640, 480);
    let (tetra, square) = (tetrahedron(), square());
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let tetra_problems = tracking_problems(&k, &tetra, &mut rng, 256);
    let square_images: Vec<Vec<Point2>> =
        (0..256).map(|_| noisy(&k, &random_pose(&mut rng), &square, 0.5, &mut rng)).collect();
    let robust_sets = cube_problems(&k, &mut rng, 64, 20, 6);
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
        let sets = cube_problems(&k, &mut rng, 64, npts, 0);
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

#[cfg(test)]
mod tests {
    /// The harness runs end to end (calls divided by 5,000; the figures come from `cargo run --release`).
    #[test]
    fn the_table_runs() {
        super::CALL_DIVISOR.set(5_000).unwrap();
        super::table();
    }
}

//! Pose benchmarks on the reference setup (docs/pose.md): 4 points on a 10 cm regular tetrahedron, depth
//! 0.6–1.2 m, rotation up to 45°, f = 800 px, 640×480, 0.5 px Gaussian noise. Each iteration solves one of 256
//! pre-generated problems in turn, so the figure is a mean over poses, not one lucky case.

use criterion::{Criterion, criterion_group, criterion_main};
use estimation::pose::{self, PoseMethod, PoseOptions};
use geometry::{Intrinsics, Point2};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;
use testkit::pose_setup::{cube_problems, noisy, random_pose, square, tetrahedron, tracking_problems};

/// Cycles through `problems`, one per iteration.
fn bench_cycling<T>(c: &mut Criterion, name: &str, problems: &[T], mut f: impl FnMut(&T)) {
    let mut i = 0;
    c.bench_function(name, |b| {
        b.iter(|| {
            i = (i + 1) % problems.len();
            f(&problems[i])
        })
    });
}

fn benches(c: &mut Criterion) {
    let k = Intrinsics::centred(800.0, 640, 480);
    let model = tetrahedron();
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    // (image, previous-frame pose): the previous frame is the truth moved by a small servo step.
    let problems = tracking_problems(&k, &model, &mut rng, 256);
    for (name, method) in [("paraperspective", PoseMethod::Paraperspective), ("posit", PoseMethod::Posit)] {
        let options = PoseOptions { method, ..PoseOptions::default() };
        bench_cycling(c, &format!("estimate/4 points/{name}"), &problems, |(image, _)| {
            black_box(pose::estimate(&k, &model, image, black_box(&options)).unwrap());
        });
    }
    bench_cycling(c, "track/4 points/warm", &problems, |(image, previous)| {
        black_box(pose::track(&k, &model, image, black_box(previous)).unwrap());
    });
    // Coplanar: a 10 cm square of marks (both branches refined).
    let square = square();
    let square_images: Vec<Vec<Point2>> =
        (0..256).map(|_| noisy(&k, &random_pose(&mut rng), &square, 0.5, &mut rng)).collect();
    let options = PoseOptions::default();
    bench_cycling(c, "estimate/4 points coplanar/square", &square_images, |image| {
        black_box(pose::estimate(&k, &square, image, &options).unwrap());
    });
    // Robust: 20 points in a 10 cm cube, 30% uniform outliers.
    let robust_sets = cube_problems(&k, &mut rng, 64, 20, 6);
    let robust_options = pose::RobustOptions::default();
    bench_cycling(c, "robust/20 points 30% outliers", &robust_sets, |(m, q)| {
        black_box(pose::robust(&k, m, q, &robust_options).unwrap());
    });
    // n = 6, 10, 20 random points in a 10 cm cube.
    for n in [6usize, 10, 20] {
        let sets = cube_problems(&k, &mut rng, 64, n, 0);
        bench_cycling(c, &format!("estimate/{n} points/paraperspective"), &sets, |(m, q)| {
            black_box(pose::estimate(&k, m, q, &options).unwrap());
        });
    }
}

criterion_group!(pose_benches, benches);
criterion_main!(pose_benches);

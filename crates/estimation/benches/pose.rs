//! Pose benchmarks on the reference setup of issue 3: 4 points on a 10 cm regular tetrahedron, depth 0.6–1.2 m,
//! rotation up to 45°, f = 800 px, 640×480, 0.5 px Gaussian noise. Each iteration solves one of 256
//! pre-generated problems in turn, so the figure is a mean over poses, not one lucky case.

use criterion::{Criterion, criterion_group, criterion_main};
use estimation::pose::reference::{gaussian, random_pose};
use estimation::pose::{self, PoseMethod, PoseOptions};
use geometry::{Intrinsics, Point2, Point3, Pose};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;

fn noisy<const N: usize>(
    k: &Intrinsics,
    pose: &Pose,
    model: &[Point3; N],
    rng: &mut ChaCha8Rng,
) -> [Point2; N] {
    std::array::from_fn(|i| {
        let p = k.project(&(pose * model[i])).unwrap();
        Point2::new(p.x + 0.5 * gaussian(rng), p.y + 0.5 * gaussian(rng))
    })
}

fn tetrahedron() -> [Point3; 4] {
    let s = 0.1 / (2.0 * 2f64.sqrt());
    [Point3::new(s, s, s), Point3::new(s, -s, -s), Point3::new(-s, s, -s), Point3::new(-s, -s, s)]
}

fn benches(c: &mut Criterion) {
    let k = Intrinsics::centred(800.0, 640, 480);
    let model = tetrahedron();
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    // (image, previous-frame pose): the previous frame is the truth moved by a small servo step.
    let problems: Vec<([Point2; 4], Pose)> = (0..256)
        .map(|_| {
            let truth = random_pose(&mut rng);
            let step = geometry::se3::exp(&geometry::Vec6::new(0.002, -0.001, 0.003, 0.01, -0.008, 0.012));
            (noisy(&k, &truth, &model, &mut rng), truth * step)
        })
        .collect();
    for (name, method) in [("paraperspective", PoseMethod::Paraperspective), ("posit", PoseMethod::Posit)] {
        let options = PoseOptions { method, ..PoseOptions::default() };
        let mut i = 0;
        c.bench_function(&format!("estimate/4 points/{name}"), |b| {
            b.iter(|| {
                i = (i + 1) % problems.len();
                black_box(pose::estimate(&k, &model, &problems[i].0, black_box(&options)).unwrap())
            })
        });
    }
    let mut i = 0;
    c.bench_function("track/4 points/warm", |b| {
        b.iter(|| {
            i = (i + 1) % problems.len();
            let (image, previous) = &problems[i];
            black_box(pose::track(&k, &model, image, black_box(previous)).unwrap())
        })
    });
    // Coplanar: a 10 cm square of marks (both branches refined).
    let square = [
        Point3::new(-0.05, -0.05, 0.0),
        Point3::new(0.05, -0.05, 0.0),
        Point3::new(0.05, 0.05, 0.0),
        Point3::new(-0.05, 0.05, 0.0),
    ];
    let square_images: Vec<[Point2; 4]> =
        (0..256).map(|_| noisy(&k, &random_pose(&mut rng), &square, &mut rng)).collect();
    let options = PoseOptions::default();
    let mut i = 0;
    c.bench_function("estimate/4 points coplanar/square", |b| {
        b.iter(|| {
            i = (i + 1) % square_images.len();
            black_box(pose::estimate(&k, &square, &square_images[i], &options).unwrap())
        })
    });
    // Robust: 20 points in a 10 cm cube, 30% uniform outliers.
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
            let image = model
                .iter()
                .enumerate()
                .map(|(j, p)| {
                    if j < 6 {
                        Point2::new(rng.random_range(-0.5..639.5), rng.random_range(-0.5..479.5))
                    } else {
                        let q = k.project(&(truth * p)).unwrap();
                        Point2::new(q.x + 0.5 * gaussian(&mut rng), q.y + 0.5 * gaussian(&mut rng))
                    }
                })
                .collect();
            (model, image)
        })
        .collect();
    let robust_options = pose::RobustOptions::default();
    let mut i = 0;
    c.bench_function("robust/20 points 30% outliers", |b| {
        b.iter(|| {
            i = (i + 1) % robust_sets.len();
            black_box(pose::robust(&k, &robust_sets[i].0, &robust_sets[i].1, &robust_options).unwrap())
        })
    });
    // n = 6, 10, 20 random points in a 10 cm cube.
    for n in [6usize, 10, 20] {
        let sets: Vec<(Vec<Point3>, Vec<Point2>)> = (0..64)
            .map(|_| {
                let model: Vec<Point3> = (0..n)
                    .map(|_| {
                        Point3::new(
                            rng.random_range(-0.05..0.05),
                            rng.random_range(-0.05..0.05),
                            rng.random_range(-0.05..0.05),
                        )
                    })
                    .collect();
                let truth = random_pose(&mut rng);
                let image = model
                    .iter()
                    .map(|p| {
                        let q = k.project(&(truth * p)).unwrap();
                        Point2::new(q.x + 0.5 * gaussian(&mut rng), q.y + 0.5 * gaussian(&mut rng))
                    })
                    .collect();
                (model, image)
            })
            .collect();
        let options = PoseOptions::default();
        let mut i = 0;
        c.bench_function(&format!("estimate/{n} points/paraperspective"), |b| {
            b.iter(|| {
                i = (i + 1) % sets.len();
                black_box(pose::estimate(&k, &sets[i].0, &sets[i].1, &options).unwrap())
            })
        });
    }
}

criterion_group!(pose_benches, benches);
criterion_main!(pose_benches);

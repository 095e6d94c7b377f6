//! Hand-eye calibration speed: every method on 20 stations with the reference noise (0.1°, 0.5 mm per axis on
//! both pose sets), the whole call (data checks, solver, residuals), and the refinement on pixels.
//!
//! Two clocks: `handeye/...` is criterion's wall clock; `handeye-cpu/...` is this thread's CPU time
//! (`CLOCK_THREAD_CPUTIME_ID`), which other load on a shared machine inflates far less — the clock the OpenCV
//! figures of `bench/handeye_opencv.py` use (`process_time`).

use benchtime::CpuTime;
use criterion::Criterion;
use criterion::measurement::Measurement;
use estimation::handeye::{Method, Options, Setup, reprojection, solve, synthetic};
use std::hint::black_box;

fn bench<M: Measurement + 'static>(c: &mut Criterion<M>, tag: &str) {
    for setup in [Setup::EyeToHand, Setup::EyeInHand] {
        let data = synthetic::stations(setup, 20, &synthetic::ISSUE_NOISE, 42);
        let mut group = c.benchmark_group(format!("{tag}/{}/20", setup.name()));
        for method in Method::ALL {
            let options = Options { method, noise: None };
            group.bench_function(method.name(), |b| {
                b.iter(|| {
                    solve(setup, black_box(&data.robot_poses), black_box(&data.camera_poses), &options)
                        .unwrap()
                })
            });
        }
        group.finish();
    }
    // The refinement on pixel reprojection error: 20 stations x 10 target points, robot poses free.
    let k = geometry::Intrinsics::new(800.0, 800.0, 320.0, 240.0, 640, 480);
    let mut data = synthetic::stations(Setup::EyeToHand, 20, &synthetic::NOISE_FREE, 42);
    let eye = geometry::Vec3::new(1.2, 0.05, 0.6);
    let zc = (geometry::Vec3::new(0.5, 0.0, 0.4) - eye).normalize();
    let xc = zc.cross(&geometry::Vec3::z()).normalize();
    let r = nalgebra::Rotation3::from_basis_unchecked(&[xc, zc.cross(&xc), zc]);
    data.z = geometry::Pose::from_parts(eye.into(), nalgebra::UnitQuaternion::from_rotation_matrix(&r));
    let points: Vec<geometry::Point3> = (0..9)
        .map(|i| {
            geometry::Point3::new(
                0.1 * ((i % 3) as f64 - 1.0),
                0.1 * ((i / 3) as f64 - 1.0),
                0.02 * (i % 2) as f64,
            )
        })
        .chain([geometry::Point3::new(0.0, 0.0, 0.06)])
        .collect();
    let pixels: Vec<_> = data
        .robot_poses
        .iter()
        .map(|g| reprojection::project(&k, &(data.z.inverse() * g * data.x), &points))
        .collect();
    let images = reprojection::ImagePoints {
        intrinsics: &k,
        target_points: &points,
        pixels: &pixels,
        pixel_sigma: 0.5,
    };
    let bump = geometry::se3::exp(&geometry::Vec6::new(0.002, -0.001, 0.001, 0.003, -0.002, 0.001));
    let init = (data.x * bump, data.z * bump);
    c.bench_function(&format!("{tag}/reprojection/eye-to-hand/20x10"), |b| {
        b.iter(|| {
            reprojection::refine(
                Setup::EyeToHand,
                black_box(&data.robot_poses),
                &images,
                (1.7e-3, 0.5e-3),
                init,
            )
            .unwrap()
        })
    });
}

fn wall(c: &mut Criterion) {
    bench(c, "handeye");
}

fn cpu(c: &mut Criterion<CpuTime>) {
    bench(c, "handeye-cpu");
}

benchtime::wall_and_cpu_main!(wall, cpu);

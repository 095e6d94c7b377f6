//! Hand-eye calibration speed: every method on 20 stations with the issue's noise (0.1°, 0.5 mm per axis on
//! both pose sets), the whole call (data checks, solver, residuals), and the refinement on pixels.
//!
//! Two clocks: `handeye/...` is criterion's wall clock; `handeye-cpu/...` is this thread's CPU time
//! (`CLOCK_THREAD_CPUTIME_ID`), which other load on a shared machine inflates far less — the clock the OpenCV
//! figures of `bench/handeye_opencv.py` use (`process_time`).

use criterion::measurement::{Measurement, ValueFormatter};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use estimation::handeye::{Method, Options, Setup, reprojection, solve, synthetic};
use std::hint::black_box;

#[repr(C)]
struct Timespec {
    tv_sec: i64,
    tv_nsec: i64,
}

unsafe extern "C" {
    fn clock_gettime(clock: i32, ts: *mut Timespec) -> i32;
}

/// Nanoseconds of CPU time of the calling thread.
fn thread_cpu_ns() -> u64 {
    const CLOCK_THREAD_CPUTIME_ID: i32 = 3;
    let mut ts = Timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid, writable timespec (64-bit Linux layout) and the clock id exists on Linux.
    let rc = unsafe { clock_gettime(CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    assert_eq!(rc, 0, "clock_gettime(CLOCK_THREAD_CPUTIME_ID) failed");
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Criterion measurement: thread CPU time in nanoseconds.
struct ThreadCpuTime;

struct NsFormatter;

impl ValueFormatter for NsFormatter {
    fn scale_values(&self, ns: f64, values: &mut [f64]) -> &'static str {
        let (factor, unit) = if ns < 1e3 {
            (1.0, "ns")
        } else if ns < 1e6 {
            (1e-3, "µs (cpu)")
        } else {
            (1e-6, "ms (cpu)")
        };
        values.iter_mut().for_each(|v| *v *= factor);
        unit
    }

    fn scale_throughputs(&self, _: f64, _: &Throughput, values: &mut [f64]) -> &'static str {
        values.iter_mut().for_each(|v| *v = 1e9 / *v);
        "calls/s"
    }

    fn scale_for_machines(&self, _: &mut [f64]) -> &'static str {
        "ns"
    }
}

impl Measurement for ThreadCpuTime {
    type Intermediate = u64;
    type Value = u64;

    fn start(&self) -> u64 {
        thread_cpu_ns()
    }

    fn end(&self, start: u64) -> u64 {
        thread_cpu_ns().saturating_sub(start)
    }

    fn add(&self, a: &u64, b: &u64) -> u64 {
        a + b
    }

    fn zero(&self) -> u64 {
        0
    }

    fn to_f64(&self, v: &u64) -> f64 {
        *v as f64
    }

    fn formatter(&self) -> &dyn ValueFormatter {
        &NsFormatter
    }
}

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

fn cpu(c: &mut Criterion<ThreadCpuTime>) {
    bench(c, "handeye-cpu");
}

criterion_group!(wall_clock, wall);
criterion_group! {
    name = cpu_clock;
    config = Criterion::default().with_measurement(ThreadCpuTime);
    targets = cpu
}
criterion_main!(wall_clock, cpu_clock);

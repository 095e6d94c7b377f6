//! Rendering a 640x480 frame: the built-in default scene with noise sigma 5; and the default scenario's
//! first frame as the servo loop renders it (`sim::view::View`, noise of the scenario's `camera.image_noise`,
//! into a reused image).

use criterion::{Criterion, criterion_group, criterion_main};
use sim::render::{RenderOptions, Renderer, default_scene};
use std::hint::black_box;

fn bench<M: criterion::measurement::Measurement + 'static>(c: &mut Criterion<M>, tag: &str) {
    let scene = default_scene().scene;
    let mut r = Renderer::new();
    let mut seed = 0;
    c.bench_function(&format!("{tag}/render_default_640x480_noise5"), |b| {
        b.iter(|| {
            seed += 1;
            let opts = RenderOptions { noise_sigma: 5.0, seed, ..Default::default() };
            black_box(r.render_gray(black_box(&scene), &opts).unwrap().data()[0])
        })
    });
    c.bench_function(&format!("{tag}/render_default_640x480_no_noise"), |b| {
        b.iter(|| black_box(r.render_gray(black_box(&scene), &RenderOptions::default()).unwrap().data()[0]))
    });
    let world = sim::world::World::new(&sim::scenario::Scenario::default()).unwrap();
    let mut view = sim::view::View::new(&world);
    view.set_gripper(&sim::view::start_pose(&world).unwrap());
    let noise = world.scenario.camera.image_noise as f32;
    let mut img = vision::GrayImage::filled(640, 480, 0);
    c.bench_function(&format!("{tag}/render_scenario_first_frame_640x480"), |b| {
        b.iter(|| {
            seed += 1;
            let opts = RenderOptions { noise_sigma: noise, seed, ..Default::default() };
            r.render_gray_into(black_box(&view.scene), &opts, &mut img).unwrap();
            black_box(img.data()[0])
        })
    });
}

/// Criterion measurement of this thread's CPU time (`CLOCK_THREAD_CPUTIME_ID`, nanoseconds): on a shared
/// machine it excludes the time other processes hold the core, which wall time does not.
struct CpuTime;

fn thread_cpu_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid, writable timespec; the call only writes it.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    if rc != 0 {
        return 0;
    }
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

impl criterion::measurement::Measurement for CpuTime {
    type Intermediate = u64;
    type Value = u64;
    fn start(&self) -> u64 {
        thread_cpu_ns()
    }
    fn end(&self, i: u64) -> u64 {
        thread_cpu_ns().saturating_sub(i)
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
    fn formatter(&self) -> &dyn criterion::measurement::ValueFormatter {
        criterion::measurement::WallTime.formatter()
    }
}

fn cpu() -> Criterion<CpuTime> {
    Criterion::default().with_measurement(CpuTime)
}

fn bench_wall(c: &mut Criterion) {
    bench(c, "wall");
}

fn bench_cpu(c: &mut Criterion<CpuTime>) {
    bench(c, "cpu");
}

criterion_group!(wall, bench_wall);
criterion_group! {
    name = cpu_time;
    config = cpu();
    targets = bench_cpu
}
criterion_main!(wall, cpu_time);

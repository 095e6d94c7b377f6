//! Rendering a 640x480 frame: the built-in default scene with noise sigma 5; and the default scenario's
//! first frame as the servo loop renders it (`sim::view::View`, noise of the scenario's `camera.image_noise`,
//! into a reused image).

use benchtime::CpuTime;
use criterion::Criterion;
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

fn cpu() -> Criterion<CpuTime> {
    Criterion::default().with_measurement(CpuTime)
}

fn bench_wall(c: &mut Criterion) {
    bench(c, "wall");
}

fn bench_cpu(c: &mut Criterion<CpuTime>) {
    bench(c, "cpu");
}

benchtime::wall_and_cpu_main!(bench_wall, bench_cpu, cpu());

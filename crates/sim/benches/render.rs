//! Rendering a 640x480 frame: the default scene with noise sigma 5, and 4 marks on a flat background.

use criterion::{Criterion, criterion_group, criterion_main};
use sim::render::{RenderOptions, Renderer, default_scene};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let scene = default_scene().scene;
    let mut r = Renderer::new();
    let mut seed = 0;
    c.bench_function("render_default_640x480_noise5", |b| {
        b.iter(|| {
            seed += 1;
            let opts = RenderOptions { noise_sigma: 5.0, seed, ..Default::default() };
            black_box(r.render_gray(black_box(&scene), &opts).unwrap().data()[0])
        })
    });
    c.bench_function("render_default_640x480_no_noise", |b| {
        b.iter(|| black_box(r.render_gray(black_box(&scene), &RenderOptions::default()).unwrap().data()[0]))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);

//! Segment detection speed on 640x480 rendered polyhedra with noise sigma 3 and clutter.

#[path = "../tests/support/scene.rs"]
mod scene;

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use vision::segments::{GrayView, SegmentDetector, SegmentParams};

fn bench(c: &mut Criterion) {
    let opts = scene::SceneOptions { noise_sigma: 3.0, clutter: 12 };
    let sc = scene::render(&scene::cuboid(0.15, 0.12, 0.09), 3, opts);
    let mut det = SegmentDetector::new(SegmentParams::default()).unwrap();
    let mut out = Vec::new();
    c.bench_function("segments_640x480_box_clutter_sigma3", |b| {
        b.iter(|| {
            let view = GrayView::new(scene::W, scene::H, black_box(&sc.pixels)).unwrap();
            det.detect_into(&view, &mut out);
            black_box(out.len())
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);

//! Speed of the image side of object localization on 640x480 rendered polyhedra with noise sigma 3 and
//! background clutter: segments, then junctions and the network on those segments.
//!
//! Each benchmark runs twice: wall time (criterion's default) and this thread's CPU time (`cpu/` prefix), which
//! holds on a shared, loaded machine where wall time counts the time other processes hold the core.

#[path = "../tests/support/scene.rs"]
mod scene;

use criterion::Criterion;
use criterion::measurement::Measurement;
use std::hint::black_box;
use vision::junctions::{JunctionParams, find_junctions};
use vision::network::Network;
use vision::segments::{GrayView, SegmentDetector, SegmentParams};

/// `n` seeded random segments of 8 to 60 px in a 640x480 image.
fn random_segments(n: usize) -> Vec<vision::segments::Segment> {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    (0..n)
        .map(|_| {
            let a = [rng.random_range(0.0..640.0), rng.random_range(0.0..480.0)];
            let ang: f64 = rng.random_range(0.0..std::f64::consts::TAU);
            let l: f64 = rng.random_range(8.0..60.0);
            let d = [ang.cos(), ang.sin()];
            let normal = [-d[1], d[0]];
            vision::segments::Segment {
                p0: geometry::Point2::new(a[0], a[1]),
                p1: geometry::Point2::new(a[0] + l * d[0], a[1] + l * d[1]),
                normal,
                offset: normal[0] * a[0] + normal[1] * a[1],
                rms: 0.0,
                contrast: 30.0,
                log_nfa: -5.0,
            }
        })
        .collect()
}

fn bench<M: Measurement + 'static>(c: &mut Criterion<M>, prefix: &str) {
    let opts = scene::SceneOptions { noise_sigma: 3.0, clutter: 12 };
    let scenes: Vec<scene::Scene> =
        (0..4).map(|s| scene::render(&scene::cuboid(0.15, 0.12, 0.09), s, opts)).collect();
    let mut det = SegmentDetector::new(SegmentParams::default()).unwrap();
    let mut out = Vec::new();
    let mut k = 0;
    c.bench_function(&format!("{prefix}segments_640x480_box_clutter_sigma3"), |b| {
        b.iter(|| {
            k = (k + 1) % scenes.len();
            let view = GrayView::new(scene::W, scene::H, black_box(&scenes[k].pixels)).unwrap();
            det.detect_into(&view, &mut out);
            black_box(out.len())
        })
    });
    let segs = det.detect(&GrayView::new(scene::W, scene::H, &scenes[0].pixels).unwrap());
    let params = JunctionParams::default();
    c.bench_function(&format!("{prefix}junctions_and_network_box_clutter"), |b| {
        b.iter(|| {
            let js = find_junctions(black_box(&segs), &params).unwrap();
            let net = Network::build(&segs, &js);
            black_box(net.best_component(None))
        })
    });
    // Scaling: 1000 random short segments over a 640x480 image (a textured real image).
    let random = random_segments(1000);
    c.bench_function(&format!("{prefix}junctions_and_network_1000_random_segments"), |b| {
        b.iter(|| {
            let js = find_junctions(black_box(&random), &params).unwrap();
            let net = Network::build(&random, &js);
            black_box(net.best_component(None))
        })
    });
    let px = &scenes[1].pixels;
    c.bench_function(&format!("{prefix}image_side_total_640x480"), |b| {
        b.iter(|| {
            let view = GrayView::new(scene::W, scene::H, black_box(px)).unwrap();
            det.detect_into(&view, &mut out);
            let js = find_junctions(&out, &params).unwrap();
            let net = Network::build(&out, &js);
            black_box(net.best_component(None))
        })
    });
}

benchtime::prefixed_main!(bench);

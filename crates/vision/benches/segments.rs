//! Speed of the image side of object localization on 640x480 rendered polyhedra with noise sigma 3 and
//! background clutter: segments, then junctions and the network on those segments.
//!
//! Each benchmark runs twice: wall time (criterion's default) and this thread's CPU time (`cpu/` prefix), which
//! holds on a shared, loaded machine where wall time counts the time other processes hold the core.

#[path = "../tests/support/scene.rs"]
mod scene;

use criterion::measurement::{Measurement, ValueFormatter};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;
use vision::junctions::{JunctionParams, find_junctions};
use vision::network::Network;
use vision::segments::{GrayView, SegmentDetector, SegmentParams};

/// CPU time of the calling thread (`CLOCK_THREAD_CPUTIME_ID`), nanoseconds.
struct CpuTime;

fn thread_cpu_ns() -> f64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid, writable timespec for the duration of the call.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 * 1e9 + ts.tv_nsec as f64
}

impl Measurement for CpuTime {
    type Intermediate = f64;
    type Value = f64;
    fn start(&self) -> f64 {
        thread_cpu_ns()
    }
    fn end(&self, t0: f64) -> f64 {
        thread_cpu_ns() - t0
    }
    fn add(&self, a: &f64, b: &f64) -> f64 {
        a + b
    }
    fn zero(&self) -> f64 {
        0.0
    }
    fn to_f64(&self, v: &f64) -> f64 {
        *v
    }
    fn formatter(&self) -> &dyn ValueFormatter {
        &CpuFormatter
    }
}

struct CpuFormatter;

impl ValueFormatter for CpuFormatter {
    fn scale_values(&self, typical: f64, values: &mut [f64]) -> &'static str {
        let (div, unit) = if typical < 1e3 {
            (1.0, "ns cpu")
        } else if typical < 1e6 {
            (1e3, "us cpu")
        } else {
            (1e6, "ms cpu")
        };
        values.iter_mut().for_each(|v| *v /= div);
        unit
    }
    fn scale_throughputs(&self, _typical: f64, _t: &Throughput, _values: &mut [f64]) -> &'static str {
        "ns cpu"
    }
    fn scale_for_machines(&self, _values: &mut [f64]) -> &'static str {
        "ns cpu"
    }
}

fn bench_wall(c: &mut Criterion) {
    bench(c, "");
}

fn bench_cpu(c: &mut Criterion<CpuTime>) {
    bench(c, "cpu/");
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

criterion_group!(wall, bench_wall);
criterion_group! {
    name = cpu;
    config = Criterion::default().with_measurement(CpuTime);
    targets = bench_cpu
}
criterion_main!(wall, cpu);

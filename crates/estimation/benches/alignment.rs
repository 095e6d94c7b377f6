//! Speed of the alignment estimators on the reference setup of docs/alignment.md (one core):
//! the Hartley-normalised DLT from 20 points (and its SVD reference), and the robust + refined `align`
//! from 20 points with 30% wrong correspondences, for each model (basis chosen once, as in a servo loop,
//! and chosen inside the call).
//!
//! Each case is measured twice: wall-clock time (criterion's default) and the thread's CPU time
//! (`clock_gettime(CLOCK_THREAD_CPUTIME_ID)`, ids prefixed `cpu/`), which does not count time spent
//! descheduled, so it stays meaningful on a shared, loaded machine.
//!
//! Run: `cargo bench -p servograsp-estimation --bench alignment -- --warm-up-time 1 --measurement-time 3`

use benchtime::CpuTime;
use criterion::Criterion;
use criterion::measurement::{Measurement, WallTime};
use estimation::alignment::scene::{SceneConfig, scene};
use estimation::alignment::{AlignOptions, CameraModel, align, dlt, dlt_svd};
use geometry::{Point2, ProjectiveBasis};
use std::hint::black_box;

fn wall(c: &mut Criterion<WallTime>) {
    benches(c, "");
}

fn cpu(c: &mut Criterion<CpuTime>) {
    benches(c, "cpu/");
}

fn benches<M: Measurement + 'static>(c: &mut Criterion<M>, prefix: &str) {
    let s = scene(&SceneConfig { n_points: 20, ..SceneConfig::default() }, 1);
    let img: Vec<Point2> = s.input.image_points.iter().flatten().copied().collect();
    c.bench_function(&format!("{prefix}dlt/20 points"), |b| {
        b.iter(|| dlt(black_box(&s.input.object_points), black_box(&img)))
    });
    c.bench_function(&format!("{prefix}dlt_svd/20 points (reference)"), |b| {
        b.iter(|| dlt_svd(black_box(&s.input.object_points), black_box(&img)))
    });
    c.bench_function(&format!("{prefix}basis/choose among 20 points"), |b| {
        b.iter(|| ProjectiveBasis::choose(black_box(&s.input.object_points)))
    });

    let s = scene(&SceneConfig { n_points: 20, outlier_fraction: 0.3, ..SceneConfig::default() }, 1);
    let basis = ProjectiveBasis::choose(&s.input.object_points).unwrap();
    for model in CameraModel::ALL {
        let opts = AlignOptions { model, basis: Some(basis), ..AlignOptions::default() };
        assert_eq!(align(&s.input, &opts).unwrap().inliers.len(), 14);
        c.bench_function(
            &format!("{prefix}align/20 points, 30% wrong, {} (basis given)", model.name()),
            |b| b.iter(|| align(black_box(&s.input), black_box(&opts))),
        );
    }
    let opts = AlignOptions::default();
    c.bench_function(
        &format!("{prefix}align/20 points, 30% wrong, {} (default, basis chosen)", opts.model.name()),
        |b| b.iter(|| align(black_box(&s.input), black_box(&opts))),
    );
    let clean = scene(&SceneConfig { n_points: 20, ..SceneConfig::default() }, 1);
    let opts = AlignOptions { robust: false, basis: Some(basis), ..AlignOptions::default() };
    c.bench_function(
        &format!("{prefix}align/20 points, no outliers, robust off, {}", opts.model.name()),
        |b| b.iter(|| align(black_box(&clean.input), black_box(&opts))),
    );
}

benchtime::wall_and_cpu_main!(wall, cpu);

//! Speed of the alignment estimators on the setup of issue 2 (one core):
//! the Hartley-normalised DLT from 20 points (and its SVD reference), and the robust + refined `align`
//! from 20 points with 30% wrong correspondences, for each model (basis chosen once, as in a servo loop,
//! and chosen inside the call).
//!
//! Run: `cargo bench -p servograsp-estimation --bench alignment -- --warm-up-time 1 --measurement-time 3`

use criterion::{Criterion, criterion_group, criterion_main};
use estimation::alignment::scene::{SceneConfig, scene};
use estimation::alignment::{AlignOptions, CameraModel, align, dlt, dlt_svd};
use geometry::{Point2, ProjectiveBasis};
use std::hint::black_box;

fn benches(c: &mut Criterion) {
    let s = scene(&SceneConfig { n_points: 20, ..SceneConfig::default() }, 1);
    let img: Vec<Point2> = s.input.image_points.iter().flatten().copied().collect();
    c.bench_function("dlt/20 points", |b| b.iter(|| dlt(black_box(&s.input.object_points), black_box(&img))));
    c.bench_function("dlt_svd/20 points (reference)", |b| {
        b.iter(|| dlt_svd(black_box(&s.input.object_points), black_box(&img)))
    });
    c.bench_function("basis/choose among 20 points", |b| {
        b.iter(|| ProjectiveBasis::choose(black_box(&s.input.object_points)))
    });

    let s = scene(&SceneConfig { n_points: 20, outlier_fraction: 0.3, ..SceneConfig::default() }, 1);
    let basis = ProjectiveBasis::choose(&s.input.object_points).unwrap();
    for model in CameraModel::ALL {
        let opts = AlignOptions { model, basis: Some(basis), ..AlignOptions::default() };
        assert_eq!(align(&s.input, &opts).unwrap().inliers.len(), 14);
        c.bench_function(&format!("align/20 points, 30% wrong, {} (basis given)", model.name()), |b| {
            b.iter(|| align(black_box(&s.input), black_box(&opts)))
        });
    }
    let opts = AlignOptions::default();
    c.bench_function(
        &format!("align/20 points, 30% wrong, {} (default, basis chosen)", opts.model.name()),
        |b| b.iter(|| align(black_box(&s.input), black_box(&opts))),
    );
    let clean = scene(&SceneConfig { n_points: 20, ..SceneConfig::default() }, 1);
    let opts = AlignOptions { robust: false, basis: Some(basis), ..AlignOptions::default() };
    c.bench_function(&format!("align/20 points, no outliers, robust off, {}", opts.model.name()), |b| {
        b.iter(|| align(black_box(&clean.input), black_box(&opts)))
    });
}

criterion_group!(alignment, benches);
criterion_main!(alignment);

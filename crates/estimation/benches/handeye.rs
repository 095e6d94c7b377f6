//! Hand-eye calibration speed: every method on 20 stations with the issue's noise (0.1°, 0.5 mm per axis on
//! both pose sets), the whole call (data checks, solver, residuals).

use criterion::{Criterion, criterion_group, criterion_main};
use estimation::handeye::{Method, Options, Setup, solve, synthetic};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    for setup in [Setup::EyeToHand, Setup::EyeInHand] {
        let data = synthetic::stations(setup, 20, &synthetic::ISSUE_NOISE, 42);
        let mut group = c.benchmark_group(format!("handeye/{}/20", setup.name()));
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
}

criterion_group!(benches, bench);
criterion_main!(benches);

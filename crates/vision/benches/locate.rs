//! Speed of the whole object localization (`vision::locate::locate`: segments, junctions, network, matching,
//! verification) on 640x480 rendered scenes: each built-in polyhedron, noise sigma 3, 12 clutter shapes, the
//! rough camera guess of docs/localization.md (focal +10%, pose off by 10 degrees / 5 cm). Eight scenes per object, cycled.
//!
//! Each benchmark runs twice: wall time and this thread's CPU time (`cpu/` prefix; holds on a loaded machine).

#[path = "../tests/support/mod.rs"]
mod support;

use criterion::Criterion;
use criterion::measurement::Measurement;
use geometry::polyhedron::BUILTIN_NAMES;
use std::hint::black_box;
use support::{locate_scene, scene};
use vision::locate::{LocateParams, locate};
use vision::segments::GrayView;

fn bench<M: Measurement + 'static>(c: &mut Criterion<M>, prefix: &str) {
    let params = LocateParams::default();
    for name in BUILTIN_NAMES {
        let cases: Vec<locate_scene::Case> = (0..8).map(|s| locate_scene::case(name, s)).collect();
        // The bench measures successful localizations: every case must localize (a failure would be cheaper).
        for (s, k) in cases.iter().enumerate() {
            let img = GrayView::new(scene::W, scene::H, &k.scene.pixels).unwrap();
            assert!(locate(&img, &k.model, &k.k_guess, &k.guess, &params).is_ok(), "{name} scene {s} fails");
        }
        let mut i = 0;
        c.bench_function(&format!("{prefix}locate_640x480_{name}_clutter_sigma3"), |b| {
            b.iter(|| {
                i = (i + 1) % cases.len();
                let k = &cases[i];
                let img = GrayView::new(scene::W, scene::H, black_box(&k.scene.pixels)).unwrap();
                let r = locate(&img, &k.model, &k.k_guess, &k.guess, &params);
                black_box(r.map(|l| l.localization.matches.len()).unwrap_or(0))
            })
        });
    }
}

benchtime::prefixed_main!(bench);

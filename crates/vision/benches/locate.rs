//! Speed of the whole object localization (`vision::locate::locate`: segments, junctions, network, matching,
//! verification) on 640x480 rendered scenes: each built-in polyhedron, noise sigma 3, 12 clutter shapes, the
//! rough camera guess of docs/localization.md (focal +10%, pose off by 10 degrees / 5 cm). Eight scenes per object, cycled.
//!
//! Also every `locate` call on the committed scenes of the independent generator (`tests/data/locate/dev`,
//! photographic tables; docs/localization.md), one benchmark per resolution, successes and failures alike (a
//! failure runs every stage, the guess search included: the cost a caller meets).
//!
//! Each benchmark runs twice: wall time and this thread's CPU time (`cpu/` prefix; holds on a loaded machine).

#[path = "../tests/support/mod.rs"]
mod support;

use criterion::Criterion;
use criterion::measurement::Measurement;
use geometry::polyhedron::BUILTIN_NAMES;
use std::hint::black_box;
use support::{independent, locate_scene, scene};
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
    let scenes = independent::load_dir(&independent::fixtures().join("dev"));
    for res in ["640x480", "1280x960", "1920x1080"] {
        let cases: Vec<&independent::Scene> = scenes.iter().filter(|s| s.name.contains(res)).collect();
        assert!(!cases.is_empty(), "no {res} fixture");
        let mut i = 0;
        c.bench_function(&format!("{prefix}locate_independent_dev_{res}"), |b| {
            b.iter(|| {
                i = (i + 1) % cases.len();
                let s = cases[i];
                let img =
                    GrayView::new(s.image.width(), s.image.height(), black_box(s.image.data())).unwrap();
                let r = locate(&img, &s.model, &s.k_guess, &s.guess, &params);
                black_box(r.map(|l| l.localization.matches.len()).unwrap_or(0))
            })
        });
    }
}

benchtime::prefixed_main!(bench);

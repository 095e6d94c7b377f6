//! Mark detection and tracking on a 640x480 frame: 4 disks of radius 8 px, background 40, marks 220, noise 5;
//! and on the independent generator's cluttered frames (`tests/data/marks`, from `bench/imagegen/plates.py`).

use benchtime::CpuTime;
use criterion::Criterion;
use geometry::Point2;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use std::hint::black_box;
use vision::GrayImage;
use vision::marks::{Detector, MarkConfig, MarkFinder, Tracker, select_alike};

/// A frame with disks of radius 8 at `centres` (box-filtered by 8x8 supersampling) and Gaussian noise.
fn frame(centres: &[(f64, f64)], sigma: f64, seed: u64) -> GrayImage {
    let (w, h) = (640usize, 480usize);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let noise = Normal::new(0.0, sigma).unwrap();
    let mut img = GrayImage::filled(w, h, 0);
    for v in 0..h {
        for u in 0..w {
            let mut val = 40.0;
            for &(cu, cv) in centres {
                let (du, dv) = (u as f64 - cu, v as f64 - cv);
                if du.abs() > 10.0 || dv.abs() > 10.0 {
                    continue;
                }
                let inside = testkit::disk::subpixels_inside(du, dv, 8.0, 8);
                val += 180.0 * inside as f64 / 64.0;
            }
            let n: f64 = noise.sample(&mut rng);
            img.set(u, v, (val + n).round().clamp(0.0, 255.0) as u8);
        }
    }
    img
}

fn bench<M: criterion::measurement::Measurement + 'static>(c: &mut Criterion<M>, tag: &str) {
    let a = [(250.3, 180.6), (390.7, 190.2), (320.1, 300.9), (300.5, 240.4)];
    let b: Vec<(f64, f64)> = a.iter().map(|&(u, v)| (u + 1.3, v - 0.8)).collect();
    let (fa, fb) = (frame(&a, 5.0, 1), frame(&b, 5.0, 2));
    let cfg = MarkConfig::default();
    let mut det = Detector::new(&cfg).unwrap();
    assert_eq!(select_alike(det.detect(&fa), 4).unwrap().len(), 4);
    c.bench_function(&format!("{tag}/detect_640x480_4_marks"), |bch| {
        bch.iter(|| black_box(det.detect(black_box(&fa)).len()))
    });
    let mut finder = MarkFinder::new(&cfg).unwrap();
    c.bench_function(&format!("{tag}/find_640x480_4_marks"), |bch| {
        bch.iter(|| black_box(finder.find(black_box(&fa), 4).map(|m| m.len()).unwrap_or(0)))
    });
    let initial = select_alike(det.detect(&fa), 4).unwrap();
    let mut tracker = Tracker::new(&initial, &cfg).unwrap();
    let mut flip = false;
    // Frames alternate between two positions 1.5 px apart, so the constant-velocity prediction is always
    // 3 px off (the worst case for the fast path: 2 passes).
    c.bench_function(&format!("{tag}/track_4_marks"), |bch| {
        bch.iter(|| {
            flip = !flip;
            let img = if flip { &fb } else { &fa };
            let out = tracker.update(black_box(img), None);
            black_box(out.iter().flatten().count())
        })
    });
    // A smooth periodic motion (32 frames, up to 1.2 px and 0.6 px a frame): the constant-velocity
    // prediction is then within a few tenths of a pixel, as in a servo run.
    let path: Vec<GrayImage> = (0..32)
        .map(|k| {
            let ph = 2.0 * std::f64::consts::PI * k as f64 / 32.0;
            let c: Vec<(f64, f64)> =
                a.iter().map(|&(u, v)| (u + 6.0 * ph.sin(), v + 3.0 * ph.cos())).collect();
            frame(&c, 5.0, 10 + k)
        })
        .collect();
    let mut smooth = Tracker::new(&select_alike(det.detect(&path[0]), 4).unwrap(), &cfg).unwrap();
    let mut k = 0;
    c.bench_function(&format!("{tag}/track_4_marks_smooth"), |bch| {
        bch.iter(|| {
            k = (k + 1) % path.len();
            let out = smooth.update(black_box(&path[k]), None);
            black_box(out.iter().flatten().count())
        })
    });
    assert!(smooth.update(&path[(k + 1) % path.len()], None).iter().all(|o| o.is_some()));
    let predicted: Vec<Point2> = initial.iter().map(|b| b.centre).collect();
    c.bench_function(&format!("{tag}/track_4_marks_predicted"), |bch| {
        bch.iter(|| black_box(tracker.update(black_box(&fa), Some(&predicted)).iter().flatten().count()))
    });
}

/// A fixture of `bench/imagegen/plates.py` (a photograph with clutter, the plate seen obliquely, JPEG).
fn fixture(name: &str) -> GrayImage {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/marks").join(name);
    GrayImage::open(&path).expect("fixture image")
}

/// Detection and tracking on the independent generator's cluttered frames.
fn bench_cluttered<M: criterion::measurement::Measurement + 'static>(c: &mut Criterion<M>, tag: &str) {
    let cfg = MarkConfig::default();
    let mut finder = MarkFinder::new(&cfg).unwrap();
    let single = fixture("singles/tune_000.jpg");
    assert_eq!(finder.find(&single, 4).unwrap().len(), 4);
    c.bench_function(&format!("{tag}/find_4_marks_cluttered_640x480"), |bch| {
        bch.iter(|| black_box(finder.find(black_box(&single), 4).map(|m| m.len()).unwrap_or(0)))
    });
    // The 16 frames of a sequence (motion up to 15 px a frame, the plate turning to 73 deg), tracked in a
    // loop (a fresh tracker each lap, started from the first frame's marks).
    let frames: Vec<GrayImage> = (0..16).map(|k| fixture(&format!("tune_seq0/f{k:03}.jpg"))).collect();
    let first = finder.find(&frames[0], 4).unwrap();
    let mut tracker = Tracker::new(&first, &cfg).unwrap();
    let mut k = 0;
    c.bench_function(&format!("{tag}/track_4_marks_cluttered_sequence"), |bch| {
        bch.iter(|| {
            k += 1;
            if k == frames.len() {
                k = 0;
                tracker = Tracker::new(&first, &cfg).unwrap();
            }
            black_box(tracker.update(black_box(&frames[k]), None).iter().flatten().count())
        })
    });
}

fn cpu() -> Criterion<CpuTime> {
    Criterion::default().with_measurement(CpuTime)
}

fn bench_wall(c: &mut Criterion) {
    bench(c, "wall");
    bench_cluttered(c, "wall");
}

fn bench_cpu(c: &mut Criterion<CpuTime>) {
    bench(c, "cpu");
    bench_cluttered(c, "cpu");
}

benchtime::wall_and_cpu_main!(bench_wall, bench_cpu, cpu());

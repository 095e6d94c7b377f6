//! Segment detector against the true projected edges of rendered polyhedra.

mod support;

use support::scene::{self, MatchStats, SceneOptions};
use vision::segments::{GrayView, SegmentDetector, SegmentError, SegmentParams};

fn as_arrays(segs: &[vision::segments::Segment]) -> Vec<[f64; 4]> {
    segs.iter().map(|s| [s.p0.x, s.p0.y, s.p1.x, s.p1.y]).collect()
}

fn run(solids: &[scene::Solid], frames: u64, opts: SceneOptions) -> MatchStats {
    let mut det = SegmentDetector::new(SegmentParams::default()).unwrap();
    let mut stats = MatchStats::default();
    for (k, solid) in solids.iter().enumerate() {
        for seed in 0..frames {
            let sc = scene::render(solid, 1000 * k as u64 + seed, opts);
            let view = GrayView::new(scene::W, scene::H, &sc.pixels).unwrap();
            let segs = det.detect(&view);
            scene::match_segments(&as_arrays(&segs), &sc.edges, &mut stats);
        }
    }
    stats
}

fn solids() -> Vec<scene::Solid> {
    vec![
        scene::cuboid(0.15, 0.12, 0.09),
        scene::wedge(0.16, 0.12, 0.10),
        scene::l_block(0.16, 0.07, 0.10, 0.06, 0.09),
    ]
}

#[test]
fn segments_lie_on_true_edges_with_noise_and_clutter() {
    let st = run(&solids(), 4, SceneOptions { noise_sigma: 3.0, clutter: 12 });
    let med = scene::median(&st.dists);
    let found = st.coverage.iter().filter(|&&c| c > 0.5).count() as f64 / st.coverage.len() as f64;
    eprintln!("median {med:.3} px, p90 {:.3}, found {found:.3}", scene::percentile(&st.dists, 90.0));
    assert!(med <= 0.2, "median distance {med}");
    assert!(found >= 0.95, "edges found {found}");
}

#[test]
fn few_false_detections_on_noise_only_scenes() {
    let st = run(&solids(), 4, SceneOptions { noise_sigma: 3.0, clutter: 0 });
    let false_per_image = (st.segments - st.matched) as f64 / 12.0;
    eprintln!("segments {} matched {} false/image {false_per_image}", st.segments, st.matched);
    assert!(false_per_image <= 1.0, "false detections per image {false_per_image}");
}

#[test]
fn pure_noise_gives_almost_nothing() {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let px: Vec<u8> = (0..scene::W * scene::H).map(|_| rng.random_range(0..=255u8)).collect();
    let mut det = SegmentDetector::new(SegmentParams::default()).unwrap();
    let segs = det.detect(&GrayView::new(scene::W, scene::H, &px).unwrap());
    assert!(segs.len() <= 1, "{} segments on uniform noise", segs.len());
}

#[test]
fn bad_input_is_a_typed_error() {
    assert!(matches!(GrayView::new(2, 5, &[0; 10]), Err(SegmentError::TooSmall { .. })));
    assert!(matches!(
        GrayView::new(4, 4, &[0; 15]),
        Err(SegmentError::BufferTooShort { needed: 16, got: 15 })
    ));
    assert!(matches!(GrayView::with_stride(4, 4, 3, &[0; 16]), Err(SegmentError::BadStride { .. })));
    assert!(matches!(GrayView::new(1 << 17, 1 << 16, &[0; 16]), Err(SegmentError::TooLarge { .. })));
    let p = SegmentParams { min_length: f64::NAN, ..Default::default() };
    assert!(matches!(SegmentDetector::new(p), Err(SegmentError::BadParameter { name: "min_length", .. })));
    let flat = vec![128u8; 100];
    let mut det = SegmentDetector::new(SegmentParams::default()).unwrap();
    assert!(det.detect(&GrayView::new(10, 10, &flat).unwrap()).is_empty());
}

#[test]
fn noise_estimate_is_within_ten_percent_on_rendered_scenes() {
    let mut det = SegmentDetector::new(SegmentParams::default()).unwrap();
    for &sigma in &[3.0, 6.0, 10.0] {
        let sc = scene::render(
            &scene::cuboid(0.15, 0.12, 0.09),
            11,
            SceneOptions { noise_sigma: sigma, clutter: 12 },
        );
        let est = det.estimate_noise(&GrayView::new(scene::W, scene::H, &sc.pixels).unwrap());
        assert!((est / sigma - 1.0).abs() < 0.1, "sigma {sigma}: estimated {est}");
    }
    let flat = vec![90u8; scene::W * scene::H];
    assert_eq!(det.estimate_noise(&GrayView::new(scene::W, scene::H, &flat).unwrap()), 0.0);
}

/// An ideal straight step edge, anti-aliased by exact-enough area coverage (16x16 samples per pixel): the
/// pixels where `n . (u, v) > c` are bright.
fn step_image(w: usize, h: usize, angle: f64, c: f64) -> Vec<u8> {
    let (nx, ny) = (angle.cos(), angle.sin());
    let mut px = vec![0u8; w * h];
    for v in 0..h {
        for u in 0..w {
            let cover = testkit::coverage::subpixels(u as f64, v as f64, 16, |x, y| nx * x + ny * y > c)
                as f64
                / 256.0;
            px[v * w + u] = (60.0 + 120.0 * cover).round() as u8;
        }
    }
    px
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig { cases: 24, ..Default::default() })]

    /// A noise-free step edge at any angle and sub-pixel offset is found as one segment on the true line.
    #[test]
    fn ideal_step_edge_is_found_on_the_true_line(angle in 0.0..std::f64::consts::TAU, offset in -3.0..3.0f64) {
        let (w, h) = (80, 80);
        let (nx, ny) = (angle.cos(), angle.sin());
        let c = nx * 39.5 + ny * 39.5 + offset;
        let px = step_image(w, h, angle, c);
        let mut det = SegmentDetector::new(SegmentParams::default()).unwrap();
        let segs = det.detect(&GrayView::new(w, h, &px).unwrap());
        let long: Vec<_> = segs.iter().filter(|s| s.length() > 40.0).collect();
        proptest::prop_assert_eq!(long.len(), 1, "{:?}", segs);
        let s = long[0];
        for p in [s.p0, s.p1] {
            let d = nx * p.x + ny * p.y - c;
            proptest::prop_assert!(d.abs() < 0.1, "end point {:?} is {} px off", p, d);
        }
        // The normal points to the bright side.
        proptest::prop_assert!(s.normal[0] * nx + s.normal[1] * ny > 0.99);
    }
}

#[test]
fn a_strided_view_gives_the_same_segments_as_a_packed_copy() {
    let sc =
        scene::render(&scene::cuboid(0.15, 0.12, 0.09), 42, SceneOptions { noise_sigma: 3.0, clutter: 12 });
    let stride = scene::W + 13;
    let mut padded = vec![255u8; stride * scene::H];
    for v in 0..scene::H {
        padded[v * stride..v * stride + scene::W]
            .copy_from_slice(&sc.pixels[v * scene::W..(v + 1) * scene::W]);
    }
    let mut det = SegmentDetector::new(SegmentParams::default()).unwrap();
    let a = det.detect(&GrayView::new(scene::W, scene::H, &sc.pixels).unwrap());
    let b = det.detect(&GrayView::with_stride(scene::W, scene::H, stride, &padded).unwrap());
    assert!(!a.is_empty());
    assert_eq!(a, b);
}

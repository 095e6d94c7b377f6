//! `estimation::pose::track` and the non-coplanar `estimate` do not touch the heap: checked with a counting
//! global allocator (this test binary only).

use estimation::pose::{self, PoseOptions};
use geometry::{Intrinsics, Point2, Point3, Pose};
use testkit::allocations::{Counting, allocations_during};

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn track_and_estimate_do_not_allocate() {
    let k = Intrinsics::centred(800.0, 640, 480);
    let s = 0.1 / (2.0 * 2f64.sqrt());
    let model =
        [Point3::new(s, s, s), Point3::new(s, -s, -s), Point3::new(-s, s, -s), Point3::new(-s, -s, s)];
    let truth = Pose::translation(0.05, 0.02, 0.9) * Pose::rotation(nalgebra::Vector3::new(0.3, 0.2, -0.1));
    let image: [Point2; 4] = std::array::from_fn(|i| {
        let p = k.project(&(truth * model[i])).unwrap();
        Point2::new(p.x + [0.3, -0.4, 0.5, 0.1][i], p.y + [-0.2, 0.6, -0.1, 0.3][i])
    });
    let previous =
        truth * geometry::se3::exp(&geometry::Vec6::new(0.002, -0.001, 0.003, 0.01, -0.008, 0.012));
    let options = PoseOptions::default();
    // Warm start, restart from scratch (previous pose behind the camera), and estimate.
    let n = allocations_during(|| {
        for _ in 0..10 {
            std::hint::black_box(pose::track(&k, &model, &image, &previous).unwrap());
        }
    });
    assert_eq!(n, 0, "track (warm) allocated");
    let n = allocations_during(|| {
        let t = pose::track(&k, &model, &image, &Pose::translation(0.0, 0.0, -1.0)).unwrap();
        assert!(t.restarted);
    });
    assert_eq!(n, 0, "track (restarted) allocated");
    let n = allocations_during(|| {
        let s = pose::estimate(&k, &model, &image, &options).unwrap();
        assert!(s.alternatives.is_empty());
    });
    assert_eq!(n, 0, "estimate allocated");
    // The counter works.
    assert!(allocations_during(|| drop(std::hint::black_box(vec![1u8; 16]))) > 0);
}

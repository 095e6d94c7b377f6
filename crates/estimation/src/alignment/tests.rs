//! Tests of [`super::align`]: noise-free exactness, projective invariance, robustness, errors.

use super::scene::{SceneConfig, scene};
use super::*;
use geometry::Vec3;
use proptest::prelude::*;

fn max_goal_error(a: &Alignment, truth: &[Point2]) -> f64 {
    a.goal_image_points.iter().zip(truth).map(|(p, q)| (p - q).norm()).fold(0.0, f64::max)
}

/// A scene with a general finite camera (skew, aspect, principal point anywhere) for the projective model.
fn general_camera_scene(seed: u64, n: usize, k: &Intrinsics, camera_T_object: &Pose) -> scene::Scene {
    let mut s = scene(&SceneConfig { n_points: n, noise_px: 0.0, ..SceneConfig::default() }, seed);
    let cam = ProjectiveCamera::from_parts(&k.matrix(), camera_T_object);
    s.input.image_points = s.input.object_points.iter().map(|p| cam.project(p).ok()).collect();
    s.true_goal = s
        .input
        .gripper_points
        .iter()
        .map(|b| cam.project(&(s.input.object_T_gripper * b)).unwrap())
        .collect();
    s.intrinsics = *k;
    s.camera_T_object = *camera_T_object;
    s
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn noise_free_goal_is_the_direct_projection(
        seed in 0u64..1_000_000, n in 6usize..16,
        f in 400.0..1600.0f64, aspect in 0.9..1.1f64, skew in -3.0..3.0f64,
        dcx in -40.0..40.0f64, dcy in -40.0..40.0f64,
        w in prop::array::uniform3(-3.0..3.0f64), lat in prop::array::uniform2(-0.05..0.05f64), depth in 0.4..1.2f64,
    ) {
        let pose = Pose::new(Vec3::new(lat[0], lat[1], depth), Vec3::new(w[0], w[1], w[2]));
        let general = Intrinsics { skew, ..Intrinsics::new(f, f * aspect, 319.5 + dcx, 239.5 + dcy, 640, 480) };
        let s = general_camera_scene(seed, n, &general, &pose);
        let opts = AlignOptions { model: CameraModel::Projective, ..AlignOptions::default() };
        let a = align(&s.input, &opts).unwrap();
        prop_assert!(max_goal_error(&a, &s.true_goal) < 1e-6, "projective: {}", max_goal_error(&a, &s.true_goal));
        prop_assert_eq!(a.inliers.len(), n);
        prop_assert!(a.reprojection_rms_px < 1e-6);
        let rq = a.intrinsics.unwrap();
        prop_assert!((rq.fx - general.fx).abs() < 1e-5 && (rq.skew - general.skew).abs() < 1e-5);

        // Square pixels: principal point free.
        let sq = Intrinsics::new(f, f, 319.5 + dcx, 239.5 + dcy, 640, 480);
        let s = general_camera_scene(seed, n, &sq, &pose);
        let opts = AlignOptions { model: CameraModel::SquarePixels, ..AlignOptions::default() };
        let a = align(&s.input, &opts).unwrap();
        prop_assert!(max_goal_error(&a, &s.true_goal) < 1e-6, "square: {}", max_goal_error(&a, &s.true_goal));
        let k = a.intrinsics.unwrap();
        prop_assert!((k.fx - f).abs() < 1e-6 * f && (k.cx - sq.cx).abs() < 1e-6 && (k.cy - sq.cy).abs() < 1e-6);
        let t = a.camera_T_object.unwrap();
        prop_assert!((t.translation.vector - pose.translation.vector).norm() < 1e-8);

        // Focal only: principal point at the image centre.
        let fo = Intrinsics::centred(f, 640, 480);
        let s = general_camera_scene(seed, n, &fo, &pose);
        let opts = AlignOptions { model: CameraModel::FocalOnly, ..AlignOptions::default() };
        let a = align(&s.input, &opts).unwrap();
        prop_assert!(max_goal_error(&a, &s.true_goal) < 1e-6, "focal: {}", max_goal_error(&a, &s.true_goal));
        prop_assert!((a.intrinsics.unwrap().fx - f).abs() < 1e-6 * f);
        // M·P is the normalised camera matrix, and it is K[R|t] up to the normalisation.
        let mp = a.projective_camera * a.basis.matrix;
        prop_assert!((mp - a.camera_matrix).norm() < 1e-9 * a.camera_matrix.norm());
        prop_assert!((a.camera_matrix.fixed_view::<1, 3>(2, 0).norm() - 1.0).abs() < 1e-12);
        prop_assert!(a.camera_matrix.fixed_view::<3, 3>(0, 0).determinant() > 0.0);
    }

    #[test]
    fn goal_is_invariant_under_a_projective_change_of_basis(
        seed in 0u64..1_000_000, h in prop::array::uniform16(-1.0..1.0f64), noisy in any::<bool>(),
        model in prop::sample::select(CameraModel::ALL.to_vec()),
    ) {
        let cfg = SceneConfig { n_points: 10, noise_px: if noisy { 0.5 } else { 0.0 }, ..SceneConfig::default() };
        let s = scene(&cfg, seed);
        let hm = nalgebra::Matrix4::from_row_slice(&h) + nalgebra::Matrix4::identity() * 2.0;
        prop_assume!(hm.determinant().abs() > 0.5);
        let opts = AlignOptions { model, ..AlignOptions::default() };
        let a = align(&s.input, &opts).unwrap();
        let basis = ProjectiveBasis { matrix: hm * a.basis.matrix, ..a.basis };
        let b = align(&s.input, &AlignOptions { basis: Some(basis), ..opts }).unwrap();
        for (p, q) in a.goal_image_points.iter().zip(&b.goal_image_points) {
            prop_assert!((p - q).norm() < 1e-6, "{} vs {}", p, q);
        }
        if !noisy {
            prop_assert!(max_goal_error(&b, &s.true_goal) < 1e-6);
        }
        // The other basis really is different: M changes, M·P does not.
        prop_assert!((b.projective_camera * b.basis.matrix - a.camera_matrix).norm() < 1e-9 * a.camera_matrix.norm());
    }
}

#[test]
fn thirty_percent_wrong_correspondences_are_all_rejected() {
    let cfg = SceneConfig { n_points: 20, outlier_fraction: 0.3, ..SceneConfig::default() };
    for seed in 0..30 {
        let s = scene(&cfg, seed);
        for model in CameraModel::ALL {
            let a = align(&s.input, &AlignOptions { model, seed, ..AlignOptions::default() }).unwrap();
            let expected: Vec<usize> = (0..20).filter(|i| !s.outliers.contains(i)).collect();
            assert_eq!(a.inliers, expected, "seed {seed} {model:?}");
            assert!(max_goal_error(&a, &s.true_goal) < 15.0, "seed {seed}");
        }
    }
}

#[test]
fn sigmas_are_consistent_with_the_errors() {
    // Over many noisy trials, the RMS goal error is close to the RMS of the predicted sigmas, for each model
    // (the projective one exercises the gauge-fixed pseudo-inverse).
    let cfg = SceneConfig { n_points: 20, ..SceneConfig::default() };
    for model in CameraModel::ALL {
        let (mut err2, mut sig2, mut m) = (0.0, 0.0, 0);
        for seed in 0..60 {
            let s = scene(&cfg, 1000 + seed);
            let a = align(&s.input, &AlignOptions { model, ..AlignOptions::default() }).unwrap();
            for (j, p) in a.goal_image_points.iter().enumerate() {
                err2 += (p - s.true_goal[j]).norm_squared();
                sig2 += a.goal_sigma_px[j].powi(2);
                m += 1;
            }
        }
        let ratio = (err2 / sig2).sqrt();
        assert!(ratio > 0.7 && ratio < 1.4, "{model:?}: RMS error / RMS sigma = {ratio} over {m} marks");
    }
}

#[test]
fn poorly_constrained_models_warn() {
    let s = scene(&SceneConfig { n_points: 6, ..SceneConfig::default() }, 4);
    let a =
        align(&s.input, &AlignOptions { model: CameraModel::Projective, ..AlignOptions::default() }).unwrap();
    assert!(a.warnings.iter().any(|w| w.contains("poorly constrained")), "{:?}", a.warnings);
    assert!(a.warnings.iter().any(|w| w.contains("unreliable")));
    let s = scene(&SceneConfig { n_points: 20, ..SceneConfig::default() }, 4);
    let a =
        align(&s.input, &AlignOptions { model: CameraModel::FocalOnly, ..AlignOptions::default() }).unwrap();
    assert!(a.warnings.is_empty(), "{:?}", a.warnings);
}

#[test]
fn bad_inputs_are_typed_errors() {
    let s = scene(&SceneConfig::default(), 1);
    let opts = AlignOptions::default();
    let mut i = s.input.clone();
    i.image_points.pop();
    assert!(matches!(align(&i, &opts), Err(AlignError::LengthMismatch { .. })));
    let mut i = s.input.clone();
    for p in i.image_points.iter_mut().skip(5) {
        *p = None;
    }
    assert_eq!(align(&i, &opts), Err(AlignError::TooFewCorrespondences { got: 5 }));
    let mut i = s.input.clone();
    i.object_points.truncate(5);
    i.image_points.truncate(5);
    assert!(matches!(align(&i, &opts), Err(AlignError::Basis(ProjectiveError::TooFewPoints { .. }))));
    let mut i = s.input.clone();
    i.image_points[2] = Some(Point2::new(f64::NAN, 1.0));
    assert_eq!(align(&i, &opts), Err(AlignError::NotFinite { field: "image_points", index: 2 }));
    let mut i = s.input.clone();
    i.gripper_points[1].z = f64::INFINITY;
    assert_eq!(align(&i, &opts), Err(AlignError::NotFinite { field: "gripper_points", index: 1 }));
    let mut i = s.input.clone();
    for p in i.object_points.iter_mut() {
        p.z = 0.0;
    }
    assert!(matches!(align(&i, &opts), Err(AlignError::Basis(ProjectiveError::Coplanar { .. }))));
    // Non-coplanar object, but the seen points are coplanar.
    let mut i = s.input.clone();
    let mut seen = 0;
    for (p, q) in i.object_points.iter_mut().zip(i.image_points.iter_mut()) {
        if seen < 7 {
            p.z = 0.0;
            seen += 1;
        } else {
            *q = None;
        }
    }
    i.object_points[11].z = 0.04;
    i.object_points[10].z = -0.04;
    assert!(matches!(align(&i, &opts), Err(AlignError::Degenerate(_))), "{:?}", align(&i, &opts));
    let mut i = s.input.clone();
    i.image_size = (0, 480);
    assert_eq!(align(&i, &opts), Err(AlignError::BadImageSize(0, 480)));
}

#[test]
fn align_exact_is_one_call() {
    let s = scene(&SceneConfig { noise_px: 0.0, ..SceneConfig::default() }, 9);
    let img: Vec<Point2> = s.input.image_points.iter().flatten().copied().collect();
    let a = align_exact(
        &s.input.object_points,
        &img,
        &s.input.gripper_points,
        &s.input.object_T_gripper,
        (640, 480),
        CameraModel::FocalOnly,
    )
    .unwrap();
    assert!(max_goal_error(&a, &s.true_goal) < 1e-6);
    assert!((a.intrinsics.unwrap().fx - 800.0).abs() < 1e-6);
}

#[test]
fn an_off_centre_principal_point_is_flagged_for_focal_only() {
    let opts = AlignOptions { model: CameraModel::FocalOnly, ..AlignOptions::default() };
    // A 10 cm object at 0.6 m hardly constrains the principal point (it trades against the rotation, which
    // is also why focal-only tolerates an off-centre one); a 30 cm object does.
    let cfg = SceneConfig {
        n_points: 20,
        principal_offset_px: (60.0, -45.0),
        object_size_m: 0.3,
        ..SceneConfig::default()
    };
    let flagged = (0..10).filter(|&seed| {
        let a = align(&scene(&cfg, seed).input, &opts).unwrap();
        a.warnings.iter().any(|w| w.contains("principal point"))
    });
    assert!(flagged.count() >= 8);
    let cfg = SceneConfig { n_points: 20, ..SceneConfig::default() };
    let false_alarms = (0..20).filter(|&seed| {
        let a = align(&scene(&cfg, seed).input, &opts).unwrap();
        a.warnings.iter().any(|w| w.contains("principal point"))
    });
    assert_eq!(false_alarms.count(), 0);
}

/// The multi-start refinement reaches the minimum that an LM started at the true camera finds (the
/// maximum-likelihood estimate), at 6 points where a single start often stops in a local minimum.
#[test]
fn constrained_models_reach_the_minimum_found_from_the_truth() {
    let cfg = SceneConfig { n_points: 6, ..SceneConfig::default() };
    for model in [CameraModel::FocalOnly, CameraModel::SquarePixels] {
        let mut worse = 0;
        for seed in 0..100 {
            let s = scene(&cfg, 5000 + seed);
            let opts = AlignOptions { model, robust: false, ..AlignOptions::default() };
            let a = align(&s.input, &opts).unwrap();
            // The true camera on normalised coordinates.
            let obj: Vec<Point3> = s.input.object_points.clone();
            let img: Vec<Point2> = s.input.image_points.iter().flatten().copied().collect();
            let nz = dlt::Normalised::new(&obj, &img);
            let (si, so) = (nz.image.scale, nz.object.scale);
            let k = s.intrinsics;
            let r = s.camera_T_object.rotation.to_rotation_matrix().into_inner();
            let t = (r * nz.object.centre.coords + s.camera_T_object.translation.vector) * so;
            let truth = Pinhole {
                f: k.fx * si,
                cx: (k.cx - nz.image.centre.x) * si,
                cy: (k.cy - nz.image.centre.y) * si,
                r,
                t,
            };
            let idx: Vec<usize> = (0..6).collect();
            let obs = Obs { x: &nz.x, u: &nz.u, idx: &idx };
            let best = match model {
                CameraModel::FocalOnly => {
                    models::levenberg_marquardt(FocalOnly::new(truth), &obs, 200).unwrap().cost
                }
                _ => models::levenberg_marquardt(SquarePixels::new(truth), &obs, 200).unwrap().cost,
            };
            let rms_truth = (best / 6.0).sqrt() / si;
            if a.reprojection_rms_px > rms_truth * (1.0 + 1e-6) + 1e-9 {
                worse += 1;
            }
        }
        assert!(worse <= 2, "{model:?}: {worse} of 100 above the minimum found from the truth");
    }
}

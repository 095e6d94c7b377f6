//! Tests of the pose estimators against noise-free exactness, finite differences, Monte-Carlo covariance and
//! Levenberg–Marquardt started at the true pose.

use super::*;
use geometry::Vec3;
use nalgebra::{Translation3, UnitQuaternion};
use proptest::prelude::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use testkit::pose_setup::{
    camera, cube_points, gaussian, project as project_all, random_pose_within as random_pose, square,
    tetrahedron,
};

/// The tests' camera, `model` and a generator seeded with `seed`.
fn setup<const N: usize>(model: [Point3; N], seed: u64) -> (Intrinsics, [Point3; N], ChaCha8Rng) {
    (camera(), model, ChaCha8Rng::seed_from_u64(seed))
}

/// `camera_T_model` of an ambiguous view of [`square`]: 1.5 m away, tilted 0.15 rad about x (the two coplanar
/// branches reproject within a fraction of a pixel of each other).
fn ambiguous_square_pose() -> Pose {
    Pose::from_parts(
        Translation3::new(0.0, 0.0, 1.5),
        UnitQuaternion::from_scaled_axis(Vec3::new(0.15, 0.0, 0.0)),
    )
}

/// `camera_T_model` of a general view of [`tetrahedron`]: 0.9 m away, turned about all three axes.
fn tilted_tetrahedron_pose() -> Pose {
    Pose::from_parts(
        Translation3::new(0.05, 0.02, 0.9),
        UnitQuaternion::from_scaled_axis(Vec3::new(0.3, 0.5, -0.2)),
    )
}

fn errors(a: &Pose, b: &Pose) -> (f64, f64) {
    geometry::se3::distance(a, b)
}

/// One noise-free view of `model` from a random pose rotated up to 45°, and `estimate`'s answer to it.
struct NoiseFree {
    truth: Pose,
    image: Vec<Point2>,
    s: PoseSolution,
    /// Rotation error of the answer (rad).
    dr: f64,
    /// Translation error of the answer (m).
    dt: f64,
}

fn noise_free(k: &Intrinsics, model: &[Point3], options: &PoseOptions, rng: &mut ChaCha8Rng) -> NoiseFree {
    let truth = random_pose(rng, 45f64.to_radians());
    let image = project_all(k, &truth, model);
    let s = estimate(k, model, &image, options).unwrap();
    let (dr, dt) = errors(&s.camera_T_model, &truth);
    NoiseFree { truth, image, s, dr, dt }
}

#[test]
fn noise_free_tetrahedron_is_exact_for_both_methods() {
    let (k, model, mut rng) = setup(tetrahedron(), 1);
    for method in [PoseMethod::Paraperspective, PoseMethod::Posit] {
        let options = PoseOptions { method, ..PoseOptions::default() };
        for _ in 0..300 {
            let NoiseFree { truth, s, dr, dt, .. } = noise_free(&k, &model, &options, &mut rng);
            assert!(dr < 1e-9, "{method:?}: rotation error {dr}");
            assert!(dt / truth.translation.vector.norm() < 1e-9, "{method:?}: translation error {dt}");
            assert!(s.reprojection_rms_px < 1e-7);
        }
    }
}

#[test]
fn raw_iterations_are_close_and_paraperspective_converges_to_the_exact_pose() {
    // Without refinement, the converged paraperspective / POSIT iteration is exact on noise-free data.
    let (k, model, mut rng) = setup(tetrahedron(), 2);
    for method in [PoseMethod::Paraperspective, PoseMethod::Posit] {
        let options = PoseOptions {
            method,
            refine: false,
            init_tolerance: 1e-13,
            max_init_iterations: 200,
            ..Default::default()
        };
        for _ in 0..100 {
            let NoiseFree { s, dr, dt, .. } = noise_free(&k, &model, &options, &mut rng);
            assert!(dr < 1e-8 && dt < 1e-8, "{method:?}: {dr} rad, {dt} m after {} iterations", s.iterations);
        }
    }
}

#[test]
fn more_points_noise_free_are_exact() {
    let k = camera();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for n in [5usize, 6, 10, 20] {
        for _ in 0..50 {
            let model = cube_points(&mut rng, n, 0.05);
            let NoiseFree { dr, dt, .. } = noise_free(&k, &model, &PoseOptions::default(), &mut rng);
            assert!(dr < 1e-9 && dt < 1e-9, "n = {n}: {dr} rad, {dt} m");
        }
    }
}

#[test]
fn coplanar_square_returns_the_truth_and_keeps_the_other_branch() {
    let (k, model, mut rng) = setup(square(), 4);
    let mut with_alternative = 0;
    for _ in 0..200 {
        let NoiseFree { s, dr, dt, .. } = noise_free(&k, &model, &PoseOptions::default(), &mut rng);
        assert!(dr < 1e-8 && dt < 1e-8, "{dr} rad, {dt} m, rms {}", s.reprojection_rms_px);
        for a in &s.alternatives {
            assert!(a.reprojection_rms_px >= s.reprojection_rms_px);
            assert!(a.reprojection_rms_px <= s.reprojection_rms_px + 1.0);
            with_alternative += 1;
        }
    }
    // A 10 cm square at 0.6–1.2 m is often ambiguous at the one-pixel level.
    assert!(with_alternative > 0);
}

#[test]
fn ambiguous_coplanar_view_returns_both_branches() {
    // A small square seen almost frontally, far away: the two branches (tilted ± about the same axis) reproject
    // within a fraction of a pixel of each other.
    let (k, model, truth) = (camera(), square(), ambiguous_square_pose());
    let image = project_all(&k, &truth, &model);
    let s = estimate(&k, &model, &image, &PoseOptions::default()).unwrap();
    assert!(errors(&s.camera_T_model, &truth).0 < 1e-8);
    assert_eq!(s.alternatives.len(), 1, "{s:?}");
    let alt = &s.alternatives[0];
    // The other branch is tilted the other way.
    let tilt = alt.camera_T_model.rotation.scaled_axis();
    assert!(tilt.x < 0.0, "{tilt}");
}

#[test]
fn noisy_estimate_reaches_the_maximum_likelihood_pose() {
    // From scratch, the refined pose equals Levenberg–Marquardt started at the true pose on the same data
    // (the same minimum of the reprojection error).
    let (k, model, mut rng) = setup(tetrahedron(), 5);
    let mut same = 0;
    let trials = 300;
    for _ in 0..trials {
        let truth = random_pose(&mut rng, 45f64.to_radians());
        let image: Vec<Point2> = project_all(&k, &truth, &model)
            .into_iter()
            .map(|p| Point2::new(p.x + 0.5 * gaussian(&mut rng), p.y + 0.5 * gaussian(&mut rng)))
            .collect();
        let s = estimate(&k, &model, &image, &PoseOptions::default()).unwrap();
        let reference =
            refine::refine(&k, &model, &image, &RigidPose::from_pose(&truth), 100, 1e-12, 1e-12).unwrap();
        let (dr, dt) = errors(&s.camera_T_model, &reference.pose.to_pose());
        if dr < 1e-6 && dt < 1e-6 {
            same += 1;
        } else {
            // A different minimum must fit the data at least as well.
            assert!(s.reprojection_rms_px <= rms(reference.sse, 4) + 1e-9, "worse minimum: {dr} rad");
        }
    }
    assert!(same >= trials * 97 / 100, "{same} of {trials}");
}

#[test]
fn covariance_matches_monte_carlo() {
    let k = camera();
    let model: Vec<Point3> = tetrahedron().into_iter().chain([Point3::new(0.03, 0.01, -0.04)]).collect();
    let truth = Pose::from_parts(
        Translation3::new(0.05, -0.03, 0.8),
        UnitQuaternion::from_scaled_axis(Vec3::new(0.2, -0.4, 0.3)),
    );
    let clean = project_all(&k, &truth, &model);
    let sigma = 0.5;
    let options = PoseOptions { pixel_sigma: Some(sigma), ..Default::default() };
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let trials = 2000;
    let mut second = Matrix6::zeros();
    let mut predicted = Matrix6::zeros();
    for _ in 0..trials {
        let image: Vec<Point2> = clean
            .iter()
            .map(|p| Point2::new(p.x + sigma * gaussian(&mut rng), p.y + sigma * gaussian(&mut rng)))
            .collect();
        let s = estimate(&k, &model, &image, &options).unwrap();
        // Body perturbation from the truth: R = R_true exp([ω]×), t = t_true + R_true v.
        let rt = truth.rotation;
        let w = (rt.inverse() * s.camera_T_model.rotation).scaled_axis();
        let v = rt.inverse() * (s.camera_T_model.translation.vector - truth.translation.vector);
        let d = geometry::Vec6::new(v.x, v.y, v.z, w.x, w.y, w.z);
        second += d * d.transpose();
        predicted = s.covariance;
    }
    let empirical = second / trials as f64;
    for i in 0..6 {
        let ratio = empirical[(i, i)] / predicted[(i, i)];
        assert!((0.85..1.15).contains(&ratio), "diagonal {i}: empirical / predicted = {ratio}");
    }
}

#[test]
fn track_follows_small_motions_without_restart() {
    let (k, model, mut rng) = setup(tetrahedron(), 7);
    let exact = PoseOptions { track_step_tolerance: 1e-6, ..PoseOptions::default() };
    for _ in 0..200 {
        let truth = random_pose(&mut rng, 45f64.to_radians());
        let image: [Point2; 4] = std::array::from_fn(|i| k.project(&(truth * model[i])).unwrap());
        let nudge = geometry::se3::exp(&geometry::Vec6::new(0.005, -0.004, 0.01, 0.03, -0.02, 0.04));
        let previous = truth * nudge;
        // Default tolerance (1e-3 on the last step): within 1e-6 of the exact pose.
        let t = track(&k, &model, &image, &previous).unwrap();
        assert!(!t.restarted);
        let (dr, dt) = errors(&t.camera_T_model, &truth);
        assert!(dr < 1e-6 && dt < 1e-6 * truth.translation.vector.norm(), "{dr} {dt}");
        // The estimator's tolerance: exact.
        let t = track_with_options(&k, &model, &image, &previous, &exact).unwrap();
        let (dr, dt) = errors(&t.camera_T_model, &truth);
        assert!(dr < 1e-9 && dt < 1e-9 * truth.translation.vector.norm(), "{dr} {dt}");
    }
}

/// The pixels of `model` under `pose` (all in front of the camera).
fn pixels_of<const N: usize>(k: &Intrinsics, pose: &Pose, model: &[Point3; N]) -> [Point2; N] {
    std::array::from_fn(|i| k.project(&(pose * model[i])).unwrap())
}

#[test]
fn track_equals_the_levenberg_marquardt_refinement_from_the_previous_pose() {
    // `track`'s fixed-size Gauss–Newton against the general routine it stands in for (`refine::refine` from
    // the previous pose, as `track` ran before): noisy images, warm starts one servo period to several
    // periods away, with and without skew, both tolerances. The poses agree to 1e-9 px in the image and the
    // iteration counts are the same; with the predicted final cost (`track_predicted_cost`) the pose is the
    // same and the RMS error within 1e-5 px of the evaluated one.
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let (mut compared, mut max_px, mut max_rms) = (0, 0.0f64, 0.0f64);
    for case in 0..600 {
        let skew = if case % 3 == 0 { 1.5 } else { 0.0 };
        let k = Intrinsics { skew, ..camera() };
        let model = if case % 2 == 0 { tetrahedron() } else { testkit::servo_frame::default_marks() };
        let truth = random_pose(&mut rng, 150f64.to_radians());
        let mut image = pixels_of(&k, &truth, &model);
        for q in &mut image {
            q.x += 0.5 * gaussian(&mut rng);
            q.y += 0.5 * gaussian(&mut rng);
        }
        let reach = [0.002, 0.01, 0.04, 0.1][case % 4];
        let nudge: [f64; 6] = std::array::from_fn(|_| reach * rng.random_range(-1.0..1.0));
        let previous = truth * geometry::se3::exp(&geometry::Vec6::from(nudge));
        for tolerance in [1e-3, 1e-6] {
            let options = PoseOptions { track_step_tolerance: tolerance, ..PoseOptions::default() };
            let t = track_with_options(&k, &model, &image, &previous, &options).unwrap();
            // The pose-only form: the same pose, bit for bit, restarted or not; and so with the intrinsics
            // checked once.
            let pose_only = track_pose_with_options(&k, &model, &image, &previous, &options).unwrap();
            assert_eq!(pose_only, t.camera_T_model, "case {case}");
            let checked = CheckedIntrinsics::new(k).unwrap();
            assert_eq!(track_pose_checked(&checked, &model, &image, &previous, &options), Ok(pose_only));
            let Some(old) =
                refine::refine(&k, &model, &image, &RigidPose::from_pose(&previous), 30, 1e-6, tolerance)
                    .filter(|r| r.converged && rms(r.sse, 4) <= options.fallback_rms_px)
            else {
                assert!(t.restarted, "case {case}: the old refinement failed, the new must restart");
                continue;
            };
            assert!(!t.restarted, "case {case}");
            assert_eq!(t.iterations, old.iterations, "case {case}");
            let (new_px, old_px) =
                (pixels_of(&k, &t.camera_T_model, &model), pixels_of(&k, &old.pose.to_pose(), &model));
            let d = (0..4).map(|i| (new_px[i] - old_px[i]).norm()).fold(0.0, f64::max);
            assert!(d <= 1e-9, "case {case}: {d} px");
            assert!((t.residual_sum_squares - old.sse).abs() <= 1e-9 * (1.0 + old.sse));
            assert!((t.normal_matrix - old.normal).norm() <= 1e-9 * old.normal.norm());
            max_px = max_px.max(d);
            compared += 1;
            let predicted = PoseOptions { track_predicted_cost: true, ..options };
            let p = track_with_options(&k, &model, &image, &previous, &predicted).unwrap();
            let pose_only = track_pose_with_options(&k, &model, &image, &previous, &predicted).unwrap();
            assert_eq!(pose_only, p.camera_T_model, "case {case}");
            assert_eq!(
                (p.camera_T_model, p.iterations, p.restarted),
                (t.camera_T_model, t.iterations, false)
            );
            let drms = (p.reprojection_rms_px - t.reprojection_rms_px).abs();
            assert!(drms <= 1e-5, "case {case}: predicted cost off by {drms:.2e} px RMS");
            max_rms = max_rms.max(drms);
        }
    }
    assert!(compared >= 1100, "{compared} comparisons");
    eprintln!("{compared} warm refinements, largest pixel difference {max_px:.2e} px");
    eprintln!("predicted final cost: largest RMS difference {max_rms:.2e} px");
}

#[test]
fn the_pose_only_tracker_refuses_what_track_refuses() {
    // Bad intrinsics, too few points and non-finite pixels: the same error from both forms, whatever the
    // warm start (here the truth, where the warm steps would succeed at once).
    let (k, model, truth) = (camera(), tetrahedron(), tilted_tetrahedron_pose());
    let image: [Point2; 4] = std::array::from_fn(|i| k.project(&(truth * model[i])).unwrap());
    let o = PoseOptions::default();
    let mut distorted = k;
    distorted.distortion.k1 = f64::NAN;
    for bad in [Intrinsics { fx: -800.0, ..k }, Intrinsics { cy: f64::INFINITY, ..k }, distorted] {
        let full = track_with_options(&bad, &model, &image, &truth, &o).unwrap_err();
        let pose_only = track_pose_with_options(&bad, &model, &image, &truth, &o).unwrap_err();
        assert!(matches!(full, PoseError::Intrinsics(_)), "{full:?}");
        assert_eq!(full, pose_only);
        // Checked once instead: refused where they are built, with the same reason.
        assert_eq!(PoseError::Intrinsics(CheckedIntrinsics::new(bad).unwrap_err()), full);
    }
    let checked = CheckedIntrinsics::new(k).unwrap();
    assert_eq!(checked.get(), &k);
    let three = [model[0], model[1], model[2]];
    let three_px = [image[0], image[1], image[2]];
    assert_eq!(
        track_with_options(&k, &three, &three_px, &truth, &o).unwrap_err(),
        track_pose_with_options(&k, &three, &three_px, &truth, &o).unwrap_err()
    );
    let mut nan = image;
    nan[2].x = f64::NAN;
    let full = track_with_options(&k, &model, &nan, &truth, &o).unwrap_err();
    assert!(matches!(full, PoseError::NotFinite { .. }), "{full:?}");
    assert_eq!(full, track_pose_with_options(&k, &model, &nan, &truth, &o).unwrap_err());
    assert_eq!(full, track_pose_checked(&checked, &model, &nan, &truth, &o).unwrap_err());
    assert_eq!(
        track_with_options(&k, &three, &three_px, &truth, &o).unwrap_err(),
        track_pose_checked(&checked, &three, &three_px, &truth, &o).unwrap_err()
    );
}

#[test]
fn track_restarts_when_the_previous_pose_is_useless() {
    let (k, model, truth) = (camera(), tetrahedron(), tilted_tetrahedron_pose());
    let image: [Point2; 4] = std::array::from_fn(|i| k.project(&(truth * model[i])).unwrap());
    // Behind the camera: the warm start cannot even be evaluated.
    let t = track(&k, &model, &image, &Pose::translation(0.0, 0.0, -1.0)).unwrap();
    assert!(t.restarted);
    let (dr, dt) = errors(&t.camera_T_model, &truth);
    assert!(dr < 1e-9 && dt < 1e-9, "{dr} {dt}");
    // Upside down in front of the camera: restarted or not, the answer is the truth.
    let upside_down = Pose::from_parts(
        Translation3::new(0.0, 0.0, 0.9),
        UnitQuaternion::from_scaled_axis(Vec3::new(3.0, 0.0, 0.0)),
    );
    let t = track(&k, &model, &image, &upside_down).unwrap();
    let (dr, dt) = errors(&t.camera_T_model, &truth);
    assert!(dr < 1e-9 && dt < 1e-9, "{dr} {dt}");
}

#[test]
fn track_covariance_equals_estimate_covariance() {
    let (k, model, truth) = (camera(), tetrahedron(), tilted_tetrahedron_pose());
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let image: [Point2; 4] = std::array::from_fn(|i| {
        let p = k.project(&(truth * model[i])).unwrap();
        Point2::new(p.x + 0.5 * gaussian(&mut rng), p.y + 0.5 * gaussian(&mut rng))
    });
    let s = estimate(&k, &model, &image, &PoseOptions::default()).unwrap();
    let t = track(&k, &model, &image, &truth).unwrap();
    assert!(errors(&s.camera_T_model, &t.camera_T_model).0 < 1e-6);
    // The tracked normal matrix is the one before the last, small step (`track_step_tolerance`, 1e-3): the
    // covariances differ by the order of that step (1.4e-4 relative on this draw; 9e-11 tracked from the
    // estimate's pose).
    let (a, b) = (s.covariance, t.covariance(None));
    assert!((a - b).norm() < 1e-3 * a.norm(), "{a} vs {b}");
}

#[test]
fn bad_input_gives_typed_errors() {
    let k = camera();
    let model = tetrahedron();
    let truth = Pose::translation(0.0, 0.0, 0.8);
    let image = project_all(&k, &truth, &model);
    let o = PoseOptions::default();
    assert_eq!(estimate(&k, &model[..3], &image[..3], &o), Err(PoseError::TooFewPoints { got: 3, need: 4 }));
    assert_eq!(estimate(&k, &model, &image[..3], &o), Err(PoseError::LengthMismatch { model: 4, image: 3 }));
    let mut bad = image.clone();
    bad[2].x = f64::NAN;
    assert_eq!(estimate(&k, &model, &bad, &o), Err(PoseError::NotFinite { what: "image point", index: 2 }));
    let line: Vec<Point3> = (0..5).map(|i| Point3::new(0.01 * i as f64, 0.02 * i as f64, 0.0)).collect();
    let line_image = project_all(&k, &truth, &line);
    assert_eq!(estimate(&k, &line, &line_image, &o), Err(PoseError::DegenerateModel));
    let same = vec![model[0]; 4];
    assert_eq!(estimate(&k, &same, &image, &o), Err(PoseError::DegenerateModel));
    let flat_image = vec![Point2::new(100.0, 100.0); 4];
    assert_eq!(estimate(&k, &model, &flat_image, &o), Err(PoseError::DegenerateImage));
    let bad_k = Intrinsics { fx: -1.0, ..k };
    assert!(matches!(estimate(&bad_k, &model, &image, &o), Err(PoseError::Intrinsics(_))));
    let img: [Point2; 4] = std::array::from_fn(|i| image[i]);
    let nan_pose = Pose::translation(f64::NAN, 0.0, 1.0);
    assert_eq!(
        track(&k, &model, &img, &nan_pose),
        Err(PoseError::NotFinite { what: "previous pose", index: 0 })
    );
    assert!(matches!(track(&k, &[model[0]; 3], &[img[0]; 3], &truth), Err(PoseError::TooFewPoints { .. })));
}

#[test]
fn an_object_behind_the_camera_is_rejected() {
    // The pixels of an object behind the camera (its points projected through the centre): no rigid pose in
    // front of the camera explains them exactly.
    let k = camera();
    let model = tetrahedron();
    let truth = Pose::from_parts(
        Translation3::new(0.02, 0.01, -0.8),
        UnitQuaternion::from_scaled_axis(Vec3::new(0.3, 0.5, -0.2)),
    );
    let image: Vec<Point2> = model
        .iter()
        .map(|p| {
            let c = truth * p;
            k.denormalize(c.x / c.z, c.y / c.z)
        })
        .collect();
    match estimate(&k, &model, &image, &PoseOptions::default()) {
        Err(PoseError::BehindCamera) | Err(PoseError::NoConvergence { .. }) => {}
        Ok(s) => assert!(s.reprojection_rms_px > 1.0, "an exact pose in front of the camera: {s:?}"),
        Err(e) => panic!("unexpected error {e}"),
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn random_non_coplanar_sets_are_recovered(
        seed in any::<u64>(), n in 4usize..12, angle in 0.0..1.2f64,
    ) {
        let k = camera();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let model: Vec<Point3> = (0..n)
            .map(|_| Point3::new(rng.random_range(-0.06..0.06), rng.random_range(-0.06..0.06), rng.random_range(-0.06..0.06)))
            .collect();
        let shape = init::model_shape(&model);
        prop_assume!(shape.flatness > 0.1);
        let truth = random_pose(&mut rng, angle.max(1e-3));
        let image = project_all(&k, &truth, &model);
        let s = estimate(&k, &model, &image, &PoseOptions::default()).unwrap();
        let (dr, dt) = errors(&s.camera_T_model, &truth);
        prop_assert!(dr < 1e-8 && dt < 1e-8, "{} rad {} m", dr, dt);
    }
}

/// 20 random points in a 10 cm cube, their noisy pixels with a fraction replaced by uniform outliers; the
/// outlier mask is returned.
fn outlier_problem(
    rng: &mut ChaCha8Rng,
    n: usize,
    outliers: f64,
) -> (Vec<Point3>, Vec<Point2>, Vec<bool>, Pose) {
    testkit::pose_setup::outlier_problem(&camera(), rng, n, (n as f64 * outliers).round() as usize)
}

#[test]
fn robust_finds_the_inliers_with_30_percent_outliers() {
    let k = camera();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let (mut true_inliers, mut found_inliers, mut false_inliers) = (0, 0, 0);
    for trial in 0..100 {
        let (model, image, is_outlier, truth) = outlier_problem(&mut rng, 20, 0.3);
        let options = RobustOptions { seed: trial, ..Default::default() };
        let r = robust(&k, &model, &image, &options).unwrap();
        for (&inl, &out) in r.inliers.iter().zip(&is_outlier) {
            if !out {
                true_inliers += 1;
                found_inliers += inl as usize;
            } else {
                false_inliers += inl as usize;
            }
        }
        let (dr, dt) = errors(&r.solution.camera_T_model, &truth);
        assert!(dr < 3f64.to_radians() && dt < 0.02, "trial {trial}: {dr} rad {dt} m");
        // Same seed, same answer.
        assert_eq!(robust(&k, &model, &image, &options).unwrap(), r);
    }
    let recall = found_inliers as f64 / true_inliers as f64;
    assert!(recall >= 0.99, "recall {recall}");
    assert!(false_inliers <= 5, "{false_inliers} outliers accepted");
}

#[test]
fn robust_without_outliers_equals_estimate() {
    let k = camera();
    let mut rng = ChaCha8Rng::seed_from_u64(10);
    let (model, image, _, _) = outlier_problem(&mut rng, 12, 0.0);
    // 3 px (6 σ of the 0.5 px noise): at the default 2 px a high-leverage inlier can stay out of the
    // consensus (on this draw one at 1.13 px under the fit of all 12 points, 2.06 px under that of the
    // other 11).
    let r = robust(&k, &model, &image, &RobustOptions { threshold_px: 3.0, ..Default::default() }).unwrap();
    let s = estimate(&k, &model, &image, &PoseOptions::default()).unwrap();
    assert_eq!(r.inlier_count, 12);
    assert!(errors(&r.solution.camera_T_model, &s.camera_T_model).0 < 1e-6);
}

#[test]
fn robust_reports_too_few_inliers() {
    let k = camera();
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let (model, image, _, _) = outlier_problem(&mut rng, 10, 1.0);
    let options = RobustOptions { threshold_px: 0.01, ..Default::default() };
    assert!(matches!(robust(&k, &model, &image, &options), Err(PoseError::TooFewInliers { .. })));
}

#[test]
fn p3p_fallback_starts_recover_the_pose() {
    let (k, model, mut rng) = setup(tetrahedron(), 13);
    for _ in 0..50 {
        let truth = random_pose(&mut rng, 45f64.to_radians());
        let image = project_all(&k, &truth, &model);
        let mut c = Candidates::new();
        p3p_starts(&k, &model, &image, &PoseOptions::default(), &mut c);
        let best = c.best().unwrap();
        let (dr, dt) = errors(&best.refined.pose.to_pose(), &truth);
        assert!(dr < 1e-9 && dt < 1e-9);
    }
}

#[test]
fn skewed_intrinsics_are_handled_exactly() {
    let k = Intrinsics { skew: 2.5, ..Intrinsics::new(810.0, 790.0, 322.0, 241.0, 640, 480) };
    let model = tetrahedron();
    let mut rng = ChaCha8Rng::seed_from_u64(14);
    for _ in 0..100 {
        let NoiseFree { truth, image, dr, dt, .. } =
            noise_free(&k, &model, &PoseOptions::default(), &mut rng);
        assert!(dr < 1e-9 && dt < 1e-9, "{dr} {dt}");
        let img: [Point2; 4] = std::array::from_fn(|i| image[i]);
        let previous =
            truth * geometry::se3::exp(&geometry::Vec6::new(0.003, 0.002, -0.004, 0.02, 0.01, -0.015));
        let t = track(&k, &model, &img, &previous).unwrap();
        let (dr, dt) = errors(&t.camera_T_model, &truth);
        assert!(dr < 1e-7 && dt < 1e-7, "{dr} {dt}");
    }
}

#[test]
fn noisy_coplanar_views_fit_at_least_as_well_as_lm_from_truth() {
    // The best answer never fits worse than Levenberg–Marquardt started at the true pose, and when that
    // minimum is within the ambiguity margin it is returned (as the best or an alternative).
    let (k, model, mut rng) = setup(square(), 15);
    let options = PoseOptions::default();
    for _ in 0..300 {
        let truth = random_pose(&mut rng, 45f64.to_radians());
        let image: Vec<Point2> = project_all(&k, &truth, &model)
            .into_iter()
            .map(|p| Point2::new(p.x + 0.5 * gaussian(&mut rng), p.y + 0.5 * gaussian(&mut rng)))
            .collect();
        let s = estimate(&k, &model, &image, &options).unwrap();
        let reference =
            refine::refine(&k, &model, &image, &RigidPose::from_pose(&truth), 100, 1e-12, 1e-12).unwrap();
        let ref_rms = rms(reference.sse, 4);
        // Within the estimator's convergence (steps of 1e-6 against the reference's 1e-12): 3.4e-9 px seen.
        assert!(s.reprojection_rms_px <= ref_rms + 1e-7, "{} > {ref_rms}", s.reprojection_rms_px);
        if ref_rms <= s.reprojection_rms_px + options.ambiguity_rms_px {
            let rp = reference.pose.to_pose();
            let near = |p: &Pose| errors(p, &rp).0 < 1e-4;
            assert!(
                near(&s.camera_T_model) || s.alternatives.iter().any(|a| near(&a.camera_T_model)),
                "the minimum near the truth (rms {ref_rms}) is missing"
            );
        }
    }
}

#[test]
fn track_keeps_the_coplanar_branch_it_is_on() {
    // An ambiguous square view: tracking from near either branch stays on that branch.
    let (k, model, truth) = (camera(), square(), ambiguous_square_pose());
    let image: [Point2; 4] = std::array::from_fn(|i| k.project(&(truth * model[i])).unwrap());
    let s = estimate(&k, &model, &image, &PoseOptions::default()).unwrap();
    let other = s.alternatives[0].camera_T_model;
    let nudge = geometry::se3::exp(&geometry::Vec6::new(0.001, -0.001, 0.002, 0.005, 0.004, -0.003));
    for branch in [truth, other] {
        let t = track(&k, &model, &image, &(branch * nudge)).unwrap();
        let e = errors(&t.camera_T_model, &branch).0;
        assert!(
            e < 1e-4,
            "left the branch: {e} rad, restarted {}, rms {}",
            t.restarted,
            t.reprojection_rms_px
        );
    }
}

#[test]
fn nearly_coplanar_marks_noise_free_are_exact() {
    // A 10 cm square with one corner raised 1.5 cm: flat enough for the coplanar starts, not coplanar.
    let k = camera();
    let mut model = square();
    model[2].z = 0.015;
    let mut rng = ChaCha8Rng::seed_from_u64(16);
    for _ in 0..2000 {
        let NoiseFree { dr, dt, .. } = noise_free(&k, &model, &PoseOptions::default(), &mut rng);
        assert!(dr < 1e-9 && dt < 1e-9, "{dr} rad {dt} m");
    }
}

#[test]
fn track_fed_its_own_output_keeps_a_unit_quaternion_and_the_depth() {
    // A servo loop feeds each frame's tracked pose back as the next warm start. The solver works on a
    // rotation matrix; converting it back to a quaternion without renormalizing let the quaternion's norm
    // error grow by ~9% per frame (4e-16 to 5e-2 in 400 frames), and a non-unit quaternion's matrix scales
    // the model, which the fit absorbs in the depth: a static gripper drifted from 0.58 m to 0.90 m.
    let k = camera();
    let k_guess = Intrinsics::new(746.0, 746.0, 324.0, 239.7, 640, 480);
    let model = testkit::servo_frame::default_marks();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for angle in [30.0, 120.0, 170.0, 178.0] {
        let r = random_pose(&mut rng, 1e-9);
        let axis = nalgebra::Unit::new_normalize(Vec3::new(0.3, -0.8, 0.5));
        let truth =
            Pose::from_parts(r.translation, UnitQuaternion::from_axis_angle(&axis, f64::to_radians(angle)));
        let clean: [Point2; 4] = std::array::from_fn(|i| k.project(&(truth * model[i])).unwrap());
        let mut pose = track(&k_guess, &model, &clean, &truth).unwrap().camera_T_model;
        let reference = pose.translation.vector.z;
        // The drift is judged on means over blocks of 100 frames: one 0.8 px frame's depth is off by up
        // to 6.5 cm at 120 deg, the mean of 100 by a tenth of that; the drift this guards against was 32 cm.
        let mut block = 0.0;
        for frame in 0..1500 {
            let image =
                clean.map(|p| Point2::new(p.x + 0.8 * gaussian(&mut rng), p.y + 0.8 * gaussian(&mut rng)));
            pose = track(&k_guess, &model, &image, &pose).unwrap().camera_T_model;
            let norm_error = (pose.rotation.quaternion().norm() - 1.0).abs();
            assert!(norm_error < 1e-12, "{angle} deg, frame {frame}: |q| − 1 = {norm_error:e}");
            block += pose.translation.vector.z - reference;
            if frame % 100 == 99 {
                let dz = block / 100.0;
                assert!(dz.abs() < 0.01, "{angle} deg, frames to {frame}: depth drifted by {dz} m");
                block = 0.0;
            }
        }
    }
}

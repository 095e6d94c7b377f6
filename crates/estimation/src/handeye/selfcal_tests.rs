use super::*;
use crate::handeye::reprojection::project;
use crate::handeye::synthetic;
use crate::handeye::tests::pixels::{scene, target};
use crate::handeye::{Method, calibrate_eye_to_hand};
use crate::pose::{self, PoseOptions};
use geometry::se3::distance;
use geometry::{Point2, Point3, Vec3};
use nalgebra::UnitQuaternion;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn k_true() -> Intrinsics {
    Intrinsics::new(800.0, 790.0, 320.0, 240.0, 640, 480)
}

/// A guess 20 % short in focal length and 10 px off in principal point.
fn k_guess() -> Intrinsics {
    let k = k_true();
    Intrinsics { fx: 0.8 * k.fx, fy: 0.8 * k.fy, cx: k.cx + 10.0, cy: k.cy - 10.0, ..k }
}

fn pixels_of(d: &synthetic::Stations, k: &Intrinsics, pts: &[Point3]) -> Vec<Vec<Option<Point2>>> {
    d.camera_poses.iter().map(|c| project(k, c, pts)).collect()
}

/// The stations of `scene(setup, seed)` and the noise-free pixels of `pts` at them through `k`.
fn seen(
    setup: Setup,
    seed: u64,
    k: &Intrinsics,
    pts: &[Point3],
) -> (synthetic::Stations, Vec<Vec<Option<Point2>>>) {
    let d = scene(setup, seed);
    let px = pixels_of(&d, k, pts);
    (d, px)
}

/// The start a calibration run has: PnP with the guessed `K` at every station, then the pose-level
/// maximum-likelihood hand-eye calibration on those poses.
fn start_from_guess(
    d: &synthetic::Stations,
    guess: &Intrinsics,
    pts: &[Point3],
    px: &[Vec<Option<Point2>>],
) -> (Pose, Pose) {
    let camera: Vec<Pose> = px
        .iter()
        .map(|p| {
            let p: Vec<Point2> = p.iter().map(|u| u.unwrap()).collect();
            pose::estimate(guess, pts, &p, &PoseOptions::default()).unwrap().camera_T_model
        })
        .collect();
    let cal = calibrate_eye_to_hand(&d.robot_poses, &camera, Method::MaximumLikelihood).unwrap();
    (cal.gripper_T_target, cal.base_T_camera)
}

/// The self-calibration of `d`'s stations from the pixels `px` of `pts` (0.5 px noise), the intrinsics guess
/// `guess` and the start `init` (all unknowns free).
fn self_calibrate(
    setup: Setup,
    d: &synthetic::Stations,
    guess: &Intrinsics,
    pts: &[Point3],
    px: &[Vec<Option<Point2>>],
    init: (Pose, Pose),
) -> SelfCalibration {
    let images = ImagePoints { intrinsics: guess, target_points: pts, pixels: px, pixel_sigma: 0.5 };
    calibrate(setup, &d.robot_poses, &images, init, &Unknowns::default()).unwrap()
}

fn assert_exact(s: &SelfCalibration, d: &synthetic::Stations, k: &Intrinsics, tol: f64) {
    let e = [s.intrinsics.fx - k.fx, s.intrinsics.fy - k.fy, s.intrinsics.cx - k.cx, s.intrinsics.cy - k.cy];
    assert!(e.iter().all(|v| v.abs() < tol * 1e3), "K error {e:?}");
    let (rx, tx) = distance(&s.x, &d.x);
    let (rz, tz) = distance(&s.z, &d.z);
    assert!(rx < tol && tx < tol && rz < tol && tz < tol, "{rx} {tx} {rz} {tz}");
    assert!(s.rms_pixels < 1e-6, "{}", s.rms_pixels);
}

#[test]
fn noise_free_pixels_give_k_from_a_wrong_start() {
    let (k, guess, pts) = (k_true(), k_guess(), target());
    for seed in [31, 32, 33] {
        let (d, px) = seen(Setup::EyeToHand, seed, &k, &pts);
        let init = start_from_guess(&d, &guess, &pts, &px);
        // The start is biased by the guess (several mm in depth).
        assert!(distance(&init.1, &d.z).1 > 1e-3);
        let s = self_calibrate(Setup::EyeToHand, &d, &guess, &pts, &px, init);
        assert_exact(&s, &d, &k, 1e-9);
        assert!(s.condition > 1.0 && s.condition < CONDITION_LIMIT);
    }
}

/// The gripper's 4 marks: a small, nearly planar target (a 6 cm square, one mark 5 mm proud).
fn four_marks() -> Vec<Point3> {
    vec![
        Point3::new(-0.03, -0.03, 0.0),
        Point3::new(0.03, -0.03, 0.0),
        Point3::new(0.03, 0.03, 0.005),
        Point3::new(-0.03, 0.03, 0.0),
    ]
}

#[test]
fn four_marks_are_enough() {
    let (k, guess, pts) = (k_true(), k_guess(), four_marks());
    let (d, px) = seen(Setup::EyeToHand, 41, &k, &pts);
    let init = (d.x * geometry::se3::exp(&Vec6::new(0.01, -0.01, 0.02, 0.03, -0.02, 0.01)), d.z);
    assert_exact(&self_calibrate(Setup::EyeToHand, &d, &guess, &pts, &px, init), &d, &k, 1e-8);
}

#[test]
fn eye_in_hand_is_exact_too() {
    let (k, pts) = (k_true(), target());
    let (d, px) = seen(Setup::EyeInHand, 17, &k, &pts);
    let guess = Intrinsics { fx: 0.9 * k.fx, fy: 1.1 * k.fy, cx: k.cx - 8.0, ..k };
    let init = (d.x * geometry::se3::exp(&Vec6::new(0.005, 0.0, -0.01, 0.02, 0.0, -0.01)), d.z);
    assert_exact(&self_calibrate(Setup::EyeInHand, &d, &guess, &pts, &px, init), &d, &k, 1e-8);
}

#[test]
fn the_jacobian_matches_finite_differences() {
    let (k, pts) = (k_true(), target());
    let (d, px) = seen(Setup::EyeToHand, 5, &k, &pts);
    let images = ImagePoints { intrinsics: &k, target_points: &pts, pixels: &px, pixel_sigma: 0.5 };
    let bundle =
        Bundle { setup: Setup::EyeToHand, a: &d.robot_poses, images: &images, unknowns: Unknowns::default() };
    // Away from the solution, so that the residuals are not zero.
    let p: Param = (
        k_guess(),
        d.x * geometry::se3::exp(&Vec6::new(0.01, 0.02, -0.01, 0.05, -0.03, 0.02)),
        d.z * geometry::se3::exp(&Vec6::new(-0.02, 0.01, 0.03, 0.01, 0.02, -0.04)),
    );
    let residuals = |p: &Param| -> Vec<(nalgebra::Vector2<f64>, SMatrix<f64, 2, 16>)> {
        let (k, x, z) = p;
        let mut out = Vec::new();
        for (i, a) in d.robot_poses.iter().enumerate() {
            let c = camera_T_target(Setup::EyeToHand, x, z, a);
            let ep = station_maps(Setup::EyeToHand, x, z, a, &c).0;
            for (q, u) in pts.iter().zip(&px[i]) {
                out.push(point_residual(k, &(c * q), &u.unwrap(), &ep).unwrap());
            }
        }
        out
    };
    let at = residuals(&p);
    let mut worst: f64 = 0.0;
    for col in 0..16 {
        let h = if col < 4 { 1e-4 } else { 1e-7 };
        let mut d = Vec16::zeros();
        d[col] = h;
        let (plus, minus) = (residuals(&bundle.retract(&p, &d)), residuals(&bundle.retract(&p, &(-d))));
        for ((r, (ep, _)), (em, _)) in at.iter().zip(&plus).zip(&minus) {
            let fd = (ep - em) / (2.0 * h);
            let an = r.1.column(col);
            worst = worst.max((fd - an).norm() / (1.0 + an.norm()));
        }
    }
    assert!(worst < 1e-5, "relative Jacobian error {worst}");
}

/// Over noisy trials the spread of the estimated `K` is the predicted one (`intrinsics_sigma`), and the
/// errors are within a few of those sigmas.
#[test]
fn the_covariance_of_k_predicts_its_spread() {
    let (k, pts, sigma) = (k_true(), target(), 0.5);
    let d = scene(Setup::EyeToHand, 31);
    let exact = pixels_of(&d, &k, &pts);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let trials = 60;
    let (mut sq, mut predicted) = ([0.0; 4], [0.0; 4]);
    for _ in 0..trials {
        let px: Vec<Vec<Option<Point2>>> = exact
            .iter()
            .map(|s| {
                s.iter()
                    .map(|u| {
                        u.map(|u| {
                            Point2::new(
                                u.x + sigma * synthetic::gauss(&mut rng),
                                u.y + sigma * synthetic::gauss(&mut rng),
                            )
                        })
                    })
                    .collect()
            })
            .collect();
        let images =
            ImagePoints { intrinsics: &k_guess(), target_points: &pts, pixels: &px, pixel_sigma: sigma };
        let s =
            calibrate(Setup::EyeToHand, &d.robot_poses, &images, (d.x, d.z), &Unknowns::default()).unwrap();
        let e =
            [s.intrinsics.fx - k.fx, s.intrinsics.fy - k.fy, s.intrinsics.cx - k.cx, s.intrinsics.cy - k.cy];
        for i in 0..4 {
            assert!(
                e[i].abs() < 5.0 * s.intrinsics_sigma[i],
                "{i}: {} vs sigma {}",
                e[i],
                s.intrinsics_sigma[i]
            );
            sq[i] += e[i] * e[i] / trials as f64;
            predicted[i] += s.intrinsics_sigma[i] / trials as f64;
        }
    }
    for i in 0..4 {
        let ratio = sq[i].sqrt() / predicted[i];
        assert!((0.7..1.4).contains(&ratio), "parameter {i}: rms error / predicted sigma = {ratio}");
    }
}

#[test]
fn too_few_stations_pure_translations_and_one_axis_are_refused() {
    let (k, pts) = (k_true(), target());
    let (d, px) = seen(Setup::EyeToHand, 31, &k, &pts);
    let images = ImagePoints { intrinsics: &k, target_points: &pts, pixels: &px[..2], pixel_sigma: 0.5 };
    let e = calibrate(Setup::EyeToHand, &d.robot_poses[..2], &images, (d.x, d.z), &Unknowns::default())
        .unwrap_err();
    assert!(matches!(e, SelfCalError::Stations(HandEyeError::TooFewStations { given: 2, .. })), "{e:?}");

    // Pure translations: the gripper keeps its orientation.
    let mut t = d.clone();
    for (i, g) in t.robot_poses.iter_mut().enumerate() {
        *g = Pose::from_parts(
            Vec3::new(0.5 + 0.01 * i as f64, 0.02 * (i % 3) as f64, 0.4).into(),
            d.robot_poses[0].rotation,
        );
    }
    t.camera_poses = t.robot_poses.iter().map(|g| t.z.inverse() * g * t.x).collect();
    let px = pixels_of(&t, &k, &pts);
    let images = ImagePoints { intrinsics: &k, target_points: &pts, pixels: &px, pixel_sigma: 0.5 };
    let e =
        calibrate(Setup::EyeToHand, &t.robot_poses, &images, (t.x, t.z), &Unknowns::default()).unwrap_err();
    assert!(matches!(e, SelfCalError::Stations(HandEyeError::NoRotation { .. })), "{e:?}");
    assert!(e.to_string().contains("rotate"), "{e}");

    let o = one_axis(&d);
    let px = pixels_of(&o, &k, &pts);
    let images = ImagePoints { intrinsics: &k, target_points: &pts, pixels: &px, pixel_sigma: 0.5 };
    let e =
        calibrate(Setup::EyeToHand, &o.robot_poses, &images, (o.x, o.z), &Unknowns::default()).unwrap_err();
    assert!(matches!(e, SelfCalError::Stations(HandEyeError::ParallelAxes { .. })), "{e:?}");
}

/// The stations of `d` replaced by rotations about one axis (through the gripper origin) and translations.
fn one_axis(d: &synthetic::Stations) -> synthetic::Stations {
    let mut o = d.clone();
    let axis = Vec3::new(0.3, -0.5, 0.8).normalize();
    let g0 = d.robot_poses[0];
    for (i, g) in o.robot_poses.iter_mut().enumerate() {
        let rot = UnitQuaternion::from_scaled_axis(axis * (0.06 * i as f64 - 0.5));
        *g = g0 * Pose::from_parts(Vec3::new(0.01 * i as f64, 0.02, -0.005 * i as f64).into(), rot);
    }
    o.camera_poses = o.robot_poses.iter().map(|g| o.z.inverse() * g * o.x).collect();
    o
}

/// The information check alone names what rotations about one axis leave free: the hand-eye translation
/// along the axis.
#[test]
fn the_information_check_names_the_free_parameter() {
    let (k, pts) = (k_true(), target());
    let o = one_axis(&scene(Setup::EyeToHand, 31));
    let px = pixels_of(&o, &k, &pts);
    let images = ImagePoints { intrinsics: &k, target_points: &pts, pixels: &px, pixel_sigma: 0.5 };
    let bundle =
        Bundle { setup: Setup::EyeToHand, a: &o.robot_poses, images: &images, unknowns: Unknowns::default() };
    let (_, _, h, _) = bundle.accumulate(&(k, o.x, o.z), true).unwrap();
    let e = check_information(Setup::EyeToHand, &h).unwrap_err();
    let SelfCalError::Unobservable { parameter, condition } = e else { panic!("{e:?}") };
    assert!(condition > CONDITION_LIMIT, "{condition}");
    assert!(parameter.ends_with("translation"), "{parameter}");
    // A well-spread set passes it.
    let (d, px) = seen(Setup::EyeToHand, 31, &k, &pts);
    let images = ImagePoints { intrinsics: &k, target_points: &pts, pixels: &px, pixel_sigma: 0.5 };
    let bundle =
        Bundle { setup: Setup::EyeToHand, a: &d.robot_poses, images: &images, unknowns: Unknowns::default() };
    let (_, _, h, _) = bundle.accumulate(&(k, d.x, d.z), true).unwrap();
    assert!(check_information(Setup::EyeToHand, &h).unwrap() < 1e8);
}

/// With the target known in the gripper frame, pure translations (which leave `X`'s rotation free when it is
/// unknown) fix `K` and `Z`: the marks seen along the motion are a calibration object in the base frame. A
/// motion that keeps them in one plane does not.
#[test]
fn a_known_target_needs_no_rotation() {
    let (k, guess, pts) = (k_true(), k_guess(), four_marks());
    let d = scene(Setup::EyeToHand, 41);
    let mut t = d.clone();
    let r0 = d.robot_poses[0].rotation;
    for (i, g) in t.robot_poses.iter_mut().enumerate() {
        let f = i as f64;
        let step = Vec3::new(0.5 + 0.01 * (f % 5.0), 0.015 * (f % 3.0) - 0.015, 0.35 + 0.012 * (f % 4.0));
        *g = Pose::from_parts(step.into(), r0);
    }
    t.camera_poses = t.robot_poses.iter().map(|g| t.z.inverse() * g * t.x).collect();
    let px = pixels_of(&t, &k, &pts);
    let images = ImagePoints { intrinsics: &guess, target_points: &pts, pixels: &px, pixel_sigma: 0.5 };
    let known = Unknowns { x_known: true };
    let z0 = t.z * geometry::se3::exp(&Vec6::new(0.02, -0.01, 0.03, 0.02, 0.01, -0.02));
    let s = calibrate(Setup::EyeToHand, &t.robot_poses, &images, (t.x, z0), &known).unwrap();
    assert_exact(&s, &t, &k, 1e-8);
    assert!((0..6).all(|i| s.covariance[(4 + i, 4 + i)] == 0.0));
    let e =
        calibrate(Setup::EyeToHand, &t.robot_poses, &images, (t.x, z0), &Unknowns::default()).unwrap_err();
    assert!(matches!(e, SelfCalError::Stations(HandEyeError::NoRotation { .. })), "{e:?}");
    // One mark moved in a plane: a planar calibration object seen in one view fixes 8 of the 10 unknowns.
    for (i, g) in t.robot_poses.iter_mut().enumerate() {
        let f = i as f64;
        *g = Pose::from_parts(Vec3::new(0.5 + 0.02 * (f % 4.0), 0.02 * (f / 4.0).floor(), 0.4).into(), r0);
    }
    t.camera_poses = t.robot_poses.iter().map(|g| t.z.inverse() * g * t.x).collect();
    let one = [Point3::new(0.01, -0.02, 0.0)];
    let px: Vec<Vec<Option<Point2>>> = t.camera_poses.iter().map(|c| project(&k, c, &one)).collect();
    let images = ImagePoints { intrinsics: &k, target_points: &one, pixels: &px, pixel_sigma: 0.5 };
    let e = calibrate(Setup::EyeToHand, &t.robot_poses, &images, (t.x, t.z), &known).unwrap_err();
    assert!(matches!(e, SelfCalError::Unobservable { .. }), "{e:?}");
}

#[test]
fn a_bad_start_is_refused() {
    let (k, pts) = (k_true(), target());
    let (d, px) = seen(Setup::EyeToHand, 31, &k, &pts);
    let bad = Intrinsics { fx: -1.0, ..k };
    let images = ImagePoints { intrinsics: &bad, target_points: &pts, pixels: &px, pixel_sigma: 0.5 };
    let e =
        calibrate(Setup::EyeToHand, &d.robot_poses, &images, (d.x, d.z), &Unknowns::default()).unwrap_err();
    assert!(matches!(e, SelfCalError::BadStart(_)), "{e:?}");
    let images = ImagePoints { intrinsics: &k, target_points: &pts, pixels: &px, pixel_sigma: 0.0 };
    let e =
        calibrate(Setup::EyeToHand, &d.robot_poses, &images, (d.x, d.z), &Unknowns::default()).unwrap_err();
    assert!(matches!(e, SelfCalError::Stations(HandEyeError::Degenerate(_))), "{e:?}");
}

mod properties {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(16))]
        /// Noise-free stations of any seed and count, a start off in focal (±20 %) and principal point
        /// (±10 px) and in the hand-eye unknowns: the fit recovers all of them.
        #[test]
        fn noise_free_exactness(seed in 0u64..100_000, n in 5usize..21, f in 0.8f64..1.2,
                                du in -10.0f64..10.0, dv in -10.0f64..10.0) {
            let (k, pts) = (k_true(), target());
            let mut d = scene(Setup::EyeToHand, seed);
            d.robot_poses.truncate(n);
            d.camera_poses.truncate(n);
            let px = pixels_of(&d, &k, &pts);
            let guess = Intrinsics { fx: f * k.fx, fy: f * k.fy, cx: k.cx + du, cy: k.cy + dv, ..k };
            let init = (d.x * geometry::se3::exp(&Vec6::new(0.01, -0.01, 0.01, 0.02, 0.01, -0.02)),
                        d.z * geometry::se3::exp(&Vec6::new(-0.02, 0.01, 0.03, 0.01, -0.01, 0.01)));
            let s = self_calibrate(Setup::EyeToHand, &d, &guess, &pts, &px, init);
            let e = (s.intrinsics.fx - k.fx).abs().max((s.intrinsics.cx - k.cx).abs());
            let (rz, tz) = distance(&s.z, &d.z);
            prop_assert!(e < 1e-6 && rz < 1e-9 && tz < 1e-9, "K {:?}, Z {} {}", s.intrinsics, rz, tz);
        }
    }
}

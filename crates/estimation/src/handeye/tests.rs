//! Tests of the hand-eye solvers: noise-free exactness of every method in both setups, accuracy under noise,
//! the data checks.

use super::synthetic::{self, ISSUE_NOISE, NOISE_FREE};
use super::*;
use geometry::se3::distance;

fn errors(setup: Setup, method: Method, data: &synthetic::Stations) -> (f64, f64, f64, f64) {
    let s = solve(setup, &data.robot_poses, &data.camera_poses, &Options { method, noise: None }).unwrap();
    let (rx, tx) = distance(&s.x, &data.x);
    let (rz, tz) = distance(&s.z, &data.z);
    (rx, tx, rz, tz)
}

#[test]
fn every_method_is_exact_without_noise() {
    for setup in [Setup::EyeToHand, Setup::EyeInHand] {
        for seed in 0..5 {
            for n in [3, 5, 20] {
                let data = synthetic::stations(setup, n, &NOISE_FREE, 100 + seed);
                for method in Method::ALL {
                    let (rx, tx, rz, tz) = errors(setup, method, &data);
                    assert!(
                        rx < 1e-9 && tx < 1e-9 && rz < 1e-9 && tz < 1e-9,
                        "{setup:?} {method} n={n} seed={seed}: X {rx:.2e} rad {tx:.2e} m, Z {rz:.2e} rad {tz:.2e} m"
                    );
                }
            }
        }
    }
}

#[test]
fn outputs_are_named_by_what_they_map() {
    let data = synthetic::stations(Setup::EyeToHand, 12, &NOISE_FREE, 3);
    let c = calibrate_eye_to_hand(&data.robot_poses, &data.camera_poses, Method::DornaikaHoraud).unwrap();
    // A point on the target, seen by the camera at station 4, mapped into the base two ways.
    let p_target = nalgebra::Point3::new(0.01, -0.02, 0.03);
    let via_gripper = data.robot_poses[4] * c.gripper_T_target * p_target;
    let via_camera = c.base_T_camera * data.camera_poses[4] * p_target;
    assert!((via_gripper - via_camera).norm() < 1e-12);
    assert!(c.residuals.translation_max_m < 1e-12 && c.warnings.is_empty() && c.noise.is_none());

    let data = synthetic::stations(Setup::EyeInHand, 12, &NOISE_FREE, 4);
    let c = calibrate_eye_in_hand(&data.robot_poses, &data.camera_poses, Method::DornaikaHoraud).unwrap();
    let via_camera = data.robot_poses[4] * c.gripper_T_camera * data.camera_poses[4] * p_target;
    let direct = c.base_T_target * p_target;
    assert!((via_camera - direct).norm() < 1e-12);
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// Medians over trials of (X rot deg, X mm, Z rot deg, Z mm).
fn accuracy(setup: Setup, method: Method, trials: u64) -> [f64; 4] {
    let mut e: [Vec<f64>; 4] = Default::default();
    for seed in 0..trials {
        let data = synthetic::stations(setup, 20, &ISSUE_NOISE, 1000 + seed);
        let (rx, tx, rz, tz) = errors(setup, method, &data);
        e[0].push(rx.to_degrees());
        e[1].push(tx * 1e3);
        e[2].push(rz.to_degrees());
        e[3].push(tz * 1e3);
    }
    e.map(median)
}

#[test]
fn methods_are_accurate_under_the_issue_noise() {
    // 30 trials (the 200-trial table is in docs/handeye.md): loose bounds that every sane method meets, and the
    // maximum-likelihood method clearly better than the closed forms on the eye-to-hand camera translation.
    for setup in [Setup::EyeToHand, Setup::EyeInHand] {
        let dh = accuracy(setup, Method::DornaikaHoraud, 30);
        let ml = accuracy(setup, Method::MaximumLikelihood, 30);
        for method in Method::ALL {
            let a = accuracy(setup, method, 30);
            assert!(a[0] < 0.3 && a[2] < 0.3 && a[1] < 5.0 && a[3] < 8.0, "{setup:?} {method}: {a:?}");
        }
        assert!(ml[0] < dh[0] && ml[2] < dh[2] && ml[3] < dh[3], "{setup:?}: ML {ml:?} vs DH {dh:?}");
    }
}

#[test]
fn known_noise_gives_the_same_answer_as_estimated_noise() {
    let data = synthetic::stations(Setup::EyeToHand, 20, &ISSUE_NOISE, 77);
    let est =
        calibrate_eye_to_hand(&data.robot_poses, &data.camera_poses, Method::MaximumLikelihood).unwrap();
    let known = calibrate_eye_to_hand_with(
        &data.robot_poses,
        &data.camera_poses,
        &Options { method: Method::MaximumLikelihood, noise: Some(ISSUE_NOISE) },
    )
    .unwrap();
    let (r, t) = distance(&est.gripper_T_target, &known.gripper_T_target);
    assert!(r < 0.05f64.to_radians() && t < 0.5e-3, "{r} {t}");
    // The estimated levels are of the right size (sums are what the data identify).
    let n = est.noise.unwrap();
    let sr = (n.robot_rotation_rad.powi(2) + n.camera_rotation_rad.powi(2)).sqrt();
    let st = (n.robot_translation_m.powi(2) + n.camera_translation_m.powi(2)).sqrt();
    let (sr0, st0) =
        (ISSUE_NOISE.robot_rotation_rad * 2f64.sqrt(), ISSUE_NOISE.robot_translation_m * 2f64.sqrt());
    assert!(sr > 0.5 * sr0 && sr < 2.0 * sr0 && st > 0.5 * st0 && st < 2.0 * st0, "{n:?}");
}

#[test]
fn too_few_or_mismatched_stations_are_errors() {
    let data = synthetic::stations(Setup::EyeToHand, 5, &NOISE_FREE, 1);
    let e = calibrate_eye_to_hand(&data.robot_poses[..2], &data.camera_poses[..2], Method::TsaiLenz);
    assert_eq!(e.unwrap_err(), HandEyeError::TooFewStations { given: 2, needed: 3 });
    let e = calibrate_eye_to_hand(&data.robot_poses, &data.camera_poses[..4], Method::TsaiLenz);
    assert_eq!(e.unwrap_err(), HandEyeError::LengthMismatch { robot: 5, camera: 4 });
    let c = calibrate_eye_to_hand(&data.robot_poses, &data.camera_poses, Method::TsaiLenz).unwrap();
    assert_eq!(c.warnings, vec![HandEyeWarning::FewStations { given: 5 }]);
    let mut bad = data.robot_poses.clone();
    bad[2].translation.vector.x = f64::NAN;
    let e = calibrate_eye_to_hand(&bad, &data.camera_poses, Method::TsaiLenz);
    assert_eq!(e.unwrap_err(), HandEyeError::NonFinite { which: "robot", index: 2 });
}

/// Stations whose motions all rotate about (nearly) one axis of the gripper frame.
fn one_axis_stations(setup: Setup, wobble_deg: f64) -> synthetic::Stations {
    let mut data = synthetic::stations(setup, 10, &NOISE_FREE, 5);
    let g0 = data.robot_poses[0];
    let axis = geometry::Vec3::new(0.3, -0.5, 0.8).normalize();
    for i in 0..10 {
        let wob = geometry::Vec3::new(0.0, (i % 2) as f64, ((i + 1) % 2) as f64) * wobble_deg.to_radians();
        let rot = nalgebra::UnitQuaternion::from_scaled_axis(axis * (0.2 * i as f64) + wob);
        let g =
            g0 * Pose::from_parts(geometry::Vec3::new(0.05 * i as f64, 0.02, -0.01 * i as f64).into(), rot);
        data.robot_poses[i] = g;
        data.camera_poses[i] = match setup {
            Setup::EyeToHand => data.z.inverse() * g * data.x,
            Setup::EyeInHand => data.x.inverse() * g.inverse() * data.z,
        };
    }
    data
}

#[test]
fn parallel_rotation_axes_are_an_error_and_near_parallel_a_warning() {
    for setup in [Setup::EyeToHand, Setup::EyeInHand] {
        let d = one_axis_stations(setup, 0.0);
        let e = solve(setup, &d.robot_poses, &d.camera_poses, &Options::default()).unwrap_err();
        assert!(matches!(e, HandEyeError::ParallelAxes { spread_deg } if spread_deg < 1.0), "{e:?}");
        let d = one_axis_stations(setup, 2.0);
        let s = solve(setup, &d.robot_poses, &d.camera_poses, &Options::default()).unwrap();
        assert!(
            s.warnings.iter().any(|w| matches!(w, HandEyeWarning::SmallAxisSpread { .. })),
            "{:?}",
            s.warnings
        );
    }
}

#[test]
fn pure_translations_are_an_error() {
    let mut data = synthetic::stations(Setup::EyeToHand, 6, &NOISE_FREE, 9);
    for i in 0..6 {
        let g = Pose::from_parts(
            (data.robot_poses[0].translation.vector + geometry::Vec3::new(0.01 * i as f64, 0.0, 0.0)).into(),
            data.robot_poses[0].rotation,
        );
        data.robot_poses[i] = g;
        data.camera_poses[i] = data.z.inverse() * g * data.x;
    }
    let e = calibrate_eye_to_hand(&data.robot_poses, &data.camera_poses, Method::Shah).unwrap_err();
    assert!(matches!(e, HandEyeError::NoRotation { .. }), "{e:?}");
}

#[test]
fn swapped_setups_and_inverted_poses_are_detected() {
    let data = synthetic::stations(Setup::EyeInHand, 15, &ISSUE_NOISE, 11);
    let e =
        calibrate_eye_to_hand(&data.robot_poses, &data.camera_poses, Method::MaximumLikelihood).unwrap_err();
    assert!(matches!(e, HandEyeError::LooksInverted { setup: "eye-to-hand", .. }), "{e:?}");
    let data = synthetic::stations(Setup::EyeToHand, 15, &ISSUE_NOISE, 12);
    let inverted: Vec<Pose> = data.camera_poses.iter().map(|p| p.inverse()).collect();
    let e = calibrate_eye_to_hand(&data.robot_poses, &inverted, Method::MaximumLikelihood).unwrap_err();
    assert!(matches!(e, HandEyeError::LooksInverted { .. }), "{e:?}");
    // Shuffled camera poses: the motions do not match.
    let mut shuffled = data.camera_poses.clone();
    shuffled.reverse();
    let e = calibrate_eye_to_hand(&data.robot_poses, &shuffled, Method::MaximumLikelihood).unwrap_err();
    assert!(matches!(e, HandEyeError::MotionsDoNotMatch { .. }), "{e:?}");
}

#[test]
fn an_outlier_station_is_flagged() {
    for setup in [Setup::EyeToHand, Setup::EyeInHand] {
        let mut data = synthetic::stations(setup, 20, &ISSUE_NOISE, 21);
        let clean = solve(setup, &data.robot_poses, &data.camera_poses, &Options::default()).unwrap();
        assert!(clean.warnings.is_empty(), "{:?}", clean.warnings);
        // Station 7's camera pose off by 3 degrees and 2 cm.
        data.camera_poses[7] *=
            geometry::se3::exp(&geometry::Vec6::new(0.02, 0.0, 0.0, 0.0, 3f64.to_radians(), 0.0));
        let s = solve(setup, &data.robot_poses, &data.camera_poses, &Options::default()).unwrap();
        let flagged: Vec<usize> = s
            .warnings
            .iter()
            .filter_map(|w| match w {
                HandEyeWarning::OutlierStation { index, .. } => Some(*index),
                _ => None,
            })
            .collect();
        assert_eq!(flagged, vec![7], "{setup:?}: {:?}", s.warnings);
    }
}

#[test]
fn method_names_round_trip() {
    for m in Method::ALL {
        assert_eq!(Method::from_name(m.name()), Some(m));
    }
    assert_eq!(Method::from_name("opencv"), None);
    assert_eq!(Setup::from_name("eye-in-hand"), Some(Setup::EyeInHand));
    assert_eq!(Setup::from_name(Setup::EyeToHand.name()), Some(Setup::EyeToHand));
}

/// The accuracy table of docs/handeye.md for the Rust side (200 trials; run by hand:
/// `cargo test -p servograsp-estimation --release handeye::tests::accuracy_table -- --ignored --nocapture`).
#[test]
#[ignore]
fn accuracy_table() {
    let trials: u64 = std::env::var("TRIALS").ok().and_then(|s| s.parse().ok()).unwrap_or(200);
    for setup in [Setup::EyeToHand, Setup::EyeInHand] {
        for method in Method::ALL {
            let a = accuracy(setup, method, trials);
            println!(
                "{:12} {:26} X {:.3} deg {:.3} mm   Z {:.3} deg {:.3} mm",
                setup.name(),
                method.name(),
                a[0],
                a[1],
                a[2],
                a[3]
            );
        }
        let mut e: [Vec<f64>; 4] = Default::default();
        for seed in 0..trials {
            let data = synthetic::stations(setup, 20, &ISSUE_NOISE, 1000 + seed);
            let s = solve(
                setup,
                &data.robot_poses,
                &data.camera_poses,
                &Options { method: Method::MaximumLikelihood, noise: Some(ISSUE_NOISE) },
            )
            .unwrap();
            let (rx, tx) = distance(&s.x, &data.x);
            let (rz, tz) = distance(&s.z, &data.z);
            e[0].push(rx.to_degrees());
            e[1].push(tx * 1e3);
            e[2].push(rz.to_degrees());
            e[3].push(tz * 1e3);
        }
        println!("{:12} {:26} {:?}", setup.name(), "ML known noise", e.map(median));
    }
}

/// Prints the Cramér–Rao bound of both unknowns: the median error of an efficient estimator (Gaussian samples
/// of each trial's bound), as rotation angle and distance, over the trials of `accuracy_table`.
#[test]
#[ignore]
fn cramer_rao_table() {
    use rand::SeedableRng;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    for setup in [Setup::EyeToHand, Setup::EyeInHand] {
        let mut e: [Vec<f64>; 4] = Default::default();
        for seed in 0..200 {
            let data = synthetic::stations(setup, 20, &NOISE_FREE, 1000 + seed);
            let b: Vec<Pose> = match setup {
                Setup::EyeToHand => data.camera_poses.clone(),
                Setup::EyeInHand => data.camera_poses.iter().map(|p| p.inverse()).collect(),
            };
            let c = ml::cramer_rao(&b, setup == Setup::EyeInHand, &data.x, &ISSUE_NOISE).unwrap();
            let l = nalgebra::Cholesky::new(c).unwrap().l();
            for _ in 0..50 {
                let g = nalgebra::SVector::<f64, 12>::from_fn(|_, _| {
                    let p = synthetic::perturb(&Pose::identity(), 0.0, 1.0, &mut rng);
                    p.translation.vector.x
                });
                let d = l * g;
                let norm3 = |o: usize| (d[o].powi(2) + d[o + 1].powi(2) + d[o + 2].powi(2)).sqrt();
                e[0].push(norm3(3).to_degrees());
                e[1].push(norm3(0) * 1e3);
                e[2].push(norm3(9).to_degrees());
                e[3].push(norm3(6) * 1e3);
            }
        }
        let m = e.map(median);
        println!(
            "{} Cramér-Rao median: X {:.3} deg {:.3} mm  Z {:.3} deg {:.3} mm",
            setup.name(),
            m[0],
            m[1],
            m[2],
            m[3]
        );
    }
}

pub(in crate::handeye) mod pixels {
    use super::*;
    use crate::handeye::reprojection::{ImagePoints, project, refine};
    use geometry::{Intrinsics, Point3, Vec3};
    use nalgebra::UnitQuaternion;

    /// A camera pose looking from `eye` at `at` (z forward).
    pub(in crate::handeye) fn look_at(eye: Vec3, at: Vec3) -> Pose {
        let z = (at - eye).normalize();
        let x = z.cross(&Vec3::z()).normalize();
        let y = z.cross(&x);
        let r = nalgebra::Rotation3::from_basis_unchecked(&[x, y, z]);
        Pose::from_parts(eye.into(), UnitQuaternion::from_rotation_matrix(&r))
    }

    /// Stations whose camera sees the target: eye-to-hand camera at (1.2, 0, 0.6) looking at the workspace;
    /// eye-in-hand camera looking along the tool at a target 0.3-0.6 m below.
    pub(in crate::handeye) fn scene(setup: Setup, seed: u64) -> synthetic::Stations {
        let mut d = synthetic::stations(setup, 20, &NOISE_FREE, seed);
        match setup {
            Setup::EyeToHand => d.z = look_at(Vec3::new(1.2, 0.05, 0.6), Vec3::new(0.5, 0.0, 0.4)),
            Setup::EyeInHand => {
                d.x = Pose::from_parts(Vec3::new(0.03, -0.02, 0.05).into(), UnitQuaternion::identity());
                d.z = Pose::from_parts(Vec3::new(0.5, 0.0, -0.1).into(), UnitQuaternion::identity());
            }
        }
        d.camera_poses = d
            .robot_poses
            .iter()
            .map(|g| match setup {
                Setup::EyeToHand => d.z.inverse() * g * d.x,
                Setup::EyeInHand => d.x.inverse() * g.inverse() * d.z,
            })
            .collect();
        d
    }

    pub(in crate::handeye) fn target() -> Vec<Point3> {
        let mut p = Vec::new();
        for i in 0..3 {
            for j in 0..3 {
                p.push(Point3::new(
                    0.1 * (i as f64 - 1.0),
                    0.1 * (j as f64 - 1.0),
                    0.02 * ((i + j) % 2) as f64,
                ));
            }
        }
        p.push(Point3::new(0.0, 0.0, 0.06));
        p
    }

    #[test]
    fn noise_free_pixels_give_the_exact_unknowns() {
        let k = Intrinsics::new(800.0, 800.0, 320.0, 240.0, 640, 480);
        let pts = target();
        for setup in [Setup::EyeToHand, Setup::EyeInHand] {
            let d = scene(setup, 31);
            let pixels: Vec<_> = d.camera_poses.iter().map(|c| project(&k, c, &pts)).collect();
            let images =
                ImagePoints { intrinsics: &k, target_points: &pts, pixels: &pixels, pixel_sigma: 0.5 };
            let bump = geometry::se3::exp(&geometry::Vec6::new(0.003, -0.002, 0.004, 0.01, -0.02, 0.015));
            for robot_noise in [(0.0, 0.0), (0.1f64.to_radians(), 0.5e-3)] {
                let r =
                    refine(setup, &d.robot_poses, &images, robot_noise, (d.x * bump, d.z * bump)).unwrap();
                let (rx, tx) = distance(&r.x, &d.x);
                let (rz, tz) = distance(&r.z, &d.z);
                assert!(rx < 1e-9 && tx < 1e-9 && rz < 1e-9 && tz < 1e-9, "{setup:?} {rx} {tx} {rz} {tz}");
                assert!(r.rms_pixels < 1e-6);
            }
        }
    }

    #[test]
    fn noisy_pixels_and_robot_poses_fit_at_the_noise_level() {
        let k = Intrinsics::new(800.0, 800.0, 320.0, 240.0, 640, 480);
        let pts = target();
        let sigma = 0.5;
        let robot_noise = (0.1f64.to_radians(), 0.5e-3);
        use rand::SeedableRng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(8);
        for setup in [Setup::EyeToHand, Setup::EyeInHand] {
            let d = scene(setup, 41);
            let (pixels, robot) = noisy_observations(&d, &k, &pts, sigma, robot_noise, &mut rng);
            let images =
                ImagePoints { intrinsics: &k, target_points: &pts, pixels: &pixels, pixel_sigma: sigma };
            let bump = geometry::se3::exp(&geometry::Vec6::new(0.003, -0.002, 0.004, 0.01, -0.02, 0.015));
            let r = refine(setup, &robot, &images, robot_noise, (d.x * bump, d.z * bump)).unwrap();
            // The fit is at the noise level, and the unknowns near the truth.
            assert!(r.rms_pixels > 0.35 && r.rms_pixels < 0.55, "{setup:?}: {}", r.rms_pixels);
            let (rx, tx) = distance(&r.x, &d.x);
            let (rz, tz) = distance(&r.z, &d.z);
            assert!(
                rx < 0.3f64.to_radians() && tx < 3e-3 && rz < 0.3f64.to_radians() && tz < 5e-3,
                "{setup:?}"
            );
            // The corrected robot poses are closer to the truth than the measured ones, on average.
            let err = |ps: &[Pose]| ps.iter().zip(&d.robot_poses).map(|(p, g)| distance(p, g).0).sum::<f64>();
            assert!(err(&r.robot_poses) < err(&robot), "{setup:?}");
        }
    }

    /// The stations' target pixels with Gaussian noise `sigma` (px) and the robot poses perturbed by
    /// `robot_noise` (rad, m).
    fn noisy_observations(
        d: &synthetic::Stations,
        k: &Intrinsics,
        pts: &[Point3],
        sigma: f64,
        robot_noise: (f64, f64),
        rng: &mut rand_chacha::ChaCha8Rng,
    ) -> (Vec<Vec<Option<geometry::Point2>>>, Vec<Pose>) {
        let pixels = d
            .camera_poses
            .iter()
            .map(|c| {
                project(k, c, pts)
                    .into_iter()
                    .map(|p| {
                        p.map(|p| {
                            let n = synthetic::perturb(&Pose::identity(), 0.0, sigma, rng).translation.vector;
                            geometry::Point2::new(p.x + n.x, p.y + n.y)
                        })
                    })
                    .collect()
            })
            .collect();
        let robot =
            d.robot_poses.iter().map(|g| synthetic::perturb(g, robot_noise.0, robot_noise.1, rng)).collect();
        (pixels, robot)
    }

    /// The camera pose that minimises the reprojection error (Gauss–Newton from `init`): calibrated PnP.
    fn pnp(k: &Intrinsics, pts: &[Point3], pixels: &[Option<geometry::Point2>], init: &Pose) -> Pose {
        let one = [pixels.to_vec()];
        let images = ImagePoints { intrinsics: k, target_points: pts, pixels: &one, pixel_sigma: 1.0 };
        let mut c = *init;
        for _ in 0..10 {
            let (_, _, m, g) = crate::handeye::reprojection::station_normal(&images, 0, &c, true).unwrap();
            let step = -m.cholesky().unwrap().solve(&g);
            c = geometry::se3::exp(&step) * c;
            if step.norm() < 1e-12 {
                break;
            }
        }
        c
    }

    /// Pose-level maximum likelihood (camera poses from PnP) against the refinement on pixels, eye-to-hand, 20
    /// stations, 10 target points, 0.5 px and robot noise 0.1°, 0.5 mm; run by hand:
    /// `cargo test -p servograsp-estimation --release handeye::tests::pixels::pixel_refinement_table -- --ignored --nocapture`.
    #[test]
    #[ignore]
    fn pixel_refinement_table() {
        use rand::SeedableRng;
        let k = Intrinsics::new(800.0, 800.0, 320.0, 240.0, 640, 480);
        let pts = target();
        let (sigma, robot_noise) = (0.5, (0.1f64.to_radians(), 0.5e-3));
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(99);
        for setup in [Setup::EyeToHand, Setup::EyeInHand] {
            let mut e: [[Vec<f64>; 4]; 2] = Default::default();
            for seed in 0..100 {
                let d = scene(setup, 7000 + seed);
                let (pixels, robot) = noisy_observations(&d, &k, &pts, sigma, robot_noise, &mut rng);
                let camera: Vec<Pose> =
                    d.camera_poses.iter().zip(&pixels).map(|(c, px)| pnp(&k, &pts, px, c)).collect();
                let ml = solve(setup, &robot, &camera, &Options::default()).unwrap();
                let images =
                    ImagePoints { intrinsics: &k, target_points: &pts, pixels: &pixels, pixel_sigma: sigma };
                let r = refine(setup, &robot, &images, robot_noise, (ml.x, ml.z)).unwrap();
                for (row, (x, z)) in [(ml.x, ml.z), (r.x, r.z)].into_iter().enumerate() {
                    let (rx, tx) = distance(&x, &d.x);
                    let (rz, tz) = distance(&z, &d.z);
                    e[row][0].push(rx.to_degrees());
                    e[row][1].push(tx * 1e3);
                    e[row][2].push(rz.to_degrees());
                    e[row][3].push(tz * 1e3);
                }
            }
            let [a, b] = e.map(|v| v.map(median));
            println!(
                "{} pose-level ML (PnP poses): X {:.3} deg {:.3} mm  Z {:.3} deg {:.3} mm",
                setup.name(),
                a[0],
                a[1],
                a[2],
                a[3]
            );
            println!(
                "{} pixel refinement         : X {:.3} deg {:.3} mm  Z {:.3} deg {:.3} mm",
                setup.name(),
                b[0],
                b[1],
                b[2],
                b[3]
            );
        }
    }

    #[test]
    fn bad_image_points_are_errors() {
        let k = Intrinsics::new(800.0, 800.0, 320.0, 240.0, 640, 480);
        let pts = target();
        let d = scene(Setup::EyeToHand, 3);
        let pixels: Vec<_> = d.camera_poses.iter().map(|c| project(&k, c, &pts)).collect();
        let short = &pixels[..5];
        let images = ImagePoints { intrinsics: &k, target_points: &pts, pixels: short, pixel_sigma: 0.5 };
        assert!(refine(Setup::EyeToHand, &d.robot_poses, &images, (0.0, 0.0), (d.x, d.z)).is_err());
        let images = ImagePoints { intrinsics: &k, target_points: &pts, pixels: &pixels, pixel_sigma: 0.0 };
        assert!(refine(Setup::EyeToHand, &d.robot_poses, &images, (0.0, 0.0), (d.x, d.z)).is_err());
    }
}

#[test]
fn clean_noisy_data_gives_no_warnings() {
    // 40 trials per setup of the reference noisy data: no false outlier or spread warnings.
    for setup in [Setup::EyeToHand, Setup::EyeInHand] {
        for seed in 0..40 {
            let data = synthetic::stations(setup, 20, &ISSUE_NOISE, 5000 + seed);
            let s = solve(setup, &data.robot_poses, &data.camera_poses, &Options::default()).unwrap();
            assert!(s.warnings.is_empty(), "{setup:?} seed {seed}: {:?}", s.warnings);
        }
    }
}

mod properties {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]
        /// Noise-free stations of any seed and count (3 to 24): every method recovers both unknowns.
        #[test]
        fn noise_free_exactness(seed in 0u64..1_000_000, n in 3usize..25, in_hand in any::<bool>()) {
            let setup = if in_hand { Setup::EyeInHand } else { Setup::EyeToHand };
            let data = synthetic::stations(setup, n, &NOISE_FREE, seed);
            // The domain is stations that determine both unknowns: a few random draws of 3 stations rotate about
            // nearly parallel axes (seed 102839: 0.54 deg apart), which every method refuses by name
            // (`parallel_rotation_axes_are_an_error_and_near_parallel_a_warning` tests that refusal).
            let checked = solve(setup, &data.robot_poses, &data.camera_poses, &Options::default());
            prop_assume!(!matches!(checked, Err(HandEyeError::ParallelAxes { .. })));
            for method in Method::ALL {
                let (rx, tx, rz, tz) = errors(setup, method, &data);
                prop_assert!(rx < 1e-9 && tx < 1e-9 && rz < 1e-9 && tz < 1e-9, "{} n={}: {} {} {} {}", method, n, rx, tx, rz, tz);
            }
        }
    }
}

#[test]
fn daniilidis_picks_the_root_with_a_rotation_part() {
    // A case where the null space's first vector is nearly (0, q): its root λ1/λ2 is about 4e16, and comparing
    // unnormalised rotation parts once returned a rotation off by π and a translation of 4e15 m.
    let data = synthetic::stations(Setup::EyeInHand, 15, &NOISE_FREE, 353586);
    let (rx, tx, rz, tz) = errors(Setup::EyeInHand, Method::Daniilidis, &data);
    assert!(rx < 1e-9 && tx < 1e-9 && rz < 1e-9 && tz < 1e-9, "{rx} {tx} {rz} {tz}");
}

#[test]
fn three_random_stations_about_nearly_parallel_axes_are_refused_by_every_method() {
    // A draw of the noise-free property's domain that it assumes away: two motions 0.54 deg apart in axis.
    let data = synthetic::stations(Setup::EyeInHand, 3, &NOISE_FREE, 102839);
    for method in Method::ALL {
        let e =
            solve(Setup::EyeInHand, &data.robot_poses, &data.camera_poses, &Options { method, noise: None });
        assert!(
            matches!(e, Err(HandEyeError::ParallelAxes { spread_deg }) if spread_deg < 1.0),
            "{method}: {e:?}"
        );
    }
}

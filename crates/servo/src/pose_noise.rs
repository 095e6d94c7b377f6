//! The noise a frame's pixels leave in the pose it gives, and how many frames of averaging a pose
//! tolerance needs (the bound the noise sets on the time to grasp).
//!
//! With `Ĵ` the stacked image Jacobian at the pose (pixels per unit of the gripper's body twist in G) and
//! i.i.d. pixel noise of standard deviation `σ`, the least-squares pose of one frame is off by
//! `δ = Ĵ⁺ n` (first order), of covariance `Σ = σ² (ĴᵀĴ)⁻¹` in twist coordinates (G's origin in metres,
//! the rotation vector in radians). The average of `m` independent frames has `Σ/m`; the expected squared
//! translation error is `tr Σ_tt / m`, the rotation's `tr Σ_rr / m`. Bringing their roots under `std_m`
//! and `std_rad` takes `m ≥ max(tr Σ_tt / std_m², tr Σ_rr / std_rad²)` frames: no filter of the frames
//! does better (the average is the efficient estimate for a static pose), so `m` periods is the bound the
//! noise sets on the robot time spent at the goal.
//!
//! An RMS bound does not bound every run: with `Σ_rr`'s eigenvalues spread (two poorly observed rotations
//! across the optical axis, one well observed about it) `‖δ_r‖` exceeds twice its RMS in about 2% of runs.
//! The stop asks instead that the [`STOP_CONFIDENCE`] quantile of `‖δ‖` be within the tolerance
//! ([`norm_quantile`], [`frames_for_pose_tolerance`]).
//!
//! The same noise sets the pose tracker's restart test ([`restart_rms_px`]): a correct fit of `n` marks
//! leaves a residual `Σ|rᵢ|² ~ σ² χ²_{2n−6}` (first order), so a fixed threshold on its RMS restarts correct
//! fits at a rate that grows with `σ`; the gate on the χ² quantile keeps the rate at [`RESTART_FALSE_RATE`].

use crate::control::LeastSquares;
use geometry::{Mat6, Vec6};

/// `Σ = σ² (ĴᵀĴ)⁻¹` of one frame's pose, from the factored `ĴᵀĴ` (damped near rank deficiency).
pub fn pose_covariance(normal: &LeastSquares, sigma_px: f64) -> Mat6 {
    let mut cov = Mat6::zeros();
    for i in 0..6 {
        let mut e = Vec6::zeros();
        e[i] = 1.0;
        cov.set_column(i, &(normal.solve(&e) * (sigma_px * sigma_px)));
    }
    cov
}

/// The frames of averaging `m` after which the pose's translation and rotation errors have RMS values
/// below `std_m` and `std_rad`: `max(tr Σ_tt / std_m², tr Σ_rr / std_rad²)`; infinite for a zero bound.
pub fn frames_for_pose_std(cov: &Mat6, std_m: f64, std_rad: f64) -> f64 {
    let tr = |o: usize| (0..3).map(|i| cov[(o + i, o + i)]).sum::<f64>();
    (tr(0) / (std_m * std_m)).max(tr(3) / (std_rad * std_rad))
}

/// The confidence with which the filtered stop bounds the grasp error: 0.999 per block (translation,
/// rotation), one-sided; [`STOP_Z`] is its standard normal quantile.
pub const STOP_CONFIDENCE: f64 = 0.999;

/// The standard normal quantile of [`STOP_CONFIDENCE`].
pub const STOP_Z: f64 = 3.090_232_306;

/// The `z`-quantile (`z` a standard normal quantile, [`STOP_Z`]) of `‖ε‖` for `ε ~ N(0, S)`, `S` the 3×3 block
/// of `cov` at `offset` (0 translation, 3 rotation): `‖ε‖²` as Satterthwaite's scaled `c χ²_k` (its mean
/// and variance matched: `k = (tr S)² / tr S²`, `c = tr S² / tr S`), the `χ²_k` quantile by Wilson and
/// Hilferty, `k (1 − 2/(9k) + z √(2/(9k)))³`. Exact in distribution for an isotropic `S` (and for two equal
/// eigenvalues and a zero one); checked against sampled norms, and the `χ²_k` quantile against statrs'
/// `ChiSquared::inverse_cdf` (within 3.1% for `k` in 1–3 at 0.999, 1.5% in the norm). Wilson–Hilferty, not
/// statrs, in the stop: the stop computes two quantiles a step through the wait at the goal (1,449 of the
/// 1,612 steps of a 1 px run on the servo's test geometry, `crates/servo/tests/finishing.rs`), and
/// statrs' inverse (a bracketed Newton search on the regularized gamma function) took 5.2 µs a quantile
/// against 6 ns (measured, release build, loaded machine): 13 times the step's 0.8 µs. Zero for a zero
/// block.
pub fn norm_quantile(cov: &Mat6, offset: usize, z: f64) -> f64 {
    let block = cov.fixed_view::<3, 3>(offset, offset);
    let tr = block.trace().max(0.0);
    let tr2 = block.norm_squared();
    if tr <= 0.0 || tr2 <= 0.0 {
        return 0.0;
    }
    let (k, c) = (tr * tr / tr2, tr2 / tr);
    let a = 2.0 / (9.0 * k);
    let w = (1.0 - a + z * a.sqrt()).max(0.0);
    (c * k * w * w * w).sqrt()
}

/// The probability per frame with which the restart gate ([`restart_rms_px`]) refuses a correct pose fit:
/// 1e-7, about 1e-3 over a run of the 1 px coplanar square's noise bound (8,468 frames, docs/servo.md).
pub const RESTART_FALSE_RATE: f64 = 1e-7;

/// The smallest restart threshold (RMS px over the marks): the estimator's default
/// (`PoseOptions::fallback_rms_px`), an allowance for the marks' model errors (hand-eye, focal length),
/// which the noise does not account for. It rules for `σ ≤ 0.70` px on 4 marks.
pub const RESTART_FLOOR_PX: f64 = 2.0;

/// The RMS reprojection error (pixels, over `marks` points) above which the tracker restarts from scratch:
/// the larger of [`RESTART_FLOOR_PX`] and the `1 − false_rate` quantile of a correct fit's residual,
/// `σ √(χ²_{2n−6}(1 − false_rate) / n)` (σ the pixel noise per coordinate, 6 pose parameters fitted). A
/// correct fit passes it with probability `1 − false_rate` or more; without residual degrees of freedom
/// (`marks ≤ 3`), or for a σ or rate out of range, the floor.
pub fn restart_rms_px(sigma_px: f64, marks: usize, false_rate: f64) -> f64 {
    residual_rms_quantile(sigma_px, marks, false_rate).max(RESTART_FLOOR_PX)
}

/// The `1 − rate` quantile of a correct pose fit's RMS residual over `marks` points (pixels), `σ
/// √(χ²_{2n−6}(1 − rate) / n)`; 0 without residual degrees of freedom or for a σ or rate out of range.
pub fn residual_rms_quantile(sigma_px: f64, marks: usize, rate: f64) -> f64 {
    use statrs::distribution::{ChiSquared, ContinuousCDF};
    let dof = (2 * marks).saturating_sub(6);
    let valid = sigma_px.is_finite() && sigma_px > 0.0 && rate > 0.0 && rate < 1.0;
    match ChiSquared::new(dof as f64) {
        Ok(chi2) if valid && dof > 0 => sigma_px * (chi2.inverse_cdf(1.0 - rate) / marks as f64).sqrt(),
        _ => 0.0,
    }
}

/// The frames of averaging `m` after which the [`STOP_Z`]-quantiles of the pose's translation and rotation
/// errors are `tol_m` and `tol_rad` (the grasp tolerance), from one frame's covariance `cov`: the quantile
/// of `Σ/m` is that of `Σ` over `√m`, so `m = max((q_t / tol_m)², (q_r / tol_rad)²)`; infinite for a zero
/// tolerance. The bound the noise sets on the time at the goal for a stop with that confidence.
pub fn frames_for_pose_tolerance(cov: &Mat6, tol_m: f64, tol_rad: f64, z: f64) -> f64 {
    let (qt, qr) = (norm_quantile(cov, 0, z), norm_quantile(cov, 3, z));
    (qt / tol_m).powi(2).max((qr / tol_rad).powi(2))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::jacobian::{image_jacobian, project_marks};
    use crate::tracking::{GaussNewtonTracker, PoseTracker};
    use estimation::pose::CheckedIntrinsics;
    use geometry::{Intrinsics, Point3, Pose, Vec3};
    use nalgebra::{Translation3, UnitQuaternion, Vector2};
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    #[test]
    fn the_covariance_is_that_of_noisy_pose_fits() {
        let k = Intrinsics::centred(800.0, 640, 480);
        let m = testkit::servo_frame::default_marks();
        let truth = Pose::from_parts(
            Translation3::new(0.02, -0.01, 0.7),
            UnitQuaternion::from_scaled_axis(Vec3::new(0.2, -0.1, 0.3)),
        );
        let sigma = 0.5;
        let jac = image_jacobian(&k, &truth, &m).unwrap();
        let cov = pose_covariance(&LeastSquares::of_jacobian(&jac, 1e-12, 1e-3), sigma);
        // Monte Carlo: Gauss–Newton fits to noisy images (an independent estimator), errors in G.
        let clean = project_marks(&k, &truth, &m).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let noise = Normal::new(0.0, sigma).unwrap();
        let n = 4000;
        let (mut tt, mut rr) = (0.0, 0.0);
        let mut tracker = GaussNewtonTracker::default();
        for _ in 0..n {
            let s = clean.map(|p| p + Vector2::new(noise.sample(&mut rng), noise.sample(&mut rng)));
            let est = tracker.track(&CheckedIntrinsics::new(k).unwrap(), &m, &s, &truth).unwrap();
            let d = truth.inverse() * est;
            tt += d.translation.vector.norm_squared();
            rr += d.rotation.scaled_axis().norm_squared();
        }
        let (tt, rr) = (tt / n as f64, rr / n as f64);
        let tr_t = cov[(0, 0)] + cov[(1, 1)] + cov[(2, 2)];
        let tr_r = cov[(3, 3)] + cov[(4, 4)] + cov[(5, 5)];
        // 4000 samples of a sum of squares: a few per cent of sampling error.
        assert!((tt / tr_t - 1.0).abs() < 0.08, "translation: {tt} against {tr_t}");
        assert!((rr / tr_r - 1.0).abs() < 0.08, "rotation: {rr} against {tr_r}");
        let frames = frames_for_pose_std(&cov, 0.5e-3, 0.05f64.to_radians());
        assert!((frames - (tr_t / 0.25e-6).max(tr_r / 0.05f64.to_radians().powi(2))).abs() < 1e-9 * frames);
    }

    #[test]
    fn the_restart_gate_is_the_chi_square_quantile() {
        // Two residual degrees of freedom (4 marks): the χ²₂ quantile in closed form, −2 ln α; four (5
        // marks): the survival function e^{−x/2} (1 + x/2) equals α there.
        for alpha in [1e-2, 1e-4, RESTART_FALSE_RATE] {
            let gate = restart_rms_px(10.0, 4, alpha);
            assert!((gate - 10.0 * (-2.0 * alpha.ln() / 4.0).sqrt()).abs() < 1e-9 * gate, "{alpha}: {gate}");
            let x = (restart_rms_px(10.0, 5, alpha) / 10.0).powi(2) * 5.0;
            let survival = (-x / 2.0).exp() * (1.0 + x / 2.0);
            assert!((survival / alpha - 1.0).abs() < 1e-6, "{alpha}: {survival}");
        }
        // The floor: low noise, no residual degrees of freedom, bad input.
        assert_eq!(restart_rms_px(0.5, 4, RESTART_FALSE_RATE), RESTART_FLOOR_PX);
        assert_eq!(restart_rms_px(0.70, 4, RESTART_FALSE_RATE), RESTART_FLOOR_PX);
        assert!(restart_rms_px(0.71, 4, RESTART_FALSE_RATE) > RESTART_FLOOR_PX);
        assert_eq!(restart_rms_px(5.0, 3, 1e-3), RESTART_FLOOR_PX);
        assert_eq!(restart_rms_px(f64::NAN, 4, 1e-3), RESTART_FLOOR_PX);
        assert_eq!(restart_rms_px(5.0, 4, 0.0), RESTART_FLOOR_PX);
        assert_eq!(residual_rms_quantile(5.0, 3, 1e-3), 0.0);
    }

    #[test]
    fn the_restart_gate_refuses_correct_fits_at_its_rate() {
        // Monte Carlo: the estimator's warm-tracked fits of noisy frames (the coplanar 10 cm square parallel
        // to the image at 0.5 m, the 1 px square's goal; the default marks turned), the fraction whose
        // residual exceeds the χ²₂ quantile at rate α. At 0.25 px (first order) it is α (binomial: within
        // 4.5 standard deviations); at 1 and 3 px it is at most α: the fit absorbs more of the noise than
        // first order says on the square (0.155 instead of 0.2 at 1 px, 0.07 at 3 px), so the gate refuses
        // fewer correct fits than it states.
        let k = Intrinsics::centred(800.0, 640, 480);
        let square = [0.05, -0.05].map(|x| [0.05, -0.05].map(|y| Point3::new(x, y, -0.08)));
        let square = [square[0][0], square[1][0], square[1][1], square[0][1]];
        let turned = Pose::from_parts(
            Translation3::new(0.02, -0.01, 0.7),
            UnitQuaternion::from_scaled_axis(Vec3::new(0.2, -0.1, 0.3)),
        );
        let facing = Pose::from_parts(Translation3::new(0.0, 0.0, 0.58), UnitQuaternion::identity());
        let cases = [(square, facing), (testkit::servo_frame::default_marks(), turned)];
        let n = 20_000;
        let options = estimation::pose::PoseOptions { fallback_rms_px: f64::INFINITY, ..Default::default() };
        for (case, (marks, truth)) in cases.iter().enumerate() {
            let clean = project_marks(&k, truth, marks).unwrap();
            for sigma in [0.25, 1.0, 3.0] {
                let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(17 + case as u64);
                let noise = Normal::new(0.0, sigma).unwrap();
                let rms: Vec<f64> = (0..n)
                    .map(|_| {
                        let s =
                            clean.map(|p| p + Vector2::new(noise.sample(&mut rng), noise.sample(&mut rng)));
                        estimation::pose::track_with_options(&k, marks, &s, truth, &options)
                            .unwrap()
                            .reprojection_rms_px
                    })
                    .collect();
                for alpha in [0.2, 0.05, 0.01, 0.002] {
                    let quantile = residual_rms_quantile(sigma, 4, alpha);
                    assert!(restart_rms_px(sigma, 4, alpha) >= quantile);
                    let refused = rms.iter().filter(|&&r| r > quantile).count() as f64;
                    let (mean, sd) = (alpha * n as f64, (alpha * (1.0 - alpha) * n as f64).sqrt());
                    let what = format!("case {case}, σ {sigma}, α {alpha}: {refused} against {mean}");
                    assert!(refused < mean + 4.5 * sd, "{what}");
                    if sigma < 0.5 {
                        assert!(refused > mean - 4.5 * sd, "{what}");
                    }
                }
            }
        }
    }

    #[test]
    fn the_wilson_hilferty_quantile_is_near_the_exact_chi_square_quantile() {
        use statrs::distribution::{ChiSquared, ContinuousCDF};
        // Blocks of eigenvalues (1, b, 0) and (1, 1, b): Satterthwaite's k = (tr S)² / tr S² spans 1 (one
        // dominant axis) to 3 (isotropic), c = tr S² / tr S. The square of `norm_quantile` at 0.999 against c
        // times statrs' inverse χ²_k CDF there.
        for i in 0..=20 {
            let b = 0.05 * i as f64;
            for eig in [[1.0, b, 0.0], [1.0, 1.0, b]] {
                let mut cov = Mat6::zeros();
                for (j, e) in eig.iter().enumerate() {
                    cov[(j, j)] = *e;
                }
                let (tr, tr2) = (eig.iter().sum::<f64>(), eig.iter().map(|e| e * e).sum::<f64>());
                let (k, c) = (tr * tr / tr2, tr2 / tr);
                let exact = c * ChiSquared::new(k).unwrap().inverse_cdf(STOP_CONFIDENCE);
                let wh = norm_quantile(&cov, 0, STOP_Z).powi(2);
                assert!((wh / exact - 1.0).abs() < 0.031, "k = {k}: {wh} against {exact}");
            }
        }
        let mut cov = Mat6::zeros();
        cov.fixed_view_mut::<3, 3>(0, 0).fill_with_identity();
        let exact = ChiSquared::new(3.0).unwrap().inverse_cdf(STOP_CONFIDENCE).sqrt();
        assert!((norm_quantile(&cov, 0, STOP_Z) / exact - 1.0).abs() < 0.016);
        // STOP_Z is the normal quantile of STOP_CONFIDENCE.
        let normal = statrs::distribution::Normal::standard();
        assert!((normal.inverse_cdf(STOP_CONFIDENCE) - STOP_Z).abs() < 1e-8);
    }

    #[test]
    fn the_norm_quantile_is_that_of_sampled_errors() {
        use nalgebra::{Matrix3, Vector3};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let unit = Normal::new(0.0, 1.0).unwrap();
        let mut gauss = move || -> f64 { unit.sample(&mut rng) };
        // Eigenvalues from isotropic to one dominant axis, a random rotation of the axes; the 0.99 quantile
        // (z = 2.326) of 20,000 sampled norms.
        for eig in [[1.0, 1.0, 1.0], [1.0, 0.7, 0.12], [1.0, 1.0, 0.0], [1.0, 0.05, 0.01], [1.0, 0.3, 0.3]] {
            let r = UnitQuaternion::from_scaled_axis(Vec3::new(0.4, -1.1, 0.7));
            let s = r.to_rotation_matrix().matrix()
                * Matrix3::from_diagonal(&Vector3::from(eig))
                * r.inverse().to_rotation_matrix().matrix();
            let mut cov = Mat6::zeros();
            cov.fixed_view_mut::<3, 3>(3, 3).copy_from(&(s * 4e-6));
            let mut norms: Vec<f64> = (0..20_000)
                .map(|_| {
                    let z = Vector3::new(gauss(), gauss(), gauss());
                    (r.to_rotation_matrix().matrix()
                        * z.component_mul(&Vector3::from(eig).map(f64::sqrt))
                        * 2e-3)
                        .norm()
                })
                .collect();
            norms.sort_by(f64::total_cmp);
            let sampled = norms[(0.99 * norms.len() as f64) as usize];
            let q = norm_quantile(&cov, 3, 2.326_347_874);
            assert!((q / sampled - 1.0).abs() < 0.05, "eigenvalues {eig:?}: {q} against sampled {sampled}");
            assert_eq!(norm_quantile(&cov, 0, 2.326), 0.0);
            // The frames for a tolerance: the quantile of the average of m frames meets it exactly.
            let m = frames_for_pose_tolerance(&cov, 1.0, 0.5 * q, 2.326_347_874);
            assert!((m - 4.0).abs() < 1e-9, "{m}");
        }
    }
}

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
    use geometry::{Intrinsics, Pose, Vec3};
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
    fn the_wilson_hilferty_quantile_is_near_the_exact_chi_square_quantile() {
        use statrs::distribution::{ChiSquared, ContinuousCDF};
        // An isotropic block of variance v per axis: ‖ε‖² = v χ²₃ exactly (k = 3, c = v); Satterthwaite's
        // k spans 1 (one dominant axis) to 3. The quantile of ‖ε‖² against statrs' inverse CDF at 0.999.
        for i in 0..=40 {
            let k = 1.0 + 0.05 * i as f64;
            let exact = ChiSquared::new(k).unwrap().inverse_cdf(STOP_CONFIDENCE);
            let a = 2.0 / (9.0 * k);
            let wh = k * (1.0 - a + STOP_Z * a.sqrt()).powi(3);
            assert!((wh / exact - 1.0).abs() < 0.031, "k = {k}: {wh} against {exact}");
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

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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::normal_matrix;
    use crate::jacobian::{image_jacobian, project_marks};
    use crate::tracking::{GaussNewtonTracker, PoseTracker};
    use estimation::pose::CheckedIntrinsics;
    use geometry::{Intrinsics, Pose, Vec3};
    use nalgebra::{Translation3, UnitQuaternion, Vector2};
    use rand::{RngExt, SeedableRng};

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
        let cov = pose_covariance(&LeastSquares::new(&normal_matrix(&jac), 1e-12, 1e-3), sigma);
        // Monte Carlo: Gauss–Newton fits to noisy images (an independent estimator), errors in G.
        let clean = project_marks(&k, &truth, &m).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let mut gauss = || {
            let u1: f64 = rng.random_range(f64::MIN_POSITIVE..1.0);
            let u2: f64 = rng.random_range(0.0..1.0);
            (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
        };
        let n = 4000;
        let (mut tt, mut rr) = (0.0, 0.0);
        let mut tracker = GaussNewtonTracker::default();
        for _ in 0..n {
            let s = clean.map(|p| p + Vector2::new(sigma * gauss(), sigma * gauss()));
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
}

//! The filtered stop: the image error `e = s* − s` estimated over frames by a Kalman filter whose motion
//! model is the servo's own command, and the stop when the pose that estimate gives is known to half the
//! grasp tolerance.
//!
//! **Filter.** Per mark coordinate, the state is the error `ē` with a variance `P` (px², one scalar for
//! every coordinate: the pixel noise `σ` is i.i.d.). Predict with the last command `T` over one period:
//! `ē ← ē − Ĵ T dt` (the marks move by `Ĵ T dt`), `P ← P + q`, `q = (ε ‖Ĵ T dt‖_rms)²` the variance of a
//! relative error `ε` of that predicted image motion (the Jacobian's intrinsics guess, the arm's
//! tracking); update with the measured error: `K = P / (P + σ²)`, `ē ← ē + K (e − ē)`, `P ← (1 − K) P`.
//! At rest (`q = 0`) it is the running average of the frames, `P = σ²/m` after `m` frames.
//!
//! **The filtered pose.** The pose that explains `ē` is the tracked pose moved by `δ = Ĵ⁺ (e − ē)`, with
//! covariance `Σ = P (ĴᵀĴ)⁻¹` ([`crate::pose_noise::pose_covariance`] with `σ² = P`): this frame's pose
//! covariance `σ² (ĴᵀĴ)⁻¹` divided by the `σ²/P` frames' worth of averaging the filter holds.
//!
//! **Stop.** The servo stops once the grasp error of stopping now is within the tolerance (twice the
//! bounds `std_m`, `std_rad`) with the confidence [`crate::pose_noise::STOP_CONFIDENCE`]: per block, the 0.999 quantile of the
//! filtered pose's error norm plus the correction still to make, `‖Ĵ⁺ ē‖`, within the tolerance
//! ([`pose_known`]). At rest that needs `m = max((q_t / tol_m)², (q_r / tol_rad)²)` frames, `q` the
//! quantiles of one frame's pose covariance `Σ₁ = σ² (ĴᵀĴ)⁻¹`
//! ([`crate::pose_noise::frames_for_pose_tolerance`]): the bound the noise sets on the time at the goal,
//! since the average of the frames is the efficient estimate of a static pose. The
//! filter holds the frames of the final approach too (their motion is predicted), so the time to grasp
//! is close to that bound rather than the approach plus it.

use crate::control::{LeastSquares, transpose_times};
use crate::pose_noise::{STOP_Z, norm_quantile, pose_covariance};
use geometry::Vec6;
use nalgebra::{Matrix2x6, Vector2};

/// One predict-and-update step of the filter on `filtered` (`ē`) and `var` (`P`, px²) with the
/// measured error `measured` (px), the Jacobian `jac`, the last command `twist` (G) over `dt` (s), the
/// pixel noise `sigma_px` and the relative error `motion_error` of the predicted image motion. A `var`
/// of 0 (or less) starts the filter at the measurement, `P = σ²`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub fn predict_update<const N: usize>(
    filtered: &mut [Vector2<f64>; N],
    var: &mut f64,
    measured: &[Vector2<f64>; N],
    jac: &[Matrix2x6<f64>; N],
    twist: &Vec6,
    dt: f64,
    sigma_px: f64,
    motion_error: f64,
) {
    let noise = sigma_px * sigma_px;
    if *var <= 0.0 {
        *filtered = *measured;
        *var = noise;
        return;
    }
    let mut motion = 0.0;
    for (f, j) in filtered.iter_mut().zip(jac) {
        let d = j * twist * dt;
        *f -= d;
        motion += d.norm_squared();
    }
    let p = *var + motion_error * motion_error * motion / N.max(1) as f64;
    let k = p / (p + noise);
    for (f, m) in filtered.iter_mut().zip(measured) {
        *f += (m - *f) * k;
    }
    *var = (1.0 - k) * p;
}

/// The pose correction `Ĵ⁺ v` (G's body twist: m, rad) that moves the marks' image by `v` (px).
pub fn correction<const N: usize>(
    jac: &[Matrix2x6<f64>; N],
    factor: &LeastSquares,
    v: &[Vector2<f64>; N],
) -> Vec6 {
    factor.solve(&transpose_times(jac, v))
}

/// Whether the grasp error of stopping now is within the tolerance `2 std_m`, `2 std_rad` with the
/// confidence [`crate::pose_noise::STOP_CONFIDENCE`] (the filtered stop). `var` is the filter's `P` (px²), the filtered pose's
/// covariance `Σ = P (ĴᵀĴ)⁻¹`; `remaining` (G) the correction `Ĵ⁺ ē` still to make. The error of stopping is
/// `ε − remaining`, `ε ~ N(0, Σ)`, so per block (translation, rotation) the [`STOP_Z`]-quantile of `‖ε‖`
/// ([`norm_quantile`]) plus `‖remaining‖` must be within the tolerance (an RMS of half the tolerance does
/// not bound every run: the rotation's eigenvalues are spread, and `‖ε_r‖` passes twice its RMS in about 2%
/// of runs). Besides, the correction must be below half of the pose's own standard deviation and never
/// above half the bounds: with little noise the pose is known far better than the tolerance, and the servo
/// goes on until the correction is within that knowledge, down to [`STOP_FLOOR`] of the bounds.
pub fn pose_known(factor: &LeastSquares, var: f64, remaining: &Vec6, std_m: f64, std_rad: f64) -> bool {
    let (t, r) = (remaining.fixed_rows::<3>(0).norm(), remaining.fixed_rows::<3>(3).norm());
    if t > 0.5 * std_m || r > 0.5 * std_rad || var <= 0.0 || !var.is_finite() {
        return false;
    }
    let cov = pose_covariance(factor, var.sqrt());
    let within = |o: usize, left: f64, bound: f64| {
        let std = cov.fixed_view::<3, 3>(o, o).trace().max(0.0).sqrt();
        norm_quantile(&cov, o, STOP_Z) + left <= 2.0 * bound && left <= 0.5 * std.max(STOP_FLOOR * bound)
    };
    within(0, t, std_m) && within(3, r, std_rad)
}

/// The least pose standard deviation the filtered stop asks the correction to be within, as a fraction of
/// the bounds (`finish_std_m`, `finish_std_deg`): 0.2, so 0.05 mm and 0.005° at the default bounds.
pub const STOP_FLOOR: f64 = 0.2;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::jacobian::{image_jacobian, project_marks};
    use crate::pose_noise::frames_for_pose_tolerance;
    use geometry::{Intrinsics, Point3, Pose, se3};
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    fn setup() -> (Intrinsics, [Point3; 4], Pose) {
        let k = Intrinsics::centred(800.0, 640, 480);
        let m = testkit::servo_frame::default_marks();
        (k, m, se3::exp(&Vec6::new(0.02, -0.01, 0.7, 0.2, -0.1, 0.3)))
    }

    fn gauss(rng: &mut rand_chacha::ChaCha8Rng) -> f64 {
        Normal::new(0.0, 1.0).unwrap().sample(rng)
    }

    #[test]
    fn at_rest_the_filter_is_the_running_average_of_the_frames() {
        let (k, m, pose) = setup();
        let jac = image_jacobian(&k, &pose, &m).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let (mut f, mut var) = ([Vector2::zeros(); 4], 0.0);
        let mut sum = [Vector2::zeros(); 4];
        let sigma = 0.7;
        for i in 1..=50 {
            let e: [Vector2<f64>; 4] = std::array::from_fn(|_| {
                Vector2::new(1.0 + sigma * gauss(&mut rng), -2.0 + sigma * gauss(&mut rng))
            });
            for j in 0..4 {
                sum[j] += e[j];
            }
            predict_update(&mut f, &mut var, &e, &jac, &Vec6::zeros(), 0.04, sigma, 0.1);
            assert!((var - sigma * sigma / i as f64).abs() < 1e-12 * sigma * sigma, "frame {i}: {var}");
            for j in 0..4 {
                assert!((f[j] - sum[j] / i as f64).norm() < 1e-12);
            }
        }
    }

    #[test]
    fn a_predicted_motion_is_followed_without_lag_and_its_uncertainty_added() {
        // Noise-free measurements of a moving gripper: the prediction carries the filter with the marks.
        let (k, m, pose) = setup();
        let goal = project_marks(&k, &pose, &m).unwrap();
        let twist = Vec6::new(0.05, -0.02, 0.03, 0.1, 0.2, -0.1);
        let dt = 0.04;
        let (mut f, mut var) = ([Vector2::zeros(); 4], 0.0);
        let mut p = pose * se3::exp(&Vec6::new(0.01, 0.0, 0.02, 0.0, 0.05, 0.0));
        for i in 0..20 {
            let s = project_marks(&k, &p, &m).unwrap();
            let e: [Vector2<f64>; 4] = std::array::from_fn(|j| goal[j] - s[j]);
            let jac = image_jacobian(&k, &p, &m).unwrap();
            let before = var;
            predict_update(&mut f, &mut var, &e, &jac, &twist, dt, 0.5, 0.1);
            let lag = (0..4).map(|j| (f[j] - e[j]).norm()).fold(0.0, f64::max);
            // The second-order rest of a 2 mm, 0.01 rad step, seen with the gain 1 − K.
            assert!(lag < 0.05, "frame {i}: {lag} px behind");
            if i > 0 {
                // The motion's uncertainty keeps the gain from falling to the running average's.
                assert!(var > 0.25 / (i as f64 + 1.0), "frame {i}: {var} against {before}");
            }
            p *= se3::exp(&(twist * dt));
        }
    }

    #[test]
    fn the_stop_needs_the_frames_the_pose_covariance_asks_for() {
        let (k, m, pose) = setup();
        let jac = image_jacobian(&k, &pose, &m).unwrap();
        let factor = LeastSquares::of_jacobian(&jac, 1e-12, 1e-3);
        let sigma = 1.0;
        let (std_m, std_rad) = (0.5e-3, 0.05f64.to_radians());
        let frames =
            frames_for_pose_tolerance(&pose_covariance(&factor, sigma), 2.0 * std_m, 2.0 * std_rad, STOP_Z);
        let (mut f, mut var) = ([Vector2::zeros(); 4], 0.0);
        let e = [Vector2::zeros(); 4];
        let mut stopped_at = None;
        for i in 1..=(3.0 * frames) as u32 {
            predict_update(&mut f, &mut var, &e, &jac, &Vec6::zeros(), 0.04, sigma, 0.1);
            let remaining = correction(&jac, &factor, &f);
            if pose_known(&factor, var, &remaining, std_m, std_rad) {
                stopped_at = Some(i);
                break;
            }
        }
        assert_eq!(stopped_at, Some(frames.ceil() as u32), "bound {frames} frames");
        // Half the variance: the quantiles at 0.71 of the tolerance, room for a correction still to make.
        let var = 0.5 * var;
        // A correction still to make beyond half the bound keeps it going.
        let big = Vec6::new(0.3e-3, 0.0, 0.0, 0.0, 0.0, 0.0);
        assert!(!pose_known(&factor, var, &big, std_m, std_rad));
        // At the stop the correction must be within half the pose's own standard deviation (here the
        // translation's is below the bound: the rotation sets the frames).
        let cov = pose_covariance(&factor, var.sqrt());
        let std_t = (cov[(0, 0)] + cov[(1, 1)] + cov[(2, 2)]).sqrt().max(STOP_FLOOR * std_m);
        let along = Vec6::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        assert!(pose_known(&factor, var, &(along * 0.45 * std_t), std_m, std_rad));
        assert!(!pose_known(&factor, var, &(along * 0.55 * std_t), std_m, std_rad));
        // With the pose known far better than the bounds, the correction must be within that knowledge (half
        // the floor of a fifth of the bounds here).
        assert!(!pose_known(&factor, 1e-9, &(big * 0.5), std_m, std_rad));
        assert!(pose_known(&factor, 1e-9, &(big * 0.15), std_m, std_rad));
    }

    /// The linearized servo at the goal (the true pose offset `δ`, the image error `−Ĵ δ` plus noise, the
    /// filter, the law `T = g Ĵ⁺ ē`, the gripper moved by `T dt`) stopped by the filtered stop, over many noise
    /// seeds: the share of grasp errors beyond the tolerance is the stop's `1 − STOP_CONFIDENCE` (an RMS of
    /// half the tolerance passes it in about 2% of the runs for the rotation).
    #[test]
    fn the_stop_bounds_the_grasp_error_with_its_confidence() {
        let (k, m, pose) = setup();
        let jac = image_jacobian(&k, &pose, &m).unwrap();
        let factor = LeastSquares::of_jacobian(&jac, 1e-12, 1e-3);
        let (sigma, dt, gain) = (0.3, 0.04, 2.0);
        let (std_m, std_rad) = (0.5e-3, 0.05f64.to_radians());
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(17);
        let trials = 2000;
        let (mut beyond_t, mut beyond_r) = (0, 0);
        for _ in 0..trials {
            let mut delta = Vec6::new(2e-4, -1e-4, 3e-4, 5e-4, -3e-4, 2e-4);
            let (mut f, mut var, mut twist) = ([Vector2::zeros(); 4], 0.0, Vec6::zeros());
            for _ in 0..100_000 {
                let d: [Vector2<f64>; 4] = std::array::from_fn(|j| -(jac[j] * delta));
                let e = d.map(|v| v + Vector2::new(sigma * gauss(&mut rng), sigma * gauss(&mut rng)));
                predict_update(&mut f, &mut var, &e, &jac, &twist, dt, sigma, 0.1);
                let x = correction(&jac, &factor, &f);
                if pose_known(&factor, var, &x, std_m, std_rad) {
                    break;
                }
                twist = x * gain;
                delta += twist * dt;
            }
            beyond_t += usize::from(delta.fixed_rows::<3>(0).norm() > 2.0 * std_m);
            beyond_r += usize::from(delta.fixed_rows::<3>(3).norm() > 2.0 * std_rad);
        }
        // 0.1% of 2000 is 2 a block; 10 is beyond it by 4 standard deviations of the count.
        assert!(
            beyond_t <= 10 && beyond_r <= 10,
            "beyond the tolerance: {beyond_t} (translation), {beyond_r} (rotation)"
        );
    }
}

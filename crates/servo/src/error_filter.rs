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
//! **Stop.** The servo stops once `tr Σ_tt ≤ std_m²` and `tr Σ_rr ≤ std_rad²` (the filtered pose's RMS
//! errors below the bounds) and the correction still to make, `Ĵ⁺ ē`, is below half of them. At rest the
//! first condition needs `m ≥ max(tr Σ₁_tt / std_m², tr Σ₁_rr / std_rad²)` frames, `Σ₁ = σ² (ĴᵀĴ)⁻¹` the
//! pose covariance of one frame ([`crate::pose_noise::frames_for_pose_std`]): the bound the noise sets on
//! the time at the goal, since the average of the frames is the efficient estimate of a static pose. The
//! filter holds the frames of the final approach too (their motion is predicted), so the time to grasp
//! is close to that bound rather than the approach plus it.

use crate::control::{LeastSquares, transpose_times};
use geometry::Vec6;
use nalgebra::{Matrix2x6, Vector2};

/// One predict-and-update step of the filter on `filtered` (`ē`) and `var` (`P`, px²) with the
/// measured error `measured` (px), the Jacobian `jac`, the last command `twist` (G) over `dt` (s), the
/// pixel noise `sigma_px` and the relative error `motion_error` of the predicted image motion. A `var`
/// of 0 (or less) starts the filter at the measurement, `P = σ²`.
#[allow(clippy::too_many_arguments)]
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

/// Whether the filtered pose is known to `std_m`, `std_rad` (RMS) with the correction `Ĵ⁺ ē` still to make
/// (`remaining`, G) below half of the pose's own standard deviation, and never above half the bounds: the
/// filtered stop. `var` is the filter's `P` (px²), the pose's covariance `P (ĴᵀĴ)⁻¹`. With little noise the
/// pose is known far better than the bounds, and the servo goes on until the correction is within that
/// knowledge, down to [`STOP_FLOOR`] of the bounds (the image error left then follows the noise, not the
/// grasp tolerance).
pub fn pose_known(factor: &LeastSquares, var: f64, remaining: &Vec6, std_m: f64, std_rad: f64) -> bool {
    let (t, r) = (remaining.fixed_rows::<3>(0).norm(), remaining.fixed_rows::<3>(3).norm());
    if t > 0.5 * std_m || r > 0.5 * std_rad || var <= 0.0 {
        return false;
    }
    // tr((ĴᵀĴ)⁻¹) per block from the solves for the unit vectors, translation first (the usual limit).
    let std_of = |offset: usize, bound: f64| {
        let mut tr = 0.0;
        for i in offset..offset + 3 {
            let mut e = Vec6::zeros();
            e[i] = 1.0;
            tr += factor.solve(&e)[i];
            if var * tr > bound * bound {
                return None;
            }
        }
        Some((var * tr).sqrt())
    };
    let Some(std_t) = std_of(0, std_m) else { return false };
    let Some(std_r) = std_of(3, std_rad) else { return false };
    t <= 0.5 * std_t.max(STOP_FLOOR * std_m) && r <= 0.5 * std_r.max(STOP_FLOOR * std_rad)
}

/// The least pose standard deviation the filtered stop asks the correction to be within, as a fraction of
/// the bounds (`finish_std_m`, `finish_std_deg`): 0.2, so 0.05 mm and 0.005° at the default bounds.
pub const STOP_FLOOR: f64 = 0.2;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::normal_matrix;
    use crate::jacobian::{image_jacobian, project_marks};
    use crate::pose_noise::{frames_for_pose_std, pose_covariance};
    use geometry::{Intrinsics, Point3, Pose, se3};
    use rand::{RngExt, SeedableRng};

    fn setup() -> (Intrinsics, [Point3; 4], Pose) {
        let k = Intrinsics::centred(800.0, 640, 480);
        let m = testkit::servo_frame::default_marks();
        (k, m, se3::exp(&Vec6::new(0.02, -0.01, 0.7, 0.2, -0.1, 0.3)))
    }

    fn gauss(rng: &mut rand_chacha::ChaCha8Rng) -> f64 {
        let u1: f64 = rng.random_range(f64::MIN_POSITIVE..1.0);
        let u2: f64 = rng.random_range(0.0..1.0);
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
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
        let factor = LeastSquares::new(&normal_matrix(&jac), 1e-12, 1e-3);
        let sigma = 1.0;
        let (std_m, std_rad) = (0.5e-3, 0.05f64.to_radians());
        let frames = frames_for_pose_std(&pose_covariance(&factor, sigma), std_m, std_rad);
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
}

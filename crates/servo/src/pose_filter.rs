//! The gripper's pose filtered over the frames of the whole approach, for the keep-out: one frame's pose
//! is off by centimetres in depth at 1 px of noise, which near the object reads as an intrusion that is
//! not there; the filtered pose is known to a few millimetres.
//!
//! An extended Kalman filter on `camera_T_gripper` with errors in G's body twist coordinates (`P exp(δ)`,
//! `δ = (v, ω)`, m and rad). **Predict** with the gripper's motion `M` between the frames under the
//! commands in effect (the Smith predictor's record, latency included): `P ← P M`,
//! `Σ ← Ad(M⁻¹) Σ Ad(M⁻¹)ᵀ + Q`, `Q = diag(ε² ‖v_M‖², ε² ‖ω_M‖²)` for a relative execution error `ε` of the
//! commanded motion (`v_M`, `ω_M` the parts of `log M`). **Update** with a tracked pose `Z` of covariance
//! `R = σ² (ĴᵀĴ)⁻¹` ([`crate::pose_noise::pose_covariance`]): `ν = log(P⁻¹ Z)`, `K = Σ (Σ + R)⁻¹`,
//! `P ← P exp(K ν)`, `Σ ← (I − K) Σ`; an innovation beyond the `1 − 10⁻⁶` quantile of `χ²₆` restarts it at the
//! measurement (the motion model failed). At rest (`Q = 0`) it is the average of the frames, `Σ = R/m`.
//! Called once per frame beside the servo step (not inside it): a 6×6 Cholesky solve, two twist
//! transforms, one log and one exp.

use geometry::{Mat6, Pose, Vec6, se3};

/// The gate on the squared Mahalanobis norm of the innovation: about the `1 − 10⁻⁶` quantile of `χ²₆` (a
/// spurious restart once in a million frames).
pub const INNOVATION_GATE: f64 = 38.0;

/// The filtered pose and its covariance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseFilter {
    /// The estimate, `camera_T_gripper`.
    pub pose: Pose,
    /// Its covariance in G's body twist coordinates (m², rad²).
    pub cov: Mat6,
}

impl PoseFilter {
    /// A filter at one tracked pose and that pose's covariance.
    pub fn new(pose: Pose, cov: Mat6) -> Self {
        Self { pose, cov }
    }

    /// The prediction over the gripper's motion `motion` (`P(t₀)⁻¹ P(t₁)`, G) with the relative execution
    /// error `motion_error` of that motion.
    pub fn predict(&mut self, motion: &Pose, motion_error: f64) {
        let ad = se3::twist_transform(&motion.inverse());
        let xi = se3::log(motion);
        let (v, w) = (xi.fixed_rows::<3>(0).norm(), xi.fixed_rows::<3>(3).norm());
        let e2 = motion_error * motion_error;
        let q = Vec6::new(v * v, v * v, v * v, w * w, w * w, w * w) * e2;
        self.pose *= *motion;
        self.cov = ad * self.cov * ad.transpose() + Mat6::from_diagonal(&q);
    }

    /// The update with a tracked pose `measured` of covariance `meas_cov` (G's body twist). A singular
    /// `Σ + R` (no noise at all) takes the measurement as it is, and so does an innovation beyond
    /// [`INNOVATION_GATE`] (`νᵀ (Σ + R)⁻¹ ν`): the motion model has failed (an execution or intrinsics
    /// error beyond `ε`), and a lagging estimate with a small covariance would judge the keep-out late.
    /// Returns whether the filter kept its estimate (`false`: restarted at the measurement).
    pub fn update(&mut self, measured: &Pose, meas_cov: &Mat6) -> bool {
        let innovation = se3::log(&(self.pose.inverse() * measured));
        let s = self.cov + meas_cov;
        let restart = |f: &mut Self| {
            f.pose = *measured;
            f.cov = *meas_cov;
            false
        };
        let Some(chol) = s.cholesky() else { return restart(self) };
        if innovation.dot(&chol.solve(&innovation)) > INNOVATION_GATE {
            return restart(self);
        }
        // K = Σ S⁻¹ = (S⁻¹ Σ)ᵀ (both symmetric).
        let gain = chol.solve(&self.cov).transpose();
        self.pose *= se3::exp(&(gain * innovation));
        let cov = (Mat6::identity() - gain) * self.cov;
        self.cov = (cov + cov.transpose()) * 0.5;
        true
    }

    /// The RMS errors of the estimate, `(√tr Σ_tt, √tr Σ_rr)` (m, rad).
    pub fn std(&self) -> (f64, f64) {
        let tr = |o: usize| self.cov.fixed_view::<3, 3>(o, o).trace().max(0.0).sqrt();
        (tr(0), tr(3))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use geometry::Vec3;
    use nalgebra::{Translation3, UnitQuaternion};
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    fn gauss(rng: &mut rand_chacha::ChaCha8Rng) -> f64 {
        Normal::new(0.0, 1.0).unwrap().sample(rng)
    }

    fn start() -> Pose {
        Pose::from_parts(
            Translation3::new(0.02, -0.01, 0.7),
            UnitQuaternion::from_scaled_axis(Vec3::new(0.2, -0.1, 0.3)),
        )
    }

    #[test]
    fn at_rest_it_is_the_average_of_the_frames() {
        let r = Mat6::from_diagonal(&Vec6::new(4.0, 1.0, 9.0, 0.5, 0.25, 0.1)) * 1e-6;
        let mut f = PoseFilter::new(start(), r);
        for m in 2..=50 {
            f.predict(&Pose::identity(), 0.1);
            assert!(f.update(&start(), &r));
            assert!((f.cov - r / m as f64).norm() < 1e-12 * r.norm(), "frame {m}");
        }
    }

    #[test]
    fn a_moving_gripper_is_followed_and_the_claimed_covariance_is_true() {
        // The true gripper moves with a known twist, the filter predicts with it; the tracked poses are the
        // truth perturbed by N(0, R). Over many runs the whitened errors have unit variance.
        let r = Mat6::from_diagonal(&Vec6::new(1e-6, 1e-6, 4e-4, 1e-4, 1e-4, 1e-6));
        let l = r.cholesky().unwrap().l();
        let step = se3::exp(&Vec6::new(0.004, -0.002, 0.006, 0.01, 0.0, -0.02));
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let (runs, frames) = (400, 40);
        let mut sum_sq = Vec6::zeros();
        for _ in 0..runs {
            let mut truth = start();
            let noisy = |t: &Pose, rng: &mut rand_chacha::ChaCha8Rng| {
                let n = Vec6::from_fn(|_, _| gauss(rng));
                *t * se3::exp(&(l * n))
            };
            let mut f = PoseFilter::new(noisy(&truth, &mut rng), r);
            for _ in 0..frames {
                truth *= step;
                // The executed motion is exact here: the process noise only widens Σ, so a small ε.
                f.predict(&step, 1e-3);
                f.update(&noisy(&truth, &mut rng), &r);
            }
            let d = se3::log(&(truth.inverse() * f.pose));
            let z = f.cov.cholesky().unwrap().l().solve_lower_triangular(&d).unwrap();
            sum_sq += z.component_mul(&z);
            // The filter holds far less than one frame's depth error (20 mm RMS).
            assert!(f.std().0 < 0.2 * r[(2, 2)].sqrt(), "{:?}", f.std());
        }
        let var = sum_sq / runs as f64;
        for v in var.iter() {
            // 400 samples of a chi-square with one degree of freedom: ±0.14 at 2 standard deviations.
            assert!((v - 1.0).abs() < 0.25, "whitened variances {var:?}");
        }
    }

    #[test]
    fn a_motion_the_model_did_not_predict_restarts_the_filter_at_the_measurement() {
        let r = Mat6::from_diagonal(&Vec6::new(1e-6, 1e-6, 4e-4, 1e-4, 1e-4, 1e-6));
        let mut f = PoseFilter::new(start(), r);
        for _ in 0..20 {
            f.predict(&Pose::identity(), 0.1);
            f.update(&start(), &r);
        }
        // 5 cm along x, 50 standard deviations of one frame: not the filter's gripper.
        let moved = start() * se3::exp(&Vec6::new(0.05, 0.0, 0.0, 0.0, 0.0, 0.0));
        f.predict(&Pose::identity(), 0.1);
        assert!(!f.update(&moved, &r));
        assert_eq!(f.pose, moved);
        assert_eq!(f.cov, r);
    }
}

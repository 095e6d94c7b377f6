//! Where the gripper's pose comes from: the [`PoseTracker`] trait (warm-started, fixed-size), a Gauss–Newton
//! tracker on the reprojection error that reuses the image Jacobian, and a multi-start initializer.
//!
//! The servo step takes any `PoseTracker`. [`ParaperspectiveTracker`] is the project's pose estimator
//! (`estimation::pose::track`: warm-started refinement, restarting from the paraperspective method of the
//! paper's ref. [10] when it diverges) and the default. [`GaussNewtonTracker`] is a lean alternative: the
//! Jacobian of the reprojection error with respect to a body perturbation `camera_T_gripper · exp(δ)` is
//! exactly the image Jacobian of [`crate::jacobian`], so each iteration is one 6×6 Cholesky solve.

use crate::control::{normal_equations, solve_least_squares};
use crate::jacobian::{JacobianError, image_jacobian, project_marks};
use estimation::pose::{self, CheckedIntrinsics, PoseError, PoseOptions};
use geometry::{Intrinsics, Point2, Point3, Pose, Vec3, se3};
use nalgebra::{Translation3, UnitQuaternion, Vector2};

/// Reasons a pose cannot be tracked or estimated.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum TrackError {
    /// The pose puts a mark behind the camera.
    #[error("{0}")]
    Projection(#[from] JacobianError),
    /// An image point or the previous pose is not finite.
    #[error("a measured mark or the previous pose is not finite")]
    NotFinite,
    /// The pose estimator failed (degenerate image, no convergence).
    #[error("the pose estimator failed: {0}")]
    Estimator(&'static str),
    /// The iterations did not reduce the reprojection error to a plausible level.
    #[error("pose lost: reprojection error {rms_px:.2} px RMS")]
    Lost {
        /// The final RMS reprojection error (pixels).
        rms_px: f64,
    },
}

/// A warm-started pose estimator for `N` marks: `camera_T_gripper` from the marks' model (in G), their
/// pixels and the previous pose, with intrinsics checked once ([`CheckedIntrinsics`]).
pub trait PoseTracker<const N: usize> {
    /// The pose that best explains `image`, starting from `previous`.
    fn track(
        &mut self,
        intrinsics: &CheckedIntrinsics,
        model: &[Point3; N],
        image: &[Point2; N],
        previous: &Pose,
    ) -> Result<Pose, TrackError>;
}

/// A "tracker" that returns a pose computed beforehand (the supervisor's predicted one), whatever the image.
pub(crate) struct Given(pub(crate) Pose);

impl<const N: usize> PoseTracker<N> for Given {
    fn track(
        &mut self,
        _: &CheckedIntrinsics,
        _: &[Point3; N],
        _: &[Point2; N],
        _: &Pose,
    ) -> Result<Pose, TrackError> {
        Ok(self.0)
    }
}

/// Gauss–Newton on the reprojection error, warm-started from the previous pose; allocation-free.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GaussNewtonTracker {
    /// Largest number of iterations per call.
    pub max_iterations: usize,
    /// Stop when the update's norm falls below this (m and rad).
    pub step_tolerance: f64,
    /// Declare the pose lost above this RMS reprojection error (pixels).
    pub max_rms_px: f64,
}

impl Default for GaussNewtonTracker {
    fn default() -> Self {
        Self { max_iterations: 6, step_tolerance: 1e-9, max_rms_px: 20.0 }
    }
}

impl GaussNewtonTracker {
    /// Refines `start` and returns the pose with its RMS reprojection error (pixels).
    #[inline]
    pub fn refine<const N: usize>(
        &self,
        k: &Intrinsics,
        model: &[Point3; N],
        image: &[Point2; N],
        start: &Pose,
    ) -> Result<(Pose, f64), TrackError> {
        let mut pose = *start;
        for _ in 0..self.max_iterations {
            let proj = project_marks(k, &pose, model)?;
            let jac = image_jacobian(k, &pose, model)?;
            let e: [Vector2<f64>; N] = std::array::from_fn(|j| image[j] - proj[j]);
            let (jtj, jte) = normal_equations(&jac, &e);
            let (delta, _) = solve_least_squares(&jtj, &jte, 1e-12, 1e-6);
            // Keep each update moderate so a far start cannot jump behind the camera.
            let n = delta.norm();
            let delta = if n > 0.5 { delta * (0.5 / n) } else { delta };
            pose *= se3::exp(&delta);
            if n < self.step_tolerance {
                break;
            }
        }
        let proj = project_marks(k, &pose, model)?;
        let ss: f64 = (0..N).map(|j| (image[j] - proj[j]).norm_squared()).sum();
        Ok((pose, (ss / N.max(1) as f64).sqrt()))
    }
}

impl<const N: usize> PoseTracker<N> for GaussNewtonTracker {
    #[inline]
    fn track(
        &mut self,
        intrinsics: &CheckedIntrinsics,
        model: &[Point3; N],
        image: &[Point2; N],
        previous: &Pose,
    ) -> Result<Pose, TrackError> {
        if image.iter().any(|p| !p.x.is_finite() || !p.y.is_finite())
            || !previous.translation.vector.iter().all(|v| v.is_finite())
        {
            return Err(TrackError::NotFinite);
        }
        let (pose, rms) = self.refine(intrinsics.get(), model, image, previous)?;
        if rms > self.max_rms_px || !rms.is_finite() {
            return Err(TrackError::Lost { rms_px: rms });
        }
        Ok(pose)
    }
}

/// The project's pose estimator, `estimation::pose::track_with_options` (the paper's method), of which the
/// servo keeps only the pose (`estimation::pose::track_pose_checked`: the intrinsics are not checked again
/// per frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParaperspectiveTracker {
    /// Options of the estimator.
    pub options: PoseOptions,
}

impl Default for ParaperspectiveTracker {
    /// The estimator's defaults with the predicted final cost (`PoseOptions::track_predicted_cost`): the
    /// servo keeps only the pose, and the cost only decides a restart.
    fn default() -> Self {
        Self { options: PoseOptions { track_predicted_cost: true, ..PoseOptions::default() } }
    }
}

impl ParaperspectiveTracker {
    /// The default tracker with the restart test following the pixel noise: `fallback_rms_px` the gate
    /// [`crate::restart_rms_px`] for `sigma_px` (pixels per coordinate) on `marks` marks at
    /// [`crate::RESTART_FALSE_RATE`] per frame.
    pub fn for_noise(sigma_px: f64, marks: usize) -> Self {
        let mut t = Self::default();
        t.options.fallback_rms_px = crate::restart_rms_px(sigma_px, marks, crate::RESTART_FALSE_RATE);
        t
    }
}

fn estimator_error(e: &PoseError) -> TrackError {
    match e {
        PoseError::NoConvergence { rms_px } => TrackError::Lost { rms_px: *rms_px },
        PoseError::NotFinite { .. } => TrackError::NotFinite,
        PoseError::BehindCamera => TrackError::Estimator("no solution has all marks in front of the camera"),
        PoseError::DegenerateImage => TrackError::Estimator("the marks' image is degenerate"),
        PoseError::DegenerateModel => TrackError::Estimator("the marks are collinear"),
        _ => TrackError::Estimator("invalid input"),
    }
}

impl<const N: usize> PoseTracker<N> for ParaperspectiveTracker {
    #[inline]
    fn track(
        &mut self,
        intrinsics: &CheckedIntrinsics,
        model: &[Point3; N],
        image: &[Point2; N],
        previous: &Pose,
    ) -> Result<Pose, TrackError> {
        pose::track_pose_checked(intrinsics, model, image, previous, &self.options)
            .map_err(|e| estimator_error(&e))
    }
}

/// A pose from scratch: `estimation::pose::estimate` (paraperspective or coplanar POSIT, then
/// Levenberg–Marquardt), or [`estimate_pose_multistart`] when that fails or fits worse; the pose with
/// its RMS reprojection error (pixels).
pub fn estimate_pose<const N: usize>(
    k: &Intrinsics,
    model: &[Point3; N],
    image: &[Point2; N],
) -> Result<(Pose, f64), TrackError> {
    let primary = pose::estimate(k, model, image, &PoseOptions::default());
    match primary {
        Ok(sol) if sol.reprojection_rms_px < 1.0 => Ok((sol.camera_T_model, sol.reprojection_rms_px)),
        Ok(sol) => match estimate_pose_multistart(k, model, image) {
            Ok(m) if m.1 < sol.reprojection_rms_px => Ok(m),
            _ => Ok((sol.camera_T_model, sol.reprojection_rms_px)),
        },
        Err(e) => estimate_pose_multistart(k, model, image).map_err(|_| estimator_error(&e)),
    }
}

/// A pose from scratch (no previous pose): a weak-perspective guess of depth and position, refined by
/// Gauss–Newton from 72 orientations (the cube's 24 rotations, each turned by 0, 30 and 60 degrees about
/// the optical axis); the pose of least reprojection error, with that error (pixels RMS).
///
/// A fallback of [`estimate_pose`] (and a cross-check of it in the tests).
pub fn estimate_pose_multistart<const N: usize>(
    k: &Intrinsics,
    model: &[Point3; N],
    image: &[Point2; N],
) -> Result<(Pose, f64), TrackError> {
    if N < 3 || image.iter().any(|p| !p.x.is_finite() || !p.y.is_finite()) {
        return Err(TrackError::NotFinite);
    }
    let c3 = model.iter().fold(Vec3::zeros(), |a, p| a + p.coords) / N as f64;
    let norm: [(f64, f64); N] = std::array::from_fn(|j| k.normalize(&image[j]));
    let c2 = norm.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
    let c2 = (c2.0 / N as f64, c2.1 / N as f64);
    let r3 = model.iter().map(|p| (p.coords - c3).norm()).sum::<f64>() / N as f64;
    let r2 =
        norm.iter().map(|p| ((p.0 - c2.0).powi(2) + (p.1 - c2.1).powi(2)).sqrt()).sum::<f64>() / N as f64;
    let z = if r2 > 1e-12 { r3 / r2 } else { 1.0 };
    let centre = Vec3::new(c2.0 * z, c2.1 * z, z);
    let gn = GaussNewtonTracker { max_iterations: 40, step_tolerance: 1e-12, max_rms_px: f64::INFINITY };
    let mut best: Option<(Pose, f64)> = None;
    for r in cube_rotations() {
        for turn in [0.0f64, 30.0, 60.0] {
            let q = UnitQuaternion::from_axis_angle(&Vec3::z_axis(), turn.to_radians()) * r;
            let start = Pose::from_parts(Translation3::from(centre - q * c3), q);
            if let Ok((pose, rms)) = gn.refine(k, model, image, &start)
                && rms.is_finite()
                && best.is_none_or(|(_, b)| rms < b)
            {
                best = Some((pose, rms));
            }
        }
    }
    best.ok_or(TrackError::Lost { rms_px: f64::INFINITY })
}

/// The 24 rotations that map the cube onto itself.
fn cube_rotations() -> [UnitQuaternion<f64>; 24] {
    let mut out = [UnitQuaternion::identity(); 24];
    let mut n = 0;
    let axes = [Vec3::x(), -Vec3::x(), Vec3::y(), -Vec3::y(), Vec3::z(), -Vec3::z()];
    for zdir in axes {
        for xdir in axes {
            if zdir.dot(&xdir).abs() < 0.5 {
                let ydir = zdir.cross(&xdir);
                let m = nalgebra::Matrix3::from_columns(&[xdir, ydir, zdir]);
                out[n] = UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(m));
                n += 1;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use geometry::Vec6;
    use testkit::servo_frame::default_marks as model;

    #[test]
    fn tracking_recovers_the_pose_from_a_nearby_start() {
        let k = Intrinsics::centred(800.0, 640, 480);
        let truth = se3::exp(&Vec6::new(0.03, -0.02, 0.7, 0.4, -0.3, 2.0));
        let image = project_marks(&k, &truth, &model()).unwrap();
        let start = truth * se3::exp(&Vec6::new(0.01, 0.01, -0.02, 0.05, -0.03, 0.04));
        let pose = GaussNewtonTracker::default()
            .track(&CheckedIntrinsics::new(k).unwrap(), &model(), &image, &start)
            .unwrap();
        let (dr, dt) = se3::distance(&pose, &truth);
        assert!(dr < 1e-9 && dt < 1e-9, "{dr} {dt}");
    }

    #[test]
    fn estimation_from_scratch_finds_the_pose_at_any_orientation() {
        let k = Intrinsics::centred(800.0, 640, 480);
        for (i, w) in
            [[0.0, 0.0, 3.1], [0.5, -0.4, -2.0], [2.5, 0.3, 0.1], [0.2, 0.2, 1.57]].iter().enumerate()
        {
            let truth = se3::exp(&Vec6::new(0.05, 0.02 * i as f64, 0.8, w[0], w[1], w[2]));
            // Only orientations where all marks are in front of the camera.
            let image = project_marks(&k, &truth, &model()).unwrap();
            for (pose, rms) in [
                estimate_pose(&k, &model(), &image).unwrap(),
                estimate_pose_multistart(&k, &model(), &image).unwrap(),
            ] {
                let (dr, dt) = se3::distance(&pose, &truth);
                assert!(rms < 1e-6 && dr < 1e-6 && dt < 1e-6, "case {i}: {rms} {dr} {dt}");
            }
        }
    }

    #[test]
    fn a_wild_image_is_lost_not_a_panic() {
        let k = Intrinsics::centred(800.0, 640, 480);
        let truth = se3::exp(&Vec6::new(0.0, 0.0, 0.7, 0.0, 0.0, 0.0));
        let mut image = project_marks(&k, &truth, &model()).unwrap();
        image[0].x += 300.0;
        let r = GaussNewtonTracker::default().track(
            &CheckedIntrinsics::new(k).unwrap(),
            &model(),
            &image,
            &truth,
        );
        assert!(matches!(r, Err(TrackError::Lost { .. })));
        image[1].y = f64::NAN;
        assert_eq!(
            GaussNewtonTracker::default().track(
                &CheckedIntrinsics::new(k).unwrap(),
                &model(),
                &image,
                &truth
            ),
            Err(TrackError::NotFinite)
        );
    }

    #[test]
    fn the_paraperspective_tracker_agrees_with_gauss_newton() {
        let k = Intrinsics::centred(800.0, 640, 480);
        let model = model();
        let truth = se3::exp(&Vec6::new(0.03, -0.02, 0.7, 0.4, -0.3, 2.0));
        let mut image = project_marks(&k, &truth, &model).unwrap();
        image[0].x += 0.4;
        image[2].y -= 0.3;
        let start = truth * se3::exp(&Vec6::new(0.01, 0.01, -0.02, 0.05, -0.03, 0.04));
        let b = GaussNewtonTracker { max_iterations: 30, ..Default::default() }
            .track(&CheckedIntrinsics::new(k).unwrap(), &model, &image, &start)
            .unwrap();
        // With the estimator's exact tolerance the two minimisers agree to round-off ...
        let exact = PoseOptions { track_step_tolerance: 1e-6, ..PoseOptions::default() };
        let a = ParaperspectiveTracker { options: exact }
            .track(&CheckedIntrinsics::new(k).unwrap(), &model, &image, &start)
            .unwrap();
        let (dr, dt) = se3::distance(&a, &b);
        assert!(dr < 1e-7 && dt < 1e-7, "exact: {dr} {dt}");
        // ... and with the default (fast) tolerance within its documented bound (docs/pose.md: up to
        // 1.3e-5 rad and 1e-6 relative), far below what 0.5 px of noise does to the pose.
        let a = ParaperspectiveTracker::default()
            .track(&CheckedIntrinsics::new(k).unwrap(), &model, &image, &start)
            .unwrap();
        let (dr, dt) = se3::distance(&a, &b);
        assert!(dr < 2e-5 && dt < 1e-6, "default: {dr} {dt}");
    }
}

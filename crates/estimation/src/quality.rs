//! Quality gates on the estimators' results: a result is trusted only when its residuals agree with the
//! noise its inputs state (or, without a stated noise, with the documented default), and when the
//! recovered camera is a possible pinhole camera. A result that fails is a typed [`QualityError`] that
//! names the figure that failed and the bound (the command line's exit code 3).
//!
//! Thresholds (`docs/alignment.md`, `docs/pose.md`, `docs/handeye.md`):
//! - alignment: inlier RMS reprojection error at most the inlier threshold (`AlignOptions::inlier_threshold_px`,
//!   3 px by default); a recovered focal length at least [`MIN_FOCAL_FRACTION`] of the image's larger side;
//! - pose: RMS reprojection error at most [`POSE_MAX_RMS_PX`] (or the robust method's inlier threshold);
//! - hand-eye: pose-level residual RMS at most [`HANDEYE_MAX_ROTATION_DEG`] and [`HANDEYE_MAX_TRANSLATION_M`],
//!   or [`NOISE_FACTOR`] times the stated noise when larger; pixel-level RMS at most [`NOISE_FACTOR`] times the
//!   stated pixel noise.

use crate::alignment::{AlignInput, AlignOptions, Alignment};
use crate::handeye::{NoiseModel, Residuals};

/// Smallest plausible focal length, as a fraction of the image's larger side (a field of view of about
/// 160 degrees).
pub const MIN_FOCAL_FRACTION: f64 = 0.1;

/// Largest RMS reprojection error of a pose from a calibrated camera (px): far above the noise of a
/// detected point (below 1 px), far below what unrelated points give (tens of pixels).
pub const POSE_MAX_RMS_PX: f64 = 5.0;

/// Largest hand-eye rotation residual RMS without a stated noise (deg).
pub const HANDEYE_MAX_ROTATION_DEG: f64 = 2.0;

/// Largest hand-eye translation residual RMS without a stated noise (m).
pub const HANDEYE_MAX_TRANSLATION_M: f64 = 0.02;

/// A residual RMS up to this many times the stated noise is accepted.
pub const NOISE_FACTOR: f64 = 3.0;

/// Why an estimate is not trusted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum QualityError {
    /// A figure of the result is NaN or infinite.
    #[error("the result's {0} is not a finite number")]
    NotFinite(&'static str),
    /// The alignment's inliers fit worse than its own inlier threshold.
    #[error(
        "the alignment's inlier RMS reprojection error is {rms_px:.2} px, above its inlier threshold of {threshold_px} px \
         (a wrong correspondence?)"
    )]
    AlignmentRms {
        /// The inlier RMS (px).
        rms_px: f64,
        /// The inlier threshold (px).
        threshold_px: f64,
    },
    /// The recovered focal length is not that of a pinhole camera seeing the image.
    #[error(
        "the recovered focal length is {focal_px:.1} px, below {min_px:.1} px ({MIN_FOCAL_FRACTION} of the image's \
         larger side): the points do not determine a camera"
    )]
    AlignmentFocal {
        /// The smaller recovered focal length (px).
        focal_px: f64,
        /// The bound (px).
        min_px: f64,
    },
    /// The pose fits its pixels worse than the gate.
    #[error(
        "the pose's RMS reprojection error is {rms_px:.2} px, above the gate of {max_px} px (wrong or mismatched points?)"
    )]
    PoseRms {
        /// The RMS (px).
        rms_px: f64,
        /// The gate (px).
        max_px: f64,
    },
    /// The hand-eye solution does not reproduce the measured poses.
    #[error("the hand-eye residual RMS is {got:.4} {unit}, above the gate of {max:.4} {unit}")]
    HandEyeResidual {
        /// The residual RMS.
        got: f64,
        /// The gate.
        max: f64,
        /// `deg` or `m`.
        unit: &'static str,
    },
    /// The refinement on pixels leaves residuals well above the stated pixel noise.
    #[error(
        "the hand-eye reprojection RMS is {rms_px:.2} px, above {max_px:.2} px ({NOISE_FACTOR} x the stated pixel \
         noise of {sigma_px} px)"
    )]
    HandEyePixels {
        /// The RMS (px per coordinate).
        rms_px: f64,
        /// The gate (px).
        max_px: f64,
        /// The stated noise (px).
        sigma_px: f64,
    },
}

/// The alignment's gate: inlier RMS within its threshold, a plausible focal length.
pub fn check_alignment(
    a: &Alignment,
    input: &AlignInput,
    options: &AlignOptions,
) -> Result<(), QualityError> {
    if !a.reprojection_rms_px.is_finite() {
        return Err(QualityError::NotFinite("reprojection RMS"));
    }
    if a.reprojection_rms_px > options.inlier_threshold_px {
        return Err(QualityError::AlignmentRms {
            rms_px: a.reprojection_rms_px,
            threshold_px: options.inlier_threshold_px,
        });
    }
    if let Some(k) = &a.intrinsics {
        let min_px = MIN_FOCAL_FRACTION * input.image_size.0.max(input.image_size.1) as f64;
        let focal_px = k.fx.abs().min(k.fy.abs());
        if !focal_px.is_finite() {
            return Err(QualityError::NotFinite("focal length"));
        }
        if focal_px < min_px {
            return Err(QualityError::AlignmentFocal { focal_px, min_px });
        }
    }
    if a.goal_image_points.iter().any(|p| !(p.x.is_finite() && p.y.is_finite())) {
        return Err(QualityError::NotFinite("goal image"));
    }
    Ok(())
}

/// The pose's gate: RMS reprojection error at most `max_px` ([`POSE_MAX_RMS_PX`] by default).
pub fn check_pose(rms_px: f64, max_px: f64) -> Result<(), QualityError> {
    if !rms_px.is_finite() {
        return Err(QualityError::NotFinite("reprojection RMS"));
    }
    if rms_px > max_px {
        return Err(QualityError::PoseRms { rms_px, max_px });
    }
    Ok(())
}

/// The hand-eye gate on the pose-level residuals: rotation and translation RMS at most the defaults, or
/// [`NOISE_FACTOR`] times the stated noise (robot and camera combined) when that is larger.
pub fn check_handeye(r: &Residuals, noise: Option<&NoiseModel>) -> Result<(), QualityError> {
    let (rot_noise, trans_noise) = noise.map_or((0.0, 0.0), |n| {
        (
            n.robot_rotation_rad.hypot(n.camera_rotation_rad),
            n.robot_translation_m.hypot(n.camera_translation_m),
        )
    });
    let max_deg = HANDEYE_MAX_ROTATION_DEG.max(NOISE_FACTOR * rot_noise.to_degrees() * 3f64.sqrt());
    let max_m = HANDEYE_MAX_TRANSLATION_M.max(NOISE_FACTOR * trans_noise * 3f64.sqrt());
    let got_deg = r.rotation_rms_rad.to_degrees();
    if !(got_deg.is_finite() && r.translation_rms_m.is_finite()) {
        return Err(QualityError::NotFinite("residual RMS"));
    }
    if got_deg > max_deg {
        return Err(QualityError::HandEyeResidual { got: got_deg, max: max_deg, unit: "deg" });
    }
    if r.translation_rms_m > max_m {
        return Err(QualityError::HandEyeResidual { got: r.translation_rms_m, max: max_m, unit: "m" });
    }
    Ok(())
}

/// The hand-eye gate on the pixel-level residuals: RMS at most [`NOISE_FACTOR`] times the stated noise.
pub fn check_handeye_pixels(rms_px: f64, sigma_px: f64) -> Result<(), QualityError> {
    if !rms_px.is_finite() {
        return Err(QualityError::NotFinite("reprojection RMS"));
    }
    let max_px = NOISE_FACTOR * sigma_px;
    if rms_px > max_px {
        return Err(QualityError::HandEyePixels { rms_px, max_px, sigma_px });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::handeye::StationResidual;

    fn residuals(rot_deg: f64, trans_m: f64) -> Residuals {
        Residuals {
            rotation_rms_rad: rot_deg.to_radians(),
            translation_rms_m: trans_m,
            rotation_max_rad: rot_deg.to_radians(),
            translation_max_m: trans_m,
            per_station: vec![StationResidual { rotation_rad: rot_deg.to_radians(), translation_m: trans_m }],
        }
    }

    #[test]
    fn gates_pass_below_and_fail_above_their_bounds() {
        assert!(check_pose(4.9, POSE_MAX_RMS_PX).is_ok());
        assert!(matches!(check_pose(132.0, POSE_MAX_RMS_PX), Err(QualityError::PoseRms { .. })));
        assert!(matches!(check_pose(f64::NAN, 5.0), Err(QualityError::NotFinite(_))));
        assert!(check_handeye(&residuals(0.5, 0.005), None).is_ok());
        assert!(check_handeye(&residuals(3.0, 0.005), None).is_err());
        let e = check_handeye(&residuals(0.5, 1.3), None).unwrap_err();
        assert!(e.to_string().contains("1.3000 m"), "{e}");
        // A stated noise of 2 cm per axis widens the translation gate to 3 x 2.83 cm x sqrt(3).
        let n = NoiseModel {
            robot_rotation_rad: 0.0,
            robot_translation_m: 0.02,
            camera_rotation_rad: 0.0,
            camera_translation_m: 0.02,
        };
        assert!(check_handeye(&residuals(0.5, 0.1), Some(&n)).is_ok());
        assert!(check_handeye(&residuals(0.5, 0.2), Some(&n)).is_err());
        assert!(check_handeye_pixels(2.9, 1.0).is_ok());
        let e = check_handeye_pixels(33.0, 1.0).unwrap_err();
        assert!(e.to_string().contains("33.00 px"), "{e}");
        assert!(check_handeye_pixels(f64::NAN, 1.0).is_err());
    }
}

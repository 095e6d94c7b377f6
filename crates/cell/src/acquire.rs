//! Mark acquisition in the first image: whole-image detection (`vision::marks::Detector`), selection of 4
//! alike blobs (`select_alike`) and labelling (which blob is which mark `B_j`): by the image with the pose
//! kept near the arm's rough kinematic prior (`label_marks_near`), or, for coplanar marks (a square plate
//! has no image-only labelling), by the prior's projection alone ([`label_by_prior`]).

use geometry::{Intrinsics, Point2, Point3, Pose};
use vision::GrayImage;
use vision::marks::{Blob, Detector, MarkConfig, MarkError, label_marks, label_marks_near, select_alike};

/// Largest angle between the labelled pose and the arm's rough pose prior (rad): labellings further away
/// are implausible.
pub const LABEL_MAX_ANGLE_RAD: f64 = 0.6;

/// The noise the servo expects on tracked marks (px per coordinate) when `servo.noise_px` is 0: the
/// tracker's centroid error is 0.01–0.03 px at image noise σ 3–5 (docs/marks.md), with a margin for the
/// bias next to posts and plate edges.
pub const TRACKED_MARK_NOISE_PX: f64 = 0.05;

/// The detection and tracking parameters of the loop: the defaults, but marks down to 3 px in radius and
/// seen at up to about 72 deg from their normal (aspect 0.3), so that a gripper turned far from the camera
/// is still seen while its marks are.
pub fn mark_config() -> MarkConfig {
    MarkConfig { min_radius: 3.0, min_aspect: 0.3, ..MarkConfig::default() }
}

/// Why the marks could not be acquired.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AcquireError {
    /// The image does not show 4 alike marks.
    #[error("the marks cannot be found: {0}")]
    NotFound(#[source] MarkError),
    /// The 4 marks found cannot be labelled (no plausible pose for any assignment).
    #[error("the marks cannot be labelled: {0}")]
    NotLabelled(#[source] MarkError),
}

/// Finds and labels the 4 marks in a whole image.
#[derive(Debug, Clone)]
pub struct Acquirer {
    detector: Detector,
}

impl Acquirer {
    /// An acquirer with the given detection parameters.
    pub fn new(config: &MarkConfig) -> Result<Self, MarkError> {
        Ok(Self { detector: Detector::new(config)? })
    }

    /// The blobs of the marks `B_1..B_4` in `image`. `model`: the marks in G (m); `k`: the controller's
    /// intrinsics; `prior`: the `camera_T_gripper` the arm's rough kinematics give, when known (without it
    /// the labelling is by the image alone, which needs non-coplanar marks).
    pub fn acquire(
        &mut self,
        image: &GrayImage,
        model: &[Point3; 4],
        k: &Intrinsics,
        prior: Option<&Pose>,
    ) -> Result<[Blob; 4], AcquireError> {
        let blobs = self.detector.detect(image);
        let chosen = select_alike(blobs, 4).map_err(AcquireError::NotFound)?;
        let centres: Vec<Point2> = chosen.iter().map(|b| b.centre).collect();
        let order = label(&centres, model, k, prior)?;
        Ok(order.map(|i| chosen[i]))
    }

    /// As [`Self::acquire`], labelling near the goal pose `goal` within `max_angle_rad`
    /// ([`crate::label_near_goal`]): for a camera-only cell, coplanar marks too.
    pub fn acquire_near_goal(
        &mut self,
        image: &GrayImage,
        model: &[Point3; 4],
        k: &Intrinsics,
        goal: &Pose,
        max_angle_rad: f64,
    ) -> Result<[Blob; 4], AcquireError> {
        let chosen = select_alike(self.detector.detect(image), 4).map_err(AcquireError::NotFound)?;
        let centres: [Point2; 4] = std::array::from_fn(|i| chosen[i].centre);
        let order = crate::label_near_goal(&centres, model, k, goal, max_angle_rad)
            .map_err(AcquireError::NotLabelled)?;
        Ok(order.map(|i| chosen[i]))
    }
}

/// `order[j]`: the index of the image point that is mark `B_j`.
fn label(
    centres: &[Point2],
    model: &[Point3; 4],
    k: &Intrinsics,
    prior: Option<&Pose>,
) -> Result<[usize; 4], AcquireError> {
    let Some(prior) = prior else {
        return label_marks(centres, model, k).map(|l| l.order).map_err(AcquireError::NotLabelled);
    };
    match label_marks_near(centres, model, k, prior, LABEL_MAX_ANGLE_RAD) {
        Ok(l) => Ok(l.order),
        // Coplanar marks (a square plate is symmetric: no image-only labelling exists): the arm's rough
        // pose alone decides, when it does so clearly.
        Err(MarkError::BadLabellingInput(_)) => {
            label_by_prior(centres, model, k, prior).map_err(AcquireError::NotLabelled)
        }
        Err(e) => Err(AcquireError::NotLabelled(e)),
    }
}

/// Labels 4 image points by the marks' projection at the `prior` pose (the arm's rough kinematics): the
/// assignment with the least sum of squared distances, if the runner-up's sum is at least 4 times larger
/// (otherwise `NoPose`: the prior does not tell the marks apart).
pub fn label_by_prior(
    image: &[Point2],
    model: &[Point3; 4],
    k: &Intrinsics,
    prior: &Pose,
) -> Result<[usize; 4], MarkError> {
    if image.len() != 4 {
        return Err(MarkError::BadLabellingInput("give exactly 4 image marks"));
    }
    let expected = servo::project_marks(k, prior, model).map_err(|_| MarkError::NoPose)?;
    let mut best = (f64::INFINITY, [0usize; 4]);
    let mut second = f64::INFINITY;
    for a in 0..4 {
        for b in 0..4 {
            for c in 0..4 {
                if a == b || a == c || b == c {
                    continue;
                }
                let d = 6 - a - b - c;
                let order = [a, b, c, d];
                let cost: f64 = (0..4).map(|j| (image[order[j]] - expected[j]).norm_squared()).sum();
                if cost < best.0 {
                    second = best.0;
                    best = (cost, order);
                } else if cost < second {
                    second = cost;
                }
            }
        }
    }
    if second < 4.0 * best.0 {
        return Err(MarkError::NoPose);
    }
    Ok(best.1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use geometry::Vec3;
    use nalgebra::UnitQuaternion;
    use testkit::plates::symmetric_square as plate;

    fn k() -> Intrinsics {
        Intrinsics::new(800.0, 800.0, 320.0, 240.0, 640, 480)
    }

    #[test]
    fn the_prior_labels_a_shuffled_square_and_rejects_a_symmetric_guess() {
        let truth = Pose::from_parts(
            nalgebra::Translation3::new(0.01, -0.02, 0.6),
            UnitQuaternion::from_scaled_axis(Vec3::new(0.2, -0.1, 0.3)),
        );
        let s = servo::project_marks(&k(), &truth, &plate()).unwrap();
        // Image points in the order B_3, B_1, B_4, B_2.
        let shuffled = [s[2], s[0], s[3], s[1]];
        // A prior 5 deg and 1 cm off still labels them.
        let prior = Pose::from_parts(
            nalgebra::Translation3::new(0.02, -0.02, 0.6),
            truth.rotation * UnitQuaternion::from_scaled_axis(Vec3::new(0.0, 0.0, 0.09)),
        );
        assert_eq!(label_by_prior(&shuffled, &plate(), &k(), &prior).unwrap(), [1, 3, 0, 2]);
        // Turned 45 deg about the plate's normal, the prior sits half-way between two labellings.
        let half = Pose::from_parts(
            truth.translation,
            truth.rotation
                * UnitQuaternion::from_scaled_axis(Vec3::new(0.0, 0.0, std::f64::consts::FRAC_PI_4)),
        );
        assert_eq!(label_by_prior(&shuffled, &plate(), &k(), &half), Err(MarkError::NoPose));
        assert!(label_by_prior(&shuffled[..3], &plate(), &k(), &prior).is_err());
    }
}

//! Labelling at start: which image blob is which mark `B_j`. The 4 marks look alike, so every one of the
//! 24 assignments gets a pose from the project's estimator (`estimation::pose::estimate`, or
//! `estimation::pose::track` warm-started from the kinematic prior) and the assignment with the lowest RMS
//! reprojection error wins; it is ambiguous when the runner-up is almost as good.

use super::MarkError;
use estimation::pose::{self, PoseOptions};
use geometry::{Intrinsics, Mat3, Point2, Point3, Pose};

/// The outcome of labelling 4 image marks.
#[derive(Debug, Clone, PartialEq)]
pub struct Labelling {
    /// `order[j]` = index of the image point that is mark `B_j`.
    pub order: [usize; 4],
    /// The pose `camera_T_gripper` for this labelling.
    pub camera_T_gripper: Pose,
    /// RMS reprojection error of the best labelling, pixels.
    pub error: f64,
    /// RMS reprojection error of the second-best labelling, pixels.
    pub runner_up: f64,
}

impl Labelling {
    /// Whether the runner-up labelling is within a factor `ratio` of the best (then the labelling is not
    /// trustworthy: choose a less symmetric mark layout or move the gripper).
    pub fn is_ambiguous(&self, ratio: f64) -> bool {
        self.runner_up < ratio * self.error.max(0.05)
    }
}

/// Labels 4 image points (pixels, any order) as the marks `model[j]` (gripper frame, metres).
pub fn label_marks(image: &[Point2], model: &[Point3], k: &Intrinsics) -> Result<Labelling, MarkError> {
    non_coplanar(image, model)?;
    assignments(image, model, k, None)
}

/// Labels as [`label_marks`], keeping only labellings whose pose is within `max_angle` radians of the
/// `prior` `camera_T_gripper` that the arm's rough kinematics give.
pub fn label_marks_near(
    image: &[Point2],
    model: &[Point3],
    k: &Intrinsics,
    prior: &Pose,
    max_angle: f64,
) -> Result<Labelling, MarkError> {
    non_coplanar(image, model)?;
    assignments(image, model, k, Some((prior, max_angle)))
}

/// Refuses anything but 4 image points and 4 marks.
fn exactly_four(image: &[Point2], model: &[Point3]) -> Result<(), MarkError> {
    if image.len() != 4 || model.len() != 4 {
        return Err(MarkError::BadLabellingInput("give exactly 4 of each"));
    }
    Ok(())
}

/// Refuses, beyond [`exactly_four`], 4 coplanar marks (their labelling may be ambiguous).
fn non_coplanar(image: &[Point2], model: &[Point3]) -> Result<(), MarkError> {
    exactly_four(image, model)?;
    let d = Mat3::from_rows(&[
        (model[1] - model[0]).transpose(),
        (model[2] - model[0]).transpose(),
        (model[3] - model[0]).transpose(),
    ]);
    let scale = d.norm().max(1e-12);
    if d.determinant().abs() < 1e-6 * scale.powi(3) {
        return Err(MarkError::BadLabellingInput("the model marks are coplanar"));
    }
    Ok(())
}

/// The pose of the 4 marks `model` (any layout, coplanar too: `estimation::pose::estimate` has a planar
/// branch) that best reprojects onto the 4 image points (pixels, any order) over the 24 assignments, with
/// its RMS reprojection error (pixels) and the runner-up's: how well the image points are the projected
/// pattern. Unlike [`label_marks`] it accepts coplanar marks, whose labelling may be ambiguous (a layout
/// symmetric in its plane); [`super::MarkFinder::find_model`] uses it to tell the marks from clutter.
pub fn fit_pattern(image: &[Point2], model: &[Point3], k: &Intrinsics) -> Result<Labelling, MarkError> {
    exactly_four(image, model)?;
    assignments(image, model, k, None)
}

/// The best of the 24 assignments of `image` to `model` (4 each) by RMS reprojection error, keeping poses
/// in front of the camera (and, with a prior, within its angle).
fn assignments(
    image: &[Point2],
    model: &[Point3],
    k: &Intrinsics,
    prior: Option<(&Pose, f64)>,
) -> Result<Labelling, MarkError> {
    let m = [model[0], model[1], model[2], model[3]];
    let mut results: Vec<([usize; 4], Pose, f64)> = Vec::with_capacity(24);
    for order in permutations4() {
        let x = order.map(|i| image[i]);
        // With a prior, warm-start from it (the solution nearest the prior); otherwise from scratch.
        let found = match prior {
            Some((p, _)) => pose::track(k, &m, &x, p).map(|t| (t.camera_T_model, t.reprojection_rms_px)),
            None => pose::estimate(k, &m, &x, &PoseOptions::default())
                .map(|s| (s.camera_T_model, s.reprojection_rms_px)),
        };
        if let Ok((pose, err)) = found {
            let in_front = m.iter().all(|q| (pose * q).z > 0.0);
            let plausible = prior.is_none_or(|(p, a)| pose.rotation.angle_to(&p.rotation) <= a);
            if err.is_finite() && in_front && plausible {
                results.push((order, pose, err));
            }
        }
    }
    results.sort_by(|a, b| a.2.total_cmp(&b.2));
    let Some(&(order, camera_T_gripper, error)) = results.first() else {
        return Err(MarkError::NoPose);
    };
    let runner_up = results.get(1).map_or(f64::INFINITY, |r| r.2);
    Ok(Labelling { order, camera_T_gripper, error, runner_up })
}

fn permutations4() -> Vec<[usize; 4]> {
    let mut out = Vec::with_capacity(24);
    for a in 0..4 {
        for b in 0..4 {
            for c in 0..4 {
                for d in 0..4 {
                    if a != b && a != c && a != d && b != c && b != d && c != d {
                        out.push([a, b, c, d]);
                    }
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use geometry::Vec3;
    use geometry::rotation::from_axis_angle;

    /// Tetrahedral marks (6 × 4 cm base, apex 5 cm), as in docs/marks.md.
    pub(crate) fn marks() -> [Point3; 4] {
        [
            Point3::new(-0.03, -0.02, 0.0),
            Point3::new(0.04, -0.01, 0.0),
            Point3::new(-0.005, 0.03, 0.0),
            Point3::new(0.01, 0.0, -0.05),
        ]
    }

    #[test]
    fn finds_the_true_labelling_for_many_poses() {
        let k = Intrinsics::centred(800.0, 640, 480);
        let m = marks();
        let mut min_runner_up = f64::INFINITY;
        for trial in 0..30 {
            let a = trial as f64 * 0.7;
            let axis = Vec3::new(a.sin(), a.cos(), 0.4 + 0.1 * (trial % 3) as f64).normalize();
            let rot = from_axis_angle(
                &axis,
                0.3 + 0.1 * (trial % 7) as f64 + std::f64::consts::PI * (trial % 2) as f64,
            );
            let pose = Pose::from_parts(nalgebra::Translation3::new(0.02 * a.cos(), -0.03, 0.7), rot);
            let proj: Vec<Point2> = m.iter().map(|p| k.project(&(pose * p)).unwrap()).collect();
            // Shuffle: image index i holds mark perm[i].
            let perm = [[2, 0, 3, 1], [3, 2, 1, 0], [1, 3, 0, 2]][trial % 3];
            let mut img = vec![Point2::origin(); 4];
            for i in 0..4 {
                img[i] = proj[perm[i]];
            }
            let lab = label_marks(&img, &m, &k).unwrap();
            for j in 0..4 {
                assert_eq!(perm[lab.order[j]], j, "trial {trial}: {lab:?}");
            }
            assert!(lab.error < 1e-6, "trial {trial}: {lab:?}");
            min_runner_up = min_runner_up.min(lab.runner_up);
            // A kinematic prior 20 degrees off still selects the true labelling.
            let prior = pose * geometry::se3::exp(&geometry::Vec6::new(0.01, 0.0, 0.02, 0.2, -0.25, 0.1));
            let near = label_marks_near(&img, &m, &k, &prior, 0.6).unwrap();
            assert_eq!(near.order, lab.order);
            assert!(geometry::se3::distance(&lab.camera_T_gripper, &pose).0 < 1e-6);
        }
        // Noise-free, the true labelling always wins; with 4 marks the runner-up can come within a few
        // tenths of a pixel (8 equations, 6 unknowns), hence the kinematic prior.
        assert!(min_runner_up > 0.15, "runner-up {min_runner_up}");
        let flat = [m[0], m[1], m[2], Point3::new(0.01, 0.01, 0.0)];
        assert!(label_marks(&[Point2::origin(); 4], &flat, &k).is_err());
    }
}

//! A seeded RANSAC (MSAC scoring) around the P3P solver, with Levenberg–Marquardt on the consensus set.
//! The sampling loop is the project's generic [`crate::ransac`]; this module supplies the P3P problem.

use super::refine::{self, RigidPose};
use super::{PoseError, PoseOptions, PoseSolution, covariance, p3p, rms, validate};
use crate::ransac::{RansacOptions, RansacProblem, ransac};
use geometry::{Intrinsics, Point2, Point3, Vec3};

/// Options of [`robust`](super::robust).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobustOptions {
    /// A point is an inlier when it reprojects within this distance (pixels).
    pub threshold_px: f64,
    /// Stop sampling once a better consensus would have been found with this probability.
    pub confidence: f64,
    /// Upper bound on the number of 3-point samples.
    pub max_samples: usize,
    /// Seed of the sampler (ChaCha8): the same input and seed give the same answer.
    pub seed: u64,
    /// Options of the final refinement on the consensus set.
    pub pose: PoseOptions,
}

impl Default for RobustOptions {
    fn default() -> Self {
        Self {
            threshold_px: 2.0,
            confidence: 0.999,
            max_samples: 2000,
            seed: 0,
            pose: PoseOptions::default(),
        }
    }
}

/// The result of [`robust`](super::robust).
#[derive(Debug, Clone, PartialEq)]
pub struct RobustSolution {
    /// The pose refined on the inliers (its RMS error and covariance are over the inliers).
    pub solution: PoseSolution,
    /// `inliers[i]`: whether correspondence `i` reprojects within the threshold at the final pose.
    pub inliers: Vec<bool>,
    /// Number of inliers.
    pub inlier_count: usize,
    /// Number of 3-point samples drawn.
    pub samples: usize,
}

/// Robust pose as a [`RansacProblem`]: a minimal sample is three correspondences, each giving up to four
/// P3P poses; the residual is the squared reprojection error (`+∞` behind the camera).
struct PoseProblem<'a> {
    k: &'a Intrinsics,
    model: &'a [Point3],
    image: &'a [Point2],
    rays: Vec<Vec3>,
}

impl PoseProblem<'_> {
    fn p3p(&self, sample: &[usize]) -> ([RigidPose; 4], usize) {
        let idx = [sample[0], sample[1], sample[2]];
        p3p::p3p(&idx.map(|i| self.rays[i]), &idx.map(|i| self.model[i]))
    }
}

impl RansacProblem for PoseProblem<'_> {
    type Model = RigidPose;
    fn num_data(&self) -> usize {
        self.model.len()
    }
    fn sample_size(&self) -> usize {
        3
    }
    fn fit_minimal(&self, sample: &[usize]) -> Option<RigidPose> {
        let (sols, count) = self.p3p(sample);
        sols[..count].first().copied()
    }
    fn fit_minimal_all(&self, sample: &[usize], out: &mut Vec<RigidPose>) {
        let (sols, count) = self.p3p(sample);
        out.extend_from_slice(&sols[..count]);
    }
    fn residual_sq(&self, pose: &RigidPose, i: usize) -> f64 {
        match refine::residual(self.k, pose, &self.model[i], &self.image[i]) {
            Some((r, _)) => r.norm_squared(),
            None => f64::INFINITY,
        }
    }
}

/// The inlier mask of a pose.
fn inlier_mask(k: &Intrinsics, model: &[Point3], image: &[Point2], pose: &RigidPose, tau2: f64) -> Vec<bool> {
    model
        .iter()
        .zip(image)
        .map(|(p, q)| refine::residual(k, pose, p, q).is_some_and(|(r, _)| r.norm_squared() < tau2))
        .collect()
}

/// See [`super::robust`].
pub(crate) fn robust(
    k: &Intrinsics,
    model: &[Point3],
    image: &[Point2],
    options: &RobustOptions,
) -> Result<RobustSolution, PoseError> {
    validate(k, model, image)?;
    let tau2 = options.threshold_px * options.threshold_px;
    let rays: Vec<Vec3> = image
        .iter()
        .map(|q| {
            let (x, y) = k.normalize(q);
            Vec3::new(x, y, 1.0).normalize()
        })
        .collect();
    let problem = PoseProblem { k, model, image, rays };
    // No local optimisation inside the loop: the consensus set is refined once, below, with LM.
    let ransac_options = RansacOptions {
        threshold: options.threshold_px,
        confidence: options.confidence.clamp(0.0, 1.0 - 1e-12),
        max_iterations: options.max_samples,
        min_iterations: 0,
        lo_steps: 0,
        seed: options.seed,
    };
    let Some(found) = ransac(&problem, &ransac_options) else {
        return Err(PoseError::TooFewInliers { found: 0, need: 4 });
    };
    let (mut pose, samples) = (found.model, found.iterations);
    // Local optimisation: refine on the consensus set until it stops changing.
    let mut mask = inlier_mask(k, model, image, &pose, tau2);
    let mut refined = None;
    for _ in 0..5 {
        let (m, q): (Vec<Point3>, Vec<Point2>) =
            model.iter().zip(image).zip(&mask).filter(|(_, keep)| **keep).map(|((p, q), _)| (*p, *q)).unzip();
        if m.len() < 4 {
            return Err(PoseError::TooFewInliers { found: m.len(), need: 4 });
        }
        let Some(r) = refine::refine(
            k,
            &m,
            &q,
            &pose,
            options.pose.max_refine_iterations,
            options.pose.step_tolerance,
            0.0,
        ) else {
            break;
        };
        pose = r.pose;
        refined = Some((r, m.len(), r.iterations));
        let next = inlier_mask(k, model, image, &pose, tau2);
        if next == mask {
            break;
        }
        mask = next;
    }
    let Some((r, used, iterations)) = refined else {
        return Err(PoseError::NoConvergence { rms_px: f64::INFINITY });
    };
    let inlier_count = mask.iter().filter(|b| **b).count();
    let solution = PoseSolution {
        camera_T_model: r.pose.to_pose(),
        reprojection_rms_px: rms(r.sse, used),
        iterations,
        covariance: covariance(&r.normal, &r.pose, r.sse, used, options.pose.pixel_sigma),
        alternatives: Vec::new(),
    };
    Ok(RobustSolution { solution, inliers: mask, inlier_count, samples })
}

//! A seeded RANSAC (MSAC scoring) around the P3P solver, with Levenberg–Marquardt on the consensus set.
//! Written inside the pose module for now; the generic `estimation::ransac` may replace the sampling loop.

use super::refine::{self, RigidPose};
use super::{PoseError, PoseOptions, PoseSolution, covariance, p3p, rms, validate};
use geometry::{Intrinsics, Point2, Point3, Vec3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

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

/// MSAC cost `Σ min(r², τ²)` of a pose with early exit once it exceeds `bound`, and its inlier count.
fn score(
    k: &Intrinsics,
    model: &[Point3],
    image: &[Point2],
    pose: &RigidPose,
    tau2: f64,
    bound: f64,
) -> (f64, usize) {
    let mut cost = 0.0;
    let mut inliers = 0;
    for (p, q) in model.iter().zip(image) {
        let r2 = match refine::residual(k, pose, p, q) {
            Some((r, _)) => r.norm_squared(),
            None => f64::INFINITY,
        };
        if r2 < tau2 {
            cost += r2;
            inliers += 1;
        } else {
            cost += tau2;
        }
        if cost > bound {
            return (f64::INFINITY, inliers);
        }
    }
    (cost, inliers)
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
    let n = model.len();
    let tau2 = options.threshold_px * options.threshold_px;
    let rays: Vec<Vec3> = image
        .iter()
        .map(|q| {
            let (x, y) = k.normalize(q);
            Vec3::new(x, y, 1.0).normalize()
        })
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
    let mut best: Option<(RigidPose, f64, usize)> = None;
    let mut needed = options.max_samples;
    let mut samples = 0;
    let log_fail = (1.0 - options.confidence.clamp(0.0, 1.0 - 1e-12)).ln();
    while samples < needed.min(options.max_samples) {
        samples += 1;
        let i0 = rng.random_range(0..n);
        let mut i1 = rng.random_range(0..n - 1);
        if i1 >= i0 {
            i1 += 1;
        }
        let (lo, hi) = (i0.min(i1), i0.max(i1));
        let mut i2 = rng.random_range(0..n - 2);
        if i2 >= lo {
            i2 += 1;
        }
        if i2 >= hi {
            i2 += 1;
        }
        let idx = [i0, i1, i2];
        let (sols, count) = p3p::p3p(&idx.map(|i| rays[i]), &idx.map(|i| model[i]));
        for pose in &sols[..count] {
            let bound = best.map_or(f64::INFINITY, |b| b.1);
            let (cost, inliers) = score(k, model, image, pose, tau2, bound);
            if cost < bound {
                best = Some((*pose, cost, inliers));
                let w = inliers as f64 / n as f64;
                let p_good = w * w * w;
                needed = if p_good >= 1.0 - 1e-12 {
                    samples
                } else if p_good <= 0.0 {
                    options.max_samples
                } else {
                    ((log_fail / (1.0 - p_good).ln()).ceil() as usize).max(1)
                };
            }
        }
    }
    let Some((mut pose, _, _)) = best else {
        return Err(PoseError::TooFewInliers { found: 0, need: 4 });
    };
    // Local optimisation: refine on the consensus set until it stops changing.
    let mut mask = inlier_mask(k, model, image, &pose, tau2);
    let mut refined = None;
    for _ in 0..5 {
        let (m, q): (Vec<Point3>, Vec<Point2>) =
            model.iter().zip(image).zip(&mask).filter(|(_, keep)| **keep).map(|((p, q), _)| (*p, *q)).unzip();
        if m.len() < 4 {
            return Err(PoseError::TooFewInliers { found: m.len(), need: 4 });
        }
        let Some(r) =
            refine::refine(k, &m, &q, &pose, options.pose.max_refine_iterations, options.pose.step_tolerance)
        else {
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

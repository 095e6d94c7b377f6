//! The goal images `s*` of the pre-grasp and the grasp, and the controller's goal poses estimated from them.
//!
//! `s*` comes from the scenario's `grasp.goal_source`: the true projection of the marks (plus optional noise),
//! or the projective alignment `s* = M·P·D·B_j` of the object's points.

use crate::scenario::GoalSource;
use crate::world::{SimError, World};
use estimation::alignment::{AlignInput, AlignOptions, align};
use geometry::{Intrinsics, Point2, Point3};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use servo::{Goal, estimate_pose};
use std::time::Instant;

/// The goals of one grasp: pre-grasp (index 0) and grasp (index 1).
#[derive(Debug, Clone)]
pub struct Goals {
    /// The controller's goals: `s*` and the gripper pose estimated from it (camera frame).
    pub goals: [Goal<4>; 2],
    /// The true projections of the marks at the pre-grasp and the grasp (px).
    pub exact: [[Point2; 4]; 2],
    /// The controller's intrinsics (the scenario's guess, or the K the alignment recovers).
    pub intrinsics: Intrinsics,
    /// Time spent estimating the goal poses (s).
    pub pose_seconds: f64,
}

/// Adds Gaussian noise of standard deviation `sigma` to each coordinate (nothing when `sigma` is 0).
pub fn add_noise(s: &[Point2; 4], sigma: f64, rng: &mut ChaCha8Rng) -> Result<[Point2; 4], SimError> {
    if sigma == 0.0 {
        return Ok(*s);
    }
    let n = Normal::new(0.0, sigma).map_err(|e| SimError::BadScenario(e.to_string()))?;
    Ok(s.map(|p| Point2::new(p.x + n.sample(rng), p.y + n.sample(rng))))
}

impl Goals {
    /// The goals of a world, drawing the goal noise (or the object points' noise) from `rng`.
    pub fn new(world: &World, rng: &mut ChaCha8Rng) -> Result<Self, SimError> {
        let sc = &world.scenario;
        let targets = [world.base_T_pregrasp, world.base_T_grasp];
        let mut intrinsics = world.k_guess;
        let mut exact = [[Point2::origin(); 4]; 2];
        for (i, target) in targets.iter().enumerate() {
            exact[i] = world
                .true_image(target)
                .ok_or_else(|| SimError::Infeasible("a mark is behind the camera at the goal".into()))?;
        }
        let images = match sc.grasp.goal_source {
            GoalSource::Truth => {
                let mut out = exact;
                for s in &mut out {
                    *s = add_noise(s, sc.grasp.goal_noise_px, rng)?;
                }
                out
            }
            GoalSource::Alignment => {
                let (images, k) = aligned_goals(world, rng)?;
                if sc.camera.guess.is_none()
                    && let Some(k) = k
                {
                    intrinsics = k;
                }
                images
            }
        };
        let mut pose_seconds = 0.0;
        let mut goal = |image: [Point2; 4]| -> Result<Goal<4>, SimError> {
            let t0 = Instant::now();
            let (pose, _) = estimate_pose(&intrinsics, &world.controller_marks, &image)
                .map_err(|e| SimError::Infeasible(format!("no pose for the goal image: {e}")))?;
            pose_seconds += t0.elapsed().as_secs_f64();
            Ok(Goal { image, camera_T_gripper: pose })
        };
        let goals = [goal(images[0])?, goal(images[1])?];
        Ok(Self { goals, exact, intrinsics, pose_seconds })
    }
}

/// `s*` of the pre-grasp and the grasp from the alignment of the object's points seen through the true
/// camera with `object_point_noise_px`; also the intrinsics recovered from `M·P` at the grasp.
fn aligned_goals(
    world: &World,
    rng: &mut ChaCha8Rng,
) -> Result<([[Point2; 4]; 2], Option<Intrinsics>), SimError> {
    let sc = &world.scenario;
    let sigma = sc.grasp.object_point_noise_px;
    let onoise = Normal::new(0.0, sigma.max(1e-300)).map_err(|e| SimError::BadScenario(e.to_string()))?;
    let object_points: Vec<Point3> =
        sc.object.points(&world.object).into_iter().take(sc.grasp.object_points).collect();
    let camera_T_object = world.camera_T_base * world.base_T_object;
    let image_points: Vec<Option<Point2>> = object_points
        .iter()
        .map(|p| {
            world.k_true.project(&(camera_T_object * p)).ok().map(|q| {
                if sigma > 0.0 { Point2::new(q.x + onoise.sample(rng), q.y + onoise.sample(rng)) } else { q }
            })
        })
        .collect();
    let targets = [world.base_T_pregrasp, world.base_T_grasp];
    let mut out = [[Point2::origin(); 4]; 2];
    let mut k = None;
    for (i, target) in targets.iter().enumerate() {
        let input = AlignInput {
            object_points: object_points.clone(),
            image_points: image_points.clone(),
            gripper_points: world.controller_marks.to_vec(),
            object_T_gripper: world.base_T_object.inverse() * target,
            image_size: (world.k_true.width, world.k_true.height),
        };
        let a = align(&input, &AlignOptions::default())
            .map_err(|e| SimError::Infeasible(format!("alignment: {e}")))?;
        out[i] = std::array::from_fn(|j| a.goal_image_points[j]);
        if i == 1 {
            k = a.intrinsics;
        }
    }
    Ok((out, k))
}

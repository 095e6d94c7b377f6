//! The goal images `s*` of the pre-grasp and the grasp, and the controller's goal poses estimated from them.
//!
//! `s*` comes from the scenario's `grasp.goal_source`: the true projection of the marks (plus optional noise),
//! or the projective alignment `s* = M·P·D·B_j` of the object's points.

use crate::error::{BadScenario, Infeasible};
use crate::observe::frame_seed;
use crate::render::{RenderOptions, Renderer};
use crate::scenario::GoalSource;
use crate::view;
use crate::world::{SimError, World};
use cell::goal::localized_goal_image;
use estimation::alignment::{AlignInput, AlignOptions, align};
use geometry::{Intrinsics, Point2, Point3};
use geometry::{Pose, Vec3};
use nalgebra::{Translation3, UnitQuaternion};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use std::time::Instant;
use vision::GrayImage;
use vision::locate::{LocateParams, Located, locate};
use vision::residual_gate::ResidualGateParams;
use vision::segments::GrayView;

/// The goals of one grasp: pre-grasp (index 0) and grasp (index 1).
#[derive(Debug, Clone)]
pub struct Goals {
    /// The controller's goals: `s*` of the pre-grasp and the grasp with the gripper poses estimated from
    /// them (camera frame).
    pub goals: cell::Goals,
    /// The true projections of the marks at the pre-grasp and the grasp (px).
    pub exact: [[Point2; 4]; 2],
    /// The controller's intrinsics (the scenario's guess, or the K the alignment recovers).
    pub intrinsics: Intrinsics,
    /// Time spent estimating the goal poses (s).
    pub pose_seconds: f64,
    /// The localization behind `s*` (`goal_source = "localization"`).
    pub localization: Option<ObjectLocalization>,
}

/// The object localized in the first rendered frame.
#[derive(Debug, Clone)]
pub struct ObjectLocalization {
    /// The image localized (true camera, the gripper out of sight): the per-pixel median of `frames`
    /// frames (`cell::static_view`).
    pub image: GrayImage,
    /// How many frames were fused into `image` (`grasp.localization_frames`, or 1 when the fused image's
    /// localization was refused).
    pub frames: usize,
    /// Why the fused image's localization was refused, when it was (the first frame was localized then).
    pub fused_refused: Option<String>,
    /// What `vision::locate` found.
    pub located: Located,
    /// The camera guess it started from (`camera_T_object`).
    pub camera_T_object_guess: Pose,
    /// Time of the localization (s).
    pub seconds: f64,
}

/// Salt of the seeds of the localization's further frames.
const LOCALIZATION_SEED: u64 = 0x7374_6174_6963;

/// The RMS distance between two sets of the 4 marks' pixels (px).
pub(crate) fn rms(a: &[Point2; 4], b: &[Point2; 4]) -> f64 {
    ((0..4).map(|j| (a[j] - b[j]).norm_squared()).sum::<f64>() / 4.0).sqrt()
}

/// Adds Gaussian noise of standard deviation `sigma` to each coordinate (nothing when `sigma` is 0).
pub fn add_noise(s: &[Point2; 4], sigma: f64, rng: &mut ChaCha8Rng) -> Result<[Point2; 4], SimError> {
    if sigma == 0.0 {
        return Ok(*s);
    }
    let n = Normal::new(0.0, sigma).map_err(BadScenario::Noise)?;
    Ok(s.map(|p| Point2::new(p.x + n.sample(rng), p.y + n.sample(rng))))
}

impl Goals {
    /// The goals of a world, drawing the goal noise (or the object points' noise) from `rng`.
    pub fn new(world: &World, rng: &mut ChaCha8Rng) -> Result<Self, SimError> {
        let sc = &world.scenario;
        let targets = [world.base_T_pregrasp, world.base_T_grasp];
        let mut intrinsics = world.k_guess;
        let mut localization = None;
        let mut exact = [[Point2::origin(); 4]; 2];
        for (i, target) in targets.iter().enumerate() {
            exact[i] = world.true_image(target).ok_or(Infeasible::MarkBehindAtGoal)?;
        }
        let images = match sc.grasp.goal_source {
            GoalSource::Truth => {
                let mut out = exact;
                for s in &mut out {
                    *s = add_noise(s, sc.grasp.goal_noise_px, rng)?;
                }
                out
            }
            GoalSource::Localization => {
                let (images, k, loc) = localized_goals(world)?;
                intrinsics =
                    cell::goal::controller_intrinsics(trusted(world).then_some(intrinsics), k, intrinsics);
                localization = Some(loc);
                images
            }
            GoalSource::Alignment => {
                let (images, k) = aligned_goals(world, rng)?;
                intrinsics =
                    cell::goal::controller_intrinsics(trusted(world).then_some(intrinsics), k, intrinsics);
                images
            }
        };
        let t0 = Instant::now();
        let goals =
            cell::Goals::from_images(&intrinsics, &world.controller_marks, Some(&images[0]), &images[1])
                .map_err(Infeasible::Goal)?;
        let pose_seconds = t0.elapsed().as_secs_f64();
        Ok(Self { goals, exact, intrinsics, pose_seconds, localization })
    }
}

/// Whether the world's intrinsics win over those of a fitted camera matrix: the scenario gives them
/// (`camera.guess`) or a calibration estimated them.
fn trusted(world: &World) -> bool {
    world.scenario.camera.guess.is_some() || world.calibration.is_some_and(|c| c.intrinsics.is_some())
}

/// `s*` of the pre-grasp and the grasp from the alignment of the object's points seen through the true
/// camera with `object_point_noise_px`; also the intrinsics recovered from `M·P` at the grasp.
fn aligned_goals(
    world: &World,
    rng: &mut ChaCha8Rng,
) -> Result<([[Point2; 4]; 2], Option<Intrinsics>), SimError> {
    let sc = &world.scenario;
    let sigma = sc.grasp.object_point_noise_px;
    let onoise = Normal::new(0.0, sigma.max(1e-300)).map_err(BadScenario::Noise)?;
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
        let a = align(&input, &AlignOptions::default()).map_err(Infeasible::Alignment)?;
        out[i] = std::array::from_fn(|j| a.goal_image_points[j]);
        if i == 1 {
            k = a.intrinsics;
        }
    }
    Ok((out, k))
}

/// The rough camera guess of the localization: the true `camera_T_object` turned by
/// `localization_guess_rotation_deg` about a random axis through the object's origin and shifted by
/// `localization_guess_translation_m` in a random direction (drawn from the camera's seed).
pub fn camera_guess(world: &World) -> Pose {
    let sc = &world.scenario;
    let mut rng = ChaCha8Rng::seed_from_u64(sc.camera.seed ^ 0x6c6f_6361_6c69_7a65);
    let mut unit = || loop {
        let v =
            Vec3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
        if v.norm() > 0.1 && v.norm() <= 1.0 {
            break v.normalize();
        }
    };
    let axis = unit();
    let shift = unit() * sc.grasp.localization_guess_translation_m;
    let turn = UnitQuaternion::from_scaled_axis(axis * sc.grasp.localization_guess_rotation_deg.to_radians());
    let camera_T_object = world.camera_T_base * world.base_T_object;
    Pose::from_parts(
        Translation3::from(camera_T_object.translation.vector + shift),
        camera_T_object.rotation * turn,
    )
}

/// The goal images of the pre-grasp and the grasp, the intrinsics of `M`, and the localization.
type LocalizedGoals = ([[Point2; 4]; 2], Option<Intrinsics>, ObjectLocalization);

/// `s*` of the pre-grasp and the grasp from the object localized in the frames taken before the arm enters
/// the view (the gripper parked out of sight, as a cell takes its reference image; `localization_frames` of
/// them fused by their per-pixel median), the intrinsics of the fitted `M`, and the localization.
fn localized_goals(world: &World) -> Result<LocalizedGoals, SimError> {
    let t0 = Instant::now();
    let mut frames = static_frames(world)?;
    let refs: Vec<&GrayImage> = frames.iter().collect();
    let fused = cell::static_view::temporal_median(&refs).map_err(Infeasible::LocalizationFrames)?;
    let guess = camera_guess(world);
    // The fused image first; when its localization is refused, the first frame's (`fused_refused` says so).
    let (image, n, located, fused_refused) = match locate_in(world, &fused, &guess) {
        Ok(l) => (fused, frames.len(), l, None),
        Err(e) if frames.len() > 1 => {
            let first = frames.swap_remove(0);
            let l = locate_in(world, &first, &guess)?;
            (first, 1, l, Some(e.to_string()))
        }
        Err(e) => return Err(e),
    };
    let loc = &located.localization;
    let mut out = [[Point2::origin(); 4]; 2];
    for (i, target) in [world.base_T_pregrasp, world.base_T_grasp].iter().enumerate() {
        out[i] =
            localized_goal_image(loc, &(world.base_T_object.inverse() * target), &world.controller_marks)
                .map_err(Infeasible::Goal)?;
    }
    let k = loc.alignment.intrinsics;
    let seconds = t0.elapsed().as_secs_f64();
    Ok((
        out,
        k,
        ObjectLocalization {
            image,
            frames: n,
            fused_refused,
            located,
            camera_T_object_guess: guess,
            seconds,
        },
    ))
}

/// The `localization_frames` frames of the static object, the arm parked out of sight (5 m under the
/// table); the first one with the servo's frame-0 seed, the others' noise drawn apart from the servo's frames.
fn static_frames(world: &World) -> Result<Vec<GrayImage>, SimError> {
    let sc = &world.scenario;
    let parked = Pose::translation(0.0, 0.0, -5.0);
    let options = RenderOptions {
        noise_sigma: sc.camera.image_noise as f32,
        seed: frame_seed(sc.camera.seed, 0),
        ..Default::default()
    };
    let scene = view::scene(world, &parked);
    let mut renderer = Renderer::new();
    (0..sc.grasp.localization_frames)
        .map(|i| {
            let seed =
                if i == 0 { options.seed } else { frame_seed(sc.camera.seed ^ LOCALIZATION_SEED, i as u32) };
            renderer
                .render_gray(&scene, &RenderOptions { seed, ..options })
                .map_err(|e| Infeasible::LocalizationRender(e).into())
        })
        .collect()
}

/// The object localized in `image` from the camera guess `guess`, every returned camera put to the residual
/// test ([`ResidualGateParams::strict`]): the goal it gives commands the arm, so a near pose is refused.
fn locate_in(world: &World, image: &GrayImage, guess: &Pose) -> Result<Located, SimError> {
    let gray =
        GrayView::new(image.width(), image.height(), image.data()).map_err(Infeasible::LocalizationImage)?;
    let mut params = LocateParams::default();
    params.matching.residual_gate = ResidualGateParams::strict();
    Ok(locate(&gray, &world.object, &world.k_guess, guess, &params)
        .map_err(Infeasible::LocalizationFailed)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::Scenario;

    /// The RMS difference of two gray images (gray levels).
    fn rms_difference(a: &GrayImage, b: &GrayImage) -> f64 {
        let ss: f64 =
            a.data().iter().zip(b.data()).map(|(&x, &y)| (f64::from(x) - f64::from(y)).powi(2)).sum();
        (ss / a.data().len() as f64).sqrt()
    }

    /// The localized image of 9 frames is their median: its noise against the noise-free view is the
    /// median's share of one frame's (`cell::static_view::median_noise_factor`), where the first frame alone
    /// carries the scenario's full `image_noise`; the localization runs on it.
    #[test]
    fn the_localization_fuses_the_frames_of_the_static_object() {
        let mut sc = Scenario::default();
        sc.grasp.localization_frames = 9;
        let world = World::new(&sc).unwrap();
        let frames = static_frames(&world).unwrap();
        assert_eq!(frames.len(), 9);
        let scene = view::scene(&world, &Pose::translation(0.0, 0.0, -5.0));
        let clean = Renderer::new().render_gray(&scene, &RenderOptions::default()).unwrap();
        let sigma = sc.camera.image_noise;
        // 8-bit rounding adds 1/12 gray level² to each; pixels clamped at 0 or 255 are rare here.
        let expect = |f: f64| ((f * sigma).powi(2) + 1.0 / 12.0).sqrt();
        let one = rms_difference(&frames[0], &clean);
        assert!((one / expect(1.0) - 1.0).abs() < 0.05, "{one} against {}", expect(1.0));
        let goals = Goals::new(&world, &mut ChaCha8Rng::seed_from_u64(1)).unwrap();
        let l = goals.localization.unwrap();
        assert_eq!((l.frames, l.fused_refused.as_deref()), (9, None));
        let fused = rms_difference(&l.image, &clean);
        let factor = cell::static_view::median_noise_factor(9);
        assert!((fused / expect(factor) - 1.0).abs() < 0.1, "{fused} against {}", expect(factor));
        // One frame (the default): the first frame itself, unchanged by the fusion.
        sc.grasp.localization_frames = 1;
        let world = World::new(&sc).unwrap();
        let l = Goals::new(&world, &mut ChaCha8Rng::seed_from_u64(1)).unwrap().localization.unwrap();
        assert_eq!(l.frames, 1);
        assert_eq!(l.image, frames[0]);
    }

    #[test]
    fn a_frame_count_outside_its_range_is_refused() {
        for bad in [0, cell::static_view::MAX_FRAMES + 1] {
            let mut sc = Scenario::default();
            sc.grasp.localization_frames = bad;
            let e = sc.validate().unwrap_err();
            assert!(e.contains("grasp.localization_frames"), "{e}");
        }
    }
}

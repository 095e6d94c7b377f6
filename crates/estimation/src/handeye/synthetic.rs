//! Synthetic calibration stations (for tests, benchmarks and the side-by-side comparison with OpenCV).
//!
//! The same construction as the peers' measurement (`compare.py`, section 3): the tool points down
//! (`R_0 = diag(1, −1, −1)`), each station rotates it by 10–45° about a random axis and moves it within ±15 cm of
//! `(0.5, 0, 0.4)` m. Eye-to-hand: `base_T_camera` has a random rotation at `(1.2, 0, 0.6) ± 0.1` m, the target
//! sits within ±5 cm of the gripper origin. Eye-in-hand: `gripper_T_camera` within ±10 cm, `base_T_target` at
//! `(0.6, 0, 0)` m. Noise as in [`NoiseModel`], on both pose sets.

use super::{NoiseModel, Setup};
use geometry::{Pose, Vec3};
use nalgebra::{Quaternion, Translation3, UnitQuaternion};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::Distribution;

/// No noise.
pub const NOISE_FREE: NoiseModel = NoiseModel {
    robot_rotation_rad: 0.0,
    robot_translation_m: 0.0,
    camera_rotation_rad: 0.0,
    camera_translation_m: 0.0,
};

/// The noise of the accuracy targets of docs/handeye.md: 0.1° and 0.5 mm per axis on both pose sets.
pub const ISSUE_NOISE: NoiseModel = NoiseModel {
    robot_rotation_rad: 0.1 * std::f64::consts::PI / 180.0,
    robot_translation_m: 0.5e-3,
    camera_rotation_rad: 0.1 * std::f64::consts::PI / 180.0,
    camera_translation_m: 0.5e-3,
};

/// Synthetic stations and the true unknowns.
#[derive(Debug, Clone)]
pub struct Stations {
    /// Measured `base_T_gripper_i`.
    pub robot_poses: Vec<Pose>,
    /// Measured `camera_T_target_i`.
    pub camera_poses: Vec<Pose>,
    /// True `X`: `gripper_T_target` (eye-to-hand) or `gripper_T_camera` (eye-in-hand).
    pub x: Pose,
    /// True `Z`: `base_T_camera` (eye-to-hand) or `base_T_target` (eye-in-hand).
    pub z: Pose,
}

/// A standard normal draw (`rand_distr::StandardNormal`).
pub(crate) fn gauss(rng: &mut ChaCha8Rng) -> f64 {
    rand_distr::StandardNormal.sample(rng)
}

fn uniform_rotation(rng: &mut ChaCha8Rng) -> UnitQuaternion<f64> {
    loop {
        let q = Quaternion::new(gauss(rng), gauss(rng), gauss(rng), gauss(rng));
        if q.norm() > 1e-6 {
            return UnitQuaternion::from_quaternion(q);
        }
    }
}

fn uniform3(rng: &mut ChaCha8Rng, half: f64) -> Vec3 {
    Vec3::new(rng.random_range(-half..half), rng.random_range(-half..half), rng.random_range(-half..half))
}

/// `pose` perturbed as `(R exp([w]×), t + n)`, `w ~ N(0, σ_r²)`, `n ~ N(0, σ_t²)` per axis.
pub fn perturb(pose: &Pose, rotation_rad: f64, translation_m: f64, rng: &mut ChaCha8Rng) -> Pose {
    let w = Vec3::new(gauss(rng), gauss(rng), gauss(rng)) * rotation_rad;
    let n = Vec3::new(gauss(rng), gauss(rng), gauss(rng)) * translation_m;
    Pose::from_parts(
        Translation3::from(pose.translation.vector + n),
        pose.rotation * UnitQuaternion::from_scaled_axis(w),
    )
}

/// Noise-free robot stations `base_T_gripper_i`.
fn robot_stations(n: usize, rng: &mut ChaCha8Rng) -> Vec<Pose> {
    let r0 = UnitQuaternion::from_axis_angle(&Vec3::x_axis(), std::f64::consts::PI);
    (0..n)
        .map(|_| {
            let axis = loop {
                let v = Vec3::new(gauss(rng), gauss(rng), gauss(rng));
                if v.norm() > 1e-6 {
                    break v.normalize();
                }
            };
            let angle = rng.random_range(10.0f64..45.0).to_radians();
            let t = Vec3::new(0.5, 0.0, 0.4) + uniform3(rng, 0.15);
            Pose::from_parts(Translation3::from(t), r0 * UnitQuaternion::from_scaled_axis(axis * angle))
        })
        .collect()
}

/// `n` stations of a setup with the given noise, seeded.
pub fn stations(setup: Setup, n: usize, noise: &NoiseModel, seed: u64) -> Stations {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (x, z) = match setup {
        Setup::EyeToHand => (
            Pose::from_parts(Translation3::from(uniform3(&mut rng, 0.05)), uniform_rotation(&mut rng)),
            Pose::from_parts(
                Translation3::from(Vec3::new(1.2, 0.0, 0.6) + uniform3(&mut rng, 0.1)),
                uniform_rotation(&mut rng),
            ),
        ),
        Setup::EyeInHand => (
            Pose::from_parts(Translation3::from(uniform3(&mut rng, 0.1)), uniform_rotation(&mut rng)),
            Pose::from_parts(Translation3::from(Vec3::new(0.6, 0.0, 0.0)), uniform_rotation(&mut rng)),
        ),
    };
    let robot = robot_stations(n, &mut rng);
    let camera: Vec<Pose> = robot
        .iter()
        .map(|g| match setup {
            // base_T_gripper · gripper_T_target = base_T_camera · camera_T_target.
            Setup::EyeToHand => z.inverse() * g * x,
            // base_T_gripper · gripper_T_camera · camera_T_target = base_T_target.
            Setup::EyeInHand => x.inverse() * g.inverse() * z,
        })
        .collect();
    let robot_poses = robot
        .iter()
        .map(|g| perturb(g, noise.robot_rotation_rad, noise.robot_translation_m, &mut rng))
        .collect();
    let camera_poses = camera
        .iter()
        .map(|c| perturb(c, noise.camera_rotation_rad, noise.camera_translation_m, &mut rng))
        .collect();
    Stations { robot_poses, camera_poses, x, z }
}

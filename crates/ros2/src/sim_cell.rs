//! The simulated cell behind `servograsp ros2 sim`, without the wire: `sim`'s world (true and modelled
//! arm, fixed camera, object, grasp, marks), its renderer for the camera frames, and the arm integrating
//! the gripper twists it is sent (damped least squares on the controller's arm model, as `sim::simulate`).

use crate::goal::{GoalSpec, default_mark_detection};
use geometry::{Intrinsics, Point2, Vec6, se3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use sim::error::{BadScenario, Infeasible};
use sim::render::{RenderOptions, Renderer};
use sim::scenario::Scenario;
use sim::view::View;
use sim::world::{SimError, World};
use vision::GrayImage;

/// The UR5e's joint names, as its ROS 2 driver publishes them.
pub const JOINT_NAMES: [&str; 6] = [
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
];

/// Where the simulated gripper is, against the goal.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct CellState {
    /// Frames rendered.
    pub frames: u64,
    /// Twists applied (one period each).
    pub twists_applied: u64,
    /// RMS of the true marks' pixels against the goal image s* (px).
    pub image_error_px: f64,
    /// Distance of the gripper from the grasp (mm).
    pub grasp_error_mm: f64,
    /// Angle of the gripper from the grasp (deg).
    pub grasp_error_deg: f64,
    /// Whether the arm left its joint limits (the twist that did so is not applied).
    pub joint_limit: bool,
}

/// A simulated cell: the world, the arm's joints, the camera's renderer.
#[derive(Debug)]
pub struct SimCell {
    world: World,
    view: View,
    renderer: Renderer,
    image: GrayImage,
    q: [f64; 6],
    qd: [f64; 6],
    goal: GoalSpec,
    frames: u64,
    applied: u64,
    joint_limit: bool,
}

fn rms(a: &[Point2; 4], b: &[Point2; 4]) -> f64 {
    ((0..4).map(|j| (a[j] - b[j]).norm_squared()).sum::<f64>() / 4.0).sqrt()
}

impl SimCell {
    /// The cell of a scenario, the arm at the scenario's start; with the goal file a servo node needs:
    /// the grasp's goal image (as `run` computes it: from the localization, the alignment or the truth),
    /// the controller's intrinsics and marks, and the scenario's servo parameters.
    pub fn new(scenario: &Scenario) -> Result<Self, SimError> {
        let world = World::new(scenario)?;
        let sc = &world.scenario;
        let mut rng = ChaCha8Rng::seed_from_u64(sc.camera.seed);
        let goals = sim::goal::Goals::new(&world, &mut rng)?;
        let q_pre = world.pregrasp_joints()?;
        let q = world.start(&q_pre)?;
        let mut config = sc.servo;
        if config.noise_px == 0.0 {
            // The node's marks are tracked in rendered frames (as `run`'s rendered observations).
            config.noise_px = cell::acquire::TRACKED_MARK_NOISE_PX;
        }
        let goal = GoalSpec {
            intrinsics: goals.intrinsics,
            marks: world.controller_marks,
            goal_image: goals.goals.grasp.image,
            goal_camera_T_gripper: None,
            config,
            mark_detection: default_mark_detection(),
        };
        let image = GrayImage::filled(world.k_true.width as usize, world.k_true.height as usize, 0);
        Ok(Self {
            view: View::new(&world),
            world,
            renderer: Renderer::new(),
            image,
            q,
            qd: [0.0; 6],
            goal,
            frames: 0,
            applied: 0,
            joint_limit: false,
        })
    }

    /// The goal file for the servo node.
    pub fn goal(&self) -> &GoalSpec {
        &self.goal
    }

    /// The camera's true (calibrated) intrinsics, which the cell's `CameraInfo` carries.
    pub fn camera(&self) -> Intrinsics {
        self.world.k_true
    }

    /// Seconds per frame (the scenario's servo period).
    pub fn period_s(&self) -> f64 {
        self.world.scenario.servo.period_s
    }

    /// The joint angles (rad) and velocities (rad/s) of the last period.
    pub fn joints(&self) -> ([f64; 6], [f64; 6]) {
        (self.q, self.qd)
    }

    /// Renders the next frame (the gripper at its true pose; the scenario's image noise and hidden mark).
    pub fn render(&mut self) -> Result<&GrayImage, SimError> {
        let cam = &self.world.scenario.camera;
        let frame = self.frames as u32;
        self.view.set_gripper(&self.world.true_arm.forward(&self.q));
        let hidden = cam.hide_mark.filter(|h| frame >= h.first_frame && frame - h.first_frame < h.frames);
        self.view.set_occluder(hidden.map(|h| h.mark - 1));
        let opts = RenderOptions {
            noise_sigma: cam.image_noise as f32,
            seed: sim::observe::frame_seed(cam.seed, frame),
            ..Default::default()
        };
        self.renderer
            .render_gray_into(&self.view.scene, &opts, &mut self.image)
            .map_err(|e| SimError::from(BadScenario::Render(e)))?;
        self.frames += 1;
        Ok(&self.image)
    }

    /// Moves the arm for `dt` seconds with the gripper body twist `twist_G` (G; m/s, rad/s), through the
    /// controller's arm model (damped least squares); a step that would leave the joint limits is refused.
    pub fn apply(&mut self, twist_G: &[f64; 6], dt: f64) -> Result<(), SimError> {
        let t = Vec6::from(*twist_G);
        let arm = &self.world.scenario.arm;
        let qd = self
            .world
            .model_arm
            .joint_velocities(&self.q, &t, arm.max_damping, arm.singular_threshold)
            .map_err(|e| SimError::from(Infeasible::Arm(e)))?;
        let next: [f64; 6] = std::array::from_fn(|i| self.q[i] + qd[i] * dt);
        if self.world.true_arm.check_limits(&next).is_err() {
            self.joint_limit = true;
            self.qd = [0.0; 6];
            return Ok(());
        }
        self.q = next;
        self.qd = qd;
        self.applied += 1;
        Ok(())
    }

    /// The gripper against the goal now.
    pub fn state(&self) -> CellState {
        let base_T_g = self.world.true_arm.forward(&self.q);
        let image_error_px =
            self.world.true_image(&base_T_g).map_or(f64::NAN, |s| rms(&s, &self.goal.goal_image));
        let (rot, trans) = se3::distance(&base_T_g, &self.world.base_T_grasp);
        CellState {
            frames: self.frames,
            twists_applied: self.applied,
            image_error_px,
            grasp_error_mm: trans * 1e3,
            grasp_error_deg: rot.to_degrees(),
            joint_limit: self.joint_limit,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_cell_renders_and_moves() {
        let mut cell = SimCell::new(&Scenario::default()).unwrap();
        let before = cell.state();
        assert!(before.image_error_px > 20.0, "{before:?}");
        let img = cell.render().unwrap();
        assert_eq!((img.width(), img.height()), (640, 480));
        // A pure translation along G's z for 0.1 s moves the gripper 1 mm (first order, via the arm).
        let p0 = cell.world.true_arm.forward(&cell.q);
        cell.apply(&[0.0, 0.0, 0.01, 0.0, 0.0, 0.0], 0.1).unwrap();
        let p1 = cell.world.true_arm.forward(&cell.q);
        let moved_G = p0.inverse() * p1;
        assert!(
            (moved_G.translation.vector - geometry::Vec3::new(0.0, 0.0, 1e-3)).norm() < 5e-5,
            "{moved_G}"
        );
        assert_eq!(cell.state().twists_applied, 1);
        assert_eq!(cell.goal().marks, cell.world.controller_marks);
    }
}

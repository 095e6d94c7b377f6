//! The servo core: one fixed-size, allocation-free step from the measured marks to the gripper twist.
//!
//! Inputs: the measured pixels of the `N` marks, the goal image `s*`, the controller's intrinsics guess,
//! the marks' model in G and the previous state (previous pose, twist, filters). Output: the gripper's
//! body twist `T = (V, Ω)` in G and a status (running, converged, or stopped with a reason).

use crate::control::{
    AdaptiveGain, LeastSquares, Solver, TwistLimits, all_finite, braking_scale, decelerate_to_rest,
    transpose_times,
};
use crate::error_filter;
use crate::jacobian::{image_jacobian, image_jacobian_into, project_marks};
use crate::path::{PosePath, smoothstep};
use crate::pose_noise::{STOP_Z, frames_for_pose_std, frames_for_pose_tolerance, pose_covariance};
use crate::tracking::{PoseTracker, TrackError};
use estimation::pose::CheckedIntrinsics;
use geometry::{Intrinsics, Point2, Point3, Pose, Twist, Vec6};
use nalgebra::Vector2;

/// Which image Jacobian `Ĵ` the control law inverts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JacobianMode {
    /// Exact, rebuilt every frame from the tracked pose (the paper's method).
    Current,
    /// Constant, at the goal pose.
    Desired,
    /// Constant, at the pose of the first frame.
    Initial,
    /// `½ (J_current + J_desired)` (Malis).
    Mean,
    /// The default: follow an image path planned from the interpolated goal pose with the exact Jacobian,
    /// then switch to the paper's law (`current`) at the end of the path.
    Planned,
}

impl JacobianMode {
    /// Every mode, in table order.
    pub const ALL: [JacobianMode; 5] =
        [Self::Current, Self::Desired, Self::Initial, Self::Mean, Self::Planned];

    /// The mode's name as written in scenario files and on the command line.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Current => "current",
            Self::Desired => "desired",
            Self::Initial => "initial",
            Self::Mean => "mean",
            Self::Planned => "planned",
        }
    }
}

impl std::str::FromStr for JacobianMode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Self::ALL.into_iter().find(|m| m.name() == s).ok_or_else(|| {
            format!("unknown Jacobian mode `{s}`; use current, desired, initial, mean or planned")
        })
    }
}

/// The servo's parameters (units in the names).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ServoConfig {
    /// Which Jacobian the law inverts.
    pub mode: JacobianMode,
    /// The adaptive gain of the law `T = g Ĵ⁺ (s* − s)` (1/s), a function of the filtered RMS error; without
    /// noise (`noise_px = 0`) the far gain throughout.
    pub gain: AdaptiveGain,
    /// Speed and acceleration limits of the commanded twist.
    pub limits: TwistLimits,
    /// Control period (s).
    pub period_s: f64,
    /// Relative damping `μ/σ_max` of the pseudo-inverse used when `JᵀJ` is ill-conditioned.
    pub damping: f64,
    /// Reciprocal condition number of `JᵀJ` below which the damped pseudo-inverse is used.
    pub min_rcond: f64,
    /// Standard deviation of the pixel noise on the measured marks (px); sets the convergence test.
    pub noise_px: f64,
    /// Convergence tolerance on the filtered RMS image error, beyond the noise floor (px).
    pub tolerance_px: f64,
    /// Smoothing factor of the exponential filter on the error for the convergence test (0, 1];
    /// `None`: 1 without noise, 0.1 with noise (the filter predicts the motion, so it does not lag the
    /// approach; the averaging before stopping, `finish_px`, removes the noise left).
    pub filter_alpha: Option<f64>,
    /// Iteration budget of a phase without the filtered stop; with it the servo adds the frames the noise
    /// sets at the goal ([`Servo::iteration_budget`]).
    pub max_iterations: u32,
    /// Stop when the marks' centroid has moved this far away from the camera since the start (m).
    pub max_retreat_m: f64,
    /// Stop when a mark comes closer than this to the camera (m).
    pub min_depth_m: f64,
    /// Stop when a measured mark is closer than this to the image border (px).
    pub border_margin_px: f64,
    /// Stop when the filtered error exceeds `growth_factor ×` its smallest value `+ growth_margin_px`.
    pub growth_factor: f64,
    /// See `growth_factor` (px).
    pub growth_margin_px: f64,
    /// Planned mode: fraction of the speed limits the path's reference moves at.
    pub path_speed_fraction: f64,
    /// Planned mode: the reference waits while the marks lag it by more than this (RMS px).
    pub path_lag_px: f64,
    /// Planned mode: feedback gain on the path tracking error (1/s).
    pub path_gain: f64,
    /// Averaging before stopping (px): once the convergence test passes, the law's per-step gain decreases
    /// as `1/(c + k)` (`c = 1/(near · period)`, so it starts at the near gain), which makes the final pose
    /// the average of all the frames since, and the servo converges when the pixel noise left in that
    /// average, `σ √(6/(n m))` RMS over the marks for `m` frames' worth of averaging, is below this.
    /// 0 (or no noise): converge as soon as the test passes.
    pub finish_px: f64,
    /// Braking (the paper's law, not the planned path): the gain is lowered where needed so that the
    /// deceleration the law asks for stays within this fraction of the acceleration limits (see
    /// [`crate::control::braking_scale`]): the limits then never cut a deceleration short, the cause of an
    /// overshoot. 0: off.
    pub braking: f64,
    /// The filtered stop (both > 0, with noise): the paper's law servoes on the image error filtered over
    /// frames ([`crate::error_filter`]) and stops once the filtered pose's RMS translation and rotation
    /// errors are below these (m, deg), which at rest takes `max(tr Σ_tt / std_m², tr Σ_rr / std_rad²)`
    /// frames, `Σ = σ² (ĴᵀĴ)⁻¹` the pose covariance of one frame ([`crate::pose_noise`]). Default half the
    /// grasp tolerance (0.5 mm, 0.05°). Either 0: the averaging before stopping of `finish_px` instead.
    pub finish_std_m: f64,
    /// See `finish_std_m` (deg).
    pub finish_std_deg: f64,
    /// The filtered stop: relative error of the image motion predicted from the last command (the
    /// filter's process noise; the intrinsics guess and the arm's tracking of its commands).
    pub filter_motion_error: f64,
}

impl Default for ServoConfig {
    fn default() -> Self {
        Self {
            mode: JacobianMode::Planned,
            gain: AdaptiveGain::default(),
            limits: TwistLimits::default(),
            period_s: 0.04,
            damping: 1e-3,
            min_rcond: 1e-12,
            noise_px: 0.0,
            tolerance_px: 0.01,
            filter_alpha: None,
            max_iterations: 3000,
            max_retreat_m: 0.3,
            min_depth_m: 0.05,
            border_margin_px: 0.0,
            growth_factor: 2.0,
            growth_margin_px: 20.0,
            path_speed_fraction: 0.9,
            path_lag_px: 4.0,
            path_gain: 5.0,
            finish_px: 0.03,
            braking: 0.9,
            finish_std_m: 0.5e-3,
            finish_std_deg: 0.05,
            filter_motion_error: 0.1,
        }
    }
}

impl ServoConfig {
    /// The effective smoothing factor of the convergence filter.
    pub fn alpha(&self) -> f64 {
        self.filter_alpha.unwrap_or(if self.noise_px > 0.0 { 0.1 } else { 1.0 }).clamp(1e-4, 1.0)
    }

    /// The convergence threshold (px) on the RMS over `n` marks of the filtered error projected onto the
    /// range of the Jacobian: `tolerance + 1.2 σ_f √(6/n)` with `σ_f = σ √(α/(2−α))` the noise left per
    /// coordinate after the filter; `σ_f √(6/n)` is the RMS of pure noise projected onto 6 of 2n dimensions.
    pub fn convergence_threshold_px(&self, n: usize) -> f64 {
        let a = self.alpha();
        let sigma_f = self.noise_px * (a / (2.0 - a)).sqrt();
        self.tolerance_px + 1.2 * sigma_f * (6.0 / n.max(3) as f64).sqrt()
    }

    /// The finishing phase's `c`: its per-step gain is `1/(c + k)` at its `k`-th step, `c = 1/(near · period)`
    /// (at least 1).
    pub fn finish_offset(&self) -> f64 {
        (1.0 / (self.gain.near * self.period_s)).clamp(1.0, 1e6)
    }

    /// Frames of averaging needed so that the noise left is `finish_px` RMS over `n` marks:
    /// `6 σ² / (n finish²)` (0 without noise or with `finish_px = 0`).
    pub fn finish_frames(&self, n: usize) -> f64 {
        if self.noise_px > 0.0 && self.finish_px > 0.0 {
            6.0 * self.noise_px * self.noise_px / (n.max(3) as f64 * self.finish_px * self.finish_px)
        } else {
            0.0
        }
    }

    /// Frames' worth of averaging after `k` finishing steps: the loop at the constant gain `1/c` holds the
    /// noise of about `2c` frames (variance `σ²/(2c)`); then `e_k = ((c − 1) e_0 − Σ nᵢ)/(c + k − 1)`, whose
    /// variance is `σ² ((c − 1)²/(2c) + k)/(c + k − 1)²`.
    pub fn finish_averaged_frames(&self, k: u32) -> f64 {
        let c = self.finish_offset();
        let k = k as f64;
        let denom = (c - 1.0).powi(2) / (2.0 * c) + k;
        if denom <= 0.0 { f64::INFINITY } else { (c + k - 1.0).powi(2) / denom }
    }

    /// The same parameters without the averaging before stopping (`finish_px = 0`, no filtered stop): for
    /// an intermediate goal (a pre-grasp) that needs no sub-pixel accuracy, since the next phase's
    /// averaging sets the final pose.
    pub fn without_finishing(&self) -> Self {
        Self { finish_px: 0.0, finish_std_m: 0.0, finish_std_deg: 0.0, ..*self }
    }

    /// Whether the filtered stop is on: noise, and both pose bounds (`finish_std_m`, `finish_std_deg`).
    pub fn filtered_stop(&self) -> bool {
        self.noise_px > 0.0 && self.finish_std_m > 0.0 && self.finish_std_deg > 0.0
    }

    /// Checks that every parameter is finite and in range; the name of the first bad one.
    pub fn validate(&self) -> Result<(), &'static str> {
        let pos = |v: f64| v.is_finite() && v > 0.0;
        let nonneg = |v: f64| v.is_finite() && v >= 0.0;
        let checks: [(bool, &'static str); 18] = [
            (pos(self.gain.far) && nonneg(self.gain.near) && pos(self.gain.scale_px), "gain"),
            (pos(self.limits.linear_speed) && pos(self.limits.angular_speed), "limits"),
            (pos(self.limits.linear_accel) && pos(self.limits.angular_accel), "limits"),
            (pos(self.period_s), "period_s"),
            (pos(self.damping), "damping"),
            (pos(self.min_rcond) && self.min_rcond < 1.0, "min_rcond"),
            (nonneg(self.noise_px), "noise_px"),
            (pos(self.tolerance_px), "tolerance_px"),
            (self.filter_alpha.is_none_or(|a| a > 0.0 && a <= 1.0), "filter_alpha"),
            (pos(self.max_retreat_m), "max_retreat_m"),
            (nonneg(self.min_depth_m) && nonneg(self.border_margin_px), "min_depth_m"),
            (self.growth_factor.is_finite() && self.growth_factor >= 1.0, "growth_factor"),
            (nonneg(self.growth_margin_px), "growth_margin_px"),
            (
                pos(self.path_speed_fraction)
                    && self.path_speed_fraction <= 1.0
                    && pos(self.path_lag_px)
                    && pos(self.path_gain),
                "path_speed_fraction",
            ),
            (nonneg(self.finish_px), "finish_px"),
            (nonneg(self.braking) && self.braking <= 1.0, "braking"),
            (nonneg(self.finish_std_m) && nonneg(self.finish_std_deg), "finish_std_m"),
            (nonneg(self.filter_motion_error), "filter_motion_error"),
        ];
        match checks.iter().find(|c| !c.0) {
            Some(c) => Err(c.1),
            None => Ok(()),
        }
    }
}

/// Why the servo stopped without converging.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "reason", rename_all = "snake_case")]
pub enum StopReason {
    /// The image error grew well beyond its smallest value.
    ErrorGrowing {
        /// The filtered RMS error (px).
        error_px: f64,
        /// Its smallest value so far (px).
        best_px: f64,
    },
    /// A measured mark left the image (or came closer to its border than the margin).
    MarkLeftImage {
        /// Index of the mark.
        mark: usize,
    },
    /// A mark came too close to (or behind) the camera.
    DepthTooSmall {
        /// Its estimated depth (m).
        depth_m: f64,
    },
    /// The gripper retreated from the camera beyond the limit.
    Retreat {
        /// Depth of the marks' centroid beyond the farther of its depths at the start and at the goal (m).
        retreat_m: f64,
    },
    /// The iteration budget is spent.
    IterationBudget,
    /// The pose could not be tracked.
    PoseLost,
    /// A measured mark is NaN or infinite.
    BadMeasurement,
}

impl StopReason {
    /// A short name (`error_growing`, `mark_left_image`, …) for reports.
    pub fn name(&self) -> &'static str {
        match self {
            Self::ErrorGrowing { .. } => "error_growing",
            Self::MarkLeftImage { .. } => "mark_left_image",
            Self::DepthTooSmall { .. } => "depth_too_small",
            Self::Retreat { .. } => "retreat",
            Self::IterationBudget => "iteration_budget",
            Self::PoseLost => "pose_lost",
            Self::BadMeasurement => "bad_measurement",
        }
    }
}

/// Where the servo is after a step.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum Status {
    /// Still moving.
    Running,
    /// The filtered image error is within the noise-aware threshold.
    Converged,
    /// Stopped without converging.
    Stopped(StopReason),
}

/// RMS errors of an estimated pose (G's body twist): translation (m) and rotation (rad).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PoseStd {
    /// `√tr Σ_tt` (m).
    pub translation_m: f64,
    /// `√tr Σ_rr` (rad).
    pub rotation_rad: f64,
}

impl PoseStd {
    /// The RMS error bound of a point of G at `distance_m` from its origin: `σ_t + d σ_r` (m).
    pub fn point_m(&self, distance_m: f64) -> f64 {
        self.translation_m + distance_m * self.rotation_rad
    }
}

/// The goal: the goal image `s*` and the pose that the controller believes produces it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Goal<const N: usize> {
    /// The goal pixels of the marks, `s*`.
    pub image: [Point2; N],
    /// `camera_T_gripper` at the goal, as estimated with the controller's intrinsics (for the `desired`,
    /// `mean` and `planned` modes).
    pub camera_T_gripper: Pose,
}

/// The servo's memory between steps (fixed-size, `Copy`). As JSON (the `state` of `servograsp step`), see
/// [`crate::state_json`]: the tracked pose and the path are not written; a read state has the identity pose
/// and no path until the caller sets them.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServoState<const N: usize> {
    /// Steps taken in this phase.
    pub iteration: u32,
    /// The last tracked `camera_T_gripper` (the warm start of the next step).
    #[serde(skip, default = "crate::state_json::untracked_pose")]
    pub camera_T_gripper: Pose,
    /// The pose at the first step of the phase.
    #[serde(rename = "initial_camera_T_gripper", with = "crate::state_json::pose_rows")]
    pub initial: Option<Pose>,
    /// The last commanded twist (G, m/s and rad/s).
    #[serde(with = "crate::state_json::vec6")]
    pub twist: Vec6,
    /// Exponentially filtered error `s* − s` (or path error) per mark (px).
    #[serde(rename = "filtered_px", with = "crate::state_json::per_mark_px")]
    pub filtered: [Vector2<f64>; N],
    /// Smallest filtered RMS error so far (px); since the start of the finishing phase once it began.
    #[serde(with = "crate::state_json::best_px")]
    pub best_px: f64,
    /// The marks' centroid depth at the first step (m).
    pub start_depth_m: f64,
    /// Planned mode: the path's time parameter σ in [0, 1] (the pose parameter is `3σ² − 2σ³`).
    #[serde(deserialize_with = "crate::state_json::clamped_tau")]
    pub tau: f64,
    /// Planned mode: the path, set at the first step.
    #[serde(skip)]
    pub path: Option<PosePath>,
    /// Planned mode: the final law is active.
    pub switched: bool,
    /// Steps taken in the finishing (averaging) phase of the final law; 0 before it.
    #[serde(default)]
    pub finish_steps: u32,
    /// The filtered stop: the variance per coordinate of `filtered` (px²); 0 before the filter starts.
    /// In JSON `filter_var_px2`, absent = 0 (the filter starts anew).
    #[serde(rename = "filter_var_px2", default, deserialize_with = "crate::state_json::variance")]
    pub filter_var: f64,
}

impl<const N: usize> ServoState<N> {
    /// A fresh state from an initial pose estimate (for example [`crate::tracking::estimate_pose`]).
    pub fn new(camera_T_gripper: Pose) -> Self {
        Self {
            iteration: 0,
            camera_T_gripper,
            initial: None,
            twist: Vec6::zeros(),
            filtered: [Vector2::zeros(); N],
            best_px: f64::INFINITY,
            start_depth_m: 0.0,
            tau: 0.0,
            path: None,
            switched: false,
            finish_steps: 0,
            filter_var: 0.0,
        }
    }

    /// The state for a new phase (a new goal): the pose estimate and the current twist are kept.
    pub fn restart(&self) -> Self {
        Self { twist: self.twist, ..Self::new(self.camera_T_gripper) }
    }
}

/// What one step produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOutput {
    /// The commanded gripper body twist (in G). Unless running, the next period of the stop: the previous
    /// twist decelerated within the acceleration limits (zero when within one period's deceleration, as
    /// at convergence).
    pub twist: Twist,
    /// Running, converged or stopped.
    pub status: Status,
    /// RMS of the measured `s* − s` (px).
    pub error_px: f64,
    /// The filtered RMS error the growth test uses (px).
    pub filtered_px: f64,
    /// Its part in the range of the Jacobian, which the convergence test uses (px RMS).
    pub projected_px: f64,
    /// The gain used (1/s).
    pub gain: f64,
    /// How the pseudo-inverse was computed.
    pub solver: Solver,
    /// The tracked `camera_T_gripper`.
    pub camera_T_gripper: Pose,
    /// Smallest estimated mark depth (m).
    pub min_depth_m: f64,
    /// Planned mode: the path's time parameter σ (1 elsewhere).
    pub tau: f64,
}

/// The servo: its parameters, the marks' model in G, the controller's intrinsics and the goal.
///
/// Built by [`Servo::new`], which checks the intrinsics once; they cannot be changed afterwards (a new
/// camera guess is a new servo), so the step never checks them again.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Servo<const N: usize> {
    /// Parameters, checked by [`Servo::new`] and [`Servo::with_goal`].
    config: ServoConfig,
    /// The marks in the gripper frame G (m), checked by [`Servo::new`].
    marks: [Point3; N],
    /// The controller's intrinsics (a guess; not necessarily the true ones), checked by [`Servo::new`].
    intrinsics: CheckedIntrinsics,
    /// The goal, checked by [`Servo::new`] and [`Servo::with_goal`].
    goal: Goal<N>,
    /// The iteration budget ([`Servo::iteration_budget`]), set with the goal.
    budget: u32,
    /// The filter's settling count `1/α` ([`ServoConfig::alpha`]), set with the parameters: the step's
    /// convergence tests wait for `iteration ≥ 1/α`.
    settle: f64,
}

/// With the filtered stop the iteration budget holds this many times the frames the noise sets at the goal
/// beyond `max_iterations` ([`Servo::iteration_budget`]).
pub const BUDGET_BOUND_FACTOR: f64 = 2.0;

/// Why a servo cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ServoError {
    /// The intrinsics are not finite or a focal length is not positive.
    #[error("intrinsics: {0}")]
    Intrinsics(#[source] geometry::CameraError),
    /// A servo parameter is out of range.
    #[error("config.{field}: invalid value")]
    Config {
        /// The parameter's name.
        field: &'static str,
    },
    /// A mark's model coordinate is not finite.
    #[error("marks[{mark}]: not a finite point")]
    NonFiniteMark {
        /// Index of the mark.
        mark: usize,
    },
    /// A goal pixel is not finite.
    #[error("goal.image[{mark}]: not a finite pixel")]
    NonFiniteGoal {
        /// Index of the mark.
        mark: usize,
    },
    /// A goal pixel is outside the image of the intrinsics.
    #[error("goal.image[{mark}] = ({x:.1}, {y:.1}) px: outside the {width}x{height} image")]
    GoalOutsideImage {
        /// Index of the mark.
        mark: usize,
        /// The pixel (px).
        x: f64,
        /// The pixel (px).
        y: f64,
        /// The image's width (px).
        width: u32,
        /// The image's height (px).
        height: u32,
    },
    /// The goal's `camera_T_gripper` is not a finite pose.
    #[error("goal.camera_T_gripper: not a finite pose")]
    NonFiniteGoalPose,
    /// A goal of another number of marks than the servo's.
    #[error("the goal has {got} marks, the servo {need}")]
    GoalMarkCount {
        /// Marks in the goal.
        got: usize,
        /// Marks of the servo.
        need: usize,
    },
}

impl<const N: usize> Servo<N> {
    /// A servo of `config` for the marks `marks` (G, m) seen with the controller's `intrinsics`, to `goal`;
    /// an error when the intrinsics, the parameters or the marks are invalid.
    pub fn new(
        config: ServoConfig,
        marks: [Point3; N],
        intrinsics: Intrinsics,
        goal: Goal<N>,
    ) -> Result<Self, ServoError> {
        let intrinsics = CheckedIntrinsics::new(intrinsics).map_err(ServoError::Intrinsics)?;
        config.validate().map_err(|field| ServoError::Config { field })?;
        if let Some(mark) = marks.iter().position(|b| !b.iter().all(|v| v.is_finite())) {
            return Err(ServoError::NonFiniteMark { mark });
        }
        check_goal(&intrinsics, &goal)?;
        Ok(Self { config, marks, intrinsics, goal, budget: config.max_iterations, settle: 1.0 }.with_budget())
    }

    /// The same servo (marks, intrinsics) with `config` and to `goal`: the next phase of a grasp; an error
    /// when the parameters or the goal are invalid (as in [`Servo::new`]).
    pub fn with_goal(&self, config: ServoConfig, goal: Goal<N>) -> Result<Self, ServoError> {
        config.validate().map_err(|field| ServoError::Config { field })?;
        check_goal(&self.intrinsics, &goal)?;
        Ok(Self { config, goal, ..*self }.with_budget())
    }

    /// The same servo with its iteration budget and settling count set for its parameters and goal.
    fn with_budget(self) -> Self {
        let extra = self.noise_bound_frames().map_or(0.0, |m| (BUDGET_BOUND_FACTOR * m).ceil());
        let budget = self.config.max_iterations.saturating_add(extra.min(u32::MAX as f64) as u32);
        Self { budget, settle: 1.0 / self.config.alpha(), ..self }
    }

    /// The bound the noise sets on the frames at the goal for the filtered stop: the frames of averaging
    /// after which the [`STOP_Z`](crate::pose_noise::STOP_Z)-quantiles of the pose's translation and
    /// rotation error norms are the grasp tolerance (`2 finish_std_m`, `2 finish_std_deg`), from one
    /// frame's pose covariance `σ² (ĴᵀĴ)⁻¹` at the goal pose with the controller's intrinsics
    /// ([`crate::pose_noise::frames_for_pose_tolerance`]); `None` without the filtered stop, or where no
    /// Jacobian exists at the goal pose.
    pub fn noise_bound_frames(&self) -> Option<f64> {
        let cfg = &self.config;
        if !cfg.filtered_stop() {
            return None;
        }
        let jac = image_jacobian(&self.intrinsics, &self.goal.camera_T_gripper, &self.marks).ok()?;
        let cov = pose_covariance(&LeastSquares::of_jacobian(&jac, cfg.min_rcond, cfg.damping), cfg.noise_px);
        let (tol_m, tol_rad) = (2.0 * cfg.finish_std_m, 2.0 * cfg.finish_std_deg.to_radians());
        Some(frames_for_pose_tolerance(&cov, tol_m, tol_rad, STOP_Z)).filter(|m| m.is_finite())
    }

    /// The iteration budget of the phase: `max_iterations`, and with the filtered stop also
    /// [`BUDGET_BOUND_FACTOR`] times the frames the noise sets at the goal ([`Self::noise_bound_frames`],
    /// `m ∝ σ²`). The stop needs about `m` frames (the average of the frames is the efficient estimate of
    /// a static pose; the approach's frames count toward them), and the approach without the noise is
    /// within `max_iterations`; so a run still short of the stop after `max_iterations + 2 m` is not
    /// waiting for the noise to average out. A fixed budget would stop every run whose bound exceeds it.
    #[inline]
    pub fn iteration_budget(&self) -> u32 {
        self.budget
    }

    /// [`Self::with_goal`] with the goal's pixels as a slice (a goal read from a file or a message): an
    /// error also when their count is not the servo's `N`.
    pub fn with_goal_pixels(
        &self,
        config: ServoConfig,
        image: &[Point2],
        camera_T_gripper: Pose,
    ) -> Result<Self, ServoError> {
        let image: [Point2; N] =
            image.try_into().map_err(|_| ServoError::GoalMarkCount { got: image.len(), need: N })?;
        self.with_goal(config, Goal { image, camera_T_gripper })
    }

    /// The parameters.
    #[inline]
    pub fn config(&self) -> &ServoConfig {
        &self.config
    }

    /// The marks in the gripper frame G (m).
    #[inline]
    pub fn marks(&self) -> &[Point3; N] {
        &self.marks
    }

    /// The goal.
    #[inline]
    pub fn goal(&self) -> &Goal<N> {
        &self.goal
    }

    /// The controller's intrinsics.
    #[inline]
    pub fn intrinsics(&self) -> &Intrinsics {
        self.intrinsics.get()
    }

    /// The controller's intrinsics as checked once by [`Servo::new`] (what a [`PoseTracker`] takes).
    #[inline]
    pub fn checked_intrinsics(&self) -> &CheckedIntrinsics {
        &self.intrinsics
    }
}

/// A goal's checks: finite pixels inside the image of `k`, a finite pose.
fn check_goal<const N: usize>(k: &Intrinsics, goal: &Goal<N>) -> Result<(), ServoError> {
    for (mark, p) in goal.image.iter().enumerate() {
        if !(p.x.is_finite() && p.y.is_finite()) {
            return Err(ServoError::NonFiniteGoal { mark });
        }
        if k.border_margin(p) < 0.0 {
            let (x, y, width, height) = (p.x, p.y, k.width, k.height);
            return Err(ServoError::GoalOutsideImage { mark, x, y, width, height });
        }
    }
    let pose = &goal.camera_T_gripper;
    if !(pose.translation.vector.iter().chain(pose.rotation.coords.iter()).all(|v| v.is_finite())) {
        return Err(ServoError::NonFiniteGoalPose);
    }
    Ok(())
}

/// Whether the paper's law (not the planned path) serves this step.
fn final_law_now<const N: usize>(cfg: &ServoConfig, state: &ServoState<N>) -> bool {
    cfg.mode != JacobianMode::Planned || state.switched
}

fn rms<const N: usize>(e: &[Vector2<f64>; N]) -> f64 {
    (e.iter().map(|v| v.norm_squared()).sum::<f64>() / N.max(1) as f64).sqrt()
}

/// Image-space errors of the `N` marks (px).
type Errors<const N: usize> = [Vector2<f64>; N];
/// The stacked image Jacobian of the `N` marks.
type Jacobian<const N: usize> = [nalgebra::Matrix2x6<f64>; N];

/// What the tracking stage found in this frame.
struct Tracked<const N: usize> {
    /// `s* − s` of the measured marks (px).
    e_goal: Errors<N>,
    /// The pose tracked in this frame and the previous frame's.
    pose: Pose,
    previous: Pose,
    /// Smallest estimated mark depth (m).
    min_depth: f64,
    /// The phase's first step.
    first: bool,
}

impl<const N: usize> Servo<N> {
    /// The twist of one step for the measured marks `image` (px); updates `state`. The stages: tracking
    /// and the geometric stop tests ([`Self::track_stage`]), the reference the law follows (the planned
    /// path, or `s*` at the scheduled gain), the motion-predicting error filter, the convergence test and
    /// the averaging before stopping ([`Self::finish_stage`]), then the law within the limits.
    ///
    /// ```
    /// use geometry::{Intrinsics, Point3, Pose};
    /// use servo::{Goal, ParaperspectiveTracker, Servo, ServoConfig, ServoState, Status, project_marks};
    ///
    /// let k = Intrinsics::new(800.0, 800.0, 320.0, 240.0, 640, 480);
    /// // Four marks on the gripper (G, m), not coplanar; the goal: G 0.5 m in front of the camera.
    /// let marks = [
    ///     Point3::new(0.03, 0.0, 0.0),
    ///     Point3::new(0.0, 0.03, 0.0),
    ///     Point3::new(-0.03, 0.0, 0.01),
    ///     Point3::new(0.0, -0.03, 0.02),
    /// ];
    /// let goal_pose = Pose::translation(0.0, 0.0, 0.5);
    /// let goal = Goal { image: project_marks(&k, &goal_pose, &marks).unwrap(), camera_T_gripper: goal_pose };
    /// let servo = Servo::new(ServoConfig::default(), marks, k, goal).unwrap();
    ///
    /// // The gripper 2 cm to the right of the goal (camera x): one step of T = g Ĵ⁺ (s* − s).
    /// let now = Pose::translation(0.02, 0.0, 0.5);
    /// let image = project_marks(&k, &now, &marks).unwrap();
    /// let mut state = ServoState::new(now);
    /// let out = servo.step(&mut state, &image, &mut ParaperspectiveTracker::default());
    /// assert_eq!(out.status, Status::Running);
    /// // G is aligned with the camera here, so the body twist moves it back along −x.
    /// assert!(out.twist.linear.x < 0.0 && out.twist.linear.x.abs() > 10.0 * out.twist.linear.y.abs());
    /// assert_eq!(state.iteration, 1);
    /// ```
    pub fn step<P: PoseTracker<N>>(
        &self,
        state: &mut ServoState<N>,
        image: &[Point2; N],
        tracker: &mut P,
    ) -> StepOutput {
        #[cfg(target_arch = "x86_64")]
        if geometry::simd::avx2_fma() {
            // SAFETY: the CPU has AVX2 (checked just above).
            return unsafe { step_avx2(self, state, image, tracker) };
        }
        self.step_inline(state, image, tracker)
    }

    /// [`Self::step`]'s body, inlined into both builds (its stages too, down to the kernels: what is not
    /// inlined is compiled for the baseline only).
    #[inline(always)]
    fn step_inline<P: PoseTracker<N>>(
        &self,
        state: &mut ServoState<N>,
        image: &[Point2; N],
        tracker: &mut P,
    ) -> StepOutput {
        let cfg = &self.config;
        let mut out = self.blank_output(state);
        let t = match self.track_stage(state, image, tracker, &mut out) {
            Ok(t) => t,
            Err(r) => return self.stop(out, state, r),
        };
        // In the finishing phase the Jacobian is built at the previous frame's pose (see `finish_stage`).
        let finishing_already = state.finish_steps > 0 && final_law_now(cfg, state);
        let at = if finishing_already { &t.previous } else { &t.pose };
        let mut jac = [nalgebra::Matrix2x6::zeros(); N];
        if self.mode_jacobian(state, at, &mut jac).is_none() {
            return self.stop(out, state, StopReason::DepthTooSmall { depth_m: t.min_depth });
        }
        let factor = LeastSquares::of_jacobian(&jac, cfg.min_rcond, cfg.damping);
        let planned = cfg.mode == JacobianMode::Planned && !state.switched;
        if !planned && cfg.filtered_stop() {
            self.kalman_law(state, &t, &jac, &factor, &mut out);
            return out;
        }
        let (desired, e_ref) = if planned {
            match self.planned_reference(state, &t, image, &mut out) {
                Ok(r) => r,
                Err(r) => return self.stop(out, state, r),
            }
        } else {
            self.law_reference(state, &t, &jac, &factor, &mut out)
        };
        let final_law = final_law_now(cfg, state);
        if final_law && cfg.filtered_stop() {
            // The planned path ended in this step: the paper's law on the filtered error from now on.
            self.kalman_law(state, &t, &jac, &factor, &mut out);
            return out;
        }
        let filtered = self.filter_stage(state, &e_ref, &jac, t.first, &mut out);
        let settled = state.iteration as f64 >= self.settle;
        if final_law && settled {
            out.projected_px = projected_rms(&jac, &factor, &state.filtered);
        }
        let (mut desired, mut jac, mut factor) = (desired, jac, factor);
        let testable = final_law && settled;
        if self.finish_stage(state, &t, &mut desired, &mut jac, &mut factor, testable, &mut out) {
            self.converged(state, &mut out);
            return out;
        }
        if let Some(r) = self.growth_or_budget(state, filtered) {
            return self.stop(out, state, r);
        }
        let raw = factor.solve(&transpose_times(&jac, &desired));
        out.solver = factor.solver();
        self.command(state, raw, final_law, &mut out);
        out
    }

    /// The paper's law on the filtered error (the filtered stop; the noise is removed by the filter, not by
    /// a low gain), with one solve per step: `x = Ĵ⁺ ē` gives the projected error the gain and the
    /// convergence test look at (`‖P ē‖² = xᵀ Ĵᵀē`), the correction still to make of the stop test, and the
    /// law itself, `T = g x`.
    #[inline(always)]
    fn kalman_law(
        &self,
        state: &mut ServoState<N>,
        t: &Tracked<N>,
        jac: &Jacobian<N>,
        factor: &LeastSquares,
        out: &mut StepOutput,
    ) {
        let cfg = &self.config;
        let filtered = Self::kalman_stage(cfg, state, t, jac, out);
        let jte = transpose_times(jac, &state.filtered);
        let x = factor.solve(&jte);
        let projected = (x.dot(&jte).max(0.0) / N as f64).sqrt();
        out.gain = cfg.gain.at(projected);
        out.solver = factor.solver();
        if state.iteration as f64 >= self.settle {
            out.projected_px = projected;
            let std_rad = cfg.finish_std_deg.to_radians();
            if error_filter::pose_known(factor, state.filter_var, &x, cfg.finish_std_m, std_rad) {
                return self.converged(state, out);
            }
        }
        if let Some(r) = self.growth_or_budget(state, filtered) {
            return self.stop_in_place(out, state, r);
        }
        self.command(state, x * out.gain, true, out);
    }

    /// Converged: the next period of the deceleration to rest.
    fn converged(&self, state: &mut ServoState<N>, out: &mut StepOutput) {
        let cfg = &self.config;
        state.twist = decelerate_to_rest(&state.twist, &cfg.limits, cfg.period_s);
        out.twist = Twist::from_vector(&state.twist);
        out.status = Status::Converged;
        state.iteration += 1;
    }

    /// The growth test on the filtered RMS error (px) and the iteration budget.
    fn growth_or_budget(&self, state: &ServoState<N>, filtered: f64) -> Option<StopReason> {
        let cfg = &self.config;
        if filtered > cfg.growth_factor * state.best_px + cfg.growth_margin_px {
            return Some(StopReason::ErrorGrowing { error_px: filtered, best_px: state.best_px });
        }
        (state.iteration >= self.budget).then_some(StopReason::IterationBudget)
    }

    /// The output before anything is known.
    fn blank_output(&self, state: &ServoState<N>) -> StepOutput {
        StepOutput {
            twist: Twist::default(),
            status: Status::Running,
            error_px: f64::NAN,
            filtered_px: f64::NAN,
            projected_px: f64::NAN,
            gain: 0.0,
            solver: Solver::Cholesky,
            camera_T_gripper: state.camera_T_gripper,
            min_depth_m: f64::NAN,
            tau: if self.config.mode == JacobianMode::Planned { state.tau } else { 1.0 },
        }
    }

    /// Stopped: the twist is the next period of the stop, within the acceleration limits (zero from a
    /// twist within one period's deceleration).
    fn stop(&self, mut out: StepOutput, state: &mut ServoState<N>, reason: StopReason) -> StepOutput {
        self.stop_in_place(&mut out, state, reason);
        out
    }

    /// [`Self::stop`] on an output in place.
    fn stop_in_place(&self, out: &mut StepOutput, state: &mut ServoState<N>, reason: StopReason) {
        let cfg = &self.config;
        out.status = Status::Stopped(reason);
        state.twist = decelerate_to_rest(&state.twist, &cfg.limits, cfg.period_s);
        out.twist = Twist::from_vector(&state.twist);
    }

    /// The measurement checks, the pose tracked warm from the previous one, and the depth and retreat
    /// tests.
    #[inline(always)]
    fn track_stage<P: PoseTracker<N>>(
        &self,
        state: &mut ServoState<N>,
        image: &[Point2; N],
        tracker: &mut P,
        out: &mut StepOutput,
    ) -> Result<Tracked<N>, StopReason> {
        let (cfg, k) = (&self.config, &self.intrinsics);
        if !all_finite(image.iter().flat_map(|p| [p.x, p.y])) {
            return Err(StopReason::BadMeasurement);
        }
        let e_goal: Errors<N> = std::array::from_fn(|j| self.goal.image[j] - image[j]);
        out.error_px = rms(&e_goal);
        if let Some(mark) = image.iter().position(|p| k.border_margin(p) < cfg.border_margin_px) {
            return Err(StopReason::MarkLeftImage { mark });
        }
        let previous = state.camera_T_gripper;
        let pose = match tracker.track(k, &self.marks, image, &previous) {
            Ok(p) => p,
            Err(TrackError::Projection(_)) => return Err(StopReason::DepthTooSmall { depth_m: 0.0 }),
            Err(_) => return Err(StopReason::PoseLost),
        };
        // Kept a unit quaternion: the pose is the next frame's warm start, and a norm error fed back frame
        // after frame scales the model, which a tracker absorbs in depth (a drift to a false retreat).
        let n2 = pose.rotation.quaternion().norm_squared();
        let pose = if (n2 - 1.0).abs() <= 4.0 * f64::EPSILON {
            pose
        } else {
            Pose::from_parts(
                pose.translation,
                nalgebra::UnitQuaternion::new_normalize(*pose.rotation.quaternion()),
            )
        };
        state.camera_T_gripper = pose;
        out.camera_T_gripper = pose;
        let (min_depth, depth) = self.depths(&pose);
        out.min_depth_m = min_depth;
        if min_depth < cfg.min_depth_m {
            return Err(StopReason::DepthTooSmall { depth_m: min_depth });
        }
        let first = state.iteration == 0;
        if first {
            state.initial = Some(pose);
            state.start_depth_m = depth;
        }
        // A retreat is a move away from the camera beyond the farther of the start and the goal: a goal
        // farther than the start is no runaway, and depths estimated with a wrong focal length (a K recovered
        // from a poorly constrained alignment) are all scaled alike, the goal's included.
        // (The goal's depth only matters beyond the start's: the test passes without it otherwise.)
        if depth - state.start_depth_m > cfg.max_retreat_m {
            let goal_depth = self.depths(&self.goal.camera_T_gripper).1;
            let reference_depth = if goal_depth.is_finite() {
                state.start_depth_m.max(goal_depth)
            } else {
                state.start_depth_m
            };
            if depth - reference_depth > cfg.max_retreat_m {
                return Err(StopReason::Retreat { retreat_m: depth - reference_depth });
            }
        }
        Ok(Tracked { e_goal, pose, previous, min_depth, first })
    }

    /// The smallest depth of the marks and the depth of their centroid at `camera_T_gripper` (m).
    fn depths(&self, camera_T_gripper: &Pose) -> (f64, f64) {
        // Only the depths: the third row of the rotation matrix.
        let [w, x, y, z] = {
            let q = camera_T_gripper.rotation.quaternion();
            [q.w, q.i, q.j, q.k]
        };
        let row = [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)];
        let tz = camera_T_gripper.translation.vector.z;
        let mut min_depth = f64::INFINITY;
        let mut sum = 0.0;
        for m in &self.marks {
            let d = row[0] * m.x + row[1] * m.y + row[2] * m.z + tz;
            min_depth = min_depth.min(d);
            sum += d;
        }
        (min_depth, sum / N as f64)
    }

    /// The mode's Jacobian with the tracked pose at `at`, written into `jac` (`None` for a mark at or
    /// behind the camera).
    #[inline(always)]
    fn mode_jacobian(&self, state: &ServoState<N>, at: &Pose, jac: &mut Jacobian<N>) -> Option<()> {
        let goal = self.goal.camera_T_gripper;
        let (a, b) = match self.config.mode {
            JacobianMode::Current | JacobianMode::Planned => (*at, None),
            JacobianMode::Desired => (goal, None),
            JacobianMode::Initial => (state.initial.unwrap_or(*at), None),
            JacobianMode::Mean => (*at, Some(goal)),
        };
        image_jacobian_into(&self.intrinsics, &a, &self.marks, jac).ok()?;
        if let Some(b) = b {
            let jb = image_jacobian(&self.intrinsics, &b, &self.marks).ok()?;
            for j in 0..N {
                jac[j] = (jac[j] + jb[j]) * 0.5;
            }
        }
        Some(())
    }

    /// Planned mode: the law's input (feed-forward of the reference's image motion plus feedback on the
    /// tracking error) and the tracking error, the path advanced while the marks keep up with it.
    fn planned_reference(
        &self,
        state: &mut ServoState<N>,
        t: &Tracked<N>,
        image: &[Point2; N],
        out: &mut StepOutput,
    ) -> Result<(Errors<N>, Errors<N>), StopReason> {
        let (cfg, k) = (&self.config, &self.intrinsics);
        let dt = cfg.period_s;
        let path = *state
            .path
            .get_or_insert_with(|| PosePath::new(&t.pose, &self.goal.camera_T_gripper, &self.marks));
        // The path is timed by the smoothstep τ = 3σ² − 2σ³ of a time parameter σ: zero speed at both
        // ends, peak speed 1.5 L/T and peak acceleration 6 L/T², both kept within `f ×` the limits.
        let duration = path.duration_s(&cfg.limits, cfg.path_speed_fraction);
        let dsigma = (dt / duration.max(dt)).min(1.0);
        let behind = StopReason::DepthTooSmall { depth_m: t.min_depth };
        let s_old = project_marks(k, &path.at(smoothstep(state.tau)), &self.marks).map_err(|_| behind)?;
        let lag: Errors<N> = std::array::from_fn(|j| s_old[j] - image[j]);
        let tau_old = state.tau;
        if rms(&lag) < cfg.path_lag_px + 3.0 * cfg.noise_px {
            state.tau = (state.tau + dsigma).min(1.0);
        }
        let s_new = project_marks(k, &path.at(smoothstep(state.tau)), &self.marks).map_err(|_| behind)?;
        out.tau = state.tau;
        let moved = state.tau > tau_old;
        let v: Errors<N> = std::array::from_fn(|j| {
            let ff = if moved { (s_new[j] - s_old[j]) / dt } else { Vector2::zeros() };
            ff + (s_old[j] - image[j]) * cfg.path_gain
        });
        let e_track: Errors<N> = std::array::from_fn(|j| s_new[j] - image[j]);
        if state.tau >= 1.0 && rms(&e_track) < cfg.path_lag_px {
            state.switched = true;
            state.best_px = f64::INFINITY;
            state.filtered = t.e_goal;
        }
        out.gain = cfg.path_gain;
        Ok((v, e_track))
    }

    /// The paper's law: `g (s* − s)` and `s* − s`. The gain follows the filtered error (the raw one never
    /// falls below the noise), projected onto the range of Ĵ (an inconsistent goal image's residual, which
    /// no motion removes, would keep the gain high and pass the noise through); without noise there is
    /// nothing to average out and the far gain is kept.
    fn law_reference(
        &self,
        state: &ServoState<N>,
        t: &Tracked<N>,
        jac: &Jacobian<N>,
        factor: &LeastSquares,
        out: &mut StepOutput,
    ) -> (Errors<N>, Errors<N>) {
        let cfg = &self.config;
        let g = if cfg.noise_px <= 0.0 {
            cfg.gain.far
        } else if t.first {
            cfg.gain.at(out.error_px)
        } else {
            cfg.gain.at(projected_rms(jac, factor, &state.filtered))
        };
        out.gain = g;
        (std::array::from_fn(|j| t.e_goal[j] * g), t.e_goal)
    }

    /// The error filter: under the paper's law it first predicts the error's change under the last
    /// command, `ė = −Ĵ T` (the marks move by `Ĵ T dt` in a period), then blends the measurement in: it
    /// averages the noise over frames without lagging the motion, so the convergence test need not wait
    /// for a slow average to forget the approach. Returns the filtered RMS error (px).
    fn filter_stage(
        &self,
        state: &mut ServoState<N>,
        e_ref: &Errors<N>,
        jac: &Jacobian<N>,
        first: bool,
        out: &mut StepOutput,
    ) -> f64 {
        let cfg = &self.config;
        let alpha = cfg.alpha();
        if first {
            state.filtered = *e_ref;
        } else {
            let predict = final_law_now(cfg, state);
            for j in 0..N {
                if predict {
                    state.filtered[j] -= jac[j] * state.twist * cfg.period_s;
                }
                state.filtered[j] += (e_ref[j] - state.filtered[j]) * alpha;
            }
        }
        let filtered = rms(&state.filtered);
        out.filtered_px = filtered;
        state.best_px = state.best_px.min(filtered);
        filtered
    }

    /// The filtered stop's filter ([`crate::error_filter::predict_update`]) on `s* − s`, the motion
    /// predicted from the last command; it needs only the configuration `cfg`. Returns the filtered RMS error
    /// (px).
    #[inline(always)]
    fn kalman_stage(
        cfg: &ServoConfig,
        state: &mut ServoState<N>,
        t: &Tracked<N>,
        jac: &Jacobian<N>,
        out: &mut StepOutput,
    ) -> f64 {
        let (twist, dt) = (state.twist, cfg.period_s);
        let (sigma, eps) = (cfg.noise_px, cfg.filter_motion_error);
        error_filter::predict_update(
            &mut state.filtered,
            &mut state.filter_var,
            &t.e_goal,
            jac,
            &twist,
            dt,
            sigma,
            eps,
        );
        let filtered = rms(&state.filtered);
        out.filtered_px = filtered;
        state.best_px = state.best_px.min(filtered);
        filtered
    }

    /// The filtered pose (the filtered stop's; `camera_T_gripper` maps G into C): the tracked pose of
    /// `state` moved so that its marks' image is the filtered one, `s* − ē`, by one Gauss–Newton step
    /// `δ = Ĵ⁺ ((s* − ē) − π(P))`. The tracked pose itself before the filter has started (the planned
    /// path, no noise, a fresh phase).
    pub fn filtered_pose(&self, state: &ServoState<N>) -> Pose {
        self.filtered_pose_with_std(state).0
    }

    /// [`Self::filtered_pose`] with the RMS errors its pixel noise leaves, `(√tr Σ_tt, √tr Σ_rr)` (m, rad;
    /// G's body twist), `Σ = v (ĴᵀĴ)⁻¹` ([`crate::pose_noise::pose_covariance`]) with `v` the filter's
    /// variance `P` once it runs, one frame's `σ²` before. A point `g` of G is then off by
    /// `√tr Σ_tt + ‖g‖ √tr Σ_rr` RMS at most. Zero without noise; infinite when no Jacobian exists.
    pub fn filtered_pose_with_std(&self, state: &ServoState<N>) -> (Pose, PoseStd) {
        let cfg = &self.config;
        let pose = state.camera_T_gripper;
        let filtering = cfg.filtered_stop() && final_law_now(cfg, state) && state.filter_var > 0.0;
        let var = if filtering { state.filter_var } else { cfg.noise_px * cfg.noise_px };
        let (Ok(s), Ok(jac)) = (
            project_marks(&self.intrinsics, &pose, &self.marks),
            image_jacobian(&self.intrinsics, &pose, &self.marks),
        ) else {
            return (pose, PoseStd { translation_m: f64::INFINITY, rotation_rad: f64::INFINITY });
        };
        let factor = LeastSquares::of_jacobian(&jac, cfg.min_rcond, cfg.damping);
        let cov = pose_covariance(&factor, 1.0);
        let tr = |o: usize| (0..3).map(|i| cov[(o + i, o + i)]).sum::<f64>().max(0.0) * var;
        let std = PoseStd { translation_m: tr(0).sqrt(), rotation_rad: tr(3).sqrt() };
        if !filtering {
            return (pose, std);
        }
        let v: Errors<N> = std::array::from_fn(|j| self.goal.image[j] - state.filtered[j] - s[j]);
        let delta = error_filter::correction(&jac, &factor, &v);
        (pose * geometry::se3::exp(&delta), std)
    }

    /// The convergence test and the averaging before stopping (`true`: converged; the law's input, its
    /// Jacobian and factorization are replaced while averaging). The test looks at the part of the filtered
    /// error the law can remove: its projection onto the range of Ĵ, `‖P ē‖² = (Ĵᵀē)ᵀ (ĴᵀĴ)⁻¹ Ĵᵀē` (an
    /// inconsistent goal image, an estimated s*, leaves a residual in the left null space of Ĵ that no motion
    /// removes). Once it passes the per-step gain falls as 1/(c + k), so that the pose reached is the
    /// average over all the frames since, until the noise left is below `finish_px` (see
    /// `ServoConfig::finish_px`). The averaging goes on while the filtered error stays within 3 thresholds
    /// of its smallest value since the averaging began; the projected error is not asked again: with an
    /// inconsistent goal image its residual, seen through each frame's noisy Jacobian, leaks into the
    /// projection by a few per cent and would end the averaging at random.
    #[allow(clippy::too_many_arguments)]
    fn finish_stage(
        &self,
        state: &mut ServoState<N>,
        t: &Tracked<N>,
        desired: &mut Errors<N>,
        jac: &mut Jacobian<N>,
        factor: &mut LeastSquares,
        testable: bool,
        out: &mut StepOutput,
    ) -> bool {
        let cfg = &self.config;
        let threshold = cfg.convergence_threshold_px(N);
        let filtered = out.filtered_px;
        let finishing = testable
            && (out.projected_px <= threshold
                || (state.finish_steps > 0 && filtered <= state.best_px + 3.0 * threshold));
        if !finishing {
            state.finish_steps = 0;
            return false;
        }
        if state.finish_steps == 0 {
            state.best_px = filtered;
        }
        let mut needed = cfg.finish_frames(N);
        if cfg.finish_std_m > 0.0 && cfg.finish_std_deg > 0.0 {
            let cov = pose_covariance(factor, cfg.noise_px);
            needed = needed.min(frames_for_pose_std(&cov, cfg.finish_std_m, cfg.finish_std_deg.to_radians()));
        }
        if cfg.finish_averaged_frames(state.finish_steps) >= needed {
            return true;
        }
        let g = 1.0 / ((cfg.finish_offset() + state.finish_steps as f64) * cfg.period_s);
        out.gain = g;
        *desired = std::array::from_fn(|j| t.e_goal[j] * g);
        // The Jacobian at the previous frame's tracked pose: the one tracked from this frame's pixels is
        // correlated with this frame's noise, and `E[Ĵ⁺(n) n] ≠ 0` biases the average (0.06 px, 0.4 mm
        // along the optical axis on the coplanar square, whose tracked pose is the noisiest); the
        // previous frame's noise is independent of this frame's. (Not the goal pose's Jacobian: an
        // estimated goal image can give a wrong goal pose, the tracked one stays right.)
        let tracked = matches!(cfg.mode, JacobianMode::Current | JacobianMode::Planned | JacobianMode::Mean);
        let first_finish = state.finish_steps == 0;
        state.finish_steps += 1;
        let mut jp = [nalgebra::Matrix2x6::zeros(); N];
        // (`jac` is kept when the previous pose's Jacobian cannot be formed.)
        if first_finish && tracked && self.mode_jacobian(state, &t.previous, &mut jp).is_some() {
            *factor = LeastSquares::of_jacobian(&jp, cfg.min_rcond, cfg.damping);
            *jac = jp;
        }
        false
    }

    /// The law's twist `raw` (`Ĵ⁺` of the law's input, G), braked (the paper's law) and kept within the
    /// limits; updates the state.
    #[inline(always)]
    fn command(&self, state: &mut ServoState<N>, raw: Vec6, final_law: bool, out: &mut StepOutput) {
        let cfg = &self.config;
        let mut t = raw;
        if final_law && cfg.braking > 0.0 {
            let b = braking_scale(&t, out.gain, &cfg.limits, cfg.braking);
            t *= b;
            out.gain *= b;
        }
        let t = cfg.limits.apply(&t, &state.twist, cfg.period_s);
        state.twist = t;
        state.iteration += 1;
        out.twist = Twist::from_vector(&t);
    }
}

/// [`Servo::step`] built for AVX2 without FMA: the VEX forms (three operands, no register copies) and wider
/// lanes for the same floating-point operations in the same order, so the same bits as the baseline build
/// (tested); 8.6% fewer instructions a step (docs/servo.md, "The step built for AVX2").
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn step_avx2<const N: usize, P: PoseTracker<N>>(
    servo: &Servo<N>,
    state: &mut ServoState<N>,
    image: &[Point2; N],
    tracker: &mut P,
) -> StepOutput {
    servo.step_inline(state, image, tracker)
}

/// The RMS over the marks of `e` projected onto the range of `Ĵ` (px).
fn projected_rms<const N: usize>(jac: &Jacobian<N>, factor: &LeastSquares, e: &Errors<N>) -> f64 {
    let jte = transpose_times(jac, e);
    (factor.solve(&jte).dot(&jte).max(0.0) / N as f64).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tracking::ParaperspectiveTracker;
    use rand::{RngExt, SeedableRng};
    use testkit::servo_frame::{StepFrame, step_frame};

    /// The dispatched step (the AVX2 build on a CPU that has it) and the baseline build give the same output
    /// and state, bit for bit (compared as printed: every float's shortest round-trip form), over whole noisy
    /// closed loops in every mode: the planned path, the filtered stop, the finishing phase.
    #[test]
    fn the_avx2_build_steps_bit_for_bit_as_the_baseline_build() {
        let StepFrame { intrinsics, marks, camera_T_goal, goal_image, previous, .. } = step_frame();
        let goal = Goal { image: goal_image, camera_T_gripper: camera_T_goal };
        let (mut stops, mut finished) = (Vec::new(), false);
        let modes = JacobianMode::ALL.into_iter().zip([0.0, 1.5].into_iter().cycle());
        // The filtered stop, and the averaging before stopping (`finish_std_m = 0`).
        for ((mode, skew), finish_std_m) in modes.flat_map(|m| [(m, 5e-4), (m, 0.0)]) {
            let k = Intrinsics { skew, ..intrinsics };
            let config = ServoConfig { mode, noise_px: 0.5, finish_std_m, ..Default::default() };
            let servo = Servo::new(config, marks, k, goal).unwrap();
            let (mut a, mut b) = (ServoState::new(previous), ServoState::new(previous));
            let (mut ta, mut tb) = (ParaperspectiveTracker::default(), ParaperspectiveTracker::default());
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
            let mut pose = previous;
            for step in 0..3000 {
                let image = project_marks(&k, &pose, &marks)
                    .unwrap()
                    .map(|p| p + Vector2::new(rng.random_range(-0.5..0.5), rng.random_range(-0.5..0.5)));
                let out = servo.step(&mut a, &image, &mut ta);
                let baseline = servo.step_inline(&mut b, &image, &mut tb);
                assert_eq!(format!("{out:?}"), format!("{baseline:?}"), "{mode:?}, step {step}");
                assert_eq!(format!("{a:?}"), format!("{b:?}"), "{mode:?}, state after step {step}");
                finished |= a.finish_steps > 0;
                if out.status != Status::Running {
                    stops.push(out.status);
                    break;
                }
                pose = out.twist.integrate(&pose, servo.config().period_s);
            }
        }
        // The loops reached their ends, the finishing phase among them.
        assert_eq!(stops.len(), 2 * JacobianMode::ALL.len(), "{stops:?}");
        assert!(finished && stops.contains(&Status::Converged), "{stops:?}");
    }
}

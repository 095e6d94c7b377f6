//! The run's report (`report.json`) and its per-iteration trace (CSV).

use std::fmt::Write;

/// The true final gripper pose against the planned grasp.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GraspError {
    /// Distance between the gripper origins (mm).
    pub translation_mm: f64,
    /// Rotation angle between the gripper frames (deg).
    pub rotation_deg: f64,
    /// Absolute component of the translation error along the camera's optical axis (mm).
    pub depth_mm: f64,
}

/// Wall-clock timings (microseconds).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Timings {
    /// The whole simulated run, set-up included.
    pub total: f64,
    /// Median of one servo step (pose tracking, Jacobian, control law).
    pub servo_step_median: f64,
    /// Slowest servo step.
    pub servo_step_max: f64,
    /// The from-scratch pose estimates (start and goals).
    pub pose_initialization: f64,
    /// Rendered observations' timings (every one `null` with ideal observations).
    #[serde(flatten)]
    pub rendered: RenderedTimings,
}

/// Wall-clock timings of rendered observations (microseconds; `None`, written `null`, with ideal ones).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RenderedTimings {
    /// Median time to render one camera frame.
    pub render_median: Option<f64>,
    /// Median time to track the marks in one frame.
    pub marks_median: Option<f64>,
    /// Slowest mark tracking of one frame.
    pub marks_max: Option<f64>,
    /// Whole-image detection, selection and labelling of the first frame (and of any re-labelling).
    pub marks_detection: Option<f64>,
}

/// `report.json`: its keys, in this order.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Report {
    /// Both servo phases (pre-grasp, grasp) converged and the fingers closed.
    pub converged: bool,
    /// `"converged"`, or why the run stopped (a servo reason, `joint_limit`, `mark_behind_camera`).
    pub stop_reason: String,
    /// Servo iterations over both phases (frames with a measurement).
    pub iterations: u32,
    /// RMS over the marks of their true image positions against `s*` of the last phase (px).
    pub final_image_error_px: f64,
    /// RMS of the last measured marks against `s*` (px).
    pub final_measured_error_px: f64,
    /// RMS of `s*` against the true projection of the marks at the planned grasp (px).
    pub goal_error_px: f64,
    /// The true final gripper pose against the planned grasp.
    pub grasp_error: GraspError,
    /// Largest change of the marks' centroid depth (camera frame) from the start (m).
    pub largest_depth_change_m: f64,
    /// Closest approach of a true mark to the image border (px; negative: outside).
    pub min_margin_to_image_border_px: f64,
    /// Collision events (a finger or the palm entering the object or the table).
    pub collisions: u32,
    /// Where the measured marks came from: `"rendered"` or `"ideal"`.
    pub observations: String,
    /// Rendered observations: frames in which at least one mark was not found (lost or hidden).
    pub frames_with_lost_mark: u32,
    /// Largest distance of a measured mark from its true projection over the run (px; a diagnostic from
    /// the ground truth, not used by the loop; a mark taking another's place shows as tens of pixels).
    pub max_mark_error_px: f64,
    /// Timings.
    pub timings_us: Timings,
    /// The grasp that was servoed to, and how the fingers closed.
    pub grasp: GraspReport,
    /// The simulated hand-eye calibration behind the controller's marks (`run --calibrate`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibration: Option<crate::world::CalibrationSummary>,
    /// The object localization behind `s*` (`grasp.goal_source = "localization"`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub localization: Option<LocalizationReport>,
    /// The intrinsics estimated from the approach's frames and the goal recomputed with them
    /// (`grasp.intrinsics_from_approach`, with the goal from the localization).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub approach_intrinsics: Option<crate::approach::ApproachReport>,
    /// The scenario's name.
    #[serde(default)]
    pub scenario: String,
    /// The Jacobian mode the servo ran (`current`, `desired`, `initial`, `mean` or `planned`).
    #[serde(default)]
    pub jacobian_mode: String,
    /// The seeds of the run's random draws.
    #[serde(default)]
    pub seeds: Seeds,
    /// Angle of the start's rotation relative to the pre-grasp, as drawn (deg).
    #[serde(default)]
    pub start_rotation_deg: f64,
    /// Robot time to grasp (s): control periods commanded from the first frame until the servo
    /// converged at the grasp (or stopped), times the period; the fingers' closing is not counted.
    #[serde(default)]
    pub robot_time_s: f64,
    /// The version of the tool that wrote the report.
    #[serde(default)]
    pub tool_version: String,
}

/// The seeds of a run.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Seeds {
    /// The camera's (pixel noise, dropped frames, goal noise).
    pub camera: u64,
    /// The random start's (`start.random_seed`).
    pub start: u64,
}

/// One frame (reports written before the fusion of frames).
fn one_frame() -> usize {
    1
}

/// What the localization of the object in the first frames found.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LocalizationReport {
    /// Frames of the static object fused before the localization (`grasp.localization_frames`).
    #[serde(default = "one_frame")]
    pub frames: usize,
    /// Whether the fused image's localization was refused (the first frame's was used: `frames` is 1).
    #[serde(default)]
    pub fused_refused: bool,
    /// Model vertices matched to image junctions.
    pub vertex_matches: usize,
    /// Model edges matched to image segments.
    pub line_matches: usize,
    /// RMS of the matched junctions against their images through `M` (px).
    pub inlier_rms_px: f64,
    /// RMS distance of the matched segments' ends to their edges' images through `M` (px).
    pub line_rms_px: f64,
    /// Share of the visible wire frame on image edges.
    pub gradient_support: Option<f64>,
    /// Rotation error of the camera guess the localization started from (deg).
    pub guess_error_deg: f64,
    /// Translation error of that guess (mm).
    pub guess_error_mm: f64,
    /// Time of the localization, rendering included (ms).
    pub ms: f64,
    /// Predicted RMS error of the grasp's goal image from the localization's covariance (px; the
    /// counterpart of `goal_error_px`), when the final fit to every edge pixel was made.
    #[serde(default)]
    pub predicted_goal_error_px: Option<f64>,
    /// The covariance behind it, per grasp mark (px², the 2×2 blocks of `s*`'s covariance, rows `(u, v)`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub goal_covariance_px2: Option<crate::approach::MarkCovariances>,
    /// Beside it, the localized grasp goal image minus the true one, per mark (px, `(u, v)`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub goal_error_per_mark_px: Option<[[f64; 2]; 4]>,
}

/// The grasp of a run.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GraspReport {
    /// `"planned"` or `"fixed"`.
    pub source: String,
    /// `D = object_T_gripper` (4x4, rows, m).
    pub object_T_gripper: [[f64; 4]; 4],
    /// The planner's Ferrari–Canny ε (planned grasps).
    pub epsilon: Option<f64>,
    /// The planner's score (planned grasps).
    pub score: Option<f64>,
    /// The planned distance between the pads at the grasp (mm; planned grasps).
    pub planned_opening_mm: Option<f64>,
    /// The distance between the pads where the closing fingers touched the object (mm), when they closed.
    pub closed_opening_mm: Option<f64>,
    /// Whether the grasp holds at the pose actually reached (`planning::check_reached_grasp`), when the
    /// fingers closed.
    pub reached: Option<GraspHold>,
}

/// The grasp at the pose reached after servoing: do the contact normals stay inside the friction cones?
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GraspHold {
    /// Both pads on the object, the opening within the jaw range, both normals inside their cones and
    /// force closure.
    pub holds: bool,
    /// Why not (`pad_misses_object`, `jaw_range`, `friction_cone`, `no_force_closure`); `None` when it holds.
    pub failure: Option<String>,
    /// Ferrari–Canny ε at the reached pose (0 when it does not hold).
    pub epsilon: f64,
    /// ε at the planned pose.
    pub planned_epsilon: f64,
    /// Half-angle of the friction cones, `atan μ` (deg).
    pub cone_half_angle_deg: f64,
    /// Per contact: angle between the face's inward normal and the squeeze direction (deg).
    pub normal_angles_deg: Vec<f64>,
    /// Per contact: cone half-angle minus normal angle (deg; negative outside the cone).
    pub cone_margins_deg: Vec<f64>,
    /// Per contact: the share of the pad's area on its face.
    pub pad_coverage: Vec<f64>,
}

impl From<&planning::ReachedGrasp> for GraspHold {
    fn from(r: &planning::ReachedGrasp) -> Self {
        let deg = |angle: fn(&planning::ReachedContact) -> f64| {
            r.contacts.iter().map(|c| angle(c).to_degrees()).collect()
        };
        Self {
            holds: r.holds,
            failure: r.failure.map(str::to_string),
            epsilon: r.epsilon,
            planned_epsilon: r.planned_epsilon,
            cone_half_angle_deg: r.cone_half_angle.to_degrees(),
            normal_angles_deg: deg(|c| c.normal_angle),
            cone_margins_deg: deg(|c| c.cone_margin),
            pad_coverage: r.contacts.iter().map(|c| c.pad_coverage).collect(),
        }
    }
}

/// One row of the per-iteration trace.
#[derive(Debug, Clone, PartialEq)]
pub struct TraceRow {
    /// 1 = pre-grasp, 2 = grasp.
    pub phase: u8,
    /// Control period index since the start.
    pub tick: u32,
    /// Whether the frame was dropped.
    pub dropped: bool,
    /// Planned mode: the path parameter.
    pub tau: f64,
    /// Measured marks (px; NaN when dropped).
    pub s: [[f64; 2]; 4],
    /// True marks (px).
    pub s_true: [[f64; 2]; 4],
    /// Goal image (px).
    pub s_goal: [[f64; 2]; 4],
    /// RMS of the true marks against `s*` (px).
    pub error_px: f64,
    /// The twist applied to the arm in this period (G; m/s, rad/s).
    pub twist: [f64; 6],
    /// Joint angles after the period (rad).
    pub joints: [f64; 6],
    /// Deepest penetration of a finger or the palm into the object or the table (mm).
    pub penetration_mm: f64,
}

/// The trace as CSV text with a header line.
pub fn trace_csv(rows: &[TraceRow], period_s: f64) -> String {
    let mut out = String::with_capacity(rows.len() * 400 + 400);
    out.push_str("phase,tick,time_s,dropped,tau");
    for name in ["s", "s_true", "s_goal"] {
        for j in 0..4 {
            let _ = write!(out, ",{name}_u{j},{name}_v{j}");
        }
    }
    out.push_str(",error_px,vx,vy,vz,wx,wy,wz,q0,q1,q2,q3,q4,q5,penetration_mm\n");
    for r in rows {
        let _ = write!(
            out,
            "{},{},{:.3},{},{:.5}",
            r.phase,
            r.tick,
            r.tick as f64 * period_s,
            r.dropped as u8,
            r.tau
        );
        for set in [&r.s, &r.s_true, &r.s_goal] {
            for p in set.iter() {
                let _ = write!(out, ",{:.4},{:.4}", p[0], p[1]);
            }
        }
        let _ = write!(out, ",{:.5}", r.error_px);
        for v in r.twist.iter().chain(r.joints.iter()) {
            let _ = write!(out, ",{v:.6}");
        }
        let _ = write!(out, ",{:.4}", r.penetration_mm);
        out.push('\n');
    }
    out
}

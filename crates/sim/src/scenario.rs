//! Scenario files (TOML): robot, camera, object, grasp, gripper and marks, start, noise, errors, servo.
//!
//! Every table and key is optional (the built-in default fills the rest) and every table rejects unknown
//! keys, so a typo is an error that names the key. The format is documented in `docs/servo.md`.
//! Frames: W is the arm's base, on the table top (`z = 0`, z up); C the fixed camera; O the object;
//! G the gripper (z along the approach, y along the closing direction, origin between the finger pads).

use geometry::polyhedron::Polyhedron;
use geometry::{Intrinsics, Mat3, Point3, Pose, Vec3};
use nalgebra::{Translation3, UnitQuaternion};
use servo::ServoConfig;

/// A whole scenario.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Scenario {
    /// A short name, reported in the summary.
    pub name: String,
    /// The arm and its kinematic errors.
    pub arm: ArmSpec,
    /// The fixed camera: true and guessed intrinsics, placement, noise.
    pub camera: CameraSpec,
    /// The object to grasp (a box on the table).
    pub object: ObjectSpec,
    /// The planned grasp `D = object_T_gripper` and the pre-grasp.
    pub grasp: GraspSpec,
    /// The gripper's geometry and its marks.
    pub gripper: GripperSpec,
    /// Where the gripper starts.
    pub start: StartSpec,
    /// Where the servo's per-frame pose comes from.
    pub pose_tracker: TrackerKind,
    /// The servo's parameters (see `servo::ServoConfig`).
    pub servo: ServoConfig,
}

/// The servo's pose tracker.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TrackerKind {
    /// `estimation::pose::track`: warm-started, restarting from paraperspective (the paper's method).
    #[default]
    Paraperspective,
    /// `servo::GaussNewtonTracker`: warm-started Gauss–Newton only.
    GaussNewton,
}

/// The arm: a UR5e, its control period and latency, and the true arm's deviation from the controller's
/// model.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArmSpec {
    /// The arm model; only `"ur5e"` (published DH parameters).
    pub model: String,
    /// Distance from the flange to the gripper frame G along the flange's z axis (m).
    pub tool_length_m: f64,
    /// Relative error of the link lengths of the true arm against the model (0.05 = 5%).
    pub link_length_error: f64,
    /// Error of the joint offsets of the true arm against the model (deg).
    pub joint_offset_error_deg: f64,
    /// Commands reach the arm this many control periods after the image they come from.
    pub latency_periods: u32,
    /// The same latency in seconds, any value `>= 0` (not only whole periods); excludes `latency_periods`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub latency_s: Option<f64>,
    /// Largest damping of the damped least squares (rad/s per m/s).
    pub max_damping: f64,
    /// Smallest singular value of the arm Jacobian below which damping starts.
    pub singular_threshold: f64,
    /// The inverse-kinematics seed for the pre-grasp (deg).
    pub seed_joints_deg: [f64; 6],
}

impl Default for ArmSpec {
    fn default() -> Self {
        Self {
            model: "ur5e".into(),
            tool_length_m: 0.15,
            link_length_error: 0.0,
            joint_offset_error_deg: 0.0,
            latency_periods: 0,
            latency_s: None,
            max_damping: 0.05,
            singular_threshold: 0.02,
            seed_joints_deg: [0.0, -90.0, 90.0, -90.0, -90.0, 0.0],
        }
    }
}

impl ArmSpec {
    /// The latency from an image to the arm's action (s): `latency_s`, or `latency_periods` periods.
    pub fn latency_seconds(&self, period_s: f64) -> f64 {
        self.latency_s.unwrap_or(self.latency_periods as f64 * period_s)
    }

    /// `latency_s` is a finite number `>= 0` and not given with `latency_periods`.
    pub fn validate_latency(&self) -> Result<(), String> {
        match self.latency_s {
            Some(_) if self.latency_periods > 0 => {
                Err("arm.latency_s and arm.latency_periods exclude each other; give one".into())
            }
            Some(l) if !(l.is_finite() && l >= 0.0) => {
                Err(format!("arm.latency_s: must be a finite number >= 0, got {l}"))
            }
            _ => Ok(()),
        }
    }
}

/// Pinhole intrinsics in a scenario file.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IntrinsicsSpec {
    /// Focal length along u (px).
    pub fx: f64,
    /// Focal length along v (px).
    pub fy: f64,
    /// Principal point u (px).
    pub cx: f64,
    /// Principal point v (px).
    pub cy: f64,
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
}

impl IntrinsicsSpec {
    /// As geometry intrinsics (zero skew).
    pub fn intrinsics(&self) -> Intrinsics {
        Intrinsics::new(self.fx, self.fy, self.cx, self.cy, self.width, self.height)
    }
}

/// The fixed camera.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraSpec {
    /// The true intrinsics.
    pub intrinsics: IntrinsicsSpec,
    /// The controller's intrinsics, when given explicitly (otherwise the true ones with the errors below).
    pub guess: Option<IntrinsicsSpec>,
    /// Relative error of the controller's focal lengths (0.2 = 20% too long).
    pub focal_error: f64,
    /// Error of the controller's principal point (px).
    pub principal_point_error_px: [f64; 2],
    /// The camera centre in W (m).
    pub position_m: [f64; 3],
    /// The point in W the optical axis passes through (m).
    pub look_at_m: [f64; 3],
    /// A direction in W the image's u axis (camera x) should follow.
    pub x_axis_hint: [f64; 3],
    /// Standard deviation of the Gaussian noise on each measured mark coordinate (px).
    pub noise_px: f64,
    /// Probability that a frame is dropped (the arm then keeps the previous command).
    pub drop_rate: f64,
    /// Seed of the noise and of the dropped frames.
    pub seed: u64,
    /// Where the servo's measured marks come from: `"rendered"` (camera frames rendered, marks detected,
    /// labelled and tracked) or `"ideal"` (the true projections plus `noise_px`).
    pub observations: Observations,
    /// Rendered observations: Gaussian noise of the rendered frames (gray levels).
    pub image_noise: f64,
    /// Rendered observations: radius of the gripper's white marks (m).
    pub mark_radius_m: f64,
    /// Rendered observations: frames in a row with a mark lost after which the run stops (`marks_lost`).
    pub max_lost_frames: u32,
    /// Rendered observations: hide one mark behind an occluder for some frames.
    pub hide_mark: Option<HideMark>,
}

/// Where the servo's measured marks come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Observations {
    /// Rendered camera frames: marks detected and labelled in the first frame, then tracked.
    #[default]
    Rendered,
    /// The marks' true projections plus Gaussian pixel noise (`camera.noise_px`).
    Ideal,
}

impl Observations {
    /// The name used in scenario files and on the command line.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Rendered => "rendered",
            Self::Ideal => "ideal",
        }
    }
}

impl std::str::FromStr for Observations {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "rendered" => Ok(Self::Rendered),
            "ideal" => Ok(Self::Ideal),
            _ => Err(format!("unknown observations `{s}`; use rendered or ideal")),
        }
    }
}

/// An occluder in front of one mark for a number of frames (rendered observations).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HideMark {
    /// The mark hidden, 1 to 4 (`B_1` .. `B_4`).
    pub mark: usize,
    /// The first hidden frame (frames counted from 0, dropped ones included).
    pub first_frame: u32,
    /// How many frames it stays hidden.
    pub frames: u32,
}

impl Default for CameraSpec {
    fn default() -> Self {
        Self {
            intrinsics: IntrinsicsSpec {
                fx: 800.0,
                fy: 800.0,
                cx: 319.5,
                cy: 239.5,
                width: 640,
                height: 480,
            },
            guess: None,
            focal_error: 0.0,
            principal_point_error_px: [0.0, 0.0],
            position_m: [0.45, -0.1, 0.8],
            look_at_m: [0.45, 0.1, 0.17],
            x_axis_hint: [1.0, 0.0, 0.0],
            noise_px: 0.5,
            drop_rate: 0.0,
            seed: 1,
            observations: Observations::Rendered,
            image_noise: 3.0,
            mark_radius_m: 0.005,
            max_lost_frames: 25,
            hide_mark: None,
        }
    }
}

impl CameraSpec {
    /// `base_T_camera` from the centre, the look-at point and the x-axis hint.
    pub fn base_T_camera(&self) -> Result<Pose, &'static str> {
        let c = Vec3::from(self.position_m);
        let z = Vec3::from(self.look_at_m) - c;
        if z.norm() < 1e-9 {
            return Err("camera.look_at_m equals camera.position_m");
        }
        let z = z.normalize();
        let hint = Vec3::from(self.x_axis_hint);
        let x = hint - z * hint.dot(&z);
        if x.norm() < 1e-6 {
            return Err("camera.x_axis_hint is parallel to the optical axis");
        }
        let x = x.normalize();
        let y = z.cross(&x);
        let r = Mat3::from_columns(&[x, y, z]);
        let q = UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(r));
        Ok(Pose::from_parts(Translation3::from(c), q))
    }

    /// The controller's intrinsics.
    pub fn controller_intrinsics(&self) -> Intrinsics {
        if let Some(g) = &self.guess {
            return g.intrinsics();
        }
        let k = self.intrinsics.intrinsics();
        Intrinsics {
            fx: k.fx * (1.0 + self.focal_error),
            fy: k.fy * (1.0 + self.focal_error),
            cx: k.cx + self.principal_point_error_px[0],
            cy: k.cy + self.principal_point_error_px[1],
            ..k
        }
    }
}

/// The object: a polyhedron standing on the table (`z = 0` of W) with its lowest vertex, turned by `yaw_deg`
/// about the vertical.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ObjectSpec {
    /// The shape: `"cuboid"` (a box of `size_m`, its frame O at its centre) or a built-in polyhedron
    /// (`"box"`, `"l-block"`, `"house"`, `"wedge"`, `"u-block"`; see `geometry::polyhedron`), unless `model`
    /// is given.
    pub shape: String,
    /// A model file (JSON `{"vertices", "faces"}` or OBJ, metres, object frame); overrides `shape`.
    pub model: Option<String>,
    /// Cuboid size along the object's x, y, z (m); only for `shape = "cuboid"`.
    pub size_m: [f64; 3],
    /// Position of the object's frame origin projected on the table, in W (m).
    pub position_m: [f64; 2],
    /// Rotation about the vertical (deg).
    pub yaw_deg: f64,
}

impl Default for ObjectSpec {
    fn default() -> Self {
        Self {
            shape: "cuboid".into(),
            model: None,
            size_m: [0.04, 0.05, 0.06],
            position_m: [0.45, 0.1],
            yaw_deg: 0.0,
        }
    }
}

impl ObjectSpec {
    /// The object's polyhedron (object frame O, metres); the error names the key.
    pub fn polyhedron(&self) -> Result<Polyhedron, String> {
        if let Some(path) = &self.model {
            let text = std::fs::read_to_string(path)
                .map_err(|e| format!("object.model: cannot read `{path}`: {e}"))?;
            let parsed = if path.to_ascii_lowercase().ends_with(".obj") {
                Polyhedron::from_obj_str(&text)
            } else {
                Polyhedron::from_json_str(&text)
            };
            return parsed.map_err(|e| format!("object.model: `{path}`: {e}"));
        }
        if self.shape == "cuboid" {
            if self.size_m.iter().any(|v| !v.is_finite() || *v <= 0.0) {
                return Err("object.size_m: sizes must be positive".into());
            }
            let [x, y, z] = self.size_m.map(|v| v / 2.0);
            let profile = [[-x, -z], [x, -z], [x, z], [-x, z]];
            return Polyhedron::prism(&profile, 2.0 * y).map_err(|e| format!("object.size_m: {e}"));
        }
        Polyhedron::builtin(&self.shape).map_err(|_| {
            format!(
                "object.shape: unknown shape `{}`; use \"cuboid\", one of {}, or give object.model",
                self.shape,
                geometry::polyhedron::BUILTIN_NAMES.map(|n| format!("\"{n}\"")).join(", ")
            )
        })
    }

    /// The object's points seen by the alignment, in O (m): for a cuboid its 8 corners (the first five with
    /// no four coplanar) then its 12 edge midpoints; otherwise the polyhedron's vertices then its edges'
    /// midpoints.
    pub fn points(&self, object: &Polyhedron) -> Vec<Point3> {
        if self.shape != "cuboid" || self.model.is_some() {
            let v = object.vertices();
            let mut out = v.to_vec();
            out.extend(object.edges().iter().map(|&[a, b]| Point3::from((v[a].coords + v[b].coords) / 2.0)));
            return out;
        }
        let h = Vec3::from(self.size_m) / 2.0;
        // Corners in an order whose first five have no four coplanar (a projective basis for n ≥ 6).
        let mut out: Vec<Point3> = [0usize, 3, 5, 6, 7, 1, 2, 4]
            .into_iter()
            .map(|i| {
                let s = |b: usize| if i & b == 0 { -1.0 } else { 1.0 };
                Point3::new(s(1) * h.x, s(2) * h.y, s(4) * h.z)
            })
            .collect();
        for a in 0..3 {
            for (u, v) in [(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)] {
                let mut p = Vec3::zeros();
                p[(a + 1) % 3] = u * h[(a + 1) % 3];
                p[(a + 2) % 3] = v * h[(a + 2) % 3];
                out.push(Point3::from(p));
            }
        }
        out
    }

    /// `base_T_object`: O turned by `yaw_deg` about the vertical, its origin above `position_m`, lifted so
    /// that the object's lowest vertex touches the table.
    pub fn base_T_object(&self, object: &Polyhedron) -> Pose {
        let z_min = object.vertices().iter().map(|v| v.z).fold(f64::INFINITY, f64::min);
        Pose::from_parts(
            Translation3::new(self.position_m[0], self.position_m[1], -z_min),
            UnitQuaternion::from_axis_angle(&Vec3::z_axis(), self.yaw_deg.to_radians()),
        )
    }
}

/// The planned grasp.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GraspSpec {
    /// Where the grasp `D` comes from: `"planned"` (the off-line planner, `planning::plan_grasps`, with the
    /// scenario's arm, camera and gripper: the best reachable grasp whose marks are in view) or `"fixed"`
    /// (`position_m` and `rpy_deg` below).
    pub source: GraspSource,
    /// The planner's friction coefficient μ (planned grasps; also used for the final grasp check).
    pub friction: f64,
    /// The gripper origin at the grasp, in O (m); only for `source = "fixed"`.
    pub position_m: [f64; 3],
    /// The gripper orientation at the grasp, roll-pitch-yaw in O (deg; `[180, 0, 0]`: approach from above).
    pub rpy_deg: [f64; 3],
    /// The pre-grasp backs off this far along the approach axis (m).
    pub pre_grasp_distance_m: f64,
    /// Gaussian noise added to the goal image `s*` (px), to emulate an estimated goal image; 0 = exact
    /// (with `goal_source = "truth"`).
    pub goal_noise_px: f64,
    /// Where `s*` comes from: `"truth"` (the marks at the grasp through the true camera, plus
    /// `goal_noise_px`) or `"alignment"` (`estimation::alignment::align` from the object's points seen with
    /// `object_point_noise_px`; the controller's intrinsics are then the K it recovers, unless
    /// `camera.guess` is given) or `"localization"` (the object localized in the first rendered frame,
    /// `s* = M·D·B_j`; the controller's intrinsics are the K of `M`, unless `camera.guess` is given).
    pub goal_source: GoalSource,
    /// Localization: the rough camera guess is the true `camera_T_object` turned by this angle about a random
    /// axis (deg)...
    pub localization_guess_rotation_deg: f64,
    /// ...and shifted by this distance in a random direction (m).
    pub localization_guess_translation_m: f64,
    /// Alignment: how many object points are seen (6 to 20, fewer if the object has fewer: the first of
    /// [`ObjectSpec::points`]).
    pub object_points: usize,
    /// Alignment: Gaussian noise on the object points' pixels (px).
    pub object_point_noise_px: f64,
    /// Localization: estimate the camera's intrinsics from the approach's own frames (the marks' pixels and
    /// the joint readings, `estimation::handeye::selfcal` with the marks known in the gripper frame), then
    /// fit the object's pose again with them (6 dof, `estimation::object_pose`) and recompute `s*` before
    /// the final approach (`sim::approach`).
    pub intrinsics_from_approach: bool,
    /// Localization: how many frames of the static object (the arm parked out of sight, fresh sensor noise
    /// in each) are fused by their per-pixel temporal median before the object is localized (1 to
    /// [`cell::static_view::MAX_FRAMES`]; 1: the one frame).
    pub localization_frames: usize,
}

/// Where the controller's marks geometry comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MarksSource {
    /// The scenario's `gripper.marks_m` (exact).
    #[default]
    Scenario,
    /// A simulated hand-eye calibration run.
    Calibration,
}

/// Where the grasp comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GraspSource {
    /// Planned off line (`planning::plan_grasps`).
    #[default]
    Planned,
    /// Given by `grasp.position_m` and `grasp.rpy_deg`.
    Fixed,
}

/// Where the goal image comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum GoalSource {
    /// The true projection (plus `goal_noise_px`).
    Truth,
    /// The object localized in the first rendered frame (`vision::locate`): `s* = M·D·B_j` with the
    /// camera matrix `M` fitted to the matched model vertices and edges.
    #[default]
    Localization,
    /// The projective alignment of the object's points.
    Alignment,
}

impl Default for GraspSpec {
    fn default() -> Self {
        Self {
            source: GraspSource::Planned,
            friction: 0.5,
            position_m: [0.0, 0.0, 0.0],
            rpy_deg: [180.0, 0.0, 0.0],
            pre_grasp_distance_m: 0.1,
            goal_noise_px: 0.0,
            goal_source: GoalSource::Localization,
            localization_guess_rotation_deg: 10.0,
            localization_guess_translation_m: 0.05,
            object_points: 20,
            object_point_noise_px: 0.5,
            intrinsics_from_approach: true,
            localization_frames: 1,
        }
    }
}

impl GraspSpec {
    /// `D = object_T_gripper` at the grasp.
    pub fn object_T_grasp(&self) -> Pose {
        let [r, p, y] = self.rpy_deg.map(f64::to_radians);
        Pose::from_parts(
            Translation3::from(Vec3::from(self.position_m)),
            geometry::rotation::from_rpy(r, p, y),
        )
    }
}

/// The gripper: a palm and two parallel fingers (boxes in G), and the marks.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GripperSpec {
    /// The marks in G (m); exactly 4: the truth the simulator renders.
    pub marks_m: Vec<[f64; 3]>,
    /// What the controller believes the marks' positions in G to be: `"scenario"` (`marks_m`, exact) or
    /// `"calibration"` (a simulated hand-eye calibration run, `sim::calibration`, with
    /// `calibration_stations` stations; `servograsp run --calibrate`).
    pub marks_from: MarksSource,
    /// Stations of the simulated hand-eye calibration (`marks_from = "calibration"`).
    pub calibration_stations: usize,
    /// Distance between the finger pads when open (m).
    pub opening_m: f64,
    /// Finger size: thickness along y, width along x, length along z (m).
    pub finger_m: [f64; 3],
    /// How far the fingertips reach beyond G along z (m).
    pub fingertip_m: f64,
    /// Palm size along x, y, z (m); it sits right behind the fingers.
    pub palm_m: [f64; 3],
}

impl Default for GripperSpec {
    fn default() -> Self {
        Self {
            marks_m: vec![
                [0.05, 0.04, -0.07],
                [-0.05, 0.04, -0.10],
                [-0.05, -0.04, -0.07],
                [0.04, -0.05, -0.12],
            ],
            marks_from: MarksSource::Scenario,
            calibration_stations: 20,
            opening_m: 0.09,
            finger_m: [0.01, 0.02, 0.06],
            fingertip_m: 0.01,
            palm_m: [0.06, 0.11, 0.02],
        }
    }
}

impl GripperSpec {
    /// The same gripper in the planner's model (`planning::Gripper`): G between the pads, each finger's inner
    /// 2 mm taken as its pad, the pads as tall as the finger's part beyond G (`2 · fingertip_m`), fully open at
    /// `opening_m`.
    pub fn planning_gripper(&self) -> Result<planning::Gripper, String> {
        let [ft, fw, fl] = self.finger_m;
        let pad_thickness = (0.2 * ft).min(0.002);
        let marks = self.marks()?;
        let g = planning::Gripper {
            opening_min: 0.0,
            opening_max: self.opening_m,
            pad_width: fw,
            pad_height: 2.0 * self.fingertip_m,
            pad_thickness,
            pad_compliance: 0.5 * pad_thickness,
            finger_width: fw,
            finger_thickness: ft - pad_thickness,
            finger_length: fl,
            palm_size: self.palm_m,
            marks: marks.map(|m| [m.x, m.y, m.z]),
        };
        g.validate().map_err(|e| format!("gripper: {e}"))?;
        Ok(g)
    }

    /// The 4 marks as points (G).
    pub fn marks(&self) -> Result<[Point3; 4], String> {
        if self.marks_m.len() != 4 {
            return Err(format!("gripper.marks_m: need exactly 4 marks, got {}", self.marks_m.len()));
        }
        Ok(std::array::from_fn(|j| Point3::from(self.marks_m[j])))
    }
}

/// Where the gripper starts, relative to the pre-grasp pose: turned about the axis parallel to the
/// camera's optical axis through the marks' centroid, then by `rotation_deg`, then translated, all in C.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StartSpec {
    /// Rotation about the optical axis through the marks' centroid (deg).
    pub about_optical_axis_deg: f64,
    /// A further rotation vector in C's axes, about the marks' centroid (deg).
    pub rotation_deg: [f64; 3],
    /// A translation in C (m).
    pub translation_m: [f64; 3],
    /// When above 0: a random rotation of uniform angle in `[0, max]` (deg) about a uniform random axis,
    /// and a translation of up to `random_max_translation_m` per axis, drawn with `random_seed`
    /// (redrawn until the start is reachable, in view and collision-free).
    pub random_max_rotation_deg: f64,
    /// See `random_max_rotation_deg` (m).
    pub random_max_translation_m: f64,
    /// See `random_max_rotation_deg`.
    pub random_seed: u64,
    /// Start from these joint angles instead (deg).
    pub joints_deg: Option<[f64; 6]>,
}

impl Default for StartSpec {
    fn default() -> Self {
        Self {
            about_optical_axis_deg: 0.0,
            rotation_deg: [10.0, -10.0, 50.0],
            translation_m: [0.06, -0.04, -0.15],
            random_max_rotation_deg: 0.0,
            random_max_translation_m: 0.05,
            random_seed: 1,
            joints_deg: None,
        }
    }
}

impl Default for Scenario {
    fn default() -> Self {
        Self {
            name: "default (tutorial-ibvs-4pts counterpart, non-coplanar marks)".into(),
            arm: ArmSpec::default(),
            camera: CameraSpec::default(),
            object: ObjectSpec::default(),
            grasp: GraspSpec::default(),
            gripper: GripperSpec::default(),
            start: StartSpec::default(),
            pose_tracker: TrackerKind::default(),
            servo: ServoConfig::default(),
        }
    }
}

impl Scenario {
    /// Parses a scenario from TOML text; the error names the bad key.
    pub fn from_toml(text: &str) -> Result<Self, String> {
        let s: Scenario = toml::from_str(text).map_err(|e| toml_error_line(text, &e))?;
        s.validate()?;
        Ok(s)
    }

    /// Checks values that parsing cannot (finite, positive, in range, sizes bounded); the message names the
    /// key and the accepted range.
    pub fn validate(&self) -> Result<(), String> {
        if self.arm.model != "ur5e" {
            return Err(format!("arm.model: unknown arm `{}`; only \"ur5e\" is available", self.arm.model));
        }
        self.validate_camera()?;
        self.validate_geometry()?;
        let fin = |name: &str, v: f64, lo: f64| -> Result<(), String> {
            if !v.is_finite() || v < lo {
                Err(format!("{name}: must be a finite number >= {lo}, got {v}"))
            } else {
                Ok(())
            }
        };
        fin("grasp.goal_noise_px", self.grasp.goal_noise_px, 0.0)?;
        fin("grasp.pre_grasp_distance_m", self.grasp.pre_grasp_distance_m, 0.0)?;
        fin("arm.tool_length_m", self.arm.tool_length_m, 0.0)?;
        fin("arm.max_damping", self.arm.max_damping, 0.0)?;
        fin("arm.singular_threshold", self.arm.singular_threshold, 0.0)?;
        fin("gripper.opening_m", self.gripper.opening_m, 0.0)?;
        let object = self.object.polyhedron()?;
        self.gripper.marks()?;
        if !(3..=1000).contains(&self.gripper.calibration_stations) {
            return Err(format!(
                "gripper.calibration_stations: must be 3 to 1000, got {}",
                self.gripper.calibration_stations
            ));
        }
        if !(6..=20).contains(&self.grasp.object_points) {
            return Err(format!("grasp.object_points: must be 6 to 20, got {}", self.grasp.object_points));
        }
        if self.object.points(&object).len() < 6 {
            return Err("object: the alignment needs a model with at least 6 points".into());
        }
        if !(self.grasp.friction.is_finite() && self.grasp.friction > 0.0) {
            return Err(format!("grasp.friction: must be a positive number, got {}", self.grasp.friction));
        }
        fin("grasp.object_point_noise_px", self.grasp.object_point_noise_px, 0.0)?;
        let frames = self.grasp.localization_frames;
        if !(1..=cell::static_view::MAX_FRAMES).contains(&frames) {
            return Err(format!(
                "grasp.localization_frames: must be 1 to {}, got {frames}",
                cell::static_view::MAX_FRAMES
            ));
        }
        fin("grasp.localization_guess_rotation_deg", self.grasp.localization_guess_rotation_deg, 0.0)?;
        fin("grasp.localization_guess_translation_m", self.grasp.localization_guess_translation_m, 0.0)?;
        check_servo_config("servo", &self.servo)?;
        self.servo.validate().map_err(|k| format!("servo.{k}: invalid value"))?;
        self.arm.validate_latency()?;
        Ok(())
    }

    /// The camera's checks: intrinsics and image size (at most [`MAX_IMAGE_SIDE`] a side and
    /// [`MAX_IMAGE_PIXELS`] pixels), placement, noise.
    fn validate_camera(&self) -> Result<(), String> {
        let c = &self.camera;
        check_image_size("camera.intrinsics", &c.intrinsics)?;
        if let Some(g) = &c.guess {
            check_image_size("camera.guess", g)?;
        }
        c.intrinsics.intrinsics().validate().map_err(|e| format!("camera.intrinsics: {e}"))?;
        in_range("camera.focal_error", c.focal_error, Bound::Open(-0.9), Bound::Closed(10.0))?;
        for (i, v) in c.principal_point_error_px.iter().enumerate() {
            in_range(
                &format!("camera.principal_point_error_px[{i}]"),
                *v,
                Bound::Closed(-1e4),
                Bound::Closed(1e4),
            )?;
        }
        c.controller_intrinsics().validate().map_err(|e| format!("camera.guess: {e}"))?;
        for (name, v) in
            [("position_m", c.position_m), ("look_at_m", c.look_at_m), ("x_axis_hint", c.x_axis_hint)]
        {
            finite_array(&format!("camera.{name}"), &v, MAX_COORDINATE_M)?;
        }
        c.base_T_camera().map_err(|e| e.to_string())?;
        in_range("camera.noise_px", c.noise_px, Bound::Closed(0.0), Bound::Closed(100.0))?;
        in_range("camera.image_noise", c.image_noise, Bound::Closed(0.0), Bound::Closed(100.0))?;
        let r = c.mark_radius_m;
        if !(r.is_finite() && r > 0.0005 && r < 0.1) {
            return Err(format!("camera.mark_radius_m: must be between 0.0005 and 0.1 m, got {r}"));
        }
        if let Some(h) = &c.hide_mark
            && !(1..=4).contains(&h.mark)
        {
            return Err(format!("camera.hide_mark.mark: must be 1 to 4, got {}", h.mark));
        }
        if !(0.0..1.0).contains(&c.drop_rate) {
            return Err(format!("camera.drop_rate: must be in [0, 1), got {}", c.drop_rate));
        }
        Ok(())
    }

    /// The checks of the arm, object, grasp, gripper and start values: finite, and bounded where a huge
    /// value would make the simulation allocate or draw without bound.
    fn validate_geometry(&self) -> Result<(), String> {
        let a = &self.arm;
        if a.latency_periods > MAX_LATENCY_PERIODS {
            return Err(format!(
                "arm.latency_periods: must be 0 to {MAX_LATENCY_PERIODS}, got {}",
                a.latency_periods
            ));
        }
        in_range("arm.link_length_error", a.link_length_error, Bound::Closed(-0.5), Bound::Closed(0.5))?;
        in_range(
            "arm.joint_offset_error_deg",
            a.joint_offset_error_deg,
            Bound::Closed(-180.0),
            Bound::Closed(180.0),
        )?;
        finite_array("arm.seed_joints_deg", &a.seed_joints_deg, MAX_ANGLE_DEG)?;
        let o = &self.object;
        finite_array("object.position_m", &o.position_m, MAX_COORDINATE_M)?;
        in_range("object.yaw_deg", o.yaw_deg, Bound::Closed(-MAX_ANGLE_DEG), Bound::Closed(MAX_ANGLE_DEG))?;
        finite_array("grasp.position_m", &self.grasp.position_m, MAX_COORDINATE_M)?;
        finite_array("grasp.rpy_deg", &self.grasp.rpy_deg, MAX_ANGLE_DEG)?;
        let g = &self.gripper;
        for (i, m) in g.marks_m.iter().enumerate() {
            finite_array(&format!("gripper.marks_m[{i}]"), m, MAX_COORDINATE_M)?;
        }
        finite_array("gripper.finger_m", &g.finger_m, MAX_COORDINATE_M)?;
        finite_array("gripper.palm_m", &g.palm_m, MAX_COORDINATE_M)?;
        in_range(
            "gripper.fingertip_m",
            g.fingertip_m,
            Bound::Closed(-MAX_COORDINATE_M),
            Bound::Closed(MAX_COORDINATE_M),
        )?;
        let st = &self.start;
        in_range(
            "start.about_optical_axis_deg",
            st.about_optical_axis_deg,
            Bound::Closed(-MAX_ANGLE_DEG),
            Bound::Closed(MAX_ANGLE_DEG),
        )?;
        finite_array("start.rotation_deg", &st.rotation_deg, MAX_ANGLE_DEG)?;
        finite_array("start.translation_m", &st.translation_m, MAX_COORDINATE_M)?;
        in_range(
            "start.random_max_rotation_deg",
            st.random_max_rotation_deg,
            Bound::Closed(0.0),
            Bound::Closed(180.0),
        )?;
        in_range(
            "start.random_max_translation_m",
            st.random_max_translation_m,
            Bound::Closed(0.0),
            Bound::Closed(1.0),
        )?;
        if let Some(j) = &st.joints_deg {
            finite_array("start.joints_deg", j, MAX_ANGLE_DEG)?;
        }
        Ok(())
    }
}

/// Largest side of a scenario camera's image (px).
pub const MAX_IMAGE_SIDE: u32 = 8192;

/// Largest number of pixels of a scenario camera's image (4096 x 4096; a rendered frame of this size takes
/// about 150 MB).
pub const MAX_IMAGE_PIXELS: u64 = 1 << 24;

/// Largest command latency (control periods).
pub const MAX_LATENCY_PERIODS: u32 = 1000;

/// Largest iteration budget of the servo (`servo.max_iterations`): the trace holds one row per iteration.
pub const MAX_ITERATIONS: u32 = 100_000;

/// Largest magnitude of a coordinate or a size in a scenario (m).
pub const MAX_COORDINATE_M: f64 = 100.0;

/// Largest magnitude of an angle in a scenario (deg).
pub const MAX_ANGLE_DEG: f64 = 3600.0;

/// A number as the messages print it: plain, or in exponent form when very large or very small (`1e308`,
/// not 309 digits).
pub fn number(v: f64) -> String {
    if v != 0.0 && v.is_finite() && !(1e-4..1e6).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// One end of an accepted range.
#[derive(Debug, Clone, Copy)]
enum Bound {
    /// The value itself is accepted.
    Closed(f64),
    /// The value itself is refused.
    Open(f64),
}

/// Checks that `v` is finite and within `[lo, hi]` (brackets as the bounds say); the message gives the
/// range.
fn in_range(name: &str, v: f64, lo: Bound, hi: Bound) -> Result<(), String> {
    let ok_lo = match lo {
        Bound::Closed(l) => v >= l,
        Bound::Open(l) => v > l,
    };
    let ok_hi = match hi {
        Bound::Closed(h) => v <= h,
        Bound::Open(h) => v < h,
    };
    if v.is_finite() && ok_lo && ok_hi {
        return Ok(());
    }
    let (l, lb) = match lo {
        Bound::Closed(l) => (l, '['),
        Bound::Open(l) => (l, '('),
    };
    let (h, hb) = match hi {
        Bound::Closed(h) => (h, ']'),
        Bound::Open(h) => (h, ')'),
    };
    Err(format!("{name}: must be a finite number in {lb}{l}, {h}{hb}, got {}", number(v)))
}

/// Checks that every entry of `v` is finite and at most `max` in magnitude.
fn finite_array(name: &str, v: &[f64], max: f64) -> Result<(), String> {
    for (i, x) in v.iter().enumerate() {
        if !(x.is_finite() && x.abs() <= max) {
            return Err(format!(
                "{name}[{i}]: must be a finite number in [-{max}, {max}], got {}",
                number(*x)
            ));
        }
    }
    Ok(())
}

/// Checks a camera's image size: 1 to [`MAX_IMAGE_SIDE`] a side, at most [`MAX_IMAGE_PIXELS`] pixels.
fn check_image_size(name: &str, k: &IntrinsicsSpec) -> Result<(), String> {
    for (side, v) in [("width", k.width), ("height", k.height)] {
        if !(1..=MAX_IMAGE_SIDE).contains(&v) {
            return Err(format!("{name}.{side}: must be 1 to {MAX_IMAGE_SIDE} px, got {v}"));
        }
    }
    let pixels = k.width as u64 * k.height as u64;
    if pixels > MAX_IMAGE_PIXELS {
        return Err(format!(
            "{name}: {}x{} is {pixels} pixels; at most {MAX_IMAGE_PIXELS} (4096x4096) are rendered",
            k.width, k.height
        ));
    }
    Ok(())
}

/// Checks every servo parameter against its accepted range; the message names the key under `prefix`
/// (`servo` in scenarios, `config` in `servograsp step`) and gives the range.
pub fn check_servo_config(prefix: &str, c: &ServoConfig) -> Result<(), String> {
    use Bound::{Closed, Open};
    let checks: [(&str, f64, Bound, Bound); 20] = [
        ("gain.far", c.gain.far, Open(0.0), Closed(1e3)),
        ("gain.near", c.gain.near, Closed(0.0), Closed(1e3)),
        ("gain.scale_px", c.gain.scale_px, Open(0.0), Closed(1e6)),
        ("limits.linear_speed", c.limits.linear_speed, Open(0.0), Closed(1e3)),
        ("limits.angular_speed", c.limits.angular_speed, Open(0.0), Closed(1e3)),
        ("limits.linear_accel", c.limits.linear_accel, Open(0.0), Closed(1e4)),
        ("limits.angular_accel", c.limits.angular_accel, Open(0.0), Closed(1e4)),
        ("period_s", c.period_s, Open(0.0), Closed(10.0)),
        ("damping", c.damping, Open(0.0), Closed(1e3)),
        ("min_rcond", c.min_rcond, Open(0.0), Open(1.0)),
        ("noise_px", c.noise_px, Closed(0.0), Closed(100.0)),
        ("tolerance_px", c.tolerance_px, Open(0.0), Closed(1e4)),
        ("max_retreat_m", c.max_retreat_m, Open(0.0), Closed(MAX_COORDINATE_M)),
        ("min_depth_m", c.min_depth_m, Closed(0.0), Closed(MAX_COORDINATE_M)),
        ("border_margin_px", c.border_margin_px, Closed(0.0), Closed(1e4)),
        ("growth_factor", c.growth_factor, Closed(1.0), Closed(1e6)),
        ("growth_margin_px", c.growth_margin_px, Closed(0.0), Closed(1e6)),
        ("path_speed_fraction", c.path_speed_fraction, Open(0.0), Closed(1.0)),
        ("path_lag_px", c.path_lag_px, Open(0.0), Closed(1e4)),
        ("path_gain", c.path_gain, Open(0.0), Closed(1e3)),
    ];
    for (name, v, lo, hi) in checks {
        in_range(&format!("{prefix}.{name}"), v, lo, hi)?;
    }
    in_range(&format!("{prefix}.finish_px"), c.finish_px, Closed(0.0), Closed(1e3))?;
    if let Some(a) = c.filter_alpha {
        in_range(&format!("{prefix}.filter_alpha"), a, Open(0.0), Closed(1.0))?;
    }
    if c.max_iterations > MAX_ITERATIONS {
        return Err(format!(
            "{prefix}.max_iterations: must be 0 to {MAX_ITERATIONS}, got {}",
            c.max_iterations
        ));
    }
    Ok(())
}

/// A TOML error on one line: `key (line L, column C): message`, the key being the dotted name of the
/// value at the error's position (its table header and the name before `=`), without the multi-line source
/// excerpt of the parser's own message.
fn toml_error_line(text: &str, e: &toml::de::Error) -> String {
    let message = e.message().trim().replace('\n', " ");
    let Some(span) = e.span() else { return message };
    let before = text.get(..span.start).unwrap_or(text);
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    let key = text.lines().nth(line - 1).and_then(|l| l.split_once('=')).map(|(k, _)| k.trim());
    let table = text
        .lines()
        .take(line - 1)
        .filter_map(|l| l.trim().strip_prefix('[').and_then(|h| h.split(']').next()))
        .last()
        .map(|h| h.trim_matches('[').trim());
    let name = match (table, key) {
        (Some(t), Some(k)) if !t.is_empty() && !k.is_empty() => format!("{t}.{k} "),
        (None, Some(k)) if !k.is_empty() => format!("{k} "),
        _ => String::new(),
    };
    format!("{name}(line {line}, column {column}): {message}")
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_parse_error_names_the_key_and_its_position_on_one_line() {
        let e = super::Scenario::from_toml("name = \"x\"\n[servo]\ngain = 1e308\n").unwrap_err();
        assert!(e.starts_with("servo.gain (line 3, column 8): invalid type: floating point"), "{e}");
        assert!(!e.contains('\n'), "{e}");
        let e = super::Scenario::from_toml("[arm]\nlatency_periods = 4e9").unwrap_err();
        assert!(e.starts_with("arm.latency_periods (line 2, column 19)"), "{e}");
    }

    use super::*;

    #[test]
    fn a_typo_names_the_key() {
        let e = Scenario::from_toml("[camera]\nnoise_pix = 0.5\n").unwrap_err();
        assert!(e.contains("noise_pix"), "{e}");
        let e = Scenario::from_toml("[servo]\nmode = \"exact\"\n").unwrap_err();
        assert!(e.contains("exact"), "{e}");
        let e = Scenario::from_toml("[camera]\nnoise_px = -1.0\n").unwrap_err();
        assert!(e.contains("camera.noise_px"), "{e}");
    }

    #[test]
    fn objects_are_cuboids_builtins_or_model_files() {
        let e = Scenario::from_toml("[object]\nshape = \"hose\"\n").unwrap_err();
        assert!(e.contains("object.shape") && e.contains("house"), "{e}");
        let e = Scenario::from_toml("[object]\nmodel = \"/nonexistent/model.json\"\n").unwrap_err();
        assert!(e.contains("object.model"), "{e}");
        let s = Scenario::from_toml("[object]\nshape = \"u-block\"\n").unwrap();
        let object = s.object.polyhedron().unwrap();
        // Standing on the table: its lowest vertex at z = 0 of W.
        let base_T_object = s.object.base_T_object(&object);
        let z_min = object.vertices().iter().map(|v| (base_T_object * v).z).fold(f64::INFINITY, f64::min);
        assert!(z_min.abs() < 1e-12);
        assert_eq!(s.object.points(&object).len(), object.vertices().len() + object.edges().len());
        // The default cuboid is centred on its frame, with the basis-friendly point order.
        let c = ObjectSpec::default();
        let cube = c.polyhedron().unwrap();
        assert!((cube.volume() - 0.04 * 0.05 * 0.06).abs() < 1e-12);
        assert!((c.base_T_object(&cube).translation.z - 0.03).abs() < 1e-12);
        assert_eq!(c.points(&cube).len(), 20);
    }

    #[test]
    fn latency_is_given_in_periods_or_in_seconds_not_both() {
        let s = Scenario::from_toml("[arm]\nlatency_s = 0.13\n").unwrap();
        assert!((s.arm.latency_seconds(0.04) - 0.13).abs() < 1e-15);
        let s = Scenario::from_toml("[arm]\nlatency_periods = 3\n").unwrap();
        assert!((s.arm.latency_seconds(0.04) - 0.12).abs() < 1e-15);
        assert_eq!(s.arm.latency_s, None);
        let e = Scenario::from_toml("[arm]\nlatency_periods = 3\nlatency_s = 0.1\n").unwrap_err();
        assert!(e.contains("exclude each other"), "{e}");
        let e = Scenario::from_toml("[arm]\nlatency_s = -0.1\n").unwrap_err();
        assert!(e.contains("arm.latency_s"), "{e}");
    }

    #[test]
    fn an_empty_file_is_the_default() {
        assert_eq!(Scenario::from_toml("").unwrap(), Scenario::default());
    }

    #[test]
    fn the_camera_looks_at_its_target() {
        let cam = CameraSpec::default();
        let base_T_camera = cam.base_T_camera().unwrap();
        let target = base_T_camera.inverse() * Point3::from(cam.look_at_m);
        assert!(target.x.abs() < 1e-12 && target.y.abs() < 1e-12 && target.z > 0.0);
        let x_in_base = base_T_camera.rotation * Vec3::x();
        assert!((x_in_base - Vec3::x()).norm() < 1e-12);
    }
}

//! `servograsp step --input FILE`: one servo step, JSON in / JSON out, for a real robot's loop to call.
//!
//! The caller keeps the returned `state` and passes it back with the next frame's marks. With `--stream`
//! the whole loop runs in the process instead, fed with JSON lines ([`stream`]).

pub mod stream;

use crate::error::CliError;
use crate::io::{parse_json, place_of, print_json, read_text};
use geometry::se3::{from_rows, to_rows};
use geometry::{Intrinsics, Point2, Point3, Pose};
use serde::Deserialize;
use servo::{
    Goal, ParaperspectiveTracker, PosePath, Servo, ServoConfig, ServoState, Solver, Status, StepOutput,
    estimate_pose,
};

/// Arguments of `servograsp step`.
#[derive(clap::Args, Debug)]
pub struct StepArgs {
    /// The step's input (JSON; `-` for standard input); with `--stream`, the setup (else the first line).
    #[arg(long, required_unless_present = "stream")]
    pub input: Option<String>,
    /// Run the grasp loop on JSON lines: one frame per line on standard input (marks or an image path, and
    /// a time stamp), one line out (twist, status); the state stays in the process.
    #[arg(long)]
    pub stream: bool,
}

/// One step's input.
#[derive(serde::Deserialize, Debug)]
#[serde(deny_unknown_fields)]
struct StepInput {
    /// The controller's intrinsics guess.
    intrinsics: Intrinsics,
    /// The marks in the gripper frame G (m), 4 to 8 of them.
    marks: Vec<[f64; 3]>,
    /// Their measured pixels, same order.
    image: Vec<[f64; 2]>,
    /// The goal image s* (pixels), same order.
    goal_image: Vec<[f64; 2]>,
    /// The previous `camera_T_gripper` (4×4 rows); estimated from scratch when absent.
    camera_T_gripper: Option<[[f64; 4]; 4]>,
    /// `camera_T_gripper` at the goal; estimated from `goal_image` when absent.
    goal_camera_T_gripper: Option<[[f64; 4]; 4]>,
    /// Servo parameters (`servo::ServoConfig`; every key optional).
    #[serde(default)]
    config: ServoConfig,
    /// The `state` of the previous step's output (`servo::ServoState` as JSON, read once the number of
    /// marks is known); a fresh start when absent.
    state: Option<serde_json::Value>,
}

#[derive(serde::Serialize)]
struct TwistOut {
    angular: [f64; 3],
    linear: [f64; 3],
}

/// The answer of one step: the twist, the status, diagnostics and the state for the next step. The keys are
/// written in alphabetical order at every level (the state and the stop reason as JSON values for that).
#[derive(serde::Serialize)]
pub struct StepAnswer {
    camera_T_gripper: [[f64; 4]; 4],
    error_px: f64,
    filtered_px: f64,
    gain: f64,
    goal_camera_T_gripper: [[f64; 4]; 4],
    min_depth_m: f64,
    solver: Solver,
    /// The servo's state (`ServoState`) to pass to the next step.
    state: serde_json::Value,
    status: &'static str,
    stop_reason: Option<serde_json::Value>,
    tau: f64,
    /// The gripper's body twist in G (m/s, rad/s).
    twist: TwistOut,
}

impl StepAnswer {
    /// The state to pass to the next step.
    pub fn state(&self) -> &serde_json::Value {
        &self.state
    }
}

fn pose(rows: &[[f64; 4]; 4], field: &str) -> Result<Pose, CliError> {
    from_rows(rows).map_err(|e| CliError::field(field, e))
}

/// The pinhole pixels of seen pixels (the same points when the camera has no distortion).
fn undistorted<const N: usize>(
    k: &Intrinsics,
    pts: &[[f64; 2]],
    name: &str,
) -> Result<[Point2; N], CliError> {
    let mut out = [Point2::origin(); N];
    for (j, (o, p)) in out.iter_mut().zip(pts).enumerate() {
        *o = k.undistort_pixel(&Point2::from(*p)).ok_or_else(|| {
            CliError::field(&format!("{name}[{j}]"), "beyond the lens's usable field (cannot undistort)")
        })?;
    }
    Ok(out)
}

/// Checks that every value is finite; the error names the field.
fn finite(v: &[f64], name: &str) -> Result<(), CliError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(CliError::field(name, "values must be finite numbers"))
    }
}

/// The marks (G, m), and the measured and goal images undistorted to pinhole pixels, checked.
fn points<const N: usize>(input: &StepInput, k: &Intrinsics) -> Result<StepPoints<N>, CliError> {
    for (name, list) in [("image", &input.image), ("goal_image", &input.goal_image)] {
        if list.len() != N {
            return Err(CliError::field(
                name,
                format!("{} points for {N} marks; give one per mark", list.len()),
            ));
        }
        finite(&list.concat(), name)?;
    }
    finite(&input.marks.concat(), "marks")?;
    let marks: [Point3; N] = std::array::from_fn(|j| Point3::from(input.marks[j]));
    let image: [Point2; N] = undistorted(k, &input.image, "image")?;
    let goal_image: [Point2; N] = undistorted(k, &input.goal_image, "goal_image")?;
    check_goal_image(&goal_image)?;
    Ok(StepPoints { marks, image, goal_image })
}

/// The step's marks and pixels (pinhole pixels).
struct StepPoints<const N: usize> {
    marks: [Point3; N],
    image: [Point2; N],
    goal_image: [Point2; N],
}

/// The goal pose `camera_T_gripper*`: given, or estimated from the goal image (which must be an image of
/// the marks within [`GOAL_MAX_RMS_PX`]).
fn goal_pose<const N: usize>(input: &StepInput, k: &Intrinsics, p: &StepPoints<N>) -> Result<Pose, CliError> {
    let goal_pose = match &input.goal_camera_T_gripper {
        Some(r) => pose(r, "goal_camera_T_gripper")?,
        None => {
            let (pose, rms) =
                estimate_pose(k, &p.marks, &p.goal_image).map_err(|e| CliError::field("goal_image", e))?;
            if rms.is_nan() || rms > GOAL_MAX_RMS_PX {
                return Err(CliError::field(
                    "goal_image",
                    format!(
                        "no pose of the marks projects onto it: the best fits with {rms:.1} px RMS (at most \
                         {GOAL_MAX_RMS_PX} px); check that the goal image lists the marks in the order of `marks`"
                    ),
                ));
            }
            pose
        }
    };
    check_goal_depths(&goal_pose, &p.marks, input.goal_camera_T_gripper.is_some())?;
    Ok(goal_pose)
}

/// The servo state carried from the previous step (fresh at the previous pose when absent).
fn restore_state<const N: usize>(
    input: &StepInput,
    previous: Pose,
    goal_pose: &Pose,
    marks: &[Point3; N],
) -> Result<ServoState<N>, CliError> {
    let Some(s) = &input.state else { return Ok(ServoState::<N>::new(previous)) };
    let mut state = ServoState::<N>::deserialize(s).map_err(|e| CliError::field("state", e))?;
    state.camera_T_gripper = previous;
    // The planned path starts at the first step's pose.
    if let Some(start) = state.initial {
        state.path = Some(PosePath::new(&start, goal_pose, marks));
    }
    Ok(state)
}

fn step_n<const N: usize>(input: &StepInput) -> Result<StepAnswer, CliError> {
    let k = input.intrinsics;
    check_intrinsics(&k)?;
    sim::scenario::check_servo_config("config", &input.config).map_err(CliError::BadInput)?;
    input.config.validate().map_err(|f| CliError::field(&format!("config.{f}"), "invalid value"))?;
    let p = points::<N>(input, &k)?;
    // From here on pixels are the pinhole camera's.
    let k = k.pinhole();
    let goal_pose = goal_pose(input, &k, &p)?;
    let previous = match &input.camera_T_gripper {
        Some(r) => pose(r, "camera_T_gripper")?,
        None => estimate_pose(&k, &p.marks, &p.image).map_err(|e| CliError::field("image", e))?.0,
    };
    let mut state = restore_state(input, previous, &goal_pose, &p.marks)?;
    let goal = Goal { image: p.goal_image, camera_T_gripper: goal_pose };
    let servo = Servo::new(input.config, p.marks, k, goal).map_err(|e| CliError::field("setup", e))?;
    let mut tracker = ParaperspectiveTracker::default();
    let out =
        servo.step_checked(&mut state, &p.image, &mut tracker).map_err(|e| CliError::field("state", e))?;
    output(&out, &state, &goal_pose)
        .map_err(|e| CliError::Failed(format!("the step's answer cannot be written as JSON: {e}")))
}

/// The step's JSON answer: the twist, status and diagnostics, and the state to pass to the next step.
fn output<const N: usize>(
    out: &StepOutput,
    state: &ServoState<N>,
    goal_pose: &Pose,
) -> Result<StepAnswer, serde_json::Error> {
    let t = out.twist;
    let (status, stop_reason) = match out.status {
        Status::Running => ("running", None),
        Status::Converged => ("converged", None),
        Status::Stopped(r) => ("stopped", Some(serde_json::to_value(r)?)),
    };
    Ok(StepAnswer {
        camera_T_gripper: to_rows(&out.camera_T_gripper),
        error_px: out.error_px,
        filtered_px: out.filtered_px,
        gain: out.gain,
        goal_camera_T_gripper: to_rows(goal_pose),
        min_depth_m: out.min_depth_m,
        solver: out.solver,
        state: serde_json::to_value(state)?,
        status,
        stop_reason,
        tau: out.tau,
        twist: TwistOut { angular: t.angular.into(), linear: t.linear.into() },
    })
}

/// Largest side of the image in a step's intrinsics (px).
const MAX_IMAGE_SIDE: u32 = 1 << 16;

/// Largest RMS reprojection error (px) of the goal pose estimated from the goal image: above it the goal
/// image is not an image of the marks (a wrong order, a typo).
const GOAL_MAX_RMS_PX: f64 = 20.0;

/// Smallest distance between two goal marks' pixels (px).
const GOAL_MIN_SEPARATION_PX: f64 = 1.0;

/// The intrinsics' checks: finite, positive focal lengths, an image of 1 to [`MAX_IMAGE_SIDE`] px a side.
fn check_intrinsics(k: &Intrinsics) -> Result<(), CliError> {
    k.validate().map_err(|e| CliError::field("intrinsics", e))?;
    for (side, v) in [("width", k.width), ("height", k.height)] {
        if !(1..=MAX_IMAGE_SIDE).contains(&v) {
            return Err(CliError::field(
                &format!("intrinsics.{side}"),
                format!("must be 1 to {MAX_IMAGE_SIDE} px, got {v}"),
            ));
        }
    }
    Ok(())
}

/// Refuses a goal image whose marks coincide: the servo cannot tell them apart.
fn check_goal_image<const N: usize>(goal: &[Point2; N]) -> Result<(), CliError> {
    for i in 0..N {
        for j in i + 1..N {
            let d = (goal[i] - goal[j]).norm();
            if d < GOAL_MIN_SEPARATION_PX {
                return Err(CliError::field(
                    "goal_image",
                    format!(
                        "marks {} and {} are {d:.2} px apart (at least {GOAL_MIN_SEPARATION_PX} px); give distinct \
                         points",
                        i + 1,
                        j + 1
                    ),
                ));
            }
        }
    }
    Ok(())
}

/// Refuses a goal pose that puts a mark behind (or on) the camera's image plane.
fn check_goal_depths<const N: usize>(goal: &Pose, marks: &[Point3; N], given: bool) -> Result<(), CliError> {
    let field = if given { "goal_camera_T_gripper" } else { "goal_image" };
    for (j, m) in marks.iter().enumerate() {
        let z = (goal * m).z;
        if z.is_nan() || z <= 0.0 {
            return Err(CliError::field(
                field,
                format!(
                    "the goal puts mark {} behind the camera (depth {z:.3} m); the goal must be in front",
                    j + 1
                ),
            ));
        }
    }
    Ok(())
}

/// Runs one step and prints its JSON output.
pub fn run(args: StepArgs) -> Result<(), CliError> {
    if args.stream {
        return stream::run(args.input.as_deref());
    }
    let Some(path) = args.input.as_deref() else {
        return Err(CliError::BadInput("give `--input FILE` (or `--stream`)".into()));
    };
    print_json(&answer(&read_text(path)?, &place_of(path))?)
}

/// The JSON answer of one step (twist, status, diagnostics and the state for the next step) to an input
/// document read from `place` (the marks, their image, the goal, the intrinsics guess and the previous
/// state), once the goal has passed its checks.
pub fn answer(text: &str, place: &str) -> Result<StepAnswer, CliError> {
    let input: StepInput = parse_json(text, place)?;
    match input.marks.len() {
        4 => step_n::<4>(&input),
        5 => step_n::<5>(&input),
        6 => step_n::<6>(&input),
        7 => step_n::<7>(&input),
        8 => step_n::<8>(&input),
        n => Err(CliError::field("marks", format!("{n} marks given; 4 to 8 are supported"))),
    }
}

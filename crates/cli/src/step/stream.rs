//! `servograsp step --stream`: the grasp loop as a process fed with JSON lines, one frame per line, the
//! state kept in the process (`cell::Controller`).
//!
//! The setup (goal, intrinsics, marks, parameters) comes once: from `--input FILE`, or as the first line of
//! standard input. Then every line is one frame and gets one output line. A closed standard output ends
//! the stream quietly (exit 0); a bad line gets one error line naming the line and the field (exit 2).

use crate::error::CliError;
use cell::{
    CellConfig, Controller, Frame, Goals, Observation, Output, Phase, PoseTrackerKind, Status, StopReason,
};
use geometry::{Intrinsics, Point2, Point3};
use servo::ServoConfig;
use std::io::{BufRead, Write};
use vision::GrayImage;
use vision::marks::MarkConfig;

/// The loop's parameters beyond the servo's (every key optional; `cell::CellConfig`).
#[derive(serde::Deserialize, Debug, Default)]
#[serde(deny_unknown_fields)]
struct LoopIn {
    max_lost_frames: Option<u32>,
    max_frames: Option<u32>,
    pose_tracker: Option<PoseTrackerKind>,
    detection: Option<MarkConfig>,
}

/// The setup: what `step` takes, without the per-frame `image`.
#[derive(serde::Deserialize, Debug)]
#[serde(deny_unknown_fields)]
struct Setup {
    /// The controller's intrinsics guess.
    intrinsics: Intrinsics,
    /// The 4 marks in the gripper frame G (m).
    marks: [[f64; 3]; 4],
    /// The goal image s* at the grasp (px, same order).
    goal_image: [[f64; 2]; 4],
    /// The goal image at the pre-grasp, servoed to first when given.
    #[serde(default)]
    pre_grasp_image: Option<[[f64; 2]; 4]>,
    /// Servo parameters (`servo::ServoConfig`; every key optional).
    #[serde(default)]
    config: ServoConfig,
    /// Loss policy, frame budget, pose tracker, mark detection.
    #[serde(default, rename = "loop")]
    loop_: LoopIn,
}

/// One frame: a time stamp and either the measured marks (`null` for one not seen) or an image file.
#[derive(serde::Deserialize, Debug)]
#[serde(deny_unknown_fields)]
struct FrameIn {
    stamp_s: f64,
    #[serde(default)]
    marks: Option<[Option<[f64; 2]>; 4]>,
    #[serde(default)]
    image: Option<String>,
}

/// One output line.
#[derive(serde::Serialize)]
pub struct FrameOut {
    stamp_s: f64,
    /// `running`, `pre_grasp_reached`, `converged` or `stopped`.
    status: &'static str,
    phase: Phase,
    /// The gripper's body twist in G (m/s, rad/s); zero unless running.
    twist: geometry::Twist,
    /// RMS of the measured `s* − s` (px); null without a servo step in this frame.
    error_px: Option<f64>,
    stop_reason: Option<StopReason>,
}

fn config(setup: &Setup) -> CellConfig {
    let d = CellConfig::default();
    let l = &setup.loop_;
    CellConfig {
        servo: setup.config,
        max_lost_frames: l.max_lost_frames.unwrap_or(d.max_lost_frames),
        latency_periods: 0,
        max_frames: l.max_frames.or(d.max_frames),
        pose_tracker: l.pose_tracker.unwrap_or(d.pose_tracker),
        marks: l.detection.unwrap_or(d.marks),
        ..d
    }
}

fn points(v: &[[f64; 2]; 4]) -> [Point2; 4] {
    v.map(Point2::from)
}

/// The controller of a setup line or file (`place` names it in errors).
pub fn controller(text: &str, place: &str) -> Result<Controller, CliError> {
    let setup: Setup =
        serde_json::from_str(text).map_err(|e| CliError::BadInput(format!("{place}: invalid setup: {e}")))?;
    let bad = |field: &str, what: &dyn std::fmt::Display| {
        CliError::BadInput(format!("{place}: field `{field}`: {what}"))
    };
    setup.intrinsics.validate().map_err(|e| bad("intrinsics", &e))?;
    // Each servo key with its accepted range, as in scenarios and `step`.
    sim::scenario::check_servo_config("config", &setup.config)
        .map_err(|e| CliError::BadInput(format!("{place}: {e}")))?;
    let marks: [Point3; 4] = setup.marks.map(Point3::from);
    let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
    if !finite(setup.marks.as_flattened()) {
        return Err(bad("marks", &"values must be finite numbers"));
    }
    let goal = points(&setup.goal_image);
    let pre = setup.pre_grasp_image.as_ref().map(points);
    let goals = Goals::from_images(&setup.intrinsics, &marks, pre.as_ref(), &goal)
        .map_err(|e| bad(if pre.is_some() { "goal_image or pre_grasp_image" } else { "goal_image" }, &e))?;
    Controller::new(config(&setup), goals, setup.intrinsics, marks).map_err(|e| bad("config", &e))
}

/// Parses a frame line; on failure, names the field that fails.
fn frame_in(line: &str, n: usize) -> Result<FrameIn, CliError> {
    serde_json::from_str::<FrameIn>(line).map_err(|e| {
        let field = bad_field(line).map_or(String::new(), |f| format!("field `{f}`: "));
        // serde's message without its position (the stream's line number replaces it).
        let text = e.to_string();
        let what = text.rsplit_once(" at line ").map_or(text.as_str(), |(w, _)| w);
        CliError::BadInput(format!("line {n}, column {}: {field}{what}", e.column()))
    })
}

/// The first field of a frame line that does not parse as its type (a second, slow pass after an error).
fn bad_field(line: &str) -> Option<&'static str> {
    let v: serde_json::Value = serde_json::from_str(line).ok()?;
    let obj = v.as_object()?;
    let check = |name: &'static str, ok: bool| (obj.contains_key(name) && !ok).then_some(name);
    let get = |name: &str| obj.get(name).cloned().unwrap_or(serde_json::Value::Null);
    check("stamp_s", serde_json::from_value::<f64>(get("stamp_s")).is_ok())
        .or_else(|| {
            check("marks", serde_json::from_value::<Option<[Option<[f64; 2]>; 4]>>(get("marks")).is_ok())
        })
        .or_else(|| check("image", serde_json::from_value::<Option<String>>(get("image")).is_ok()))
        .or_else(|| (!obj.contains_key("stamp_s")).then_some("stamp_s"))
}

fn output(out: &Output) -> FrameOut {
    FrameOut {
        stamp_s: out.stamp_s,
        status: out.status.name(),
        phase: out.phase,
        twist: out.twist,
        error_px: out.error_px.is_finite().then_some(out.error_px),
        stop_reason: match out.status {
            Status::Stopped(r) => Some(r),
            _ => None,
        },
    }
}

/// One frame line (the `n`-th of the stream) through the controller.
pub fn step_line(c: &mut Controller, line: &str, n: usize) -> Result<FrameOut, CliError> {
    let f = frame_in(line, n)?;
    if !f.stamp_s.is_finite() {
        return Err(CliError::BadInput(format!("line {n}: field `stamp_s`: must be a finite number")));
    }
    let image;
    let observation = match (&f.marks, &f.image) {
        (Some(m), None) => {
            if !m.iter().flatten().all(|p| p.iter().all(|x| x.is_finite())) {
                return Err(CliError::BadInput(format!(
                    "line {n}: field `marks`: values must be finite numbers"
                )));
            }
            Observation::Marks(m.map(|p| p.map(Point2::from)))
        }
        (None, Some(path)) => {
            image = GrayImage::open(path)
                .map_err(|e| CliError::BadInput(format!("line {n}: field `image`: {e}")))?;
            Observation::Image(&image)
        }
        _ => {
            return Err(CliError::BadInput(format!(
                "line {n}: give exactly one of the fields `marks` and `image`"
            )));
        }
    };
    Ok(output(&c.on_frame(&Frame { stamp_s: f.stamp_s, observation, joints: None })))
}

/// Whether a write error means the reader went away (then the stream ends quietly).
fn closed(e: &std::io::Error) -> bool {
    e.kind() == std::io::ErrorKind::BrokenPipe
}

/// Runs the stream: the setup from `setup_path` or the first line, then one output line per frame line.
pub fn run(setup_path: Option<&str>) -> Result<(), CliError> {
    let mut reader = std::io::BufReader::with_capacity(1 << 16, std::io::stdin());
    let mut line = String::new();
    let mut n = 0usize;
    let read = |reader: &mut std::io::BufReader<std::io::Stdin>, line: &mut String| {
        line.clear();
        reader.read_line(line).map_err(|e| CliError::BadInput(format!("cannot read standard input: {e}")))
    };
    let mut c = match setup_path {
        Some(path) => controller(&crate::io::read_text(path)?, &format!("`{path}`"))?,
        None => {
            n += 1;
            if read(&mut reader, &mut line)? == 0 {
                return Err(CliError::BadInput(
                    "standard input is empty: give the setup as the first line".into(),
                ));
            }
            controller(&line, "line 1")?
        }
    };
    let stdout = std::io::stdout();
    let mut w = std::io::BufWriter::with_capacity(1 << 16, stdout.lock());
    let mut text = Vec::with_capacity(512);
    loop {
        if read(&mut reader, &mut line)? == 0 {
            break;
        }
        n += 1;
        if line.trim().is_empty() {
            continue;
        }
        let out = step_line(&mut c, &line, n)?;
        text.clear();
        serde_json::to_writer(&mut text, &out)
            .map_err(|e| CliError::Failed(format!("cannot encode the output: {e}")))?;
        text.push(b'\n');
        // Flush when no more input is waiting, so that an interactive caller gets each answer at once.
        let wrote =
            w.write_all(&text).and_then(|_| if reader.buffer().is_empty() { w.flush() } else { Ok(()) });
        match wrote {
            Err(e) if closed(&e) => return Ok(()),
            Err(e) => return Err(CliError::Failed(format!("cannot write standard output: {e}"))),
            Ok(()) => {}
        }
    }
    match w.flush() {
        Err(e) if !closed(&e) => Err(CliError::Failed(format!("cannot write standard output: {e}"))),
        _ => Ok(()),
    }
}

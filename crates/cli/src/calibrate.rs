//! `servograsp calibrate`: hand-eye calibration from robot and camera poses at `n` stations.
//!
//! Input (JSON): `{"setup": "eye-to-hand" | "eye-in-hand", "robot_poses": [base_T_gripper 4x4 row-major, ...],
//! "camera_poses": [camera_T_target 4x4 row-major, ...], "noise": {...} (optional)}`. Output (JSON), eye-to-hand:
//! `{"setup", "method", "gripper_T_target", "base_T_camera", "residuals", "noise", "warnings"}`; eye-in-hand:
//! `gripper_T_camera` and `base_T_target` in place of the two poses. Conventions: `docs/handeye.md`.

use crate::error::CliError;
use crate::io::{print_json, read_json};
use estimation::handeye::{self, HandEyeError, Method, NoiseModel, Options, Setup};
use geometry::Pose;
use geometry::se3::{from_rows, to_rows};
use serde::{Deserialize, Serialize};

/// Arguments of `servograsp calibrate`.
#[derive(clap::Args, Debug)]
pub struct CalibrateArgs {
    /// Input JSON file (`-` for standard input).
    #[arg(long)]
    pub input: String,
    /// `eye-to-hand` (fixed camera, target on the gripper) or `eye-in-hand` (camera on the gripper); overrides
    /// nothing: it must agree with the input's `setup` when both are given.
    #[arg(long)]
    pub setup: Option<String>,
    /// tsai-lenz, park-martin, horaud-dornaika, horaud-dornaika-nonlinear, daniilidis, dornaika-horaud, shah,
    /// li or maximum-likelihood.
    #[arg(long, default_value = "maximum-likelihood")]
    pub method: String,
}

/// Known per-axis noise levels (radians, metres) for the maximum-likelihood method.
#[derive(Deserialize, Serialize, Debug, Clone, Copy)]
#[serde(deny_unknown_fields)]
struct NoiseJson {
    robot_rotation_rad: f64,
    robot_translation_m: f64,
    camera_rotation_rad: f64,
    camera_translation_m: f64,
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
struct Input {
    setup: Option<String>,
    robot_poses: Vec<[[f64; 4]; 4]>,
    camera_poses: Vec<[[f64; 4]; 4]>,
    #[serde(default)]
    noise: Option<NoiseJson>,
}

#[derive(Serialize)]
struct StationJson {
    rotation_rad: f64,
    translation_m: f64,
}

#[derive(Serialize)]
struct ResidualsJson {
    rotation_rms_rad: f64,
    translation_rms_m: f64,
    rotation_max_rad: f64,
    translation_max_m: f64,
    per_station: Vec<StationJson>,
}

#[derive(Serialize)]
struct EyeToHandJson {
    setup: &'static str,
    method: &'static str,
    gripper_T_target: [[f64; 4]; 4],
    base_T_camera: [[f64; 4]; 4],
    residuals: ResidualsJson,
    noise: Option<NoiseJson>,
    warnings: Vec<String>,
}

#[derive(Serialize)]
struct EyeInHandJson {
    setup: &'static str,
    method: &'static str,
    gripper_T_camera: [[f64; 4]; 4],
    base_T_target: [[f64; 4]; 4],
    residuals: ResidualsJson,
    noise: Option<NoiseJson>,
    warnings: Vec<String>,
}

fn residuals_json(r: &handeye::Residuals) -> ResidualsJson {
    ResidualsJson {
        rotation_rms_rad: r.rotation_rms_rad,
        translation_rms_m: r.translation_rms_m,
        rotation_max_rad: r.rotation_max_rad,
        translation_max_m: r.translation_max_m,
        per_station: r
            .per_station
            .iter()
            .map(|s| StationJson { rotation_rad: s.rotation_rad, translation_m: s.translation_m })
            .collect(),
    }
}

fn noise_json(n: &Option<NoiseModel>) -> Option<NoiseJson> {
    n.map(|n| NoiseJson {
        robot_rotation_rad: n.robot_rotation_rad,
        robot_translation_m: n.robot_translation_m,
        camera_rotation_rad: n.camera_rotation_rad,
        camera_translation_m: n.camera_translation_m,
    })
}

fn poses(field: &str, rows: &[[[f64; 4]; 4]]) -> Result<Vec<Pose>, CliError> {
    rows.iter()
        .enumerate()
        .map(|(i, r)| from_rows(r).map_err(|e| CliError::field(&format!("{field}[{i}]"), e)))
        .collect()
}

fn setup_of(flag: Option<&str>, input: Option<&str>) -> Result<Setup, CliError> {
    let parse = |field: &str, s: &str| {
        Setup::from_name(s).ok_or_else(|| {
            CliError::field(field, format!("`{s}` is not a setup; use eye-to-hand or eye-in-hand"))
        })
    };
    match (flag, input) {
        (Some(f), Some(i)) => {
            let (a, b) = (parse("--setup", f)?, parse("setup", i)?);
            if a != b {
                return Err(CliError::field(
                    "setup",
                    format!("the input says `{i}` but --setup says `{f}`; make them agree"),
                ));
            }
            Ok(a)
        }
        (Some(f), None) => parse("--setup", f),
        (None, Some(i)) => parse("setup", i),
        (None, None) => Err(CliError::field(
            "setup",
            "missing: give \"setup\": \"eye-to-hand\" (fixed camera) or \"eye-in-hand\" (camera on the gripper), \
             or --setup",
        )),
    }
}

fn map_error(e: HandEyeError) -> CliError {
    match e {
        HandEyeError::Degenerate(_) => CliError::Failed(format!("calibration failed: {e}")),
        HandEyeError::NonFinite { which, index } => CliError::field(&format!("{which}_poses[{index}]"), &e),
        HandEyeError::LooksInverted { .. } => CliError::field("camera_poses", &e),
        _ => CliError::BadInput(format!("robot_poses/camera_poses: {e}")),
    }
}

/// Runs `servograsp calibrate`.
pub fn run(args: CalibrateArgs) -> Result<(), CliError> {
    let method = Method::from_name(&args.method).ok_or_else(|| {
        let names: Vec<&str> = Method::ALL.iter().map(|m| m.name()).collect();
        CliError::field(
            "--method",
            format!("`{}` is not a method; use one of {}", args.method, names.join(", ")),
        )
    })?;
    let input: Input = read_json(&args.input)?;
    let setup = setup_of(args.setup.as_deref(), input.setup.as_deref())?;
    let robot = poses("robot_poses", &input.robot_poses)?;
    let camera = poses("camera_poses", &input.camera_poses)?;
    let noise = match input.noise {
        Some(n) => {
            let v =
                [n.robot_rotation_rad, n.robot_translation_m, n.camera_rotation_rad, n.camera_translation_m];
            if v.iter().any(|x| !x.is_finite() || *x < 0.0) || v.iter().all(|x| *x == 0.0) {
                return Err(CliError::field("noise", "levels must be finite, non-negative and not all zero"));
            }
            Some(NoiseModel {
                robot_rotation_rad: n.robot_rotation_rad,
                robot_translation_m: n.robot_translation_m,
                camera_rotation_rad: n.camera_rotation_rad,
                camera_translation_m: n.camera_translation_m,
            })
        }
        None => None,
    };
    let options = Options { method, noise };
    let s = handeye::solve(setup, &robot, &camera, &options).map_err(map_error)?;
    let warnings: Vec<String> = s.warnings.iter().map(|w| w.to_string()).collect();
    for w in &warnings {
        eprintln!("servograsp: warning: {w}");
    }
    let residuals = residuals_json(&s.residuals);
    let noise = noise_json(&s.noise);
    match setup {
        Setup::EyeToHand => print_json(&EyeToHandJson {
            setup: setup.name(),
            method: method.name(),
            gripper_T_target: to_rows(&s.x),
            base_T_camera: to_rows(&s.z),
            residuals,
            noise,
            warnings,
        }),
        Setup::EyeInHand => print_json(&EyeInHandJson {
            setup: setup.name(),
            method: method.name(),
            gripper_T_camera: to_rows(&s.x),
            base_T_target: to_rows(&s.z),
            residuals,
            noise,
            warnings,
        }),
    }
}

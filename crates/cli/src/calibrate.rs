//! `servograsp calibrate`: hand-eye calibration from robot and camera poses at `n` stations.
//!
//! Input (JSON): `{"setup": "eye-to-hand" | "eye-in-hand", "robot_poses": [base_T_gripper 4x4 row-major, ...],
//! "camera_poses": [camera_T_target 4x4 row-major, ...], "noise": {...} (optional)}`. Output (JSON), eye-to-hand:
//! `{"setup", "method", "gripper_T_target", "base_T_camera", "residuals", "noise", "warnings"}`; eye-in-hand:
//! `gripper_T_camera` and `base_T_target` in place of the two poses. Conventions: `docs/handeye.md`.

use crate::error::CliError;
use crate::io::{parse_json, place_of, print_json, read_text};
use estimation::handeye::{self, HandEyeError, Method, NoiseModel, Options, Setup};
use geometry::Pose;
use geometry::se3::{from_rows, to_rows};
use serde::{Deserialize, Serialize};

/// Arguments of `servograsp calibrate`.
#[derive(clap::Args, Debug)]
pub struct CalibrateArgs {
    /// Input JSON file (`-` for standard input).
    #[arg(long, required_unless_present = "simulate", conflicts_with = "simulate")]
    pub input: Option<String>,
    /// Run a simulated eye-to-hand calibration on a scenario instead (`sim::calibration`): prints the
    /// same names plus `marks_in_gripper` and the errors against the simulation's truth.
    #[arg(long)]
    pub simulate: bool,
    /// Scenario TOML for `--simulate` (default: the built-in default scenario).
    #[arg(long, requires = "simulate")]
    pub scenario: Option<String>,
    /// Number of stations for `--simulate`.
    #[arg(long, default_value_t = 20, requires = "simulate")]
    pub stations: usize,
    /// Seed of the stations and the noise for `--simulate`.
    #[arg(long, default_value_t = 1, requires = "simulate")]
    pub seed: u64,
    /// Pixel noise per coordinate for `--simulate` (px; default: the scenario's `camera.noise_px`).
    #[arg(long, requires = "simulate")]
    pub noise_px: Option<f64>,
    /// With `--simulate`: render frames and detect the marks (`vision::marks`) instead of noisy analytic
    /// projections.
    #[arg(long, requires = "simulate")]
    pub render: bool,
    /// With `--simulate`: keep the scenario's intrinsics guess instead of estimating the intrinsics from the
    /// stations' motion (the bundle adjustment `estimation::handeye::selfcal`, the default).
    #[arg(long, requires = "simulate")]
    pub fixed_intrinsics: bool,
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

/// The target's image points, for the final refinement on reprojection error.
#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
struct ImagePointsJson {
    intrinsics: geometry::Intrinsics,
    /// Target points in the target frame (metres).
    target_points: Vec<[f64; 3]>,
    /// Per station, the pixel `[u, v]` of every target point, or `null` when not seen.
    pixels: Vec<Vec<Option<[f64; 2]>>>,
    /// Pixel noise per coordinate (pixels).
    #[serde(default = "one")]
    pixel_sigma: f64,
    /// Estimate the intrinsics with the two unknowns (`estimation::handeye::selfcal`), `intrinsics` being
    /// the start; the robot poses are then held fixed.
    #[serde(default)]
    estimate_intrinsics: bool,
}

fn one() -> f64 {
    1.0
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
struct Input {
    setup: Option<String>,
    robot_poses: Vec<[[f64; 4]; 4]>,
    camera_poses: Vec<[[f64; 4]; 4]>,
    #[serde(default)]
    noise: Option<NoiseJson>,
    #[serde(default)]
    image_points: Option<ImagePointsJson>,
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

/// The two unknown poses of a setup, under the setup's names.
#[derive(Serialize)]
#[serde(untagged)]
pub enum SetupPoses {
    /// Fixed camera, target on the gripper.
    EyeToHand {
        /// `X`.
        gripper_T_target: [[f64; 4]; 4],
        /// `Z`.
        base_T_camera: [[f64; 4]; 4],
    },
    /// Camera on the gripper.
    EyeInHand {
        /// `X`.
        gripper_T_camera: [[f64; 4]; 4],
        /// `Z`.
        base_T_target: [[f64; 4]; 4],
    },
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

/// The image points, checked: the start intrinsics, the target points and the pixels.
type Checked = (geometry::Intrinsics, Vec<geometry::Point3>, Vec<Vec<Option<geometry::Point2>>>);

/// Checks the image points against the stations.
fn checked_image_points(robot: &[Pose], ip: &ImagePointsJson) -> Result<Checked, CliError> {
    let k = ip.intrinsics;
    if ![k.fx, k.fy, k.cx, k.cy, k.skew].iter().all(|v| v.is_finite()) || k.fx <= 0.0 || k.fy <= 0.0 {
        return Err(CliError::field(
            "image_points.intrinsics",
            "fx, fy must be positive and all entries finite",
        ));
    }
    if !k.distortion.is_none() {
        return Err(CliError::field(
            "image_points.intrinsics.distortion",
            "lens distortion is not modelled here: undistort the pixels first and drop the key",
        ));
    }
    if ip.pixels.len() != robot.len() {
        return Err(CliError::field(
            "image_points.pixels",
            format!("{} lists for {} stations: give one list per station", ip.pixels.len(), robot.len()),
        ));
    }
    if let Some(i) = ip.pixels.iter().position(|p| p.len() != ip.target_points.len()) {
        return Err(CliError::field(
            &format!("image_points.pixels[{i}]"),
            format!(
                "{} pixels for {} target points (use null for unseen points)",
                ip.pixels[i].len(),
                ip.target_points.len()
            ),
        ));
    }
    if ip.pixels.iter().flatten().all(|p| p.is_none()) {
        return Err(CliError::field(
            "image_points.pixels",
            "no pixel is given (every entry is null): give the pixels of the target points seen, or drop image_points",
        ));
    }
    if let Some((i, _)) = ip
        .pixels
        .iter()
        .enumerate()
        .find(|(_, st)| st.iter().flatten().any(|p| !p.iter().all(|v| v.is_finite())))
    {
        return Err(CliError::field(&format!("image_points.pixels[{i}]"), "a pixel is not a finite number"));
    }
    if !(ip.pixel_sigma.is_finite() && ip.pixel_sigma > 0.0) {
        return Err(CliError::field("image_points.pixel_sigma", "must be a positive number of pixels"));
    }
    let intrinsics = geometry::Intrinsics { width: 0, height: 0, ..k };
    let points = ip.target_points.iter().map(|p| geometry::Point3::new(p[0], p[1], p[2])).collect();
    let pixels = ip
        .pixels
        .iter()
        .map(|st| st.iter().map(|p| p.map(|p| geometry::Point2::new(p[0], p[1]))).collect())
        .collect();
    Ok((intrinsics, points, pixels))
}

/// What the pixels give: the two unknowns, the RMS and, when estimated, the intrinsics and their sigmas.
struct OnPixels {
    x: Pose,
    z: Pose,
    rms_pixels: f64,
    intrinsics: Option<([f64; 4], [f64; 4])>,
}

/// The final refinement on the target's pixels: with a fixed `K` (robot poses free within the given robot
/// noise, else fixed), or with `K` estimated (`estimate_intrinsics`, robot poses fixed).
fn refine_on_pixels(
    setup: Setup,
    robot: &[Pose],
    ip: &ImagePointsJson,
    noise: Option<&NoiseModel>,
    s: &handeye::Solution,
) -> Result<OnPixels, CliError> {
    let (intrinsics, points, pixels) = checked_image_points(robot, ip)?;
    let images = handeye::reprojection::ImagePoints {
        intrinsics: &intrinsics,
        target_points: &points,
        pixels: &pixels,
        pixel_sigma: ip.pixel_sigma,
    };
    if ip.estimate_intrinsics {
        let unknowns = handeye::selfcal::Unknowns::default();
        let r = handeye::selfcal::calibrate(setup, robot, &images, (s.x, s.z), &unknowns).map_err(
            |e| match e {
                handeye::selfcal::SelfCalError::BehindCamera => {
                    CliError::Failed(format!("calibration failed: {e}"))
                }
                e => CliError::field("image_points.estimate_intrinsics", e),
            },
        )?;
        let k = r.intrinsics;
        let intrinsics = Some(([k.fx, k.fy, k.cx, k.cy], r.intrinsics_sigma));
        return Ok(OnPixels { x: r.x, z: r.z, rms_pixels: r.rms_pixels, intrinsics });
    }
    let robot_noise = noise.map(|n| (n.robot_rotation_rad, n.robot_translation_m)).unwrap_or((0.0, 0.0));
    let r = handeye::reprojection::refine(setup, robot, &images, robot_noise, (s.x, s.z))
        .map_err(|e| CliError::field("image_points", e))?;
    Ok(OnPixels { x: r.x, z: r.z, rms_pixels: r.rms_pixels, intrinsics: None })
}

/// The stated noise levels, checked.
fn parse_noise(noise: Option<NoiseJson>) -> Result<Option<NoiseModel>, CliError> {
    Ok(match noise {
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
    })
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
    if args.simulate {
        if args.setup.as_deref().is_some_and(|s| s != "eye-to-hand") {
            return Err(CliError::field("--setup", "--simulate runs the eye-to-hand setup only"));
        }
        if method != Method::MaximumLikelihood {
            return Err(CliError::field("--method", "--simulate uses maximum-likelihood only"));
        }
        return simulate(&args);
    }
    let path = args.input.as_deref().unwrap_or("-");
    let answer = answer(&read_text(path)?, &place_of(path), args.setup.as_deref(), method)?;
    print_json(&answer)?;
    // Warnings (also in the output) go to stderr only on success, so that an error stays one line.
    for w in answer.warnings() {
        eprintln!("servograsp: warning: {w}");
    }
    Ok(())
}

/// The answer of `calibrate`: the two unknown poses of the setup, the residuals and the data warnings.
#[derive(Serialize)]
pub struct Calibration {
    setup: &'static str,
    method: &'static str,
    #[serde(flatten)]
    poses: SetupPoses,
    residuals: ResidualsJson,
    noise: Option<NoiseJson>,
    /// RMS reprojection error after the refinement on image points (pixels), when they were given.
    #[serde(skip_serializing_if = "Option::is_none")]
    reprojection_rms_px: Option<f64>,
    /// The intrinsics estimated with the unknowns `[fx, fy, cx, cy]` (`image_points.estimate_intrinsics`).
    #[serde(skip_serializing_if = "Option::is_none")]
    intrinsics_estimated: Option<[f64; 4]>,
    /// Their standard deviations at `pixel_sigma` (px).
    #[serde(skip_serializing_if = "Option::is_none")]
    intrinsics_sigma_px: Option<[f64; 4]>,
    warnings: Vec<String>,
}

impl Calibration {
    /// The warnings on the data (also in the answer).
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }
}

/// The answer of `calibrate` with `method` to an input document read from `place` (`setup_flag`: the
/// `--setup` flag), once the quality gates on the pose-level and pixel-level residuals have passed.
pub fn answer(
    text: &str,
    place: &str,
    setup_flag: Option<&str>,
    method: Method,
) -> Result<Calibration, CliError> {
    let input: Input = parse_json(text, place)?;
    let setup = setup_of(setup_flag, input.setup.as_deref())?;
    let robot = poses("robot_poses", &input.robot_poses)?;
    let camera = poses("camera_poses", &input.camera_poses)?;
    let noise = parse_noise(input.noise)?;
    let options = Options { method, noise };
    let mut s = handeye::solve(setup, &robot, &camera, &options).map_err(map_error)?;
    let mut reprojection_rms_px = None;
    let mut intrinsics = None;
    if let Some(ip) = &input.image_points {
        let refined = refine_on_pixels(setup, &robot, ip, noise.as_ref(), &s)?;
        reprojection_rms_px = Some(refined.rms_pixels);
        intrinsics = refined.intrinsics;
        s.x = refined.x;
        s.z = refined.z;
        s.residuals = handeye::station_residuals(setup, &robot, &camera, &s.x, &s.z);
    }
    let untrusted =
        |e: estimation::quality::QualityError| CliError::Failed(format!("calibration not trusted: {e}"));
    estimation::quality::check_handeye(&s.residuals, noise.as_ref()).map_err(untrusted)?;
    if let (Some(rms), Some(ip)) = (reprojection_rms_px, &input.image_points) {
        estimation::quality::check_handeye_pixels(rms, ip.pixel_sigma).map_err(untrusted)?;
    }
    let warnings: Vec<String> = s.warnings.iter().map(|w| w.to_string()).collect();
    let (x, z) = (to_rows(&s.x), to_rows(&s.z));
    let poses = match setup {
        Setup::EyeToHand => SetupPoses::EyeToHand { gripper_T_target: x, base_T_camera: z },
        Setup::EyeInHand => SetupPoses::EyeInHand { gripper_T_camera: x, base_T_target: z },
    };
    Ok(Calibration {
        setup: setup.name(),
        method: method.name(),
        poses,
        residuals: residuals_json(&s.residuals),
        noise: noise_json(&s.noise),
        reprojection_rms_px,
        intrinsics_estimated: intrinsics.map(|k| k.0),
        intrinsics_sigma_px: intrinsics.map(|k| k.1),
        warnings,
    })
}

#[derive(Serialize)]
struct ErrorsJson {
    marks_m: [f64; 4],
    marks_rms_m: f64,
    gripper_T_target_deg: f64,
    gripper_T_target_m: f64,
    base_T_camera_deg: f64,
    base_T_camera_m: f64,
    /// The final intrinsics (estimated, or the guess) minus the true ones `[fx, fy, cx, cy]` (px).
    intrinsics_px: [f64; 4],
}

#[derive(Serialize)]
struct SimulatedJson {
    setup: &'static str,
    method: &'static str,
    scenario: String,
    stations: usize,
    seed: u64,
    pixel_noise_px: f64,
    observation: &'static str,
    /// The marks in the gripper frame `B_j` (m): what `servograsp run --calibrate` uses.
    marks_in_gripper: [[f64; 3]; 4],
    /// The marks in their own (target) frame (m).
    marks_in_target: [[f64; 3]; 4],
    gripper_T_target: [[f64; 4]; 4],
    base_T_camera: [[f64; 4]; 4],
    residuals: ResidualsJson,
    #[serde(skip_serializing_if = "Option::is_none")]
    reprojection_rms_px: Option<f64>,
    /// The intrinsics the pose estimator used (the controller's guess) `[fx, fy, cx, cy]`.
    intrinsics_used: [f64; 4],
    /// The intrinsics estimated from the stations' motion `[fx, fy, cx, cy]` (absent with
    /// `--fixed-intrinsics`).
    #[serde(skip_serializing_if = "Option::is_none")]
    intrinsics_estimated: Option<[f64; 4]>,
    /// Their standard deviations (px).
    #[serde(skip_serializing_if = "Option::is_none")]
    intrinsics_sigma_px: Option<[f64; 4]>,
    errors: ErrorsJson,
    warnings: Vec<String>,
}

/// `servograsp calibrate --simulate`.
fn simulate(args: &CalibrateArgs) -> Result<(), CliError> {
    use sim::calibration::{CalibrationError, CalibrationOptions, Observation};
    let scenario = match &args.scenario {
        Some(path) => crate::io::read_scenario(path)?,
        None => sim::scenario::Scenario::default(),
    };
    let observation = if args.render { Observation::Rendered } else { Observation::Analytic };
    let options = CalibrationOptions {
        stations: args.stations,
        seed: args.seed,
        pixel_noise_px: args.noise_px.unwrap_or(scenario.camera.noise_px),
        observation,
        intrinsics_from_motion: !args.fixed_intrinsics,
        ..CalibrationOptions::default()
    };
    let c = sim::world::calibrate(&scenario, &options).map_err(|e| match e {
        CalibrationError::BadOptions(m) => CliError::BadInput(m.to_string()),
        CalibrationError::Sim(e) => CliError::BadInput(format!("scenario: {e}")),
        e => CliError::Failed(format!("simulated calibration failed: {e}")),
    })?;
    let p3 = |p: &[geometry::Point3; 4]| p.map(|p| [p.x, p.y, p.z]);
    let k = c.intrinsics;
    print_json(&SimulatedJson {
        setup: Setup::EyeToHand.name(),
        method: Method::MaximumLikelihood.name(),
        scenario: scenario.name.clone(),
        stations: c.stations.len(),
        seed: args.seed,
        pixel_noise_px: options.pixel_noise_px,
        observation: if args.render { "rendered" } else { "analytic" },
        marks_in_gripper: p3(&c.marks_in_gripper),
        marks_in_target: p3(&c.marks_in_target),
        gripper_T_target: to_rows(&c.gripper_T_target),
        base_T_camera: to_rows(&c.base_T_camera),
        residuals: residuals_json(&c.residuals),
        reprojection_rms_px: c.reprojection_rms_px,
        intrinsics_used: [k.fx, k.fy, k.cx, k.cy],
        intrinsics_estimated: c.estimated_intrinsics.map(|k| [k.fx, k.fy, k.cx, k.cy]),
        intrinsics_sigma_px: c.intrinsics_sigma_px,
        errors: ErrorsJson {
            marks_m: c.errors.marks_m,
            marks_rms_m: c.errors.marks_rms_m,
            gripper_T_target_deg: c.errors.gripper_T_target_rad.to_degrees(),
            gripper_T_target_m: c.errors.gripper_T_target_m,
            base_T_camera_deg: c.errors.base_T_camera_rad.to_degrees(),
            base_T_camera_m: c.errors.base_T_camera_m,
            intrinsics_px: c.errors.intrinsics_px,
        },
        warnings: c.warnings.clone(),
    })?;
    for w in &c.warnings {
        eprintln!("servograsp: warning: {w}");
    }
    Ok(())
}

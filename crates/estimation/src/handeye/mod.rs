//! Hand-eye calibration: where the camera is and where the target (the gripper's marks) is, from robot poses and
//! camera poses at `n` stations.
//!
//! # Conventions
//! `a_T_b` maps frame-`b` coordinates into frame `a` (`X_a = a_T_b X_b`). Inputs at station `i`:
//! `base_T_gripper_i` from the robot and `camera_T_target_i` from the camera's pose estimator (PnP on the
//! target's marks).
//!
//! - **Eye-to-hand** (the paper's setup: fixed camera, target on the gripper): unknowns `gripper_T_target` (the
//!   marks' geometry in the gripper frame) and `base_T_camera`, with
//!   `base_T_gripper_i · gripper_T_target = base_T_camera · camera_T_target_i`.
//! - **Eye-in-hand** (camera on the gripper, target fixed in the world): unknowns `gripper_T_camera` and
//!   `base_T_target`, with `base_T_gripper_i · gripper_T_camera · camera_T_target_i = base_T_target`.
//!
//! Both are `A_i X = Z B_i` (Dornaika–Horaud 1998) with `A_i = base_T_gripper_i` and: eye-to-hand
//! `X = gripper_T_target`, `Z = base_T_camera`, `B_i = camera_T_target_i`; eye-in-hand `X = gripper_T_camera`,
//! `Z = base_T_target`, `B_i = camera_T_target_i⁻¹`.
//!
//! OpenCV's `calibrateHandEye(R_gripper2base, t_gripper2base, R_target2cam, t_target2cam)`: "gripper2base" is
//! `base_T_gripper`, "target2cam" is `camera_T_target`, and its output "cam2gripper" is `gripper_T_camera`
//! (eye-in-hand). For eye-to-hand OpenCV asks for `gripper_T_base` in place of `base_T_gripper` and returns
//! `base_T_camera`.
//!
//! # Methods
//! Relative-motion (`A X = X B`, all pairs of stations) methods: [`Method::TsaiLenz`], [`Method::ParkMartin`],
//! [`Method::HoraudDornaika`], [`Method::HoraudDornaikaNonlinear`], [`Method::Daniilidis`]; the second unknown
//! is then recovered from the stations. Station (`A X = Z B`) methods: [`Method::DornaikaHoraud`],
//! [`Method::Shah`], [`Method::Li`], and [`Method::MaximumLikelihood`] (the default), which refines
//! Dornaika–Horaud by maximum likelihood with noise on both pose sets (see [`ml`]).
//!
//! # Example
//! ```
//! use estimation::handeye::{calibrate_eye_to_hand, synthetic, Method, Setup};
//! let data = synthetic::stations(Setup::EyeToHand, 20, &synthetic::NOISE_FREE, 7);
//! let cal = calibrate_eye_to_hand(&data.robot_poses, &data.camera_poses, Method::MaximumLikelihood).unwrap();
//! let (rot, trans) = geometry::se3::distance(&cal.gripper_T_target, &data.x);
//! assert!(rot < 1e-9 && trans < 1e-9);
//! ```

mod axxb;
mod axzb;
mod checks;
pub mod ml;
mod quat;
pub mod reprojection;
pub mod selfcal;
pub mod synthetic;

use geometry::Pose;
use std::fmt;

pub use checks::{Residuals, StationResidual};

/// Which calibration problem: where the camera sits and what moves with the gripper.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Setup {
    /// Fixed camera watching a target carried by the gripper (the paper's setup).
    EyeToHand,
    /// Camera carried by the gripper, target fixed in the world.
    EyeInHand,
}

impl Setup {
    /// The command-line name: `eye-to-hand` or `eye-in-hand`.
    pub fn name(self) -> &'static str {
        match self {
            Setup::EyeToHand => "eye-to-hand",
            Setup::EyeInHand => "eye-in-hand",
        }
    }

    /// The setup of a command-line name.
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "eye-to-hand" => Some(Setup::EyeToHand),
            "eye-in-hand" => Some(Setup::EyeInHand),
            _ => None,
        }
    }
}

/// A hand-eye calibration method.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Tsai–Lenz 1989 (`A X = X B`, modified Rodrigues vectors, all pairs).
    TsaiLenz,
    /// Park–Martin 1994 (`A X = X B`, rotation logarithms, orthogonal Procrustes).
    ParkMartin,
    /// Horaud–Dornaika 1995 closed form (`A X = X B`, quaternion eigenvector).
    HoraudDornaika,
    /// Horaud–Dornaika 1995 nonlinear (`A X = X B`, rotation and translation jointly, LM).
    HoraudDornaikaNonlinear,
    /// Daniilidis 1999 (`A X = X B`, dual quaternions).
    Daniilidis,
    /// Dornaika–Horaud 1998 closed form (`A X = Z B`, quaternions, both rotations at once).
    DornaikaHoraud,
    /// Shah 2013 (`A X = Z B`, Kronecker product).
    Shah,
    /// Li, Wang and Wu 2010 (`A X = Z B`, Kronecker product, rotations and translations in one system).
    Li,
    /// Maximum likelihood on `A X = Z B` with noise on both pose sets, from Dornaika–Horaud (the default).
    MaximumLikelihood,
}

impl Method {
    /// Every method, in the order of the docs.
    pub const ALL: [Method; 9] = [
        Method::TsaiLenz,
        Method::ParkMartin,
        Method::HoraudDornaika,
        Method::HoraudDornaikaNonlinear,
        Method::Daniilidis,
        Method::DornaikaHoraud,
        Method::Shah,
        Method::Li,
        Method::MaximumLikelihood,
    ];

    /// The command-line name (`tsai-lenz`, `park-martin`, `horaud-dornaika`, ...).
    pub fn name(self) -> &'static str {
        match self {
            Method::TsaiLenz => "tsai-lenz",
            Method::ParkMartin => "park-martin",
            Method::HoraudDornaika => "horaud-dornaika",
            Method::HoraudDornaikaNonlinear => "horaud-dornaika-nonlinear",
            Method::Daniilidis => "daniilidis",
            Method::DornaikaHoraud => "dornaika-horaud",
            Method::Shah => "shah",
            Method::Li => "li",
            Method::MaximumLikelihood => "maximum-likelihood",
        }
    }

    /// The method of a command-line name.
    pub fn from_name(name: &str) -> Option<Self> {
        Method::ALL.into_iter().find(|m| m.name() == name)
    }
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Per-axis standard deviations of the pose noise (radians, metres): a measured pose `(R, t)` is the true one
/// as `(R exp([w]×), t + n)`, `w ~ N(0, σ_r² I)`, `n ~ N(0, σ_t² I)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseModel {
    /// Robot rotation noise (rad per axis).
    pub robot_rotation_rad: f64,
    /// Robot translation noise (m per axis).
    pub robot_translation_m: f64,
    /// Camera rotation noise (rad per axis).
    pub camera_rotation_rad: f64,
    /// Camera translation noise (m per axis).
    pub camera_translation_m: f64,
}

/// Options of a calibration beyond the method.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Options {
    /// The method.
    pub method: Method,
    /// Known noise levels for [`Method::MaximumLikelihood`]; `None` estimates them from the data.
    pub noise: Option<NoiseModel>,
}

impl Default for Options {
    fn default() -> Self {
        Options { method: Method::MaximumLikelihood, noise: None }
    }
}

/// Why a calibration cannot be done.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HandEyeError {
    /// Fewer stations than the minimum.
    #[error(
        "{given} stations given, at least {needed} are needed (2 motions with non-parallel rotation axes)"
    )]
    TooFewStations {
        /// Stations given.
        given: usize,
        /// The minimum.
        needed: usize,
    },
    /// Robot and camera pose lists of different lengths.
    #[error("{robot} robot poses but {camera} camera poses: give one of each per station")]
    LengthMismatch {
        /// Robot poses.
        robot: usize,
        /// Camera poses.
        camera: usize,
    },
    /// A pose with a NaN or infinite entry.
    #[error("{which} pose {index} has a non-finite entry")]
    NonFinite {
        /// `robot` or `camera`.
        which: &'static str,
        /// Station index (from 0).
        index: usize,
    },
    /// The robot barely rotates between stations.
    #[error(
        "the gripper rotates by at most {max_deg:.3} deg between stations; rotate it by 10-45 deg about \
         at least two different axes"
    )]
    NoRotation {
        /// Largest rotation between two stations (degrees).
        max_deg: f64,
    },
    /// All rotation axes (nearly) parallel: one rotation angle of the unknowns is not observable.
    #[error(
        "the rotation axes between stations are {spread_deg:.3} deg apart at most (nearly parallel); rotate \
         the gripper about at least two clearly different axes"
    )]
    ParallelAxes {
        /// The spread of the rotation axes (degrees; the angle between them for two axes).
        spread_deg: f64,
    },
    /// The robot and camera motions do not match for any unknowns (different rotation angles).
    #[error(
        "robot and camera motions do not match (median rotation-angle difference {median_deg:.2} deg): \
         check that the i-th camera pose was taken at the i-th robot pose and that both are in radians/metres"
    )]
    MotionsDoNotMatch {
        /// Median over motions of `|θ_A − θ_B|` (degrees).
        median_deg: f64,
    },
    /// The camera poses fit the other convention: they look inverted relative to the robot poses.
    #[error(
        "the camera poses look inverted for {setup}: give camera_T_target (target coordinates into the \
         camera frame) and base_T_gripper, or use the other setup ({other})"
    )]
    LooksInverted {
        /// The setup asked for.
        setup: &'static str,
        /// The other setup.
        other: &'static str,
    },
    /// A solver met a numerically singular system.
    #[error("degenerate data: {0}")]
    Degenerate(&'static str),
}

/// Something suspicious about the data that did not stop the calibration.
#[derive(Debug, Clone, PartialEq)]
pub enum HandEyeWarning {
    /// Few stations: the result is sensitive to noise.
    FewStations {
        /// Stations given.
        given: usize,
    },
    /// Rotation axes close to parallel: one rotation angle is poorly determined.
    SmallAxisSpread {
        /// The spread of the rotation axes (degrees).
        spread_deg: f64,
    },
    /// Small rotations between stations: the rotations are poorly determined.
    SmallRotations {
        /// Largest rotation between two stations (degrees).
        max_deg: f64,
    },
    /// A station whose residual is far above the others' (a wrong pose, a mismatched image).
    OutlierStation {
        /// Station index (from 0).
        index: usize,
        /// Its rotation residual (radians).
        rotation_rad: f64,
        /// Its translation residual (metres).
        translation_m: f64,
    },
}

impl fmt::Display for HandEyeWarning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            HandEyeWarning::FewStations { given } => {
                write!(f, "only {given} stations: use 10-20 for a result robust to noise")
            }
            HandEyeWarning::SmallAxisSpread { spread_deg } => write!(
                f,
                "rotation axes only {spread_deg:.1} deg apart: one rotation angle is poorly determined; \
                 rotate about more different axes"
            ),
            HandEyeWarning::SmallRotations { max_deg } => write!(
                f,
                "rotations between stations reach only {max_deg:.1} deg: use 10-45 deg for accurate rotations"
            ),
            HandEyeWarning::OutlierStation { index, rotation_rad, translation_m } => write!(
                f,
                "station {index} is an outlier (residual {:.3} deg, {:.2} mm, far above the median): check its \
                 robot and camera poses, or drop it",
                rotation_rad.to_degrees(),
                translation_m * 1e3
            ),
        }
    }
}

/// The result of an eye-to-hand calibration.
#[derive(Debug, Clone)]
pub struct EyeToHand {
    /// The target (marks) in the gripper frame: maps target coordinates into the gripper frame.
    pub gripper_T_target: Pose,
    /// The camera in the robot base frame: maps camera coordinates into the base frame.
    pub base_T_camera: Pose,
    /// How well `base_T_camera⁻¹ · base_T_gripper_i · gripper_T_target` reproduces `camera_T_target_i`.
    pub residuals: Residuals,
    /// Suspicious data that did not stop the calibration.
    pub warnings: Vec<HandEyeWarning>,
    /// Noise levels used by [`Method::MaximumLikelihood`] (estimated unless given); `None` for other methods.
    pub noise: Option<NoiseModel>,
}

/// The result of an eye-in-hand calibration.
#[derive(Debug, Clone)]
pub struct EyeInHand {
    /// The camera in the gripper frame: maps camera coordinates into the gripper frame.
    pub gripper_T_camera: Pose,
    /// The target in the robot base frame: maps target coordinates into the base frame.
    pub base_T_target: Pose,
    /// How well `gripper_T_camera⁻¹ · base_T_gripper_i⁻¹ · base_T_target` reproduces `camera_T_target_i`.
    pub residuals: Residuals,
    /// Suspicious data that did not stop the calibration.
    pub warnings: Vec<HandEyeWarning>,
    /// Noise levels used by [`Method::MaximumLikelihood`] (estimated unless given); `None` for other methods.
    pub noise: Option<NoiseModel>,
}

/// Eye-to-hand calibration from `base_T_gripper_i` and `camera_T_target_i` (one of each per station).
pub fn calibrate_eye_to_hand(
    robot_poses: &[Pose],
    camera_poses: &[Pose],
    method: Method,
) -> Result<EyeToHand, HandEyeError> {
    calibrate_eye_to_hand_with(robot_poses, camera_poses, &Options { method, noise: None })
}

/// Eye-to-hand calibration with [`Options`].
pub fn calibrate_eye_to_hand_with(
    robot_poses: &[Pose],
    camera_poses: &[Pose],
    options: &Options,
) -> Result<EyeToHand, HandEyeError> {
    let s = solve(Setup::EyeToHand, robot_poses, camera_poses, options)?;
    Ok(EyeToHand {
        gripper_T_target: s.x,
        base_T_camera: s.z,
        residuals: s.residuals,
        warnings: s.warnings,
        noise: s.noise,
    })
}

/// Eye-in-hand calibration from `base_T_gripper_i` and `camera_T_target_i` (one of each per station).
pub fn calibrate_eye_in_hand(
    robot_poses: &[Pose],
    camera_poses: &[Pose],
    method: Method,
) -> Result<EyeInHand, HandEyeError> {
    calibrate_eye_in_hand_with(robot_poses, camera_poses, &Options { method, noise: None })
}

/// Eye-in-hand calibration with [`Options`].
pub fn calibrate_eye_in_hand_with(
    robot_poses: &[Pose],
    camera_poses: &[Pose],
    options: &Options,
) -> Result<EyeInHand, HandEyeError> {
    let s = solve(Setup::EyeInHand, robot_poses, camera_poses, options)?;
    Ok(EyeInHand {
        gripper_T_camera: s.x,
        base_T_target: s.z,
        residuals: s.residuals,
        warnings: s.warnings,
        noise: s.noise,
    })
}

/// The solution of `A_i X = Z B_i` with its diagnostics (see the module doc for `X`, `Z` of each setup).
#[derive(Debug, Clone)]
pub struct Solution {
    /// `X`: `gripper_T_target` (eye-to-hand) or `gripper_T_camera` (eye-in-hand).
    pub x: Pose,
    /// `Z`: `base_T_camera` (eye-to-hand) or `base_T_target` (eye-in-hand).
    pub z: Pose,
    /// Camera-side residuals per station.
    pub residuals: Residuals,
    /// Warnings.
    pub warnings: Vec<HandEyeWarning>,
    /// Noise levels used by the maximum-likelihood method.
    pub noise: Option<NoiseModel>,
}

/// Solves either setup: checks the data, runs the method, computes residuals and warnings.
pub fn solve(
    setup: Setup,
    robot_poses: &[Pose],
    camera_poses: &[Pose],
    options: &Options,
) -> Result<Solution, HandEyeError> {
    let a = robot_poses;
    let b: Vec<Pose> = match setup {
        Setup::EyeToHand => camera_poses.to_vec(),
        Setup::EyeInHand => camera_poses.iter().map(|p| p.inverse()).collect(),
    };
    let mut warnings = checks::check(setup, a, &b, camera_poses)?;
    let b_inverted = setup == Setup::EyeInHand;
    let mut noise = None;
    let (x, z) = match options.method {
        Method::TsaiLenz | Method::ParkMartin | Method::HoraudDornaika | Method::HoraudDornaikaNonlinear => {
            let m = axxb::motions(a, &b);
            let rx = match options.method {
                Method::TsaiLenz => axxb::tsai_rotation(&m)?,
                Method::ParkMartin => axxb::park_rotation(&m)?,
                _ => axxb::horaud_rotation(&m)?,
            };
            let tx = axxb::translation(&m, &rx)?;
            let mut x = Pose::from_parts(tx.into(), quat::of_rotation(&rx));
            if options.method == Method::HoraudDornaikaNonlinear {
                x = axxb::horaud_nonlinear(&m, &x);
            }
            (x, axxb::z_from_x(a, &b, &x))
        }
        Method::Daniilidis => {
            let m = axxb::motions(a, &b);
            let x = axxb::daniilidis(&m)?;
            (x, axxb::z_from_x(a, &b, &x))
        }
        Method::DornaikaHoraud => axzb::dornaika_horaud(a, &b)?,
        Method::Shah => axzb::shah(a, &b)?,
        Method::Li => axzb::li(a, &b)?,
        Method::MaximumLikelihood => {
            let init = axzb::dornaika_horaud(a, &b)?;
            let (x, z, used) = ml::refine(a, &b, b_inverted, init, options.noise.as_ref());
            noise = Some(used);
            (x, z)
        }
    };
    let all_finite =
        |p: &Pose| p.translation.vector.iter().chain(p.rotation.coords.iter()).all(|v| v.is_finite());
    if !all_finite(&x) || !all_finite(&z) {
        return Err(HandEyeError::Degenerate("the solver returned a non-finite result"));
    }
    let residuals = checks::residuals(a, &b, &x, &z, b_inverted);
    warnings.extend(checks::outliers(&residuals));
    Ok(Solution { x, z, residuals, warnings, noise })
}

/// Per-station residuals of given unknowns (`X`, `Z` as in [`Solution`]) against the measured camera poses.
pub fn station_residuals(
    setup: Setup,
    robot_poses: &[Pose],
    camera_poses: &[Pose],
    x: &Pose,
    z: &Pose,
) -> Residuals {
    let b: Vec<Pose> = match setup {
        Setup::EyeToHand => camera_poses.to_vec(),
        Setup::EyeInHand => camera_poses.iter().map(|p| p.inverse()).collect(),
    };
    checks::residuals(robot_poses, &b, x, z, setup == Setup::EyeInHand)
}

#[cfg(test)]
mod tests;

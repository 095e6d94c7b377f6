//! A simulated eye-to-hand calibration run: the arm visits `N` stations, the fixed camera images the
//! gripper's marks, the project's pose estimator gives `camera_T_target` at each, and the hand-eye
//! calibration (`estimation::handeye`, maximum likelihood, then the refinement on pixels) gives the marks'
//! geometry in the gripper frame (the `B_j`) and `base_T_camera`.
//!
//! What the controller knows and what it does not:
//! - the marks' geometry **in their own frame** (the target frame `M`: mark-to-mark distances, as from a
//!   measured target), not where `M` sits on the gripper; the simulation puts `M` at the marks' centroid
//!   with an arbitrary rotation (`gripper_T_target` truth), unknown to the calibration;
//! - its kinematic model of the arm: it commands joint angles by its model's inverse kinematics and records
//!   `base_T_gripper_i` = model FK of those angles, while the *true* arm (with the scenario's kinematic
//!   errors) is what the camera sees;
//! - its intrinsics guess `camera.controller_intrinsics()`; the true camera (true intrinsics) makes the
//!   pixels. A wrong guess biases every PnP pose and so the pose-level calibration; by default the final
//!   estimate is a bundle adjustment of the intrinsics with `gripper_T_target` and `base_T_camera` on the
//!   pixels (`estimation::handeye::selfcal`), which removes that bias; with `intrinsics_from_motion` off the
//!   guess is kept and the refinement on pixels runs with it.
//!
//! Conventions: `docs/handeye.md`.

pub use crate::error::{BadCalibrationOption, CalibrationError, StationFailure};
use crate::error::{Infeasible, SimError};
use crate::render::{RenderOptions, Renderer, Scene};
use estimation::handeye::{self, Method, Setup, reprojection, selfcal};
use estimation::pose::{self, PoseOptions};
use geometry::{Intrinsics, Point2, Point3, Pose, Vec3, se3};
use nalgebra::{Matrix3x6, Translation3, UnitQuaternion};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use robot::Arm;
use servo::project_marks;
use vision::marks::{Detector, MarkConfig, label_marks, select_alike};

/// How the marks' pixels are obtained at each station.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Observation {
    /// The true projection of the mark centres through the true camera plus Gaussian pixel noise.
    #[default]
    Analytic,
    /// A rendered grayscale frame (`sim::render`, image noise) in which `vision::marks` detects and labels
    /// the marks.
    Rendered,
}

/// Options of a simulated calibration run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CalibrationOptions {
    /// Number of stations (at least 3; 10 or more recommended).
    pub stations: usize,
    /// Seed of the stations and of the noise.
    pub seed: u64,
    /// Pixel noise per coordinate for [`Observation::Analytic`] (px); for [`Observation::Rendered`] the
    /// standard deviation of the image noise (gray levels) is `4 × pixel_noise_px`.
    pub pixel_noise_px: f64,
    /// How the pixels are obtained.
    pub observation: Observation,
    /// Smallest and largest rotation of a station from the reference pose (deg).
    pub rotation_range_deg: (f64, f64),
    /// Largest translation of a station from the reference pose, per axis (m).
    pub max_translation_m: f64,
    /// Refine on the pixels after the pose-level maximum-likelihood calibration (with the guessed intrinsics;
    /// when `intrinsics_from_motion` is off).
    pub refine_on_pixels: bool,
    /// Estimate the intrinsics with the hand-eye unknowns on the pixels (`estimation::handeye::selfcal`);
    /// off, the controller's guess is kept.
    pub intrinsics_from_motion: bool,
}

impl Default for CalibrationOptions {
    fn default() -> Self {
        Self {
            stations: 20,
            seed: 1,
            pixel_noise_px: 0.5,
            observation: Observation::Analytic,
            rotation_range_deg: (15.0, 45.0),
            max_translation_m: 0.05,
            refine_on_pixels: true,
            intrinsics_from_motion: true,
        }
    }
}

/// One visited station.
#[derive(Debug, Clone)]
pub struct Station {
    /// The commanded joint angles (rad).
    pub joints: [f64; 6],
    /// `base_T_gripper` as the controller's model reports it.
    pub base_T_gripper_model: Pose,
    /// The true `base_T_gripper` (true arm).
    pub base_T_gripper_true: Pose,
    /// The marks' pixels, in mark order.
    pub pixels: [Point2; 4],
    /// `camera_T_target` from the pose estimator (controller's intrinsics).
    pub camera_T_target: Pose,
    /// The estimator's RMS reprojection error (px).
    pub reprojection_rms_px: f64,
}

/// Errors of a calibration against the simulation's truth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CalibrationErrors {
    /// Per mark, `‖B_j − B_j^true‖` (m).
    pub marks_m: [f64; 4],
    /// RMS over the marks of `‖B_j − B_j^true‖` (m).
    pub marks_rms_m: f64,
    /// `gripper_T_target` rotation error (rad).
    pub gripper_T_target_rad: f64,
    /// `gripper_T_target` translation error (m).
    pub gripper_T_target_m: f64,
    /// `base_T_camera` rotation error (rad).
    pub base_T_camera_rad: f64,
    /// `base_T_camera` translation error (m).
    pub base_T_camera_m: f64,
    /// The final intrinsics (estimated, or the guess) minus the true ones, `[fx, fy, cx, cy]` (px).
    pub intrinsics_px: [f64; 4],
}

/// The outcome of a simulated calibration run.
#[derive(Debug, Clone)]
pub struct Calibration {
    /// The marks in the gripper frame, `B_j = gripper_T_target · M_j` (m): what `run --calibrate` uses.
    pub marks_in_gripper: [Point3; 4],
    /// The marks in their own frame `M` (m), as the controller knows them.
    pub marks_in_target: [Point3; 4],
    /// The estimated target (marks) frame in the gripper frame.
    pub gripper_T_target: Pose,
    /// The estimated camera in the base frame.
    pub base_T_camera: Pose,
    /// Station residuals of the final estimate against the PnP poses.
    pub residuals: handeye::Residuals,
    /// RMS reprojection error after the refinement on pixels (px), when it ran.
    pub reprojection_rms_px: Option<f64>,
    /// Warnings of the hand-eye calibration and of the run.
    pub warnings: Vec<String>,
    /// The stations.
    pub stations: Vec<Station>,
    /// The intrinsics the pose estimator used (the controller's guess).
    pub intrinsics: Intrinsics,
    /// The intrinsics estimated from the stations' motion (`intrinsics_from_motion`).
    pub estimated_intrinsics: Option<Intrinsics>,
    /// Their standard deviations `[fx, fy, cx, cy]` (px), first order, at the pixel noise the fit measured.
    pub intrinsics_sigma_px: Option<[f64; 4]>,
    /// Errors against truth (the simulation's; a real run has none).
    pub errors: CalibrationErrors,
    /// The true `gripper_T_target` (the simulation's choice of the target frame).
    pub true_gripper_T_target: Pose,
}

/// The target frame `M` of the simulation: origin at the marks' centroid, rotated by a fixed arbitrary
/// rotation from the gripper's axes (so that the calibration cannot get it from the gripper frame).
pub(crate) fn true_gripper_T_target(marks: &[Point3; 4]) -> Pose {
    let c = marks.iter().fold(Vec3::zeros(), |a, p| a + p.coords) / 4.0;
    Pose::from_parts(Translation3::from(c), UnitQuaternion::from_scaled_axis(Vec3::new(0.3, -0.5, 0.7)))
}

/// Mark radius in rendered frames (m).
const MARK_RADIUS_M: f64 = 0.007;
/// Least distance of a mark from the image border (px).
const BORDER_PX: f64 = 15.0;

fn axis_of(k: usize, n: usize) -> Vec3 {
    // Golden-spiral directions on the sphere: well-spread axes for any n.
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    let z = 1.0 - (2.0 * k as f64 + 1.0) / (2 * n) as f64 * 2.0;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let a = golden * k as f64;
    Vec3::new(r * a.cos(), r * a.sin(), z)
}

/// What a calibration run needs of the simulated cell (`world::World::bench` builds it): the true arm
/// (what the camera sees), the controller's arm model, the camera, both intrinsics, the true marks, the
/// reference pose and the collision test of the gripper.
pub struct Bench<'a> {
    /// The simulated (true) arm.
    pub true_arm: &'a Arm,
    /// The controller's model of the arm (its IK commands the stations; its FK is the robot data).
    pub model_arm: &'a Arm,
    /// The camera in the base frame W.
    pub base_T_camera: Pose,
    /// True intrinsics (they make the pixels).
    pub k_true: Intrinsics,
    /// The controller's intrinsics (the pose estimator's).
    pub k_guess: Intrinsics,
    /// The true marks in G (m).
    pub marks: [Point3; 4],
    /// The reference pose in W the stations turn about (the pre-grasp: marks in view).
    pub base_T_reference: Pose,
    /// Joint angles seeding the reference's IK (rad).
    pub seed_joints: [f64; 6],
    /// Whether the gripper at a pose in W collides with the object or the table.
    pub collides: &'a dyn Fn(&Pose) -> bool,
}

/// Refuses options out of range (the message names the option).
pub(crate) fn check_options(o: &CalibrationOptions) -> Result<(), CalibrationError> {
    if o.stations < 3 {
        return Err(CalibrationError::BadOptions(BadCalibrationOption::TooFewStations(o.stations)));
    }
    if o.stations > 1000 {
        return Err(CalibrationError::BadOptions(BadCalibrationOption::TooManyStations(o.stations)));
    }
    if !(o.pixel_noise_px.is_finite() && o.pixel_noise_px >= 0.0) {
        return Err(CalibrationError::BadOptions(BadCalibrationOption::PixelNoise));
    }
    let (r_lo, r_hi) = o.rotation_range_deg;
    if !(r_lo.is_finite() && r_hi.is_finite() && 0.0 <= r_lo && r_lo <= r_hi && r_hi < 180.0) {
        return Err(CalibrationError::BadOptions(BadCalibrationOption::RotationRange));
    }
    if !(o.max_translation_m.is_finite() && o.max_translation_m >= 0.0) {
        return Err(CalibrationError::BadOptions(BadCalibrationOption::MaxTranslation));
    }
    Ok(())
}

/// The stations' draw: poses turned about the marks' centroid from the reference, and what makes them
/// acceptable.
struct Stations<'a> {
    bench: &'a Bench<'a>,
    options: &'a CalibrationOptions,
    camera_T_base: Pose,
    gripper_T_target: Pose,
    marks_in_target: [Point3; 4],
    q_ref: [f64; 6],
    centre: Point3,
}

/// A reachable station before its observation: joint angles, true and modelled gripper poses, exact pixels.
struct Reached {
    q: [f64; 6],
    base_T_true: Pose,
    base_T_model: Pose,
    exact: [Point2; 4],
}

impl Stations<'_> {
    /// The `k`-th station's desired gripper pose: the `k`-th golden-spiral axis (jittered on retries), an
    /// angle uniform in the range and a translation uniform per axis.
    fn desired(&self, rng: &mut ChaCha8Rng, k: usize, attempt: usize) -> Pose {
        let o = self.options;
        let jitter = if attempt > k + 1 {
            Vec3::new(rng.random_range(-0.3..0.3), rng.random_range(-0.3..0.3), rng.random_range(-0.3..0.3))
        } else {
            Vec3::zeros()
        };
        let axis = (axis_of(k, o.stations) + jitter).normalize();
        let (r_lo, r_hi) = o.rotation_range_deg;
        let angle = rng.random_range(r_lo..=r_hi).to_radians();
        let m = o.max_translation_m;
        let t = if m > 0.0 {
            Vec3::new(rng.random_range(-m..=m), rng.random_range(-m..=m), rng.random_range(-m..=m))
        } else {
            Vec3::zeros()
        };
        let c = self.centre.coords;
        let about = Pose::from_parts(Translation3::from(c), UnitQuaternion::from_scaled_axis(axis * angle))
            * Pose::from(Translation3::from(-c));
        Pose::from(Translation3::from(t)) * about * self.bench.base_T_reference
    }

    /// The controller's IK of a desired pose, the true arm moved to those joint angles; `None` when out of
    /// reach or limits, a mark near the border, the marks seen too obliquely, or the gripper colliding.
    fn reach(&self, desired: &Pose) -> Option<Reached> {
        let b = self.bench;
        let q = b.model_arm.inverse(desired, &self.q_ref).ok()?;
        b.true_arm.check_limits(&q).ok()?;
        let base_T_true = b.true_arm.forward(&q);
        let base_T_model = b.model_arm.forward(&q);
        let camera_T_gripper = self.camera_T_base * base_T_true;
        let exact = project_marks(&b.k_true, &camera_T_gripper, &b.marks).ok()?;
        if exact.iter().any(|p| !b.k_true.contains(p, BORDER_PX)) {
            return None;
        }
        // The marks face the camera (disks seen from their front, not too oblique).
        let normal = camera_T_gripper.rotation * -Vec3::z();
        let to_marks =
            (camera_T_gripper * Point3::from(self.gripper_T_target.translation.vector)).coords.normalize();
        if normal.dot(&to_marks) > -0.5 || (b.collides)(&base_T_true) {
            return None;
        }
        Some(Reached { q, base_T_true, base_T_model, exact })
    }

    /// The marks' pixels at station `index`: detected and labelled in a rendered frame, or the exact ones
    /// plus Gaussian noise.
    fn observe(
        &self,
        at: &Reached,
        index: usize,
        detector: &mut Option<Detector>,
        renderer: &mut Renderer,
        rng: &mut ChaCha8Rng,
        noise: &Normal<f64>,
    ) -> Result<[Point2; 4], CalibrationError> {
        let o = self.options;
        let failed = |cause: StationFailure| CalibrationError::Observation { station: index, cause };
        match (detector, o.observation) {
            (Some(det), Observation::Rendered) => {
                let b = self.bench;
                let mut scene = Scene::empty(b.k_true, self.camera_T_base, 25.0);
                scene.add_gripper(&at.base_T_true, &b.marks, MARK_RADIUS_M);
                let opts = RenderOptions {
                    noise_sigma: (4.0 * o.pixel_noise_px) as f32,
                    seed: o.seed.wrapping_mul(1000).wrapping_add(index as u64),
                    ..RenderOptions::default()
                };
                let img =
                    renderer.render_gray(&scene, &opts).map_err(|e| failed(StationFailure::Render(e)))?;
                let blobs = det.detect(&img).to_vec();
                let four = select_alike(&blobs, 4).map_err(|e| failed(StationFailure::Marks(e)))?;
                let image: Vec<Point2> = four.iter().map(|b| b.centre).collect();
                let lab = label_marks(&image, &self.marks_in_target, &b.k_guess)
                    .map_err(|e| failed(StationFailure::Marks(e)))?;
                Ok(std::array::from_fn(|j| image[lab.order[j]]))
            }
            _ if o.pixel_noise_px == 0.0 => Ok(at.exact),
            _ => Ok(at.exact.map(|p| Point2::new(p.x + noise.sample(rng), p.y + noise.sample(rng)))),
        }
    }

    /// Visits stations until the options' number is found (at most 200 tries per station), each observed
    /// and its `camera_T_target` estimated with the controller's intrinsics.
    fn visit(&self) -> Result<Vec<Station>, CalibrationError> {
        let o = self.options;
        let mut rng = ChaCha8Rng::seed_from_u64(o.seed);
        let noise = Normal::new(0.0, o.pixel_noise_px.max(1e-300))
            .map_err(|e| CalibrationError::BadOptions(BadCalibrationOption::Noise(e)))?;
        let mut renderer = Renderer::new();
        let mut detector = match o.observation {
            Observation::Rendered => Some(
                Detector::new(&MarkConfig { min_radius: 3.0, ..MarkConfig::default() })
                    .map_err(|e| CalibrationError::BadOptions(BadCalibrationOption::Detector(e)))?,
            ),
            Observation::Analytic => None,
        };
        let pose_options =
            PoseOptions { pixel_sigma: Some(o.pixel_noise_px.max(0.1)), ..PoseOptions::default() };
        let mut stations: Vec<Station> = Vec::with_capacity(o.stations);
        let tries_per_station = 200;
        let mut attempt = 0usize;
        while stations.len() < o.stations && attempt < o.stations * tries_per_station {
            attempt += 1;
            let desired = self.desired(&mut rng, stations.len(), attempt);
            let Some(at) = self.reach(&desired) else { continue };
            let index = stations.len();
            let pixels = self.observe(&at, index, &mut detector, &mut renderer, &mut rng, &noise)?;
            let sol =
                pose::estimate(&self.bench.k_guess, &self.marks_in_target, &pixels, &pose_options).map_err(
                    |e| CalibrationError::Observation { station: index, cause: StationFailure::Pose(e) },
                )?;
            stations.push(Station {
                joints: at.q,
                base_T_gripper_model: at.base_T_model,
                base_T_gripper_true: at.base_T_true,
                pixels,
                camera_T_target: sol.camera_T_model,
                reprojection_rms_px: sol.reprojection_rms_px,
            });
        }
        if stations.len() < o.stations {
            return Err(CalibrationError::TooFewStations { found: stations.len(), wanted: o.stations });
        }
        Ok(stations)
    }
}

/// The hand-eye estimate `(gripper_T_target, base_T_camera)` with its station residuals, the pixel RMS of
/// the refinement when it ran, and the warnings.
struct Solved {
    x: Pose,
    z: Pose,
    residuals: handeye::Residuals,
    reprojection_rms_px: Option<f64>,
    warnings: Vec<String>,
    /// The intrinsics from the motion and their standard deviations (px).
    intrinsics: Option<(Intrinsics, [f64; 4])>,
}

/// Maximum-likelihood eye-to-hand calibration on the stations, then (with noise) the refinement on pixels.
fn solve(
    stations: &[Station],
    marks_in_target: &[Point3; 4],
    k_guess: &Intrinsics,
    o: &CalibrationOptions,
) -> Result<Solved, CalibrationError> {
    let robot: Vec<Pose> = stations.iter().map(|s| s.base_T_gripper_model).collect();
    let camera: Vec<Pose> = stations.iter().map(|s| s.camera_T_target).collect();
    let cal = handeye::calibrate_eye_to_hand(&robot, &camera, Method::MaximumLikelihood)
        .map_err(CalibrationError::HandEye)?;
    let mut warnings: Vec<String> = cal.warnings.iter().map(|w| w.to_string()).collect();
    let (mut x, mut z, mut residuals) = (cal.gripper_T_target, cal.base_T_camera, cal.residuals);
    let mut reprojection_rms_px = None;
    let mut intrinsics = None;
    let pixels: Vec<Vec<Option<Point2>>> =
        stations.iter().map(|s| s.pixels.iter().map(|p| Some(*p)).collect()).collect();
    let images = reprojection::ImagePoints {
        intrinsics: k_guess,
        target_points: marks_in_target,
        pixels: &pixels,
        pixel_sigma: o.pixel_noise_px.max(MIN_PIXEL_SIGMA),
    };
    if o.intrinsics_from_motion {
        let s = from_motion(&robot, &images, (x, z))?;
        (x, z) = (s.x, s.z);
        reprojection_rms_px = Some(s.rms);
        intrinsics = Some((s.k, s.sigma));
        // The station residuals against the poses the estimated intrinsics give.
        let camera = reestimate(stations, marks_in_target, &s.k, o)?;
        residuals = handeye::station_residuals(Setup::EyeToHand, &robot, &camera, &x, &z);
    } else if o.refine_on_pixels && o.pixel_noise_px > 0.0 {
        match reprojection::refine(Setup::EyeToHand, &robot, &images, (0.0, 0.0), (x, z)) {
            Ok(r) => {
                x = r.x;
                z = r.z;
                reprojection_rms_px = Some(r.rms_pixels);
                residuals = handeye::station_residuals(Setup::EyeToHand, &robot, &camera, &x, &z);
            }
            Err(e) => {
                warnings.push(format!("refinement on pixels failed ({e}); kept the pose-level estimate"))
            }
        }
    }
    if let Some(rms) = reprojection_rms_px
        && o.observation == Observation::Analytic
        && rms > 3.0 * o.pixel_noise_px.max(MIN_PIXEL_SIGMA)
    {
        warnings.push(format!(
            "reprojection rms {rms:.2} px is over 3x the pixel noise ({:.2} px): the intrinsics guess or the \
             arm model is off",
            o.pixel_noise_px
        ));
    }
    Ok(Solved { x, z, residuals, reprojection_rms_px, warnings, intrinsics })
}

/// The least pixel noise the fits assume (px): the mark tracker's on rendered frames.
const MIN_PIXEL_SIGMA: f64 = cell::acquire::TRACKED_MARK_NOISE_PX;

/// The bundle adjustment of the intrinsics with both hand-eye unknowns.
struct FromMotion {
    k: Intrinsics,
    sigma: [f64; 4],
    x: Pose,
    z: Pose,
    rms: f64,
}

/// Estimates `K`, `gripper_T_target` and `base_T_camera` on the pixels from the pose-level estimate
/// `init`; the standard deviations of `K` at the pixel noise the fit measured (the residual RMS, corrected
/// for the 16 unknowns).
fn from_motion(
    robot: &[Pose],
    images: &reprojection::ImagePoints,
    init: (Pose, Pose),
) -> Result<FromMotion, CalibrationError> {
    let s = selfcal::calibrate(Setup::EyeToHand, robot, images, init, &selfcal::Unknowns::default())
        .map_err(CalibrationError::Intrinsics)?;
    Ok(FromMotion {
        k: s.intrinsics,
        sigma: s.intrinsics_sigma_measured(),
        x: s.x,
        z: s.z,
        rms: s.rms_pixels,
    })
}

/// The stations' `camera_T_target` estimated again with the intrinsics `k`.
fn reestimate(
    stations: &[Station],
    marks_in_target: &[Point3; 4],
    k: &Intrinsics,
    o: &CalibrationOptions,
) -> Result<Vec<Pose>, CalibrationError> {
    let options = PoseOptions { pixel_sigma: Some(o.pixel_noise_px.max(0.1)), ..PoseOptions::default() };
    stations
        .iter()
        .enumerate()
        .map(|(i, s)| {
            pose::estimate(k, marks_in_target, &s.pixels, &options)
                .map(|p| p.camera_T_model)
                .map_err(|e| CalibrationError::Observation { station: i, cause: StationFailure::Pose(e) })
        })
        .collect()
}

/// The errors of an estimate against the simulation's truth.
fn errors_against_truth(
    marks_in_gripper: &[Point3; 4],
    solved: &Solved,
    bench: &Bench,
    true_gripper_T_target: &Pose,
) -> CalibrationErrors {
    let marks_m: [f64; 4] = std::array::from_fn(|j| (marks_in_gripper[j] - bench.marks[j]).norm());
    let (gt_r, gt_t) = se3::distance(&solved.x, true_gripper_T_target);
    let (bc_r, bc_t) = se3::distance(&solved.z, &bench.base_T_camera);
    let k = solved.intrinsics.map_or(bench.k_guess, |(k, _)| k);
    let t = &bench.k_true;
    CalibrationErrors {
        intrinsics_px: [k.fx - t.fx, k.fy - t.fy, k.cx - t.cx, k.cy - t.cy],
        marks_m,
        marks_rms_m: (marks_m.iter().map(|e| e * e).sum::<f64>() / 4.0).sqrt(),
        gripper_T_target_rad: gt_r,
        gripper_T_target_m: gt_t,
        base_T_camera_rad: bc_r,
        base_T_camera_m: bc_t,
    }
}

/// Runs a simulated calibration on a cell (see the module docs); `world::calibrate` runs it on a
/// scenario's world.
pub fn run(bench: &Bench, options: &CalibrationOptions) -> Result<Calibration, CalibrationError> {
    check_options(options)?;
    let gripper_T_target = true_gripper_T_target(&bench.marks);
    let target_T_gripper = gripper_T_target.inverse();
    let marks_in_target: [Point3; 4] = bench.marks.map(|b| target_T_gripper * b);
    // Reference: the pre-grasp (marks in view by the scenario's construction); stations turn the gripper
    // about the marks' centroid.
    let q_ref = bench
        .model_arm
        .inverse(&bench.base_T_reference, &bench.seed_joints)
        .map_err(|e| SimError::from(Infeasible::PreGraspUnreachable(e)))?;
    let draw = Stations {
        bench,
        options,
        camera_T_base: bench.base_T_camera.inverse(),
        gripper_T_target,
        marks_in_target,
        q_ref,
        centre: bench.base_T_reference * Point3::from(gripper_T_target.translation.vector),
    };
    let stations = draw.visit()?;
    let solved = solve(&stations, &marks_in_target, &bench.k_guess, options)?;
    let marks_in_gripper: [Point3; 4] = marks_in_target.map(|m| solved.x * m);
    let errors = errors_against_truth(&marks_in_gripper, &solved, bench, &gripper_T_target);
    Ok(Calibration {
        marks_in_gripper,
        marks_in_target,
        gripper_T_target: solved.x,
        base_T_camera: solved.z,
        residuals: solved.residuals,
        reprojection_rms_px: solved.reprojection_rms_px,
        warnings: solved.warnings,
        stations,
        intrinsics: bench.k_guess,
        estimated_intrinsics: solved.intrinsics.map(|(k, _)| k),
        intrinsics_sigma_px: solved.intrinsics.map(|(_, s)| s),
        errors,
        true_gripper_T_target: gripper_T_target,
    })
}

/// Standard deviation of a mark's 3-D position in the target frame at one station, from the pose
/// estimator's covariance (body frame, `(v, ω)`): `√trace(J Σ Jᵀ)` with `J = [I, −[m]×]`.
pub fn mark_position_sigma(covariance: &geometry::Mat6, mark: &Point3) -> f64 {
    let mut j = Matrix3x6::zeros();
    j.fixed_view_mut::<3, 3>(0, 0).copy_from(&nalgebra::Matrix3::identity());
    j.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-se3::skew(&mark.coords)));
    (j * covariance * j.transpose()).trace().max(0.0).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::Scenario;
    use crate::world::{World, calibrate as run};

    #[test]
    fn noise_free_chain_is_exact() {
        let sc = Scenario::default();
        let o = CalibrationOptions { stations: 10, pixel_noise_px: 0.0, ..CalibrationOptions::default() };
        let c = run(&sc, &o).unwrap();
        for j in 0..4 {
            assert!(c.errors.marks_m[j] < 1e-6, "{:?}", c.errors);
        }
        assert!(c.errors.base_T_camera_m < 1e-6 && c.errors.base_T_camera_rad < 1e-6, "{:?}", c.errors);
        // The stations are what was asked for: reachable within the joint limits, rotations in range from
        // the reference, about well-spread axes.
        assert_eq!(c.stations.len(), 10);
        let world = World::new(&sc).unwrap();
        let mut axes = Vec::new();
        for s in &c.stations {
            world.true_arm.check_limits(&s.joints).unwrap();
            let d = s.base_T_gripper_true * world.base_T_pregrasp.inverse();
            let angle = d.rotation.angle().to_degrees();
            assert!((15.0 - 1e-6..=45.0 + 1e-6).contains(&angle), "{angle}");
            axes.push(d.rotation.axis().unwrap().into_inner());
        }
        let largest = axes
            .iter()
            .flat_map(|a| axes.iter().map(move |b| a.dot(b).abs().min(1.0).acos().to_degrees()))
            .fold(0.0, f64::max);
        assert!(largest > 60.0, "{largest}");
        assert!(c.warnings.is_empty(), "{:?}", c.warnings);
    }

    #[test]
    fn rendered_frames_and_the_detector_give_the_marks() {
        let sc = Scenario::default();
        let o = CalibrationOptions {
            stations: 10,
            observation: Observation::Rendered,
            pixel_noise_px: 0.5,
            ..CalibrationOptions::default()
        };
        let c = run(&sc, &o).unwrap();
        assert!(c.errors.marks_rms_m < 2e-3, "{:?}", c.errors);
        for s in &c.stations {
            let exact = World::new(&sc).unwrap().true_image(&s.base_T_gripper_true).unwrap();
            for j in 0..4 {
                assert!((s.pixels[j] - exact[j]).norm() < 1.5, "{:?} vs {:?}", s.pixels, exact);
            }
        }
    }

    #[test]
    fn kinematic_errors_and_a_wrong_focal_bias_the_result() {
        let mut sc = Scenario::default();
        sc.arm.link_length_error = 0.002;
        sc.arm.joint_offset_error_deg = 0.1;
        let o = CalibrationOptions { stations: 10, pixel_noise_px: 0.0, ..CalibrationOptions::default() };
        let c = run(&sc, &o).unwrap();
        assert!(c.errors.marks_rms_m > 1e-5, "{:?}", c.errors);
        let mut sc = Scenario::default();
        sc.camera.focal_error = 0.05;
        let fixed = CalibrationOptions { intrinsics_from_motion: false, ..o };
        let c = run(&sc, &fixed).unwrap();
        assert!(c.errors.base_T_camera_m > 1e-3, "{:?}", c.errors);
        assert!(c.estimated_intrinsics.is_none() && (c.errors.intrinsics_px[0] - 40.0).abs() < 1e-9);
    }

    /// The intrinsics from the stations' motion remove the bias of a wrong guess: noise-free,
    /// a guess 20 % short in focal length and 10 px off in principal point gives back the true `K`, the `B_j`
    /// and `base_T_camera`.
    #[test]
    fn the_intrinsics_from_motion_remove_the_guess_bias() {
        let mut sc = Scenario::default();
        sc.camera.focal_error = -0.2;
        sc.camera.principal_point_error_px = [10.0, -10.0];
        let o = CalibrationOptions { stations: 10, pixel_noise_px: 0.0, ..CalibrationOptions::default() };
        let c = run(&sc, &o).unwrap();
        assert!(c.errors.intrinsics_px.iter().all(|e| e.abs() < 1e-6), "{:?}", c.errors);
        assert!(c.errors.marks_rms_m < 1e-8, "{:?}", c.errors);
        assert!(c.errors.base_T_camera_m < 1e-8 && c.errors.base_T_camera_rad < 1e-8, "{:?}", c.errors);
        assert!((c.intrinsics.fx - 0.8 * c.estimated_intrinsics.unwrap().fx).abs() < 1e-6);
    }

    /// At 0.5 px the intrinsics' errors are within 3 of their stated standard deviations, over seeds.
    #[test]
    fn noisy_intrinsics_are_within_their_sigma() {
        let mut sc = Scenario::default();
        sc.camera.focal_error = -0.2;
        sc.camera.principal_point_error_px = [10.0, -10.0];
        for seed in [1, 2, 3] {
            let o = CalibrationOptions { stations: 20, seed, ..CalibrationOptions::default() };
            let c = run(&sc, &o).unwrap();
            let sigma = c.intrinsics_sigma_px.unwrap();
            eprintln!("seed {seed}: K error {:?} px, sigma {sigma:?} px", c.errors.intrinsics_px);
            for i in 0..4 {
                assert!(c.errors.intrinsics_px[i].abs() < 3.0 * sigma[i], "{:?} {sigma:?}", c.errors);
                assert!(sigma[i] > 0.0 && sigma[i] < 20.0, "{sigma:?}");
            }
        }
    }

    #[test]
    fn bad_options_are_typed_errors() {
        let sc = Scenario::default();
        let bad = |o: CalibrationOptions| run(&sc, &o).unwrap_err();
        let d = CalibrationOptions::default();
        use BadCalibrationOption as B;
        let cases = [
            (CalibrationOptions { stations: 2, ..d }, B::TooFewStations(2)),
            (CalibrationOptions { stations: 1001, ..d }, B::TooManyStations(1001)),
            (CalibrationOptions { pixel_noise_px: f64::NAN, ..d }, B::PixelNoise),
            (CalibrationOptions { rotation_range_deg: (50.0, 10.0), ..d }, B::RotationRange),
            (CalibrationOptions { max_translation_m: -1.0, ..d }, B::MaxTranslation),
        ];
        for (options, reason) in cases {
            assert_eq!(bad(options), CalibrationError::BadOptions(reason));
        }
        assert_eq!(
            bad(CalibrationOptions { stations: 2, ..d }).to_string(),
            "stations: need at least 3, got 2"
        );
    }

    /// Predicted error of the `B_j` from the noise: with exact robot poses the unknowns are `X` =
    /// `gripper_T_target` and `Z` = `base_T_camera` (12 parameters) seen through `8 N` pixel coordinates of
    /// standard deviation `σ`; the maximum-likelihood estimate has covariance `σ² (JᵀJ)⁻¹` (J: the pixels'
    /// Jacobian at the truth, central differences), and `B_j = X M_j` its first-order image. Returns the
    /// predicted RMS over the marks of `‖B_j − B_j^true‖`.
    fn predicted_marks_rms(c: &Calibration, k: &Intrinsics, sigma: f64) -> f64 {
        let x0 = c.true_gripper_T_target;
        let z0 = World::new(&Scenario::default()).unwrap().base_T_camera;
        let at = |p: &[f64; 12]| {
            let dx = geometry::Vec6::from_column_slice(&p[..6]);
            let dz = geometry::Vec6::from_column_slice(&p[6..]);
            (x0 * se3::exp(&dx), z0 * se3::exp(&dz))
        };
        let pixels = |p: &[f64; 12]| -> Vec<f64> {
            let (x, z) = at(p);
            let mut out = Vec::new();
            for s in &c.stations {
                for m in &c.marks_in_target {
                    let u = k.project(&(z.inverse() * s.base_T_gripper_model * x * m)).unwrap();
                    out.extend([u.x, u.y]);
                }
            }
            out
        };
        let h = 1e-6;
        let rows = 8 * c.stations.len();
        let mut jac = nalgebra::DMatrix::<f64>::zeros(rows, 12);
        let mut jb = [nalgebra::SMatrix::<f64, 3, 12>::zeros(); 4];
        for q in 0..12 {
            let (mut pp, mut pm) = ([0.0; 12], [0.0; 12]);
            pp[q] = h;
            pm[q] = -h;
            let (a, b) = (pixels(&pp), pixels(&pm));
            for r in 0..rows {
                jac[(r, q)] = (a[r] - b[r]) / (2.0 * h);
            }
            let (xp, xm) = (at(&pp).0, at(&pm).0);
            for (j, m) in c.marks_in_target.iter().enumerate() {
                let d = (xp * m - xm * m) / (2.0 * h);
                jb[j].set_column(q, &d);
            }
        }
        let cov = (jac.transpose() * &jac).try_inverse().unwrap() * (sigma * sigma);
        let cov = nalgebra::SMatrix::<f64, 12, 12>::from_iterator(cov.iter().copied());
        (jb.iter().map(|b| (b * cov * b.transpose()).trace()).sum::<f64>() / 4.0).sqrt()
    }

    /// A noisy run with the intrinsics held (0.5 px, exact kinematics and intrinsics) ends within 3 predicted standard deviations
    /// (`predicted_marks_rms`, from the noise alone), and the mean over seeds near the prediction.
    #[test]
    fn noisy_run_is_within_the_noise_bound() {
        let sc = Scenario::default();
        let mut ratios = Vec::new();
        for seed in [1, 2, 3, 4] {
            let o = CalibrationOptions {
                stations: 20,
                seed,
                pixel_noise_px: 0.5,
                intrinsics_from_motion: false,
                ..CalibrationOptions::default()
            };
            let c = run(&sc, &o).unwrap();
            let predicted = predicted_marks_rms(&c, &c.intrinsics.clone(), 0.5);
            eprintln!(
                "seed {seed}: marks rms {:.4} mm, predicted {:.4} mm",
                c.errors.marks_rms_m * 1e3,
                predicted * 1e3
            );
            assert!(c.errors.marks_rms_m < 3.0 * predicted, "{:?} predicted {predicted}", c.errors);
            ratios.push(c.errors.marks_rms_m / predicted);
        }
        let mean = ratios.iter().sum::<f64>() / ratios.len() as f64;
        assert!((0.3..2.0).contains(&mean), "error / predicted: {ratios:?}");
    }
}

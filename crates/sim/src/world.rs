//! The simulated world of a scenario: the true and the modelled arm, the camera, the object, the grasp and
//! the marks; the start pose, and the collision check of fingers and palm against the object and the table.

use crate::calibration::{self, Bench, Calibration, CalibrationError, CalibrationOptions};
use crate::collision::{ObjectCollider, below_table, placed_box};
pub use crate::error::SimError;
use crate::error::{BadScenario, Infeasible, StartRejected};
use crate::grasp::{self, Cell};
use crate::scenario::{MarksSource, Scenario};
use crate::stop::FingerStop;
use geometry::polyhedron::Polyhedron;
use geometry::{Intrinsics, Point2, Point3, Pose, Vec3};
use nalgebra::{Translation3, UnitQuaternion};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use robot::Arm;
use servo::{OrientedBox, project_marks};

/// Penetrations deeper than this count as collisions (m).
pub const CONTACT_TOLERANCE_M: f64 = 5e-4;

/// A start is drawn again when the marks' plate faces the camera at more than this angle (deg): the angle
/// between the plate's normal on the marks' side (−z of G, away from the fingers) and the direction from
/// the marks' centroid to the camera. Beyond 90° the plate hides the marks; near it a disk's image is a
/// sliver (cos 70° = 0.34 of its width) that the detector does not find.
pub const MAX_START_FACING_DEG: f64 = 70.0;

/// A start's mark disks keep this much of the image beyond their edge (px; the disk's blur and the
/// detector's ring around it).
pub const START_DISK_MARGIN_PX: f64 = 2.0;

/// What `run --calibrate` reports of its simulated hand-eye calibration (errors against the simulation's
/// truth).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CalibrationSummary {
    /// Stations used.
    pub stations: usize,
    /// RMS over the marks of the error of their calibrated positions in G (mm).
    pub marks_rms_error_mm: f64,
    /// Largest such error (mm).
    pub marks_max_error_mm: f64,
    /// Rotation error of the calibrated `base_T_camera` (deg).
    pub base_T_camera_error_deg: f64,
    /// Translation error of the calibrated `base_T_camera` (mm).
    pub base_T_camera_error_mm: f64,
    /// RMS reprojection error after the refinement on pixels (px).
    pub reprojection_rms_px: Option<f64>,
    /// The intrinsics estimated from the stations' motion `[fx, fy, cx, cy]` (px): the controller's.
    #[serde(default)]
    pub intrinsics: Option<[f64; 4]>,
    /// Their standard deviations (px).
    #[serde(default)]
    pub intrinsics_sigma_px: Option<[f64; 4]>,
    /// The controller's intrinsics after the calibration minus the true ones `[fx, fy, cx, cy]` (px).
    #[serde(default)]
    pub intrinsics_error_px: [f64; 4],
}

impl CalibrationSummary {
    /// The summary of a simulated calibration.
    pub fn of(cal: &Calibration) -> Self {
        Self {
            stations: cal.stations.len(),
            marks_rms_error_mm: cal.errors.marks_rms_m * 1e3,
            marks_max_error_mm: cal.errors.marks_m.iter().fold(0.0f64, |a, &b| a.max(b)) * 1e3,
            base_T_camera_error_deg: cal.errors.base_T_camera_rad.to_degrees(),
            base_T_camera_error_mm: cal.errors.base_T_camera_m * 1e3,
            reprojection_rms_px: cal.reprojection_rms_px,
            intrinsics: cal.estimated_intrinsics.map(|k| [k.fx, k.fy, k.cx, k.cy]),
            intrinsics_sigma_px: cal.intrinsics_sigma_px,
            intrinsics_error_px: cal.errors.intrinsics_px,
        }
    }
}

/// Runs a simulated hand-eye calibration on a scenario's world ([`World::calibrate`]); options out of
/// range are refused before the world is built.
pub fn calibrate(scenario: &Scenario, options: &CalibrationOptions) -> Result<Calibration, CalibrationError> {
    calibration::check_options(options)?;
    World::new(scenario)?.calibrate(options)
}

/// The fixed parts of a simulated world, built from a scenario.
#[derive(Debug, Clone)]
pub struct World {
    /// The simulated (true) arm.
    pub true_arm: Arm,
    /// The controller's model of the arm.
    pub model_arm: Arm,
    /// The camera in W.
    pub base_T_camera: Pose,
    /// Its inverse.
    pub camera_T_base: Pose,
    /// True intrinsics.
    pub k_true: Intrinsics,
    /// The controller's intrinsics: the scenario's guess, or those a calibration estimated.
    pub k_guess: Intrinsics,
    /// The object's polyhedron (O, m).
    pub object: Polyhedron,
    /// The object placed in W, for collision queries.
    pub collider: ObjectCollider,
    /// The object in W.
    pub base_T_object: Pose,
    /// The grasp in W.
    pub base_T_grasp: Pose,
    /// The grasp `D` in O.
    pub object_T_grasp: Pose,
    /// The planner's grasp (contacts, quality), when the scenario plans it.
    pub planned_grasp: Option<planning::Grasp>,
    /// The pre-grasp in W.
    pub base_T_pregrasp: Pose,
    /// The true marks in G (what the camera sees).
    pub marks: [Point3; 4],
    /// The marks in G as the controller knows them (the scenario's, or a hand-eye calibration's).
    pub controller_marks: [Point3; 4],
    /// The simulated hand-eye calibration behind `controller_marks`, when the scenario asks for one.
    pub calibration: Option<CalibrationSummary>,
    /// The scenario.
    pub scenario: Scenario,
}

impl World {
    /// Builds the world of a scenario; with `marks_from = "calibration"` the controller's marks come from a
    /// simulated hand-eye calibration in that world.
    pub fn new(scenario: &Scenario) -> Result<Self, SimError> {
        let mut world = Self::with_scenario_marks(scenario)?;
        if scenario.gripper.marks_from == MarksSource::Calibration {
            let options = CalibrationOptions {
                stations: scenario.gripper.calibration_stations,
                seed: scenario.camera.seed,
                pixel_noise_px: scenario.camera.noise_px,
                ..CalibrationOptions::default()
            };
            let cal = world.calibrate(&options).map_err(|e| Infeasible::Calibration(Box::new(e)))?;
            world.calibration = Some(CalibrationSummary::of(&cal));
            world.controller_marks = cal.marks_in_gripper;
            if let Some(k) = cal.estimated_intrinsics {
                world.k_guess = k;
            }
        }
        Ok(world)
    }

    /// The world with the controller knowing the scenario's marks (no calibration).
    fn with_scenario_marks(scenario: &Scenario) -> Result<Self, SimError> {
        scenario.validate().map_err(BadScenario::Invalid)?;
        let a = &scenario.arm;
        let model_arm = Arm::ur5e(a.tool_length_m);
        let true_arm = model_arm.with_errors(a.link_length_error, a.joint_offset_error_deg.to_radians());
        let base_T_camera = scenario.camera.base_T_camera().map_err(|e| BadScenario::Invalid(e.into()))?;
        let object = scenario.object.polyhedron().map_err(BadScenario::Invalid)?;
        let marks = scenario.gripper.marks().map_err(BadScenario::Invalid)?;
        let base_T_object = scenario.object.base_T_object(&object);
        let k_guess = scenario.camera.controller_intrinsics();
        let cell = Cell {
            object: object.clone(),
            base_T_object,
            base_T_camera,
            intrinsics: k_guess,
            arm: model_arm.clone(),
        };
        let (object_T_grasp, planned_grasp) = grasp::grasp(scenario, &cell)?;
        let base_T_grasp = base_T_object * object_T_grasp;
        let base_T_pregrasp =
            planning::Grasp::pre_grasp_of(&base_T_grasp, scenario.grasp.pre_grasp_distance_m);
        Ok(Self {
            true_arm,
            model_arm,
            camera_T_base: base_T_camera.inverse(),
            base_T_camera,
            k_true: scenario.camera.intrinsics.intrinsics(),
            k_guess,
            collider: ObjectCollider::new(&object, &base_T_object),
            object,
            base_T_object,
            base_T_grasp,
            object_T_grasp,
            planned_grasp,
            base_T_pregrasp,
            marks,
            controller_marks: marks,
            calibration: None,
            scenario: scenario.clone(),
        })
    }

    /// Runs a simulated hand-eye calibration in this world: the true arm and camera make the pixels, the
    /// controller's arm model and intrinsics estimate, the stations turn about the pre-grasp.
    pub fn calibrate(&self, options: &CalibrationOptions) -> Result<Calibration, CalibrationError> {
        let opening = self.scenario.gripper.opening_m;
        let collides =
            |base_T_gripper: &Pose| self.penetration(base_T_gripper, opening) > CONTACT_TOLERANCE_M;
        let bench = Bench {
            true_arm: &self.true_arm,
            model_arm: &self.model_arm,
            base_T_camera: self.base_T_camera,
            k_true: self.k_true,
            k_guess: self.k_guess,
            marks: self.marks,
            base_T_reference: self.base_T_pregrasp,
            seed_joints: self.scenario.arm.seed_joints_deg.map(f64::to_radians),
            collides: &collides,
        };
        calibration::run(&bench, options)
    }

    /// The two fingers and the palm as boxes in W, fingers open by `opening` (m): `[+y finger, −y finger,
    /// palm]`.
    pub fn gripper_boxes(&self, base_T_gripper: &Pose, opening: f64) -> [OrientedBox; 3] {
        let g = &self.scenario.gripper;
        let [ft, fw, fl] = g.finger_m;
        let zc = g.fingertip_m - fl / 2.0;
        let half_f = Vec3::new(fw / 2.0, ft / 2.0, fl / 2.0);
        let left = placed_box(base_T_gripper, Vec3::new(0.0, opening / 2.0 + ft / 2.0, zc), half_f);
        let right = placed_box(base_T_gripper, Vec3::new(0.0, -opening / 2.0 - ft / 2.0, zc), half_f);
        let [px, py, pz] = g.palm_m;
        let palm = placed_box(
            base_T_gripper,
            Vec3::new(0.0, 0.0, g.fingertip_m - fl - pz / 2.0),
            Vec3::new(px / 2.0, py / 2.0, pz / 2.0),
        );
        [left, right, palm]
    }

    /// The deepest penetration of a finger or the palm into the object or the table (m), fingers open by
    /// `opening` (m).
    pub fn penetration(&self, base_T_gripper: &Pose, opening: f64) -> f64 {
        self.gripper_boxes(base_T_gripper, opening)
            .iter()
            .map(|b| self.collider.penetration(b).max(below_table(b)))
            .fold(0.0, f64::max)
    }

    /// The marks' true pixels at a gripper pose in W.
    pub fn true_image(&self, base_T_gripper: &Pose) -> Option<[Point2; 4]> {
        project_marks(&self.k_true, &(self.camera_T_base * base_T_gripper), &self.marks).ok()
    }

    /// Whether every mark's disk (its centre `s_j`, px, the gripper at `base_T_gripper`) lies inside the
    /// true camera's image with [`START_DISK_MARGIN_PX`] to spare: its centre that far plus the disk's
    /// radius in pixels, `f r / z` at its depth `z`, from the border, and at least 5 px (a disk cut by the
    /// border is no mark to the detector, and a start showing 3 of them stops `marks_not_found` at its
    /// first frame).
    fn mark_disks_inside(&self, base_T_gripper: &Pose, s: &[Point2; 4]) -> bool {
        let camera_T_gripper = self.camera_T_base * base_T_gripper;
        let (k, r) = (&self.k_true, self.scenario.camera.mark_radius_m);
        s.iter().zip(&self.marks).all(|(p, b)| {
            let z = (camera_T_gripper * b).z;
            z > 0.0 && k.contains(p, (START_DISK_MARGIN_PX + k.fx.max(k.fy) * r / z).max(5.0))
        })
    }

    /// Two marks whose disks' images (radius `f r / z` at each one's depth, as in
    /// [`Self::mark_disks_inside`]) come closer than [`START_DISK_MARGIN_PX`] on each side, and their
    /// centres' distance (px): the detector sees one blob there (a start showing that stops
    /// `marks_not_found` at its first frame); `None` when every pair is apart.
    fn touching_disks(&self, base_T_gripper: &Pose, s: &[Point2; 4]) -> Option<(usize, usize, f64)> {
        let camera_T_gripper = self.camera_T_base * base_T_gripper;
        let (k, r) = (&self.k_true, self.scenario.camera.mark_radius_m);
        let radius: [f64; 4] =
            std::array::from_fn(|j| k.fx.max(k.fy) * r / (camera_T_gripper * self.marks[j]).z.max(1e-9));
        (0..4).flat_map(|i| (i + 1..4).map(move |j| (i, j))).find_map(|(i, j)| {
            let d = (s[i] - s[j]).norm();
            (d < radius[i] + radius[j] + 2.0 * START_DISK_MARGIN_PX).then_some((i, j, d))
        })
    }

    /// The marks' centroid in G (m).
    pub fn marks_centroid(&self) -> Point3 {
        Point3::from(self.marks.iter().fold(Vec3::zeros(), |a, p| a + p.coords) / 4.0)
    }

    /// A start pose (W) from the scenario's `[start]` relative to the pre-grasp, with its joint angles.
    pub fn start(&self, q_pre: &[f64; 6]) -> Result<[f64; 6], SimError> {
        let st = &self.scenario.start;
        if let Some(j) = st.joints_deg {
            let q = j.map(f64::to_radians);
            self.true_arm.check_limits(&q).map_err(Infeasible::StartJoints)?;
            return Ok(q);
        }
        let c_T_pre = self.camera_T_base * self.base_T_pregrasp;
        let c = (c_T_pre * self.marks_centroid()).coords;
        let about = |w: Vec3| {
            Pose::from_parts(Translation3::from(c), UnitQuaternion::from_scaled_axis(w))
                * Pose::from(Translation3::from(-c))
        };
        let fixed = Pose::from(Translation3::from(Vec3::from(st.translation_m)))
            * about(Vec3::from(st.rotation_deg.map(f64::to_radians)))
            * about(Vec3::z() * st.about_optical_axis_deg.to_radians());
        let mut rng = ChaCha8Rng::seed_from_u64(st.random_seed);
        let tries = if st.random_max_rotation_deg > 0.0 { 1000 } else { 1 };
        let mut draw = || {
            if st.random_max_rotation_deg > 0.0 {
                let axis = loop {
                    let v = Vec3::new(
                        rng.random_range(-1.0..1.0),
                        rng.random_range(-1.0..1.0),
                        rng.random_range(-1.0..1.0),
                    );
                    if v.norm() > 0.1 && v.norm() <= 1.0 {
                        break v.normalize();
                    }
                };
                let angle = rng.random_range(0.0..=st.random_max_rotation_deg).to_radians();
                let m = st.random_max_translation_m;
                let t =
                    Vec3::new(rng.random_range(-m..=m), rng.random_range(-m..=m), rng.random_range(-m..=m));
                Pose::from(Translation3::from(t)) * about(axis * angle)
            } else {
                Pose::identity()
            }
        };
        let drawn = tries > 1;
        let mut result = self.feasible_start(&(self.base_T_camera * draw() * fixed * c_T_pre), q_pre, drawn);
        for _ in 1..tries {
            if result.is_ok() {
                break;
            }
            result = self.feasible_start(&(self.base_T_camera * draw() * fixed * c_T_pre), q_pre, drawn);
        }
        Ok(result.map_err(Infeasible::Start)?)
    }

    /// The start's joints, or why it is refused; a `drawn` start (random) also needs its marks' whole disks
    /// inside the image ([`Self::mark_disks_inside`]; a given start, their centres 5 px inside) and apart
    /// ([`Self::touching_disks`]).
    fn feasible_start(
        &self,
        base_T_start: &Pose,
        q_pre: &[f64; 6],
        drawn: bool,
    ) -> Result<[f64; 6], StartRejected> {
        let q = self.true_arm.inverse(base_T_start, q_pre).map_err(StartRejected::Unreachable)?;
        let s = self.true_image(base_T_start).ok_or(StartRejected::MarkBehind)?;
        let inside = if drawn {
            self.mark_disks_inside(base_T_start, &s)
        } else {
            s.iter().all(|p| self.k_true.contains(p, 5.0))
        };
        if !inside {
            return Err(StartRejected::MarkOutside(s.map(|p| (p.x.round(), p.y.round()))));
        }
        if drawn && let Some((i, j, d)) = self.touching_disks(base_T_start, &s) {
            return Err(StartRejected::MarksTouch(i, j, d));
        }
        if self.penetration(base_T_start, self.scenario.gripper.opening_m) > CONTACT_TOLERANCE_M {
            return Err(StartRejected::Collides);
        }
        if let Some(angle) = self.plate_facing_deg(base_T_start)
            && angle > MAX_START_FACING_DEG
        {
            return Err(StartRejected::FacingAway(angle));
        }
        Ok(q)
    }

    /// The angle (deg) between the marks' plate normal on the marks' side (−z of G) and the direction from
    /// the marks' centroid to the camera, the gripper at `base_T_gripper`; `None` when no mark sits on the
    /// plate (every mark in front of the palm's back face: no plate is mounted, `crate::view`).
    pub fn plate_facing_deg(&self, base_T_gripper: &Pose) -> Option<f64> {
        let g = &self.scenario.gripper;
        let palm_back = g.fingertip_m - g.finger_m[2] - g.palm_m[2];
        if !self.marks.iter().any(|b| b.z <= palm_back + 1e-4) {
            return None;
        }
        let camera_T_gripper = self.camera_T_base * base_T_gripper;
        let normal = camera_T_gripper.rotation * -Vec3::z();
        let to_camera = -(camera_T_gripper * self.marks_centroid()).coords;
        let cos = normal.dot(&to_camera) / to_camera.norm();
        Some(cos.clamp(-1.0, 1.0).acos().to_degrees())
    }

    /// The true arm's joints at the pre-grasp: the inverse kinematics from the scenario's seed joints.
    pub fn pregrasp_joints(&self) -> Result<[f64; 6], SimError> {
        let seed = self.scenario.arm.seed_joints_deg.map(f64::to_radians);
        Ok(self.true_arm.inverse(&self.base_T_pregrasp, &seed).map_err(Infeasible::PreGraspUnreachable)?)
    }

    /// The true arm's joints at the grasp: the inverse kinematics from the pre-grasp's joints `q_pre`.
    pub fn grasp_joints(&self, q_pre: &[f64; 6]) -> Result<[f64; 6], SimError> {
        Ok(self.true_arm.inverse(&self.base_T_grasp, q_pre).map_err(Infeasible::GraspUnreachable)?)
    }

    /// Closes the fingers (coupled, symmetric) at `base_T_gripper` until the first finger touches the object:
    /// 1 mm steps, then bisection to 10 µm. Returns the opening at contact (m) and the number of new collisions
    /// on the way (`in_collision` carries the contact state across calls), or why there is no grasp: the
    /// object already touched with the jaws fully open, or nothing between the jaws.
    pub fn close_fingers(
        &self,
        base_T_gripper: &Pose,
        in_collision: &mut bool,
    ) -> Result<(f64, u32), FingerStop> {
        let opening = self.scenario.gripper.opening_m;
        let touch = |w: f64| {
            let [l, r, _] = self.gripper_boxes(base_T_gripper, w);
            self.collider.penetration(&l).max(self.collider.penetration(&r)) > 0.0
        };
        if touch(opening) {
            return Err(FingerStop::ObjectWiderThanOpening);
        }
        let mut collisions = 0;
        let (mut open, mut w) = (opening, opening);
        loop {
            if w <= 0.0 {
                return Err(FingerStop::NothingBetweenFingers);
            }
            w = (w - 1e-3).max(0.0);
            // Palm (or a finger's back) entering the object or the table on the way is a collision.
            let colliding = self.penetration(base_T_gripper, w) > CONTACT_TOLERANCE_M && !touch(w);
            if colliding && !*in_collision {
                collisions += 1;
            }
            *in_collision = colliding;
            if touch(w) {
                break;
            }
            open = w;
        }
        while open - w > 1e-5 {
            let mid = 0.5 * (open + w);
            if touch(mid) { w = mid } else { open = mid }
        }
        Ok((open, collisions))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_plate_faces_the_camera_at_the_pre_grasp_and_away_once_turned_over() {
        let world = World::new(&Scenario::default()).unwrap();
        let at = world.plate_facing_deg(&world.base_T_pregrasp).unwrap();
        assert!(at < MAX_START_FACING_DEG, "{at} deg at the pre-grasp");
        // Turned by 180° about an axis through the marks' centroid across the line of sight: the normal
        // flips about that axis and the direction to the camera stays, so the angle becomes 180° − it.
        let c_T_pre = world.camera_T_base * world.base_T_pregrasp;
        let c = (c_T_pre * world.marks_centroid()).coords;
        let across = c.cross(&Vec3::x()).normalize();
        let turn = Pose::from(Translation3::from(c))
            * Pose::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(across), std::f64::consts::PI),
            )
            * Pose::from(Translation3::from(-c));
        let over = world.base_T_camera * turn * c_T_pre;
        let away = world.plate_facing_deg(&over).unwrap();
        assert!((away - (180.0 - at)).abs() < 1e-9, "{away} against {at}");
        assert!(matches!(
            world.feasible_start(&over, &world.pregrasp_joints().unwrap(), true),
            Err(StartRejected::FacingAway(_) | StartRejected::Unreachable(_) | StartRejected::Collides)
        ));
    }

    /// A start whose mark's centre is 5 px inside the image but whose disk reaches the border is drawn
    /// again; with the whole disk [`START_DISK_MARGIN_PX`] inside it is kept. The gripper is moved along the camera's x axis
    /// (the marks' depths unchanged), so the pixel shifts are exact.
    #[test]
    fn a_start_with_a_mark_disk_cut_by_the_border_is_refused() {
        let world = World::new(&Scenario::default()).unwrap();
        let c_T_pre = world.camera_T_base * world.base_T_pregrasp;
        let s = world.true_image(&world.base_T_pregrasp).unwrap();
        assert!(world.mark_disks_inside(&world.base_T_pregrasp, &s));
        let (k, r) = (&world.k_true, world.scenario.camera.mark_radius_m);
        let j = (0..4).max_by(|&a, &b| s[a].x.total_cmp(&s[b].x)).unwrap();
        let z = (c_T_pre * world.marks[j]).z;
        let radius_px = k.fx * r / z;
        let right = f64::from(k.width) - 1.0;
        assert!(radius_px > 4.0, "{radius_px}");
        for (gap, inside) in [(6.0, false), (START_DISK_MARGIN_PX + 0.5 + radius_px, true)] {
            let dx = (right - gap - s[j].x) * z / k.fx;
            let base_T = world.base_T_camera * Pose::translation(dx, 0.0, 0.0) * c_T_pre;
            let moved = world.true_image(&base_T).unwrap();
            assert!((moved[j].x - (right - gap)).abs() < 1e-9 && k.contains(&moved[j], 5.0));
            assert_eq!(
                world.mark_disks_inside(&base_T, &moved),
                inside,
                "gap {gap} px, radius {radius_px} px"
            );
        }
    }

    /// At the pre-grasp no two mark disks touch; a mark's pixel moved to within the two disks' radii plus
    /// [`START_DISK_MARGIN_PX`] on each side of another's is refused, just beyond it kept.
    #[test]
    fn a_start_with_two_mark_disks_touching_is_refused() {
        let world = World::new(&Scenario::default()).unwrap();
        let pose = world.base_T_pregrasp;
        let s = world.true_image(&pose).unwrap();
        assert_eq!(world.touching_disks(&pose, &s), None);
        let c_T = world.camera_T_base * pose;
        let (k, r) = (&world.k_true, world.scenario.camera.mark_radius_m);
        let radius = |j: usize| k.fx.max(k.fy) * r / (c_T * world.marks[j]).z;
        let touch = radius(0) + radius(3) + 2.0 * START_DISK_MARGIN_PX;
        for (d, refused) in [(touch - 0.1, true), (touch + 0.1, false)] {
            let mut moved = s;
            moved[3] = s[0] + nalgebra::Vector2::new(0.6, 0.8) * d;
            let got = world.touching_disks(&pose, &moved);
            assert_eq!(got.is_some(), refused, "{d} px apart: {got:?}");
            if let Some((i, j, at)) = got {
                assert_eq!((i, j), (0, 3));
                assert!((at - d).abs() < 1e-9);
            }
        }
    }
}

//! Does the grasp still hold at the pose actually reached after servoing?
//!
//! [`check_reached_grasp`] closes the jaws along the gripper's y axis at the reached pose, finds the faces the
//! pads land on (`evaluate_grasp`: each pad presses on the face where the closing axis through the
//! gripper's origin leaves the solid on its side, its patch the pad footprint on that face) and reports, for the
//! run report: the angle of each contact normal to the squeeze direction against the friction cone's half-angle
//! `atan μ` (and the margin between them), the Ferrari–Canny ε at the reached pose (0 outside the cones), how
//! much of each pad touches its face, and the alignment error between the planned and the reached pose.

use crate::error::PlanError;
use crate::evaluate::evaluate_grasp;
use crate::gripper::Gripper;
use crate::options::PlanOptions;
use crate::plane;
use geometry::polyhedron::Polyhedron;
use geometry::{Pose, se3};

/// The grasp at the pose reached after servoing, against the planned one.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ReachedGrasp {
    /// Whether the grasp holds: both pads on the object, the opening within the jaw range, both contact
    /// normals inside their friction cones, and force closure (`epsilon > 0`).
    pub holds: bool,
    /// Why it does not hold (`"pad_misses_object"`, `"jaw_range"`, `"friction_cone"`, `"no_force_closure"`);
    /// `None` when it holds.
    pub failure: Option<&'static str>,
    /// Ferrari–Canny ε at the reached pose (0 when it does not hold).
    pub epsilon: f64,
    /// ε at the planned pose, for comparison.
    pub planned_epsilon: f64,
    /// Whether both squeeze directions lie inside the friction cones.
    pub in_friction_cones: bool,
    /// Half-angle of the friction cone, `atan μ` (rad).
    pub cone_half_angle: f64,
    /// The contacts at the reached pose (+y pad first).
    pub contacts: Vec<ReachedContact>,
    /// Distance between the contacted faces along the closing axis at the reached pose (m).
    pub opening: f64,
    /// The same at the planned pose (m).
    pub planned_opening: f64,
    /// Translation between the planned and the reached gripper origin (m).
    pub translation_error_m: f64,
    /// Rotation angle between the planned and the reached gripper orientation (rad).
    pub rotation_error_rad: f64,
}

/// One pad's contact at the reached pose.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ReachedContact {
    /// Angle between the face's inward normal and the squeeze direction (rad).
    pub normal_angle: f64,
    /// `cone_half_angle − normal_angle` (rad); negative outside the cone.
    pub cone_margin: f64,
    /// The contacted face's index in the model.
    pub face: usize,
    /// The fraction of the pad's area that lies on the face (1 = the whole pad).
    pub pad_coverage: f64,
}

/// Checks the grasp at `object_T_reached` (the gripper pose reached after servoing, object frame) against the
/// planned grasp `object_T_planned`, for a gripper and a pad friction coefficient `friction`.
pub fn check_reached_grasp(
    object: &Polyhedron,
    object_T_planned: &Pose,
    object_T_reached: &Pose,
    gripper: &Gripper,
    friction: f64,
) -> Result<ReachedGrasp, PlanError> {
    let options = PlanOptions { friction, ..PlanOptions::default() };
    let planned = evaluate_grasp(object, gripper, object_T_planned, &options)?;
    let reached = evaluate_grasp(object, gripper, object_T_reached, &options)?;
    let cone = friction.atan();
    let pad_area = gripper.pad_width * gripper.pad_height;
    // Pad coverage: the patch's area in the pad's plane (gripper x, z) over the pad's area.
    let inv = object_T_reached.inverse();
    let contacts = reached
        .contacts
        .iter()
        .zip(&reached.normal_angles)
        .map(|(c, &normal_angle)| {
            let poly: Vec<plane::P2> = c
                .patch
                .iter()
                .map(|p| {
                    let q = inv * p;
                    [q.x, q.z]
                })
                .collect();
            ReachedContact {
                normal_angle,
                cone_margin: cone - normal_angle,
                face: c.face,
                pad_coverage: (plane::area(&poly).abs() / pad_area).min(1.0),
            }
        })
        .collect();
    let in_range = reached.opening >= gripper.opening_min && reached.opening <= gripper.opening_max;
    let failure = if reached.contacts.len() < 2 {
        Some("pad_misses_object")
    } else if !in_range {
        Some("jaw_range")
    } else if !reached.in_friction_cones {
        Some("friction_cone")
    } else if reached.epsilon <= 0.0 {
        Some("no_force_closure")
    } else {
        None
    };
    let (rotation_error_rad, translation_error_m) = se3::distance(object_T_planned, object_T_reached);
    Ok(ReachedGrasp {
        holds: failure.is_none(),
        failure,
        epsilon: if failure.is_none() { reached.epsilon } else { 0.0 },
        planned_epsilon: planned.epsilon,
        in_friction_cones: reached.in_friction_cones,
        cone_half_angle: cone,
        contacts,
        opening: reached.opening,
        planned_opening: planned.opening,
        translation_error_m,
        rotation_error_rad,
    })
}

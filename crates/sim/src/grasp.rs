//! The grasp `D = object_T_gripper` of a scenario: planned off line by `planning::plan_grasps` (the
//! scenario's gripper, friction and table, the arm's reach and the camera's view of the marks), or fixed by
//! the scenario. `servograsp plan --scenario` and `servograsp run` both plan through [`options`], so they
//! agree by construction.

use crate::error::{BadScenario, Infeasible, SimError};
use crate::scenario::{GraspSource, Scenario};
use geometry::polyhedron::Polyhedron;
use geometry::{Intrinsics, Pose};
use planning::{ArmView, CameraView, Grasp, GraspPlan, Gripper, PlanOptions, Table, plan_grasps};
use robot::Arm;

/// The smallest distance between two marks' images the planner accepts (px).
pub const MIN_MARK_SEPARATION_PX: f64 = 20.0;
/// The smallest distance of a mark's image to the image border the planner accepts (px).
pub const MIN_BORDER_MARGIN_PX: f64 = 30.0;
/// Smallest distance of every joint to its limits at the pre-grasp and the grasp (deg).
pub const JOINT_MARGIN_DEG: f64 = 5.0;
/// Lowest height of the elbow, wrists and flange above the table (m).
pub const MIN_JOINT_HEIGHT_M: f64 = 0.05;
/// Clearance between the object and the fingers and palm (m): servoing ends within about a millimetre of
/// the goal, so a grasp that grazes the object with its palm would collide on the way.
pub const OBJECT_CLEARANCE_M: f64 = 0.003;

/// What the off-line planner knows of the cell: the object placed on the table, the controller's arm model,
/// the nominal camera placement and the controller's intrinsics (not the true arm or camera).
#[derive(Debug, Clone)]
pub struct Cell {
    /// The object's polyhedron (O, m).
    pub object: Polyhedron,
    /// The object in W.
    pub base_T_object: Pose,
    /// The camera in W (nominal placement).
    pub base_T_camera: Pose,
    /// The controller's intrinsics.
    pub intrinsics: Intrinsics,
    /// The controller's arm model.
    pub arm: Arm,
}

impl Cell {
    /// The cell of a scenario; the error names the key.
    pub fn of(scenario: &Scenario) -> Result<Self, String> {
        let object = scenario.object.polyhedron()?;
        Ok(Self {
            base_T_object: scenario.object.base_T_object(&object),
            object,
            base_T_camera: scenario.camera.base_T_camera().map_err(str::to_string)?,
            intrinsics: scenario.camera.controller_intrinsics(),
            arm: Arm::ur5e(scenario.arm.tool_length_m),
        })
    }
}

/// The planner's options for a scenario's cell: the arm filter (IK of pre-grasp and grasp from the
/// scenario's seed, joint margins, singularity, joints above the table), the camera filter (marks in view
/// and `min_mark_separation_px` apart, `border_margin_px` from the border, at the grasp and the pre-grasp),
/// the table, the pre-grasp stand-off, the approach with the jaws fully open, and the clearances.
pub fn options(
    scenario: &Scenario,
    cell: &Cell,
    gripper: &Gripper,
    min_mark_separation_px: f64,
    border_margin_px: f64,
) -> PlanOptions<'static> {
    PlanOptions {
        friction: scenario.grasp.friction,
        arm: Some(ArmView {
            arm: cell.arm.clone(),
            base_T_object: cell.base_T_object,
            seed: scenario.arm.seed_joints_deg.map(f64::to_radians),
            joint_margin: JOINT_MARGIN_DEG.to_radians(),
            min_singular_value: scenario.arm.singular_threshold,
            min_joint_height: MIN_JOINT_HEIGHT_M,
        }),
        camera: Some(CameraView::from_base(
            cell.intrinsics,
            &cell.base_T_camera,
            &cell.base_T_object,
            min_mark_separation_px,
            border_margin_px,
        )),
        table: Some(Table::base_plane(&cell.base_T_object)),
        standoff: scenario.grasp.pre_grasp_distance_m,
        object_clearance: OBJECT_CLEARANCE_M,
        approach_clearance: gripper.opening_max,
        ..PlanOptions::default()
    }
}

/// Plans the grasps of a scenario's cell, best first (empty when none is feasible). Every planner error is
/// about the scenario (a model the planner refuses, an impossible option or gripper): `BadScenario`, as
/// `servograsp plan` reports it; only an empty plan is infeasible (see [`plan`]).
pub fn plan_all(scenario: &Scenario, cell: &Cell) -> Result<GraspPlan, SimError> {
    let gripper = scenario.gripper.planning_gripper().map_err(BadScenario::Invalid)?;
    let options = options(scenario, cell, &gripper, MIN_MARK_SEPARATION_PX, MIN_BORDER_MARGIN_PX);
    plan_grasps(&cell.object, &gripper, &options).map_err(|e| {
        let reason = if e.is_model_error() { BadScenario::ObjectModel(e) } else { BadScenario::Planner(e) };
        reason.into()
    })
}

/// The best planned grasp of a scenario's cell, with the planner's rejection counts in the error when none
/// is feasible.
pub fn plan(scenario: &Scenario, cell: &Cell) -> Result<Grasp, SimError> {
    let result = plan_all(scenario, cell)?;
    result.grasps.into_iter().next().ok_or_else(|| {
        Infeasible::NoGrasp { rejected: result.rejected.iter().map(|(k, v)| (*k, *v)).collect() }.into()
    })
}

/// `D` and, when planned, the planner's grasp.
pub fn grasp(scenario: &Scenario, cell: &Cell) -> Result<(Pose, Option<Grasp>), SimError> {
    match scenario.grasp.source {
        GraspSource::Fixed => Ok((scenario.grasp.object_T_grasp(), None)),
        GraspSource::Planned => {
            let g = plan(scenario, cell)?;
            Ok((g.object_T_gripper, Some(g)))
        }
    }
}

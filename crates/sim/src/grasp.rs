//! The grasp `D = object_T_gripper` of a scenario: planned off line by `planning::plan_grasps` (the
//! scenario's gripper, friction, table, the arm's reach and the camera's view of the marks), or fixed by the
//! scenario.

use crate::scenario::{GraspSource, Scenario};
use crate::world::SimError;
use geometry::polyhedron::Polyhedron;
use geometry::{Intrinsics, Pose};
use planning::{CameraView, Grasp, PlanOptions, plan_grasps};
use robot::Arm;

/// The smallest distance between two marks' images the planner accepts (px).
pub const MIN_MARK_SEPARATION_PX: f64 = 20.0;
/// The smallest distance of a mark's image to the image border the planner accepts (px).
pub const MIN_BORDER_MARGIN_PX: f64 = 30.0;

/// What the off-line planner is told about the cell: the arm model, the nominal camera placement and the
/// intrinsics guess (it does not know the true arm or the true camera).
pub struct Cell<'a> {
    /// The controller's arm model.
    pub arm: &'a Arm,
    /// The object in W.
    pub base_T_object: &'a Pose,
    /// The camera in W (nominal placement).
    pub base_T_camera: &'a Pose,
    /// The controller's intrinsics.
    pub intrinsics: &'a Intrinsics,
}

/// Whether the arm reaches the grasp `base_T_object · D` and its pre-grasp (backed off by `pre_grasp` along
/// the approach z) within its joint limits, from the scenario's IK seed.
fn reachable(arm: &Arm, seed: &[f64; 6], base_T_grasp: &Pose, pre_grasp: f64) -> bool {
    let base_T_pregrasp = base_T_grasp * Pose::translation(0.0, 0.0, -pre_grasp);
    let Ok(q_pre) = arm.inverse(&base_T_pregrasp, seed) else {
        return false;
    };
    arm.inverse(base_T_grasp, &q_pre).is_ok_and(|q| arm.check_limits(&q).is_ok())
        && arm.check_limits(&q_pre).is_ok()
}

/// The best planned grasp of `object` in the cell, with the planner's rejection counts in the error when
/// none is feasible.
pub fn plan(scenario: &Scenario, object: &Polyhedron, cell: &Cell) -> Result<Grasp, SimError> {
    let gripper = scenario.gripper.planning_gripper().map_err(SimError::BadScenario)?;
    let seed = scenario.arm.seed_joints_deg.map(f64::to_radians);
    let pre_grasp = scenario.grasp.pre_grasp_distance_m;
    let base_T_object = *cell.base_T_object;
    let reach = move |object_T_gripper: &Pose| {
        reachable(cell.arm, &seed, &(base_T_object * object_T_gripper), pre_grasp)
    };
    let options = PlanOptions {
        friction: scenario.grasp.friction,
        standoff: pre_grasp,
        object_clearance: 0.003,
        camera: Some(CameraView {
            intrinsics: *cell.intrinsics,
            camera_T_object: cell.base_T_camera.inverse() * base_T_object,
            min_mark_separation: MIN_MARK_SEPARATION_PX,
            border_margin: MIN_BORDER_MARGIN_PX,
        }),
        reachable: Some(&reach),
        max_grasps: 1,
        ..PlanOptions::default()
    };
    let result = plan_grasps(object, &gripper, &options)
        .map_err(|e| SimError::Infeasible(format!("grasp planning: {e}")))?;
    result.grasps.into_iter().next().ok_or_else(|| {
        let counts: Vec<String> = result.rejected.iter().map(|(k, v)| format!("{k}: {v}")).collect();
        SimError::Infeasible(format!("grasp planning found no feasible grasp ({})", counts.join(", ")))
    })
}

/// `D` and, when planned, the planner's grasp.
pub fn grasp(
    scenario: &Scenario,
    object: &Polyhedron,
    cell: &Cell,
) -> Result<(Pose, Option<Grasp>), SimError> {
    match scenario.grasp.source {
        GraspSource::Fixed => Ok((scenario.grasp.object_T_grasp(), None)),
        GraspSource::Planned => {
            let g = plan(scenario, object, cell)?;
            Ok((g.object_T_gripper, Some(g)))
        }
    }
}

//! The goal image error of a fitted camera (shared by the examples of the final fit).

use sim::simulate::World;
use vision::camfit::PinholeView;

/// The RMS image error of the controller's marks at the grasp, `fit` against `truth` (as `goal_error_px`
/// of `report.json`).
pub fn goal_error(world: &World, truth: &PinholeView, fit: &PinholeView) -> f64 {
    let object_T_gripper = world.base_T_object.inverse() * world.base_T_grasp;
    let mut sq = 0.0;
    for m in &world.controller_marks {
        let p = object_T_gripper * m;
        sq += match (truth.project(&p), fit.project(&p)) {
            (Some(a), Some(b)) => (a - b).norm_squared(),
            _ => f64::INFINITY,
        };
    }
    (sq / world.controller_marks.len() as f64).sqrt()
}

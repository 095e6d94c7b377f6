//! New goals and intrinsics in the middle of a run: when the controller's `K` is estimated from the approach
//! itself and the object's localization and `s*` are recomputed with it before the final approach.

use super::{Controller, Phase};
use crate::error::CellError;
use crate::goal::Goals;
use crate::guard::KeepOutGuard;
use geometry::Intrinsics;

impl Controller {
    /// Servo from the next frame on to `goals` with the intrinsics `k`: the current phase's servo takes its
    /// goal (the grasp's once past the pre-grasp), the pose estimate and the twist are kept and the phase's
    /// filter restarts (the tracker refines the pose with `k` from the next frame). A keep-out, when the
    /// controller has one, is replaced by `keep_out` (it is placed from the grasp's estimated pose, which
    /// moved).
    pub fn retarget(
        &mut self,
        goals: Goals,
        k: Intrinsics,
        keep_out: Option<KeepOutGuard>,
    ) -> Result<(), CellError> {
        let goal = match self.phase {
            Phase::PreGrasp => goals.pre_grasp.unwrap_or(goals.grasp),
            Phase::Grasp | Phase::Close => goals.grasp,
        };
        let grasp = Self::servo_for(&self.config, Phase::Grasp, goals.grasp, k, self.marks)?;
        self.servo = Self::servo_for(&self.config, self.phase, goal, k, self.marks)?;
        self.grasp = grasp;
        self.goals = goals;
        self.intrinsics = k;
        if let Some(sup) = &mut self.supervisor {
            sup.state = sup.state.restart();
        }
        if let (Some(_), Some(guard)) = (&self.keep_out, keep_out) {
            self.keep_out = Some(guard);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use crate::tests_support::{k, marks, pose_at};
    use crate::{CellConfig, Controller, Frame, Goals, Observation, Phase};
    use geometry::Intrinsics;

    #[test]
    fn the_new_goal_and_intrinsics_are_servoed_to() {
        let goal_pose = pose_at(0.0, 0.0, 0.5, [0.0, 0.0, 0.0]);
        let s_goal = servo::project_marks(&k(), &goal_pose, &marks()).unwrap();
        let goals = Goals::from_images(&k(), &marks(), None, &s_goal).unwrap();
        let mut c = Controller::new(CellConfig::default(), goals, k(), marks()).unwrap();
        let now = pose_at(0.02, 0.0, 0.5, [0.0, 0.0, 0.0]);
        let s = servo::project_marks(&k(), &now, &marks()).unwrap();
        let frame = Frame { stamp_s: 0.0, observation: Observation::Marks(s.map(Some)), joints: None };
        c.on_frame(&frame);
        // The new goal is where the gripper is: seen with the new intrinsics.
        let k2 = Intrinsics { fx: 1.05 * k().fx, ..k() };
        let s2 = servo::project_marks(&k2, &now, &marks()).unwrap();
        let goals2 = Goals::from_images(&k2, &marks(), None, &s2).unwrap();
        c.retarget(goals2, k2, None).unwrap();
        assert_eq!(c.phase(), Phase::Grasp);
        assert_eq!(c.goal().image, s2);
        assert_eq!(c.goals().grasp.image, s2);
        assert!(c.retarget(goals2, Intrinsics { fx: -1.0, ..k2 }, None).is_err());
    }
}

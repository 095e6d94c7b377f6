//! Off-line grasp planning for a parallel-jaw gripper on polyhedral objects.

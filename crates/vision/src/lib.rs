//! Images and what is found in them: the gripper marks, line segments, junctions, matching.

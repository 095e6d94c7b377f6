//! Plan a grasp of a polyhedral object and read the result: the grasp `D = object_T_gripper`, its quality,
//! its pre-grasp, and why the other candidates were dropped.
//!
//! `cargo run -p servograsp-planning --example plan_a_grasp [MODEL.json|MODEL.obj]` (the built-in box without
//! an argument).

use geometry::polyhedron::Polyhedron;
use planning::{Gripper, PlanOptions, plan_grasps};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // 1. The object model (metres, object frame; faces counter-clockwise seen from outside).
    let object = match std::env::args().nth(1) {
        Some(path) if path.ends_with(".obj") => Polyhedron::from_obj_str(&std::fs::read_to_string(path)?)?,
        Some(path) => Polyhedron::from_json_str(&std::fs::read_to_string(path)?)?,
        None => Polyhedron::builtin("box")?,
    };
    // 2. The gripper (the default parallel jaw: 2 × 2 cm pads, 8.5 cm stroke) and the options: friction 0.5,
    //    the table under the object's lowest face, no arm and no camera filter.
    let gripper = Gripper::default();
    let options = PlanOptions { friction: 0.5, standoff: 0.1, ..PlanOptions::default() };
    // 3. Plan: grasps best first; a refused model (too many faces, a vertex on no face, several solids) is a
    //    typed error.
    let plan = plan_grasps(&object, &gripper, &options)?;
    let Some(best) = plan.grasps.first() else {
        println!("no feasible grasp; rejected: {:?}", plan.rejected);
        return Ok(());
    };
    // 4. Read the best grasp: D (gripper frame at the grasp, in the object frame), ε, the pad opening, the
    //    contacted faces, and the pre-grasp the servoing aims at first (10 cm back along the approach).
    let d = best.object_T_gripper;
    let pre = best.pre_grasp(options.standoff);
    println!("D = object_T_gripper:\n{}", d.to_homogeneous());
    println!(
        "epsilon {:.4}, score {:.4}, opening {:.1} mm, faces {} and {}",
        best.epsilon,
        best.score,
        best.opening * 1e3,
        best.contacts[0].face,
        best.contacts[1].face
    );
    println!("pre-grasp origin (object frame, m): {:?}", pre.translation.vector.as_slice());
    // 5. The bookkeeping: samples tried, hulls computed, and the reasons (typed `planning::Reject`) others failed.
    println!("{} samples, {} ε hulls; rejected: {:?}", plan.samples, plan.epsilon_evaluations, plan.rejected);
    Ok(())
}

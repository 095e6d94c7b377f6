//! Plan a grasp of a polyhedral object and read the result: the grasp `D = object_T_gripper`, its quality,
//! its pre-grasp, and why the other candidates were dropped.
//!
//! `cargo run -p servograsp-planning --example plan_a_grasp [MODEL.json|MODEL.obj]` (the built-in box without
//! an argument).

use geometry::polyhedron::Polyhedron;
use planning::{Gripper, PlanOptions, plan_grasps};

#[cfg_attr(test, allow(dead_code))]
fn main() -> Result<(), Box<dyn std::error::Error>> {
    plan_and_print(std::env::args().nth(1)).map(|_| ())
}

/// Plans the model of `path` (the built-in box when `None`) and prints the best grasp; returns it with the
/// standoff of its pre-grasp.
fn plan_and_print(
    path: Option<String>,
) -> Result<Option<(planning::Grasp, f64)>, Box<dyn std::error::Error>> {
    // 1. The object model (metres, object frame; faces counter-clockwise seen from outside).
    let object = match path {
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
        return Ok(None);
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
    Ok(Some((best.clone(), options.standoff)))
}

#[cfg(test)]
mod tests {
    /// The built-in box: a force-closure grasp on two opposite faces, its pre-grasp 10 cm back along the
    /// gripper's approach axis (z of G).
    #[test]
    fn the_box_gets_an_antipodal_grasp_and_its_pre_grasp() {
        let (best, standoff) = super::plan_and_print(None).unwrap().expect("a grasp of the box");
        assert!(best.epsilon > 0.0);
        let object = geometry::polyhedron::Polyhedron::builtin("box").unwrap();
        let (n0, n1) = (object.face_normal(best.contacts[0].face), object.face_normal(best.contacts[1].face));
        assert!(n0.dot(&n1) < -0.999, "opposite faces: {n0} {n1}");
        let d = best.object_T_gripper;
        let back = d.translation.vector - d.rotation * geometry::Vec3::z() * standoff;
        assert!((best.pre_grasp(standoff).translation.vector - back).norm() < 1e-12);
        assert!(super::plan_and_print(Some("/nonexistent/model.json".into())).is_err());
    }
}

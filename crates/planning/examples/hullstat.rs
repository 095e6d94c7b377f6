//! Facet counts and timings of the wrench hull (development aid).
use geometry::polyhedron::Polyhedron;
use planning::{Gripper, PlanOptions, plan_grasps};
fn main() {
    let object = Polyhedron::builtin("box").unwrap();
    let plan = plan_grasps(&object, &Gripper::default(), &PlanOptions::default()).unwrap();
    let g = &plan.grasps[0];
    let com = object.centre_of_mass();
    let lambda = object.max_distance_from(&com);
    let w = planning::quality::primitive_wrenches(&g.contacts, 0.5, 8, &com, lambda);
    let mut best = std::time::Duration::MAX;
    let mut h = planning::hull::Hull::new(&w, 0.0).unwrap();
    for _ in 0..30 {
        let t = std::time::Instant::now();
        h = planning::hull::Hull::new(&w, 0.0).unwrap();
        best = best.min(t.elapsed());
    }
    println!("{} points, {} facets, min {:?}, eps {}", w.len(), h.facets.len(), best, h.depth(&[0.0; 6]));
    println!("samples {} evals {} rejected {:?}", plan.samples, plan.epsilon_evaluations, plan.rejected);
    for g in &plan.grasps {
        println!(
            "eps {:.4} score {:.4} tilt {:.2} com {:.4} margin {:.4}",
            g.epsilon, g.score, g.approach_tilt, g.com_distance, g.margin
        );
    }
}

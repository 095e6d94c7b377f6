//! Facet counts and timings of the wrench hull (development aid).
use geometry::polyhedron::Polyhedron;
use planning::{Gripper, PlanOptions, plan_grasps};
fn cpu_seconds() -> f64 {
    let s = std::fs::read_to_string("/proc/self/stat").unwrap();
    let f: Vec<&str> = s.rsplit(')').next().unwrap().split_whitespace().collect();
    (f[11].parse::<f64>().unwrap() + f[12].parse::<f64>().unwrap()) / 100.0
}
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
    let c0 = cpu_seconds();
    for _ in 0..200 {
        h = planning::hull::Hull::new(&w, 0.0).unwrap();
    }
    println!("cpu per hull {:.3} ms", (cpu_seconds() - c0) / 200.0 * 1e3);
    let opts = PlanOptions::default();
    let c0 = cpu_seconds();
    for name in geometry::polyhedron::BUILTIN_NAMES {
        let o = Polyhedron::builtin(name).unwrap();
        for _ in 0..10 {
            plan_grasps(&o, &Gripper::default(), &opts).unwrap();
        }
    }
    println!("cpu per plan (builtins) {:.2} ms", (cpu_seconds() - c0) / 50.0 * 1e3);
    println!("{} points, {} facets, min {:?}, eps {}", w.len(), h.facets.len(), best, h.depth(&[0.0; 6]));
    println!("samples {} evals {} rejected {:?}", plan.samples, plan.epsilon_evaluations, plan.rejected);
    for g in &plan.grasps {
        println!(
            "eps {:.4} score {:.4} tilt {:.2} com {:.4} margin {:.4}",
            g.epsilon, g.score, g.approach_tilt, g.com_distance, g.margin
        );
    }
}

//! CPU time of `plan_grasps` per object (user + system time from /proc, so it is not inflated by other
//! processes on a loaded machine): `cargo run --release -p servograsp-planning --example plan_profile`.
use geometry::polyhedron::{BUILTIN_NAMES, Polyhedron};
use planning::{Gripper, PlanOptions, plan_grasps};

#[path = "common/scene.rs"]
mod scene;
use scene::scene_options;

fn cpu_seconds() -> f64 {
    let s = std::fs::read_to_string("/proc/self/stat").expect("Linux /proc");
    let f: Vec<&str> = s.rsplit(')').next().unwrap_or("").split_whitespace().collect();
    (f[11].parse::<f64>().unwrap_or(0.0) + f[12].parse::<f64>().unwrap_or(0.0)) / 100.0
}

/// The `sides`-gon prism of [`Polyhedron::prism`] with every face split into triangles (fans), as an OBJ export
/// would give it: `4 sides − 4` triangles.
fn triangulated(p: &Polyhedron) -> Polyhedron {
    let faces: Vec<Vec<usize>> =
        p.faces().iter().flat_map(|f| (1..f.len() - 1).map(move |k| vec![f[0], f[k], f[k + 1]])).collect();
    Polyhedron::new(p.vertices().to_vec(), faces).unwrap()
}

#[cfg_attr(test, allow(dead_code))]
fn main() {
    table(40);
}

/// The table, each figure over `reps` plans.
fn table(reps: usize) {
    let profile: Vec<[f64; 2]> = (0..198)
        .map(|k| {
            let t = std::f64::consts::TAU * k as f64 / 198.0;
            [0.03 * t.cos(), 0.03 * (1.0 + t.sin())]
        })
        .collect();
    let mut objects: Vec<(String, Polyhedron)> =
        BUILTIN_NAMES.iter().map(|n| (n.to_string(), Polyhedron::builtin(n).unwrap())).collect();
    objects.push(("prism-200-faces".into(), Polyhedron::prism(&profile, 0.05).unwrap()));
    let profile50: Vec<[f64; 2]> = (0..50)
        .map(|k| {
            let t = std::f64::consts::TAU * k as f64 / 50.0;
            [0.03 * t.cos(), 0.03 * (1.0 + t.sin())]
        })
        .collect();
    objects.push(("triangulated-prism".into(), triangulated(&Polyhedron::prism(&profile50, 0.05).unwrap())));
    let default_gripper = Gripper::default();
    let default_options = PlanOptions::default();
    println!(
        "| object | faces | setup | CPU ms per plan | samples | ε evaluations | unexamined | grasps | best ε |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for (name, object) in &objects {
        let (scene_gripper, scene) = scene_options(object);
        for (setup, gripper, options) in
            [("default", &default_gripper, &default_options), ("scene", &scene_gripper, &scene)]
        {
            let c0 = cpu_seconds();
            let mut plan = plan_grasps(object, gripper, options).unwrap();
            for _ in 1..reps {
                plan = plan_grasps(object, gripper, options).unwrap();
            }
            let ms = (cpu_seconds() - c0) / reps as f64 * 1e3;
            println!(
                "| {name} | {} | {setup} | {ms:.1} | {} | {} | {} | {} | {:.4} |",
                object.faces().len(),
                plan.samples,
                plan.epsilon_evaluations,
                plan.unexamined,
                plan.grasps.len(),
                plan.grasps.first().map_or(0.0, |g| g.epsilon)
            );
        }
    }
}

#[cfg(test)]
mod tests {
    /// The harness runs end to end (one plan per row; the figures come from `cargo run --release`).
    #[test]
    fn the_table_runs() {
        super::table(1);
    }
}

//! CPU time of `plan_grasps` on large triangulated models (a fine-grid box and a sphere-ish mesh of 2,000, 8,000
//! and 20,000 faces): `cargo run --release -p servograsp-planning --example plan_large`.
use planning::{Gripper, PlanOptions, plan_grasps};

#[path = "common/meshes.rs"]
mod meshes;

fn cpu_seconds() -> f64 {
    let s = std::fs::read_to_string("/proc/self/stat").expect("Linux /proc");
    let f: Vec<&str> = s.rsplit(')').next().unwrap_or("").split_whitespace().collect();
    (f[11].parse::<f64>().unwrap_or(0.0) + f[12].parse::<f64>().unwrap_or(0.0)) / 100.0
}

#[cfg_attr(test, allow(dead_code))]
fn main() {
    let sizes: Vec<usize> = std::env::args().skip(1).filter_map(|a| a.parse().ok()).collect();
    table(if sizes.is_empty() { vec![2_000, 8_000, 20_000] } else { sizes });
}

/// The table for models of about `sizes` faces.
fn table(sizes: Vec<usize>) {
    let (gripper, options) = (Gripper::default(), PlanOptions::default());
    println!("| model | faces | build CPU s | plan CPU s | grasps | best ε |");
    println!("|---|---|---|---|---|---|");
    for &faces in &sizes {
        for (name, spherical) in [("grid box 5 × 4 × 8 cm", false), ("sphere-ish (r = 5.4 cm)", true)] {
            let c0 = cpu_seconds();
            let object = meshes::grid_box([0.05, 0.04, 0.08], meshes::grid_for(faces), spherical);
            let c1 = cpu_seconds();
            let plan = plan_grasps(&object, &gripper, &options);
            let c2 = cpu_seconds();
            let (n, eps) = match &plan {
                Ok(p) => (p.grasps.len().to_string(), p.grasps.first().map_or(0.0, |g| g.epsilon)),
                Err(e) => (format!("refused: {e}"), 0.0),
            };
            println!(
                "| {name} | {} | {:.2} | {:.2} | {n} | {eps:.4} |",
                object.faces().len(),
                c1 - c0,
                c2 - c1
            );
        }
    }
}

#[cfg(test)]
mod tests {
    /// The harness runs end to end (models of about 200 faces; the figures come from `cargo run --release`).
    #[test]
    fn the_table_runs() {
        super::table(vec![200]);
    }
}

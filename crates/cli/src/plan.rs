//! `servograsp plan`: off-line grasp planning for the parallel-jaw gripper on a polyhedral object.

use crate::error::CliError;
use crate::io::{print_json, read_json, read_text};
use geometry::polyhedron::Polyhedron;
use planning::{Gripper, PlanOptions, plan_grasps};
use serde::Serialize;
use std::collections::BTreeMap;

/// Arguments of `servograsp plan`.
#[derive(clap::Args, Debug)]
pub struct PlanArgs {
    /// Object model: a JSON file `{"vertices", "faces"}` (metres, faces counter-clockwise seen from outside),
    /// an OBJ file (`.obj`), `-` for JSON on standard input, or `builtin:NAME` (box, l-block, house, wedge,
    /// u-block).
    #[arg(long)]
    pub object: String,
    /// Gripper model (JSON, see docs/planning.md); the built-in default gripper when absent.
    #[arg(long)]
    pub gripper: Option<String>,
    /// Coulomb friction coefficient at the pads.
    #[arg(long, default_value_t = 0.5)]
    pub friction: f64,
}

#[derive(Serialize)]
struct ContactOut {
    face: usize,
    normal: [f64; 3],
    patch: Vec<[f64; 3]>,
}

#[derive(Serialize)]
struct GraspOut {
    object_T_gripper: [[f64; 4]; 4],
    epsilon: f64,
    score: f64,
    opening: f64,
    margin: f64,
    com_distance: f64,
    approach_tilt: f64,
    contacts: Vec<ContactOut>,
}

#[derive(Serialize)]
struct TableOut {
    normal: [f64; 3],
    offset: f64,
}

#[derive(Serialize)]
struct PlanOut {
    grasps: Vec<GraspOut>,
    rejected: BTreeMap<&'static str, usize>,
    skipped_filters: Vec<String>,
    table: TableOut,
    samples: usize,
    epsilon_evaluations: usize,
}

fn load_object(spec: &str) -> Result<Polyhedron, CliError> {
    let bad = |e: geometry::polyhedron::PolyhedronError| CliError::field("--object", e);
    if let Some(name) = spec.strip_prefix("builtin:") {
        return Polyhedron::builtin(name).map_err(bad);
    }
    let text = read_text(spec)?;
    if spec.to_ascii_lowercase().ends_with(".obj") {
        Polyhedron::from_obj_str(&text).map_err(bad)
    } else {
        Polyhedron::from_json_str(&text).map_err(bad)
    }
}

/// Runs `servograsp plan`: prints the grasps best first; exit code 3 when none is feasible.
pub fn run(args: PlanArgs) -> Result<(), CliError> {
    if !(args.friction.is_finite() && args.friction > 0.0) {
        return Err(CliError::field(
            "--friction",
            format!("must be a positive number, got {}", args.friction),
        ));
    }
    let object = load_object(&args.object)?;
    let gripper = match &args.gripper {
        Some(path) => {
            let g: Gripper = read_json(path)?;
            g.validate().map_err(|e| CliError::field("--gripper", e))?;
            g
        }
        None => Gripper::default(),
    };
    let options = PlanOptions { friction: args.friction, ..PlanOptions::default() };
    let plan = plan_grasps(&object, &gripper, &options).map_err(|e| CliError::BadInput(e.to_string()))?;
    let v3 = |v: &geometry::Vec3| [v.x, v.y, v.z];
    let out = PlanOut {
        grasps: plan
            .grasps
            .iter()
            .map(|g| GraspOut {
                object_T_gripper: geometry::se3::to_rows(&g.object_T_gripper),
                epsilon: g.epsilon,
                score: g.score,
                opening: g.opening,
                margin: g.margin,
                com_distance: g.com_distance,
                approach_tilt: g.approach_tilt,
                contacts: g
                    .contacts
                    .iter()
                    .map(|c| ContactOut {
                        face: c.face,
                        normal: v3(&c.normal),
                        patch: c.patch.iter().map(|p| v3(&p.coords)).collect(),
                    })
                    .collect(),
            })
            .collect(),
        rejected: plan.rejected.clone(),
        skipped_filters: plan.skipped_filters.clone(),
        table: TableOut { normal: v3(&plan.table.normal), offset: plan.table.offset },
        samples: plan.samples,
        epsilon_evaluations: plan.epsilon_evaluations,
    };
    print_json(&out)?;
    if plan.grasps.is_empty() {
        let counts: Vec<String> = plan.rejected.iter().map(|(k, v)| format!("{k}: {v}")).collect();
        return Err(CliError::Failed(format!("no feasible grasp (rejected: {})", counts.join(", "))));
    }
    Ok(())
}

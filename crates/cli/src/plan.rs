//! `servograsp plan`: off-line grasp planning for the parallel-jaw gripper on a polyhedral object.

use crate::error::CliError;
use crate::io::{parse_json, place_of, print_json, read_text};
use geometry::polyhedron::Polyhedron;
use planning::{Gripper, PlanOptions, plan_grasps};
use serde::Serialize;
use sim::grasp::Cell;
use sim::scenario::Scenario;
use std::collections::BTreeMap;

/// Arguments of `servograsp plan`.
#[derive(clap::Args, Debug)]
pub struct PlanArgs {
    /// Object model: a JSON file `{"vertices", "faces"}` (metres, faces counter-clockwise seen from outside),
    /// an OBJ file (`.obj`), `-` for JSON on standard input, or `builtin:NAME` (box, l-block, house, wedge,
    /// u-block).
    /// Required without `--scenario`; with it the scenario gives the object.
    #[arg(long)]
    pub object: Option<String>,
    /// Gripper model (JSON, see docs/planning.md); the built-in default gripper when absent.
    #[arg(long)]
    pub gripper: Option<String>,
    /// Coulomb friction coefficient at the pads (default: the scenario's `grasp.friction`, else 0.5).
    #[arg(long)]
    pub friction: Option<f64>,
    /// Scenario (TOML, the simulator's format): the object placed as it says, its gripper (unless
    /// `--gripper`), and the arm-reachability and mark-visibility filters.
    #[arg(long)]
    pub scenario: Option<String>,
    /// With a scenario: the smallest distance between two marks' images (px; default: the simulator's 20).
    #[arg(long)]
    pub min_mark_separation: Option<f64>,
    /// With a scenario: the smallest distance of a mark's image to the image border (px; default: the
    /// simulator's 30).
    #[arg(long)]
    pub border_margin: Option<f64>,
}

#[derive(Serialize)]
struct ContactOut {
    face: usize,
    normal: [f64; 3],
    patch: Vec<[f64; 3]>,
}

#[derive(Serialize)]
struct JointsOut {
    pregrasp_rad: [f64; 6],
    grasp_rad: [f64; 6],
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
    #[serde(skip_serializing_if = "Option::is_none")]
    joints: Option<JointsOut>,
    contacts: Vec<ContactOut>,
}

#[derive(Serialize)]
struct ScenarioOut {
    name: String,
    base_T_object: [[f64; 4]; 4],
    standoff: f64,
    friction: f64,
    min_mark_separation: f64,
    border_margin: f64,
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
    unexamined: usize,
    #[serde(skip_serializing_if = "Option::is_none")]
    scenario: Option<ScenarioOut>,
}

fn load_object(spec: &str) -> Result<Polyhedron, CliError> {
    match spec.strip_prefix("builtin:") {
        Some(name) => Polyhedron::builtin(name).map_err(bad_object),
        None => parse_object(&read_text(spec)?, spec),
    }
}

fn bad_object(e: geometry::polyhedron::PolyhedronError) -> CliError {
    CliError::field("--object", crate::messages::plain_serde_message(&e.to_string()))
}

/// The `--object` model read from `path` (Wavefront OBJ by the `.obj` extension, else JSON), checked as
/// the planner needs it (one closed solid, every vertex on a face, at most the planner's face count).
pub fn parse_object(text: &str, path: &str) -> Result<Polyhedron, CliError> {
    let object = if path.to_ascii_lowercase().ends_with(".obj") {
        Polyhedron::from_obj_str(text).map_err(bad_object)?
    } else {
        Polyhedron::from_json_str(text).map_err(bad_object)?
    };
    planning::model::check_model(&object).map_err(|e| CliError::field("--object", e))?;
    Ok(object)
}

/// The `--gripper` document read from `place`, checked.
pub fn parse_gripper(text: &str, place: &str) -> Result<Gripper, CliError> {
    let g: Gripper = parse_json(text, place)?;
    g.validate().map_err(|e| CliError::field("--gripper", e))?;
    Ok(g)
}

/// The `--scenario` and its cell, when given.
fn load_scenario(args: &PlanArgs) -> Result<(Option<Scenario>, Option<Cell>), CliError> {
    let scenario = match &args.scenario {
        Some(path) => Some(crate::io::read_scenario(path)?),
        None => None,
    };
    let cell = match &scenario {
        Some(sc) => Some(Cell::of(sc).map_err(|e| CliError::BadInput(format!("scenario: {e}")))?),
        None => None,
    };
    Ok((scenario, cell))
}

/// The object: `--object` or the scenario's, not both.
fn load_object_of(args: &PlanArgs, cell: Option<&Cell>) -> Result<Polyhedron, CliError> {
    Ok(match (&args.object, cell) {
        (Some(_), Some(_)) => {
            return Err(CliError::field(
                "--object",
                "cannot be combined with --scenario (it gives the object)",
            ));
        }
        (Some(spec), None) => load_object(spec)?,
        (None, Some(c)) => c.object.clone(),
        (None, None) => return Err(CliError::field("--object", "required (or give --scenario)")),
    })
}

/// The gripper: `--gripper`, else the scenario's, else the default.
fn load_gripper(args: &PlanArgs, scenario: Option<&Scenario>) -> Result<Gripper, CliError> {
    Ok(match (&args.gripper, scenario) {
        (Some(path), _) => parse_gripper(&read_text(path)?, &place_of(path))?,
        (None, Some(sc)) => {
            sc.gripper.planning_gripper().map_err(|e| CliError::BadInput(format!("scenario: {e}")))?
        }
        (None, None) => Gripper::default(),
    })
}

/// The JSON answer of `plan`.
fn plan_out(plan: &planning::GraspPlan, scenario: Option<ScenarioOut>) -> PlanOut {
    PlanOut {
        grasps: plan.grasps.iter().map(GraspOut::of).collect(),
        rejected: plan.rejected.clone(),
        skipped_filters: plan.skipped_filters.clone(),
        table: TableOut { normal: v3(&plan.table.normal), offset: plan.table.offset },
        samples: plan.samples,
        epsilon_evaluations: plan.epsilon_evaluations,
        unexamined: plan.unexamined,
        scenario,
    }
}

fn v3(v: &geometry::Vec3) -> [f64; 3] {
    [v.x, v.y, v.z]
}

impl GraspOut {
    fn of(g: &planning::Grasp) -> Self {
        GraspOut {
            object_T_gripper: geometry::se3::to_rows(&g.object_T_gripper),
            epsilon: g.epsilon,
            score: g.score,
            opening: g.opening,
            margin: g.margin,
            com_distance: g.com_distance,
            approach_tilt: g.approach_tilt,
            joints: g.joints.map(|j| JointsOut { pregrasp_rad: j.pregrasp, grasp_rad: j.grasp }),
            contacts: g.contacts.iter().map(ContactOut::of).collect(),
        }
    }
}

impl ContactOut {
    fn of(c: &planning::Contact) -> Self {
        ContactOut {
            face: c.face,
            normal: v3(&c.normal),
            patch: c.patch.iter().map(|p| v3(&p.coords)).collect(),
        }
    }
}

/// Runs `servograsp plan`: prints the grasps best first; exit code 3 when none is feasible.
pub fn run(args: PlanArgs) -> Result<(), CliError> {
    if let Some(mu) = args.friction
        && !(mu.is_finite() && mu > 0.0)
    {
        return Err(CliError::field("--friction", format!("must be a positive number, got {mu}")));
    }
    let (scenario, cell) = load_scenario(&args)?;
    let object = load_object_of(&args, cell.as_ref())?;
    let gripper = load_gripper(&args, scenario.as_ref())?;
    let friction = args.friction.or(scenario.as_ref().map(|sc| sc.grasp.friction)).unwrap_or(0.5);
    let mut options = PlanOptions { friction, ..PlanOptions::default() };
    let mut scenario_out = None;
    if let (Some(sc), Some(cell)) = (&scenario, &cell) {
        let min_sep = args.min_mark_separation.unwrap_or(sim::grasp::MIN_MARK_SEPARATION_PX);
        let margin = args.border_margin.unwrap_or(sim::grasp::MIN_BORDER_MARGIN_PX);
        for (name, v) in [("--min-mark-separation", min_sep), ("--border-margin", margin)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(CliError::field(name, format!("must be a finite number >= 0, got {v}")));
            }
        }
        options = sim::grasp::options(sc, cell, &gripper, min_sep, margin);
        options.friction = friction;
        scenario_out = Some(ScenarioOut {
            name: sc.name.clone(),
            base_T_object: geometry::se3::to_rows(&cell.base_T_object),
            standoff: options.standoff,
            friction,
            min_mark_separation: min_sep,
            border_margin: margin,
        });
    }
    let plan =
        plan_grasps(&object, &gripper, &options).map_err(|e| match (e.is_model_error(), &args.scenario) {
            // A model the planner refuses (too many faces, a vertex on no face, several solids): bad input, named.
            (true, None) => CliError::field("--object", e),
            (true, Some(_)) => CliError::field("object", e),
            (false, _) => CliError::BadInput(e.to_string()),
        })?;
    let out = plan_out(&plan, scenario_out);
    print_json(&out)?;
    if plan.grasps.is_empty() {
        let counts: Vec<String> = plan.rejected.iter().map(|(k, v)| format!("{k}: {v}")).collect();
        return Err(CliError::Failed(format!("no feasible grasp (rejected: {})", counts.join(", "))));
    }
    Ok(())
}

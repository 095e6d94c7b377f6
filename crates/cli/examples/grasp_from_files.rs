//! The method end to end from files (Horaud, Dornaika, Bard and Laugier 1997), the four calls a real cell
//! makes:
//! 1. off line, plan a grasp `D = object_T_gripper` of a built-in object model (`planning::plan_grasps`, with
//!    the cell's arm reach and camera view as filters);
//! 2. localize the object in one PNG image from a rough camera guess (`vision::locate::locate`): the 3x4
//!    camera `M` and its intrinsics `K`;
//! 3. the goal images `s*_j = M D B_j` of the gripper's marks `B_j`, at the pre-grasp and at the grasp
//!    (`cell::goal::localized_goal_image`, `cell::Goals`);
//! 4. the cell's controller fed with recorded marks, one frame a line `stamp_s u1 v1 u2 v2 u3 v3 u4 v4`
//!    (`cell::replay`, through `cell::Controller::on_frame`): the gripper's body twist in G for each frame.
//!
//! `cargo run --release -p servograsp --example grasp_from_files [-- DIR]`. DIR holds `object.png`,
//! `guess.json` (`{"intrinsics": {fx, fy, cx, cy, width, height}, "camera_T_object": 4x4 rows}`) and
//! `marks.txt`; without DIR the example first makes them in a temporary directory with the simulator: the
//! built-in default cell with the `box` model, the object rendered with the gripper out of view, the
//! camera guess 10° and 5 cm off, and the marks seen by the true camera as the gripper approaches the
//! pre-grasp along its approach axis.

use cell::{CellConfig, Controller, Goals, Output};
use geometry::polyhedron::Polyhedron;
use geometry::se3::{from_rows, to_rows};
use geometry::{Intrinsics, Pose};
use planning::plan_grasps;
use sim::grasp::{Cell, MIN_BORDER_MARGIN_PX, MIN_MARK_SEPARATION_PX};
use sim::scenario::Scenario;
use std::error::Error;
use std::path::{Path, PathBuf};
use vision::GrayImage;
use vision::locate::{LocateParams, locate};
use vision::segments::GrayView;

/// The built-in model the cell holds.
const MODEL: &str = "box";

/// The camera guess of `guess.json`.
#[derive(serde::Serialize, serde::Deserialize)]
struct GuessFile {
    intrinsics: Intrinsics,
    camera_T_object: [[f64; 4]; 4],
}

/// What the four stages give.
struct Summary {
    /// The planned grasp `D` (object frame).
    object_T_grasp: Pose,
    /// Its pre-grasp (object frame).
    object_T_pregrasp: Pose,
    /// The goal images at the pre-grasp and the grasp (px).
    goals: Goals,
    /// The controller's output for each recorded frame.
    outputs: Vec<Output>,
}

#[cfg_attr(test, allow(dead_code))]
fn main() -> Result<(), Box<dyn Error>> {
    let scenario = cell_scenario();
    let dir = match std::env::args().nth(1) {
        Some(d) => PathBuf::from(d),
        None => make_inputs(&scenario, &std::env::temp_dir().join("servograsp-grasp-from-files"))?,
    };
    let s = run(&scenario, &dir)?;
    println!("D = object_T_gripper (object frame, m):\n{}", s.object_T_grasp.to_homogeneous());
    println!("pre-grasp origin (object frame, m): {:?}", s.object_T_pregrasp.translation.vector.as_slice());
    for (name, g) in ["pre-grasp", "grasp"].iter().zip(s.goals.phases()) {
        println!("s* at the {name}: {:?}", g.image.map(|p| (p.x.round(), p.y.round())));
    }
    for out in &s.outputs {
        println!("{}", cell::replay::describe(out, 2));
    }
    Ok(())
}

/// The cell: the built-in default scenario holding the built-in model.
fn cell_scenario() -> Scenario {
    let mut scenario = Scenario::default();
    scenario.object.shape = MODEL.into();
    scenario
}

/// The four stages on the files of `dir`.
fn run(scenario: &Scenario, dir: &Path) -> Result<Summary, Box<dyn Error>> {
    // 1. Plan off line: the built-in model, the scenario's gripper and the cell's filters (the arm reaches
    //    the pre-grasp and the grasp, the camera sees the marks at both).
    let object = Polyhedron::builtin(MODEL)?;
    let cell = Cell::of(scenario)?;
    let gripper = scenario.gripper.planning_gripper()?;
    let options =
        sim::grasp::options(scenario, &cell, &gripper, MIN_MARK_SEPARATION_PX, MIN_BORDER_MARGIN_PX);
    let plan = plan_grasps(&object, &gripper, &options)?;
    let best =
        plan.grasps.first().ok_or_else(|| format!("no feasible grasp; rejected: {:?}", plan.rejected))?;
    let (object_T_grasp, object_T_pregrasp) = (best.object_T_gripper, best.pre_grasp(options.standoff));

    // 2. Localize the object in the image from the rough guess.
    let image = GrayImage::open(dir.join("object.png"))?;
    let guess: GuessFile = serde_json::from_str(&std::fs::read_to_string(dir.join("guess.json"))?)?;
    let camera_T_object_guess = from_rows(&guess.camera_T_object)?;
    let view = GrayView::new(image.width(), image.height(), image.data())?;
    let located =
        locate(&view, &object, &guess.intrinsics, &camera_T_object_guess, &LocateParams::default())?;
    let loc = &located.localization;

    // 3. The goal images s* = M D B_j (pre-grasp, grasp) and the controller's K (that of M).
    let marks = scenario.gripper.marks()?;
    let pre = cell::goal::localized_goal_image(loc, &object_T_pregrasp, &marks)?;
    let grasp = cell::goal::localized_goal_image(loc, &object_T_grasp, &marks)?;
    let k = cell::goal::controller_intrinsics(None, loc.alignment.intrinsics, guess.intrinsics);
    let goals = Goals::from_images(&k, &marks, Some(&pre), &grasp)?;

    // 4. The controller over the recorded marks.
    let mut controller = Controller::new(CellConfig::default(), goals, k, marks)?;
    let outputs = cell::replay::replay(&mut controller, &std::fs::read_to_string(dir.join("marks.txt"))?)?;
    Ok(Summary { object_T_grasp, object_T_pregrasp, goals, outputs })
}

/// Makes the three input files in `dir` with the simulated cell: the rendered object, the camera guess, and
/// the marks the true camera sees as the gripper moves along its approach from 6 cm to 1 cm before the
/// pre-grasp (15 frames at 25 Hz).
fn make_inputs(scenario: &Scenario, dir: &Path) -> Result<PathBuf, Box<dyn Error>> {
    std::fs::create_dir_all(dir)?;
    let world = sim::world::World::new(scenario)?;
    let parked = Pose::translation(0.0, 0.0, -5.0);
    let options = sim::render::RenderOptions { seed: 1, ..Default::default() };
    let image = sim::render::Renderer::new().render_gray(&sim::view::scene(&world, &parked), &options)?;
    image.save(dir.join("object.png"))?;
    let guess =
        GuessFile { intrinsics: world.k_guess, camera_T_object: to_rows(&sim::goal::camera_guess(&world)) };
    std::fs::write(dir.join("guess.json"), serde_json::to_string_pretty(&guess)?)?;
    let mut text = String::new();
    for i in 0..15 {
        let back = 0.01 + 0.05 * (1.0 - i as f64 / 14.0);
        let base_T_gripper = world.base_T_pregrasp * Pose::translation(0.0, 0.0, -back);
        let s = world.true_image(&base_T_gripper).ok_or("a mark is behind the camera")?;
        text += &format!("{:.2}", i as f64 * 0.04);
        for p in &s {
            text += &format!(" {:.3} {:.3}", p.x, p.y);
        }
        text += "\n";
    }
    std::fs::write(dir.join("marks.txt"), text)?;
    Ok(dir.to_path_buf())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The four stages on the files the simulated cell makes, checked against the cell's truth: the planned
    /// grasp is the one the simulator plans for the same cell, the goal images are those the true camera
    /// sees at the planned pre-grasp and grasp (within the localization's pixel accuracy), and replaying the
    /// approach the controller keeps running while its error falls.
    #[test]
    fn the_four_stages_run_on_files_and_agree_with_the_truth() {
        let scenario = cell_scenario();
        let dir = std::env::temp_dir().join(format!("servograsp-grasp-from-files-{}", std::process::id()));
        make_inputs(&scenario, &dir).unwrap();
        let s = run(&scenario, &dir).unwrap();
        let world = sim::world::World::new(&scenario).unwrap();
        let d_error = (s.object_T_grasp.to_homogeneous() - world.object_T_grasp.to_homogeneous()).norm();
        assert!(d_error < 1e-12, "the planned D differs from the cell's by {d_error}");
        for (goal, target) in s.goals.phases().zip([world.base_T_pregrasp, world.base_T_grasp]) {
            let truth = world.true_image(&target).unwrap();
            let worst = goal.image.iter().zip(&truth).map(|(a, b)| (a - b).norm()).fold(0.0, f64::max);
            assert!(worst < 5.0, "goal image {worst:.2} px from the truth");
        }
        let (first, last) = (&s.outputs[0], s.outputs.last().unwrap());
        assert_eq!(s.outputs.len(), 15);
        assert!(s.outputs.iter().all(|o| o.status == cell::Status::Running), "{:?}", last.status);
        assert!(last.error_px < first.error_px, "{} -> {} px", first.error_px, last.error_px);
        // The recorded gripper moves forward along its approach axis (+z of G) towards the pre-grasp: the
        // first twist asks for that motion.
        assert!(first.twist.linear.z > 0.0, "{:?}", first.twist.linear);
        std::fs::remove_dir_all(&dir).ok();
    }
}

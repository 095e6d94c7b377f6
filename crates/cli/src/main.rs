//! `servograsp`: grasp an object seen by one fixed, uncalibrated camera.
//!
//! Every subcommand reads JSON or TOML and writes JSON. Exit codes (docs/CONVENTIONS.md): 0 done;
//! 2 bad input (one line on stderr names the field); 3 the task could not be done with valid input.

use clap::{Parser, Subcommand};
use servograsp::CliError;
use servograsp::{align, batch, calibrate, locate, marks, plan, pose, render, ros2, run, step, track};

/// Command-line interface of servograsp.
#[derive(Parser)]
#[command(name = "servograsp", version, about = "Grasp an object seen by one fixed, uncalibrated camera")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the whole grasp in simulation (pre-grasp, grasp, closing); writes report.json and trace.csv.
    Run(run::RunArgs),
    /// Projective alignment: the camera M and the goal image s* of the gripper marks (JSON in and out).
    Align(align::AlignArgs),
    /// Pose of a rigid body from n >= 4 model points and their pixels (calibrated camera).
    Pose(pose::PoseArgs),
    /// Hand-eye calibration (eye-to-hand or eye-in-hand) from robot and camera poses.
    Calibrate(calibrate::CalibrateArgs),
    /// One servo step: measured marks, goal image, intrinsics guess and previous state in (JSON), twist out.
    Step(step::StepArgs),
    /// Plan grasps of a polyhedral object off line (gripper frame at the grasp, in the object frame).
    Plan(plan::PlanArgs),
    /// Find the gripper's white marks in one image.
    Marks(marks::MarksArgs),
    /// Follow the marks through a sequence of images, one JSON line per frame.
    Track(track::TrackArgs),
    /// Find the object's model in one image from a rough camera guess: vertex matches and M.
    Locate(locate::LocateArgs),
    /// Render the default simulated scene to an image file.
    Render(render::RenderArgs),
    /// Monte Carlo batch of simulated grasps comparing the Jacobian modes; writes summary.json and summary.md.
    Batch(batch::BatchArgs),
    /// ROS 2 over DDS (no ROS install): `servo` (the servo node) and `sim` (the simulated cell).
    Ros2(ros2::Ros2Args),
}

/// One line for a command-line parser error: its first line, without clap's `error: ` prefix, and where
/// to find the usage.
fn parser_error_line(e: &clap::Error) -> String {
    let text = e.to_string();
    let first = text.lines().map(str::trim).find(|l| !l.is_empty()).unwrap_or("invalid arguments");
    let first = first.strip_prefix("error: ").unwrap_or(first);
    format!("servograsp: {first}; see `servograsp --help`")
}

fn main() {
    // A panic is a bug; it still ends with one line on standard error.
    std::panic::set_hook(Box::new(|info| {
        let what = info
            .payload()
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| info.payload().downcast_ref::<String>().cloned())
            .unwrap_or_default();
        let place = info.location().map(|l| format!(" at {}:{}", l.file(), l.line())).unwrap_or_default();
        eprintln!("servograsp: internal error{place}: {}", what.replace('\n', " "));
    }));
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => match e.kind() {
            clap::error::ErrorKind::DisplayHelp | clap::error::ErrorKind::DisplayVersion => {
                // Help and version go to standard output; a closed pipe there is not an error.
                e.print().ok();
                std::process::exit(0);
            }
            clap::error::ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand => {
                eprintln!("servograsp: a subcommand is missing; see `servograsp --help`");
                std::process::exit(2);
            }
            _ => {
                eprintln!("{}", parser_error_line(&e));
                std::process::exit(2);
            }
        },
    };
    let result: Result<(), CliError> = match cli.command {
        Command::Run(args) => run::run(args),
        Command::Align(args) => align::run(args),
        Command::Locate(args) => locate::run(args),
        Command::Pose(args) => pose::run(args),
        Command::Calibrate(args) => calibrate::run(args),
        Command::Step(args) => step::run(args),
        Command::Plan(args) => plan::run(args),
        Command::Marks(a) => marks::run(a),
        Command::Track(a) => track::run(a),
        Command::Render(a) => render::run(a),
        Command::Batch(args) => batch::run(args),
        Command::Ros2(args) => ros2::run(args),
    };
    if let Err(e) = result {
        if let Some(line) = e.line() {
            eprintln!("{line}");
        }
        std::process::exit(e.exit_code());
    }
}

//! `servograsp`: grasp an object seen by one fixed, uncalibrated camera.
//!
//! Every subcommand reads JSON or TOML and writes JSON. Exit codes (design brief, section 0): 0 done;
//! 2 bad input (one line on stderr names the field); 3 the task could not be done with valid input.

mod align;
mod batch;
mod calibrate;
mod error;
mod io;
mod pose;
mod run;

use clap::{Parser, Subcommand};
use error::CliError;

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
    /// Monte Carlo batch of simulated grasps comparing the Jacobian modes; writes summary.json and summary.md.
    Batch(batch::BatchArgs),
}

fn main() {
    let cli = Cli::parse();
    let result: Result<(), CliError> = match cli.command {
        Command::Run(args) => run::run(args),
        Command::Align(args) => align::run(args),
        Command::Pose(args) => pose::run(args),
        Command::Calibrate(args) => calibrate::run(args),
        Command::Batch(args) => batch::run(args),
    };
    if let Err(e) = result {
        eprintln!("servograsp: {e}");
        std::process::exit(e.exit_code());
    }
}

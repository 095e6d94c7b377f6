//! `servograsp`: grasp an object seen by one fixed, uncalibrated camera.
//!
//! Every subcommand reads JSON or TOML and writes JSON. Exit codes (design brief, section 0): 0 done;
//! 2 bad input (one line on stderr names the field); 3 the task could not be done with valid input.

mod error;
mod io;
mod plan;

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
    /// Plan grasps of a polyhedral object off line (gripper frame at the grasp, in the object frame).
    Plan(plan::PlanArgs),
}

fn main() {
    let cli = Cli::parse();
    let result: Result<(), CliError> = match cli.command {
        Command::Plan(args) => plan::run(args),
    };
    if let Err(e) = result {
        eprintln!("servograsp: {e}");
        std::process::exit(e.exit_code());
    }
}

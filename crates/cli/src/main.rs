//! `servograsp`: grasp an object seen by one fixed, uncalibrated camera.
//!
//! Every subcommand reads JSON or TOML and writes JSON. Exit codes (design brief, section 0): 0 done;
//! 2 bad input (one line on stderr names the field); 3 the task could not be done with valid input.

mod error;
mod io;
mod marks;
mod render;
mod track;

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
    /// Find the gripper's white marks in one image.
    Marks(marks::MarksArgs),
    /// Follow the marks through a sequence of images, one JSON line per frame.
    Track(track::TrackArgs),
    /// Render the default simulated scene to an image file.
    Render(render::RenderArgs),
}

fn main() {
    let cli = Cli::parse();
    let result: Result<(), CliError> = match cli.command {
        Command::Marks(a) => marks::run(a),
        Command::Track(a) => track::run(a),
        Command::Render(a) => render::run(a),
    };
    if let Err(e) = result {
        eprintln!("servograsp: {e}");
        std::process::exit(e.exit_code());
    }
}

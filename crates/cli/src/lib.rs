//! The command line's library surface: one module per subcommand (its arguments, its input documents and
//! their checks, its answer), the errors and their exit codes, and the reading and writing of files. The
//! binary (`main.rs`) only parses the arguments and dispatches; the fuzz suite (`tests/fuzz*.rs`) calls the
//! same parsing and checking functions in process.
//!
//! Exit codes (docs/CONVENTIONS.md): 0 done; 2 bad input (one line on stderr names the field); 3 the task
//! could not be done with valid input.

pub mod align;
pub mod batch;
pub mod calibrate;
pub mod error;
pub mod io;
pub mod locate;
pub mod marks;
pub mod messages;
pub mod plan;
pub mod pose;
pub mod render;
pub mod ros2;
pub mod run;
pub mod step;
pub mod track;

pub use error::CliError;

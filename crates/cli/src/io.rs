//! Reading inputs (a file or `-` for standard input) and writing JSON outputs.

use crate::error::CliError;
use serde::de::DeserializeOwned;
use std::io::Read;

/// The text of `path`, or of standard input when `path` is `-`.
pub fn read_text(path: &str) -> Result<String, CliError> {
    let mut text = String::new();
    if path == "-" {
        std::io::stdin()
            .read_to_string(&mut text)
            .map_err(|e| CliError::BadInput(format!("cannot read standard input: {e}")))?;
    } else {
        text = std::fs::read_to_string(path)
            .map_err(|e| CliError::BadInput(format!("cannot read `{path}`: {e}; check the path")))?;
    }
    Ok(text)
}

/// Parses JSON input from `path` (`-` = stdin); serde's message names the field and the position.
pub fn read_json<T: DeserializeOwned>(path: &str) -> Result<T, CliError> {
    let text = read_text(path)?;
    serde_json::from_str(&text).map_err(|e| {
        let place = if path == "-" { "standard input".to_string() } else { format!("`{path}`") };
        CliError::BadInput(format!("invalid JSON input in {place}: {e}"))
    })
}

/// Prints a value as pretty JSON on standard output.
pub fn print_json<T: serde::Serialize>(value: &T) -> Result<(), CliError> {
    let text = serde_json::to_string_pretty(value)
        .map_err(|e| CliError::Failed(format!("cannot encode the output as JSON: {e}")))?;
    println!("{text}");
    Ok(())
}

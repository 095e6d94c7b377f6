//! Reading inputs (a file or `-` for standard input) and writing outputs: standard output through one
//! function that turns a closed pipe into [`CliError::OutputClosed`], files written whole or not at all
//! (a temporary file in the same directory, then a rename).

use crate::error::CliError;
use crate::messages::plain_serde_message;
use serde::de::DeserializeOwned;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

/// Largest input text read (bytes): every JSON, TOML or model input of the command line is far smaller (a
/// 100,000-face model, the planner's limit, is a few MB). Parsed JSON takes up to about 45 bytes of memory
/// per input byte (`[0],[0],...` read as a JSON value), so this bound keeps the worst input under 1 GB.
pub const MAX_INPUT_BYTES: u64 = 16 << 20;

/// The text of `path`, or of standard input when `path` is `-` (at most [`MAX_INPUT_BYTES`]).
pub fn read_text(path: &str) -> Result<String, CliError> {
    let place = place_of(path);
    let mut text = String::new();
    let read = if path == "-" {
        std::io::stdin().take(MAX_INPUT_BYTES + 1).read_to_string(&mut text)
    } else {
        let file = std::fs::File::open(path)
            .map_err(|e| CliError::BadInput(format!("cannot read `{path}`: {e}; check the path")))?;
        file.take(MAX_INPUT_BYTES + 1).read_to_string(&mut text)
    };
    read.map_err(|e| CliError::BadInput(format!("cannot read {place}: {e}")))?;
    if text.len() as u64 > MAX_INPUT_BYTES {
        return Err(CliError::BadInput(format!(
            "{place} is larger than {} MiB, the largest input read",
            MAX_INPUT_BYTES >> 20
        )));
    }
    Ok(text)
}

/// How messages name an input: `` `path` ``, or `standard input` for `-`.
pub fn place_of(path: &str) -> String {
    if path == "-" { "standard input".to_string() } else { format!("`{path}`") }
}

/// Parses a JSON document read from `place` (as [`place_of`] names it); serde's message names the field and
/// the position, in plain words.
pub fn parse_json<T: DeserializeOwned>(text: &str, place: &str) -> Result<T, CliError> {
    serde_json::from_str(text).map_err(|e| {
        CliError::BadInput(format!("invalid JSON input in {place}: {}", plain_serde_message(&e.to_string())))
    })
}

/// Reads and validates a scenario file (TOML); the error names the file, the key and the accepted range,
/// in plain words.
pub fn read_scenario(path: &str) -> Result<sim::scenario::Scenario, CliError> {
    parse_scenario(&read_text(path)?, path)
}

/// Parses and validates the scenario TOML read from `path`; the error names the file, the key and the
/// accepted range.
pub fn parse_scenario(text: &str, path: &str) -> Result<sim::scenario::Scenario, CliError> {
    sim::scenario::Scenario::from_toml(text)
        .map_err(|e| CliError::BadInput(format!("scenario `{path}`: {}", plain_serde_message(&e))))
}

/// Writes one line on standard output; a closed pipe is [`CliError::OutputClosed`].
pub fn print_line(text: &str) -> Result<(), CliError> {
    let mut out = std::io::stdout().lock();
    writeln!(out, "{text}").and_then(|()| out.flush()).map_err(|e| match e.kind() {
        std::io::ErrorKind::BrokenPipe => CliError::OutputClosed,
        _ => CliError::Failed(format!("cannot write standard output: {e}")),
    })
}

/// Prints a value as pretty JSON on standard output.
pub fn print_json<T: serde::Serialize>(value: &T) -> Result<(), CliError> {
    let text = serde_json::to_string_pretty(value)
        .map_err(|e| CliError::Failed(format!("cannot encode the output as JSON: {e}")))?;
    print_line(&text)
}

/// A temporary path next to `path` with the same extension (so that encoders choosing the format by the
/// extension pick the same one).
fn temporary_path(path: &Path) -> PathBuf {
    let name = path.file_name().map_or_else(|| "out".into(), |n| n.to_string_lossy().into_owned());
    let tmp = match path.extension() {
        Some(ext) => format!(".{name}.{}.tmp.{}", std::process::id(), ext.to_string_lossy()),
        None => format!(".{name}.{}.tmp", std::process::id()),
    };
    path.with_file_name(tmp)
}

/// Writes a file whole or not at all: `write` fills a temporary file next to `path`, which is then renamed
/// over `path`; on any error the temporary file is removed and `path` is left as it was.
pub fn write_atomically<E: std::fmt::Display>(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<(), E>,
) -> Result<(), String> {
    let tmp = temporary_path(path);
    // Messages name the file asked for, not the temporary one.
    let named = |e: String| e.replace(&tmp.display().to_string(), &path.display().to_string());
    let done = write(&tmp).map_err(|e| named(e.to_string())).and_then(|()| {
        std::fs::rename(&tmp, path).map_err(|e| format!("cannot write `{}`: {e}", path.display()))
    });
    if done.is_err() {
        std::fs::remove_file(&tmp).ok();
    }
    done
}

/// Writes the files that `write` puts into a directory, each whole or not at all: `write` fills a fresh
/// temporary directory inside `dir`, whose files are then renamed into `dir` one by one (a rename within a
/// directory tree is atomic); the temporary directory is removed in every case.
pub fn write_files_atomically<T, E: std::fmt::Display>(
    dir: &Path,
    write: impl FnOnce(&Path) -> Result<T, E>,
) -> Result<T, String> {
    let stage = dir.join(format!(".servograsp-tmp.{}", std::process::id()));
    std::fs::create_dir_all(&stage).map_err(|e| format!("cannot write into `{}`: {e}", dir.display()))?;
    let named = |e: String| e.replace(&stage.display().to_string(), &dir.display().to_string());
    let done = write(&stage).map_err(|e| named(e.to_string())).and_then(|value| {
        let entries =
            std::fs::read_dir(&stage).map_err(|e| format!("cannot write into `{}`: {e}", dir.display()))?;
        for entry in entries {
            let entry = entry.map_err(|e| format!("cannot write into `{}`: {e}", dir.display()))?;
            let target = dir.join(entry.file_name());
            std::fs::rename(entry.path(), &target)
                .map_err(|e| format!("cannot write `{}`: {e}", target.display()))?;
        }
        Ok(value)
    });
    std::fs::remove_dir_all(&stage).ok();
    done
}

/// The image formats written by extension (`vision::GrayImage::save`).
pub const IMAGE_EXTENSIONS: [&str; 5] = ["png", "jpg", "jpeg", "pgm", "ppm"];

/// Checks that an output image path has an extension the encoder writes, before any work is done.
pub fn check_image_path(flag: &str, path: &str) -> Result<(), CliError> {
    let ext = Path::new(path).extension().map(|e| e.to_string_lossy().to_ascii_lowercase());
    match ext {
        Some(e) if IMAGE_EXTENSIONS.contains(&e.as_str()) => Ok(()),
        _ => Err(CliError::field(
            flag,
            format!("cannot write `{path}`: give a file name ending in .{}", IMAGE_EXTENSIONS.join(", .")),
        )),
    }
}

/// Writes text to a file whole or not at all; the error names the file (exit code 2: a bad output path).
pub fn write_text(path: &Path, text: &str) -> Result<(), CliError> {
    write_atomically(path, |tmp| {
        std::fs::write(tmp, text).map_err(|e| format!("cannot write `{}`: {e}", path.display()))
    })
    .map_err(CliError::BadInput)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failed_write_leaves_no_file() {
        let dir = std::env::temp_dir().join(format!("servograsp-io-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let target = dir.join("x.bmp");
        let r = write_atomically(&target, |tmp| {
            std::fs::write(tmp, b"partial").unwrap();
            Err::<(), _>("unsupported format")
        });
        assert!(r.is_err());
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0, "the temporary file is removed");
        write_text(&target, "whole").unwrap();
        assert_eq!(std::fs::read_to_string(&target).unwrap(), "whole");
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn files_written_into_a_directory_appear_whole_or_not_at_all() {
        let dir = std::env::temp_dir().join(format!("servograsp-io-dir-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let r = write_files_atomically(&dir, |stage| {
            std::fs::write(stage.join("a.png"), b"whole").unwrap();
            Err::<(), _>(format!("cannot draw `{}`", stage.join("b.png").display()))
        });
        let e = r.unwrap_err();
        assert!(e.contains(&dir.join("b.png").display().to_string()), "{e}");
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0, "nothing is left on failure");
        let n =
            write_files_atomically(&dir, |stage| std::fs::write(stage.join("a.png"), b"whole").map(|()| 1))
                .unwrap();
        assert_eq!(n, 1);
        let names: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names, vec![std::ffi::OsString::from("a.png")]);
        assert_eq!(std::fs::read(dir.join("a.png")).unwrap(), b"whole");
        std::fs::remove_dir_all(&dir).ok();
    }
}

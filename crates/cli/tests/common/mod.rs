//! Helpers shared by the command-line tests: run the built binary, write temporary inputs, check the
//! bad-input contract (exit code 2, nothing on standard output, one line on standard error).

#![allow(dead_code)]

use std::io::Write;
use std::process::{Command, Output, Stdio};

/// Runs `servograsp` with `args`.
pub fn servograsp(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_servograsp")).args(args).output().expect("the binary runs")
}

/// Runs `servograsp subcommand` with `args`.
pub fn servograsp_sub(subcommand: &str, args: &[&str]) -> Output {
    let mut all = vec![subcommand];
    all.extend_from_slice(args);
    servograsp(&all)
}

/// Runs `servograsp` with `args`, writing `input` to its standard input.
pub fn servograsp_stdin(args: &[&str], input: &str) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_servograsp"))
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the binary runs");
    // The command may exit before reading its input (a bad flag): a closed pipe is not a test failure.
    let _ = child.stdin.take().unwrap().write_all(input.as_bytes());
    child.wait_with_output().unwrap()
}

/// Writes `text` to `name` in this test binary's temporary folder (`tag` names the test file); the path.
pub fn tmp_file(tag: &str, name: &str, text: &str) -> String {
    let dir = std::env::temp_dir().join(format!("servograsp-{tag}-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.to_string_lossy().into_owned()
}

/// Bad input: exit code 2, nothing on standard output, one line on standard error that contains `needle`.
pub fn assert_bad_input(out: &Output, needle: &str) {
    assert_one_line_error(out, 2, needle);
}

/// Exit code `code` (2 bad input, 3 task failed), nothing on standard output, one line on standard error that
/// contains `needle`.
pub fn assert_one_line_error(out: &Output, code: i32, needle: &str) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(code), "stderr: {stderr}");
    assert!(out.stdout.is_empty(), "stdout must be empty: {}", String::from_utf8_lossy(&out.stdout));
    assert_eq!(stderr.trim_end().lines().count(), 1, "one line on stderr: {stderr}");
    assert!(stderr.contains(needle), "stderr `{stderr}` should mention `{needle}`");
}

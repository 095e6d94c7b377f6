//! Helpers shared by the simulator's tests.

#![allow(dead_code)]

use sim::scenario::Scenario;

/// Every scenario of `scenarios/` as `(file name, scenario)`, sorted by file name; a file that does not parse
/// fails the test with its path.
pub fn standard_scenarios() -> Vec<(String, Scenario)> {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenarios");
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let text = std::fs::read_to_string(&path).unwrap();
            let sc = Scenario::from_toml(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            out.push((path.file_name().unwrap().to_string_lossy().into_owned(), sc));
        }
    }
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}

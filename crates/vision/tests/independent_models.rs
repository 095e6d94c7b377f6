//! The model files of the independent scene generator (`bench/imagegen/scenes.py` reads
//! `tests/data/locate/models/NAME.json`) are the built-in polyhedra, exported once:
//! `WRITE_MODELS=1 cargo test -p servograsp-vision --test independent_models` rewrites them.

use geometry::polyhedron::{BUILTIN_NAMES, Polyhedron};
use std::path::PathBuf;

fn path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("tests/data/locate/models/{name}.json"))
}

#[test]
fn the_generators_model_files_are_the_builtins() {
    for name in BUILTIN_NAMES {
        let builtin = Polyhedron::builtin(name).unwrap();
        if std::env::var("WRITE_MODELS").is_ok() {
            std::fs::write(path(name), builtin.to_json_string() + "\n").unwrap();
        }
        let text = std::fs::read_to_string(path(name)).unwrap();
        let file = Polyhedron::from_json_str(&text).unwrap();
        assert_eq!(file.faces(), builtin.faces(), "{name}");
        for (a, b) in file.vertices().iter().zip(builtin.vertices()) {
            assert!((a - b).norm() < 1e-12, "{name}");
        }
        assert_eq!(file.vertices().len(), builtin.vertices().len());
    }
}

//! `servograsp render`: a scenario's first frame, the same image the servo loop sees first.

use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_servograsp"))
}

fn json(out: &std::process::Output) -> serde_json::Value {
    assert!(out.status.success(), "stderr: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn render_draws_the_scenarios_first_frame() {
    let dir = std::env::temp_dir().join(format!("servograsp-cli-render-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scenarios = concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenarios");
    let mut centres = Vec::new();
    for (name, scenario) in [("default", None), ("tetra", Some(format!("{scenarios}/non-coplanar.toml")))] {
        let f = dir.join(format!("{name}.png"));
        let mut cmd = bin();
        cmd.args(["render", "--out", f.to_str().unwrap()]);
        if let Some(s) = &scenario {
            cmd.args(["--scenario", s]);
        }
        let out = json(&cmd.output().unwrap());
        assert_eq!((out["width"].as_u64(), out["height"].as_u64()), (Some(640), Some(480)));
        let marks: Vec<[f64; 2]> = out["marks"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| [p[0].as_f64().unwrap(), p[1].as_f64().unwrap()])
            .collect();
        assert_eq!(marks.len(), 4);
        // The marks the detector finds in the file are the analytic centres printed.
        let found =
            json(&bin().args(["marks", "--image", f.to_str().unwrap(), "--expect", "4"]).output().unwrap());
        for m in &marks {
            let d = found["marks"]
                .as_array()
                .unwrap()
                .iter()
                .map(|p| (p[0].as_f64().unwrap() - m[0]).hypot(p[1].as_f64().unwrap() - m[1]))
                .fold(f64::INFINITY, f64::min);
            // Marks next to posts and plate edges: a few tenths of a pixel at most.
            assert!(d < 0.25, "{name}: mark {m:?} found {d} px off");
        }
        centres.push(marks);
    }
    // Another scenario, another first frame.
    assert_ne!(centres[0], centres[1]);
    // A bad scenario is bad input.
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "[camera]\nimage_noise = -1.0\n").unwrap();
    let out = bin().args(["render", "--scenario", bad.to_str().unwrap(), "--out", "x.png"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(out.stdout.is_empty());
    assert!(String::from_utf8_lossy(&out.stderr).contains("camera.image_noise"));
    std::fs::remove_dir_all(&dir).ok();
}

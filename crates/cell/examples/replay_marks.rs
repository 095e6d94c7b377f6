//! A Controller loop over recorded marks: each line of the recording is one frame's time stamp and the 4
//! marks' pixels (`stamp_s u1 v1 u2 v2 u3 v3 u4 v4`, `-` for a mark not seen). Without a file argument it
//! replays a short recording made here (a gripper drifting past the goal, one mark hidden for 3 frames).
//!
//! `cargo run -p servograsp-cell --example replay_marks [-- FILE]`

use cell::{CellConfig, Controller, Goals, Output};
use geometry::{Intrinsics, Point3, Pose};

#[cfg_attr(test, allow(dead_code))]
fn main() -> Result<(), Box<dyn std::error::Error>> {
    let recording = std::env::args().nth(1).map(std::fs::read_to_string).transpose()?;
    for out in replay(recording)? {
        println!("{}", cell::replay::describe(&out, 3));
    }
    Ok(())
}

/// The controller's output for each frame of a recording (the one made here when `None`).
fn replay(recorded: Option<String>) -> Result<Vec<Output>, Box<dyn std::error::Error>> {
    let k = Intrinsics::new(800.0, 790.0, 320.0, 240.0, 640, 480);
    let marks = [
        Point3::new(0.04, 0.0, 0.0),
        Point3::new(0.0, 0.04, 0.0),
        Point3::new(-0.04, 0.0, 0.015),
        Point3::new(0.0, -0.04, 0.03),
    ];
    let goal = servo::project_marks(&k, &Pose::translation(0.0, 0.0, 0.5), &marks)?;
    let goals = Goals::from_images(&k, &marks, None, &goal)?;
    let mut controller = Controller::new(CellConfig::default(), goals, k, marks)?;
    let text = match recorded {
        Some(text) => text,
        None => recording(&k, &marks)?,
    };
    Ok(cell::replay::replay(&mut controller, &text)?)
}

/// A recording: the marks of a gripper drifting 1 mm per frame along x past the goal, mark 2 hidden in
/// frames 5 to 7.
fn recording(k: &Intrinsics, marks: &[Point3; 4]) -> Result<String, servo::JacobianError> {
    let mut out = String::new();
    for i in 0..12 {
        let s = servo::project_marks(k, &Pose::translation(0.006 - 0.001 * i as f64, 0.0, 0.5), marks)?;
        out += &format!("{:.2}", i as f64 * 0.04);
        for (j, p) in s.iter().enumerate() {
            if j == 1 && (5..8).contains(&i) {
                out += " - -";
            } else {
                out += &format!(" {:.3} {:.3}", p.x, p.y);
            }
        }
        out += "\n";
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    /// The recording made here: the gripper drifts from 6 mm right of the goal to 5 mm left of it, so the
    /// image error falls to the goal and grows past it; the first twist moves the gripper left (−x); no frame
    /// stops the loop.
    #[test]
    fn the_replay_follows_the_drift_past_the_goal() {
        let outputs = super::replay(None).unwrap();
        assert_eq!(outputs.len(), 12);
        assert!(outputs.iter().all(|o| !matches!(o.status, cell::Status::Stopped(_))));
        let e: Vec<f64> = outputs.iter().map(|o| o.error_px).collect();
        assert!(e[4] < e[0] && e[11] > e[8], "{e:?}");
        assert!(outputs[0].twist.linear.x < 0.0, "{:?}", outputs[0].twist);
        assert!(super::replay(Some("0.0 1 2".into())).is_err(), "a short line is refused");
    }
}

//! The servo node's goal file (JSON): the keys of `servograsp step`'s input without the measured image:
//! `intrinsics` (used until a `CameraInfo` arrives), `marks` (the 4 marks in G, m), `goal_image` (s*, px,
//! same order), and optional `goal_camera_T_gripper`, `config` (`servo::ServoConfig`) and
//! `mark_detection` (`vision::marks::MarkConfig`).

use geometry::se3::{from_rows, to_rows};
use geometry::{Intrinsics, Point2, Point3, Pose};
use servo::ServoConfig;
use vision::marks::MarkConfig;

/// Why a goal file cannot be used; names the key.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GoalError {
    /// The file cannot be read.
    #[error("cannot read the goal file `{path}`: {reason}")]
    Unreadable {
        /// The path.
        path: String,
        /// What the file system said.
        reason: String,
    },
    /// Not JSON of the expected shape.
    #[error(
        "the goal file is not valid: {0} (keys: intrinsics, marks, goal_image, optional goal_camera_T_gripper, config, mark_detection)"
    )]
    Parse(String),
    /// A key has a bad value.
    #[error("goal file `{key}`: {reason}")]
    Field {
        /// The key.
        key: String,
        /// What is wrong and how to fix it.
        reason: String,
    },
}

fn field(key: &str, reason: impl std::fmt::Display) -> GoalError {
    GoalError::Field { key: key.into(), reason: reason.to_string() }
}

/// The file's JSON.
#[derive(Debug, Clone, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct GoalJson {
    /// The controller's intrinsics guess.
    pub intrinsics: Intrinsics,
    /// The 4 marks in G (m).
    pub marks: Vec<[f64; 3]>,
    /// s* (px), same order.
    pub goal_image: Vec<[f64; 2]>,
    /// `camera_T_gripper` at the goal (4x4 rows); estimated from `goal_image` when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub goal_camera_T_gripper: Option<[[f64; 4]; 4]>,
    /// Servo parameters (every key optional).
    #[serde(default)]
    pub config: ServoConfig,
    /// Mark detection and tracking parameters (every key optional).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mark_detection: Option<MarkConfig>,
}

/// A checked goal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GoalSpec {
    /// The controller's intrinsics until a `CameraInfo` arrives.
    pub intrinsics: Intrinsics,
    /// The marks in G (m).
    pub marks: [Point3; 4],
    /// s* in the camera's image (px, as the camera sees it: distorted when the camera is).
    pub goal_image: [Point2; 4],
    /// `camera_T_gripper` at the goal, when given.
    pub goal_camera_T_gripper: Option<Pose>,
    /// Servo parameters.
    pub config: ServoConfig,
    /// Mark detection parameters.
    pub mark_detection: MarkConfig,
}

/// The detection parameters used when the file gives none: the defaults, but marks down to 3 px in radius
/// and seen at up to about 72 deg from their normal (as `cell::mark_config`).
pub fn default_mark_detection() -> MarkConfig {
    cell::mark_config()
}

impl GoalSpec {
    /// Reads and checks a goal file.
    pub fn read(path: &str) -> Result<Self, GoalError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| GoalError::Unreadable { path: path.into(), reason: e.to_string() })?;
        Self::parse(&text)
    }

    /// Parses and checks goal JSON.
    pub fn parse(text: &str) -> Result<Self, GoalError> {
        let j: GoalJson = serde_json::from_str(text).map_err(|e| GoalError::Parse(e.to_string()))?;
        Self::from_json(&j)
    }

    /// Checks the file's values.
    pub fn from_json(j: &GoalJson) -> Result<Self, GoalError> {
        let intrinsics = j.intrinsics;
        intrinsics.validate().map_err(|e| field("intrinsics", e))?;
        j.config.validate().map_err(|f| field(&format!("config.{f}"), "invalid value"))?;
        let md = j.mark_detection.unwrap_or_else(default_mark_detection);
        md.validate().map_err(|e| field("mark_detection", e))?;
        if j.marks.len() != 4 {
            return Err(field("marks", format!("{} marks given; the node labels exactly 4", j.marks.len())));
        }
        if j.goal_image.len() != 4 {
            return Err(field(
                "goal_image",
                format!("{} points for 4 marks; give one per mark", j.goal_image.len()),
            ));
        }
        if !j.marks.iter().flatten().all(|x| x.is_finite()) {
            return Err(field("marks", "values must be finite numbers"));
        }
        if !j.goal_image.iter().flatten().all(|x| x.is_finite()) {
            return Err(field("goal_image", "values must be finite numbers"));
        }
        let goal_camera_T_gripper = j
            .goal_camera_T_gripper
            .as_ref()
            .map(|r| from_rows(r).map_err(|e| field("goal_camera_T_gripper", e)))
            .transpose()?;
        Ok(Self {
            intrinsics,
            marks: std::array::from_fn(|i| Point3::from(j.marks[i])),
            goal_image: std::array::from_fn(|i| Point2::from(j.goal_image[i])),
            goal_camera_T_gripper,
            config: j.config,
            mark_detection: md,
        })
    }

    /// The goal as file JSON.
    pub fn to_json(&self) -> GoalJson {
        GoalJson {
            intrinsics: self.intrinsics,
            marks: self.marks.iter().map(|p| [p.x, p.y, p.z]).collect(),
            goal_image: self.goal_image.iter().map(|p| [p.x, p.y]).collect(),
            goal_camera_T_gripper: self.goal_camera_T_gripper.as_ref().map(to_rows),
            config: self.config,
            mark_detection: Some(self.mark_detection),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"{
        "intrinsics": {"fx": 800, "fy": 800, "cx": 320, "cy": 240, "width": 640, "height": 480},
        "marks": [[0.03,0,0],[0,0.03,0],[-0.03,0,0],[0,0,0.03]],
        "goal_image": [[300,200],[340,200],[340,260],[300,260]]
    }"#;

    #[test]
    fn a_goal_file_round_trips() {
        let g = GoalSpec::parse(GOOD).unwrap();
        assert_eq!(g.goal_image[2], Point2::new(340.0, 260.0));
        assert_eq!(g.mark_detection, default_mark_detection());
        let back = GoalSpec::from_json(
            &serde_json::from_str(&serde_json::to_string(&g.to_json()).unwrap()).unwrap(),
        );
        assert_eq!(back.unwrap(), g);
    }

    #[test]
    fn bad_files_name_the_key() {
        let e = GoalSpec::parse(&GOOD.replace(",[0,0,0.03]]", "]")).unwrap_err();
        assert!(matches!(&e, GoalError::Field { key, .. } if key == "marks"), "{e}");
        let e = GoalSpec::parse(&GOOD.replace("\"fx\": 800", "\"fx\": -1")).unwrap_err();
        assert!(matches!(&e, GoalError::Field { key, .. } if key == "intrinsics"), "{e}");
        let e = GoalSpec::parse(&GOOD.replace("goal_image", "goal_imgae")).unwrap_err();
        assert!(matches!(e, GoalError::Parse(_)));
        let e = GoalSpec::parse(&GOOD.replace("[300,260]]", "[300,260],[1,1]]")).unwrap_err();
        assert!(matches!(&e, GoalError::Field { key, .. } if key == "goal_image"), "{e}");
        assert!(matches!(GoalSpec::read("/nonexistent/goal.json"), Err(GoalError::Unreadable { .. })));
    }
}

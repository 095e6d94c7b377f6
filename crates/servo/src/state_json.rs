//! The JSON form of [`crate::ServoState`] (the `state` that `servograsp step` returns and is given back):
//! `iteration`, `initial_camera_T_gripper` (4×4 rows or null), `twist` (6 numbers, G), `filtered_px` (one
//! `[u, v]` per mark; empty = zeros), `best_px` (null = none yet), `start_depth_m`, `tau` (clamped to
//! [0, 1]), `switched`, `finish_steps` (absent = 0). The tracked pose and the planned path are not part of
//! it: the caller gives the pose, and the path is rebuilt from `initial_camera_T_gripper`.

use geometry::Pose;
use geometry::se3::{from_rows, to_rows};
use nalgebra::Vector2;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// `Option<Pose>` as `Option<[[f64; 4]; 4]>` (rows of the homogeneous matrix), checked to be rigid.
pub(crate) mod pose_rows {
    use super::*;
    use serde::de::Error as _;

    pub fn serialize<S: Serializer>(v: &Option<Pose>, s: S) -> Result<S::Ok, S::Error> {
        v.as_ref().map(to_rows).serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<Pose>, D::Error> {
        let rows = Option::<[[f64; 4]; 4]>::deserialize(d)?;
        rows.map(|r| from_rows(&r).map_err(D::Error::custom)).transpose()
    }
}

/// A `Vec6` as 6 finite numbers.
pub(crate) mod vec6 {
    use super::*;
    use geometry::Vec6;
    use serde::de::Error as _;

    pub fn serialize<S: Serializer>(v: &Vec6, s: S) -> Result<S::Ok, S::Error> {
        <[f64; 6]>::from(*v).serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec6, D::Error> {
        let v = <[f64; 6]>::deserialize(d)?;
        if v.iter().any(|x| !x.is_finite()) {
            return Err(D::Error::custom("values must be finite numbers"));
        }
        Ok(Vec6::from(v))
    }
}

/// `N` per-mark pixel vectors as a list of `[u, v]`; an empty list reads as zeros.
pub(crate) mod per_mark_px {
    use super::*;
    use serde::de::Error as _;

    pub fn serialize<S: Serializer, const N: usize>(v: &[Vector2<f64>; N], s: S) -> Result<S::Ok, S::Error> {
        let list: Vec<[f64; 2]> = v.iter().map(|p| [p.x, p.y]).collect();
        list.serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>, const N: usize>(
        d: D,
    ) -> Result<[Vector2<f64>; N], D::Error> {
        let list = Vec::<[f64; 2]>::deserialize(d)?;
        if list.is_empty() {
            return Ok([Vector2::zeros(); N]);
        }
        if list.len() != N {
            return Err(D::Error::custom(format!("`filtered_px` needs {N} entries, got {}", list.len())));
        }
        if list.iter().flatten().any(|x| !x.is_finite()) {
            return Err(D::Error::custom("values must be finite numbers"));
        }
        Ok(std::array::from_fn(|j| Vector2::from(list[j])))
    }
}

/// A best-so-far value that is infinite until set, as a number or null.
pub(crate) mod best_px {
    use super::*;

    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        v.is_finite().then_some(*v).serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::INFINITY))
    }
}

/// The path parameter `σ`, clamped to [0, 1] on reading.
pub(crate) fn clamped_tau<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(f64::deserialize(d)?.clamp(0.0, 1.0))
}

/// A variance (px²): finite and not negative.
pub(crate) fn variance<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    let v = f64::deserialize(d)?;
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(serde::de::Error::custom(format!("a variance must be finite and at least 0 (px²), got {v}")))
    }
}

/// The pose the tracker starts from when a state is read (the caller sets the real one).
pub(crate) fn untracked_pose() -> Pose {
    Pose::identity()
}

#[cfg(test)]
mod tests {
    use crate::ServoState;
    use geometry::{Pose, Vec6};
    use nalgebra::Vector2;

    fn state() -> ServoState<4> {
        let mut s = ServoState::<4>::new(Pose::translation(0.01, 0.02, 0.5));
        s.iteration = 7;
        s.initial = Some(Pose::translation(0.1, -0.05, 0.6));
        s.twist = Vec6::new(0.01, -0.02, 0.03, 0.1, -0.2, 0.3);
        s.filtered =
            [Vector2::new(1.5, -2.0), Vector2::new(0.25, 0.0), Vector2::new(-3.0, 4.0), Vector2::zeros()];
        s.best_px = 2.5;
        s.start_depth_m = 0.61;
        s.tau = 0.4;
        s.switched = true;
        s.finish_steps = 3;
        s
    }

    #[test]
    fn the_json_keeps_the_step_commands_field_names_and_round_trips() {
        let s = state();
        let v = serde_json::to_value(s).unwrap();
        let keys: Vec<&str> = v.as_object().unwrap().keys().map(String::as_str).collect();
        let mut expected = [
            "iteration",
            "initial_camera_T_gripper",
            "twist",
            "filtered_px",
            "best_px",
            "start_depth_m",
            "tau",
            "switched",
            "finish_steps",
            "filter_var_px2",
        ];
        expected.sort_unstable();
        let mut keys = keys;
        keys.sort_unstable();
        assert_eq!(keys, expected);
        assert_eq!(v["twist"], serde_json::json!([0.01, -0.02, 0.03, 0.1, -0.2, 0.3]));
        assert_eq!(v["filtered_px"][2], serde_json::json!([-3.0, 4.0]));
        assert_eq!(v["initial_camera_T_gripper"][1], serde_json::json!([0.0, 1.0, 0.0, -0.05]));
        let back: ServoState<4> = serde_json::from_value(v).unwrap();
        // The tracked pose and the path are the caller's to set.
        let expected = ServoState { camera_T_gripper: Pose::identity(), path: None, ..s };
        assert_eq!(back, expected);
    }

    #[test]
    fn absent_and_null_values_read_as_a_fresh_state_and_bad_ones_are_refused() {
        let fresh = ServoState::<4>::new(Pose::identity());
        let v = serde_json::to_value(fresh).unwrap();
        assert_eq!(v["best_px"], serde_json::Value::Null);
        assert_eq!(v["initial_camera_T_gripper"], serde_json::Value::Null);
        let mut minimal = v.clone();
        minimal.as_object_mut().unwrap().remove("finish_steps");
        minimal.as_object_mut().unwrap().remove("filter_var_px2");
        minimal["filtered_px"] = serde_json::json!([]);
        minimal["tau"] = serde_json::json!(3.0);
        let back: ServoState<4> = serde_json::from_value(minimal).unwrap();
        assert_eq!(back.finish_steps, 0);
        assert_eq!(back.filter_var, 0.0);
        assert_eq!(back.tau, 1.0);
        assert_eq!(back.best_px, f64::INFINITY);
        assert_eq!(back.filtered, [Vector2::zeros(); 4]);
        let mut bad = v.clone();
        bad["filtered_px"] = serde_json::json!([[1.0, 2.0]]);
        let e = serde_json::from_value::<ServoState<4>>(bad).unwrap_err().to_string();
        assert!(e.contains("needs 4 entries"), "{e}");
        let mut negative = v.clone();
        negative["filter_var_px2"] = serde_json::json!(-1.0);
        let e = serde_json::from_value::<ServoState<4>>(negative).unwrap_err().to_string();
        assert!(e.contains("variance"), "{e}");
        let mut typo = v.clone();
        typo["iterations"] = serde_json::json!(1);
        assert!(
            serde_json::from_value::<ServoState<4>>(typo).unwrap_err().to_string().contains("iterations")
        );
        let mut skewed = v;
        skewed["initial_camera_T_gripper"] = serde_json::json!([
            [2.0, 0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 0.0, 1.0]
        ]);
        assert!(serde_json::from_value::<ServoState<4>>(skewed).is_err());
    }
}

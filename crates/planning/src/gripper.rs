//! The parallel-jaw gripper model: jaw range, pads, fingers, palm and marks, in the gripper frame.
//!
//! Gripper frame (docs/CONVENTIONS.md): origin midway between the finger pads, z along the approach (from
//! the palm towards the fingertips), y along the closing direction (the pads move along +y and −y), x = y × z.
//! The pads' contact surfaces are the planes `y = ±opening/2`; each pad spans `x ∈ ±pad_width/2`,
//! `z ∈ ±pad_height/2` and sits at the fingertip, so the fingertips end at `z = pad_height/2`.
//!
//! JSON form (metres; every key required, unknown keys rejected):
//! ```json
//! {"opening_min": 0.0, "opening_max": 0.085,
//!  "pad_width": 0.02, "pad_height": 0.02, "pad_thickness": 0.003, "pad_compliance": 0.001,
//!  "finger_width": 0.022, "finger_thickness": 0.008, "finger_length": 0.05,
//!  "palm_size": [0.06, 0.13, 0.04],
//!  "marks": [[-0.03, -0.02, -0.08], [0.03, -0.02, -0.08], [0.0, 0.03, -0.08], [0.0, 0.0, -0.13]]}
//! ```

use geometry::{Point3, Vec3};

/// Why a gripper description is rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GripperError {
    /// The JSON does not parse (serde's message names the key).
    #[error("invalid gripper JSON: {0}")]
    Json(String),
    /// A field has an impossible value.
    #[error("gripper field `{field}`: {what}")]
    Field {
        /// The field's name.
        field: &'static str,
        /// What is wrong.
        what: String,
    },
}

/// A parallel-jaw gripper (all lengths in metres, gripper frame).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gripper {
    /// Smallest distance between the pad surfaces.
    pub opening_min: f64,
    /// Largest distance between the pad surfaces.
    pub opening_max: f64,
    /// Pad extent along gripper x.
    pub pad_width: f64,
    /// Pad extent along gripper z (the approach direction).
    pub pad_height: f64,
    /// Pad thickness along y, between its contact surface and the finger.
    pub pad_thickness: f64,
    /// How far the pad surface may yield (along y) to conform to a slightly tilted face.
    pub pad_compliance: f64,
    /// Finger extent along x (at least `pad_width`).
    pub finger_width: f64,
    /// Finger thickness along y, behind the pad.
    pub finger_thickness: f64,
    /// Finger length along z, from the palm to the fingertip (at least `pad_height`).
    pub finger_length: f64,
    /// Palm box extents `[x, y, z]`; the palm sits behind the fingers (towards −z), centred on the z axis.
    pub palm_size: [f64; 3],
    /// The 4 marks' positions `B_j` in the gripper frame.
    pub marks: [[f64; 3]; 4],
}

/// An axis-aligned box in the gripper frame: `min` and `max` corners, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GripperBox {
    /// Lower corner.
    pub min: Vec3,
    /// Upper corner.
    pub max: Vec3,
}

impl GripperBox {
    /// The box's centre.
    pub fn centre(&self) -> Vec3 {
        (self.min + self.max) * 0.5
    }
    /// Half the box's extents.
    pub fn half_extents(&self) -> Vec3 {
        (self.max - self.min) * 0.5
    }
    /// The 8 corners.
    pub fn corners(&self) -> [Vec3; 8] {
        std::array::from_fn(|m| {
            Vec3::new(
                if m & 1 == 0 { self.min.x } else { self.max.x },
                if m & 2 == 0 { self.min.y } else { self.max.y },
                if m & 4 == 0 { self.min.z } else { self.max.z },
            )
        })
    }
    /// Whether a point (gripper frame) is inside the closed box.
    pub fn contains(&self, p: &Vec3) -> bool {
        (0..3).all(|i| p[i] >= self.min[i] && p[i] <= self.max[i])
    }
}

impl Default for Gripper {
    /// The default gripper: 0–85 mm stroke, 20 × 20 mm pads, 50 mm fingers, tetrahedral marks on the palm.
    fn default() -> Self {
        Self {
            opening_min: 0.0,
            opening_max: 0.085,
            pad_width: 0.02,
            pad_height: 0.02,
            pad_thickness: 0.003,
            pad_compliance: 0.001,
            finger_width: 0.022,
            finger_thickness: 0.008,
            finger_length: 0.05,
            palm_size: [0.06, 0.13, 0.04],
            marks: [[-0.03, -0.02, -0.08], [0.03, -0.02, -0.08], [0.0, 0.03, -0.08], [0.0, 0.0, -0.13]],
        }
    }
}

impl Gripper {
    /// Parses and validates the JSON form (see the module documentation).
    pub fn from_json_str(text: &str) -> Result<Self, GripperError> {
        let g: Gripper = serde_json::from_str(text).map_err(|e| GripperError::Json(e.to_string()))?;
        g.validate()?;
        Ok(g)
    }

    /// Checks that every length is finite and consistent.
    pub fn validate(&self) -> Result<(), GripperError> {
        let bad =
            |field: &'static str, what: &str| Err(GripperError::Field { field, what: what.to_string() });
        let positive = [
            ("opening_max", self.opening_max),
            ("pad_width", self.pad_width),
            ("pad_height", self.pad_height),
            ("finger_width", self.finger_width),
            ("finger_thickness", self.finger_thickness),
            ("finger_length", self.finger_length),
            ("palm_size", self.palm_size[0].min(self.palm_size[1]).min(self.palm_size[2])),
        ];
        for (field, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return bad(field, "must be a positive finite length (metres)");
            }
        }
        for (field, v) in [
            ("opening_min", self.opening_min),
            ("pad_thickness", self.pad_thickness),
            ("pad_compliance", self.pad_compliance),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(field, "must be a finite length >= 0 (metres)");
            }
        }
        if self.opening_min >= self.opening_max {
            return bad("opening_min", "must be below opening_max");
        }
        if self.pad_compliance > self.pad_thickness {
            return bad("pad_compliance", "cannot exceed pad_thickness");
        }
        if self.finger_width < self.pad_width {
            return bad("finger_width", "must be at least pad_width");
        }
        if self.finger_length < self.pad_height {
            return bad("finger_length", "must be at least pad_height");
        }
        let span = self.opening_max + 2.0 * (self.pad_thickness + self.finger_thickness);
        if self.palm_size[1] < span {
            return bad("palm_size", &format!("its y extent must hold the open fingers ({span:.4} m)"));
        }
        if self.marks.iter().flatten().any(|v| !v.is_finite()) {
            return bad("marks", "coordinates must be finite");
        }
        Ok(())
    }

    /// The marks' positions in the gripper frame.
    pub fn mark_points(&self) -> [Point3; 4] {
        self.marks.map(|m| Point3::new(m[0], m[1], m[2]))
    }

    /// z of the fingertips (gripper frame).
    pub fn fingertip_z(&self) -> f64 {
        0.5 * self.pad_height
    }

    /// z of the palm's front face, where the fingers start (gripper frame).
    pub fn palm_front_z(&self) -> f64 {
        self.fingertip_z() - self.finger_length
    }

    /// The rigid parts at a given opening (distance between the pad surfaces): the two pads (their
    /// contact surfaces recessed by `recess`, e.g. the compliance), the two finger bodies and the palm.
    pub fn parts(&self, opening: f64, recess: f64) -> [GripperBox; 5] {
        let h = 0.5 * opening;
        let (pw, ph, tp, tf) =
            (0.5 * self.pad_width, 0.5 * self.pad_height, self.pad_thickness, self.finger_thickness);
        let fw = 0.5 * self.finger_width;
        let (zt, zp) = (self.fingertip_z(), self.palm_front_z());
        let pad = |s: f64| GripperBox {
            min: Vec3::new(-pw, if s > 0.0 { h + recess } else { -h - tp }, -ph),
            max: Vec3::new(pw, if s > 0.0 { h + tp } else { -h - recess }, ph),
        };
        let finger = |s: f64| GripperBox {
            min: Vec3::new(-fw, if s > 0.0 { h + tp } else { -h - tp - tf }, zp),
            max: Vec3::new(fw, if s > 0.0 { h + tp + tf } else { -h - tp }, zt),
        };
        let [px, py, pz] = self.palm_size;
        let palm = GripperBox {
            min: Vec3::new(-0.5 * px, -0.5 * py, zp - pz),
            max: Vec3::new(0.5 * px, 0.5 * py, zp),
        };
        [pad(1.0), pad(-1.0), finger(1.0), finger(-1.0), palm]
    }

    /// The volumes swept during a grasp, conservative boxes in the gripper frame at the grasp pose: the
    /// approach (jaws open at `pregrasp`, moving `standoff` metres along +z to the grasp pose) and the closing
    /// from `pregrasp` down to `opening`. Every box is grown by `clearance` on all sides, except that the closing
    /// boxes' faces towards the object stay `pad_compliance + clearance` behind the pad surfaces (the pads
    /// themselves touch the faces). Returns the two fingers' closing boxes, the two fingers' approach boxes and
    /// the palm's approach box.
    pub fn swept_boxes(&self, opening: f64, pregrasp: f64, standoff: f64, clearance: f64) -> [GripperBox; 5] {
        let (h, o) = (0.5 * opening, 0.5 * pregrasp);
        let (tp, tf, fw) = (self.pad_thickness, self.finger_thickness, 0.5 * self.finger_width);
        let c = self.pad_compliance + 2.0 * clearance;
        let (zt, zp) = (self.fingertip_z(), self.palm_front_z());
        let close = |s: f64| GripperBox {
            min: Vec3::new(-fw, if s > 0.0 { h + c } else { -o - tp - tf }, zp),
            max: Vec3::new(fw, if s > 0.0 { o + tp + tf } else { -h - c }, zt),
        };
        let approach = |s: f64| GripperBox {
            min: Vec3::new(-fw, if s > 0.0 { o } else { -o - tp - tf }, zp - standoff),
            max: Vec3::new(fw, if s > 0.0 { o + tp + tf } else { -o }, zt),
        };
        let [px, py, pz] = self.palm_size;
        let palm = GripperBox {
            min: Vec3::new(-0.5 * px, -0.5 * py, zp - pz - standoff),
            max: Vec3::new(0.5 * px, 0.5 * py, zp),
        };
        let grow = |b: GripperBox| GripperBox {
            min: b.min - Vec3::repeat(clearance),
            max: b.max + Vec3::repeat(clearance),
        };
        [close(1.0), close(-1.0), approach(1.0), approach(-1.0), palm].map(grow)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_valid_and_round_trips() {
        let g = Gripper::default();
        g.validate().unwrap();
        let text = serde_json::to_string(&g).unwrap();
        assert_eq!(Gripper::from_json_str(&text).unwrap(), g);
    }

    #[test]
    fn bad_grippers_name_the_field() {
        let g = Gripper { opening_min: 0.1, ..Gripper::default() };
        assert!(matches!(g.validate(), Err(GripperError::Field { field: "opening_min", .. })));
        let g = Gripper { pad_width: -1.0, ..Gripper::default() };
        assert!(matches!(g.validate(), Err(GripperError::Field { field: "pad_width", .. })));
        let mut g = Gripper::default();
        g.palm_size[1] = 0.05;
        assert!(matches!(g.validate(), Err(GripperError::Field { field: "palm_size", .. })));
        let text = serde_json::to_string(&Gripper::default()).unwrap().replace("pad_width", "pad_widht");
        match Gripper::from_json_str(&text) {
            Err(GripperError::Json(m)) => assert!(m.contains("pad_widht")),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn parts_sit_where_the_frame_says() {
        let g = Gripper::default();
        let [p1, p2, f1, f2, palm] = g.parts(0.04, 0.0);
        // Pads' contact surfaces at y = ±opening/2, centred on the origin in x and z.
        assert_eq!(p1.min.y, 0.02);
        assert_eq!(p2.max.y, -0.02);
        assert!(p1.contains(&Vec3::new(0.0, 0.021, 0.0)));
        assert!((p1.centre().z).abs() < 1e-15 && (p1.centre().x).abs() < 1e-15);
        // Fingers behind the pads, palm behind the fingers (towards −z).
        assert_eq!(f1.min.y, p1.max.y);
        assert_eq!(f2.max.y, p2.min.y);
        assert_eq!(palm.max.z, f1.min.z);
        assert!(palm.max.z < 0.0 && f1.max.z == g.pad_height / 2.0);
        // Swept boxes contain the parts at the grasp and at the pre-grasp opening.
        let sw = g.swept_boxes(0.04, 0.06, 0.1, 0.0);
        for part in g.parts(0.04, g.pad_compliance).iter().chain(g.parts(0.06, 0.0).iter()) {
            let inside = |b: &GripperBox| part.corners().iter().all(|c| b.contains(c));
            assert!(sw.iter().any(inside), "{part:?}");
        }
    }
}

//! The keep-out: the servo stops before the predicted gripper would pass below the table plane, or into
//! the object outside the planned approach corridor, or past the grasp along it.
//!
//! All in one frame W (the arm's base, say); the gripper is a set of points in G (the corners of its
//! fingers and palm). The corridor is the planned final approach: the gripper moves along the grasp
//! pose's +z (the approach axis, `docs/ARCHITECTURE.md`) onto the grasp; a gripper whose pose is within
//! `radius_m` of that axis, within `max_angle_rad` of the grasp's rotation, and between `length_m` before
//! the grasp and `overshoot_m` past it is *in* the corridor, where its jaws may enter the object's
//! (inflated) bounding box: that is how a grasp is made.

use geometry::{Point3, Pose, Vec3, Vec6, se3};

/// A plane in W: the points `x` with `normal · x ≥ offset_m` are on its allowed side.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Plane {
    /// Unit normal, toward the allowed side (up, for a table).
    pub normal: Vec3,
    /// `normal · x` on the plane (m).
    pub offset_m: f64,
}

/// An oriented box in W.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrientedBox {
    /// The box's frame (its centre and axes) in W.
    pub world_T_box: Pose,
    /// Half of its extents along its axes (m).
    pub half_extents: Vec3,
}

/// The planned approach corridor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Corridor {
    /// The grasp pose of G in W; the approach runs along its +z.
    pub world_T_grasp: Pose,
    /// Largest distance of G's origin from the approach axis (m).
    pub radius_m: f64,
    /// Largest rotation from the grasp's (rad).
    pub max_angle_rad: f64,
    /// How far before the grasp the corridor begins, along the approach (m).
    pub length_m: f64,
    /// How far G may pass the grasp along the approach (m).
    pub overshoot_m: f64,
}

/// The keep-out's world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KeepOut {
    /// The table's surface.
    pub table: Plane,
    /// Every gripper point must stay this far above the table (m).
    pub table_margin_m: f64,
    /// The object's bounding box.
    pub object: OrientedBox,
    /// The box grown by this on every side (m).
    pub object_margin_m: f64,
    /// The planned final approach.
    pub corridor: Corridor,
}

/// What the gripper would hit.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "keep_out", rename_all = "snake_case")]
pub enum Intrusion {
    /// A gripper point below the table plane plus its margin.
    BelowTable {
        /// Index of the point.
        point: usize,
        /// How far below (m).
        depth_m: f64,
    },
    /// A gripper point inside the grown object box, the gripper outside the corridor.
    IntoObject {
        /// Index of the point.
        point: usize,
        /// How deep inside (m).
        depth_m: f64,
    },
    /// The gripper on the approach axis but past the grasp by more than the corridor allows.
    PastGrasp {
        /// How far past the grasp (m).
        past_m: f64,
    },
}

/// Where G stands against the corridor: (lateral distance from the axis, signed travel past the grasp,
/// rotation from the grasp's), m, m, rad.
fn corridor_coordinates(c: &Corridor, world_T_gripper: &Pose) -> (f64, f64, f64) {
    let grasp_T_gripper = c.world_T_grasp.inverse() * world_T_gripper;
    let p = grasp_T_gripper.translation.vector;
    (p.xy().norm(), p.z, grasp_T_gripper.rotation.angle())
}

impl OrientedBox {
    /// The box grown by `margin_m` on every side.
    pub fn grown(&self, margin_m: f64) -> Self {
        Self { world_T_box: self.world_T_box, half_extents: self.half_extents.add_scalar(margin_m) }
    }

    /// The box given in a frame F (`world_T_box` read as `F_T_box`), placed by `world_T_F`.
    pub fn placed(&self, world_T_F: &Pose) -> Self {
        Self { world_T_box: world_T_F * self.world_T_box, half_extents: self.half_extents }
    }

    /// The eight corners (W).
    pub fn corners(&self) -> [Point3; 8] {
        let h = &self.half_extents;
        std::array::from_fn(|i| {
            let s = |bit: usize, v: f64| if i & bit == 0 { -v } else { v };
            self.world_T_box * Point3::new(s(1, h.x), s(2, h.y), s(4, h.z))
        })
    }

    /// The penetration depth of two boxes (m): the smallest overlap of their projections over the 15
    /// axes of the separating-axis test (the 3 + 3 face normals and the 9 edge cross products), 0 when a
    /// separating axis exists (apart, or just touching).
    pub fn penetration(&self, other: &OrientedBox) -> f64 {
        let a = self.world_T_box.rotation.to_rotation_matrix().into_inner();
        let b = other.world_T_box.rotation.to_rotation_matrix().into_inner();
        let d = other.world_T_box.translation.vector - self.world_T_box.translation.vector;
        let overlap = |axis: Vec3| {
            let n = axis.norm();
            if n < 1e-9 {
                return f64::INFINITY;
            }
            let axis = axis / n;
            let r = |m: &geometry::Mat3, h: &Vec3| {
                (0..3).map(|i| h[i] * m.column(i).dot(&axis).abs()).sum::<f64>()
            };
            r(&a, &self.half_extents) + r(&b, &other.half_extents) - d.dot(&axis).abs()
        };
        let mut least = f64::INFINITY;
        for i in 0..3 {
            least = least.min(overlap(a.column(i).into_owned())).min(overlap(b.column(i).into_owned()));
            for j in 0..3 {
                least = least.min(overlap(a.column(i).cross(&b.column(j))));
            }
            if least <= 0.0 {
                return 0.0;
            }
        }
        least
    }
}

impl KeepOut {
    /// A cube of half side `half_m` (m) standing on the table z = 0 of W with its centre over W's origin,
    /// its box grown by `object_margin_m` (m), the table without a margin, approached along `corridor`.
    pub fn cube_on_table(half_m: f64, object_margin_m: f64, corridor: Corridor) -> KeepOut {
        KeepOut {
            table: Plane { normal: Vec3::z(), offset_m: 0.0 },
            table_margin_m: 0.0,
            object: OrientedBox {
                world_T_box: Pose::translation(0.0, 0.0, half_m),
                half_extents: Vec3::repeat(half_m),
            },
            object_margin_m,
            corridor,
        }
    }

    /// Whether the gripper at `world_T_gripper` is in the approach corridor (see the module's doc).
    pub fn in_corridor(&self, world_T_gripper: &Pose) -> bool {
        let c = &self.corridor;
        let (lateral, along, angle) = corridor_coordinates(c, world_T_gripper);
        lateral <= c.radius_m && angle <= c.max_angle_rad && along >= -c.length_m && along <= c.overshoot_m
    }

    /// The first intrusion of the gripper, with its `points` (in G), at `world_T_gripper`; `None` if none.
    pub fn intrusion(&self, world_T_gripper: &Pose, points: &[Point3]) -> Option<Intrusion> {
        if let Some(past) = self.past_grasp(world_T_gripper) {
            return Some(past);
        }
        for (i, g) in points.iter().enumerate() {
            if let Some(below) = self.below_table(i, &(world_T_gripper * g), self.table_margin_m) {
                return Some(below);
            }
        }
        if self.in_corridor(world_T_gripper) {
            return None;
        }
        let b = &self.object;
        let to_box = b.world_T_box.inverse() * world_T_gripper;
        for (i, g) in points.iter().enumerate() {
            let local = to_box * g;
            let inside = (0..3).map(|a| b.half_extents[a] + self.object_margin_m - local[a].abs());
            let depth = inside.fold(f64::INFINITY, f64::min);
            if depth > 0.0 {
                return Some(Intrusion::IntoObject { point: i, depth_m: depth });
            }
        }
        None
    }

    /// The first intrusion of the gripper made of `boxes` (in G: `world_T_box` read as `G_T_box`) at
    /// `world_T_gripper`; `None` if none. Unlike [`Self::intrusion`] on a few outline points, a box is
    /// caught however it meets the object's box (an edge of the object into a finger's face, say): the
    /// separating-axis test ([`OrientedBox::penetration`]) against the grown box; the table against every
    /// corner (a box's lowest point is one). An intrusion's `point` is then the index of the box.
    pub fn intrusion_of_boxes(&self, world_T_gripper: &Pose, boxes: &[OrientedBox]) -> Option<Intrusion> {
        self.intrusion_of_boxes_grown(world_T_gripper, boxes, 0.0)
    }

    /// [`Self::intrusion_of_boxes`] for a gripper whose pose is uncertain: outside the corridor both the
    /// object's and the table's margins grow by `grow_m` (m); in it neither does (the approach runs down
    /// the corridor close to the table, into the object's box, by design). The corridor's coordinates are
    /// computed once.
    pub fn intrusion_of_boxes_grown(
        &self,
        world_T_gripper: &Pose,
        boxes: &[OrientedBox],
        grow_m: f64,
    ) -> Option<Intrusion> {
        let c = &self.corridor;
        let (lateral, along, angle) = corridor_coordinates(c, world_T_gripper);
        let on_axis = lateral <= c.radius_m && angle <= c.max_angle_rad;
        if on_axis && along > c.overshoot_m {
            return Some(Intrusion::PastGrasp { past_m: along });
        }
        let in_corridor = on_axis && along >= -c.length_m;
        let grow = if in_corridor { 0.0 } else { grow_m };
        let placed = |b: &OrientedBox| b.placed(world_T_gripper);
        let table_margin = self.table_margin_m + grow;
        for (i, b) in boxes.iter().enumerate() {
            if let Some(below) = placed(b).corners().iter().find_map(|p| self.below_table(i, p, table_margin))
            {
                return Some(below);
            }
        }
        if in_corridor {
            return None;
        }
        let grown = self.object.grown(self.object_margin_m + grow);
        boxes.iter().enumerate().find_map(|(i, b)| {
            let depth = grown.penetration(&placed(b));
            (depth > 0.0).then_some(Intrusion::IntoObject { point: i, depth_m: depth })
        })
    }

    /// Past the grasp along the corridor's axis by more than it allows.
    fn past_grasp(&self, world_T_gripper: &Pose) -> Option<Intrusion> {
        let c = &self.corridor;
        let (lateral, along, angle) = corridor_coordinates(c, world_T_gripper);
        (lateral <= c.radius_m && angle <= c.max_angle_rad && along > c.overshoot_m)
            .then_some(Intrusion::PastGrasp { past_m: along })
    }

    /// The point `p` (W, of the gripper's part `i`) below the table plus the margin `margin_m`.
    fn below_table(&self, i: usize, p: &Point3, margin_m: f64) -> Option<Intrusion> {
        let height = self.table.normal.dot(&p.coords) - self.table.offset_m;
        (height < margin_m).then_some(Intrusion::BelowTable { point: i, depth_m: margin_m - height })
    }

    /// The first intrusion on the motion from `world_T_gripper` under the body twist `twist` (G) over
    /// `horizon_s`, checked at `samples` evenly spaced times in `(0, horizon_s]`, with its time (s).
    pub fn intrusion_along(
        &self,
        world_T_gripper: &Pose,
        twist: &Vec6,
        horizon_s: f64,
        samples: u32,
        points: &[Point3],
    ) -> Option<(f64, Intrusion)> {
        let n = samples.max(1);
        (1..=n).find_map(|i| {
            let t = horizon_s * i as f64 / n as f64;
            self.intrusion(&(world_T_gripper * se3::exp(&(twist * t))), points).map(|x| (t, x))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};
    use proptest::prelude::*;

    /// A 4×5×6 cm box on a table at z = 0 (W = base), grasped from above: the grasp's +z points down.
    fn world() -> KeepOut {
        let object = OrientedBox {
            world_T_box: Pose::from_parts(Translation3::new(0.5, 0.1, 0.03), UnitQuaternion::identity()),
            half_extents: Vec3::new(0.02, 0.025, 0.03),
        };
        let down = UnitQuaternion::from_axis_angle(&Vec3::x_axis(), std::f64::consts::PI);
        KeepOut {
            table: Plane { normal: Vec3::z(), offset_m: 0.0 },
            table_margin_m: 0.002,
            object,
            object_margin_m: 0.005,
            corridor: Corridor {
                world_T_grasp: Pose::from_parts(Translation3::new(0.5, 0.1, 0.04), down),
                radius_m: 0.01,
                max_angle_rad: 0.1,
                length_m: 0.15,
                overshoot_m: 0.002,
            },
        }
    }

    /// Fingertips and palm corners in G (z along the approach: the tips lead).
    fn points() -> [Point3; 6] {
        [
            Point3::new(0.0, 0.04, 0.02),
            Point3::new(0.0, -0.04, 0.02),
            Point3::new(0.01, 0.04, -0.04),
            Point3::new(-0.01, -0.04, -0.04),
            Point3::new(0.03, 0.03, -0.06),
            Point3::new(-0.03, -0.03, -0.06),
        ]
    }

    fn gripper_at(k: &KeepOut, offset: &Vec6) -> Pose {
        k.corridor.world_T_grasp * se3::exp(offset)
    }

    /// [`world`] and G at `offset` (a twist's exponential, G) from its grasp.
    fn world_and_gripper_at(offset: [f64; 6]) -> (KeepOut, Pose) {
        let k = world();
        let g = gripper_at(&k, &Vec6::from(offset));
        (k, g)
    }

    fn any_pose() -> impl Strategy<Value = Pose> {
        (prop::array::uniform3(-1.0..1.0f64), prop::array::uniform3(-3.0..3.0f64)).prop_map(|(t, r)| {
            Pose::from_parts(
                Translation3::from(Vec3::from(t)),
                UnitQuaternion::from_scaled_axis(Vec3::from(r)),
            )
        })
    }

    proptest! {
        #[test]
        fn the_verdict_does_not_depend_on_the_frame(
            offset in prop::array::uniform6(-0.08..0.08f64),
            w in any_pose(),
        ) {
            let k = world();
            let g = gripper_at(&k, &Vec6::from(offset).component_mul(&Vec6::new(1.0, 1.0, 1.0, 5.0, 5.0, 5.0)));
            // The same world seen from another frame W' (W'_T_W = w).
            let moved = KeepOut {
                table: Plane {
                    normal: w.rotation * k.table.normal,
                    offset_m: k.table.offset_m + (w.rotation * k.table.normal).dot(&w.translation.vector),
                },
                object: OrientedBox { world_T_box: w * k.object.world_T_box, ..k.object },
                corridor: Corridor { world_T_grasp: w * k.corridor.world_T_grasp, ..k.corridor },
                ..k
            };
            let a = k.intrusion(&g, &points());
            let b = moved.intrusion(&(w * g), &points());
            prop_assert_eq!(std::mem::discriminant(&a.unwrap_or(Intrusion::PastGrasp { past_m: 0.0 })),
                std::mem::discriminant(&b.unwrap_or(Intrusion::PastGrasp { past_m: 0.0 })));
            prop_assert_eq!(a.is_some(), b.is_some());
        }

        #[test]
        fn growing_outside_the_corridor_is_growing_both_margins_and_in_it_nothing(
            offset in prop::array::uniform6(-0.1..0.1f64),
            grow in 0.0..0.03f64,
        ) {
            let (k, g) = world_and_gripper_at(offset);
            let boxes: Vec<OrientedBox> = points()
                .iter()
                .map(|p| OrientedBox { world_T_box: Pose::translation(p.x, p.y, p.z), half_extents: Vec3::repeat(0.004) })
                .collect();
            let wider = KeepOut {
                table_margin_m: k.table_margin_m + grow,
                object_margin_m: k.object_margin_m + grow,
                ..k
            };
            let expected = if k.in_corridor(&g) { k.intrusion_of_boxes(&g, &boxes) } else { wider.intrusion_of_boxes(&g, &boxes) };
            prop_assert_eq!(k.intrusion_of_boxes_grown(&g, &boxes, grow), expected);
        }

        #[test]
        fn lowering_the_gripper_never_clears_the_table(
            offset in prop::array::uniform6(-0.1..0.1f64),
            drop in 0.0..0.2f64,
        ) {
            let (k, g) = world_and_gripper_at(offset);
            if matches!(k.intrusion(&g, &points()), Some(Intrusion::BelowTable { .. })) {
                let lower = Pose::from_parts(Translation3::new(0.0, 0.0, -drop), UnitQuaternion::identity()) * g;
                let low = k.intrusion(&lower, &points());
                prop_assert!(matches!(low, Some(Intrusion::BelowTable { .. })), "{:?}", low);
            }
        }

        #[test]
        fn inside_the_corridor_the_jaws_may_enter_the_box_and_outside_they_may_not(
            along in -0.15..0.0f64,
            lateral in 0.02..0.05f64,
            heading in 0.0..std::f64::consts::TAU,
        ) {
            let k = world();
            // On the axis, the planned rotation: allowed (the fingertips straddle the box).
            let on = gripper_at(&k, &Vec6::new(0.0, 0.0, along, 0.0, 0.0, 0.0));
            prop_assert_eq!(k.intrusion(&on, &points()), None);
            // Beside the axis at the grasp's height, a point at G's origin would sit in the grown box.
            let (s, c) = heading.sin_cos();
            let off = gripper_at(&k, &Vec6::new(lateral * 0.3 * c, lateral * 0.3 * s, 0.0, 0.0, 0.0, 0.0));
            let inside = [Point3::origin()];
            let v = k.intrusion(&off, &inside);
            if lateral * 0.3 > k.corridor.radius_m {
                prop_assert!(matches!(v, Some(Intrusion::IntoObject { .. })), "{:?}", v);
            } else {
                prop_assert_eq!(v, None);
            }
        }
    }

    #[test]
    fn a_descent_toward_the_table_is_caught_when_it_would_cross() {
        let k = world();
        // Away from the object, fingertips 10 cm above the table, moving down (G's +z is down) at 0.25 m/s:
        // the tips reach the margin after (0.10 − 0.002)/0.25 = 0.392 s.
        let g = Pose::from_parts(Translation3::new(0.2, -0.2, 0.12), k.corridor.world_T_grasp.rotation);
        let twist = Vec6::new(0.0, 0.0, 0.25, 0.0, 0.0, 0.0);
        let (t, x) = k.intrusion_along(&g, &twist, 1.0, 1000, &points()).unwrap();
        assert!((t - 0.393).abs() < 1.5e-3, "{t}");
        assert!(matches!(x, Intrusion::BelowTable { point: 0 | 1, .. }), "{x:?}");
        assert!(k.intrusion_along(&g, &twist, 0.3, 300, &points()).is_none());
    }

    #[test]
    fn passing_the_grasp_along_the_axis_is_an_intrusion() {
        let k = world();
        let at = gripper_at(&k, &Vec6::new(0.0, 0.0, 0.0015, 0.0, 0.0, 0.0));
        assert_eq!(k.intrusion(&at, &points()), None);
        let past = gripper_at(&k, &Vec6::new(0.0, 0.0, 0.004, 0.0, 0.0, 0.0));
        assert!(matches!(k.intrusion(&past, &points()), Some(Intrusion::PastGrasp { .. })));
    }
}

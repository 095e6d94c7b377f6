//! Collision checks: oriented boxes (the fingers and the palm) against the table plane `z = 0` of W, against
//! each other (separating-axis test) and against the polyhedral object (the planner's collider,
//! `planning::ObjectCollider`: parry3d's contact query on the object's triangle mesh, plus an inside test for a
//! box buried in it).

use geometry::polyhedron::Polyhedron;
use geometry::{Mat3, Point3, Pose, Vec3};
use nalgebra::{Rotation3, UnitQuaternion};

/// An oriented box: centre and axes in W, half extents (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Obb {
    /// Centre (W).
    pub centre: Vec3,
    /// Axes as columns (W).
    pub axes: Mat3,
    /// Half extents along the axes (m).
    pub half: Vec3,
}

impl Obb {
    /// The box `[centre ± half]` given in a frame `f`, placed by `base_T_f`.
    pub fn new(base_T_f: &Pose, centre: Vec3, half: Vec3) -> Self {
        Self {
            centre: (base_T_f * Point3::from(centre)).coords,
            axes: base_T_f.rotation.to_rotation_matrix().into_inner(),
            half,
        }
    }

    /// The eight corners (W).
    pub fn corners(&self) -> [Vec3; 8] {
        std::array::from_fn(|i| {
            let s = Vec3::new(
                if i & 1 == 0 { -1.0 } else { 1.0 },
                if i & 2 == 0 { -1.0 } else { 1.0 },
                if i & 4 == 0 { -1.0 } else { 1.0 },
            );
            self.centre + self.axes * s.component_mul(&self.half)
        })
    }

    /// The depth of the deepest point below the plane `z = 0` (m, 0 when above).
    pub fn below_table(&self) -> f64 {
        self.corners().iter().map(|c| -c.z).fold(0.0, f64::max)
    }

    /// The penetration depth of two boxes (m): the smallest overlap over the 15 separating axes, 0 when
    /// they are apart or just touching (`servo::OrientedBox::penetration`).
    pub fn penetration(&self, other: &Obb) -> f64 {
        self.oriented().penetration(&other.oriented())
    }

    /// The same box as the keep-out's `servo::OrientedBox` (its frame in W and half extents).
    pub fn oriented(&self) -> servo::OrientedBox {
        let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(self.axes));
        servo::OrientedBox {
            world_T_box: Pose::from_parts(self.centre.into(), rotation),
            half_extents: self.half,
        }
    }
}

/// The polyhedral object placed in W, for penetration queries: the planner's collider
/// (`planning::ObjectCollider`, the one collision mesh of the workspace) and the object's placement.
#[derive(Debug, Clone)]
pub struct ObjectCollider {
    collider: planning::ObjectCollider,
    object_T_base: Pose,
}

impl ObjectCollider {
    /// The collider of a (validated) polyhedron at `base_T_object`.
    pub fn new(object: &Polyhedron, base_T_object: &Pose) -> Self {
        Self { collider: planning::ObjectCollider::new(object), object_T_base: base_T_object.inverse() }
    }

    /// The penetration depth of a box into the object (m): the deepest contact with the object's surface,
    /// or the box's smallest half extent when its centre lies inside the object with no surface contact;
    /// 0 when apart or touching.
    pub fn penetration(&self, b: &Obb) -> f64 {
        let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(b.axes));
        let object_T_box = self.object_T_base * Pose::from_parts(b.centre.into(), rotation);
        self.collider.penetration(&object_T_box, &b.half)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Translation3;

    #[test]
    fn boxes_overlap_touch_and_separate() {
        let a = Obb::new(&Pose::identity(), Vec3::zeros(), Vec3::new(0.1, 0.1, 0.1));
        let b = Obb::new(&Pose::translation(0.15, 0.0, 0.0), Vec3::zeros(), Vec3::new(0.1, 0.1, 0.1));
        assert!((a.penetration(&b) - 0.05).abs() < 1e-12);
        let c = Obb::new(&Pose::translation(0.2, 0.0, 0.0), Vec3::zeros(), Vec3::new(0.1, 0.1, 0.1));
        assert_eq!(a.penetration(&c), 0.0);
        // A box turned 45 degrees: its corner reaches 0.1·√2 along x.
        let turned = Pose::from_parts(
            Translation3::new(0.22, 0.0, 0.0),
            UnitQuaternion::from_axis_angle(&Vec3::z_axis(), std::f64::consts::FRAC_PI_4),
        );
        let d = Obb::new(&turned, Vec3::zeros(), Vec3::new(0.1, 0.1, 0.1));
        assert!((a.penetration(&d) - (0.1 + 0.1 * 2f64.sqrt() - 0.22)).abs() < 1e-9);
        let low = Obb::new(&Pose::translation(0.0, 0.0, 0.05), Vec3::zeros(), Vec3::new(0.1, 0.1, 0.1));
        assert!((low.below_table() - 0.05).abs() < 1e-12);
    }

    #[test]
    fn the_object_collider_agrees_with_the_box_test_on_a_cuboid() {
        // A 0.2 m cube at a random-ish pose, probed by boxes at several offsets: the mesh contact depth equals
        // the separating-axis depth of the two boxes for shallow penetrations.
        let base_T_object = Pose::from_parts(
            Translation3::new(0.3, -0.1, 0.1),
            UnitQuaternion::from_euler_angles(0.1, -0.2, 0.7),
        );
        let cube = Polyhedron::prism(&[[-0.1, -0.1], [0.1, -0.1], [0.1, 0.1], [-0.1, 0.1]], 0.2).unwrap();
        let collider = ObjectCollider::new(&cube, &base_T_object);
        let object_box = Obb::new(&base_T_object, Vec3::zeros(), Vec3::repeat(0.1));
        for (i, gap) in [-0.004, -0.002, -0.0005, 0.001, 0.01].into_iter().enumerate() {
            let probe_pose = base_T_object
                * Pose::from_parts(
                    Translation3::new(0.1 + 0.02 + gap, 0.01 * i as f64, -0.02),
                    UnitQuaternion::from_euler_angles(0.0, 0.0, 0.05 * i as f64),
                );
            let probe = Obb::new(&probe_pose, Vec3::zeros(), Vec3::new(0.02, 0.03, 0.01));
            let expected = probe.penetration(&object_box);
            let got = collider.penetration(&probe);
            assert!((got - expected).abs() < 1e-6, "gap {gap}: mesh {got} vs boxes {expected}");
        }
        // A small box buried inside the cube.
        let inside = Obb::new(&base_T_object, Vec3::new(0.01, 0.0, 0.0), Vec3::repeat(0.01));
        assert!(collider.penetration(&inside) >= 0.01 - 1e-12);
    }
}

//! Collision checks: oriented boxes (`servo::OrientedBox`: the fingers and the palm) against the table plane
//! `z = 0` of W, against each other (the separating-axis test, `servo::OrientedBox::penetration`) and
//! against the polyhedral object (the planner's collider,
//! `planning::ObjectCollider`: parry3d's contact query on the object's triangle mesh, plus an inside test for a
//! box buried in it).

use geometry::polyhedron::Polyhedron;
use geometry::{Pose, Vec3};
use servo::OrientedBox;

/// The box `[centre ± half]` given in a frame `f` (m), placed in W by `base_T_f`: the keep-out's
/// `servo::OrientedBox` (the one oriented box of the workspace).
pub fn placed_box(base_T_f: &Pose, centre: Vec3, half: Vec3) -> OrientedBox {
    OrientedBox {
        world_T_box: base_T_f * Pose::translation(centre.x, centre.y, centre.z),
        half_extents: half,
    }
}

/// The depth of a box's deepest corner below the table plane `z = 0` of W (m, 0 when above).
pub fn below_table(b: &OrientedBox) -> f64 {
    b.corners().iter().map(|c| -c.z).fold(0.0, f64::max)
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
    pub fn penetration(&self, b: &OrientedBox) -> f64 {
        self.collider.penetration(&(self.object_T_base * b.world_T_box), &b.half_extents)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    #[test]
    fn boxes_overlap_touch_and_separate() {
        let a = placed_box(&Pose::identity(), Vec3::zeros(), Vec3::new(0.1, 0.1, 0.1));
        let b = placed_box(&Pose::translation(0.15, 0.0, 0.0), Vec3::zeros(), Vec3::new(0.1, 0.1, 0.1));
        assert!((a.penetration(&b) - 0.05).abs() < 1e-12);
        let c = placed_box(&Pose::translation(0.2, 0.0, 0.0), Vec3::zeros(), Vec3::new(0.1, 0.1, 0.1));
        assert_eq!(a.penetration(&c), 0.0);
        // A box turned 45 degrees: its corner reaches 0.1·√2 along x.
        let turned = Pose::from_parts(
            Translation3::new(0.22, 0.0, 0.0),
            UnitQuaternion::from_axis_angle(&Vec3::z_axis(), std::f64::consts::FRAC_PI_4),
        );
        let d = placed_box(&turned, Vec3::zeros(), Vec3::new(0.1, 0.1, 0.1));
        assert!((a.penetration(&d) - (0.1 + 0.1 * 2f64.sqrt() - 0.22)).abs() < 1e-9);
        let low = placed_box(&Pose::translation(0.0, 0.0, 0.05), Vec3::zeros(), Vec3::new(0.1, 0.1, 0.1));
        assert!((below_table(&low) - 0.05).abs() < 1e-12);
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
        let object_box = placed_box(&base_T_object, Vec3::zeros(), Vec3::repeat(0.1));
        for (i, gap) in [-0.004, -0.002, -0.0005, 0.001, 0.01].into_iter().enumerate() {
            let probe_pose = base_T_object
                * Pose::from_parts(
                    Translation3::new(0.1 + 0.02 + gap, 0.01 * i as f64, -0.02),
                    UnitQuaternion::from_euler_angles(0.0, 0.0, 0.05 * i as f64),
                );
            let probe = placed_box(&probe_pose, Vec3::zeros(), Vec3::new(0.02, 0.03, 0.01));
            let expected = probe.penetration(&object_box);
            let got = collider.penetration(&probe);
            assert!((got - expected).abs() < 1e-6, "gap {gap}: mesh {got} vs boxes {expected}");
        }
        // A small box buried inside the cube.
        let inside = placed_box(&base_T_object, Vec3::new(0.01, 0.0, 0.0), Vec3::repeat(0.01));
        assert!(collider.penetration(&inside) >= 0.01 - 1e-12);
    }
}

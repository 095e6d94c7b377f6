//! The object's collision mesh (parry3d-f64): gripper boxes against it, its penetration depth by any box,
//! and segments (lines of sight) through it. The one collider of the workspace: the simulator places it in
//! its world.
//!
//! parry3d-f64 0.31 works in glam types, not nalgebra: poses are converted at this boundary only, with the
//! quaternion's components passed by name (`i, j, k, w` → `x, y, z, w`); nalgebra's `coords` storage order is
//! `[i, j, k, w]` while a `w`-first constructor would silently build another rotation.

use crate::gripper::GripperBox;
use geometry::polyhedron::Polyhedron;
use geometry::{Point3, Pose, Vec3};
use parry3d_f64::math::{Pose as GPose, Rot3 as GRot, Vector as GVec};
use parry3d_f64::query::{Ray, RayCast};
use parry3d_f64::shape::{Cuboid, TriMesh};

pub use crate::table::{Table, box_clearance};

/// A nalgebra vector as a glam vector.
fn gv(v: &Vec3) -> GVec {
    GVec::new(v.x, v.y, v.z)
}

/// A nalgebra pose as a parry (glam) pose.
pub(crate) fn to_parry_pose(p: &Pose) -> GPose {
    let q = p.rotation.quaternion();
    GPose::from_parts(gv(&p.translation.vector), GRot::from_xyzw(q.i, q.j, q.k, q.w))
}

/// The object as a triangle mesh for parry's queries (object frame), with the model for inside tests.
#[derive(Debug, Clone)]
pub struct ObjectCollider {
    mesh: TriMesh,
    object: Polyhedron,
}

impl ObjectCollider {
    /// The collider of a validated polyhedron (its triangulation; parry builds a bounding-volume hierarchy).
    pub fn new(object: &Polyhedron) -> Self {
        let vertices = object.vertices().iter().map(|v| gv(&v.coords)).collect();
        let indices = object.triangles().iter().map(|t| [t[0] as u32, t[1] as u32, t[2] as u32]).collect();
        // A validated polyhedron has at least 4 non-degenerate faces, so the mesh is never empty.
        let mesh =
            TriMesh::new(vertices, indices).expect("a validated polyhedron gives a valid triangle mesh");
        Self { mesh, object: object.clone() }
    }

    /// Whether a gripper box at `object_T_gripper` touches the object's surface.
    pub fn box_hits(&self, object_T_gripper: &Pose, b: &GripperBox) -> bool {
        let centre = object_T_gripper * Point3::from(b.centre());
        let pose = Pose::from_parts(centre.coords.into(), object_T_gripper.rotation);
        let cuboid = Cuboid::new(gv(&b.half_extents()));
        parry3d_f64::query::intersection_test(&to_parry_pose(&pose), &cuboid, &GPose::IDENTITY, &self.mesh)
            .map(|r| r.intersecting)
            .unwrap_or(true)
    }

    /// The penetration depth (m) of the box `half` (half extents along its axes) centred at `object_T_box`: the
    /// deepest contact with the object's surface, or the box's smallest half extent when its centre lies inside
    /// the object with no surface contact (winding number); 0 when apart or touching.
    pub fn penetration(&self, object_T_box: &Pose, half: &Vec3) -> f64 {
        let cuboid = Cuboid::new(gv(half));
        let contact = parry3d_f64::query::contact(
            &to_parry_pose(object_T_box),
            &cuboid,
            &GPose::IDENTITY,
            &self.mesh,
            0.0,
        );
        match contact {
            Ok(Some(c)) if c.dist < 0.0 => -c.dist,
            Ok(Some(_)) => 0.0,
            // No surface contact: either apart, or buried (centre inside).
            Ok(None) | Err(_) => {
                let centre = Point3::from(object_T_box.translation.vector);
                if self.object.contains_point(&centre) { half.min() } else { 0.0 }
            }
        }
    }

    /// Whether the open segment from `a` to `b` (object frame) crosses the object's surface.
    pub fn segment_blocked(&self, a: &Point3, b: &Point3) -> bool {
        let d = b - a;
        let len = d.norm();
        if len <= 0.0 {
            return false;
        }
        let ray = Ray::new(gv(&a.coords), gv(&(d / len)));
        self.mesh.cast_local_ray(&ray, len * (1.0 - 1e-9), false).is_some_and(|t| t > 1e-9)
    }
}

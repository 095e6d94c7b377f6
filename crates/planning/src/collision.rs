//! Collision queries of gripper boxes against the object (parry3d-f64) and against the table (a half-space).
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

/// A nalgebra vector as a glam vector.
fn gv(v: &Vec3) -> GVec {
    GVec::new(v.x, v.y, v.z)
}

/// A nalgebra pose as a parry (glam) pose.
pub fn to_parry_pose(p: &Pose) -> GPose {
    let q = p.rotation.quaternion();
    GPose::from_parts(gv(&p.translation.vector), GRot::from_xyzw(q.i, q.j, q.k, q.w))
}

/// The table: the half-space below the plane `normal · x = offset` (object frame, `normal` unit, pointing up).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Table {
    /// Upward unit normal, object frame.
    pub normal: Vec3,
    /// Offset of the table's surface, metres.
    pub offset: f64,
}

impl Table {
    /// Height of a point above the table, metres (negative below).
    pub fn height(&self, p: &Point3) -> f64 {
        self.normal.dot(&p.coords) - self.offset
    }

    /// The plane `z = 0` of the arm's base frame W (the table top in the simulator's scenarios), expressed in
    /// the object frame of an object at `base_T_object`.
    pub fn base_plane(base_T_object: &Pose) -> Self {
        // A point p (object frame) is on the plane when (R p + t)_z = 0, i.e. (Rᵀ e_z) · p = −t_z.
        let normal = base_T_object.rotation.inverse() * Vec3::z();
        Self { normal, offset: -base_T_object.translation.vector.z }
    }
}

/// The object as a triangle mesh for parry's queries (object frame).
pub struct ObjectCollider {
    mesh: TriMesh,
}

impl ObjectCollider {
    /// The collider of a validated polyhedron.
    pub fn new(object: &Polyhedron) -> Self {
        let vertices = object.vertices().iter().map(|v| gv(&v.coords)).collect();
        let indices = object.triangles().iter().map(|t| [t[0] as u32, t[1] as u32, t[2] as u32]).collect();
        // A validated polyhedron has at least 4 non-degenerate faces, so the mesh is never empty.
        let mesh =
            TriMesh::new(vertices, indices).expect("a validated polyhedron gives a valid triangle mesh");
        Self { mesh }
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

/// The lowest height above the table of a gripper box's corners at `object_T_gripper`, metres.
pub fn box_clearance(table: &Table, object_T_gripper: &Pose, b: &GripperBox) -> f64 {
    b.corners()
        .iter()
        .map(|c| table.height(&(object_T_gripper * Point3::from(*c))))
        .fold(f64::INFINITY, f64::min)
}

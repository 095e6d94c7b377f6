//! The table the object stands on: a half-space below a plane (object frame), and gripper boxes' heights
//! above it.

use crate::error::PlanError;
use crate::gripper::GripperBox;
use geometry::polyhedron::{Polyhedron, resting_face};
use geometry::{Point3, Pose, Vec3};
use parry3d_f64::bounding_volume::Aabb;
use parry3d_f64::math::Vector as GVec;
use parry3d_f64::partitioning::{Bvh, BvhBuildStrategy, BvhNode};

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

/// The table under the object's lowest face ([`Polyhedron::lowest_face`]).
pub fn resting_table(object: &Polyhedron) -> Result<Table, PlanError> {
    let f = lowest_face(object).ok_or(PlanError::NoRestingFace)?;
    Ok(Table { normal: -object.face_normal(f), offset: -object.face_offset(f) })
}

/// [`Polyhedron::lowest_face`] (the same rule, the same face), with the test "no vertex beyond the face's
/// plane" answered by a bounding-volume hierarchy over the vertices instead of a scan of all of them: a
/// subtree is skipped when its box lies below the plane, so a convex model of 20,000 faces is not 20,000 full
/// scans.
fn lowest_face(object: &Polyhedron) -> Option<usize> {
    let vertices = object.vertices();
    let leaves: Vec<Aabb> = vertices
        .iter()
        .map(|v| {
            let p = GVec::new(v.x, v.y, v.z);
            Aabb::new(p, p)
        })
        .collect();
    let bvh = Bvh::from_leaves(BvhBuildStrategy::Binned, &leaves);
    let heights = centroid_heights(object);
    resting_face((0..object.faces().len()).filter_map(|f| {
        let (n, d) = (object.face_normal(f), object.face_offset(f));
        let limit = d + 1e-9;
        // The box's highest point along n, with a rounding slack so that no vertex beyond is pruned.
        let slack = 1e-12 * (1.0 + limit.abs());
        let may_cross = |node: &BvhNode| {
            let (lo, hi) = (node.mins(), node.maxs());
            let top: f64 = (0..3).map(|k| n[k] * if n[k] > 0.0 { hi[k] } else { lo[k] }).sum();
            top > limit - slack
        };
        let beyond = bvh.leaves(may_cross).any(|i| n.dot(&vertices[i as usize].coords) > limit);
        (!beyond).then_some((f, heights[f], n.z))
    }))
}

/// The height z of every face's area centroid, as [`Polyhedron::face_centroid`] computes it (the same sums in
/// the same order), in one pass over the triangles instead of one pass per face.
fn centroid_heights(object: &Polyhedron) -> Vec<f64> {
    let n = object.faces().len();
    let (mut s, mut a) = (vec![Vec3::zeros(); n], vec![0.0; n]);
    let v = object.vertices();
    for (t, &f) in object.triangles().iter().zip(object.triangle_faces()) {
        let (p, q, r) = (v[t[0]].coords, v[t[1]].coords, v[t[2]].coords);
        let w = 0.5 * (q - p).cross(&(r - p)).norm();
        s[f] += (p + q + r) * (w / 3.0);
        a[f] += w;
    }
    (0..n).map(|f| (s[f] / a[f]).z).collect()
}

/// The lowest height above the table of a gripper box's corners at `object_T_gripper`, metres.
pub fn box_clearance(table: &Table, object_T_gripper: &Pose, b: &GripperBox) -> f64 {
    b.corners()
        .iter()
        .map(|c| table.height(&(object_T_gripper * Point3::from(*c))))
        .fold(f64::INFINITY, f64::min)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_lowest_face_is_the_polyhedrons_own_on_every_builtin_and_turned_models() {
        let r = nalgebra::Rotation3::from_euler_angles(0.4, -0.3, 0.9);
        for name in geometry::polyhedron::BUILTIN_NAMES {
            let object = Polyhedron::builtin(name).unwrap();
            let turned = Polyhedron::new(
                object.vertices().iter().map(|v| Point3::from(r * v.coords)).collect(),
                object.faces().to_vec(),
            )
            .unwrap();
            for p in [object, turned] {
                assert_eq!(lowest_face(&p), p.lowest_face(), "{name}");
                let heights = centroid_heights(&p);
                assert!((0..p.faces().len()).all(|f| heights[f] == p.face_centroid(f).z), "{name}");
            }
        }
    }
}

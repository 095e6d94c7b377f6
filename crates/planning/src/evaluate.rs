//! The grasp at a given pose (e.g. the pose reached after servoing): the faces the pads close on, the contact
//! patches and their ε.

use crate::error::PlanError;
use crate::gripper::Gripper;
use crate::options::PlanOptions;
use crate::plane::{self, P2};
use crate::quality::{self, Contact};
use crate::region::{Regions, coplanar_regions};
use geometry::polyhedron::Polyhedron;
use geometry::{Point3, Pose, Vec3};

/// The quality of a given grasp pose (e.g. the pose actually reached after servoing): each pad presses along ∓y
/// on the face where the closing axis through the gripper's origin leaves the solid on its side (the nearest
/// face facing the pad); the contact patch is the pad footprint clipped to that face. ε and the
/// score are 0 when a pad misses the object, when the opening is out of the jaw range, or when the squeeze
/// direction at a contact leaves the friction cone (angle to the face's inward normal above atan μ).
pub fn evaluate_grasp(
    object: &Polyhedron,
    gripper: &Gripper,
    object_T_gripper: &Pose,
    options: &PlanOptions,
) -> Result<GraspEvaluation, PlanError> {
    options.validate()?;
    gripper.validate()?;
    let com = object.centre_of_mass();
    let lambda = object.max_distance_from(&com);
    let pad = PadFrame::new(object_T_gripper, gripper);
    let cos_cone = options.friction.atan().cos();
    let regions = coplanar_regions(object);
    let mut contacts = Vec::new();
    let mut normal_angles = Vec::new();
    let mut in_cones = true;
    let mut ts = [0.0; 2];
    for (s, sign) in [(0usize, 1.0), (1, -1.0)] {
        let Some((f, t)) = closing_face(object, &regions, &pad, sign) else {
            return Ok(GraspEvaluation {
                epsilon: 0.0,
                in_friction_cones: false,
                opening: 0.0,
                contacts,
                normal_angles,
            });
        };
        ts[s] = t;
        let n = object.face_normal(f);
        let squeeze = -pad.y * sign;
        let cos_angle = (-n).dot(&squeeze);
        if cos_angle < cos_cone {
            in_cones = false;
        }
        // atan2 of sine and cosine: accurate near 0, where acos loses half the digits.
        normal_angles.push((-n).cross(&squeeze).norm().atan2(cos_angle));
        contacts.push(Contact { patch: patch_on(object, &pad, &regions.of_face, f), normal: -n, face: f });
    }
    let opening = ts[0] - ts[1];
    let in_range = opening >= gripper.opening_min && opening <= gripper.opening_max;
    let epsilon = if in_cones && in_range {
        quality::epsilon(&contacts, options.friction, options.pyramid_edges, &com, lambda)
    } else {
        0.0
    };
    Ok(GraspEvaluation { epsilon, in_friction_cones: in_cones, opening, contacts, normal_angles })
}

/// The gripper's axes and origin in the object frame, and its pad rectangle in pad-plane coordinates (x, z).
struct PadFrame {
    x: Vec3,
    y: Vec3,
    z: Vec3,
    o: Vec3,
    rect: [P2; 4],
}

impl PadFrame {
    fn new(object_T_gripper: &Pose, gripper: &Gripper) -> Self {
        let rot = object_T_gripper.rotation.to_rotation_matrix().into_inner();
        let (pw, ph) = (0.5 * gripper.pad_width, 0.5 * gripper.pad_height);
        Self {
            x: rot.column(0).into_owned(),
            y: rot.column(1).into_owned(),
            z: rot.column(2).into_owned(),
            o: object_T_gripper.translation.vector,
            rect: [[-pw, -ph], [pw, -ph], [pw, ph], [-pw, ph]],
        }
    }

    /// Pad-plane coordinates of an object-frame point.
    fn flat(&self, p: &Point3) -> P2 {
        let v = p.coords - self.o;
        [v.dot(&self.x), v.dot(&self.z)]
    }
}

/// The face the pad on the `sign` side presses (along −sign·y), with its parameter t along y: among the
/// contact regions facing the pad (n · sign y > 0) whose projection contains the pad centre and which lie on
/// that side of the origin (sign·t ≥ 0), the nearest one; the member face under the pad centre.
fn closing_face(object: &Polyhedron, regions: &Regions, pad: &PadFrame, sign: f64) -> Option<(usize, f64)> {
    let mut best: Option<(usize, f64)> = None;
    let (ox, oz) = (pad.o.dot(&pad.x), pad.o.dot(&pad.z));
    for (r, region) in regions.list.iter().enumerate() {
        let n = region.normal;
        if n.dot(&pad.y) * sign <= 1e-9 {
            continue;
        }
        let covers = region.polygons.iter().any(|(_, vertices)| {
            let mut poly: Vec<P2> = vertices
                .iter()
                .map(|&v| {
                    let p = object.vertices()[v].coords;
                    [p.dot(&pad.x) - ox, p.dot(&pad.z) - oz]
                })
                .collect();
            if plane::area(&poly) < 0.0 {
                poly.reverse();
            }
            geometry::polyhedron::point_in_polygon_2d([0.0, 0.0], &poly)
        });
        if !covers {
            continue;
        }
        let t = (region.offset - n.dot(&pad.o)) / n.dot(&pad.y);
        if sign * t >= -1e-9 && best.is_none_or(|(_, bt)| sign * t < sign * bt) {
            best = Some((r, t));
        }
    }
    best.map(|(r, t)| (regions.list[r].face_containing(object, &Point3::from(pad.o + pad.y * t)), t))
}

/// The patch: the pad footprint clipped to face `f`'s region (via its triangles), convex hull, lifted onto
/// the face along y.
fn patch_on(object: &Polyhedron, pad: &PadFrame, face_region: &[usize], f: usize) -> Vec<Point3> {
    let mut pts: Vec<P2> = Vec::new();
    for (tri, &tf) in object.triangles().iter().zip(object.triangle_faces()) {
        if face_region[tf] != face_region[f] {
            continue;
        }
        let mut t2: Vec<P2> = tri.iter().map(|&i| pad.flat(&object.vertices()[i])).collect();
        if plane::area(&t2) < 0.0 {
            t2.reverse();
        }
        pts.extend(plane::clip_convex(&pad.rect, &t2));
    }
    let (n, d) = (object.face_normal(f), object.face_offset(f));
    plane::convex_hull(&pts)
        .iter()
        .map(|&q| {
            let p = pad.o + pad.x * q[0] + pad.z * q[1];
            Point3::from(p + pad.y * ((d - n.dot(&p)) / n.dot(&pad.y)))
        })
        .collect()
}

/// The quality of a grasp at a given pose ([`evaluate_grasp`]).
#[derive(Debug, Clone, PartialEq)]
pub struct GraspEvaluation {
    /// Ferrari–Canny ε; 0 when the contacts leave the friction cones or the grasp is not force closure.
    pub epsilon: f64,
    /// Whether the squeeze direction lies inside both contacts' friction cones.
    pub in_friction_cones: bool,
    /// Distance between the contacted faces along the closing axis at the gripper's origin, metres.
    pub opening: f64,
    /// The contacts found (up to 2): `contacts[0]` under the +y pad, `contacts[1]` under the −y pad.
    pub contacts: Vec<Contact>,
    /// For each contact found, the angle between the face's inward normal and the pad's squeeze direction
    /// (∓y), radians; inside the friction cone when at most atan μ.
    pub normal_angles: Vec<f64>,
}

//! Off-line grasp planning for a parallel-jaw gripper on polyhedral objects.
//!
//! [`plan_grasps`] returns grasps `D = object_T_gripper` (gripper frame at the grasp, in the object frame),
//! best first. The method (design brief, section 6; details in `docs/planning.md`):
//! 1. **Face pairs** `(f₁, f₂)` with outward normals within the friction cone, `angle(n₁, −n₂) ≤ atan μ`; the
//!    closing axis is `y = (n₁ − n₂)/‖n₁ − n₂‖` and the faces, projected along y on the grasp plane, must
//!    overlap by at least one pad area.
//! 2. **Samples**: contact centres on a grid over the overlap, and approach angles ψ about y. Each pad's
//!    footprint must lie inside both projected faces (the overlap eroded by the pad), the faces must be flush
//!    with the pads within the pad compliance, and the separation within the jaw range.
//! 3. **Filters**: no collision of fingers and palm with the object (parry3d) or the table, along the approach
//!    and the closing; then, lazily in ranking order, an optional reachability predicate, an optional
//!    mark-visibility test at the grasp and the pre-grasp ([`CameraView`]) and an optional arm ([`ArmView`]:
//!    inverse kinematics of the pre-grasp and the grasp within joint limits, away from singularities, the
//!    joints above the table; the solutions are returned in [`Grasp::joints`]).
//! 4. **Quality**: the Ferrari–Canny ε with patch contacts and friction pyramids on an exact 6-D hull, plus
//!    secondary criteria (margin, distance of the centre of mass to the grasp axis, approach tilt).
//!
//! After servoing, [`check_reached_grasp`] tells whether the grasp still holds at the pose actually reached.

pub mod collision;
pub mod gripper;
pub mod hull;
pub mod plane;
pub mod quality;
pub mod reach;
pub mod reached;

pub use collision::Table;
pub use gripper::{Gripper, GripperBox, GripperError};
pub use quality::Contact;
pub use reach::{ArmJoints, ArmView};
pub use reached::{ReachedGrasp, check_reached_grasp};

use collision::{ObjectCollider, box_clearance};
use geometry::polyhedron::{Polyhedron, plane_basis};
use geometry::{Intrinsics, Mat3, Point3, Pose, Vec3};
use plane::P2;
use std::collections::BTreeMap;

/// Why planning cannot start.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    /// An option has an impossible value.
    #[error("plan option `{field}`: {what}")]
    InvalidOptions {
        /// The option's name.
        field: &'static str,
        /// What is wrong.
        what: String,
    },
    /// The gripper description is inconsistent.
    #[error(transparent)]
    Gripper(#[from] GripperError),
    /// No table was given and no face of the object can rest on one (no face plane supports the solid).
    #[error("no face of the object can rest on a table; give the table plane explicitly")]
    NoRestingFace,
}

/// The fixed camera for the mark-visibility filter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraView {
    /// Pinhole intrinsics and image size.
    pub intrinsics: Intrinsics,
    /// The object's pose in the camera frame.
    pub camera_T_object: Pose,
    /// Smallest distance between two marks' images, pixels.
    pub min_mark_separation: f64,
    /// Smallest distance of a mark's image to the image border, pixels.
    pub border_margin: f64,
}

impl CameraView {
    /// The view of a camera placed at `base_T_camera` in the arm's base frame, the object at `base_T_object`.
    pub fn from_base(
        intrinsics: Intrinsics,
        base_T_camera: &Pose,
        base_T_object: &Pose,
        min_mark_separation: f64,
        border_margin: f64,
    ) -> Self {
        Self {
            intrinsics,
            camera_T_object: base_T_camera.inverse() * base_T_object,
            min_mark_separation,
            border_margin,
        }
    }
}

/// Weights of the score `w_ε ε + w_m min(1, margin/half pad) − w_c d(COM, axis)/λ − w_t tilt/π`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Weights {
    /// Weight of the Ferrari–Canny ε.
    pub epsilon: f64,
    /// Weight of the positioning margin (how far the pads can slide and stay on the faces).
    pub margin: f64,
    /// Weight of the centre of mass's distance to the grasp axis (divided by λ).
    pub com_distance: f64,
    /// Weight of the approach tilt from straight down (radians divided by π).
    pub approach_tilt: f64,
}

impl Default for Weights {
    fn default() -> Self {
        Self { epsilon: 1.0, margin: 0.05, com_distance: 0.2, approach_tilt: 0.05 }
    }
}

/// A reachability test of a grasp pose `object_T_gripper` (e.g. inverse kinematics within joint limits).
pub type Reachability<'a> = &'a dyn Fn(&Pose) -> bool;

/// Planner settings (lengths in metres, angles in radians).
#[derive(Clone)]
pub struct PlanOptions<'a> {
    /// Coulomb friction coefficient μ at the pads.
    pub friction: f64,
    /// Edges of each friction pyramid.
    pub pyramid_edges: usize,
    /// Approach angles ψ sampled about the grasp axis, evenly over a full turn.
    pub approach_angles: usize,
    /// Spacing of the contact-centre grid on the overlap.
    pub centre_spacing: f64,
    /// Largest number of contact centres per face pair (the spacing grows to respect it).
    pub max_centres_per_pair: usize,
    /// How many times a face pair without any candidate is sampled again on a grid twice as fine (with four
    /// times `max_centres_per_pair`).
    pub refinements: usize,
    /// Distance travelled along the approach before the grasp pose (collision-checked).
    pub standoff: f64,
    /// Clearance between each open pad and its face before closing.
    pub approach_clearance: f64,
    /// Smallest height of any gripper part above the table.
    pub table_margin: f64,
    /// Smallest distance between the object and any gripper part other than the pads (collision boxes are grown
    /// by it), so that touching contacts are rejected whatever the rounding.
    pub object_clearance: f64,
    /// The table (object frame); `None`: the object rests on [`Polyhedron::lowest_face`].
    pub table: Option<Table>,
    /// The fixed camera for the mark-visibility filter; `None` skips the filter.
    pub camera: Option<CameraView>,
    /// A custom reachability predicate on `object_T_gripper`, applied before the other filters; `None`: none.
    pub reachable: Option<Reachability<'a>>,
    /// The arm for the reachability filter (inverse kinematics of the pre-grasp, backed off by `standoff`, and
    /// of the grasp, within joint limits, away from singularities); `None` skips the filter.
    pub arm: Option<ArmView>,
    /// How many feasible candidates (best by the secondary criteria) get an ε evaluation.
    pub max_epsilon_evaluations: usize,
    /// How many grasps to return.
    pub max_grasps: usize,
    /// Score weights.
    pub weights: Weights,
}

impl Default for PlanOptions<'_> {
    fn default() -> Self {
        Self {
            friction: 0.5,
            pyramid_edges: 8,
            approach_angles: 12,
            centre_spacing: 0.005,
            max_centres_per_pair: 16,
            refinements: 2,
            standoff: 0.1,
            approach_clearance: 0.01,
            table_margin: 0.002,
            object_clearance: 0.0005,
            table: None,
            camera: None,
            reachable: None,
            arm: None,
            max_epsilon_evaluations: 10,
            max_grasps: 10,
            weights: Weights::default(),
        }
    }
}

impl PlanOptions<'_> {
    fn validate(&self) -> Result<(), PlanError> {
        let bad =
            |field: &'static str, what: &str| Err(PlanError::InvalidOptions { field, what: what.into() });
        if !(self.friction.is_finite() && self.friction > 0.0) {
            return bad("friction", "must be a positive finite number");
        }
        if self.pyramid_edges < 3 {
            return bad("pyramid_edges", "must be at least 3");
        }
        if self.refinements > 4 {
            return bad("refinements", "at most 4 (each multiplies the centres by 4)");
        }
        if self.approach_angles == 0 || self.max_centres_per_pair == 0 || self.max_grasps == 0 {
            return bad("approach_angles", "sample counts must be positive");
        }
        for (f, v) in [
            ("centre_spacing", self.centre_spacing),
            ("standoff", self.standoff),
            ("approach_clearance", self.approach_clearance),
            ("table_margin", self.table_margin),
            ("object_clearance", self.object_clearance),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(f, "must be a finite length >= 0");
            }
        }
        if self.centre_spacing <= 0.0 {
            return bad("centre_spacing", "must be positive");
        }
        if let Some(t) = &self.table
            && !((t.normal.norm() - 1.0).abs() < 1e-9 && t.offset.is_finite())
        {
            return bad("table", "the normal must be a unit vector and the offset finite");
        }
        if let Some(a) = &self.arm {
            a.validate().map_err(|what| PlanError::InvalidOptions { field: "arm", what: what.into() })?;
        }
        if let Some(c) = &self.camera {
            c.intrinsics.validate().map_err(|e| PlanError::InvalidOptions {
                field: "camera",
                what: format!("intrinsics: {e}"),
            })?;
            if !(c.min_mark_separation.is_finite() && c.border_margin.is_finite()) {
                return bad("camera", "the mark separation and border margin must be finite");
            }
        }
        Ok(())
    }
}

/// One planned grasp.
#[derive(Debug, Clone, PartialEq)]
pub struct Grasp {
    /// The gripper frame at the grasp, in the object frame (`D` of the paper).
    pub object_T_gripper: Pose,
    /// Ferrari–Canny ε (dimensionless: unit total normal force, torques divided by λ).
    pub epsilon: f64,
    /// The score (weights in [`Weights`]); 0 when the contacts leave the friction cones.
    pub score: f64,
    /// Distance between the pad surfaces at the grasp, metres.
    pub opening: f64,
    /// The two contacts (patches on the +y and −y faces).
    pub contacts: [Contact; 2],
    /// How far the pads can slide in the grasp plane and stay on their faces, metres.
    pub margin: f64,
    /// Distance from the centre of mass to the grasp axis, metres.
    pub com_distance: f64,
    /// Angle between the approach (gripper +z) and straight down onto the table, radians.
    pub approach_tilt: f64,
    /// The arm's joint solutions at the pre-grasp and the grasp, when an arm was given.
    pub joints: Option<ArmJoints>,
}

/// The planner's result.
#[derive(Debug, Clone, PartialEq)]
pub struct GraspPlan {
    /// Feasible grasps, best score first (empty when none is feasible).
    pub grasps: Vec<Grasp>,
    /// Why candidates were dropped: reason → count (face pairs for pair-level reasons, samples otherwise).
    pub rejected: BTreeMap<&'static str, usize>,
    /// Filters that were not applied and why.
    pub skipped_filters: Vec<String>,
    /// Number of (centre, angle) samples examined.
    pub samples: usize,
    /// Number of ε evaluations made (hull computations; samples with identical patches share one).
    pub epsilon_evaluations: usize,
    /// Candidates that passed the geometric tests but were not put through the caller's filters and ε because
    /// enough better ones had been found (0 when no grasp is returned: then every candidate was examined).
    pub unexamined: usize,
    /// The table used (object frame).
    pub table: Table,
}

/// A face pair prepared for sampling: projected polygons in the grasp plane.
struct PairFrame {
    f: [usize; 2],
    n: [Vec3; 2],
    d: [f64; 2],
    y: Vec3,
    e1: Vec3,
    e2: Vec3,
}

impl PairFrame {
    fn lift(&self, q: P2) -> Vec3 {
        self.e1 * q[0] + self.e2 * q[1]
    }
    /// Parameter t along y where the line `lift(q) + t y` meets face k's plane.
    fn t_on(&self, k: usize, q: P2) -> f64 {
        (self.d[k] - self.n[k].dot(&self.lift(q))) / self.n[k].dot(&self.y)
    }
}

fn project(points: &[Point3], e1: &Vec3, e2: &Vec3) -> Vec<P2> {
    points.iter().map(|p| [p.coords.dot(e1), p.coords.dot(e2)]).collect()
}

/// The table under the object's lowest face.
pub fn resting_table(object: &Polyhedron) -> Result<Table, PlanError> {
    let f = object.lowest_face().ok_or(PlanError::NoRestingFace)?;
    Ok(Table { normal: -object.face_normal(f), offset: -object.face_offset(f) })
}

/// The grasp pose of a pair frame, a contact centre `c` and approach angle ψ.
fn rotation_of(pf: &PairFrame, psi: f64) -> (Mat3, P2, P2) {
    let (s, c) = psi.sin_cos();
    let z = pf.e1 * c + pf.e2 * s;
    let x = pf.y.cross(&z);
    // In grasp-plane coordinates (e1, e2): z → (c, s), x → (−s, c).
    (Mat3::from_columns(&[x, pf.y, z]), [-s, c], [c, s])
}

struct Candidate {
    grasp: Grasp,
    pre_score: f64,
}

/// A maximal set of edge-connected coplanar faces (a triangulated OBJ's side), treated as one contact surface.
struct Region {
    faces: Vec<usize>,
    normal: Vec3,
    offset: f64,
    /// Directed boundary edges (vertex indices) of the region.
    boundary: Vec<[usize; 2]>,
    /// Triangles of the member faces.
    tris: Vec<[usize; 3]>,
}

/// Groups faces into coplanar regions (same plane within 1e-9 in normal and 1e-9 m in offset).
fn coplanar_regions(object: &Polyhedron) -> (Vec<Region>, Vec<usize>) {
    let nf = object.faces().len();
    let mut parent: Vec<usize> = (0..nf).collect();
    fn find(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    let mut edge_face: std::collections::HashMap<(usize, usize), usize> = std::collections::HashMap::new();
    for (f, face) in object.faces().iter().enumerate() {
        for k in 0..face.len() {
            edge_face.insert((face[k], face[(k + 1) % face.len()]), f);
        }
    }
    let coplanar = |a: usize, b: usize| {
        object.face_normal(a).dot(&object.face_normal(b)) > 1.0 - 1e-9
            && (object.face_offset(a) - object.face_offset(b)).abs() < 1e-9
    };
    for (&(a, b), &f) in &edge_face {
        if let Some(&g) = edge_face.get(&(b, a))
            && coplanar(f, g)
        {
            let (rf, rg) = (find(&mut parent, f), find(&mut parent, g));
            parent[rf] = rg;
        }
    }
    let mut index = vec![usize::MAX; nf];
    let mut regions: Vec<Region> = Vec::new();
    let mut face_region = vec![0; nf];
    for f in 0..nf {
        let r = find(&mut parent, f);
        if index[r] == usize::MAX {
            index[r] = regions.len();
            regions.push(Region {
                faces: Vec::new(),
                normal: object.face_normal(f),
                offset: object.face_offset(f),
                boundary: Vec::new(),
                tris: Vec::new(),
            });
        }
        regions[index[r]].faces.push(f);
        face_region[f] = index[r];
    }
    for (f, face) in object.faces().iter().enumerate() {
        let r = face_region[f];
        for k in 0..face.len() {
            let (a, b) = (face[k], face[(k + 1) % face.len()]);
            let inner = edge_face.get(&(b, a)).is_some_and(|&g| face_region[g] == r);
            if !inner {
                regions[r].boundary.push([a, b]);
            }
        }
    }
    for (t, &f) in object.triangles().iter().zip(object.triangle_faces()) {
        regions[face_region[f]].tris.push(*t);
    }
    (regions, face_region)
}

/// Plans grasps of `object` (object frame) with `gripper`; see the crate documentation for the method.
pub fn plan_grasps(
    object: &Polyhedron,
    gripper: &Gripper,
    options: &PlanOptions,
) -> Result<GraspPlan, PlanError> {
    options.validate()?;
    gripper.validate()?;
    let table = match options.table {
        Some(t) => t,
        None => resting_table(object)?,
    };
    let mut rejected: BTreeMap<&'static str, usize> = BTreeMap::new();
    let mut reject = |r: &'static str| *rejected.entry(r).or_insert(0) += 1;
    let mut skipped = Vec::new();
    if options.reachable.is_none() && options.arm.is_none() {
        skipped.push("reachability: no arm model given (needs a scenario)".to_string());
    }
    if options.camera.is_none() {
        skipped.push("mark visibility: no camera given (needs a scenario)".to_string());
    }
    let collider = ObjectCollider::new(object);
    let com = object.centre_of_mass();
    let lambda = object.max_distance_from(&com);
    let cos_cone = options.friction.atan().cos();
    let (pw, ph) = (0.5 * gripper.pad_width, 0.5 * gripper.pad_height);
    let pad_area = gripper.pad_width * gripper.pad_height;
    let min_clear = 0.001_f64.min(options.approach_clearance);
    let w = options.weights;
    // Both finger assignments matter only when the gripper's asymmetry (its marks) or the arm is checked.
    let ordered = options.camera.is_some() || options.reachable.is_some() || options.arm.is_some();
    let (regions, _) = coplanar_regions(object);
    let nr = regions.len();
    let mut candidates: Vec<Candidate> = Vec::new();
    let mut samples = 0usize;
    // When no candidate at all is found, the whole object is sampled again on a grid twice as fine (four times
    // as many centres), up to `refinements` times: narrow faces get a chance without slowing the other objects.
    for level in 0..=options.refinements {
        for r1 in 0..nr {
            for r2 in 0..nr {
                if r1 == r2 || (!ordered && r2 < r1) {
                    continue;
                }
                let (n1, n2) = (regions[r1].normal, regions[r2].normal);
                if n1.dot(&-n2) < cos_cone {
                    if level == 0 && r2 > r1 {
                        reject("friction_cone");
                    }
                    continue;
                }
                let y = (n1 - n2).normalize();
                let (e1, e2) = plane_basis(&y);
                let proj = |v: usize| {
                    let p = object.vertices()[v].coords;
                    [p.dot(&e1), p.dot(&e2)]
                };
                // Member polygons, counter-clockwise after projection, and boundary segments of both regions.
                let members = [r1, r2].map(|r| {
                    regions[r]
                        .faces
                        .iter()
                        .map(|&f| {
                            let mut poly: Vec<P2> = object.faces()[f].iter().map(|&v| proj(v)).collect();
                            if plane::area(&poly) < 0.0 {
                                poly.reverse();
                            }
                            (f, poly)
                        })
                        .collect::<Vec<_>>()
                });
                let boundary = [r1, r2].map(|r| {
                    regions[r].boundary.iter().map(|e| (proj(e[0]), proj(e[1]))).collect::<Vec<_>>()
                });
                let pf = PairFrame {
                    f: [regions[r1].faces[0], regions[r2].faces[0]],
                    n: [n1, n2],
                    d: [regions[r1].offset, regions[r2].offset],
                    y,
                    e1,
                    e2,
                };
                // Overlap of the projected regions: direct clipping of two convex faces, else triangle by triangle.
                let single_convex = |k: usize| members[k].len() == 1 && plane::is_convex(&members[k][0].1);
                let pieces: Vec<Vec<P2>> = if single_convex(0) && single_convex(1) {
                    let c = plane::clip_convex(&members[0][0].1, &members[1][0].1);
                    if c.len() >= 3 { vec![c] } else { vec![] }
                } else {
                    let tri2d = |r: usize| -> Vec<Vec<P2>> {
                        regions[r]
                            .tris
                            .iter()
                            .map(|t| {
                                let mut tri = vec![proj(t[0]), proj(t[1]), proj(t[2])];
                                if plane::area(&tri) < 0.0 {
                                    tri.reverse();
                                }
                                tri
                            })
                            .collect()
                    };
                    let (t1, t2) = (tri2d(r1), tri2d(r2));
                    let mut out = Vec::new();
                    for a in &t1 {
                        for b in &t2 {
                            let c = plane::clip_convex(a, b);
                            if c.len() >= 3 && plane::area(&c) > 0.0 {
                                out.push(c);
                            }
                        }
                    }
                    out
                };
                let overlap: f64 = pieces.iter().map(|p| plane::area(p)).sum();
                if overlap < pad_area {
                    if level == 0 {
                        reject("overlap_too_small");
                    }
                    continue;
                }
                // Contact centres: a grid over the overlap, its centroid and the centre of mass's projection.
                let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
                let (mut gx, mut gy) = (0.0, 0.0);
                for p in &pieces {
                    let (a, g) = (plane::area(p), plane::centroid(p));
                    gx += a * g[0];
                    gy += a * g[1];
                    for q in p {
                        for i in 0..2 {
                            lo[i] = lo[i].min(q[i]);
                            hi[i] = hi[i].max(q[i]);
                        }
                    }
                }
                let inside_overlap =
                    |q: P2| pieces.iter().any(|p| geometry::polyhedron::point_in_polygon_2d(q, p));
                {
                    let mut centres: Vec<P2> = Vec::new();
                    let com2 = [com.coords.dot(&e1), com.coords.dot(&e2)];
                    for q in [com2, [gx / overlap, gy / overlap]] {
                        if level == 0 && inside_overlap(q) {
                            centres.push(q);
                        }
                    }
                    let scale = (1usize << level) as f64;
                    let cap = options.max_centres_per_pair << (2 * level);
                    let spacing = (options.centre_spacing / scale).max((overlap / cap as f64).sqrt());
                    let (nx, ny) = (
                        ((hi[0] - lo[0]) / spacing).floor() as usize,
                        ((hi[1] - lo[1]) / spacing).floor() as usize,
                    );
                    let (ox, oy) = (
                        0.5 * (hi[0] - lo[0] - nx as f64 * spacing),
                        0.5 * (hi[1] - lo[1] - ny as f64 * spacing),
                    );
                    for i in 0..=nx {
                        for j in 0..=ny {
                            let q = [lo[0] + ox + i as f64 * spacing, lo[1] + oy + j as f64 * spacing];
                            if centres.len() < cap + 2 && inside_overlap(q) {
                                centres.push(q);
                            }
                        }
                    }
                    for &c in &centres {
                        for k in 0..options.approach_angles {
                            samples += 1;
                            let psi = std::f64::consts::TAU * k as f64 / options.approach_angles as f64;
                            let (rot, x2, z2) = rotation_of(&pf, psi);
                            let rect: [P2; 4] =
                                [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)].map(|(a, b)| {
                                    [
                                        c[0] + a * pw * x2[0] + b * ph * z2[0],
                                        c[1] + a * pw * x2[1] + b * ph * z2[1],
                                    ]
                                });
                            let m1 = plane::region_margin(
                                &rect,
                                members[0].iter().map(|m| &m.1[..]),
                                &boundary[0],
                            );
                            let m2 = plane::region_margin(
                                &rect,
                                members[1].iter().map(|m| &m.1[..]),
                                &boundary[1],
                            );
                            let (Some(m1), Some(m2)) = (m1, m2) else {
                                reject("pad_off_face");
                                continue;
                            };
                            let seps: [f64; 4] = rect.map(|q| pf.t_on(0, q) - pf.t_on(1, q));
                            let (smin, smax) = seps
                                .iter()
                                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &s| (a.min(s), b.max(s)));
                            if smin <= 0.0 {
                                reject("faces_not_opposed");
                                continue;
                            }
                            if smax - smin > 2.0 * gripper.pad_compliance + 1e-12 {
                                reject("pad_not_flush");
                                continue;
                            }
                            let opening = pf.t_on(0, c) - pf.t_on(1, c);
                            if smin < gripper.opening_min || smax > gripper.opening_max - 2.0 * min_clear {
                                reject("jaw_range");
                                continue;
                            }
                            let mid = 0.5 * (pf.t_on(0, c) + pf.t_on(1, c));
                            let origin = pf.lift(c) + pf.y * mid;
                            let pose = geometry::se3::pose_from_parts(&rot, &origin);
                            // Collisions: closing and approach sweeps against the object, every box against the table.
                            let pregrasp = (smax + 2.0 * options.approach_clearance).min(gripper.opening_max);
                            let boxes = gripper.swept_boxes(
                                opening,
                                pregrasp,
                                options.standoff,
                                options.object_clearance,
                            );
                            if boxes.iter().any(|b| box_clearance(&table, &pose, b) < options.table_margin) {
                                reject("collision_table");
                                continue;
                            }
                            if boxes.iter().any(|b| collider.box_hits(&pose, b)) {
                                reject("collision_object");
                                continue;
                            }
                            let contacts = [0usize, 1].map(|s| Contact {
                                patch: rect
                                    .iter()
                                    .map(|&q| Point3::from(pf.lift(q) + pf.y * pf.t_on(s, q)))
                                    .collect(),
                                normal: -pf.n[s],
                                // The member face under the pad centre.
                                face: members[s]
                                    .iter()
                                    .find(|m| geometry::polyhedron::point_in_polygon_2d(c, &m.1))
                                    .map_or(pf.f[s], |m| m.0),
                            });
                            let com_distance = (com.coords - origin).cross(&pf.y).norm();
                            let approach = rot.column(2).into_owned();
                            let approach_tilt = approach.dot(&-table.normal).clamp(-1.0, 1.0).acos();
                            let margin = m1.min(m2);
                            let pre_score = w.margin * (margin / pw.min(ph)).min(1.0)
                                - w.com_distance * com_distance / lambda
                                - w.approach_tilt * approach_tilt / std::f64::consts::PI;
                            candidates.push(Candidate {
                                grasp: Grasp {
                                    object_T_gripper: pose,
                                    epsilon: 0.0,
                                    score: 0.0,
                                    opening,
                                    contacts,
                                    margin,
                                    com_distance,
                                    approach_tilt,
                                    joints: None,
                                },
                                pre_score,
                            });
                        }
                    }
                }
            }
        }
        if !candidates.is_empty() {
            break;
        }
    }
    // ε for the best candidates by the secondary criteria, the best of each face pair first (diversity),
    // then the next best overall. The caller's filters (predicate, camera, arm) are applied lazily in that
    // order, so that the costly inverse kinematics runs only on candidates that could be returned.
    candidates.sort_by(|a, b| b.pre_score.total_cmp(&a.pre_score));
    let wanted = options.max_epsilon_evaluations.max(options.max_grasps);
    let passes = |g: &mut Grasp, reject: &mut dyn FnMut(&'static str)| -> bool {
        if let Some(reach) = options.reachable
            && !reach(&g.object_T_gripper)
        {
            reject("unreachable");
            return false;
        }
        if let Some(cam) = &options.camera {
            let pre = g.object_T_gripper * Pose::translation(0.0, 0.0, -options.standoff);
            if !marks_visible(gripper, &g.object_T_gripper, cam, &collider)
                || !marks_visible(gripper, &pre, cam, &collider)
            {
                reject("marks_not_visible");
                return false;
            }
        }
        if let Some(arm) = &options.arm {
            match arm.solve(&g.object_T_gripper, options.standoff) {
                Ok(j) => g.joints = Some(j),
                Err(reach::Unreachable::NearSingular) => {
                    reject("near_singular");
                    return false;
                }
                Err(reach::Unreachable::JointBelowTable) => {
                    reject("arm_below_table");
                    return false;
                }
                Err(_) => {
                    reject("unreachable");
                    return false;
                }
            }
        }
        true
    };
    let mut examined = vec![false; candidates.len()];
    let mut selected: Vec<Candidate> = Vec::new();
    let mut seen_pairs = std::collections::BTreeSet::new();
    let pair_key = |g: &Grasp| {
        let mut key = [g.contacts[0].face, g.contacts[1].face];
        key.sort_unstable();
        key
    };
    // Pass 1: the best passing candidate of each face pair; pass 2: the best of the rest.
    for pass in 0..2 {
        for (i, cand) in candidates.iter_mut().enumerate() {
            if selected.len() >= wanted {
                break;
            }
            if examined[i] || (pass == 0 && seen_pairs.contains(&pair_key(&cand.grasp))) {
                continue;
            }
            examined[i] = true;
            if passes(&mut cand.grasp, &mut reject) {
                seen_pairs.insert(pair_key(&cand.grasp));
                selected.push(Candidate { grasp: cand.grasp.clone(), pre_score: cand.pre_score });
            }
        }
    }
    let unexamined = examined.iter().filter(|e| !**e).count();
    let mut grasps = Vec::new();
    let mut evaluations = 0;
    // Samples whose patches have the same corner sets (ψ and ψ + π; ψ + π/2 for square pads) share their
    // wrench set and hence ε: computed once (corners rounded to 1 nm).
    let mut cache: Vec<(Vec<i64>, f64)> = Vec::new();
    for cand in selected {
        let mut g = cand.grasp;
        let mut key: Vec<i64> = Vec::with_capacity(24);
        for c in &g.contacts {
            let mut corners: Vec<[i64; 3]> =
                c.patch.iter().map(|p| [p.x, p.y, p.z].map(|v| (v * 1e9).round() as i64)).collect();
            corners.sort_unstable();
            key.extend(corners.iter().flatten());
        }
        g.epsilon = match cache.iter().find(|(k, _)| *k == key) {
            Some(&(_, e)) => e,
            None => {
                evaluations += 1;
                let e = quality::epsilon(&g.contacts, options.friction, options.pyramid_edges, &com, lambda);
                cache.push((key, e));
                e
            }
        };
        if g.epsilon <= 0.0 {
            reject("no_force_closure");
            continue;
        }
        g.score = w.epsilon * g.epsilon + cand.pre_score;
        grasps.push(g);
    }
    grasps.sort_by(|a, b| b.score.total_cmp(&a.score));
    grasps.truncate(options.max_grasps);
    Ok(GraspPlan {
        grasps,
        rejected,
        skipped_filters: skipped,
        samples,
        epsilon_evaluations: evaluations,
        unexamined,
        table,
    })
}

/// Whether all 4 marks are visible at grasp pose `object_T_gripper`: in front of the camera, inside the image
/// by the border margin, pairwise at least the minimum separation apart, and not hidden by the object.
pub fn marks_visible(
    gripper: &Gripper,
    object_T_gripper: &Pose,
    cam: &CameraView,
    collider: &ObjectCollider,
) -> bool {
    let object_T_camera = cam.camera_T_object.inverse();
    let eye = Point3::from(object_T_camera.translation.vector);
    let mut pixels = [geometry::Point2::origin(); 4];
    for (j, b) in gripper.mark_points().iter().enumerate() {
        let p_object = object_T_gripper * b;
        let Ok(px) = cam.intrinsics.project(&(cam.camera_T_object * p_object)) else {
            return false;
        };
        if !cam.intrinsics.contains(&px, cam.border_margin) || collider.segment_blocked(&eye, &p_object) {
            return false;
        }
        pixels[j] = px;
    }
    (0..4).all(|a| (a + 1..4).all(|b| (pixels[a] - pixels[b]).norm() >= cam.min_mark_separation))
}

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
    let rot = object_T_gripper.rotation.to_rotation_matrix().into_inner();
    let (x, y, z) = (rot.column(0).into_owned(), rot.column(1).into_owned(), rot.column(2).into_owned());
    let o = object_T_gripper.translation.vector;
    let (pw, ph) = (0.5 * gripper.pad_width, 0.5 * gripper.pad_height);
    let rect: [P2; 4] = [[-pw, -ph], [pw, -ph], [pw, ph], [-pw, ph]];
    let lift = |q: P2| o + x * q[0] + z * q[1];
    let cos_cone = options.friction.atan().cos();
    let (_, face_region) = coplanar_regions(object);
    let mut contacts = Vec::new();
    let mut normal_angles = Vec::new();
    let mut in_cones = true;
    let mut ts = [0.0; 2];
    for (s, sign) in [(0usize, 1.0), (1, -1.0)] {
        // The pad on the `sign` side presses along −sign·y on the face through which the closing axis leaves
        // the solid on that side: among faces facing the pad (n · sign y > 0) whose projection contains the pad
        // centre and which lie on that side of the origin (sign·t ≥ 0), the nearest one.
        let mut best: Option<(usize, f64)> = None;
        for f in 0..object.faces().len() {
            let n = object.face_normal(f);
            let ny = n.dot(&y) * sign;
            if ny <= 1e-9 {
                continue;
            }
            let poly = project(&object.face_points(f), &x, &z);
            let mut poly: Vec<P2> = poly.iter().map(|p| [p[0] - o.dot(&x), p[1] - o.dot(&z)]).collect();
            if plane::area(&poly) < 0.0 {
                poly.reverse();
            }
            if !geometry::polyhedron::point_in_polygon_2d([0.0, 0.0], &poly) {
                continue;
            }
            let t = (object.face_offset(f) - n.dot(&o)) / n.dot(&y);
            if sign * t < -1e-9 {
                continue;
            }
            if best.is_none_or(|(_, bt)| sign * t < sign * bt) {
                best = Some((f, t));
            }
        }
        let Some((f, t)) = best else {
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
        let squeeze = -y * sign;
        let cos_angle = (-n).dot(&squeeze);
        if cos_angle < cos_cone {
            in_cones = false;
        }
        // atan2 of sine and cosine: accurate near 0, where acos loses half the digits.
        normal_angles.push((-n).cross(&squeeze).norm().atan2(cos_angle));
        // Patch: the pad footprint clipped to the face (via its triangles), convex hull, lifted onto the face.
        let mut pts: Vec<P2> = Vec::new();
        for (tri, &tf) in object.triangles().iter().zip(object.triangle_faces()) {
            if face_region[tf] != face_region[f] {
                continue;
            }
            let mut t2: Vec<P2> = tri
                .iter()
                .map(|&i| {
                    let v = object.vertices()[i].coords - o;
                    [v.dot(&x), v.dot(&z)]
                })
                .collect();
            if plane::area(&t2) < 0.0 {
                t2.reverse();
            }
            pts.extend(plane::clip_convex(&rect, &t2));
        }
        let hull = plane::convex_hull(&pts);
        let d = object.face_offset(f);
        let patch = hull
            .iter()
            .map(|&q| {
                let p = lift(q);
                Point3::from(p + y * ((d - n.dot(&p)) / n.dot(&y)))
            })
            .collect();
        contacts.push(Contact { patch, normal: -n, face: f });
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

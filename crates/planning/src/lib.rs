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
//!    and the closing; then an optional reachability predicate and an optional mark-visibility test.
//! 4. **Quality**: the Ferrari–Canny ε with patch contacts and friction pyramids on an exact 6-D hull, plus
//!    secondary criteria (margin, distance of the centre of mass to the grasp axis, approach tilt).

pub mod collision;
pub mod gripper;
pub mod hull;
pub mod plane;
pub mod quality;

pub use collision::Table;
pub use gripper::{Gripper, GripperBox, GripperError};
pub use quality::Contact;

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
    /// Distance travelled along the approach before the grasp pose (collision-checked).
    pub standoff: f64,
    /// Clearance between each open pad and its face before closing.
    pub approach_clearance: f64,
    /// Smallest height of any gripper part above the table.
    pub table_margin: f64,
    /// The table (object frame); `None`: the object rests on [`Polyhedron::lowest_face`].
    pub table: Option<Table>,
    /// The fixed camera for the mark-visibility filter; `None` skips the filter.
    pub camera: Option<CameraView>,
    /// Reachability of a grasp pose by the arm; `None` skips the filter.
    pub reachable: Option<Reachability<'a>>,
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
            standoff: 0.1,
            approach_clearance: 0.01,
            table_margin: 0.002,
            table: None,
            camera: None,
            reachable: None,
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
        if self.approach_angles == 0 || self.max_centres_per_pair == 0 || self.max_grasps == 0 {
            return bad("approach_angles", "sample counts must be positive");
        }
        for (f, v) in [
            ("centre_spacing", self.centre_spacing),
            ("standoff", self.standoff),
            ("approach_clearance", self.approach_clearance),
            ("table_margin", self.table_margin),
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
    /// Number of ε evaluations made.
    pub epsilon_evaluations: usize,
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
    poly: [Vec<P2>; 2],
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
    if options.reachable.is_none() {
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
    let ordered = options.camera.is_some() || options.reachable.is_some();
    let nf = object.faces().len();
    let face_pts: Vec<Vec<Point3>> = (0..nf).map(|f| object.face_points(f)).collect();
    let mut face_tris: Vec<Vec<[usize; 3]>> = vec![Vec::new(); nf];
    for (t, &f) in object.triangles().iter().zip(object.triangle_faces()) {
        face_tris[f].push(*t);
    }
    let mut candidates: Vec<Candidate> = Vec::new();
    let mut samples = 0usize;
    for f1 in 0..nf {
        for f2 in 0..nf {
            if f1 == f2 || (!ordered && f2 < f1) {
                continue;
            }
            let (n1, n2) = (object.face_normal(f1), object.face_normal(f2));
            if n1.dot(&-n2) < cos_cone {
                if f2 > f1 {
                    reject("friction_cone");
                }
                continue;
            }
            let y = (n1 - n2).normalize();
            let (e1, e2) = plane_basis(&y);
            // f1's normal is along +y: counter-clockwise after projection; f2's is reversed.
            let p1 = project(&face_pts[f1], &e1, &e2);
            let mut p2 = project(&face_pts[f2], &e1, &e2);
            p2.reverse();
            let pf = PairFrame {
                f: [f1, f2],
                n: [n1, n2],
                d: [object.face_offset(f1), object.face_offset(f2)],
                y,
                e1,
                e2,
                poly: [p1, p2],
            };
            // Overlap of the projected faces: clip triangles of one by triangles of the other.
            let tri2d = |f: usize| -> Vec<Vec<P2>> {
                face_tris[f]
                    .iter()
                    .map(|t| {
                        let mut tri = project(
                            &[object.vertices()[t[0]], object.vertices()[t[1]], object.vertices()[t[2]]],
                            &e1,
                            &e2,
                        );
                        if plane::area(&tri) < 0.0 {
                            tri.reverse();
                        }
                        tri
                    })
                    .collect()
            };
            let pieces: Vec<Vec<P2>> = if plane::is_convex(&pf.poly[0]) && plane::is_convex(&pf.poly[1]) {
                let c = plane::clip_convex(&pf.poly[0], &pf.poly[1]);
                if c.len() >= 3 { vec![c] } else { vec![] }
            } else {
                let (t1, t2) = (tri2d(f1), tri2d(f2));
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
                reject("overlap_too_small");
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
            let mut centres: Vec<P2> = Vec::new();
            let com2 = [com.coords.dot(&e1), com.coords.dot(&e2)];
            for q in [com2, [gx / overlap, gy / overlap]] {
                if inside_overlap(q) {
                    centres.push(q);
                }
            }
            let spacing = options.centre_spacing.max((overlap / options.max_centres_per_pair as f64).sqrt());
            let (nx, ny) =
                (((hi[0] - lo[0]) / spacing).floor() as usize, ((hi[1] - lo[1]) / spacing).floor() as usize);
            let (ox, oy) =
                (0.5 * (hi[0] - lo[0] - nx as f64 * spacing), 0.5 * (hi[1] - lo[1] - ny as f64 * spacing));
            for i in 0..=nx {
                for j in 0..=ny {
                    let q = [lo[0] + ox + i as f64 * spacing, lo[1] + oy + j as f64 * spacing];
                    if centres.len() < options.max_centres_per_pair + 2 && inside_overlap(q) {
                        centres.push(q);
                    }
                }
            }
            for &c in &centres {
                for k in 0..options.approach_angles {
                    samples += 1;
                    let psi = std::f64::consts::TAU * k as f64 / options.approach_angles as f64;
                    let (rot, x2, z2) = rotation_of(&pf, psi);
                    let rect: [P2; 4] = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)].map(|(a, b)| {
                        [c[0] + a * pw * x2[0] + b * ph * z2[0], c[1] + a * pw * x2[1] + b * ph * z2[1]]
                    });
                    let m1 = plane::containment_margin(&rect, &pf.poly[0]);
                    let m2 = plane::containment_margin(&rect, &pf.poly[1]);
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
                    let boxes = gripper.swept_boxes(opening, pregrasp, options.standoff);
                    if boxes.iter().any(|b| box_clearance(&table, &pose, b) < options.table_margin) {
                        reject("collision_table");
                        continue;
                    }
                    if boxes.iter().any(|b| collider.box_hits(&pose, b)) {
                        reject("collision_object");
                        continue;
                    }
                    if let Some(reach) = options.reachable
                        && !reach(&pose)
                    {
                        reject("unreachable");
                        continue;
                    }
                    if let Some(cam) = &options.camera
                        && !marks_visible(gripper, &pose, cam, &collider)
                    {
                        reject("marks_not_visible");
                        continue;
                    }
                    let contacts = [0usize, 1].map(|s| Contact {
                        patch: rect
                            .iter()
                            .map(|&q| Point3::from(pf.lift(q) + pf.y * pf.t_on(s, q)))
                            .collect(),
                        normal: -pf.n[s],
                        face: pf.f[s],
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
                        },
                        pre_score,
                    });
                }
            }
        }
    }
    // ε for the best candidates by the secondary criteria, the best of each face pair first (diversity),
    // then the next best overall.
    candidates.sort_by(|a, b| b.pre_score.total_cmp(&a.pre_score));
    let mut seen_pairs = std::collections::BTreeSet::new();
    let (mut first, mut rest): (Vec<Candidate>, Vec<Candidate>) = (Vec::new(), Vec::new());
    for c in candidates {
        let mut key = [c.grasp.contacts[0].face, c.grasp.contacts[1].face];
        key.sort_unstable();
        if seen_pairs.insert(key) { first.push(c) } else { rest.push(c) }
    }
    first.extend(rest);
    let mut grasps = Vec::new();
    let mut evaluations = 0;
    for cand in first.into_iter().take(options.max_epsilon_evaluations.max(options.max_grasps)) {
        let mut g = cand.grasp;
        evaluations += 1;
        g.epsilon = quality::epsilon(&g.contacts, options.friction, options.pyramid_edges, &com, lambda);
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
    let mut contacts = Vec::new();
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
            return Ok(GraspEvaluation { epsilon: 0.0, in_friction_cones: false, opening: 0.0, contacts });
        };
        ts[s] = t;
        let n = object.face_normal(f);
        if (-n).dot(&(-y * sign)) < cos_cone {
            in_cones = false;
        }
        // Patch: the pad footprint clipped to the face (via its triangles), convex hull, lifted onto the face.
        let mut pts: Vec<P2> = Vec::new();
        for (tri, &tf) in object.triangles().iter().zip(object.triangle_faces()) {
            if tf != f {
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
    Ok(GraspEvaluation { epsilon, in_friction_cones: in_cones, opening, contacts })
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
    /// The contacts found (up to 2).
    pub contacts: Vec<Contact>,
}

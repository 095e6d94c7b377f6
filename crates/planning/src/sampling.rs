//! Sampling a face pair: contact centres on a grid over the overlap and approach angles ψ about the closing
//! axis. Each sample's pad footprint must lie inside both projected regions, the pads must be flush with the
//! faces within their compliance, the separation must be in the jaw range, and the swept gripper must miss
//! the table and the object; a passing sample becomes a [`Candidate`] with its secondary criteria.

use crate::collision::{ObjectCollider, Table, box_clearance};
use crate::grasp::{Candidate, Grasp};
use crate::gripper::Gripper;
use crate::options::PlanOptions;
use crate::pairing::{FacePair, PairFrame};
use crate::plane::{self, P2};
use crate::quality::Contact;
use crate::reject::Reject;
use geometry::{Mat3, Point3, Pose};

/// What every sample of one planning run needs.
pub(crate) struct Setting<'a> {
    /// The gripper.
    pub gripper: &'a Gripper,
    /// The options.
    pub options: &'a PlanOptions<'a>,
    /// The table (object frame).
    pub table: Table,
    /// The object's collision mesh.
    pub collider: &'a ObjectCollider,
    /// The object's centre of mass.
    pub com: Point3,
    /// The torque scale λ: the largest vertex distance from the centre of mass (m).
    pub lambda: f64,
}

/// The contact centres of a pair at refinement `level`: at level 0 the projections of the centre of mass and
/// of the overlap's centroid when inside the overlap, then a grid over the overlap's bounding box (spacing
/// `centre_spacing / 2^level`, grown so that at most `max_centres_per_pair · 4^level` fit).
pub(crate) fn contact_centres(pair: &FacePair, com: &Point3, level: usize, options: &PlanOptions) -> Vec<P2> {
    let mut centres: Vec<P2> = Vec::new();
    if level == 0 {
        for q in [pair.frame.project(com), pair.centroid] {
            if pair.in_overlap(q) {
                centres.push(q);
            }
        }
    }
    let (lo, hi) = pair.bounds;
    let scale = (1usize << level) as f64;
    let cap = options.max_centres_per_pair << (2 * level);
    let spacing = (options.centre_spacing / scale).max((pair.overlap / cap as f64).sqrt());
    let (nx, ny) =
        (((hi[0] - lo[0]) / spacing).floor() as usize, ((hi[1] - lo[1]) / spacing).floor() as usize);
    let (ox, oy) = (0.5 * (hi[0] - lo[0] - nx as f64 * spacing), 0.5 * (hi[1] - lo[1] - ny as f64 * spacing));
    for i in 0..=nx {
        for j in 0..=ny {
            let q = [lo[0] + ox + i as f64 * spacing, lo[1] + oy + j as f64 * spacing];
            if centres.len() < cap + 2 && pair.in_overlap(q) {
                centres.push(q);
            }
        }
    }
    centres
}

/// The grasp rotation of approach angle ψ: columns (x, y, z) with z = cos ψ e₁ + sin ψ e₂; and x, z in
/// grasp-plane coordinates.
fn rotation_of(pf: &PairFrame, psi: f64) -> (Mat3, P2, P2) {
    let (s, c) = psi.sin_cos();
    let z = pf.e1 * c + pf.e2 * s;
    let x = pf.y.cross(&z);
    // In grasp-plane coordinates (e1, e2): z → (c, s), x → (−s, c).
    (Mat3::from_columns(&[x, pf.y, z]), [-s, c], [c, s])
}

/// The sample at contact centre `c` and approach angle `psi`: a candidate, or the first test it fails.
pub(crate) fn sample(
    s: &Setting,
    pair: &FacePair,
    regions: [usize; 2],
    c: P2,
    psi: f64,
) -> Result<Candidate, Reject> {
    let pf = &pair.frame;
    let (rot, x2, z2) = rotation_of(pf, psi);
    let (pw, ph) = (0.5 * s.gripper.pad_width, 0.5 * s.gripper.pad_height);
    let rect: [P2; 4] = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
        .map(|(a, b)| [c[0] + a * pw * x2[0] + b * ph * z2[0], c[1] + a * pw * x2[1] + b * ph * z2[1]]);
    let margin = pad_margin(pair, &rect).ok_or(Reject::PadOffFace)?;
    let (opening, smax) = jaw_fit(s, pf, &rect, c)?;
    let mid = 0.5 * (pf.t_on(0, c) + pf.t_on(1, c));
    let origin = pf.lift(c) + pf.y * mid;
    let pose = geometry::se3::pose_from_parts(&rot, &origin);
    sweep_collides(s, &pose, opening, smax)?;
    let contacts = [0usize, 1].map(|k| Contact {
        patch: rect.iter().map(|&q| Point3::from(pf.lift(q) + pf.y * pf.t_on(k, q))).collect(),
        normal: -pf.n[k],
        face: pf.f[k],
    });
    let w = s.options.weights;
    let com_distance = (s.com.coords - origin).cross(&pf.y).norm();
    let approach = rot.column(2).into_owned();
    let approach_tilt = approach.dot(&-s.table.normal).clamp(-1.0, 1.0).acos();
    let pre_score = w.margin * (margin / pw.min(ph)).min(1.0)
        - w.com_distance * com_distance / s.lambda
        - w.approach_tilt * approach_tilt / std::f64::consts::PI;
    let grasp = Grasp {
        object_T_gripper: pose,
        epsilon: 0.0,
        score: 0.0,
        opening,
        contacts,
        margin,
        com_distance,
        approach_tilt,
        joints: None,
    };
    Ok(Candidate { grasp, pre_score, regions })
}

/// How far the pad rectangle can slide and stay inside both projected regions; `None` if it leaves one.
fn pad_margin(pair: &FacePair, rect: &[P2; 4]) -> Option<f64> {
    let m =
        |k: usize| plane::region_margin(rect, pair.members[k].iter().map(|m| &m.1[..]), &pair.boundary[k]);
    Some(m(0)?.min(m(1)?))
}

/// The opening at the pad centre and the largest separation at the pad corners, or why the jaws do not fit:
/// the faces on the wrong sides, not flush within the compliance, or outside the jaw range.
fn jaw_fit(s: &Setting, pf: &PairFrame, rect: &[P2; 4], c: P2) -> Result<(f64, f64), Reject> {
    let seps: [f64; 4] = rect.map(|q| pf.t_on(0, q) - pf.t_on(1, q));
    let (smin, smax) =
        seps.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
    if smin <= 0.0 {
        return Err(Reject::FacesNotOpposed);
    }
    if smax - smin > 2.0 * s.gripper.pad_compliance + 1e-12 {
        return Err(Reject::PadNotFlush);
    }
    let opening = pf.t_on(0, c) - pf.t_on(1, c);
    let min_clear = 0.001_f64.min(s.options.approach_clearance);
    if smin < s.gripper.opening_min || smax > s.gripper.opening_max - 2.0 * min_clear {
        return Err(Reject::JawRange);
    }
    Ok((opening, smax))
}

/// The closing and approach sweeps against the table (every box corner above it by the margin) and the
/// object (parry's box–mesh intersection).
fn sweep_collides(s: &Setting, pose: &Pose, opening: f64, smax: f64) -> Result<(), Reject> {
    let o = s.options;
    let pregrasp = (smax + 2.0 * o.approach_clearance).min(s.gripper.opening_max);
    let boxes = s.gripper.swept_boxes(opening, pregrasp, o.standoff, o.object_clearance);
    if boxes.iter().any(|b| box_clearance(&s.table, pose, b) < o.table_margin) {
        return Err(Reject::CollisionTable);
    }
    if boxes.iter().any(|b| s.collider.box_hits(pose, b)) {
        return Err(Reject::CollisionObject);
    }
    Ok(())
}

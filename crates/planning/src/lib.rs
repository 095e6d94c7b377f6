//! Off-line grasp planning for a parallel-jaw gripper on polyhedral objects.
//!
//! [`plan_grasps`] returns grasps `D = object_T_gripper` (gripper frame at the grasp, in the object frame),
//! best first. The method (Horaud, Dornaika, Bard and Laugier 1997, off-line planning; details in
//! `docs/planning.md`), one module per stage:
//! 1. **Model** ([`model`]): at most [`model::MAX_FACES`] faces, every vertex on a face, one solid.
//! 2. **Regions** (`region`): edge-connected coplanar faces merged into one contact region.
//! 3. **Face pairs** (`pairing`): regions within the jaws' reach (a bounding-volume hierarchy) with outward
//!    normals within the friction cone, `angle(n₁, −n₂) ≤ atan μ`; the closing axis is
//!    `y = (n₁ − n₂)/‖n₁ − n₂‖` and the regions, projected along y on the grasp plane, must overlap by at
//!    least one pad area.
//! 4. **Samples** (`sampling`): contact centres on a grid over the overlap, and approach angles ψ about y.
//!    Each pad's footprint must lie inside both projected regions, the faces must be flush with the pads
//!    within the pad compliance, the separation within the jaw range, and the fingers and palm must miss the
//!    object (parry3d) and the table along the approach and the closing.
//! 5. **Selection** (`selection`): lazily in ranking order, an optional reachability predicate, an optional
//!    mark-visibility test at the grasp and the pre-grasp ([`CameraView`]) and an optional arm ([`ArmView`]:
//!    inverse kinematics of the pre-grasp and the grasp within joint limits, away from singularities, the
//!    joints above the table; the solutions are returned in [`Grasp::joints`]).
//! 6. **Quality**: the Ferrari–Canny ε with patch contacts and friction pyramids on an exact 6-D hull
//!    ([`quality`], [`hull`]), plus secondary criteria (margin, distance of the centre of mass to the grasp
//!    axis, approach tilt).
//!
//! Every dropped candidate is counted under a typed [`Reject`] reason. After servoing,
//! [`check_reached_grasp`] tells whether the grasp still holds at the pose actually reached.
//!
//! ```
//! use geometry::polyhedron::Polyhedron;
//! use planning::{Gripper, PlanOptions, plan_grasps};
//!
//! let object = Polyhedron::builtin("box").unwrap(); // 5 × 4 × 8 cm, standing on z = 0
//! let plan = plan_grasps(&object, &Gripper::default(), &PlanOptions::default()).unwrap();
//! let best = &plan.grasps[0];
//! assert!(best.epsilon > 0.1); // force closure with margin
//! let d = best.object_T_gripper; // D: the gripper frame at the grasp, in the object frame
//! let pre = best.pre_grasp(0.1); // 10 cm back along the approach (gripper −z)
//! assert!(((d.translation.vector - pre.translation.vector).norm() - 0.1).abs() < 1e-12);
//! ```

pub mod collision;
mod error;
mod evaluate;
mod grasp;
pub mod gripper;
pub mod hull;
pub mod model;
mod options;
mod pairing;
pub mod plane;
pub mod quality;
pub mod reach;
pub mod reached;
mod region;
mod reject;
mod sampling;
mod selection;
mod table;
mod visibility;

pub use collision::ObjectCollider;
pub use error::PlanError;
pub use evaluate::{GraspEvaluation, evaluate_grasp};
pub use grasp::{Grasp, GraspPlan};
pub use gripper::{Gripper, GripperBox, GripperError};
pub use options::{PlanOptions, Reachability, Weights};
pub use quality::Contact;
pub use reach::{ArmJoints, ArmView};
pub use reached::{ReachedContact, ReachedGrasp, check_reached_grasp};
pub use reject::Reject;
pub use table::{Table, resting_table};
pub use visibility::{CameraView, marks_visible};

use geometry::Point3;
use geometry::polyhedron::Polyhedron;
use grasp::Candidate;
use pairing::FacePair;
use region::Regions;
use reject::Rejections;
use sampling::Setting;

/// Plans grasps of `object` (object frame) with `gripper`: the stages of the crate documentation, in order.
pub fn plan_grasps(
    object: &Polyhedron,
    gripper: &Gripper,
    options: &PlanOptions,
) -> Result<GraspPlan, PlanError> {
    options.validate()?;
    gripper.validate()?;
    model::check_model(object)?;
    let table = match options.table {
        Some(t) => t,
        None => resting_table(object)?,
    };
    let collider = ObjectCollider::new(object);
    let com = object.centre_of_mass();
    let setting =
        Setting { gripper, options, table, collider: &collider, com, lambda: object.max_distance_from(&com) };
    let mut rejected = Rejections::default();
    // Both finger assignments matter only when the gripper's asymmetry (its marks) or the arm is checked.
    let ordered = options.camera.is_some() || options.reachable.is_some() || options.arm.is_some();
    let regions = region::coplanar_regions(object);
    let pad_area = gripper.pad_width * gripper.pad_height;
    let cos_cone = options.friction.atan().cos();
    let pairs = pairing::face_pairs(
        object,
        &regions,
        pad_area,
        gripper.opening_max,
        cos_cone,
        ordered,
        &mut rejected,
    );
    let (candidates, samples) = sample_pairs(&setting, &pairs, &mut rejected);
    let wanted = options.max_epsilon_evaluations.max(options.max_grasps);
    let (selected, unexamined) = selection::select(&setting, candidates, wanted, &mut rejected);
    let (scored, epsilon_evaluations) = selection::score(&setting, selected, &mut rejected);
    let grasps = scored.into_iter().map(|c| with_contact_faces(object, &regions, c)).collect();
    Ok(GraspPlan {
        grasps,
        rejected: rejected.into_map(),
        skipped_filters: skipped_filters(options),
        samples,
        epsilon_evaluations,
        unexamined,
        table,
    })
}

/// Every sample of every face pair: the candidates and the number of samples. When no sample of the whole
/// object passes, it is sampled again on a grid twice as fine (four times as many centres), up to
/// `refinements` times: narrow faces get a chance without slowing the other objects.
fn sample_pairs(s: &Setting, pairs: &[FacePair], rejected: &mut Rejections) -> (Vec<Candidate>, usize) {
    let mut candidates = Vec::new();
    let mut samples = 0usize;
    let n = s.options.approach_angles;
    for level in 0..=s.options.refinements {
        for pair in pairs {
            for c in sampling::contact_centres(pair, &s.com, level, s.options) {
                for k in 0..n {
                    samples += 1;
                    let psi = std::f64::consts::TAU * k as f64 / n as f64;
                    match sampling::sample(s, pair, pair.regions, c, psi) {
                        Ok(cand) => candidates.push(cand),
                        Err(r) => rejected.add(r),
                    }
                }
            }
        }
        if !candidates.is_empty() {
            break;
        }
    }
    (candidates, samples)
}

/// The grasp of a candidate, each contact naming the model's face under its pad centre (for a region of
/// several faces, the member face containing the centre).
fn with_contact_faces(object: &Polyhedron, regions: &Regions, cand: Candidate) -> Grasp {
    let mut g = cand.grasp;
    for (contact, &r) in g.contacts.iter_mut().zip(&cand.regions) {
        let centre =
            contact.patch.iter().fold(Point3::origin(), |s, p| s + p.coords / contact.patch.len() as f64);
        contact.face = regions.list[r].face_containing(object, &centre);
    }
    g
}

/// The filters that were not applied, and why.
fn skipped_filters(options: &PlanOptions) -> Vec<String> {
    let mut skipped = Vec::new();
    if options.reachable.is_none() && options.arm.is_none() {
        skipped.push("reachability: no arm model given (needs a scenario)".to_string());
    }
    if options.camera.is_none() {
        skipped.push("mark visibility: no camera given (needs a scenario)".to_string());
    }
    skipped
}

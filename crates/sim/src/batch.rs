//! Monte Carlo trials: a base scenario randomised from a seed (object pose, start pose, calibration and
//! kinematic errors, pixel noise), with the start's rotation angle known so that results can be binned.
//!
//! Each trial draws from its own generator, seeded from the batch seed and the trial index only
//! ([`trial_seed`]), so a batch gives the same trials whatever the order or the thread they run on.

use crate::error::{BadScenario, Infeasible};
use crate::observe::RenderedCamera;
use crate::scenario::{Observations, Scenario};
use crate::world::{SimError, World};
use geometry::Vec3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Ranges of the random perturbations of a trial (each drawn uniformly).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Perturbation {
    /// Start: rotation of angle in `[0, max]` about a uniform random axis through the marks' centroid (deg).
    pub max_rotation_deg: f64,
    /// Start: translation of up to this much per camera axis (m).
    pub max_translation_m: f64,
    /// Object: shift of its footprint centre of up to this much per table axis (m).
    pub object_shift_m: f64,
    /// Object: yaw about the vertical of up to this much either way (deg).
    pub object_yaw_deg: f64,
    /// Controller's focal lengths: relative error of up to this much either way.
    pub focal_error: f64,
    /// Controller's principal point: error of up to this much per axis (px).
    pub principal_point_px: f64,
    /// True arm against its model: relative link-length error of up to this much either way.
    pub link_length_error: f64,
    /// True arm against its model: joint-offset error of up to this much either way (deg).
    pub joint_offset_deg: f64,
    /// Pixel noise on the measured marks: standard deviation drawn in `[0, max]` (px).
    pub max_noise_px: f64,
}

impl Default for Perturbation {
    fn default() -> Self {
        Self {
            max_rotation_deg: 120.0,
            max_translation_m: 0.05,
            object_shift_m: 0.05,
            object_yaw_deg: 45.0,
            focal_error: 0.1,
            principal_point_px: 10.0,
            link_length_error: 0.01,
            joint_offset_deg: 0.5,
            max_noise_px: 1.0,
        }
    }
}

impl Perturbation {
    /// Checks that every range is finite, non-negative and at most its bound ([`Perturbation::BOUNDS`]);
    /// the message names the field and gives the range.
    pub fn validate(&self) -> Result<(), String> {
        let values = [
            self.max_rotation_deg,
            self.max_translation_m,
            self.object_shift_m,
            self.object_yaw_deg,
            self.focal_error,
            self.principal_point_px,
            self.link_length_error,
            self.joint_offset_deg,
            self.max_noise_px,
        ];
        for ((name, max), v) in Self::BOUNDS.into_iter().zip(values) {
            if !(v.is_finite() && (0.0..=max).contains(&v)) {
                return Err(format!(
                    "{name}: must be a finite number in [0, {max}], got {}",
                    crate::scenario::number(v)
                ));
            }
        }
        if self.focal_error >= 0.9 {
            return Err(format!("focal_error: must be below 0.9, got {}", self.focal_error));
        }
        Ok(())
    }

    /// The largest value of every range, by field name: a draw must leave the scenario valid (the object
    /// on the table near the arm, the focal lengths positive, the link lengths within 50%).
    pub const BOUNDS: [(&'static str, f64); 9] = [
        ("max_rotation_deg", 180.0),
        ("max_translation_m", 1.0),
        ("object_shift_m", 1.0),
        ("object_yaw_deg", 180.0),
        ("focal_error", 0.9),
        ("principal_point_px", 1000.0),
        ("link_length_error", 0.5),
        ("joint_offset_deg", 180.0),
        ("max_noise_px", 100.0),
    ];
}

/// One randomised trial: the scenario to run and what was drawn.
#[derive(Debug, Clone, PartialEq)]
pub struct Trial {
    /// Index of the trial in the batch.
    pub index: u64,
    /// The scenario to run (a fixed start: `start.rotation_deg` and `start.translation_m` hold the draw).
    pub scenario: Scenario,
    /// Angle of the start's rotation relative to the pre-grasp (deg).
    pub start_rotation_deg: f64,
    /// Draws rejected because the scenario could not be realised (unreachable, marks out of view).
    pub rejected_draws: u32,
}

/// The generator seed of trial `index` of a batch seeded with `seed` (SplitMix64 of both).
pub fn trial_seed(seed: u64, index: u64) -> u64 {
    let mut z = seed ^ index.wrapping_add(1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Draws trial `index` of a batch: perturbs `base`, redrawing (up to `max_draws` times) until the
/// pre-grasp and the grasp are reachable and the start is reachable, in view and collision-free (with
/// rendered observations also: its 4 marks found and labelled in the first rendered frame).
/// `Err(Infeasible)` when no draw could be realised; `Err(BadScenario)` for an invalid base or ranges.
pub fn draw_trial(
    base: &Scenario,
    ranges: &Perturbation,
    seed: u64,
    index: u64,
    max_draws: u32,
) -> Result<Trial, SimError> {
    ranges.validate().map_err(BadScenario::Invalid)?;
    base.validate().map_err(BadScenario::Invalid)?;
    let mut rng = ChaCha8Rng::seed_from_u64(trial_seed(seed, index));
    let mut attempt = 0;
    loop {
        let (scenario, angle) = perturb(base, ranges, &mut rng);
        match check(&scenario) {
            Ok(()) => {
                return Ok(Trial { index, scenario, start_rotation_deg: angle, rejected_draws: attempt });
            }
            Err(SimError::BadScenario(m)) => return Err(m.into()),
            Err(SimError::Infeasible(last)) if attempt + 1 >= max_draws.max(1) => {
                return Err(Infeasible::NoFeasibleDraw { index, max_draws, last: Box::new(last) }.into());
            }
            Err(SimError::Infeasible(_)) => attempt += 1,
        }
    }
}

fn sym(rng: &mut ChaCha8Rng, m: f64) -> f64 {
    if m > 0.0 { rng.random_range(-m..=m) } else { 0.0 }
}

/// One draw of every perturbation; returns the scenario and the start's rotation angle (deg).
fn perturb(base: &Scenario, r: &Perturbation, rng: &mut ChaCha8Rng) -> (Scenario, f64) {
    let mut s = base.clone();
    s.object.position_m[0] += sym(rng, r.object_shift_m);
    s.object.position_m[1] += sym(rng, r.object_shift_m);
    s.object.yaw_deg += sym(rng, r.object_yaw_deg);
    s.camera.focal_error += sym(rng, r.focal_error);
    s.camera.principal_point_error_px[0] += sym(rng, r.principal_point_px);
    s.camera.principal_point_error_px[1] += sym(rng, r.principal_point_px);
    s.arm.link_length_error += sym(rng, r.link_length_error);
    s.arm.joint_offset_error_deg += sym(rng, r.joint_offset_deg);
    s.camera.noise_px = if r.max_noise_px > 0.0 { rng.random_range(0.0..=r.max_noise_px) } else { 0.0 };
    s.camera.seed = rng.random::<u64>();
    // A uniform random axis (rejection in the unit ball) and a uniform angle.
    let axis = loop {
        let v =
            Vec3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
        if v.norm() > 0.1 && v.norm() <= 1.0 {
            break v.normalize();
        }
    };
    let angle = if r.max_rotation_deg > 0.0 { rng.random_range(0.0..=r.max_rotation_deg) } else { 0.0 };
    let t = Vec3::new(
        sym(rng, r.max_translation_m),
        sym(rng, r.max_translation_m),
        sym(rng, r.max_translation_m),
    );
    s.start.rotation_deg = (axis * angle).into();
    s.start.translation_m = t.into();
    s.start.about_optical_axis_deg = 0.0;
    s.start.random_max_rotation_deg = 0.0;
    s.start.joints_deg = None;
    (s, angle)
}

/// Whether a scenario can be realised: the checks `simulate::run` makes before servoing.
fn check(s: &Scenario) -> Result<(), SimError> {
    let world = World::new(s)?;
    let q_pre = world.pregrasp_joints()?;
    world.grasp_joints(&q_pre)?;
    let q = world.start(&q_pre)?;
    if s.camera.observations == Observations::Rendered {
        // The camera must see (find and label) the 4 marks in the first frame, as the loop will.
        let mut cam = RenderedCamera::new(&world);
        let mut acquirer = cell::Acquirer::new(&cell::mark_config()).map_err(BadScenario::MarkDetector)?;
        let prior = world.camera_T_base * world.model_arm.forward(&q);
        let g = world.true_arm.forward(&q);
        let image = cam.render(0, &g).map_err(Infeasible::FirstFrameRender)?;
        acquirer
            .acquire(image, &world.controller_marks, &world.k_guess, Some(&prior))
            .map_err(Infeasible::FirstFrameMarks)?;
    }
    for target in [world.base_T_pregrasp, world.base_T_grasp] {
        let s = world.true_image(&target).ok_or(Infeasible::MarkBehindAtGoal)?;
        if s.iter().any(|p| !world.k_true.contains(p, 5.0)) {
            return Err(Infeasible::MarkOutsideAtGoal.into());
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_same_seed_and_index_give_the_same_trial() {
        let base = Scenario::default();
        let r = Perturbation::default();
        let a = draw_trial(&base, &r, 7, 3, 50).unwrap();
        let b = draw_trial(&base, &r, 7, 3, 50).unwrap();
        assert_eq!(a, b);
        let c = draw_trial(&base, &r, 7, 4, 50).unwrap();
        assert_ne!(a.scenario, c.scenario);
    }

    #[test]
    fn draws_stay_in_their_ranges() {
        let base = Scenario::default();
        let r = Perturbation::default();
        for i in 0..20 {
            let t = draw_trial(&base, &r, 11, i, 50).unwrap();
            let s = &t.scenario;
            assert!(t.start_rotation_deg >= 0.0 && t.start_rotation_deg <= 120.0);
            let rot = Vec3::from(s.start.rotation_deg).norm();
            assert!((rot - t.start_rotation_deg).abs() < 1e-9);
            assert!(s.start.translation_m.iter().all(|v| v.abs() <= 0.05));
            assert!((s.object.position_m[0] - 0.45).abs() <= 0.05 + 1e-12);
            assert!(s.object.yaw_deg.abs() <= 45.0);
            assert!(s.camera.focal_error.abs() <= 0.1);
            assert!((0.0..=1.0).contains(&s.camera.noise_px));
            assert!(s.arm.link_length_error.abs() <= 0.01);
            // The drawn scenario is one that `simulate::run` accepts.
            assert!(check(s).is_ok());
        }
    }

    #[test]
    fn zero_ranges_give_the_base_scenario_back() {
        let base = Scenario::default();
        let zero = Perturbation {
            max_rotation_deg: 0.0,
            max_translation_m: 0.0,
            object_shift_m: 0.0,
            object_yaw_deg: 0.0,
            focal_error: 0.0,
            principal_point_px: 0.0,
            link_length_error: 0.0,
            joint_offset_deg: 0.0,
            max_noise_px: 0.0,
        };
        let t = draw_trial(&base, &zero, 1, 0, 1).unwrap();
        assert_eq!(t.scenario.object, base.object);
        assert_eq!(t.scenario.arm, base.arm);
        assert_eq!(t.start_rotation_deg, 0.0);
        assert_eq!(t.scenario.start.translation_m, [0.0; 3]);
    }

    #[test]
    fn bad_ranges_name_the_field() {
        let r = Perturbation { object_yaw_deg: f64::NAN, ..Perturbation::default() };
        let e = draw_trial(&Scenario::default(), &r, 1, 0, 1).unwrap_err();
        assert!(e.to_string().contains("object_yaw_deg"), "{e}");
        // Huge ranges are refused with their bound, not drawn (a range of width 2e308 is not finite).
        let r = Perturbation { max_translation_m: 1e308, ..Perturbation::default() };
        let e = draw_trial(&Scenario::default(), &r, 1, 0, 1).unwrap_err();
        assert!(e.to_string().contains("max_translation_m: must be a finite number in [0, 1]"), "{e}");
    }
}

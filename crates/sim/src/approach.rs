//! The camera's intrinsics from the approach itself, and the goal recomputed with them.
//!
//! With the goal from one image (`grasp.goal_source = "localization"`) the focal length and the depth of a
//! small object trade off in the localization's camera fit. The approach moves the gripper through many
//! poses anyway: every frame with the 4 marks measured gives their pixels and the arm's joint readings,
//! `base_T_gripper_i` = the controller's forward kinematics. Once the loop passes the pre-grasp, a bundle
//! adjustment of `K` and `base_T_camera` on those frames (`estimation::handeye::selfcal`, the marks `B_j`
//! known in the gripper frame, so the marks seen along the approach are a calibration object in the base
//! frame) gives `K`; the object's pose is then fitted again with it (6 dof, `estimation::object_pose`, on the
//! localization's vertex and edge matches) and `s* = π_K(camera_T_object · D · B_j)` is the new goal (the
//! keep-out placed again from it).
//! Nothing changes when the frames do not fix `K` (the fit is refused, or `σ_f / f` is above
//! [`MAX_RELATIVE_FOCAL_SIGMA`]); the report says why.

use crate::goal::{Goals, rms};
use crate::keep_out::keep_out_guard;
use crate::world::World;
use cell::Controller;
use estimation::handeye::reprojection::ImagePoints;
use estimation::handeye::{Setup, selfcal};
use estimation::object_pose::{self, EdgeMatch};
use geometry::{Intrinsics, Point2, Point3, Pose};
use std::time::Instant;

/// The fewest frames with all 4 marks before the intrinsics are estimated.
pub const MIN_FRAMES: usize = 12;
/// Above this relative standard deviation of the focal length the estimate is not used.
pub const MAX_RELATIVE_FOCAL_SIGMA: f64 = 0.02;

/// The standing prior's tilt (deg): the table's flatness and the camera's rotation as the approach's fit
/// gives it.
pub const STANDING_TILT_SIGMA_DEG: f64 = 0.1;
/// The standing prior's height (m).
pub const STANDING_HEIGHT_SIGMA_M: f64 = 1e-3;
/// The prior is left out when the localization's pose tilts the object by more than this (deg): it does not
/// stand on its modelled bottom.
pub const MAX_STANDING_TILT_DEG: f64 = 5.0;

/// A goal image's covariance per mark: the 2×2 blocks `Σ_j` (px², rows `(u, v)`) of the 4 grasp marks.
pub type MarkCovariances = [[[f64; 2]; 2]; 4];

/// What the approach's estimate did (`report.json`'s `approach_intrinsics`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ApproachReport {
    /// Frames used (all 4 marks measured).
    pub frames: usize,
    /// Whether the goal was recomputed with the estimated `K`.
    pub applied: bool,
    /// Why not, when not.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// The estimated `[fx, fy, cx, cy]` (px).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub intrinsics: Option<[f64; 4]>,
    /// Their standard deviations (px), at the pixel noise the fit measured.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub intrinsics_sigma_px: Option<[f64; 4]>,
    /// The estimate minus the true intrinsics (px; the simulation's truth).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub intrinsics_error_px: Option<[f64; 4]>,
    /// RMS reprojection error of the marks over the frames (px).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rms_px: Option<f64>,
    /// The recomputed grasp goal image against the true one (px; `goal_error_px` is the first one's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub goal_error_px: Option<f64>,
    /// Its predicted RMS error from the refit's covariance at the pixel noise the fit assumes (px, the
    /// RMS over the marks of the 2-D standard deviation, `sqrt(mean tr Σ_j)`; `K`'s own uncertainty left
    /// out): the counterpart of `goal_error_px`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub predicted_goal_error_px: Option<f64>,
    /// The recomputed grasp goal image's covariance from the refit, per mark (px², the 2×2 blocks `Σ_j` of
    /// the joint `2n × 2n` covariance `J Σ_pose Jᵀ`, rows `(u, v)`; `K`'s own uncertainty left out).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub goal_covariance_px2: Option<MarkCovariances>,
    /// Beside it, the recomputed goal image minus the true one, per mark (px, `(u, v)`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub goal_error_per_mark_px: Option<[[f64; 2]; 4]>,
    /// The frame (robot time, s) at which the goal was recomputed.
    pub at_s: f64,
    /// Wall time of the estimate and the new fit (ms).
    pub ms: f64,
}

/// The localization's matches as the 6-dof fit takes them, and its pose as the start.
struct Matches {
    points: Vec<(Point3, Point2)>,
    edges: Vec<EdgeMatch>,
    camera_T_object: Pose,
    /// The focal length of the localization's camera fit (px).
    focal: f64,
}

/// The frames of the approach and, once it ran, what the estimate did.
pub struct Approach {
    matches: Option<Matches>,
    robot: Vec<Pose>,
    /// The 4 marks' pixels of each recorded frame (fixed-size: no allocation per frame beyond the vectors'
    /// growth).
    pixels: Vec<[Point2; 4]>,
    /// What the estimate did, once it ran.
    pub report: Option<ApproachReport>,
}

impl Approach {
    /// The approach's estimate for a run with `goals`: armed when the goal comes from a localization (with a
    /// metric camera fit) and the scenario asks for it.
    pub fn new(world: &World, goals: &Goals) -> Self {
        let on = world.scenario.grasp.intrinsics_from_approach;
        let matches = goals.localization.as_ref().filter(|_| on).and_then(|l| {
            let loc = &l.located.localization;
            let v = world.object.vertices();
            let points = loc.matches.iter().map(|&(i, p)| (v[i], p)).collect();
            let edges = loc
                .line_matches
                .iter()
                .filter_map(|m| {
                    let s = l.located.segments.get(m.segment)?;
                    Some(EdgeMatch { edge: [v[m.edge[0]], v[m.edge[1]]], segment: [s.p0, s.p1] })
                })
                .collect();
            Some(Matches {
                points,
                edges,
                camera_T_object: loc.alignment.camera_T_object?,
                focal: loc.alignment.intrinsics?.fx,
            })
        });
        Self { matches, robot: Vec::new(), pixels: Vec::new(), report: None }
    }

    /// Whether the estimate is still to run.
    fn pending(&self) -> bool {
        self.matches.is_some() && self.report.is_none()
    }

    /// Records a frame: the marks measured with the joint readings `q` (rad) of the frame.
    pub fn record(&mut self, world: &World, q: &[f64; 6], measured: &[Option<Point2>; 4]) {
        if !self.pending() {
            return;
        }
        if let [Some(a), Some(b), Some(c), Some(d)] = *measured {
            self.robot.push(world.model_arm.forward(q));
            self.pixels.push([a, b, c, d]);
        }
    }

    /// Once the loop is past the pre-grasp with enough frames: estimates `K`, fits the object again and gives
    /// the controller the new goals (see the module docs).
    pub fn after_frame(&mut self, world: &World, goals: &Goals, controller: &mut Controller, now_s: f64) {
        if !self.pending() || controller.phase() != cell::Phase::Grasp || self.robot.len() < MIN_FRAMES {
            return;
        }
        let t0 = Instant::now();
        let mut report = ApproachReport {
            frames: self.robot.len(),
            applied: false,
            reason: None,
            intrinsics: None,
            intrinsics_sigma_px: None,
            intrinsics_error_px: None,
            rms_px: None,
            goal_error_px: None,
            predicted_goal_error_px: None,
            goal_covariance_px2: None,
            goal_error_per_mark_px: None,
            at_s: now_s,
            ms: 0.0,
        };
        if let Err(reason) = self.apply(world, goals, controller, &mut report) {
            report.reason = Some(reason);
        }
        report.ms = t0.elapsed().as_secs_f64() * 1e3;
        self.report = Some(report);
    }

    /// The estimate, the new fit and the new goals; the reason when something is refused.
    fn apply(
        &self,
        world: &World,
        goals: &Goals,
        controller: &mut Controller,
        report: &mut ApproachReport,
    ) -> Result<(), String> {
        let Some(m) = &self.matches else { return Err("no localization".into()) };
        let sigma = world.scenario.servo.noise_px.max(cell::acquire::TRACKED_MARK_NOISE_PX);
        let k0 = goals.intrinsics;
        let pixels: Vec<Vec<Option<Point2>>> =
            self.pixels.iter().map(|f| f.iter().copied().map(Some).collect()).collect();
        let images = ImagePoints {
            intrinsics: &k0,
            target_points: &world.controller_marks,
            pixels: &pixels,
            pixel_sigma: sigma,
        };
        let unknowns = selfcal::Unknowns { x_known: true };
        let init = (Pose::identity(), world.base_T_camera);
        let s = selfcal::calibrate(Setup::EyeToHand, &self.robot, &images, init, &unknowns)
            .map_err(|e| e.to_string())?;
        let k = s.intrinsics;
        let sd = s.intrinsics_sigma_measured();
        let t = &world.k_true;
        report.intrinsics = Some([k.fx, k.fy, k.cx, k.cy]);
        report.intrinsics_sigma_px = Some(sd);
        report.intrinsics_error_px = Some([k.fx - t.fx, k.fy - t.fy, k.cx - t.cx, k.cy - t.cy]);
        report.rms_px = Some(s.rms_pixels);
        if sd[0] > MAX_RELATIVE_FOCAL_SIGMA * k.fx {
            return Err(format!(
                "focal length sigma {:.1} px is above {MAX_RELATIVE_FOCAL_SIGMA} of it",
                sd[0]
            ));
        }
        // The table (`z = 0` of W) in the camera frame, from the camera's pose the same fit gave.
        let camera_T_base = s.z.inverse();
        let table = (camera_T_base.rotation * geometry::Vec3::z(), camera_T_base.translation.vector);
        // The object's vertices and edges are weighted at the marks' noise floor whatever the frames fused
        // into the localized image: their bias (the same in every frame) does not shrink with the fusion,
        // and a smaller weight on the standing prior let it tilt the 3 cm cube by 0.61° instead of 0.39°.
        let (new, covariance) = self.goals_with(world, m, &k, sigma, table)?;
        report.goal_error_px = Some(rms(&new.grasp.image, &goals.exact[1]));
        let (a, b) = (&new.grasp.image, &goals.exact[1]);
        report.goal_error_per_mark_px = Some(std::array::from_fn(|j| [a[j].x - b[j].x, a[j].y - b[j].y]));
        report.predicted_goal_error_px = covariance
            .as_ref()
            .map(|c| (c.iter().map(|s| s[0][0] + s[1][1]).sum::<f64>() / c.len().max(1) as f64).sqrt());
        report.goal_covariance_px2 = covariance;
        let guard = keep_out_guard(world, &new.grasp.camera_T_gripper);
        controller.retarget(new, k, Some(guard)).map_err(|e| e.to_string())?;
        report.applied = true;
        Ok(())
    }

    /// The goals from the object's pose fitted with `k`: the localization's pose, its depth rescaled to the
    /// new focal length, as the start.
    /// The object stands on the table (`table`: its upward normal and a point of it, camera frame), which
    /// fixes its tilt and height: the prior [`object_pose::Standing`] with [`STANDING_TILT_SIGMA_DEG`] and
    /// [`STANDING_HEIGHT_SIGMA_M`], unless the localization's pose tilts it by more than
    /// [`MAX_STANDING_TILT_DEG`].
    fn goals_with(
        &self,
        world: &World,
        m: &Matches,
        k: &Intrinsics,
        sigma: f64,
        table: (geometry::Vec3, geometry::Vec3),
    ) -> Result<(cell::Goals, Option<MarkCovariances>), String> {
        let mut init = m.camera_T_object;
        init.translation.vector *= k.fx / m.focal;
        let up = geometry::Vec3::z();
        let lowest = world.object.vertices().iter().map(|v| v.z).fold(f64::INFINITY, f64::min);
        let standing = object_pose::Standing {
            normal: table.0,
            offset_m: table.0.dot(&table.1),
            up,
            height_m: -lowest,
            tilt_sigma_rad: STANDING_TILT_SIGMA_DEG.to_radians(),
            height_sigma_m: STANDING_HEIGHT_SIGMA_M,
        };
        let tilt = (init.rotation * up).angle(&table.0).to_degrees();
        let prior = (tilt <= MAX_STANDING_TILT_DEG).then_some(&standing);
        let fit = object_pose::fit_standing(k, &m.points, &m.edges, &init, sigma, prior)
            .map_err(|e| e.to_string())?;
        let object_T = |base_T: &Pose| world.base_T_object.inverse() * base_T;
        let image = |base_T: &Pose| {
            servo::project_marks(k, &(fit.camera_T_object * object_T(base_T)), &world.controller_marks)
                .map_err(|e| format!("a goal mark: {e}"))
        };
        let (pre, grasp) = (image(&world.base_T_pregrasp)?, image(&world.base_T_grasp)?);
        let object_T_grasp = object_T(&world.base_T_grasp);
        let marks = world.controller_marks.map(|b| object_T_grasp * b);
        let blocks = fit.joint_image_covariance(k, &marks).map(|c| {
            std::array::from_fn(|j| {
                let (u, v) = (2 * j, 2 * j + 1);
                [[c[(u, u)], c[(u, v)]], [c[(v, u)], c[(v, v)]]]
            })
        });
        let goals = cell::Goals::from_images(k, &world.controller_marks, Some(&pre), &grasp)
            .map_err(|e| e.to_string())?;
        Ok((goals, blocks))
    }
}

/// The localization's covariance of the goal image of the gripper's `marks` (gripper frame) at the grasp
/// `object_T_gripper`, per mark (px², rows `(u, v)`; its 7-dof camera fit's, focal scale included); `None`
/// without it (no final edge fit) or for a mark at or behind the camera.
pub(crate) fn localization_goal_covariance(
    loc: &vision::matching::Localization,
    object_T_gripper: &Pose,
    marks: &[Point3; 4],
) -> Option<MarkCovariances> {
    let cov = loc.covariance.as_ref()?;
    let view = vision::camfit::PinholeView {
        intrinsics: loc.alignment.intrinsics?,
        camera_T_object: loc.alignment.camera_T_object?,
    };
    let rows = |c: nalgebra::Matrix2<f64>| [[c[(0, 0)], c[(0, 1)]], [c[(1, 0)], c[(1, 1)]]];
    let mut out = [[[0.0; 2]; 2]; 4];
    for (o, b) in out.iter_mut().zip(marks) {
        *o = rows(view.image_covariance(cov, &(object_T_gripper * b))?);
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use crate::scenario::Scenario;
    use crate::simulate::run;

    /// The default run with an intrinsics guess 20% short in focal length and 10 px off in principal point
    /// (goal from the localization): the approach's `K` is estimated near the truth and applied, and the
    /// grasp ends within a millimetre where without it the depth is several millimetres off.
    #[test]
    fn the_approach_intrinsics_bring_the_default_grasp_within_a_millimetre() {
        let mut sc = Scenario::default();
        sc.camera.focal_error = -0.2;
        sc.camera.principal_point_error_px = [10.0, -10.0];
        let on = run(&sc, None).unwrap().report;
        let a = on.approach_intrinsics.as_ref().unwrap();
        assert!(a.applied, "{a:?}");
        assert!(a.frames >= super::MIN_FRAMES);
        let e = a.intrinsics_error_px.unwrap();
        assert!(e.iter().all(|v| v.abs() < 15.0), "{e:?}");
        assert!(on.converged && on.collisions == 0, "{on:?}");
        assert!(
            on.grasp_error.translation_mm < 1.0 && on.grasp_error.rotation_deg < 0.5,
            "{:?}",
            on.grasp_error
        );
        let mut off = sc.clone();
        off.grasp.intrinsics_from_approach = false;
        let off = run(&off, None).unwrap().report;
        assert!(off.approach_intrinsics.is_none());
        assert!(off.grasp_error.depth_mm > 3.0 * on.grasp_error.depth_mm, "{:?}", off.grasp_error);
    }

    /// The 3 cm cube, whose out-of-plane rotation one image fixes to about 0.4° only (at 0.05 px): standing
    /// on the table, as the approach's camera pose places it, its grasp ends within 0.5° (0.62–0.71° on
    /// seeds 1–3 without the prior).
    #[test]
    fn the_standing_prior_brings_the_small_cube_within_half_a_degree() {
        let mut sc = Scenario::default();
        sc.object.size_m = [0.03, 0.03, 0.03];
        let r = run(&sc, None).unwrap().report;
        assert!(r.approach_intrinsics.as_ref().is_some_and(|a| a.applied), "{:?}", r.approach_intrinsics);
        assert!(r.converged && r.collisions == 0, "{r:?}");
        assert!(r.grasp_error.rotation_deg < 0.5, "{:?}", r.grasp_error);
        assert!(r.grasp_error.translation_mm < 1.0, "{:?}", r.grasp_error);
        let a = r.approach_intrinsics.unwrap();
        assert!(a.predicted_goal_error_px.is_some_and(|p| p > 0.0 && p < 1.0), "{a:?}");
        // The covariance behind it: per mark symmetric positive definite, its mean trace the prediction's
        // square; the measured per-mark error beside it, its RMS the goal's error.
        let (cov, err) = (a.goal_covariance_px2.unwrap(), a.goal_error_per_mark_px.unwrap());
        for [[xx, xy], [yx, yy]] in cov {
            assert!(xx > 0.0 && yy > 0.0 && xx * yy > xy * xy && (xy - yx).abs() <= 1e-12 * xx.max(yy));
        }
        let mean_trace = cov.iter().map(|c| c[0][0] + c[1][1]).sum::<f64>() / 4.0;
        assert!((mean_trace.sqrt() - a.predicted_goal_error_px.unwrap()).abs() < 1e-12);
        let rms = (err.iter().map(|e| e[0] * e[0] + e[1] * e[1]).sum::<f64>() / 4.0).sqrt();
        assert!((rms - a.goal_error_px.unwrap()).abs() < 1e-12, "{rms} {:?}", a.goal_error_px);
    }

    /// With the goal from the true projection there is no localization to refine: nothing runs.
    #[test]
    fn nothing_runs_without_a_localization() {
        let mut sc = Scenario::default();
        sc.grasp.goal_source = crate::scenario::GoalSource::Truth;
        sc.camera.observations = crate::scenario::Observations::Ideal;
        let r = run(&sc, None).unwrap().report;
        assert!(r.approach_intrinsics.is_none() && r.converged);
    }
}

//! The pose of a known object from points and lines with known intrinsics: the 6-dof fit that replaces the
//! 7- or 11-dof camera fit of the localization once `K` is known (for example from the robot's motion,
//! [`crate::handeye::selfcal`]).
//!
//! Data: model points `P_k` (object frame, m) seen at pixels `u_k`, and model edges `(A_l, B_l)` on which
//! image segments lie, given by their end points `e`. Residuals: `π_K(T P_k) − u_k` and, for each segment end
//! `e`, its signed distance to the image line through `a = π_K(T A)` and `b = π_K(T B)`,
//! `d = ((b − a) × (e − a)) / ‖b − a‖`. The cost is the sum of squares over both (one pixel noise for both),
//! minimised over `T = camera_T_object` by Levenberg–Marquardt on [`crate::lm::minimize`] with left
//! perturbations `T ← exp(ε) T` and the analytic Jacobian.

use crate::lm::{self, LeastSquares, LmOptions};
use crate::pose::point_jacobian;
use geometry::se3::exp;
use geometry::{Intrinsics, Mat6, Point2, Point3, Pose, Vec3, Vec6};
use nalgebra::{DMatrix, RowVector2, SMatrix};

/// A model edge on which an image segment lies: the edge's end points (object frame, m) and the segment's
/// end points (px).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EdgeMatch {
    /// The model edge's end points.
    pub edge: [Point3; 2],
    /// The image segment's end points.
    pub segment: [Point2; 2],
}

/// Why the pose cannot be fitted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ObjectPoseError {
    /// Fewer than 6 residuals, or a singular system (the data do not fix the 6 unknowns).
    #[error(
        "object pose: the points and lines do not fix the pose (need at least 3 points or their equivalent)"
    )]
    TooFew,
    /// A point or an edge end is at or behind the camera at the start.
    #[error("object pose: a model point is behind the camera at the start")]
    BehindCamera,
    /// A non-finite pixel or model point.
    #[error("object pose: a non-finite pixel or model point")]
    NonFinite,
    /// The pixel noise is not positive and finite.
    #[error("object pose: the pixel noise sigma must be positive and finite")]
    BadSigma,
    /// A model edge projects to (nearly) one pixel, so its image line is undefined.
    #[error("object pose: a model edge projects to a point (seen end-on)")]
    DegenerateEdge,
}

/// The fitted pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectPose {
    /// `camera_T_object`.
    pub camera_T_object: Pose,
    /// RMS over the point coordinates and the line distances (px).
    pub rms_px: f64,
    /// The first-order covariance of the left twist `ε` of `camera_T_object` (`(v, ω)`, camera frame) at the
    /// pixel noise `sigma_px`.
    pub covariance: Mat6,
}

impl ObjectPose {
    /// The first-order covariance (px²) of the pixel of the object-frame point `p`, `J Σ Jᵀ` with `J` its
    /// pixel's Jacobian in `ε` and `Σ` [`Self::covariance`]; `None` when `p` is at or behind the camera.
    pub fn image_covariance(&self, k: &Intrinsics, p: &Point3) -> Option<nalgebra::Matrix2<f64>> {
        let q = self.camera_T_object * p;
        geometry::camera::in_front(q.z).then(|| {
            let j = point_jacobian(k, &q.coords);
            j * self.covariance * j.transpose()
        })
    }

    /// The first-order joint covariance (px², `2n × 2n`, rows and columns `(u₁, v₁, u₂, v₂, …)`) of the pixels
    /// of the object-frame points `points` (a goal image `s*` of `n` marks): `J Σ Jᵀ` with `J` the stacked
    /// pixel Jacobians in `ε`. The marks' errors are correlated (one pose error moves them all); the diagonal
    /// blocks are [`Self::image_covariance`]. `None` when a point is at or behind the camera.
    pub fn joint_image_covariance(&self, k: &Intrinsics, points: &[Point3]) -> Option<DMatrix<f64>> {
        let mut j = DMatrix::zeros(2 * points.len(), 6);
        for (i, p) in points.iter().enumerate() {
            let q = self.camera_T_object * p;
            if !geometry::camera::in_front(q.z) {
                return None;
            }
            j.fixed_view_mut::<2, 6>(2 * i, 0).copy_from(&point_jacobian(k, &q.coords));
        }
        Some(&j * self.covariance * j.transpose())
    }
}

/// The signed distance of `e` to the line through `a` and `b` and its gradients in `a` and `b`.
fn line_distance(a: &Point2, b: &Point2, e: &Point2) -> (f64, RowVector2<f64>, RowVector2<f64>) {
    let w = b - a;
    let r = e - a;
    let l = w.norm();
    let c = w.x * r.y - w.y * r.x;
    // ∂c/∂b = (r_y, −r_x); ∂c/∂a = −∂c/∂b + (w_y, −w_x); ∂l/∂b = w/l = −∂l/∂a.
    let dc_db = RowVector2::new(r.y, -r.x);
    let dc_da = -dc_db + RowVector2::new(w.y, -w.x);
    let dl_db = RowVector2::new(w.x, w.y) / l;
    let db = dc_db / l - dl_db * (c / (l * l));
    let da = dc_da / l + dl_db * (c / (l * l));
    (c / l, da, db)
}

/// The object standing on a plane known in the camera frame (a table whose place the robot's motion fixed):
/// a prior on the two tilt angles and the height, the three unknowns one image of a small object fixes
/// worst (its out-of-plane rotation trades with its position).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Standing {
    /// The plane's upward unit normal `n` (camera frame).
    pub normal: Vec3,
    /// The plane `n·p = offset_m` (camera frame, m).
    pub offset_m: f64,
    /// The object's axis that is vertical when it stands (object frame, unit).
    pub up: Vec3,
    /// The height of the object's origin above the plane when it stands (m).
    pub height_m: f64,
    /// Standard deviation of the tilt, the angle between `R up` and `n` (rad).
    pub tilt_sigma_rad: f64,
    /// Standard deviation of the height (m).
    pub height_sigma_m: f64,
}

/// The points and lines of one fit, and the prior.
struct Fit<'a> {
    k: &'a Intrinsics,
    points: &'a [(Point3, Point2)],
    edges: &'a [EdgeMatch],
    standing: Option<&'a Standing>,
    /// The pixel noise the prior's residuals are scaled to (px).
    sigma_px: f64,
}

impl Fit<'_> {
    /// The prior's residuals, in pixels of noise `sigma_px`: the tilt `(R up) × n / σ_tilt` (3) and the height
    /// `(n·t − offset − height) / σ_h`, with their rows in `ε` (`δ(R up) = ω × R up`, `δt = v + ω × t`).
    fn for_each_prior(&self, t: &Pose, f: &mut impl FnMut(f64, SMatrix<f64, 1, 6>)) {
        let Some(s) = self.standing else { return };
        let n = &s.normal;
        let a = t.rotation * s.up;
        let e = a.cross(n);
        // ∂e/∂ω = a nᵀ − (n·a) I.
        let de = a * n.transpose() - nalgebra::Matrix3::identity() * n.dot(&a);
        let w = self.sigma_px / s.tilt_sigma_rad;
        for i in 0..3 {
            let mut row = SMatrix::<f64, 1, 6>::zeros();
            row.fixed_view_mut::<1, 3>(0, 3).copy_from(&(de.row(i) * w));
            f(e[i] * w, row);
        }
        let p = t.translation.vector;
        let w = self.sigma_px / s.height_sigma_m;
        let mut row = SMatrix::<f64, 1, 6>::zeros();
        row.fixed_view_mut::<1, 3>(0, 0).copy_from(&(n.transpose() * w));
        row.fixed_view_mut::<1, 3>(0, 3).copy_from(&(p.cross(n).transpose() * w));
        f((n.dot(&p) - s.offset_m - s.height_m) * w, row);
    }

    /// The residuals and their Jacobian rows in `ε`, each to `f`; an error when a point is behind the camera
    /// or an edge projects to a point. The prior's come last, after [`Self::image_residuals`] of them.
    fn for_each(&self, t: &Pose, mut f: impl FnMut(f64, SMatrix<f64, 1, 6>)) -> Result<(), ObjectPoseError> {
        self.for_each_image(t, &mut f)?;
        self.for_each_prior(t, &mut f);
        Ok(())
    }

    /// The number of image residuals (point coordinates and line distances).
    fn image_residuals(&self) -> usize {
        2 * self.points.len() + 2 * self.edges.len()
    }

    /// The image residuals and their rows.
    fn for_each_image(
        &self,
        t: &Pose,
        f: &mut impl FnMut(f64, SMatrix<f64, 1, 6>),
    ) -> Result<(), ObjectPoseError> {
        let project = |q: &Point3| self.k.project_pinhole(q).map_err(|_| ObjectPoseError::BehindCamera);
        for (p, u) in self.points {
            let q = t * p;
            let pred = project(&q)?;
            let j = point_jacobian(self.k, &q.coords);
            f(pred.x - u.x, j.row(0).into_owned());
            f(pred.y - u.y, j.row(1).into_owned());
        }
        for m in self.edges {
            let (qa, qb) = (t * m.edge[0], t * m.edge[1]);
            let (a, b) = (project(&qa)?, project(&qb)?);
            if (b - a).norm() < 1e-9 {
                return Err(ObjectPoseError::DegenerateEdge);
            }
            let (ja, jb) = (point_jacobian(self.k, &qa.coords), point_jacobian(self.k, &qb.coords));
            for e in &m.segment {
                let (d, da, db) = line_distance(&a, &b, e);
                f(d, da * ja + db * jb);
            }
        }
        Ok(())
    }

    /// `(Σ r² of the image residuals, their count, Σ Jᵀ J, Σ Jᵀ r)` (the sums with the prior's).
    fn normal(&self, t: &Pose) -> Result<(f64, usize, Mat6, Vec6), ObjectPoseError> {
        let image = self.image_residuals();
        let (mut c, mut n, mut h, mut g) = (0.0, 0usize, Mat6::zeros(), Vec6::zeros());
        self.for_each(t, |r, j| {
            if n < image {
                c += r * r;
            }
            n += 1;
            h += j.transpose() * j;
            g += j.transpose() * r;
        })?;
        Ok((c, image, h, g))
    }
}

impl LeastSquares<6> for Fit<'_> {
    type Param = Pose;
    fn cost(&self, t: &Pose) -> Option<f64> {
        let mut c = 0.0;
        self.for_each(t, |r, _| c += r * r).ok()?;
        Some(c)
    }
    fn normal_equations(&self, t: &Pose) -> Option<(Mat6, Vec6)> {
        self.normal(t).ok().map(|(_, _, h, g)| (h, g))
    }
    fn retract(&self, t: &Pose, d: &Vec6) -> Pose {
        exp(d) * t
    }
}

/// Fits `camera_T_object` to the point and edge matches with the intrinsics `k` (pinhole), from `init`;
/// `sigma_px` scales the covariance.
pub fn fit(
    k: &Intrinsics,
    points: &[(Point3, Point2)],
    edges: &[EdgeMatch],
    init: &Pose,
    sigma_px: f64,
) -> Result<ObjectPose, ObjectPoseError> {
    fit_standing(k, points, edges, init, sigma_px, None)
}

/// [`fit`] with the prior that the object stands on a known plane ([`Standing`]); `None`: none.
pub fn fit_standing(
    k: &Intrinsics,
    points: &[(Point3, Point2)],
    edges: &[EdgeMatch],
    init: &Pose,
    sigma_px: f64,
    standing: Option<&Standing>,
) -> Result<ObjectPose, ObjectPoseError> {
    let finite2 = |p: &Point2| p.iter().all(|v| v.is_finite());
    let finite3 = |p: &Point3| p.iter().all(|v| v.is_finite());
    if !points.iter().all(|(p, u)| finite3(p) && finite2(u))
        || !edges.iter().all(|m| m.edge.iter().all(finite3) && m.segment.iter().all(finite2))
    {
        return Err(ObjectPoseError::NonFinite);
    }
    if 2 * points.len() + 2 * edges.len() < 6 {
        return Err(ObjectPoseError::TooFew);
    }
    if !(sigma_px > 0.0 && sigma_px.is_finite()) {
        return Err(ObjectPoseError::BadSigma);
    }
    if let Some(s) = standing {
        let finite = s.normal.iter().chain(s.up.iter()).all(|v| v.is_finite())
            && [s.offset_m, s.height_m].iter().all(|v| v.is_finite());
        if !(finite && s.tilt_sigma_rad > 0.0 && s.height_sigma_m > 0.0) {
            return Err(ObjectPoseError::NonFinite);
        }
    }
    let problem = Fit { k, points, edges, standing, sigma_px };
    let options = LmOptions {
        lambda: 1e-3,
        max_iterations: 50,
        max_tries: 10,
        damping_floor: 1e-12,
        relative_tolerance: 1e-14,
        step_tolerance: 1e-12,
    };
    // The start's residuals first: their error says what is wrong (a point behind, an edge end-on).
    problem.normal(init)?;
    let t = lm::minimize(&problem, *init, &options).ok_or(ObjectPoseError::BehindCamera)?.param;
    let (c, n, h, _) = problem.normal(&t)?;
    let covariance = h.try_inverse().ok_or(ObjectPoseError::TooFew)? * (sigma_px * sigma_px);
    Ok(ObjectPose { camera_T_object: t, rms_px: (c / n.max(1) as f64).sqrt(), covariance })
}

#[cfg(test)]
mod tests {
    use super::*;
    use geometry::Vec3;
    use nalgebra::{UnitQuaternion, Vector2};

    fn k() -> Intrinsics {
        Intrinsics::new(1400.0, 1400.0, 640.0, 480.0, 1280, 960)
    }

    /// A 5 × 3.5 × 4.5 cm box's corners.
    fn corners() -> Vec<Point3> {
        let mut v = Vec::new();
        for i in 0..8 {
            v.push(Point3::new(
                0.05 * (i & 1) as f64,
                0.035 * ((i >> 1) & 1) as f64,
                0.045 * ((i >> 2) & 1) as f64,
            ));
        }
        v
    }

    fn truth() -> Pose {
        Pose::from_parts(Vec3::new(0.02, -0.01, 0.8).into(), UnitQuaternion::from_euler_angles(2.5, 0.3, 0.6))
    }

    /// Four corner matches and three edges seen as segments covering part of the edge.
    fn data(t: &Pose) -> (Vec<(Point3, Point2)>, Vec<EdgeMatch>) {
        let c = corners();
        let px = |p: &Point3| k().project_pinhole(&(t * p)).unwrap();
        let points = [0, 1, 3, 6].iter().map(|&i| (c[i], px(&c[i]))).collect();
        let edges = [(0, 4), (1, 5), (2, 6)]
            .iter()
            .map(|&(a, b)| {
                let (pa, pb) = (px(&c[a]), px(&c[b]));
                let seg = [pa + (pb - pa) * 0.2, pa + (pb - pa) * 0.7];
                EdgeMatch { edge: [c[a], c[b]], segment: seg }
            })
            .collect();
        (points, edges)
    }

    #[test]
    fn noise_free_matches_give_the_pose_from_a_wrong_start() {
        let t = truth();
        let (points, edges) = data(&t);
        let start = exp(&Vec6::new(0.01, -0.01, 0.05, 0.05, -0.03, 0.04)) * t;
        let f = fit(&k(), &points, &edges, &start, 0.1).unwrap();
        let (r, d) = geometry::se3::distance(&f.camera_T_object, &t);
        assert!(r < 1e-10 && d < 1e-10, "{r} {d}");
        assert!(f.rms_px < 1e-8);
        // Lines alone (4 edges) fix it too.
        let (_, mut edges) = data(&t);
        let c = corners();
        let px = |p: &Point3| k().project_pinhole(&(t * p)).unwrap();
        edges.push(EdgeMatch { edge: [c[0], c[1]], segment: [px(&c[0]), px(&c[1])] });
        edges.push(EdgeMatch { edge: [c[4], c[6]], segment: [px(&c[4]), px(&c[6])] });
        let f = fit(&k(), &[], &edges, &start, 0.1).unwrap();
        let (r, d) = geometry::se3::distance(&f.camera_T_object, &t);
        assert!(r < 1e-8 && d < 1e-8, "{r} {d}");
    }

    /// The exact plane under the object at `camera_T_object`: its normal the object's up axis in the camera
    /// frame, its offset that of a point 3 cm below the object's origin along it; the prior's tilt (rad)
    /// and height (m) standard deviations.
    fn standing_under(camera_T_object: &Pose, tilt_sigma_rad: f64, height_sigma_m: f64) -> Standing {
        let up = Vec3::new(0.0, 0.0, 1.0);
        let normal = camera_T_object.rotation * up;
        let height_m = 0.03;
        Standing {
            normal,
            offset_m: normal.dot(&camera_T_object.translation.vector) - height_m,
            up,
            height_m,
            tilt_sigma_rad,
            height_sigma_m,
        }
    }

    #[test]
    fn noise_free_matches_and_the_exact_standing_prior_give_the_pose() {
        let t = truth();
        let (points, edges) = data(&t);
        let standing = standing_under(&t, 1e-3, 1e-3);
        let start = exp(&Vec6::new(0.01, -0.01, 0.05, 0.05, -0.03, 0.04)) * t;
        let f = fit_standing(&k(), &points, &edges, &start, 0.1, Some(&standing)).unwrap();
        let (r, d) = geometry::se3::distance(&f.camera_T_object, &t);
        assert!(r < 1e-10 && d < 1e-10, "{r} {d}");
        // The prior tightens the covariance.
        let free = fit(&k(), &points, &edges, &start, 0.1).unwrap();
        assert!(f.covariance.trace() < free.covariance.trace());
        let bad = Standing { tilt_sigma_rad: 0.0, ..standing };
        assert!(fit_standing(&k(), &points, &edges, &start, 0.1, Some(&bad)).is_err());
    }

    /// The matches with the noise `g()` added to every pixel coordinate.
    fn noisy(
        points: &[(Point3, Point2)],
        edges: &[EdgeMatch],
        g: &mut impl FnMut() -> f64,
    ) -> (Vec<(Point3, Point2)>, Vec<EdgeMatch>) {
        let mut moved = |u: &Point2| Point2::new(u.x + g(), u.y + g());
        let p = points.iter().map(|(m, u)| (*m, moved(u))).collect();
        let e =
            edges.iter().map(|m| EdgeMatch { edge: m.edge, segment: m.segment.map(|s| moved(&s)) }).collect();
        (p, e)
    }

    #[test]
    fn the_image_covariance_matches_monte_carlo() {
        // Noisy points and lines (σ = 0.2 px), many fits: the spread of a far point's pixel against
        // `image_covariance`.
        use rand::SeedableRng;
        let t = truth();
        let (points, edges) = data(&t);
        let far = Point3::new(0.05, -0.04, 0.2);
        let sigma = 0.2;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut g = || sigma * testkit::pose_setup::gaussian(&mut rng);
        let reference = fit(&k(), &points, &edges, &t, sigma).unwrap();
        let predicted = reference.image_covariance(&k(), &far).unwrap();
        let centre = k().project_pinhole(&(t * far)).unwrap();
        let (mut sum, runs) = (nalgebra::Matrix2::zeros(), 2000);
        for _ in 0..runs {
            let (p, e) = noisy(&points, &edges, &mut g);
            let f = fit(&k(), &p, &e, &t, sigma).unwrap();
            let d = k().project_pinhole(&(f.camera_T_object * far)).unwrap() - centre;
            sum += d * d.transpose();
        }
        let measured = sum / runs as f64;
        let rel = (measured.trace() - predicted.trace()).abs() / predicted.trace();
        assert!(rel < 0.1, "measured {measured} predicted {predicted}");
    }

    #[test]
    fn the_joint_goal_covariance_with_the_standing_prior_matches_monte_carlo() {
        // Noisy points and lines (σ = 0.2 px) and a noisy plane (its tilt σ 0.01 rad about two axes, its
        // offset σ 2 mm), many fits with the prior: the spread of three far points' pixels, cross terms
        // included, against `joint_image_covariance`.
        use rand::SeedableRng;
        let t = truth();
        let (points, edges) = data(&t);
        let standing = standing_under(&t, 0.01, 0.002);
        let marks =
            [Point3::new(0.05, -0.04, 0.2), Point3::new(-0.03, 0.06, 0.15), Point3::new(0.0, 0.0, 0.25)];
        let sigma = 0.2;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut g = || testkit::pose_setup::gaussian(&mut rng);
        let reference = fit_standing(&k(), &points, &edges, &t, sigma, Some(&standing)).unwrap();
        let predicted = reference.joint_image_covariance(&k(), &marks).unwrap();
        for (i, m) in marks.iter().enumerate() {
            let block = predicted.fixed_view::<2, 2>(2 * i, 2 * i).into_owned();
            assert!((block - reference.image_covariance(&k(), m).unwrap()).norm() <= 1e-12 * block.norm());
        }
        let centre: Vec<Point2> = marks.iter().map(|m| k().project_pinhole(&(t * m)).unwrap()).collect();
        // Two unit axes across the plane's normal, for its tilt noise.
        let a1 = standing.normal.cross(&Vec3::x()).normalize();
        let a2 = standing.normal.cross(&a1);
        let under = t.translation.vector - standing.normal * 0.03;
        let (mut sum, runs) = (DMatrix::zeros(6, 6), 2000);
        for _ in 0..runs {
            let (p, e) = noisy(&points, &edges, &mut || sigma * g());
            let tilt = (a1 * g() + a2 * g()) * standing.tilt_sigma_rad;
            // The plane turned about its point under the object (not about the camera: that would move it there
            // by the tilt times 0.8 m), then shifted by the height's noise.
            let n = UnitQuaternion::from_scaled_axis(tilt) * standing.normal;
            let s = Standing { normal: n, offset_m: n.dot(&under) + 0.002 * g(), ..standing };
            let f = fit_standing(&k(), &p, &e, &t, sigma, Some(&s)).unwrap();
            let d = nalgebra::DVector::from_iterator(
                6,
                marks.iter().zip(&centre).flat_map(|(m, c)| {
                    let u = k().project_pinhole(&(f.camera_T_object * m)).unwrap() - c;
                    [u.x, u.y]
                }),
            );
            sum += &d * d.transpose();
        }
        let measured = sum / runs as f64;
        let rel = (&measured - &predicted).norm() / predicted.norm();
        assert!(rel < 0.1, "measured {measured} predicted {predicted}");
    }

    #[test]
    fn the_jacobian_matches_finite_differences() {
        let t = truth();
        let (points, edges) = data(&t);
        let p = exp(&Vec6::new(0.003, 0.002, -0.01, 0.02, 0.01, -0.02)) * t;
        // With the standing prior too (a plane and an axis not those of the pose: non-zero residuals).
        let standing = Standing {
            normal: Vec3::new(0.1, -0.9, -0.3).normalize(),
            offset_m: -0.2,
            up: Vec3::new(0.2, 0.1, 1.0).normalize(),
            height_m: 0.02,
            tilt_sigma_rad: 0.01,
            height_sigma_m: 0.002,
        };
        let problem =
            Fit { k: &k(), points: &points, edges: &edges, standing: Some(&standing), sigma_px: 0.3 };
        let all = |t: &Pose| {
            let mut out = Vec::new();
            problem.for_each(t, |r, _| out.push(r)).map(|_| out)
        };
        let mut rows = Vec::new();
        problem.for_each(&p, |_, j| rows.push(j)).unwrap();
        assert_eq!(rows.len(), problem.image_residuals() + 4);
        let h = 1e-7;
        for c in 0..6 {
            let mut d = Vec6::zeros();
            d[c] = h;
            let plus = all(&(exp(&d) * p)).unwrap();
            let minus = all(&(exp(&(-d)) * p)).unwrap();
            for (r, j) in rows.iter().enumerate() {
                let fd = (plus[r] - minus[r]) / (2.0 * h);
                assert!((fd - j[c]).abs() < 1e-4 * (1.0 + fd.abs()), "row {r} col {c}: {fd} vs {}", j[c]);
            }
        }
    }

    #[test]
    fn the_line_distance_is_signed_and_its_gradient_exact() {
        let (a, b, e) = (Point2::new(1.0, 2.0), Point2::new(4.0, 6.0), Point2::new(0.5, 5.0));
        let (d, da, db) = line_distance(&a, &b, &e);
        // The distance to the line 4x − 3y + 2 = 0 is |4·0.5 − 15 + 2| / 5 = 2.2, on the left of a→b.
        assert!((d - 2.2).abs() < 1e-12, "{d}");
        let h = 1e-7;
        for i in 0..2 {
            let mut s = Vector2::zeros();
            s[i] = h;
            let fa = (line_distance(&(a + s), &b, &e).0 - line_distance(&(a - s), &b, &e).0) / (2.0 * h);
            let fb = (line_distance(&a, &(b + s), &e).0 - line_distance(&a, &(b - s), &e).0) / (2.0 * h);
            assert!((fa - da[i]).abs() < 1e-6 && (fb - db[i]).abs() < 1e-6, "{fa} {} {fb} {}", da[i], db[i]);
        }
    }

    #[test]
    fn too_few_or_non_finite_matches_are_refused() {
        let t = truth();
        let (points, _) = data(&t);
        assert_eq!(fit(&k(), &points[..2], &[], &t, 0.1).unwrap_err(), ObjectPoseError::TooFew);
        let mut bad = points.clone();
        bad[0].1.x = f64::NAN;
        assert_eq!(fit(&k(), &bad, &[], &t, 0.1).unwrap_err(), ObjectPoseError::NonFinite);
        let behind = Pose::translation(0.0, 0.0, -1.0);
        assert_eq!(fit(&k(), &points, &[], &behind, 0.1).unwrap_err(), ObjectPoseError::BehindCamera);
        // The noise is checked with or without a prior.
        for sigma in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert_eq!(fit(&k(), &points, &[], &t, sigma).unwrap_err(), ObjectPoseError::BadSigma);
        }
        // An edge along the line of sight projects to a point: its own error, not "behind the camera".
        let c = t.inverse() * Point3::origin();
        let a = t.inverse() * Point3::new(0.0, 0.0, 0.5);
        let end_on = EdgeMatch { edge: [a, a + (a - c) * 0.1], segment: [Point2::new(1.0, 2.0); 2] };
        assert_eq!(fit(&k(), &points, &[end_on], &t, 0.1).unwrap_err(), ObjectPoseError::DegenerateEdge);
    }

    mod properties {
        use super::*;
        use proptest::prelude::*;

        proptest! {
            #![proptest_config(ProptestConfig::with_cases(32))]
            /// Any pose in front of the camera, any small start error: the fit is exact on noise-free data.
            #[test]
            fn exact_for_any_pose(x in -0.1f64..0.1, y in -0.1f64..0.1, z in 0.4f64..1.5,
                                  r in prop::array::uniform3(-3.0f64..3.0),
                                  e in prop::array::uniform3(-0.02f64..0.02)) {
                let t = Pose::from_parts(Vec3::new(x, y, z).into(),
                                         UnitQuaternion::from_euler_angles(r[0], r[1], r[2]));
                let c = corners();
                let (points, edges) = data(&t);
                prop_assume!(c.iter().all(|p| (t * p).z > 0.1));
                let start = exp(&Vec6::new(e[0] * 0.2, e[1] * 0.2, e[2], e[1], e[2], e[0])) * t;
                let f = fit(&k(), &points, &edges, &start, 0.1).unwrap();
                let (dr, dt) = geometry::se3::distance(&f.camera_T_object, &t);
                prop_assert!(dr < 1e-8 && dt < 1e-8, "{} {}", dr, dt);
            }
        }
    }
}

//! A pinhole camera `K [R | t]` fitted to point and line correspondences (robust Levenberg–Marquardt).
//!
//! The camera is the focal-only model of [`estimation::alignment::CameraModel::FocalOnly`] (7 dof): the
//! pose (6) and one focal scale applied to `fx` and `fy` together, the principal point kept. Residuals, in
//! pixels: for a point correspondence the 2-D reprojection error; for a line correspondence (a model edge
//! `a b` and an image segment `p0 p1` on its image) the two distances of `p0` and `p1` to the projected line
//! through `a` and `b`. A segment only needs to lie on the edge's line, so partly hidden or broken edges count
//! fully. Each residual is weighted by Huber's function (threshold `huber_px`), re-weighted every iteration.
//! The Jacobian is analytic ([`PinholeView::project_jacobian`] and the line distances' derivative through
//! both ends' images), checked against finite differences in the tests.

use estimation::lm::{self, Trial};
use geometry::camera::Intrinsics;
use geometry::{Point2, Point3, Pose};
use nalgebra::{SMatrix, SVector, UnitQuaternion, Vector3};

/// An object point and its image.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PointObs {
    /// Object point, object frame (metres).
    pub object: Point3,
    /// Its image, pixels.
    pub image: Point2,
}

/// A model edge (two object points) and an image segment lying on its image.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LineObs {
    /// First point of the 3-D edge, object frame.
    pub a: Point3,
    /// Second point of the 3-D edge.
    pub b: Point3,
    /// First end of the image segment, pixels.
    pub p0: Point2,
    /// Second end of the image segment, pixels.
    pub p1: Point2,
}

/// A pinhole camera seeing the object.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PinholeView {
    /// Intrinsics.
    pub intrinsics: Intrinsics,
    /// Object frame to camera frame.
    pub camera_T_object: Pose,
}

impl PinholeView {
    /// Image of an object point; None on or behind the focal plane.
    pub fn project(&self, p: &Point3) -> Option<Point2> {
        self.intrinsics.project_pinhole(&(self.camera_T_object * p)).ok()
    }

    /// Signed distances of `p0` and `p1` to the image of the line through `a` and `b`.
    pub fn line_distances(&self, l: &LineObs) -> Option<[f64; 2]> {
        Some(ImageLine::new(self, &l.a, &l.b)?.distances(l))
    }

    /// The 3x4 camera matrix `K [R | t]` (object coordinates to pixels).
    pub fn camera_matrix(&self) -> nalgebra::Matrix3x4<f64> {
        let rt = self.camera_T_object.to_homogeneous().fixed_view::<3, 4>(0, 0).into_owned();
        self.intrinsics.matrix() * rt
    }

    /// This view moved by `delta = (rotation vector, translation, log focal scale)`.
    fn moved(&self, delta: &SVector<f64, 7>) -> PinholeView {
        let w = Vector3::new(delta[0], delta[1], delta[2]);
        let dq = UnitQuaternion::from_scaled_axis(w);
        let mut pose = self.camera_T_object;
        pose.rotation = dq * pose.rotation;
        pose.translation.vector += Vector3::new(delta[3], delta[4], delta[5]);
        let s = delta[6].exp();
        let mut k = self.intrinsics;
        k.fx *= s;
        k.fy *= s;
        PinholeView { intrinsics: k, camera_T_object: pose }
    }
}

/// The image of the line through two object points: the first point's image and the unit normal.
#[derive(Clone, Copy)]
struct ImageLine {
    pa: Point2,
    n: [f64; 2],
}

impl ImageLine {
    fn new(view: &PinholeView, a: &Point3, b: &Point3) -> Option<Self> {
        let (pa, pb) = (view.project(a)?, view.project(b)?);
        let d = pb - pa;
        let len = d.norm();
        if len < 1e-9 {
            return None;
        }
        Some(Self { pa, n: [-d.y / len, d.x / len] })
    }

    /// Signed distances of the observation's `p0` and `p1` to the line.
    fn distances(&self, l: &LineObs) -> [f64; 2] {
        let (n, pa) = (self.n, self.pa);
        let dist = |p: &Point2| n[0] * (p.x - pa.x) + n[1] * (p.y - pa.y);
        [dist(&l.p0), dist(&l.p1)]
    }
}

/// A prior on the focal length: the residual `ln(f / focal) / sigma_log`, in the units of a pixel residual.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FocalPrior {
    /// The prior's focal length (fx), pixels.
    pub focal: f64,
    /// Its standard deviation on the log of the focal length (0.1: 10%).
    pub sigma_log: f64,
}

/// Residuals of `view` on the observations, appended to `out` (2 per point, 2 per line, then the prior's);
/// false when a point is behind the camera or an edge projects to a point.
fn residuals(
    view: &PinholeView,
    points: &[PointObs],
    lines: &[LineObs],
    prior: Option<&FocalPrior>,
    out: &mut Vec<f64>,
) -> bool {
    out.clear();
    for p in points {
        let Some(q) = view.project(&p.object) else { return false };
        out.push(q.x - p.image.x);
        out.push(q.y - p.image.y);
    }
    // Edge points come in runs along one model edge: its image is projected once per run.
    let mut last: Option<(&Point3, &Point3, ImageLine)> = None;
    for l in lines {
        let line = match last {
            Some((a, b, line)) if *a == l.a && *b == l.b => line,
            _ => {
                let Some(line) = ImageLine::new(view, &l.a, &l.b) else { return false };
                last = Some((&l.a, &l.b, line));
                line
            }
        };
        out.extend_from_slice(&line.distances(l));
    }
    if let Some(p) = prior {
        out.push((view.intrinsics.fx / p.focal).ln() / p.sigma_log);
    }
    true
}

/// Huber weight of a residual pair (points: their 2-D norm; lines: each distance alone).
fn weights(r: &[f64], n_points: usize, k: f64, w: &mut Vec<f64>) {
    w.clear();
    let hub = |e: f64| if e <= k { 1.0 } else { k / e };
    for i in 0..n_points {
        let e = r[2 * i].hypot(r[2 * i + 1]);
        let h = hub(e);
        w.push(h);
        w.push(h);
    }
    for &x in &r[2 * n_points..] {
        w.push(hub(x.abs()));
    }
}

/// Robust cost: the Huber function of every residual (pairs for points), summed.
fn cost(r: &[f64], n_points: usize, k: f64) -> f64 {
    let rho = |e: f64| if e <= k { 0.5 * e * e } else { k * e - 0.5 * k * k };
    let mut c = 0.0;
    for i in 0..n_points {
        c += rho(r[2 * i].hypot(r[2 * i + 1]));
    }
    for &x in &r[2 * n_points..] {
        c += rho(x.abs());
    }
    c
}

/// Fits the focal-only pinhole camera to the observations from `start` (module documentation).
/// `huber_px`: the Huber threshold, pixels. None when there are fewer residuals than 7, a step leaves a
/// point behind the camera at the start, or the normal equations are singular from the start.
pub fn fit_view(
    points: &[PointObs],
    lines: &[LineObs],
    start: &PinholeView,
    huber_px: f64,
    max_iterations: usize,
) -> Option<PinholeView> {
    fit_view_prior(points, lines, start, huber_px, max_iterations, None)
}

/// The robust camera fit as a problem of the off-line Levenberg–Marquardt driver (`estimation::lm`).
struct ViewFit<'a> {
    points: &'a [PointObs],
    lines: &'a [LineObs],
    prior: Option<&'a FocalPrior>,
    huber_px: f64,
}

/// A view with its residuals.
struct Fitted {
    view: PinholeView,
    residuals: Vec<f64>,
}

impl ViewFit<'_> {
    /// `view` with its residuals; `None` when a point is behind the camera or an edge projects to a point.
    fn at(&self, view: PinholeView) -> Option<Fitted> {
        let mut r = Vec::with_capacity(2 * (self.points.len() + self.lines.len()) + 1);
        residuals(&view, self.points, self.lines, self.prior, &mut r).then_some(Fitted { view, residuals: r })
    }
}

impl ViewFit<'_> {
    /// The residuals' analytic Jacobian at `p` (columns: rotation vector, translation, log focal scale, as
    /// [`PinholeView::moved`]), one row per residual; `None` when a point does not project or an edge projects
    /// to a point (as [`residuals`]).
    fn jacobian(&self, p: &Fitted) -> Option<Vec<[f64; 7]>> {
        let mut jac = Vec::with_capacity(p.residuals.len());
        self.jacobian_rows(p, |row| jac.push(*row))?;
        Some(jac)
    }

    /// The rows of [`Self::jacobian`] handed to `f` in the residuals' order, without storing them.
    fn jacobian_rows(&self, p: &Fitted, mut f: impl FnMut(&[f64; 7])) -> Option<()> {
        for o in self.points {
            let (_, j) = p.view.project_jacobian(&o.object)?;
            f(&row(&j, 0));
            f(&row(&j, 1));
        }
        // Edge points come in runs along one model edge: its image and derivative are computed once per run.
        let mut last: Option<(&Point3, &Point3, LineJacobian)> = None;
        for l in self.lines {
            let lj = match last {
                Some((a, b, lj)) if *a == l.a && *b == l.b => lj,
                _ => {
                    let lj = LineJacobian::new(&p.view, &l.a, &l.b)?;
                    last = Some((&l.a, &l.b, lj));
                    lj
                }
            };
            f(&lj.row(&l.p0));
            f(&lj.row(&l.p1));
        }
        if let Some(prior) = self.prior {
            let mut r = [0.0; 7];
            r[6] = 1.0 / prior.sigma_log;
            f(&r);
        }
        Some(())
    }

    /// The residuals' Jacobian at `p` by forward differences (the check of [`Self::jacobian`]).
    #[cfg(test)]
    fn jacobian_by_differences(&self, p: &Fitted, h: f64) -> Option<Vec<[f64; 7]>> {
        let r = &p.residuals;
        let mut rj = Vec::with_capacity(r.len());
        let mut jac = vec![[0.0f64; 7]; r.len()];
        for j in 0..7 {
            let mut d = SVector::<f64, 7>::zeros();
            d[j] = h;
            if !residuals(&p.view.moved(&d), self.points, self.lines, self.prior, &mut rj) {
                return None;
            }
            d[j] = -h;
            let mut rm = Vec::with_capacity(r.len());
            if !residuals(&p.view.moved(&d), self.points, self.lines, self.prior, &mut rm) {
                return None;
            }
            for (row, (a, b)) in jac.iter_mut().zip(rj.iter().zip(&rm)) {
                row[j] = (a - b) / (2.0 * h);
            }
        }
        Some(jac)
    }
}

/// The normal equations `Σ w_n j_n j_nᵀ`, `Σ j_n (w_n r_n)` of the rows `j_n` (lane 7 zero), weights and
/// residuals: each entry `(j_i j_k) w` and `j_i (w r)` summed in the rows' order (the products of the upper
/// triangle mirrored are the same, the product being commutative).
fn normal_equations(rows: &[[f64; 8]], w: &[f64], r: &[f64]) -> (SMatrix<f64, 7, 7>, SVector<f64, 7>) {
    let (sums, gs) = crate::simd::avx2_or_generic!(normal_sums_generic(
        rows: &[[f64; 8]],
        w: &[f64],
        r: &[f64],
    ) -> ([[f64; 8]; 7], [f64; 8]));
    let a = SMatrix::<f64, 7, 7>::from_fn(|i, k| sums[k.max(i)][k.min(i)]);
    (a, SVector::<f64, 7>::from_fn(|i, _| gs[i]))
}

/// Column `k` of `Σ w j jᵀ` in `out.0[k]` (all 8 lanes, so that the loop vectorizes) and `Σ j (w r)`.
#[inline(always)]
fn normal_sums_generic(rows: &[[f64; 8]], w: &[f64], r: &[f64]) -> ([[f64; 8]; 7], [f64; 8]) {
    let mut a = [[0.0; 8]; 7];
    let mut g = [0.0; 8];
    for ((row, &wi), &ri) in rows.iter().zip(w).zip(r) {
        for (col, &s) in a.iter_mut().zip(row) {
            for (x, &j) in col.iter_mut().zip(row) {
                *x += (j * s) * wi;
            }
        }
        let wr = wi * ri;
        for (x, &j) in g.iter_mut().zip(row) {
            *x += j * wr;
        }
    }
    (a, g)
}

/// Row `i` of a 2x7 matrix.
fn row(j: &SMatrix<f64, 2, 7>, i: usize) -> [f64; 7] {
    std::array::from_fn(|k| j[(i, k)])
}

/// The derivative of the signed distance of a fixed pixel `p` to the image of a model edge's line
/// (`n · (p - pa)`, `n` the unit normal of `pb - pa`), by the parameters of [`PinholeView::moved`]:
/// `(r_y dD_x - r_x dD_y - d (t · dD)) / L - n · dpa` with `r = p - pa`, `D = pb - pa = L t`, `d` the distance.
#[derive(Clone, Copy)]
struct LineJacobian {
    line: ImageLine,
    /// `dD_x / L`, `dD_y / L`, `t · dD / L` and `n · dpa`, by parameter.
    dx: [f64; 7],
    dy: [f64; 7],
    dt: [f64; 7],
    na: [f64; 7],
}

impl LineJacobian {
    fn new(view: &PinholeView, a: &Point3, b: &Point3) -> Option<Self> {
        let ((pa, ja), (pb, jb)) = (view.project_jacobian(a)?, view.project_jacobian(b)?);
        let d = pb - pa;
        let len = d.norm();
        if len < 1e-9 {
            return None;
        }
        let t = [d.x / len, d.y / len];
        let n = [-t[1], t[0]];
        let dd = (jb - ja) / len;
        let dx = row(&dd, 0);
        let dy = row(&dd, 1);
        Some(Self {
            line: ImageLine { pa, n },
            dx,
            dy,
            dt: std::array::from_fn(|k| t[0] * dx[k] + t[1] * dy[k]),
            na: std::array::from_fn(|k| n[0] * ja[(0, k)] + n[1] * ja[(1, k)]),
        })
    }

    /// The Jacobian row of the distance of `p` to the line.
    #[inline]
    fn row(&self, p: &Point2) -> [f64; 7] {
        let (rx, ry) = (p.x - self.line.pa.x, p.y - self.line.pa.y);
        let dist = self.line.n[0] * rx + self.line.n[1] * ry;
        std::array::from_fn(|k| ry * self.dx[k] - rx * self.dy[k] - dist * self.dt[k] - self.na[k])
    }
}

impl lm::Problem for ViewFit<'_> {
    type Param = Fitted;
    type Linear = (SMatrix<f64, 7, 7>, SVector<f64, 7>);
    fn cost(&self, p: &Fitted) -> Option<f64> {
        Some(cost(&p.residuals, self.points.len(), self.huber_px))
    }
    /// The normal equations `Σ w Jᵀ J`, `Σ w Jᵀ r` with Huber's weights at `p` (re-weighted each iteration)
    /// and the analytic Jacobian; `None` when a point does not project.
    fn linearize(&self, p: &Fitted) -> Option<Self::Linear> {
        let r = &p.residuals;
        let mut w = Vec::with_capacity(r.len());
        weights(r, self.points.len(), self.huber_px, &mut w);
        let mut rows = Vec::with_capacity(r.len());
        self.jacobian_rows(p, |row| rows.push(std::array::from_fn(|i| if i < 7 { row[i] } else { 0.0 })))?;
        Some(normal_equations(&rows, &w, r))
    }
    fn trial(&self, p: &Fitted, (a, g): &Self::Linear, lambda: f64) -> Trial<Fitted> {
        let Some(delta) = lm::marquardt_step(a, g, lambda, 1e-12) else {
            return Trial::Singular;
        };
        match self.at(p.view.moved(&delta)) {
            Some(next) => Trial::Step(next, delta.norm()),
            None => Trial::Undefined,
        }
    }
}

/// The fit's schedule: `λ` from 10⁻³, `· 0.1` down to 10⁻⁹, ×10 after a refused step up to 10¹⁰; lower costs
/// accepted; converged at a relative decrease of 10⁻¹⁰.
fn schedule(max_iterations: usize) -> lm::Schedule {
    lm::Schedule {
        lambda_min: 1e-9,
        lambda_max: 1e10,
        accept: lm::Accept::Lower,
        ..lm::Schedule::marquardt(1e-3, max_iterations, usize::MAX, 1e-10, 0.0)
    }
}

/// [`fit_view`] with an optional prior on the focal length (one more residual, Huber-weighted as a line
/// distance): with few or nearly coplanar observations the focal length and the depth are nearly exchangeable
/// and the prior keeps the focal length where the guess (or a focal search) put it.
///
/// Levenberg–Marquardt on the off-line driver `estimation::lm::run`, Huber's weights re-computed at each
/// iteration and the 7-column Jacobian analytic.
pub fn fit_view_prior(
    points: &[PointObs],
    lines: &[LineObs],
    start: &PinholeView,
    huber_px: f64,
    max_iterations: usize,
    prior: Option<&FocalPrior>,
) -> Option<PinholeView> {
    if 2 * (points.len() + lines.len()) + usize::from(prior.is_some()) < 7 {
        return None;
    }
    let problem = ViewFit { points, lines, prior, huber_px };
    let fit = lm::run(&problem, problem.at(*start)?, &schedule(max_iterations))?;
    Some(fit.param.view)
}

/// Covariance of the 7 parameters of `view` (rotation vector and translation applied on the left, log of the
/// focal scale) fitted to the observations by [`fit_view_prior`], and the noise's standard deviations.
///
/// Noise model: each residual (both coordinates of a point, the distance of an edge point, or of each end of
/// a segment, to its edge's image line) has an independent error of standard deviation `sigma`, and the
/// residuals of the line observations of one model edge share one more error, an **offset of the edge**
/// of standard deviation `sigma_edge` (the edge points of an edge are displaced together: the sub-pixel
/// estimator's phase bias, the blur and the shading across that edge). The focal prior, when given, is one
/// more residual `ln(f / focal) / sigma_log` of standard deviation `sigma`, as the fit weighs it. An edge
/// point (a line observation with `p0 == p1`) is one observation whose residual the fit counts twice.
/// `sigma` is estimated from the Huber-weighted residuals about their edge's weighted mean
/// (`Σ w (r - m_e)² / (n - edges - 7)`), `sigma_edge` from the means of the `E` edges of at least 3 residuals
/// (`Σ (m_e² - sigma² / n_e) / (E - 7)`, at least 0: the fit's 7 parameters take up part of the offsets). The covariance is the sandwich of the fit's weighted normal
/// equations `H = Σ w j jᵀ` (prior included) about the residuals' covariance:
/// `H⁻¹ (sigma² Σ w² j jᵀ + sigma_edge² Σ_e g_e g_eᵀ) H⁻¹`, `g_e = Σ_{i in e} w_i j_i`; with no edge offset it
/// is `sigma² H⁻¹`. Returns the covariance and `(sigma, sigma_edge)`; None with fewer than 8 residuals or a
/// singular information matrix.
pub fn covariance(
    points: &[PointObs],
    lines: &[LineObs],
    view: &PinholeView,
    huber_px: f64,
    prior: Option<&FocalPrior>,
) -> Option<(SMatrix<f64, 7, 7>, (f64, f64))> {
    let problem = ViewFit { points, lines, prior, huber_px };
    let at = problem.at(*view)?;
    let n_fit = at.residuals.len() - usize::from(prior.is_some());
    let mut hub = Vec::with_capacity(n_fit);
    weights(&at.residuals[..n_fit], points.len(), huber_px, &mut hub);
    let jac = problem.jacobian(&at)?;
    let rows = observation_rows(points, lines);
    let groups = rows.iter().filter_map(|r| r.2).max().map_or(0, |g| g + 1);
    if rows.len() < 8 {
        return None;
    }
    // The edges' weighted mean residuals, then sigma about them and sigma_edge from them.
    let mut mean = vec![(0.0, 0.0, 0usize); groups];
    for &(i, _, g) in &rows {
        if let Some(g) = g {
            mean[g].0 += hub[i] * at.residuals[i];
            mean[g].1 += hub[i];
            mean[g].2 += 1;
        }
    }
    let m = |g: Option<usize>| g.map_or(0.0, |g| if mean[g].1 > 0.0 { mean[g].0 / mean[g].1 } else { 0.0 });
    let ss: f64 = rows.iter().map(|&(i, _, g)| hub[i] * (at.residuals[i] - m(g)).powi(2)).sum();
    let dof = rows.len().saturating_sub(groups + 7).max(1);
    let sigma = (ss / dof as f64).sqrt().max(1e-6);
    let big: Vec<usize> = (0..groups).filter(|&g| mean[g].2 >= 3).collect();
    let sigma_edge = if big.is_empty() {
        0.0
    } else {
        // The fit's 7 parameters take up as many of the edges' offsets (their means about it are smaller).
        let v: f64 = big.iter().map(|&g| m(Some(g)).powi(2) - sigma * sigma / mean[g].2 as f64).sum();
        (v / big.len().saturating_sub(7).max(1) as f64).max(0.0).sqrt()
    };
    let (mut h, mut meat) = (SMatrix::<f64, 7, 7>::zeros(), SMatrix::<f64, 7, 7>::zeros());
    let mut g_e = vec![SVector::<f64, 7>::zeros(); groups];
    for &(i, mult, g) in &rows {
        let j = SVector::<f64, 7>::from_row_slice(&jac[i]);
        let w = hub[i] * mult;
        h += (j * j.transpose()) * w;
        meat += (j * j.transpose()) * (w * w * sigma * sigma);
        if let Some(g) = g {
            g_e[g] += j * w;
        }
    }
    for g in &g_e {
        meat += (g * g.transpose()) * (sigma_edge * sigma_edge);
    }
    if let Some(p) = prior {
        // The prior's row: `e₇ / sigma_log`, weight 1, noise sigma.
        h[(6, 6)] += 1.0 / (p.sigma_log * p.sigma_log);
        meat[(6, 6)] += sigma * sigma / (p.sigma_log * p.sigma_log);
    }
    let hi = h.try_inverse()?;
    Some((hi * meat * hi, (sigma, sigma_edge)))
}

/// The observations' residual rows for [`covariance`]: (index in the fit's residuals, times the fit counts
/// it, the model edge it belongs to: None for a point's coordinates). An edge point's two equal residuals
/// are one row counted twice.
fn observation_rows(points: &[PointObs], lines: &[LineObs]) -> Vec<(usize, f64, Option<usize>)> {
    let mut rows: Vec<(usize, f64, Option<usize>)> = (0..2 * points.len()).map(|i| (i, 1.0, None)).collect();
    let mut edges: Vec<(Point3, Point3)> = Vec::new();
    for (k, l) in lines.iter().enumerate() {
        let g = edges.iter().position(|e| *e == (l.a, l.b) || *e == (l.b, l.a)).unwrap_or_else(|| {
            edges.push((l.a, l.b));
            edges.len() - 1
        });
        let i = 2 * (points.len() + k);
        if l.p0 == l.p1 {
            rows.push((i, 2.0, Some(g)));
        } else {
            rows.push((i, 1.0, Some(g)));
            rows.push((i + 1, 1.0, Some(g)));
        }
    }
    rows
}

impl PinholeView {
    /// Covariance (2x2, pixels²) of the image of object point `p` under the parameter covariance `cov` of
    /// [`covariance`] (first-order propagation through [`Self::project_jacobian`]); None when `p` does not
    /// project.
    pub fn image_covariance(&self, cov: &SMatrix<f64, 7, 7>, p: &Point3) -> Option<nalgebra::Matrix2<f64>> {
        let (_, j) = self.project_jacobian(p)?;
        Some(j * cov * j.transpose())
    }

    /// The image of object point `p` (pinhole, as [`Self::project`]) and its derivative by the 7 parameters of
    /// the fit (rotation vector applied on the left, translation, log focal scale: `u' = u + J δ` to first
    /// order for the view moved by `δ`). With `X = R p + t` in the camera frame and `(x̄, ȳ) = (x/z, y/z)`:
    /// `∂X/∂ω = -[R p]×`, `∂X/∂v = I`, `∂u/∂X = (fx/z, skew/z, -(fx x̄ + skew ȳ)/z)`,
    /// `∂v/∂X = (0, fy/z, -fy ȳ/z)`, `∂(u, v)/∂ ln s = (fx x̄, fy ȳ)` (the skew is not scaled). None when `p`
    /// does not project.
    pub fn project_jacobian(&self, p: &Point3) -> Option<(Point2, SMatrix<f64, 2, 7>)> {
        let k = &self.intrinsics;
        let rp = self.camera_T_object.rotation * p.coords;
        let x = rp + self.camera_T_object.translation.vector;
        let (xn, yn) = geometry::camera::normalized(&Point3::from(x)).ok()?;
        let iz = 1.0 / x.z;
        let du = Vector3::new(k.fx * iz, k.skew * iz, -(k.fx * xn + k.skew * yn) * iz);
        let dv = Vector3::new(0.0, k.fy * iz, -k.fy * yn * iz);
        // `∂u/∂ω = du · (ω × rp) = ω · (rp × du)`.
        let (wu, wv) = (rp.cross(&du), rp.cross(&dv));
        let j = SMatrix::<f64, 2, 7>::from_row_slice(&[
            wu.x,
            wu.y,
            wu.z,
            du.x,
            du.y,
            du.z,
            k.fx * xn, //
            wv.x,
            wv.y,
            wv.z,
            dv.x,
            dv.y,
            dv.z,
            k.fy * yn,
        ]);
        Some((k.denormalize(xn, yn), j))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use geometry::se3::pose_from_parts;

    /// The vectorized normal equations equal, bit for bit, the upper triangle accumulated row by row and
    /// mirrored (the former computation), on rows of mixed magnitudes, Huber weights and residuals.
    #[test]
    fn normal_equations_equal_the_row_by_row_upper_triangle() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for n in [0usize, 1, 7, 300] {
            let rows: Vec<[f64; 8]> = (0..n)
                .map(|_| {
                    std::array::from_fn(|i| {
                        if i < 7 { rng.random_range(-1.0..1.0) * 10f64.powi(i as i32 - 3) } else { 0.0 }
                    })
                })
                .collect();
            let w: Vec<f64> = (0..n).map(|_| rng.random_range(0.05..1.0)).collect();
            let r: Vec<f64> = (0..n).map(|_| rng.random_range(-4.0..4.0)).collect();
            let mut a = SMatrix::<f64, 7, 7>::zeros();
            let mut g = SVector::<f64, 7>::zeros();
            for ((row, &wi), &ri) in rows.iter().zip(&w).zip(&r) {
                for i in 0..7 {
                    for k in i..7 {
                        a[(i, k)] += (row[i] * row[k]) * wi;
                    }
                    g[i] += row[i] * (wi * ri);
                }
            }
            a.fill_lower_triangle_with_upper_triangle();
            let (na, ng) = normal_equations(&rows, &w, &r);
            for (x, y) in na.iter().zip(a.iter()).chain(ng.iter().zip(g.iter())) {
                assert_eq!(x.to_bits(), y.to_bits(), "{n} rows");
            }
        }
    }

    fn cube_points() -> Vec<Point3> {
        (0..8)
            .map(|i| {
                Point3::new(
                    (i & 1) as f64 * 0.1 - 0.05,
                    ((i >> 1) & 1) as f64 * 0.1 - 0.05,
                    ((i >> 2) & 1) as f64 * 0.1 - 0.05,
                )
            })
            .collect()
    }

    /// The cube's corners seen by `t`, each pixel with independent noise drawn from `noise` on both axes.
    fn noisy_cube(
        t: &PinholeView,
        noise: &rand_distr::Normal<f64>,
        rng: &mut rand_chacha::ChaCha8Rng,
    ) -> Vec<PointObs> {
        use rand_distr::Distribution;
        let mut draw = || noise.sample(rng);
        cube_points()
            .iter()
            .map(|p| {
                let q = t.project(p).unwrap();
                PointObs { object: *p, image: Point2::new(q.x + draw(), q.y + draw()) }
            })
            .collect()
    }

    fn truth() -> PinholeView {
        let r = nalgebra::Rotation3::from_euler_angles(0.5, -0.4, 0.3);
        PinholeView {
            intrinsics: Intrinsics::centred(800.0, 640, 480),
            camera_T_object: pose_from_parts(r.matrix(), &Vector3::new(0.02, -0.01, 0.7)),
        }
    }

    fn rough(t: &PinholeView) -> PinholeView {
        let mut s =
            t.moved(&SVector::<f64, 7>::from_column_slice(&[0.1, -0.08, 0.05, 0.02, -0.03, 0.04, 0.1]));
        s.intrinsics.cx = t.intrinsics.cx;
        s
    }

    #[test]
    fn the_covariance_predicts_the_scatter_of_a_far_point_over_noisy_fits() {
        use rand::SeedableRng;
        use rand_distr::Normal;
        let t = truth();
        let far = Point3::new(0.25, -0.15, 0.1);
        let noise = Normal::new(0.0, 0.3).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let (mut sq, mut predicted, mut s2) = (0.0, 0.0, 0.0);
        let n = 300;
        for _ in 0..n {
            let pts = noisy_cube(&t, &noise, &mut rng);
            let fit = fit_view(&pts, &[], &t, 10.0, 50).unwrap();
            sq += (fit.project(&far).unwrap() - t.project(&far).unwrap()).norm_squared();
            let (cov, (sigma, _)) = covariance(&pts, &[], &fit, 10.0, None).unwrap();
            s2 += sigma * sigma;
            predicted += fit.image_covariance(&cov, &far).unwrap().trace();
        }
        // The estimated noise (0.3 px) on average, and the Monte Carlo RMS error of the far point against the
        // mean predicted one: within 20%.
        let sigma = (s2 / n as f64).sqrt();
        assert!((sigma / 0.3 - 1.0).abs() < 0.1, "sigma {sigma:.3} px");
        let (measured, predicted) = ((sq / n as f64).sqrt(), (predicted / n as f64).sqrt());
        assert!(
            (measured / predicted - 1.0).abs() < 0.2,
            "measured {measured:.3} px, predicted {predicted:.3} px"
        );
    }

    #[test]
    fn with_a_focal_prior_the_covariance_predicts_the_scatter_of_the_focal_length_and_a_far_point() {
        // Four coplanar-ish points of a small far object leave the focal length weakly fixed: the prior matters.
        // Under the noise model the prior's centre is itself drawn with its standard deviation `sigma_log ·
        // sigma` on ln f around the truth, and the fit is then the maximum-likelihood estimate, whose scatter the
        // covariance predicts (the information of the prior added before the division by sigma² did not).
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let mut t = truth();
        t.camera_T_object.translation.vector.z = 2.0;
        let far = Point3::new(0.25, -0.15, 0.1);
        let (sigma_px, sigma_log) = (0.3, 0.05);
        let noise = Normal::new(0.0, sigma_px).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let (mut sq_f, mut sq_far, mut var_f, mut var_far) = (0.0, 0.0, 0.0, 0.0);
        let n = 300;
        for _ in 0..n {
            let pts = noisy_cube(&t, &noise, &mut rng);
            let focal = t.intrinsics.fx
                * (sigma_log * sigma_px * Normal::new(0.0, 1.0).unwrap().sample(&mut rng)).exp();
            let prior = FocalPrior { focal, sigma_log };
            let fit = fit_view_prior(&pts, &[], &t, 10.0, 100, Some(&prior)).unwrap();
            sq_f += (fit.intrinsics.fx / t.intrinsics.fx).ln().powi(2);
            sq_far += (fit.project(&far).unwrap() - t.project(&far).unwrap()).norm_squared();
            let (cov, _) = covariance(&pts, &[], &fit, 10.0, Some(&prior)).unwrap();
            var_f += cov[(6, 6)];
            var_far += fit.image_covariance(&cov, &far).unwrap().trace();
        }
        let rms = |s: f64| (s / n as f64).sqrt();
        for (what, measured, predicted) in
            [("ln f", rms(sq_f), rms(var_f)), ("far point", rms(sq_far), rms(var_far))]
        {
            assert!(
                (measured / predicted - 1.0).abs() < 0.2,
                "{what}: measured {measured:.4}, predicted {predicted:.4}"
            );
        }
    }

    #[test]
    fn with_edge_offsets_the_covariance_predicts_the_scatter_of_a_far_point() {
        // Edge points along the 12 cube edges, each edge displaced as a whole by an offset of 0.1 px (drawn per
        // fit) on top of 0.05 px of independent noise per point: the fit's scatter at a far point is mostly
        // the edges' offsets, which the independent model misses and the edge-offset model predicts.
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let t = truth();
        let c = cube_points();
        let edges =
            [(0, 1), (1, 3), (3, 2), (2, 0), (4, 5), (5, 7), (7, 6), (6, 4), (0, 4), (1, 5), (3, 7), (2, 6)];
        let far = Point3::new(0.25, -0.15, 0.1);
        let (sigma_px, sigma_edge) = (0.05, 0.1);
        let (point, edge) = (Normal::new(0.0, sigma_px).unwrap(), Normal::new(0.0, sigma_edge).unwrap());
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let (mut sq, mut predicted, mut independent, mut s_edge) = (0.0, 0.0, 0.0, 0.0);
        let n = 200;
        for _ in 0..n {
            let mut lines = Vec::new();
            for &(a, b) in &edges {
                let (pa, pb) = (t.project(&c[a]).unwrap(), t.project(&c[b]).unwrap());
                let d = (pb - pa).normalize();
                let normal = nalgebra::Vector2::new(-d.y, d.x);
                let offset = edge.sample(&mut rng);
                for k in 1..20 {
                    let q = pa + (pb - pa) * (k as f64 / 20.0) + normal * (offset + point.sample(&mut rng));
                    lines.push(LineObs { a: c[a], b: c[b], p0: q, p1: q });
                }
            }
            let fit = fit_view(&[], &lines, &t, 10.0, 50).unwrap();
            sq += (fit.project(&far).unwrap() - t.project(&far).unwrap()).norm_squared();
            let (cov, (_, se)) = covariance(&[], &lines, &fit, 10.0, None).unwrap();
            s_edge += se * se;
            predicted += fit.image_covariance(&cov, &far).unwrap().trace();
            // The same without the offsets' term: the independent model.
            let (cov0, _) = covariance_independent(&lines, &fit);
            independent += fit.image_covariance(&cov0, &far).unwrap().trace();
        }
        let rms = |s: f64| (s / n as f64).sqrt();
        let (measured, predicted, independent) = (rms(sq), rms(predicted), rms(independent));
        assert!((rms(s_edge) / sigma_edge - 1.0).abs() < 0.25, "sigma_edge {:.3}", rms(s_edge));
        assert!(
            (measured / predicted - 1.0).abs() < 0.25,
            "measured {measured:.3} px, predicted {predicted:.3} px"
        );
        assert!(
            independent < 0.6 * measured,
            "independent model {independent:.3} px, measured {measured:.3} px"
        );
    }

    /// The covariance of the independent model (no edge offsets) for [`with_edge_offsets_the_covariance_predicts_the_scatter_of_a_far_point`]:
    /// `sigma² H⁻¹` with the edge points counted as the fit counts them.
    fn covariance_independent(lines: &[LineObs], view: &PinholeView) -> (SMatrix<f64, 7, 7>, f64) {
        let d: Vec<f64> = lines.iter().map(|l| view.line_distances(l).unwrap()[0]).collect();
        let sigma2 = d.iter().map(|x| x * x).sum::<f64>() / (d.len() - 7) as f64;
        let problem = ViewFit { points: &[], lines, prior: None, huber_px: 10.0 };
        let (a, _) = lm::Problem::linearize(&problem, &problem.at(*view).unwrap()).unwrap();
        // Each edge point's residual counted twice in `a` (one observation of weight 2, noise sigma):
        // `a⁻¹ (4 sigma² a / 2) a⁻¹ = 2 sigma² a⁻¹`.
        ((a / (2.0 * sigma2)).try_inverse().unwrap(), sigma2.sqrt())
    }

    /// The cube's edges that [`assert_jacobian_matches_differences`] observes as lines.
    const LINE_EDGES: [(usize, usize); 5] = [(0, 1), (1, 3), (0, 4), (5, 7), (2, 6)];

    /// The shortest image of [`LINE_EDGES`] in `view`, pixels.
    fn shortest_line_edge_px(view: &PinholeView) -> f64 {
        let c = cube_points();
        LINE_EDGES
            .iter()
            .map(|&(a, b)| (view.project(&c[a]).unwrap() - view.project(&c[b]).unwrap()).norm())
            .fold(f64::INFINITY, f64::min)
    }

    /// The analytic Jacobian of every residual kind (points, segment ends, edge points in runs, the focal
    /// prior) against central differences, at views with skew and unequal focal lengths.
    fn assert_jacobian_matches_differences(view: &PinholeView, noise: f64) {
        let c = cube_points();
        let pts: Vec<PointObs> = c
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let q = view.project(p).unwrap();
                PointObs { object: *p, image: Point2::new(q.x + noise * (i as f64 - 3.5), q.y - noise) }
            })
            .collect();
        let mut lines = Vec::new();
        for (a, b) in LINE_EDGES {
            let (pa, pb) = (view.project(&c[a]).unwrap(), view.project(&c[b]).unwrap());
            let n = nalgebra::Vector2::new(pa.y - pb.y, pb.x - pa.x).normalize();
            for k in 1..4 {
                let q = pa + (pb - pa) * (k as f64 / 4.0) + n * (noise * k as f64);
                lines.push(LineObs { a: c[a], b: c[b], p0: q, p1: q });
            }
            lines.push(LineObs { a: c[b], b: c[a], p0: pa + n * noise, p1: pb - n * (2.0 * noise) });
        }
        let prior = FocalPrior { focal: 0.9 * view.intrinsics.fx, sigma_log: 0.1 };
        let problem = ViewFit { points: &pts, lines: &lines, prior: Some(&prior), huber_px: 1.0 };
        let at = problem.at(*view).unwrap();
        let (analytic, numeric) =
            (problem.jacobian(&at).unwrap(), problem.jacobian_by_differences(&at, 1e-6).unwrap());
        assert_eq!(analytic.len(), at.residuals.len());
        for (i, (a, n)) in analytic.iter().zip(&numeric).enumerate() {
            for k in 0..7 {
                let tol = 1e-5 * (1.0 + n[k].abs());
                assert!((a[k] - n[k]).abs() < tol, "residual {i}, parameter {k}: {} vs {}", a[k], n[k]);
            }
        }
    }

    #[test]
    fn the_analytic_jacobian_matches_finite_differences() {
        let mut t = truth();
        assert_jacobian_matches_differences(&t, 0.0);
        assert_jacobian_matches_differences(&t, 0.7);
        t.intrinsics.skew = 3.0;
        t.intrinsics.fy = 760.0;
        assert_jacobian_matches_differences(&rough(&t), 0.4);
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(48))]
        #[test]
        fn the_analytic_jacobian_matches_finite_differences_at_any_pose(
            euler in proptest::array::uniform3(-3.0f64..3.0),
            tx in -0.2f64..0.2, ty in -0.2f64..0.2, tz in 0.4f64..3.0,
            f in 200.0f64..3000.0, skew in -5.0f64..5.0, noise in 0.0f64..2.0,
        ) {
            let r = nalgebra::Rotation3::from_euler_angles(euler[0], euler[1], euler[2]);
            let mut view = PinholeView {
                intrinsics: Intrinsics::centred(f, 640, 480),
                camera_T_object: pose_from_parts(r.matrix(), &Vector3::new(tx, ty, tz)),
            };
            view.intrinsics.skew = skew;
            // The image of a far point moves with the parameters as its Jacobian says (first order).
            let p = Point3::new(0.25, -0.15, 0.1);
            let (q, j) = view.project_jacobian(&p).unwrap();
            proptest::prop_assert!((q - view.project(&p).unwrap()).norm() < 1e-9);
            for k in 0..7 {
                let mut d = SVector::<f64, 7>::zeros();
                d[k] = 1e-6;
                let (a, b) = (view.moved(&d).project(&p).unwrap(), view.moved(&-d).project(&p).unwrap());
                let num = (a - b) / 2e-6;
                proptest::prop_assert!((num.x - j[(0, k)]).abs() < 1e-4 * (1.0 + num.x.abs()));
                proptest::prop_assert!((num.y - j[(1, k)]).abs() < 1e-4 * (1.0 + num.y.abs()));
            }
            // A line's normal turns by `h |J| / len` under a step `h`: on an edge seen end-on (0.03 px long
            // at f = 200 px) the central difference's truncation error reaches the tolerance, while the
            // analytic row stays exact (the differences converge to it as `h` shrinks). Edges that an image
            // could show as lines, a pixel long or more, are the domain of the check.
            proptest::prop_assume!(shortest_line_edge_px(&view) >= 1.0);
            assert_jacobian_matches_differences(&view, noise);
        }
    }

    #[test]
    fn a_focal_prior_is_exact_at_the_truth_and_holds_the_focal_length_when_tight() {
        let t = truth();
        let pts: Vec<PointObs> =
            cube_points().iter().map(|p| PointObs { object: *p, image: t.project(p).unwrap() }).collect();
        // A prior at the true focal length leaves the noise-free solution where it is.
        let at_truth = FocalPrior { focal: 800.0, sigma_log: 0.1 };
        let fit = fit_view_prior(&pts, &[], &rough(&t), 1.0, 50, Some(&at_truth)).unwrap();
        for p in cube_points() {
            assert!((fit.project(&p).unwrap() - t.project(&p).unwrap()).norm() < 1e-6);
        }
        // A tight prior 20% off holds the focal length there (the pose takes up the rest).
        let tight = FocalPrior { focal: 960.0, sigma_log: 1e-4 };
        let fit = fit_view_prior(&pts, &[], &rough(&t), 1.0, 50, Some(&tight)).unwrap();
        assert!((fit.intrinsics.fx / 960.0 - 1.0).abs() < 2e-3, "{}", fit.intrinsics.fx);
    }

    #[test]
    fn exact_points_recover_the_camera_from_a_rough_start() {
        let t = truth();
        let pts: Vec<PointObs> =
            cube_points().iter().map(|p| PointObs { object: *p, image: t.project(p).unwrap() }).collect();
        let fit = fit_view(&pts, &[], &rough(&t), 1.0, 50).unwrap();
        for p in cube_points() {
            assert!((fit.project(&p).unwrap() - t.project(&p).unwrap()).norm() < 1e-6);
        }
        assert!((fit.intrinsics.fx - 800.0).abs() < 1e-3, "{}", fit.intrinsics.fx);
    }

    #[test]
    fn four_points_and_lines_recover_the_camera() {
        // Four points alone do not fix the 7-dof camera robustly; segments on three more edges (short pieces in
        // the middle of each edge, not at its ends) complete it.
        let t = truth();
        let c = cube_points();
        let pts: Vec<PointObs> =
            c[..4].iter().map(|p| PointObs { object: *p, image: t.project(p).unwrap() }).collect();
        let edges = [(4, 5), (5, 7), (6, 7), (0, 4), (1, 5), (2, 6)];
        let lines: Vec<LineObs> = edges
            .iter()
            .map(|&(a, b)| {
                let (pa, pb) = (t.project(&c[a]).unwrap(), t.project(&c[b]).unwrap());
                LineObs { a: c[a], b: c[b], p0: pa + (pb - pa) * 0.3, p1: pa + (pb - pa) * 0.6 }
            })
            .collect();
        let fit = fit_view(&pts, &lines, &rough(&t), 1.0, 100).unwrap();
        for p in &c {
            assert!((fit.project(p).unwrap() - t.project(p).unwrap()).norm() < 1e-5);
        }
    }

    #[test]
    fn an_outlier_point_is_down_weighted() {
        let t = truth();
        let mut pts: Vec<PointObs> =
            cube_points().iter().map(|p| PointObs { object: *p, image: t.project(p).unwrap() }).collect();
        pts[3].image.x += 15.0;
        let fit = fit_view(&pts, &[], &rough(&t), 1.0, 100).unwrap();
        // Huber's weights leave a small pull of the outlier: well below a pixel on the others.
        for p in &pts[..3] {
            assert!((fit.project(&p.object).unwrap() - p.image).norm() < 0.5);
        }
    }

    #[test]
    fn too_few_residuals_is_none() {
        let t = truth();
        let c = cube_points();
        let pts = [PointObs { object: c[0], image: t.project(&c[0]).unwrap() }];
        assert!(fit_view(&pts, &[], &t, 1.0, 10).is_none());
    }
}

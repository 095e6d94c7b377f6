//! The residual gate: every camera [`crate::locate::locate`] returns is checked against the noise its own fit
//! shows, so that a near pose that fits the edges but not the corners (or whose own fit cannot place every
//! visible vertex) is refused rather than returned.
//!
//! **Residual test** ([`test`]). A junction is the least-squares intersection of the segment lines that meet
//! there ([`crate::junctions`]), so its error is theirs, extrapolated from their ends to it. Under a correct
//! camera, the matched segments' end points lie off their edges' images by the segment lines' noise
//! (variance `s²` per end, `ν_l` = twice the segments, degrees of freedom), and each vertex match `r_i`
//! (junction minus projected vertex) has the covariance `s² W_i⁻¹`, `W_i = Σ n nᵀ / k` over the unit normals
//! `n` of the junction's own lines, `k` each line's variance at the junction over that at its ends
//! ([`crate::junctions::Junction::weight`], [`crate::junctions::extrapolation`]: a short segment whose line
//! is carried a few pixels to a corner is less certain there; two lines at a narrow angle fix the point
//! poorly along their bisector). A vertex match with no junction of its own is weighed by the model's edges
//! at the vertex, `A_i = Σ n nᵀ` over the visible edges meeting there. Directions of `W_i` with eigenvalues
//! under 0.03 are not counted. The statistic
//!
//! `F = (Σ_i r_iᵀ W_i r_i / ν_v) / (Σ_k d_k² / ν_l)`,  `ν_v = Σ_i rank W_i`,
//!
//! is `F(ν_v, ν_l)`-distributed (two independent chi-squares over their degrees of freedom); the camera is
//! refused when its upper tail probability is under [`ResidualGateParams::false_refusal`]. A junction of three
//! or more lines has an error of its own: its lines miss their least-squares point by `ρ_i` RMS (its spread,
//! [`crate::junctions::ImagePoint::spread`]; a multi junction on the renderer's test scenes 0.75 px, the
//! junction 0.84 px off the true vertex). Along each normal the vertex error then has variance `s² + ρ_i²`,
//! and its term counts `s² / (s² + ρ_i²)` of itself ([`f_test_spread`], `s²` the segment ends' variance). A wrong near pose
//! puts its vertices systematically off the junctions while its edges lie on the image's lines (a small
//! cube seen from above, fitted with its grazing front face turned away: two corners 0.45 px off against
//! segment ends at 0.06 px), a correct one has them at the segments' noise. The edge points' own lines are
//! not the reference: the final fit minimizes exactly their distances, so their residuals understate the
//! noise (docs/localization.md).
//!
//! **Vertex precision** ([`vertex_risk`]). A camera whose own fit (the covariance of the final edge fit,
//! [`crate::camfit::covariance`]) cannot place a visible vertex within [`ResidualGateParams::tolerance_px`]
//! (3 px, the definition of a correct localization) is refused when the probability of that error,
//! `2 Φ(-tol / σ)` along the vertex's least certain image direction (`σ²` the largest eigenvalue of its
//! predicted 2x2 covariance), exceeds [`ResidualGateParams::risk`]: a pose slid along the focal-depth valley
//! fits every matched feature and leaves an unmatched vertex several pixels off, which only its covariance
//! shows.

use crate::camfit::{LineObs, PinholeView};
use crate::junctions::ImagePoint;
use crate::wireframe::WireframeView;
use geometry::Point2;
use geometry::polyhedron::Polyhedron;
use nalgebra::{Matrix2, SMatrix, Vector2};
use statrs::distribution::{ContinuousCDF, FisherSnedecor, Normal};

/// Least eigenvalue of `A_i` (the sum of the squared unit normals at a vertex) that counts as a direction
/// the vertex's edges fix: the normals of two edges 10 degrees apart give 0.03.
const MIN_NORMAL_WEIGHT: f64 = 0.03;

/// Tuning of [`judge`].
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ResidualGateParams {
    /// The residual test's false-refusal rate of a correct camera (0, the default: the test is off). With each
    /// junction weighed by its own lines the cells pass it, but blurred two-line corners of the independent
    /// scenes still lie 0.4-0.55 px off (1 of 109 correct localizations refused at 0.005), so it stays off here; [`ResidualGateParams::strict`] (0.005) refuses the 3 cm cube's wrong near poses
    /// of the default cell (docs/localization.md).
    pub false_refusal: f64,
    /// Largest accepted probability that a visible vertex is off by more than `tolerance_px` under the final
    /// fit's covariance (0: the test is off).
    pub risk: f64,
    /// The vertex tolerance of the precision test, pixels.
    pub tolerance_px: f64,
}

impl Default for ResidualGateParams {
    fn default() -> Self {
        Self { false_refusal: 0.0, risk: 0.05, tolerance_px: 3.0 }
    }
}

impl ResidualGateParams {
    /// The residual test on at a 0.5% false-refusal rate, for a localization whose camera commands motion
    /// (the cell's goal image): there a refusal is a safe stop, while a wrong near pose drives the gripper
    /// into the object (the 3 cm cube's wrong poses of the default cell, docs/localization.md). Meant for
    /// images whose sensor noise is above the two-line junctions' bias (the reason it is off by default).
    pub fn strict() -> Self {
        Self { false_refusal: 0.005, ..Self::default() }
    }
}

/// The residual test of one camera ([`test`]).
#[derive(Clone, Copy, Debug, PartialEq, Default, thiserror::Error)]
#[error(
    "the residual test (vertex residuals {:.3} px against the segment ends' {:.3} px: F({vertex_dof}, \
     {line_dof}) = {statistic:.2}, p = {p_value:.1e})",
    vertex_var.sqrt(),
    line_var.sqrt()
)]
pub struct ResidualTest {
    /// Degrees of freedom of the vertex residuals (`ν_v`).
    pub vertex_dof: usize,
    /// Degrees of freedom of the segment ends (`ν_l`).
    pub line_dof: usize,
    /// The vertex residuals' variance per degree of freedom, `Σ r_iᵀ A_i r_i / ν_v`, px².
    pub vertex_var: f64,
    /// The segment ends' variance, `Σ d_k² / ν_l`, px².
    pub line_var: f64,
    /// Their ratio `F`.
    pub statistic: f64,
    /// The upper tail probability of `F` under `F(ν_v, ν_l)`.
    pub p_value: f64,
}

/// The precision of the least certain visible vertex ([`vertex_risk`]).
#[derive(Clone, Copy, Debug, PartialEq, Default, thiserror::Error)]
#[error(
    "the vertex precision (vertex {vertex} predicted to {sigma_px:.2} px by the final fit: {risk:.3} probability \
     of an error over {tolerance_px} px)"
)]
pub struct VertexRisk {
    /// The model vertex.
    pub vertex: usize,
    /// Its predicted standard deviation along its least certain image direction, pixels.
    pub sigma_px: f64,
    /// The tolerance, pixels.
    pub tolerance_px: f64,
    /// `2 Φ(-tolerance / sigma)`.
    pub risk: f64,
}

/// Why the gate refused a camera.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum GateRefusal {
    /// The vertex residuals are inconsistent with the segment ends' noise.
    #[error("{0}")]
    Residuals(ResidualTest),
    /// A visible vertex is not placed within the tolerance.
    #[error("{0}")]
    Precision(VertexRisk),
}

/// The gate's verdict on a camera with these tests (None: nothing to test).
pub fn judge(
    residuals: Option<ResidualTest>,
    risk: Option<VertexRisk>,
    params: &ResidualGateParams,
) -> Result<(), GateRefusal> {
    if let Some(t) = residuals.filter(|t| params.false_refusal > 0.0 && t.p_value < params.false_refusal) {
        return Err(GateRefusal::Residuals(t));
    }
    if let Some(r) = risk.filter(|r| params.risk > 0.0 && r.risk > params.risk) {
        return Err(GateRefusal::Precision(r));
    }
    Ok(())
}

/// `A_i = Σ n nᵀ` over the unit normals of the visible edge parts of `view` that end at model vertex
/// `vertex`.
fn vertex_normals(view: &WireframeView, vertex: usize) -> Matrix2<f64> {
    let mut a = Matrix2::zeros();
    for e in &view.edges {
        let at = (e.a == vertex && e.s0 == 0.0) || (e.b == vertex && e.s1 == 1.0);
        let d = e.p1 - e.p0;
        let len = d.norm();
        if at && len > 1e-9 {
            let n = Vector2::new(-d.y, d.x) / len;
            a += n * n.transpose();
        }
    }
    a
}

/// The F statistic and its upper tail from the vertex terms `(r_iᵀ A_i r_i, rank A_i)` and the segment ends'
/// distances (module documentation); None without a degree of freedom on either side.
pub fn f_test(vertex_terms: &[(f64, usize)], end_distances: &[f64]) -> Option<ResidualTest> {
    let terms: Vec<(f64, usize, f64)> = vertex_terms.iter().map(|&(q, rank)| (q, rank, 0.0)).collect();
    f_test_spread(&terms, end_distances)
}

/// [`f_test`] with each vertex term's junction spread `ρ_i` (the third of `(r_iᵀ A_i r_i, rank A_i, ρ_i)`):
/// the term counts `s² / (s² + ρ_i²)` of itself, `s²` the segment ends' variance (module documentation).
pub fn f_test_spread(vertex_terms: &[(f64, usize, f64)], end_distances: &[f64]) -> Option<ResidualTest> {
    let vertex_dof: usize = vertex_terms.iter().map(|t| t.1).sum();
    let line_dof = end_distances.len();
    if vertex_dof == 0 || line_dof == 0 {
        return None;
    }
    let line_var = (end_distances.iter().map(|d| d * d).sum::<f64>() / line_dof as f64).max(1e-12);
    let scaled = |&(q, _, rho): &(f64, usize, f64)| q * line_var / (line_var + rho * rho);
    let vertex_var = vertex_terms.iter().map(scaled).sum::<f64>() / vertex_dof as f64;
    let statistic = vertex_var / line_var;
    let p_value = FisherSnedecor::new(vertex_dof as f64, line_dof as f64).ok()?.sf(statistic);
    Some(ResidualTest { vertex_dof, line_dof, vertex_var, line_var, statistic, p_value })
}

/// The residual test (module documentation) of camera `cam` with its predicted `view`, vertex matches
/// `matches` (model vertex, junction position) with their junctions (in the same order; a missing one is
/// weighed by the model's edges at the vertex, with no spread) and matched segments `segments`; None when
/// either side is empty.
pub fn test(
    model: &Polyhedron,
    cam: &PinholeView,
    view: &WireframeView,
    (matches, junctions): (&[(usize, Point2)], &[Option<ImagePoint>]),
    segments: &[LineObs],
) -> Option<ResidualTest> {
    let v = model.vertices();
    let mut terms = Vec::with_capacity(matches.len());
    for (k, &(i, p)) in matches.iter().enumerate() {
        let r = p - cam.project(v.get(i)?)?;
        let junction = junctions.get(k).copied().flatten();
        let (a, spread) = junction.map_or_else(|| (vertex_normals(view, i), 0.0), |j| (j.weight, j.spread));
        let rank = a.symmetric_eigenvalues().iter().filter(|&&x| x > MIN_NORMAL_WEIGHT).count();
        if rank > 0 {
            terms.push(((r.transpose() * a * r)[0], rank, spread));
        }
    }
    let mut ends = Vec::with_capacity(2 * segments.len());
    for l in segments {
        ends.extend(cam.line_distances(l)?);
    }
    f_test_spread(&terms, &ends)
}

/// The least certain visible vertex of `view` under the parameter covariance `cov` of camera `cam`
/// ([`crate::camfit::covariance`]), with the probability that its error exceeds `tolerance_px`; None when no
/// vertex projects.
pub fn vertex_risk(
    model: &Polyhedron,
    cam: &PinholeView,
    view: &WireframeView,
    cov: &SMatrix<f64, 7, 7>,
    tolerance_px: f64,
) -> Option<VertexRisk> {
    let v = model.vertices();
    let (vertex, var) = view
        .vertices
        .iter()
        .filter_map(|x| {
            let c = cam.image_covariance(cov, v.get(x.index)?)?;
            Some((x.index, c.symmetric_eigenvalues().max()))
        })
        .max_by(|a, b| a.1.total_cmp(&b.1))?;
    let sigma_px = var.max(0.0).sqrt();
    let risk =
        if sigma_px > 0.0 { 2.0 * Normal::new(0.0, 1.0).ok()?.cdf(-tolerance_px / sigma_px) } else { 0.0 };
    Some(VertexRisk { vertex, sigma_px, tolerance_px, risk })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal as Gauss};

    /// Residuals drawn at a known sigma give the stated false-refusal rate: the fraction of draws whose
    /// upper tail is under `alpha` is `alpha` within three binomial standard deviations, and the tail itself is
    /// checked against the quantile of `F(8, 10)` from tables (5.06 at 1%, 3.07 at 5%).
    #[test]
    fn simulated_residuals_at_the_noise_are_refused_at_the_stated_rate() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let sigma = 0.2;
        let g = Gauss::new(0.0, sigma).unwrap();
        let trials = 20_000;
        for alpha in [0.01, 0.05] {
            let mut refused = 0;
            for _ in 0..trials {
                // 4 vertices of two perpendicular edges (A = I, rank 2) and 5 segments (10 ends).
                let terms: Vec<(f64, usize)> = (0..4)
                    .map(|_| {
                        let (x, y) = (g.sample(&mut rng), g.sample(&mut rng));
                        (x * x + y * y, 2)
                    })
                    .collect();
                let ends: Vec<f64> = (0..10).map(|_| g.sample(&mut rng)).collect();
                let t = f_test(&terms, &ends).unwrap();
                refused += usize::from(t.p_value < alpha);
            }
            let rate = refused as f64 / trials as f64;
            let sd = (alpha * (1.0 - alpha) / trials as f64).sqrt();
            assert!((rate - alpha).abs() < 3.0 * sd, "alpha {alpha}: refused {rate}");
        }
        // The tail at the tabulated quantiles of F(8, 10).
        let at = |f: f64| f_test(&[(8.0 * f, 8)], &[1.0; 10]).unwrap().p_value;
        assert!((at(5.06) - 0.01).abs() < 2e-4, "{}", at(5.06));
        assert!((at(3.07) - 0.05).abs() < 1e-3, "{}", at(3.07));
    }

    /// Junctions whose own lines miss their point by `ρ` (three times the segment noise) have that much more
    /// error: with their spreads given, such residuals are refused at about the stated rate (within half of
    /// it: the scaling uses the estimated segment noise, so the reference F is approximate); without, nearly
    /// always. A spread of 0 is the plain test.
    #[test]
    fn junction_spread_is_counted_in_the_vertex_noise() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let (sigma, rho, alpha, trials) = (0.05f64, 0.15f64, 0.05, 4000);
        let g = Gauss::new(0.0, sigma).unwrap();
        let wide = Gauss::new(0.0, (sigma * sigma + rho * rho).sqrt()).unwrap();
        let (mut with, mut without) = (0, 0);
        for _ in 0..trials {
            let mut terms: Vec<(f64, usize, f64)> = Vec::new();
            for k in 0..6 {
                let (d, spread) = if k < 2 { (&wide, rho) } else { (&g, 0.0) };
                let (x, y) = (d.sample(&mut rng), d.sample(&mut rng));
                terms.push((x * x + y * y, 2, spread));
            }
            let ends: Vec<f64> = (0..16).map(|_| g.sample(&mut rng)).collect();
            with += usize::from(f_test_spread(&terms, &ends).unwrap().p_value < alpha);
            let plain: Vec<(f64, usize)> = terms.iter().map(|t| (t.0, t.1)).collect();
            without += usize::from(f_test(&plain, &ends).unwrap().p_value < alpha);
            let zero: Vec<(f64, usize, f64)> = plain.iter().map(|t| (t.0, t.1, 0.0)).collect();
            assert_eq!(f_test_spread(&zero, &ends), f_test(&plain, &ends));
        }
        let (with, without) = (with as f64 / trials as f64, without as f64 / trials as f64);
        assert!((with - alpha).abs() < 0.5 * alpha, "with the spreads: refused {with}");
        assert!(without > 0.5, "without: refused {without}");
    }

    /// Oblique edges at a vertex allow more error along their bisector: `A_i` weighs a residual across each
    /// edge, and a vertex of two nearly parallel edges counts one direction only.
    #[test]
    fn the_vertex_weight_follows_its_edges() {
        let model = Polyhedron::builtin("box").unwrap();
        let k = geometry::camera::Intrinsics::new(800.0, 800.0, 319.5, 239.5, 640, 480);
        let pose = geometry::se3::from_rows(&[
            [0.9848093764663606, 0.16402165855241108, -0.056985853943369594, -0.019200558896072844],
            [0.1392780794154626, -0.9421602821471264, -0.3048534391126132, 0.04903303991828957],
            [-0.10369237492833729, 0.2922856449950355, -0.9506929015784003, 0.7769115252928761],
            [0.0, 0.0, 0.0, 1.0],
        ])
        .unwrap();
        let view = crate::wireframe::project_wireframe(&model, &k, &pose, 8.0).unwrap();
        for x in &view.vertices {
            let a = vertex_normals(&view, x.index);
            // The trace is the number of edges meeting there; its quadratic form is the sum of the squared
            // distances of a displaced point to each edge's line.
            let edges: Vec<_> = view
                .edges
                .iter()
                .filter(|e| (e.a == x.index && e.s0 == 0.0) || (e.b == x.index && e.s1 == 1.0))
                .collect();
            assert!((a.trace() - edges.len() as f64).abs() < 1e-9);
            let r = Vector2::new(0.3, -0.2);
            let direct: f64 = edges
                .iter()
                .map(|e| {
                    let d = (e.p1 - e.p0).normalize();
                    (r.x * -d.y + r.y * d.x).powi(2)
                })
                .sum();
            assert!(((r.transpose() * a * r)[0] - direct).abs() < 1e-9);
        }
    }

    /// One vertex match 0.5 px off (the rest and the segment ends at 0.05 px noise) is refused at the default rate; the same
    /// camera with every residual at the noise is not.
    #[test]
    fn an_offset_vertex_is_refused() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let g = Gauss::new(0.0, 0.05).unwrap();
        let mut terms: Vec<(f64, usize)> = (0..4)
            .map(|_| {
                let (x, y) = (g.sample(&mut rng), g.sample(&mut rng));
                (x * x + y * y, 2)
            })
            .collect();
        let ends: Vec<f64> = (0..10).map(|_| g.sample(&mut rng)).collect();
        let params = ResidualGateParams::strict();
        let at_noise = f_test(&terms, &ends).unwrap();
        assert!(judge(Some(at_noise), None, &params).is_ok(), "{at_noise}");
        assert!(params.false_refusal > 0.0);
        terms[1].0 = 0.5f64.powi(2);
        let off = f_test(&terms, &ends).unwrap();
        assert!(matches!(judge(Some(off), None, &params), Err(GateRefusal::Residuals(_))), "{off}");
    }
}

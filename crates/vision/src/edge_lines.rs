//! Line matches from edge points: a model edge whose image the image's edge pixels follow, whether or not the
//! segment detector found a segment there (texture crossing an edge breaks it into pieces too short to
//! validate, a low-contrast edge stays under the detector's a-contrario floor, yet the edge pixels are there).
//!
//! Along each visible predicted edge part at least [`EdgeLineParams::min_length_px`] long, one sample every
//! pixel (at most [`EdgeLineParams::max_samples`] per part), `end_px` left out at both ends. At each sample
//! the derivative across the edge ([`crate::edgefit::derivative`]) is read at the offsets `-k..=k`
//! (`k = ceil(search_px)`, any width) along the normal; the sample has an **edge point** when the largest
//! value reaches the noise-adapted threshold strictly inside that range (sub-pixel by the parabola of
//! [`crate::edgefit::edge_peak`], the one home of that search). The part is a **line
//! match** when
//! - the edge points of the majority polarity (sign of the derivative: which side is brighter) number at least
//!   `min_points` and `min_fraction` of the samples (the edge is found along most of its length, with one
//!   polarity: a real edge between two surfaces, not texture);
//! - their total-least-squares line fits them with an RMS of at most `max_rms_px` (they are straight);
//! - that line's ends (the extreme edge points projected on it) lie within `tol_px` of the predicted edge's
//!   line, and its direction within `max_angle_deg` of it.
//!
//! Such a part fixes the same two degrees of freedom of the camera as a detected segment on it, so it counts
//! as one correspondence (`Localization::edge_lines`); a model edge counts once, however many segments and
//! edge-point lines lie on it.

use crate::edgefit::{SubPixel, edge_peak};
use crate::segments::GrayView;
use crate::wireframe::{WireframeView, parallel_edge_near};
use geometry::Point2;

/// Tuning of [`edge_lines`].
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EdgeLineParams {
    /// Shortest visible edge part, pixels.
    pub min_length_px: f64,
    /// Left out at both ends of a part (corners mix two edges), pixels.
    pub end_px: f64,
    /// Half-width of the search along the normal, pixels.
    pub search_px: f64,
    /// Most samples per edge part (spread evenly).
    pub max_samples: usize,
    /// Fewest edge points of the majority polarity.
    pub min_points: usize,
    /// Least fraction of the samples with an edge point of the majority polarity.
    pub min_fraction: f64,
    /// Largest RMS distance of the edge points to their fitted line, pixels.
    pub max_rms_px: f64,
    /// Largest angle between the fitted line and the predicted edge, degrees.
    pub max_angle_deg: f64,
}

impl Default for EdgeLineParams {
    fn default() -> Self {
        Self {
            min_length_px: 12.0,
            end_px: 3.0,
            search_px: 2.0,
            max_samples: 64,
            min_points: 8,
            min_fraction: 0.8,
            max_rms_px: 0.5,
            max_angle_deg: 4.0,
        }
    }
}

/// A bad [`EdgeLineParams`] field.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum EdgeLineError {
    /// A parameter is out of range.
    #[error("edge-line parameter `{name}` {what}")]
    BadParameter {
        /// The field name in [`EdgeLineParams`].
        name: &'static str,
        /// What is wrong with it.
        what: &'static str,
    },
}

impl EdgeLineParams {
    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), EdgeLineError> {
        let bad = |name, what| Err(EdgeLineError::BadParameter { name, what });
        let finite_at_least = |x: f64, lo: f64| x.is_finite() && x >= lo;
        if !finite_at_least(self.min_length_px, 0.0) {
            return bad("min_length_px", "must be a finite length in pixels, at least 0");
        }
        if !finite_at_least(self.end_px, 0.0) {
            return bad("end_px", "must be a finite length in pixels, at least 0");
        }
        if !(finite_at_least(self.search_px, 0.0) && self.search_px > 0.0 && self.search_px <= 32.0) {
            return bad("search_px", "must be in (0, 32] pixels");
        }
        if self.max_samples == 0 {
            return bad("max_samples", "must be at least 1");
        }
        if self.min_points < 2 {
            return bad("min_points", "must be at least 2 (a line needs two points)");
        }
        if !(self.min_fraction.is_finite() && (0.0..=1.0).contains(&self.min_fraction)) {
            return bad("min_fraction", "must be a fraction in [0, 1]");
        }
        if !(finite_at_least(self.max_rms_px, 0.0) && self.max_rms_px > 0.0) {
            return bad("max_rms_px", "must be a positive distance in pixels");
        }
        if !(self.max_angle_deg.is_finite() && self.max_angle_deg > 0.0 && self.max_angle_deg < 90.0) {
            return bad("max_angle_deg", "must be in (0, 90) degrees");
        }
        Ok(())
    }
}

/// A model edge matched by the edge points along its image.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EdgeLine {
    /// The model edge's vertices.
    pub edge: [usize; 2],
    /// The fitted line's ends (the extreme edge points projected on it), pixels.
    pub p0: Point2,
    /// Second end, pixels.
    pub p1: Point2,
    /// Edge points fitted.
    pub points: usize,
    /// RMS distance of the edge points to the fitted line, pixels.
    pub rms_px: f64,
}

/// Edge points of one sample line ([`crate::edgefit::edge_peak`] at each sample): the samples tried and
/// `(position, signed derivative)` per sample with a point.
fn part_points(
    img: &GrayView<'_>,
    l: &crate::wireframe::Lattice,
    threshold: f64,
    p: &EdgeLineParams,
    skip: impl Fn(Point2) -> bool,
) -> (usize, Vec<(Point2, f64)>) {
    // Sampled along the whole part (at most `max_samples`): a clipped part's samples beyond the image find
    // no point there, as on the whole part.
    let len = l.length_px;
    let usable = len - 2.0 * p.end_px;
    let d = l.dir;
    let n = nalgebra::Vector2::new(-d.y, d.x);
    let count = (usable.floor() as usize + 1).min(p.max_samples.max(1));
    let k = p.search_px.ceil().max(1.0) as i32;
    let mut tried = 0;
    let mut out = Vec::with_capacity(count);
    for i in 0..count {
        let q = l.at(p.end_px + usable * (i as f64 + 0.5) / count as f64);
        if skip(q) {
            continue;
        }
        tried += 1;
        if let Some((off, g)) = edge_peak(img, q, n, d, k, threshold, SubPixel::Parabola) {
            out.push((q + n * off, g));
        }
    }
    (tried, out)
}

/// Total-least-squares line through `pts`: (centroid, unit direction, RMS distance).
fn tls(pts: &[Point2]) -> (Point2, nalgebra::Vector2<f64>, f64) {
    let n = pts.len() as f64;
    let (c, [sxx, sxy, syy]) = geometry::scatter::scatter(pts);
    let theta = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let dir = nalgebra::Vector2::new(theta.cos(), theta.sin());
    let normal = nalgebra::Vector2::new(-dir.y, dir.x);
    let ss: f64 = pts.iter().map(|p| (p - c).dot(&normal).powi(2)).sum();
    (c, dir, (ss / n).sqrt())
}

/// The line matches from edge points of the predicted view (module documentation); `threshold`: the least
/// derivative across an edge, gray levels per pixel; `tol_px`: the largest distance of the fitted line's ends
/// to the predicted edge's line. One per model edge at most (its longest visible part that qualifies).
pub fn edge_lines(
    view: &WireframeView,
    img: &GrayView<'_>,
    threshold: f64,
    tol_px: f64,
    p: &EdgeLineParams,
) -> Vec<EdgeLine> {
    let cos_tol = p.max_angle_deg.to_radians().cos();
    let mut out: Vec<EdgeLine> = Vec::new();
    for (ei, e) in view.edges.iter().enumerate() {
        let l = e.lattice();
        let len = l.length_px;
        if len < p.min_length_px.max(2.0 * p.end_px + 1.0) {
            continue;
        }
        let d = l.dir;
        let nrm = nalgebra::Vector2::new(-d.y, d.x);
        let skip =
            |q: Point2| parallel_edge_near(view, ei, q, d, p.search_px + crate::edgefit::AMBIGUOUS_MARGIN_PX);
        let (tried, pts) = part_points(img, &l, threshold, p, skip);
        let pos = pts.iter().filter(|x| x.1 > 0.0).count();
        let sign = if 2 * pos >= pts.len() { 1.0 } else { -1.0 };
        let pts: Vec<Point2> = pts.iter().filter(|x| x.1 * sign > 0.0).map(|x| x.0).collect();
        if pts.len() < p.min_points.max(2) || (pts.len() as f64) < p.min_fraction * tried as f64 {
            continue;
        }
        let (c, dir, rms) = tls(&pts);
        if rms > p.max_rms_px || dir.dot(&d).abs() < cos_tol {
            continue;
        }
        let along = |q: &Point2| (q - c).dot(&dir);
        let (lo, hi) =
            pts.iter().map(along).fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), t| (a.min(t), b.max(t)));
        let (q0, q1) = (c + dir * lo, c + dir * hi);
        let off = |q: &Point2| (q - e.p0).dot(&nrm).abs();
        if off(&q0) > tol_px || off(&q1) > tol_px {
            continue;
        }
        let line = EdgeLine { edge: [e.a, e.b], p0: q0, p1: q1, points: pts.len(), rms_px: rms };
        match out.iter_mut().find(|l| l.edge == line.edge) {
            Some(l) if l.points < line.points => *l = line,
            Some(_) => {}
            None => out.push(line),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::edgefit::tests::drawn_box;
    use crate::wireframe::project_wireframe;

    #[test]
    fn bad_parameters_get_a_typed_error_naming_the_field() {
        assert_eq!(EdgeLineParams::default().validate(), Ok(()));
        let d = EdgeLineParams::default();
        let cases = [
            (EdgeLineParams { min_length_px: f64::NAN, ..d }, "min_length_px"),
            (EdgeLineParams { end_px: -1.0, ..d }, "end_px"),
            (EdgeLineParams { search_px: 0.0, ..d }, "search_px"),
            (EdgeLineParams { search_px: f64::INFINITY, ..d }, "search_px"),
            (EdgeLineParams { max_samples: 0, ..d }, "max_samples"),
            (EdgeLineParams { min_points: 1, ..d }, "min_points"),
            (EdgeLineParams { min_fraction: 1.5, ..d }, "min_fraction"),
            (EdgeLineParams { max_rms_px: 0.0, ..d }, "max_rms_px"),
            (EdgeLineParams { max_angle_deg: 90.0, ..d }, "max_angle_deg"),
        ];
        for (p, field) in cases {
            match p.validate() {
                Err(EdgeLineError::BadParameter { name, .. }) => assert_eq!(name, field),
                other => panic!("{field}: {other:?}"),
            }
        }
    }

    /// On a drawn box silhouette every silhouette edge long enough is a line match through the true camera; through a
    /// camera whose image is 2.5 px aside none is (the edge points then lie beyond the search or the
    /// tolerance), and on a blank image none is.
    #[test]
    fn drawn_edges_match_at_the_true_camera_and_not_aside() {
        let (model, truth, img, w, h) = drawn_box();
        let g = GrayView::new(w, h, &img).unwrap();
        let p = EdgeLineParams::default();
        let view = project_wireframe(&model, &truth.intrinsics, &truth.camera_T_object, 8.0).unwrap();
        let long: Vec<[usize; 2]> = view
            .edges
            .iter()
            .filter(|e| e.silhouette && (e.p1 - e.p0).norm() >= 20.0)
            .map(|e| [e.a, e.b])
            .collect();
        assert!(long.len() >= 3, "{} long edges", long.len());
        let found = edge_lines(&view, &g, 5.0, 1.0, &p);
        for e in &long {
            assert!(found.iter().any(|l| l.edge == *e), "edge {e:?} not matched: {found:?}");
        }
        for l in &found {
            assert!(l.rms_px < 0.3, "{l:?}");
        }
        let mut aside = truth;
        aside.camera_T_object.translation.vector.x += 2.5 * 0.35 / 400.0;
        let view = project_wireframe(&model, &aside.intrinsics, &aside.camera_T_object, 8.0).unwrap();
        let vertical: Vec<EdgeLine> = edge_lines(&view, &g, 5.0, 1.0, &p)
            .into_iter()
            .filter(|l| (l.p1 - l.p0).x.abs() < 0.5 * (l.p1 - l.p0).norm())
            .collect();
        assert!(vertical.is_empty(), "{vertical:?}");
        // Any search width works (a search of 9 px once turned the rule off): the true camera's edges match.
        let wide = EdgeLineParams { search_px: 9.0, ..p };
        let view = project_wireframe(&model, &truth.intrinsics, &truth.camera_T_object, 8.0).unwrap();
        let found = edge_lines(&view, &g, 5.0, 1.0, &wide);
        assert!(long.iter().all(|e| found.iter().any(|l| l.edge == *e)), "{found:?}");
        let blank = vec![128u8; w * h];
        let b = GrayView::new(w, h, &blank).unwrap();
        assert!(edge_lines(&view, &b, 5.0, 1.0, &p).is_empty());
    }
}

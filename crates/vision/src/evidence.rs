//! Verification by edge evidence measured along the projected model (moving edges, as RAPiD and later
//! model-based edge trackers), scored against the local image statistics rather than fixed fractions.
//!
//! Along each visible predicted edge part, one sample every `step_px` (at least one pixel, and at most
//! [`MAX_SAMPLES_PER_EDGE`] per edge so the cost does not grow with the resolution), `end_px` left out at
//! both ends. At each sample the derivative across the edge is read along the edge's normal over
//! `[-search_px, search_px]` (one value per pixel, from bilinear samples averaged over three positions along
//! the edge: [`crate::edgefit`]). The profile's strongest value is the sample's **peak**, kept when it is at
//! least `threshold` (the segment detector's noise-adapted gradient threshold) and oriented as the edge (the
//! gradient within 30 degrees of the normal). The peak's offset is where this sample's local edge is.
//!
//! - **Support at offset `o`**: the weighted fraction of samples whose peak lies within `window_px` of `o`.
//!   A correct hypothesis has its support at offset 0. The same wire frame with every edge moved by
//!   `shift_px` along its normal (either way) is a wrong hypothesis whose evidence comes from the same
//!   local image: texture, clutter and parallel edges put peaks there as often as at 0, the object's own
//!   edges do not. The **contrast ratio** is the support at 0 over the larger support at `+-shift_px`.
//! - **Weights**: each edge part weighs its sampled length times its face contrast, the gray difference
//!   `2 * contrast_px` either side of it over four times the threshold, clamped to `[min_weight, 1]`: an edge
//!   between two faces of similar gray counts less, it does not veto.
//!
//! A hypothesis is **accepted** when its support is at least `min_support` and its contrast ratio at least
//! `min_ratio`.

use crate::edgefit::{bilinear, derivative};
use crate::segments::GrayView;
use crate::wireframe::WireframeView;
use geometry::Point2;

/// Most samples read along one edge part.
pub const MAX_SAMPLES_PER_EDGE: usize = 48;

/// Tuning of [`measure`] and [`Evidence::accepted`].
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvidenceParams {
    /// Distance between samples along an edge, pixels (at least; see [`MAX_SAMPLES_PER_EDGE`]).
    pub step_px: f64,
    /// Left out at both ends of every edge part, pixels.
    pub end_px: f64,
    /// Half-width of the profile read along the normal, pixels.
    pub search_px: f64,
    /// Half-width of the window around an offset in which a peak counts, pixels.
    pub window_px: f64,
    /// Offset of the shifted (wrong) wire frame, pixels.
    pub shift_px: f64,
    /// Distance either side of the edge at which the face grays are read, pixels.
    pub contrast_px: f64,
    /// Smallest weight of an edge part's samples (relative to a high-contrast edge).
    pub min_weight: f64,
    /// Least support at offset 0 of an accepted hypothesis.
    pub min_support: f64,
    /// Least contrast ratio of an accepted hypothesis.
    pub min_ratio: f64,
    /// Least fraction of the whole visible wire frame on image edges of the predicted direction
    /// ([`crate::matching::gradient_support`], one sample per pixel, unweighted) of an accepted hypothesis: a
    /// model that shares most of its edges with another object's (a wedge in an L block) is refused by
    /// the edges it does not share.
    pub min_gradient_support: f64,
    /// Shortest interior edge part that can be contradicted, pixels.
    pub contradiction_px: f64,
    /// Least supported fraction of an interior edge part that is not contradicted.
    pub contradiction_support: f64,
}

impl Default for EvidenceParams {
    fn default() -> Self {
        Self {
            step_px: 1.0,
            end_px: 2.5,
            search_px: 7.0,
            window_px: 1.0,
            shift_px: 4.0,
            contrast_px: 2.5,
            min_weight: 0.25,
            min_support: 0.7,
            min_ratio: 3.0,
            min_gradient_support: 0.94,
            contradiction_px: 10.0,
            contradiction_support: 0.25,
        }
    }
}

/// The edge evidence of one hypothesis ([`measure`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Evidence {
    /// Weighted fraction of the samples with their peak at the predicted edge.
    pub support: f64,
    /// The larger weighted fraction with the peak at `+-shift_px` (the shifted wire frame's support).
    pub shifted: f64,
    /// Sum of the weights (pixels of contrast-weighted edge length).
    pub weight: f64,
    /// Samples read.
    pub samples: usize,
    /// Interior (not silhouette) edge parts at least `contradiction_px` long with less than
    /// `contradiction_support` of their samples supported.
    pub contradicted: usize,
}

impl Evidence {
    /// Support over the shifted wire frame's support (infinite when the latter is 0 and the former is not).
    pub fn ratio(&self) -> f64 {
        if self.shifted > 0.0 {
            self.support / self.shifted
        } else if self.support > 0.0 {
            f64::INFINITY
        } else {
            0.0
        }
    }

    /// The acceptance test of the module documentation.
    pub fn accepted(&self, p: &EvidenceParams) -> bool {
        self.samples > 0
            && self.contradicted == 0
            && self.support >= p.min_support
            && self.ratio() >= p.min_ratio
    }
}

/// The peak of one sample's profile: its offset along the normal, None when it is weak or misoriented.
fn peak(
    img: &GrayView<'_>,
    q: Point2,
    n: nalgebra::Vector2<f64>,
    d: nalgebra::Vector2<f64>,
    k: i32,
    threshold: f64,
) -> Option<f64> {
    let mut best = (0.0f64, 0i32);
    for s in -k..=k {
        let g = derivative(img, q + n * s as f64, n, d)?.abs();
        if g > best.0 {
            best = (g, s);
        }
    }
    if best.0 < threshold {
        return None;
    }
    // Orientation: the derivative along the edge at the peak is small against the one across it.
    let at = q + n * best.1 as f64;
    let along = derivative(img, at, d, n)?.abs();
    (along <= best.0 * 30f64.to_radians().tan() + 0.5 * threshold).then_some(best.1 as f64)
}

/// The edge evidence of the predicted wire frame `view` in `img` (module documentation); `threshold`: the
/// least derivative across an edge, gray levels per pixel.
pub fn measure(view: &WireframeView, img: &GrayView<'_>, threshold: f64, p: &EvidenceParams) -> Evidence {
    let k = p.search_px.round().max(1.0) as i32;
    let mut ev = Evidence::default();
    let (mut at0, mut plus, mut minus) = (0.0, 0.0, 0.0);
    for e in &view.edges {
        let len = (e.p1 - e.p0).norm();
        let usable = len - 2.0 * p.end_px;
        if usable < p.step_px {
            continue;
        }
        let dir = (e.p1 - e.p0) / len;
        let n = nalgebra::Vector2::new(-dir.y, dir.x);
        let count = ((usable / p.step_px).floor() as usize + 1).min(MAX_SAMPLES_PER_EDGE);
        let pos = |i: usize| e.p0 + dir * (p.end_px + usable * (i as f64 + 0.5) / count as f64);
        let mut diff = 0.0;
        let mut read = 0usize;
        let mut offsets = Vec::with_capacity(count);
        for i in 0..count {
            let q = pos(i);
            let (Some(a), Some(b)) =
                (bilinear(img, q + n * p.contrast_px), bilinear(img, q - n * p.contrast_px))
            else {
                continue;
            };
            diff += a - b;
            read += 1;
            offsets.push(peak(img, q, n, dir, k, threshold));
        }
        if read == 0 {
            continue;
        }
        let contrast = (diff / read as f64).abs();
        let w = (contrast / (4.0 * threshold.max(1e-6))).clamp(p.min_weight, 1.0) * usable / read as f64;
        let near = |o: f64, c: f64| (o - c).abs() <= p.window_px;
        let on = offsets.iter().filter(|o| o.is_some_and(|o| near(o, 0.0))).count();
        if !e.silhouette
            && usable >= p.contradiction_px
            && (on as f64) < p.contradiction_support * read as f64
        {
            ev.contradicted += 1;
        }
        for o in offsets {
            ev.samples += 1;
            ev.weight += w;
            let Some(o) = o else { continue };
            at0 += if near(o, 0.0) { w } else { 0.0 };
            plus += if near(o, p.shift_px) { w } else { 0.0 };
            minus += if near(o, -p.shift_px) { w } else { 0.0 };
        }
    }
    if ev.weight > 0.0 {
        ev.support = at0 / ev.weight;
        ev.shifted = plus.max(minus) / ev.weight;
    }
    ev
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camfit::PinholeView;
    use crate::edgefit::tests::draw;
    use crate::wireframe::project_wireframe;
    use geometry::Pose;
    use geometry::camera::Intrinsics;
    use geometry::polyhedron::Polyhedron;

    const W: usize = 200;
    const H: usize = 160;

    fn truth() -> PinholeView {
        let r = nalgebra::UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.2);
        PinholeView {
            intrinsics: Intrinsics::centred(300.0, W as u32, H as u32),
            camera_T_object: Pose::from_parts(nalgebra::Translation3::new(0.003, -0.002, 0.35), r),
        }
    }

    fn view_of(cam: &PinholeView, model: &Polyhedron) -> WireframeView {
        project_wireframe(model, &cam.intrinsics, &cam.camera_T_object, 8.0).unwrap()
    }

    #[test]
    fn the_true_wire_frame_is_accepted_and_a_shifted_one_is_not() {
        let model = Polyhedron::builtin("box").unwrap();
        let img = draw(&truth(), &model, W, H);
        let g = GrayView::new(W, H, &img).unwrap();
        let p = EvidenceParams::default();
        let at = measure(&view_of(&truth(), &model), &g, 10.0, &p);
        assert!(at.support > 0.95 && at.shifted < 0.05 && at.accepted(&p), "{at:?}");
        // 3 px to the side (1 cm at 0.35 m and 300 px... 0.0035 m): the vertical edges leave their peaks.
        let off = PinholeView {
            camera_T_object: Pose::translation(0.0035, 0.0035, 0.0) * truth().camera_T_object,
            ..truth()
        };
        let e = measure(&view_of(&off, &model), &g, 10.0, &p);
        assert!(e.support < 0.2 && !e.accepted(&p), "{e:?}");
    }

    #[test]
    fn clutter_is_refused_and_a_low_contrast_edge_weighs_less_without_vetoing() {
        let model = Polyhedron::builtin("box").unwrap();
        let view = view_of(&truth(), &model);
        let p = EvidenceParams::default();
        // Clutter: 3 x 3 px blocks of pseudo-random gray.
        let mut img = vec![0u8; W * H];
        for (i, px) in img.iter_mut().enumerate() {
            let (u, v) = ((i % W) / 3, (i / W) / 3);
            let x = ((u as u32 * 7919 + v as u32 * 104729) ^ 0x9e37).wrapping_mul(2654435761);
            *px = (x >> 24) as u8;
        }
        let g = GrayView::new(W, H, &img).unwrap();
        let e = measure(&view, &g, 10.0, &p);
        assert!(!e.accepted(&p) && e.ratio() < 2.0, "{e:?}");
        // The object 200 on 60 against 66 on 60 (threshold 2: face contrast 6 over 4 x 2): the same support,
        // three quarters of the weight.
        let hi = draw(&truth(), &model, W, H);
        let lo: Vec<u8> = hi.iter().map(|&v| 60 + ((v as u32 - 60) * 6 / 140) as u8).collect();
        let (gh, gl) = (GrayView::new(W, H, &hi).unwrap(), GrayView::new(W, H, &lo).unwrap());
        let (eh, el) = (measure(&view, &gh, 2.0, &p), measure(&view, &gl, 2.0, &p));
        assert!(el.accepted(&p) && el.support > 0.95, "{el:?}");
        assert!(el.weight < 0.8 * eh.weight, "{} vs {}", el.weight, eh.weight);
    }
}

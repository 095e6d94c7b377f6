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
            min_support: 0.6,
            min_ratio: 3.0,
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
        self.samples > 0 && self.support >= p.min_support && self.ratio() >= p.min_ratio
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

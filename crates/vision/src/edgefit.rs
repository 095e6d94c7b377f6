//! The final fit to every edge pixel (moving edges, as RAPiD and later model-based edge trackers): along each
//! visible predicted edge, one sample per `step_px`; at each sample the image is searched along the edge's
//! normal, within `search_px`, for the largest derivative across the edge (bilinear samples half a pixel
//! either side, averaged over three positions along the edge). A sample whose maximum is at least `threshold`
//! and not at the end of the search range is an **edge point**, placed at sub-pixel precision by
//! [`edge_peak`]; its distance to the image of the model edge's line is one residual of the camera fit
//! ([`crate::camfit::fit_view`], Huber weights).
//!
//! **Sub-pixel position** ([`edge_peak`], [`SubPixel`]): the parabola goes through the three
//! signed derivative samples around the largest. On an ideal anti-aliased step its estimate depends on the
//! edge's phase with respect to the pixel grid, by up to 0.17 px on one point and 0.14 px on the mean of an
//! edge's points; [`SubPixel::Centroid`] (the centroid of the profile about the estimate, iterated) has no
//! such bias, at most 0.03 px on the mean (unit test `the_centroid_has_no_phase_bias_where_the_parabola_has`).
//! It is not the default: at the true camera in the simulator's frames its points are 1.4-2x as far from the
//! true edges (RMS 0.08-0.18 px against 0.04-0.11 over nine cases; where no other image edge lies within the
//! search, the largest edge mean 0.07-0.28 px against 0.05-0.14, of the same sign as the parabola's: the
//! profiles there are not symmetric; not traced further), and on the independent scenes the goal errors are
//! the same (docs/localization.md). Those comparisons were at the true camera, where a sample falls on each
//! edge and the parabola has no bias; searched from anywhere else, the parabola's estimate is pulled towards
//! the search's sample grid, so its edge points follow the predicted wire frame and a fit to them stays near
//! its start. [`SubPixel::Recentred`] (the parabola read again about its estimate) has no such pull
//! ([`crate::matching::MatchParams::final_fit_subpixel`], not the default: docs/localization.md).
//!
//! Samples whose search comes near another predicted edge part (a corner, or the other edge of a thin
//! face) are left out ([`EdgeSearch::skip_ambiguous`]), and [`refine`] may search again around its own fit
//! ([`FinalFit::passes`]). Measured at the true camera (docs/localization.md, "Bias of the edge points"), the
//! points of area-sampled silhouettes lie within 0.01 px of their edges on average; the offsets that remain
//! come from how an image was drawn (creases and contact edges composited by the simulator's renderer,
//! silhouettes dilated by the independent generator's polygon fill), not from the estimator.
//!
//! An edge part whose points' median derivative is under [`EdgeSearch::min_edge_contrast`] gives none: the
//! position error of an edge point grows as the noise over the step's contrast, and a face with nearly the
//! background's gray passes the threshold at some samples with points far from its edge (unit test
//! `weak_steps_give_points_off_their_edge_and_the_contrast_floor_drops_them`; docs/localization.md, "The
//! contrast floor of the edge points").
//!
//! Noise model: each edge point's position across the edge has an independent error of standard deviation
//! `sigma_e` (image noise over the edge's contrast, JPEG, blur asymmetry), with outliers (clutter edges
//! within the search range) handled by the Huber weights. With `n` edge points the camera's error falls as
//! `sigma_e / sqrt(n)` against `sigma_v` over `sqrt(4-9)` vertices for the vertex-only fit.

use crate::camfit::{FocalPrior, LineObs, PinholeView, PointObs, fit_view_prior};
use crate::segments::GrayView;
use crate::wireframe::{WireframeView, project_wireframe};
use geometry::Point2;
use geometry::polyhedron::Polyhedron;
use nalgebra::Vector2;

/// Margin beyond the search range within which another predicted edge of about the same direction makes a
/// sample ambiguous (left out), pixels.
pub const AMBIGUOUS_MARGIN_PX: f64 = 1.5;

/// Tuning of [`edge_points`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EdgeSearch {
    /// Distance between samples along an edge, pixels.
    pub step_px: f64,
    /// Half-width of the search along the normal, pixels.
    pub search_px: f64,
    /// Left out at both ends of every visible edge part (corners mix two edges), pixels.
    pub end_px: f64,
    /// Smallest derivative across the edge, gray levels per pixel.
    pub threshold: f64,
    /// Leave out the samples within `search_px` + [`AMBIGUOUS_MARGIN_PX`] of another predicted edge part, of
    /// any direction: a parallel edge's image could be taken for this one's (a thin face), and near a corner
    /// the other edge's derivative profile overlaps this one's within the search (the mean offset of a short
    /// edge beside an acute corner reached 0.4 px).
    pub skip_ambiguous: bool,
    /// The sub-pixel estimator of each edge point ([`edge_peak`]).
    pub estimator: SubPixel,
    /// Smallest median derivative of an edge part's points, gray levels per pixel (0: none): the points of a
    /// part whose median is under it are left out, since a step of a few gray levels under the image noise
    /// passes `threshold` at some samples and its points lie far from the edge (the largest derivative within
    /// the search is as often the noise's as the step's).
    pub min_edge_contrast: f64,
}

/// The bilinear gray at `p` (pixels); None where its four pixels leave the image.
#[inline]
pub(crate) fn bilinear(img: &GrayView<'_>, p: Point2) -> Option<f64> {
    let (w, h) = (img.width() as f64, img.height() as f64);
    if !(p.x >= 0.0 && p.y >= 0.0 && p.x < w - 1.0 && p.y < h - 1.0) {
        return None;
    }
    // Truncation is the floor here (both coordinates are non-negative), without a libm call.
    let (x0, y0) = (p.x as usize, p.y as usize);
    let (fx, fy) = (p.x - x0 as f64, p.y - y0 as f64);
    let [r0, r1] = img.quad(x0, y0)?;
    let top = r0[0] as f64 * (1.0 - fx) + r0[1] as f64 * fx;
    let bottom = r1[0] as f64 * (1.0 - fx) + r1[1] as f64 * fx;
    Some(top * (1.0 - fy) + bottom * fy)
}

/// The derivative across the edge (normal `n`, tangent `d`) at `q`, averaged over three positions along it.
pub(crate) fn derivative(
    img: &GrayView<'_>,
    q: Point2,
    n: nalgebra::Vector2<f64>,
    d: nalgebra::Vector2<f64>,
) -> Option<f64> {
    let mut s = 0.0;
    for t in [-1.0, 0.0, 1.0] {
        let c = q + d * t;
        s += bilinear(img, c + n * 0.5)? - bilinear(img, c - n * 0.5)?;
    }
    Some(s / 3.0)
}

/// Longest profile [`derivative_profile`] reads with shared samples, offsets either side.
const MAX_SHARED_PROFILE: i32 = 31;

/// [`derivative`] at `q + s n` for `s = -k..=k`, into `out[..2 k + 1]`; None when a read leaves the image
/// (or `out` is too short). Neighbouring offsets share their bilinear reads (the far side of one is the near
/// side of the next): half the reads of [`derivative`] at each offset, the same values to rounding.
pub(crate) fn derivative_profile(
    img: &GrayView<'_>,
    q: Point2,
    (n, d): (nalgebra::Vector2<f64>, nalgebra::Vector2<f64>),
    k: i32,
    out: &mut [f64],
) -> Option<()> {
    let m = (2 * k + 1).max(0) as usize;
    if out.len() < m {
        return None;
    }
    if k > MAX_SHARED_PROFILE {
        for (o, s) in out.iter_mut().zip(-k..=k) {
            *o = derivative(img, q + n * s as f64, n, d)?;
        }
        return Some(());
    }
    // A short profile's reads on a short buffer: zeroing the longest one's 64 values took a `memset` per
    // profile.
    if m < SHORT_PROFILE_READS {
        shared_profile::<SHORT_PROFILE_READS>(img, q, (n, d), k, &mut out[..m])
    } else {
        shared_profile::<{ (2 * MAX_SHARED_PROFILE + 2) as usize }>(img, q, (n, d), k, &mut out[..m])
    }
}

/// Reads of the buffer of a short profile of [`derivative_profile`] (up to 7 px either side).
const SHORT_PROFILE_READS: usize = 16;

/// [`derivative_profile`]'s shared reads into `out` (`2 k + 1` values, `2 k + 2 <= N`): the three lines'
/// differences summed from 0 in order, then divided by 3.
fn shared_profile<const N: usize>(
    img: &GrayView<'_>,
    q: Point2,
    (n, d): (nalgebra::Vector2<f64>, nalgebra::Vector2<f64>),
    k: i32,
    out: &mut [f64],
) -> Option<()> {
    let mut reads = [0.0f64; N];
    for (i, t) in [-1.0, 0.0, 1.0].into_iter().enumerate() {
        let (c, kf, line) = (q + d * t, k as f64, &mut reads[..out.len() + 1]);
        line_reads(img, c, n, kf, line)?;
        for (j, o) in out.iter_mut().enumerate() {
            // `0.0 + x` is not `x` for `x = -0.0`: the first line adds to 0 as the others add to it.
            let base = if i == 0 { 0.0 } else { *o };
            *o = base + (reads[j + 1] - reads[j]);
        }
    }
    out.iter_mut().for_each(|o| *o /= 3.0);
    Some(())
}

/// [`bilinear`] at `c + n (j - k - 0.5)` for `j = 0..reads.len()` (the reads of [`derivative_profile`] along
/// one line), the same values bit for bit; None when one leaves the image. Each coordinate of the read point,
/// rounding included, is monotone in the offset, so the line's two ends bound every read: one image test per
/// line, and each read's 2x2 pixels are one slice. With AVX2, four reads at a time: the same operations in
/// the same order (no fused multiply-add), so the same values.
fn line_reads(img: &GrayView<'_>, c: Point2, n: Vector2<f64>, k: f64, reads: &mut [f64]) -> Option<()> {
    let Some(last) = reads.len().checked_sub(1) else {
        return Some(());
    };
    let (w, h) = (img.width() as f64, img.height() as f64);
    let inside = |p: Point2| p.x >= 0.0 && p.y >= 0.0 && p.x < w - 1.0 && p.y < h - 1.0;
    if !(inside(line_point(c, n, k, 0)) && inside(line_point(c, n, k, last))) {
        return None;
    }
    #[cfg(target_arch = "x86_64")]
    if geometry::simd::avx2_fma() {
        // SAFETY: the CPU supports AVX2 (`avx2_fma` checked it just above).
        return unsafe { avx2::line_reads(img, c, n, k, reads) };
    }
    portable_line_reads(img, c, n, k, reads)
}

/// [`line_reads`] after its image test, one read at a time.
fn portable_line_reads(
    img: &GrayView<'_>,
    c: Point2,
    n: Vector2<f64>,
    k: f64,
    reads: &mut [f64],
) -> Option<()> {
    for (j, r) in reads.iter_mut().enumerate() {
        *r = read_inside(img, line_point(c, n, k, j))?;
    }
    Some(())
}

/// The `j`-th read point of [`line_reads`], `c + n (j - k - 0.5)`.
#[inline(always)]
fn line_point(c: Point2, n: Vector2<f64>, k: f64, j: usize) -> Point2 {
    c + n * (j as f64 - k - 0.5)
}

/// [`bilinear`] at `p`, known to lie inside the image (None only if the view's data were short).
#[inline(always)]
fn read_inside(img: &GrayView<'_>, p: Point2) -> Option<f64> {
    // Truncation is the floor here (both coordinates are non-negative), as in `bilinear`.
    let (x0, y0) = (p.x as usize, p.y as usize);
    let (fx, fy) = (p.x - x0 as f64, p.y - y0 as f64);
    let stride = img.stride();
    let i = y0 * stride + x0;
    let px = img.data().get(i..i + stride + 2)?;
    let top = px[0] as f64 * (1.0 - fx) + px[1] as f64 * fx;
    let bottom = px[stride] as f64 * (1.0 - fx) + px[stride + 1] as f64 * fx;
    Some(top * (1.0 - fy) + bottom * fy)
}

/// [`line_reads`] four reads at a time.
#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::{GrayView, Point2, Vector2, line_point, read_inside};
    use std::arch::x86_64::*;

    /// [`super::line_reads`] after its image test: the points, their truncation, fractions and the blend in
    /// 4-lane vectors, the 2x2 pixels read one by one.
    #[target_feature(enable = "avx2")]
    pub(super) fn line_reads(
        img: &GrayView<'_>,
        c: Point2,
        n: Vector2<f64>,
        k: f64,
        reads: &mut [f64],
    ) -> Option<()> {
        let (data, stride) = (img.data(), img.stride());
        let (cx, cy, nx, ny) =
            (_mm256_set1_pd(c.x), _mm256_set1_pd(c.y), _mm256_set1_pd(n.x), _mm256_set1_pd(n.y));
        let (kv, half, one) = (_mm256_set1_pd(k), _mm256_set1_pd(0.5), _mm256_set1_pd(1.0));
        let mut chunks = reads.chunks_exact_mut(4);
        let mut j = 0usize;
        for out in &mut chunks {
            let jv = _mm256_setr_pd(j as f64, (j + 1) as f64, (j + 2) as f64, (j + 3) as f64);
            // `c + n (j - k - 0.5)`, as `line_point`.
            let s = _mm256_sub_pd(_mm256_sub_pd(jv, kv), half);
            let (x, y) = (_mm256_add_pd(cx, _mm256_mul_pd(nx, s)), _mm256_add_pd(cy, _mm256_mul_pd(ny, s)));
            // Inside the image, so truncation toward zero in 32 bits is the floor.
            let (x0, y0) = (_mm256_cvttpd_epi32(x), _mm256_cvttpd_epi32(y));
            let fx = _mm256_sub_pd(x, _mm256_cvtepi32_pd(x0));
            let fy = _mm256_sub_pd(y, _mm256_cvtepi32_pd(y0));
            let (mut xs, mut ys) = ([0i32; 4], [0i32; 4]);
            // SAFETY: each array holds 16 bytes; the stores are unaligned.
            unsafe {
                _mm_storeu_si128(xs.as_mut_ptr() as *mut __m128i, x0);
                _mm_storeu_si128(ys.as_mut_ptr() as *mut __m128i, y0);
            }
            let mut q = [[0i32; 4]; 4];
            for l in 0..4 {
                let i = ys[l] as usize * stride + xs[l] as usize;
                let px = data.get(i..i + stride + 2)?;
                (q[0][l], q[1][l], q[2][l], q[3][l]) =
                    (px[0] as i32, px[1] as i32, px[stride] as i32, px[stride + 1] as i32);
            }
            // SAFETY: each row of `q` holds 16 bytes; the loads are unaligned.
            let [p00, p01, p10, p11] =
                q.map(|row| _mm256_cvtepi32_pd(unsafe { _mm_loadu_si128(row.as_ptr() as *const __m128i) }));
            let (gx, gy) = (_mm256_sub_pd(one, fx), _mm256_sub_pd(one, fy));
            let top = _mm256_add_pd(_mm256_mul_pd(p00, gx), _mm256_mul_pd(p01, fx));
            let bottom = _mm256_add_pd(_mm256_mul_pd(p10, gx), _mm256_mul_pd(p11, fx));
            let r = _mm256_add_pd(_mm256_mul_pd(top, gy), _mm256_mul_pd(bottom, fy));
            // SAFETY: `out` holds 4 f64; the store is unaligned.
            unsafe { _mm256_storeu_pd(out.as_mut_ptr(), r) };
            j += 4;
        }
        for r in chunks.into_remainder() {
            *r = read_inside(img, line_point(c, n, k, j))?;
            j += 1;
        }
        Some(())
    }
}

/// Half-width of the centroid window of [`SubPixel::Centroid`], pixels.
pub const CENTROID_HALF_WIDTH: i32 = 1;
/// Centroid iterations of [`SubPixel::Centroid`] (a third moves the estimate by under 0.01 px on ideal steps).
pub const CENTROID_ITERATIONS: usize = 3;

/// The sub-pixel estimator of [`edge_peak`] (module documentation).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SubPixel {
    /// The parabola through the three derivative samples around the largest (signed: a neighbour of the
    /// opposite polarity lowers the fit, it does not raise it).
    Parabola,
    /// The centroid of the derivative profile over `±`[`CENTROID_HALF_WIDTH`] px about the estimate, iterated
    /// [`CENTROID_ITERATIONS`] times from the parabola: no phase bias on a symmetric profile.
    Centroid,
    /// The parabola re-centred: the three derivative samples are read again about the estimate and the
    /// parabola's vertex taken from them, up to [`RECENTRED_ITERATIONS`] times (until it moves under
    /// [`RECENTRED_TOLERANCE_PX`]). Its fixed point, where the derivative one pixel either side is equal,
    /// does not depend on where the search started (the parabola's estimate from a fixed grid is pulled
    /// towards the grid's samples).
    Recentred,
}

/// Re-centrings of [`SubPixel::Recentred`] at most.
pub const RECENTRED_ITERATIONS: usize = 30;
/// [`SubPixel::Recentred`] stops when a re-centring moves the estimate by less than this, pixels.
pub const RECENTRED_TOLERANCE_PX: f64 = 1e-3;

/// The vertex offset of the parabola through `(-1, a)`, `(0, b)`, `(1, c)` (0 when it has no maximum).
#[inline]
fn parabola_vertex(a: f64, b: f64, c: f64) -> f64 {
    let den = a - 2.0 * b + c;
    if den < 0.0 { 0.5 * (a - c) / den } else { 0.0 }
}

/// The edge across the normal `n` (tangent `d`) near `q`: the derivative across the edge
/// ([`derivative`]) is read at the offsets `-k..=k` px along `n`; when its largest magnitude reaches
/// `threshold` strictly inside that range, the edge's sub-pixel offset along `n` by `estimator` and the
/// signed derivative at the largest sample. None when a sample falls outside the image, the maximum is at an
/// end or under `threshold`, or the estimate leaves the search range.
pub fn edge_peak(
    img: &GrayView<'_>,
    q: Point2,
    n: nalgebra::Vector2<f64>,
    d: nalgebra::Vector2<f64>,
    k: i32,
    threshold: f64,
    estimator: SubPixel,
) -> Option<(f64, f64)> {
    let m = (2 * k + 1).max(0) as usize;
    if m < 3 {
        return None;
    }
    let (mut near, mut far) = ([0.0f64; (2 * MAX_SHARED_PROFILE + 1) as usize], Vec::new());
    let g: &mut [f64] = if m <= near.len() {
        &mut near[..m]
    } else {
        far.resize(m, 0.0);
        &mut far
    };
    derivative_profile(img, q, (n, d), k, g)?;
    // The largest magnitude (the first of equals) and its two neighbours.
    let j = (0..m).fold(0, |b, j| if g[j].abs() > g[b].abs() { j } else { b });
    let gbest = g[j];
    if gbest.abs() < threshold || j == 0 || j + 1 == m {
        return None;
    }
    let (best, left, right) = (j as i32 - k, g[j - 1], g[j + 1]);
    let sign = gbest.signum();
    let mut x = best as f64 + parabola_vertex(left * sign, gbest.abs(), right * sign);
    if estimator == SubPixel::Recentred {
        for _ in 0..RECENTRED_ITERATIONS {
            let at = |s: f64| derivative(img, q + n * (x + s), n, d).map(|g| g * sign);
            let step = parabola_vertex(at(-1.0)?, at(0.0)?, at(1.0)?);
            x += step.clamp(-0.5, 0.5);
            if step.abs() < RECENTRED_TOLERANCE_PX {
                break;
            }
        }
    }
    let iterations = if estimator == SubPixel::Centroid { CENTROID_ITERATIONS } else { 0 };
    for _ in 0..iterations {
        let (mut sum, mut moment) = (0.0, 0.0);
        for j in -CENTROID_HALF_WIDTH..=CENTROID_HALF_WIDTH {
            let g = derivative(img, q + n * (x + j as f64), n, d)? * gbest.signum();
            sum += g;
            moment += g * j as f64;
        }
        if sum <= 0.0 {
            return None;
        }
        x += moment / sum;
    }
    (x.abs() < k as f64).then_some((x, gbest))
}

/// Edge points along the visible edges of `view` (module documentation), as line observations of the model
/// edges (both ends of each observation at the edge point).
pub fn edge_points(
    model: &Polyhedron,
    view: &WireframeView,
    img: &GrayView<'_>,
    p: &EdgeSearch,
) -> Vec<LineObs> {
    let v = model.vertices();
    let (mut out, mut contrast) = (Vec::new(), Vec::new());
    let k = p.search_px.ceil().max(1.0) as i32;
    // Only the samples whose profiles can lie in the image are visited: at most one per step along the
    // image's diagonal for each part, whatever the view.
    let within = Some(crate::wireframe::image_box((img.width() as u32, img.height() as u32), k as f64 + 3.0));
    for (ei, e) in view.edges.iter().enumerate() {
        // Sampled along the whole part this one was clipped from (the same samples in the image).
        let l = e.lattice();
        let len = l.length_px;
        if len < 2.0 * p.end_px + p.step_px {
            continue;
        }
        let d = l.dir;
        let n = nalgebra::Vector2::new(-d.y, d.x);
        let samples = ((len - 2.0 * p.end_px) / p.step_px).floor() as usize;
        let x = |i: usize| p.end_px + i as f64 * p.step_px;
        let first = out.len();
        contrast.clear();
        for i in l.indices(samples.saturating_add(1), x, within) {
            let q = l.at(x(i));
            if p.skip_ambiguous
                && crate::wireframe::edge_distance(view, ei, q, None) <= p.search_px + AMBIGUOUS_MARGIN_PX
            {
                continue;
            }
            let Some((off, g)) = edge_peak(img, q, n, d, k, p.threshold, p.estimator) else {
                continue;
            };
            let at = q + n * off;
            out.push(LineObs { a: v[e.a], b: v[e.b], p0: at, p1: at });
            contrast.push(g.abs());
        }
        if p.min_edge_contrast > 0.0 && !contrast.is_empty() {
            let mid = contrast.len() / 2;
            if *contrast.select_nth_unstable_by(mid, f64::total_cmp).1 < p.min_edge_contrast {
                out.truncate(first);
            }
        }
    }
    out
}

/// The settings of [`refine`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FinalFit<'a> {
    /// The edge point search.
    pub search: EdgeSearch,
    /// Huber threshold of the camera fit, pixels.
    pub huber_px: f64,
    /// Passes (at least 1): each after the first searches the edge points again around the wire frame of
    /// the previous pass's camera and refits from it.
    pub passes: usize,
    /// Optional prior on the focal length.
    pub prior: Option<&'a FocalPrior>,
}

/// The camera refitted to the vertex matches, the given line observations (for example matched segments)
/// and every edge point found around its predicted wire frame (`view`, through `cam`), with an optional prior
/// on the focal length, with the line observations the last pass used (edge points, then `segments`); None
/// when fewer than 12 edge points are found or the fit fails in the first pass (a later pass that fails
/// keeps the previous one's). `collinear_tol_deg`: of the wire frames of later passes.
#[allow(clippy::too_many_arguments)]
pub fn refine(
    model: &Polyhedron,
    cam: &PinholeView,
    view: &WireframeView,
    matches: &[(usize, Point2)],
    segments: &[LineObs],
    img: &GrayView<'_>,
    fit: &FinalFit<'_>,
    collinear_tol_deg: f64,
) -> Option<(PinholeView, Vec<LineObs>)> {
    let pts: Vec<PointObs> =
        matches.iter().map(|&(i, image)| PointObs { object: model.vertices()[i], image }).collect();
    let mut out: Option<(PinholeView, Vec<LineObs>)> = None;
    for _ in 0..fit.passes.max(1) {
        let moved;
        let (start, v) = match &out {
            None => (cam, view),
            Some((c, _)) => {
                let Ok(w) = project_wireframe(model, &c.intrinsics, &c.camera_T_object, collinear_tol_deg)
                else {
                    break;
                };
                moved = w;
                (c, &moved)
            }
        };
        let mut lines = edge_points(model, v, img, &fit.search);
        if lines.len() < 12 {
            break;
        }
        lines.extend_from_slice(segments);
        let Some(next) = fit_view_prior(&pts, &lines, start, fit.huber_px, 20, fit.prior) else { break };
        out = Some((next, lines));
    }
    out
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use geometry::Pose;
    use geometry::camera::Intrinsics;

    /// The profile with shared reads gives [`derivative`] at every offset (to rounding), at any direction and
    /// sub-pixel position, and None where a read leaves the image.
    #[test]
    fn shared_profile_reads_equal_the_derivative_at_each_offset() {
        let (w, h) = (64usize, 48usize);
        let img: Vec<u8> = (0..w * h).map(|i| ((i * 7919 + (i / w) * 31) % 251) as u8).collect();
        let g = GrayView::new(w, h, &img).unwrap();
        for (i, k) in [0, 2, 7, 20, 40].into_iter().enumerate() {
            let a = 0.37 + i as f64;
            let d = nalgebra::Vector2::new(a.cos(), a.sin());
            let n = nalgebra::Vector2::new(-d.y, d.x);
            let q = Point2::new(31.3 + 0.1 * i as f64, 23.7);
            let mut out = vec![0.0; 2 * k as usize + 1];
            let inside = k <= 20;
            assert_eq!(derivative_profile(&g, q, (n, d), k, &mut out).is_some(), inside, "k {k}");
            if inside {
                for (o, s) in out.iter().zip(-k..=k) {
                    let want = derivative(&g, q + n * s as f64, n, d).unwrap();
                    assert!((o - want).abs() < 1e-9, "k {k}, offset {s}: {o} vs {want}");
                }
            }
        }
        let mut short = [0.0; 4];
        let (n, d) = (nalgebra::Vector2::new(0.0, 1.0), nalgebra::Vector2::new(1.0, 0.0));
        assert!(derivative_profile(&g, Point2::new(30.0, 20.0), (n, d), 2, &mut short).is_none());
    }

    /// The profile as it was computed before one image test per line: every read through [`bilinear`].
    fn profile_read_by_read(
        img: &GrayView<'_>,
        q: Point2,
        n: Vector2<f64>,
        d: Vector2<f64>,
        k: i32,
    ) -> Option<Vec<f64>> {
        let m = (2 * k + 1) as usize;
        let (mut out, mut reads) = (vec![0.0; m], vec![0.0; m + 1]);
        for t in [-1.0, 0.0, 1.0] {
            let c = q + d * t;
            for (j, r) in reads.iter_mut().enumerate() {
                *r = bilinear(img, c + n * (j as f64 - k as f64 - 0.5))?;
            }
            for (j, o) in out.iter_mut().enumerate() {
                *o += reads[j + 1] - reads[j];
            }
        }
        out.iter_mut().for_each(|o| *o /= 3.0);
        Some(out)
    }

    /// One image test per line gives the same profile, bit for bit, as testing every read, and None exactly
    /// where a read leaves the image: random points over the whole image and beyond its borders (a padded
    /// stride too), every direction, offsets 0-31 px (the short and the long read buffer), into a profile
    /// buffer that starts as NaN (every value is written).
    #[test]
    fn line_reads_equal_the_read_by_read_profile_bit_for_bit() {
        let (w, h, stride) = (53usize, 41usize, 60usize);
        let img: Vec<u8> = (0..h * stride).map(|i| ((i * 7919 + (i / stride) * 31) % 251) as u8).collect();
        let g = GrayView::with_stride(w, h, stride, &img).unwrap();
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut uniform = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let (mut some, mut none) = (0, 0);
        for _ in 0..20_000 {
            let q = Point2::new(uniform() * 70.0 - 8.0, uniform() * 58.0 - 8.0);
            let a = uniform() * std::f64::consts::TAU;
            let d = Vector2::new(a.cos(), a.sin());
            let n = Vector2::new(-d.y, d.x);
            let k = (uniform() * 32.0) as i32;
            let mut out = vec![f64::NAN; 2 * k as usize + 1];
            let got = derivative_profile(&g, q, (n, d), k, &mut out).map(|()| out);
            let want = profile_read_by_read(&g, q, n, d, k);
            match (&got, &want) {
                (Some(a), Some(b)) => {
                    some += 1;
                    assert!(a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits()), "{q:?} {a:?} {b:?}");
                }
                (None, None) => none += 1,
                _ => panic!("{q:?}, k {k}: {got:?} vs {want:?}"),
            }
            // The portable reads (the path without AVX2) give the same reads as `bilinear` one by one.
            let c = q + d * (uniform() * 2.0 - 1.0);
            let mut line = vec![0.0; 2 * k as usize + 2];
            let inside = (0..line.len()).all(|j| bilinear(&g, line_point(c, n, k as f64, j)).is_some());
            if inside {
                portable_line_reads(&g, c, n, k as f64, &mut line).unwrap();
                for (j, r) in line.iter().enumerate() {
                    let want = bilinear(&g, line_point(c, n, k as f64, j)).unwrap();
                    assert_eq!(r.to_bits(), want.to_bits(), "portable read {j} at {c:?}");
                }
            }
        }
        assert!(some > 2_000 && none > 2_000, "{some} inside, {none} outside");
    }

    /// The built-in box seen from above its top face (square to the camera), 35 cm away and turned 0.2 rad
    /// about the optical axis, through a 400 px camera at 320x240, drawn by [`draw`]: (model, true camera,
    /// image, width, height).
    pub(crate) fn drawn_box() -> (Polyhedron, PinholeView, Vec<u8>, usize, usize) {
        let model = Polyhedron::builtin("box").unwrap();
        let (w, h) = (320usize, 240usize);
        let down = nalgebra::UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.2);
        let truth = PinholeView {
            intrinsics: Intrinsics::centred(400.0, w as u32, h as u32),
            camera_T_object: Pose::from_parts(nalgebra::Translation3::new(0.01, -0.005, 0.35), down),
        };
        let img = draw(&truth, &model, w, h);
        (model, truth, img, w, h)
    }

    /// The convex polygon of the visible vertices (the silhouette of a box seen from above its top face),
    /// filled by an inside test at 4x4 samples per pixel: gray 200 on 60.
    pub(crate) fn draw(cam: &PinholeView, model: &Polyhedron, w: usize, h: usize) -> Vec<u8> {
        let view = project_wireframe(model, &cam.intrinsics, &cam.camera_T_object, 8.0).unwrap();
        let poly: Vec<Point2> = view.vertices.iter().map(|v| v.position).collect();
        let c = poly.iter().fold(Point2::origin(), |a, p| a + p.coords / poly.len() as f64);
        let mut ring = poly.clone();
        ring.sort_by(|a, b| (a.y - c.y).atan2(a.x - c.x).total_cmp(&(b.y - c.y).atan2(b.x - c.x)));
        let inside = |p: Point2| {
            (0..ring.len()).all(|i| (ring[(i + 1) % ring.len()] - ring[i]).perp(&(p - ring[i])) >= 0.0)
        };
        let mut img = vec![60u8; w * h];
        for y in 0..h {
            for x in 0..w {
                let n = testkit::coverage::subpixels(x as f64, y as f64, 4, |u, v| inside(Point2::new(u, v)));
                img[y * w + x] = (60 + n * 140 / 16) as u8;
            }
        }
        img
    }

    /// A straight step (gray 60 to 200 across the line `n · (p - centre) = offset`) anti-aliased at 16x16
    /// samples per pixel, 48x48 px.
    fn step_image(angle: f64, offset: f64) -> (Vec<u8>, nalgebra::Vector2<f64>, Point2) {
        let n = nalgebra::Vector2::new(angle.cos(), angle.sin());
        let c = Point2::new(23.7, 24.2);
        let img = (0..48 * 48)
            .map(|i| {
                let (x, y) = ((i % 48) as f64, (i / 48) as f64);
                let k =
                    testkit::coverage::subpixels(x, y, 16, |u, v| n.dot(&(Point2::new(u, v) - c)) > offset);
                (60.0 + 140.0 * k as f64 / 256.0).round() as u8
            })
            .collect();
        (img, n, c)
    }

    #[test]
    fn the_centroid_has_no_phase_bias_where_the_parabola_has() {
        // Edges at known sub-pixel offsets and angles; 12 points along each (as an edge's points in the fit).
        let (mut worst_point, mut worst_edge, mut parabola_edge) = (0.0f64, 0.0f64, 0.0f64);
        for angle_deg in [7.0f64, 23.0, 38.0, 52.0, 67.0, 81.0, 97.0, 142.0, 200.0, 311.0] {
            for offset in [-0.5, -0.3, -0.1, 0.1, 0.3, 0.5] {
                let (img, n, c) = step_image(angle_deg.to_radians(), offset);
                let g = GrayView::new(48, 48, &img).unwrap();
                let d = nalgebra::Vector2::new(-n.y, n.x);
                let (mut sum, mut sum_parabola) = (0.0, 0.0);
                for i in 0..12 {
                    let q = c + d * (i as f64 - 5.5);
                    let (x, gmax) = edge_peak(&g, q, n, d, 2, 20.0, SubPixel::Centroid).unwrap();
                    assert!(gmax > 50.0, "{gmax}");
                    worst_point = worst_point.max((x - offset).abs());
                    sum += x - offset;
                    sum_parabola += edge_peak(&g, q, n, d, 2, 20.0, SubPixel::Parabola).unwrap().0 - offset;
                }
                worst_edge = worst_edge.max((sum / 12.0).abs());
                parabola_edge = parabola_edge.max((sum_parabola / 12.0).abs());
            }
        }
        assert!(
            worst_point < 0.06 && worst_edge < 0.03,
            "point {worst_point:.3} px, edge mean {worst_edge:.3} px"
        );
        // The parabola's phase bias, which the centroid removes: an edge's points off together by over 0.1 px.
        assert!(parabola_edge > 0.1, "parabola edge mean {parabola_edge:.3} px");
    }

    /// The edge point of an anti-aliased step, searched from starts a fraction of a pixel apart along the
    /// normal: the parabola's follows the start (its samples' grid), the re-centred one does not (within
    /// 0.01 px) and lies on the edge within 0.06 px.
    #[test]
    fn the_recentred_edge_point_does_not_depend_on_where_the_search_started() {
        let (mut parabola_spread, mut recentred_spread, mut worst) = (0.0f64, 0.0f64, 0.0f64);
        for angle_deg in [7.0f64, 23.0, 52.0, 81.0, 142.0, 311.0] {
            for offset in [-0.4, -0.1, 0.2, 0.45] {
                let (img, n, c) = step_image(angle_deg.to_radians(), offset);
                let g = GrayView::new(48, 48, &img).unwrap();
                let d = nalgebra::Vector2::new(-n.y, n.x);
                let found = |est: SubPixel| -> Vec<f64> {
                    (0..8)
                        .map(|k| {
                            let start = -0.5 + k as f64 / 8.0;
                            let q = c + n * start;
                            start + edge_peak(&g, q, n, d, 2, 20.0, est).unwrap().0
                        })
                        .collect()
                };
                let spread = |x: &[f64]| {
                    x.iter().fold(f64::NEG_INFINITY, |m, &v| m.max(v))
                        - x.iter().fold(f64::INFINITY, |m, &v| m.min(v))
                };
                let (p, r) = (found(SubPixel::Parabola), found(SubPixel::Recentred));
                parabola_spread = parabola_spread.max(spread(&p));
                recentred_spread = recentred_spread.max(spread(&r));
                worst = r.iter().fold(worst, |m, x| m.max((x - offset).abs()));
            }
        }
        assert!(recentred_spread < 0.01, "re-centred: {recentred_spread:.4} px over the starts");
        assert!(worst < 0.06, "re-centred: {worst:.3} px off the edge");
        assert!(parabola_spread > 0.05, "parabola: {parabola_spread:.4} px over the starts");
    }

    /// Edge points of anti-aliased steps of height `h` on gray 90 with Gaussian noise (`sigma` gray levels),
    /// searched +-2 px from starts up to half a pixel off: the share found and the RMS of their offsets from
    /// the edge, at the derivative threshold `threshold`.
    fn noisy_step_points(h: f64, sigma: f64, threshold: f64, seed: u64) -> (f64, f64) {
        use rand::SeedableRng;
        use rand_distr::Distribution;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let noise = rand_distr::Normal::new(0.0, sigma).unwrap();
        let (mut found, mut tried, mut sum2) = (0usize, 0usize, 0.0);
        for angle_deg in [7.0f64, 38.0, 81.0, 142.0] {
            for offset in [-0.4, -0.1, 0.2, 0.45] {
                let n = nalgebra::Vector2::new(angle_deg.to_radians().cos(), angle_deg.to_radians().sin());
                let c = Point2::new(23.7, 24.2);
                let img: Vec<u8> = (0..48 * 48)
                    .map(|i| {
                        let (x, y) = ((i % 48) as f64, (i / 48) as f64);
                        let k = testkit::coverage::subpixels(x, y, 16, |u, v| {
                            n.dot(&(Point2::new(u, v) - c)) > offset
                        });
                        (90.0 + h * k as f64 / 256.0 + noise.sample(&mut rng)).round().clamp(0.0, 255.0) as u8
                    })
                    .collect();
                let g = GrayView::new(48, 48, &img).unwrap();
                let d = nalgebra::Vector2::new(-n.y, n.x);
                for i in 0..24 {
                    let start = -0.5 + (i % 8) as f64 / 8.0;
                    let q = c + d * (i as f64 - 11.5) * 0.6 + n * start;
                    tried += 1;
                    if let Some((x, _)) = edge_peak(&g, q, n, d, 2, threshold, SubPixel::Parabola) {
                        found += 1;
                        sum2 += (start + x - offset).powi(2);
                    }
                }
            }
        }
        (found as f64 / tried as f64, (sum2 / found.max(1) as f64).sqrt())
    }

    /// The contrast floor of the final fit's edge points (`EdgeSearch::min_edge_contrast`), Monte Carlo: a
    /// step of 4 gray levels under noise 3 (a face with nearly the background's gray) passes the detector's
    /// threshold (5, its floor) at a good share of its samples, and the points it gives lie far from the edge
    /// (the largest derivative within the search is as often the noise's as the step's); at twice the
    /// threshold none of them remain. A step of 40 keeps every sample there, within 0.15 px RMS (the parabola's
    /// phase bias and the noise), a step of 20 over 75% of them.
    #[test]
    fn weak_steps_give_points_off_their_edge_and_the_contrast_floor_drops_them() {
        for seed in 0..3 {
            let (weak_share, weak_rms) = noisy_step_points(6.0, 3.0, 5.0, seed);
            let (floored_share, _) = noisy_step_points(6.0, 3.0, 10.0, seed);
            let (strong_share, strong_rms) = noisy_step_points(40.0, 3.0, 10.0, seed);
            let (moderate_share, moderate_rms) = noisy_step_points(20.0, 3.0, 10.0, seed);
            assert!(
                weak_share > 0.1 && weak_rms > 0.2 && weak_rms > 2.0 * strong_rms,
                "weak step: {weak_share:.2} found, RMS {weak_rms:.3} px (strong {strong_rms:.3})"
            );
            assert!(floored_share < 0.02, "weak step over the floor: {floored_share:.3} found");
            assert!(
                strong_share > 0.99 && strong_rms < 0.15,
                "{strong_share:.2} found, RMS {strong_rms:.3} px"
            );
            assert!(
                moderate_share > 0.75 && moderate_rms < 0.2,
                "{moderate_share:.2}, RMS {moderate_rms:.3} px"
            );
        }
    }

    #[test]
    fn an_edge_beyond_the_search_or_too_weak_has_no_peak() {
        let (img, n, c) = step_image(0.4, 0.2);
        let g = GrayView::new(48, 48, &img).unwrap();
        let d = nalgebra::Vector2::new(-n.y, n.x);
        // 4 px off the edge with a 2 px search: the largest sample is at the end of the range.
        assert!(edge_peak(&g, c + n * 4.0, n, d, 2, 20.0, SubPixel::Centroid).is_none());
        // Above the edge's derivative (140 gray levels per pixel at most).
        assert!(edge_peak(&g, c, n, d, 2, 150.0, SubPixel::Centroid).is_none());
        // Near the image border, samples outside it.
        assert!(edge_peak(&g, Point2::new(0.5, 24.0), n, d, 2, 20.0, SubPixel::Centroid).is_none());
        assert!(
            edge_peak(&g, c, n, d, 2, 20.0, SubPixel::Centroid).is_some_and(|(x, _)| (x - 0.2).abs() < 0.06)
        );
    }

    /// With `skip_ambiguous`, no edge point comes from a sample whose search reaches another edge part of the
    /// view (a corner or a parallel edge): each point lies at least [`AMBIGUOUS_MARGIN_PX`] from every other
    /// edge part; without it, points near the corners come closer.
    #[test]
    fn ambiguous_samples_near_corners_are_left_out() {
        let (model, truth, img, w, h) = drawn_box();
        let g = GrayView::new(w, h, &img).unwrap();
        let view = project_wireframe(&model, &truth.intrinsics, &truth.camera_T_object, 8.0).unwrap();
        let v = model.vertices();
        let nearest_other = |pts: &[LineObs]| {
            pts.iter()
                .map(|l| {
                    let own = view.edges.iter().position(|e| v[e.a] == l.a && v[e.b] == l.b).unwrap();
                    crate::wireframe::edge_distance(&view, own, l.p0, None)
                })
                .fold(f64::INFINITY, f64::min)
        };
        let mut search = EdgeSearch {
            step_px: 1.0,
            search_px: 2.0,
            end_px: 1.0,
            threshold: 20.0,
            skip_ambiguous: true,
            estimator: SubPixel::Parabola,
            min_edge_contrast: 0.0,
        };
        let kept = edge_points(&model, &view, &g, &search);
        search.skip_ambiguous = false;
        let all = edge_points(&model, &view, &g, &search);
        assert!(kept.len() > 40 && kept.len() < all.len(), "{} of {}", kept.len(), all.len());
        assert!(nearest_other(&kept) >= AMBIGUOUS_MARGIN_PX, "{:.2} px", nearest_other(&kept));
        assert!(nearest_other(&all) < AMBIGUOUS_MARGIN_PX, "{:.2} px", nearest_other(&all));
    }

    #[test]
    fn edge_points_lie_on_the_silhouette_and_refinement_recovers_the_camera() {
        let model = Polyhedron::builtin("box").unwrap();
        let (w, h) = (200usize, 160usize);
        let k = Intrinsics::centred(300.0, w as u32, h as u32);
        // Looking straight down the box's z axis: its silhouette is the 5 x 4 cm rectangle of its top.
        let r = nalgebra::UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.2);
        let truth = PinholeView {
            intrinsics: k,
            camera_T_object: Pose::from_parts(nalgebra::Translation3::new(0.003, -0.002, 0.35), r),
        };
        let img = draw(&truth, &model, w, h);
        let view_img = GrayView::new(w, h, &img).unwrap();
        let view = project_wireframe(&model, &k, &truth.camera_T_object, 8.0).unwrap();
        let search = EdgeSearch {
            step_px: 2.0,
            search_px: 3.0,
            end_px: 3.0,
            threshold: 20.0,
            skip_ambiguous: true,
            estimator: SubPixel::Parabola,
            min_edge_contrast: 0.0,
        };
        let pts = edge_points(&model, &view, &view_img, &search);
        assert!(pts.len() > 40, "{}", pts.len());
        for l in &pts {
            let d = truth.line_distances(l).unwrap();
            assert!(d[0].abs() < 0.1, "edge point {:.3} px off its true edge", d[0]);
        }
        // From a camera 1.5 px off, the edge points bring it back.
        let start = PinholeView {
            camera_T_object: Pose::translation(0.0015, 0.0, 0.0) * truth.camera_T_object,
            ..truth
        };
        let v0 = project_wireframe(&model, &k, &start.camera_T_object, 8.0).unwrap();
        let settings = FinalFit { search, huber_px: 1.0, passes: 1, prior: None };
        let fit = refine(&model, &start, &v0, &[], &[], &view_img, &settings, 8.0).unwrap().0;
        // A second pass, from the first's camera and wire frame, keeps it there.
        let again = FinalFit { passes: 2, ..settings };
        let fit2 = refine(&model, &start, &v0, &[], &[], &view_img, &again, 8.0).unwrap().0;
        for vx in &view.vertices {
            let p = &model.vertices()[vx.index];
            assert!((fit2.project(p).unwrap() - vx.position).norm() < 0.25, "second pass");
        }
        // One planar face leaves the focal length and the depth nearly exchangeable: 0.25 px, from 1.3 px.
        for vx in &view.vertices {
            let before = (start.project(&model.vertices()[vx.index]).unwrap() - vx.position).norm();
            let e = (fit.project(&model.vertices()[vx.index]).unwrap() - vx.position).norm();
            assert!(
                before > 1.0 && e < 0.25,
                "vertex {}: {before:.2} px, {e:.3} px after refinement",
                vx.index
            );
        }
    }
}

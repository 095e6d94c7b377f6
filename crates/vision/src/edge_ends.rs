//! Where the image's edges end: at the model's vertices, or a few pixels beside them.
//!
//! A camera whose edges lie on the image's edges can still put a vertex a few pixels off its corner: along
//! the focal-depth valley the image of the wire frame slides and scales while its edge lines stay near the
//! image's lines, and the vertices move along their edges. The edges' supports barely see it (an edge part
//! that stops 5 px short of its corner keeps almost all its samples); the corners do: a correct camera puts
//! each visible vertex where its edges' image stops.
//!
//! At each end of a visible edge part that is a visible vertex (the part not cut by an occluding face
//! there), the part at least `min_length_px` long, the derivative across the edge is read at each whole pixel
//! `s` along the edge's line from the vertex, from `-reach_px` (beyond the vertex) to `reach_px` (into the
//! edge; at most half the part's length), `|s| < skip_px` left out (the corner's blur mixes the two edges
//! there), and so is every sample within `clear_px` of another predicted edge part (its edge, blurred, shows
//! there). A sample is a **hit** when the derivative, with the polarity the edge shows further in, reaches
//! the edge threshold within 1 px of the line. Only an end whose edge shows further in (hits at two thirds
//! of at least 3 samples from `reach_px` to twice that) is read: the end of an edge the image does not show
//! cannot be placed. The end is then placed where a step (no edge before it, the edge past it) explains the
//! most samples, ties to the nearest the vertex; it is **displaced** when that place is more than
//! `max_offset_px` from the vertex and explains at least `min_gain` samples more than the vertex does: the
//! image's edge goes on beyond the vertex by that much, or stops that much short of it. An end where another
//! visible edge part of the vertex goes on along the line (within 20 degrees) is not read: beyond the vertex
//! the image's edge is that one's.
//!
//! The **corners hold** ([`EndCheck::corners_hold`]) when some end is read, none is displaced and every
//! visible vertex has a read end: each vertex is pinned where the image's edges stop.

use crate::edgefit::bilinear;
use crate::segments::GrayView;
use crate::wireframe::WireframeView;
use geometry::Point2;

/// Tuning of [`edge_ends`].
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EndParams {
    /// Farthest sample from the vertex along the edge's line, either way, pixels (at most 31).
    pub reach_px: f64,
    /// Samples nearer than this to the vertex are left out, pixels.
    pub skip_px: f64,
    /// Samples nearer than this to another predicted edge part are left out, pixels.
    pub clear_px: f64,
    /// Shortest edge part whose ends are read, pixels.
    pub min_length_px: f64,
    /// Largest distance of the end from its vertex that is not displaced, pixels: above the largest vertex
    /// error of a correct camera on the independent sets (docs/localization.md).
    pub max_offset_px: f64,
    /// Fewest samples the displaced end must explain better than the vertex.
    pub min_gain: usize,
}

impl Default for EndParams {
    fn default() -> Self {
        Self {
            reach_px: 8.0,
            skip_px: 2.0,
            clear_px: 3.0,
            min_length_px: 16.0,
            max_offset_px: 3.5,
            min_gain: 2,
        }
    }
}

/// What [`edge_ends`] read.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EndCheck {
    /// Edge ends read.
    pub ends: usize,
    /// Displaced ends.
    pub displaced: usize,
    /// Visible vertices none of whose ends could be read.
    pub unread: usize,
    /// The place of the read end farthest from its vertex (pixels from it; positive into the edge, the
    /// image's edge stopping short of the vertex, negative beyond it).
    pub worst_px: f64,
}

impl EndCheck {
    /// Some end was read, none is displaced and every visible vertex has a read end.
    pub fn corners_hold(&self) -> bool {
        self.ends > 0 && self.displaced == 0 && self.unread == 0
    }
}

/// The ends of `view`'s edge parts at its visible vertices against the image (module documentation;
/// `threshold`: the edge threshold, gray levels per pixel).
pub fn edge_ends(view: &WireframeView, img: &GrayView<'_>, threshold: f64, p: &EndParams) -> EndCheck {
    let mut out = EndCheck::default();
    let mut read = vec![false; view.vertices.len()];
    for (k, e) in view.edges.iter().enumerate() {
        for (at_vertex, vertex, end, other) in
            [(e.s0 <= 0.0, e.a, e.p0, e.p1), (e.s1 >= 1.0, e.b, e.p1, e.p0)]
        {
            let Some(v) = view.vertices.iter().position(|v| v.index == vertex).filter(|_| at_vertex) else {
                continue;
            };
            if goes_on(view, k, vertex, end, other) {
                continue;
            }
            let Some((offset, displaced)) = end_offset(img, (view, k), (end, other), threshold, p) else {
                continue;
            };
            out.ends += 1;
            read[v] = true;
            if offset.abs() > out.worst_px.abs() {
                out.worst_px = offset;
            }
            out.displaced += usize::from(displaced);
        }
    }
    out.unread = read.iter().filter(|r| !**r).count();
    out
}

/// Another visible edge part of `vertex` (not part `k`) leaves `end` along the line of part `k` beyond the
/// vertex (within 20 degrees).
fn goes_on(view: &WireframeView, k: usize, vertex: usize, end: Point2, other: Point2) -> bool {
    let Some(d) = (end - other).try_normalize(1e-9) else { return true };
    let cos = 20f64.to_radians().cos();
    view.edges.iter().enumerate().any(|(j, f)| {
        let far = if j == k {
            return false;
        } else if f.a == vertex && f.s0 <= 0.0 {
            f.p1
        } else if f.b == vertex && f.s1 >= 1.0 {
            f.p0
        } else {
            return false;
        };
        (far - end).try_normalize(1e-9).is_some_and(|u| u.dot(&d) >= cos)
    })
}

/// The place of the end of part `k` of `view` from `end` towards `other` (pixels from the vertex, positive
/// into the edge) and whether it is displaced (module documentation); None when a read leaves the image, the
/// part is short or its edge does not show.
fn end_offset(
    img: &GrayView<'_>,
    (view, k): (&WireframeView, usize),
    (end, other): (Point2, Point2),
    threshold: f64,
    p: &EndParams,
) -> Option<(f64, bool)> {
    let length = (other - end).norm();
    if length < p.min_length_px.max(1.0) {
        return None;
    }
    let d = (other - end) / length;
    let n = nalgebra::Vector2::new(-d.y, d.x);
    let reach = p.reach_px.min(0.5 * length).min(31.0).floor() as i32;
    let skip = p.skip_px.ceil().max(1.0) as i32;
    if reach < skip {
        return None;
    }
    let across = |q: Point2, o: f64| -> Option<f64> {
        let c = q + n * o;
        Some(bilinear(img, c + n * 0.5)? - bilinear(img, c - n * 0.5)?)
    };
    let hit = |s: i32, polarity: f64| -> Option<bool> {
        let q = end + d * s as f64;
        let mut best = f64::NEG_INFINITY;
        for o in [-1.0, -0.5, 0.0, 0.5, 1.0] {
            best = best.max(polarity * across(q, o)?);
        }
        Some(best >= threshold)
    };
    // The edge must show past the samples, where the step cannot be: its polarity and its presence there.
    let far = (reach + 1)..=(2 * reach).min(length.floor() as i32 - skip);
    if far.clone().count() < 3 {
        return None;
    }
    let mut sum = 0.0;
    for s in far.clone() {
        sum += across(end + d * s as f64, 0.0)?;
    }
    let polarity = if sum < 0.0 { -1.0 } else { 1.0 };
    let mut shown = 0;
    for s in far.clone() {
        shown += usize::from(hit(s, polarity)?);
    }
    if 3 * shown < 2 * far.count() {
        return None;
    }
    // Bits `s + reach`: a hit at `s`; a sample clear of every other predicted edge part.
    let (mut hits, mut clear) = (0u64, 0u64);
    for s in (-reach..=-skip).chain(skip..=reach) {
        if crate::wireframe::edge_distance(view, k, end + d * s as f64, None) >= p.clear_px {
            clear |= 1 << (s + reach);
        }
        if hit(s, polarity)? {
            hits |= 1 << (s + reach);
        }
    }
    Some(step_fit(hits, clear, reach, skip, p))
}

/// The step (no hit before it, hits past it) at a half-pixel `t` in `[-reach - 0.5, reach + 0.5]` that
/// explains the most of the clear samples `s` (bit `s + reach` of `clear`; `|s| >= skip`), ties to the
/// nearest 0, and whether it is displaced: more than `max_offset_px` from 0 and explaining at least
/// `min_gain` samples more than a step at 0.
fn step_fit(hits: u64, clear: u64, reach: i32, skip: i32, p: &EndParams) -> (f64, bool) {
    let bit = |m: u64, s: i32| (m >> (s + reach)) & 1 == 1;
    let explained = |t: f64| -> usize {
        (-reach..=-skip)
            .chain(skip..=reach)
            .filter(|&s| bit(clear, s) && bit(hits, s) == (s as f64 > t))
            .count()
    };
    let at_vertex = explained(0.0);
    let (mut best_t, mut best) = (0.0f64, at_vertex);
    for i in -reach..=reach {
        for t in [i as f64 - 0.5, i as f64 + 0.5] {
            let m = explained(t);
            if m > best || (m == best && t.abs() < best_t.abs()) {
                (best_t, best) = (t, m);
            }
        }
    }
    (best_t, best_t.abs() > p.max_offset_px && best >= at_vertex + p.min_gain)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wireframe::{ProjectedEdge, ProjectedVertex};

    /// A dark square (gray 60 on 200) covering `[40, 120)` x `[40, 120)` (pixel `x` covers `[x - 0.5,
    /// x + 0.5)`), anti-aliased at 8x8 samples a pixel, 160x160 px: its edges end exactly at its corners.
    fn square() -> Vec<u8> {
        let inside = |u: f64, v: f64| (39.5..119.5).contains(&u) && (39.5..119.5).contains(&v);
        (0..160 * 160)
            .map(|i| {
                let k = testkit::coverage::subpixels((i % 160) as f64, (i / 160) as f64, 8, inside);
                (200.0 - 140.0 * k as f64 / 64.0).round() as u8
            })
            .collect()
    }

    /// The square's four silhouette edges through the corners `c` (vertex `i` at `c[i]`, edge `i` from
    /// vertex `i` to `i + 1`).
    fn view(c: [Point2; 4]) -> WireframeView {
        let edges = (0..4)
            .map(|i| {
                let j = (i + 1) % 4;
                ProjectedEdge {
                    a: i,
                    b: j,
                    s0: 0.0,
                    s1: 1.0,
                    p0: c[i],
                    p1: c[j],
                    silhouette: true,
                    whole: [c[i], c[j]],
                }
            })
            .collect();
        let vertices = (0..4).map(|i| ProjectedVertex { index: i, position: c[i], kind: None }).collect();
        WireframeView { edges, vertices, outside: Vec::new() }
    }

    /// The square's corners, vertex 0 moved by `dx` along edge 0.
    fn corners(dx: f64) -> [Point2; 4] {
        let (lo, hi) = (39.5, 119.5);
        [Point2::new(lo + dx, lo), Point2::new(hi, lo), Point2::new(hi, hi), Point2::new(lo, hi)]
    }

    #[test]
    fn edges_end_at_the_true_corners_and_not_at_a_vertex_moved_along_an_edge() {
        let img = square();
        let g = GrayView::new(160, 160, &img).unwrap();
        let p = EndParams::default();
        let truth = edge_ends(&view(corners(0.0)), &g, 10.0, &p);
        assert_eq!((truth.ends, truth.displaced, truth.unread), (8, 0, 0), "{truth:?}");
        assert!(truth.corners_hold() && truth.worst_px.abs() < 1.0, "{truth:?}");
        // Vertex 0 moved 6 px into edge 0: the image's edge 0 goes on 6 px beyond the vertex.
        let moved = edge_ends(&view(corners(6.0)), &g, 10.0, &p);
        assert!(!moved.corners_hold() && moved.displaced >= 1, "{moved:?}");
        assert!((moved.worst_px + 6.0).abs() <= 1.0, "{moved:?}");
        // Moved 6 px the other way, beyond the corner: edge 0's image stops 6 px short of the vertex.
        let out = edge_ends(&view(corners(-6.0)), &g, 10.0, &p);
        assert!(!out.corners_hold() && out.displaced >= 1, "{out:?}");
        assert!((out.worst_px - 6.0).abs() <= 1.0, "{out:?}");
        // 2 px is within `max_offset_px`: not displaced.
        let near = edge_ends(&view(corners(2.0)), &g, 10.0, &p);
        assert!(near.corners_hold() && near.displaced == 0, "{near:?}");
    }

    #[test]
    fn the_end_of_an_edge_the_image_does_not_show_is_not_read() {
        let flat = vec![128u8; 160 * 160];
        let g = GrayView::new(160, 160, &flat).unwrap();
        let e = edge_ends(&view(corners(0.0)), &g, 10.0, &EndParams::default());
        assert_eq!((e.ends, e.unread), (0, 4), "{e:?}");
        assert!(!e.corners_hold());
    }

    /// The step fit against a count by hand: hits from `s = 6` on (the edge starts 5.5 px in), every sample
    /// clear: at 0 the samples 2..=5 are wrong (4), at 5.5 none.
    #[test]
    fn the_step_is_placed_where_it_explains_the_most_samples() {
        let (reach, skip) = (8, 2);
        let hits = (6..=8).fold(0u64, |m, s| m | 1 << (s + reach));
        let p = EndParams::default();
        assert_eq!(step_fit(hits, u64::MAX, reach, skip, &p), (5.5, true));
        let all = (2..=8).fold(0u64, |m, s| m | 1 << (s + reach));
        assert_eq!(step_fit(all, u64::MAX, reach, skip, &p), (0.0, false));
        // The same displaced hits with the samples 2..=6 not clear: nothing left to tell the two apart.
        let clear = !(2..=6).fold(0u64, |m, s| m | 1 << (s + reach));
        assert!(!step_fit(hits, clear, reach, skip, &p).1);
    }
}

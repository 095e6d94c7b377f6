//! Network-to-network matching: image junctions against the model's predicted vertices, verified through `M`.
//!
//! Seeded hypothesise-and-verify. The wire frame is projected with the rough camera ([`project_wireframe`]).
//! A **seed** pairs one visible predicted edge (two visible vertices `i, j` joined by a fully visible edge)
//! with an ordered pair of image junctions `a, b`; the 2-D similarity taking `(i, j)` to `(a, b)` must have a
//! scale in `[1/max_scale, max_scale]` and a rotation below `max_rotation_deg` (the guess is rough, not wrong).
//! It moves every predicted vertex; each one finds its nearest junction within `seed_tol_px`, one point per
//! vertex found, one more half point when the junction types agree. The best-scoring seeds (at least
//! `min_matches` vertices) are **verified**: `M` is fitted to the vertex matches with
//! [`estimation::alignment::align`] (robust, focal-only), the whole model is re-projected with the recovered
//! camera (hidden lines removed), the visible vertices are re-associated with junctions within
//! `verify_tol_px` and `M` is refitted (twice). A hypothesis is accepted when at least `min_matches` vertices
//! match, the inlier RMS is at most `max_rms_px`, and at least `min_edge_support` of the predicted visible edge
//! length lies on detected segments (within `support_tol_px`, direction within 5 degrees). Among accepted
//! hypotheses the one with most matches and support wins; ties (symmetric objects) go to the pose closest to
//! the guess. Nothing accepted: [`MatchError::NotVerified`], never a result.

use crate::junctions::JunctionKind;
use crate::segments::Segment;
use crate::wireframe::{WireframeError, WireframeView, project_wireframe};
use estimation::alignment::{AlignInput, AlignOptions, Alignment, CameraModel, align};
use geometry::camera::Intrinsics;
use geometry::polyhedron::Polyhedron;
use geometry::{Point2, Pose};
use thiserror::Error;

/// Tuning of [`match_model`].
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MatchParams {
    /// Seed association radius, pixels (after the seed's similarity).
    pub seed_tol_px: f64,
    /// Largest seed scale change (and its inverse).
    pub max_scale: f64,
    /// Largest seed rotation, degrees.
    pub max_rotation_deg: f64,
    /// Seeds verified (best scores first).
    pub max_hypotheses: usize,
    /// Association radius after fitting `M`, pixels.
    pub verify_tol_px: f64,
    /// Fewest vertex matches of an accepted localization.
    pub min_matches: usize,
    /// Largest inlier RMS reprojection error, pixels.
    pub max_rms_px: f64,
    /// Distance of a predicted edge point to a supporting segment, pixels.
    pub support_tol_px: f64,
    /// Least fraction of the predicted visible edge length on detected segments.
    pub min_edge_support: f64,
    /// Collinear tolerance of T-type predicted vertices, degrees (as the junction search).
    pub collinear_tol_deg: f64,
}

impl Default for MatchParams {
    fn default() -> Self {
        Self {
            seed_tol_px: 10.0,
            max_scale: 1.4,
            max_rotation_deg: 30.0,
            max_hypotheses: 12,
            verify_tol_px: 3.0,
            min_matches: 6,
            max_rms_px: 1.5,
            support_tol_px: 1.5,
            min_edge_support: 0.7,
            collinear_tol_deg: 8.0,
        }
    }
}

/// An image junction as the matcher sees it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImagePoint {
    /// Vertex position, pixels.
    pub position: Point2,
    /// Junction type.
    pub kind: JunctionKind,
}

/// A verified localization.
#[derive(Clone, Debug, PartialEq)]
pub struct Localization {
    /// `(model vertex index, image position)`, ascending by vertex index.
    pub matches: Vec<(usize, Point2)>,
    /// The alignment fitted to the matches (`camera_matrix` acts on object coordinates).
    pub alignment: Alignment,
    /// RMS reprojection error over the matches, pixels.
    pub inlier_rms_px: f64,
    /// Fraction of the predicted visible edge length lying on detected segments.
    pub edge_support: f64,
    /// The model's predicted view through the recovered camera.
    pub view: WireframeView,
}

/// Why no localization was returned.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum MatchError {
    /// The model cannot be projected with the guess.
    #[error("camera guess: {0}")]
    Wireframe(#[from] WireframeError),
    /// Fewer visible model vertices than matches needed.
    #[error("the camera guess shows only {got} model vertices (at least {need} needed)")]
    TooFewPredicted {
        /// Visible vertices.
        got: usize,
        /// Needed.
        need: usize,
    },
    /// Fewer image junctions than matches needed.
    #[error("only {got} junctions found in the image (at least {need} needed)")]
    TooFewJunctions {
        /// Junctions.
        got: usize,
        /// Needed.
        need: usize,
    },
    /// No seed put enough vertices on junctions.
    #[error("no hypothesis puts {need} model vertices on image junctions")]
    NoHypothesis {
        /// Needed.
        need: usize,
    },
    /// Hypotheses were tried and none was verified.
    #[error(
        "no hypothesis verified (best: {best_matches} vertex matches, {best_support:.2} of the edges supported, \
         rms {best_rms:.2} px)"
    )]
    NotVerified {
        /// Vertex matches of the best hypothesis.
        best_matches: usize,
        /// Its edge support.
        best_support: f64,
        /// Its RMS, pixels.
        best_rms: f64,
    },
}

/// Finds the model in the image (module documentation). `junctions`: the candidate image vertices (usually
/// those of the chosen network component); `segments`: all detected segments (edge support);
/// `image_size`: width, height.
pub fn match_model(
    model: &Polyhedron,
    intrinsics_guess: &Intrinsics,
    camera_T_object_guess: &Pose,
    junctions: &[ImagePoint],
    segments: &[Segment],
    image_size: (u32, u32),
    params: &MatchParams,
) -> Result<Localization, MatchError> {
    let need = params.min_matches.max(6);
    let view = project_wireframe(model, intrinsics_guess, camera_T_object_guess, params.collinear_tol_deg)?;
    if view.vertices.len() < need {
        return Err(MatchError::TooFewPredicted { got: view.vertices.len(), need });
    }
    if junctions.len() < need {
        return Err(MatchError::TooFewJunctions { got: junctions.len(), need });
    }
    let seeds = seeds(&view, junctions, params);
    if seeds.is_empty() {
        return Err(MatchError::NoHypothesis { need });
    }
    let mut best: Option<(f64, f64, Localization)> = None;
    let mut best_fail = (0usize, 0.0f64, f64::INFINITY);
    for (_, pairs) in seeds.iter().take(params.max_hypotheses) {
        let Some(loc) = verify(model, pairs, junctions, segments, image_size, params) else { continue };
        let ok = loc.matches.len() >= need
            && loc.inlier_rms_px <= params.max_rms_px
            && loc.edge_support >= params.min_edge_support;
        if !ok {
            if loc.matches.len() > best_fail.0 {
                best_fail = (loc.matches.len(), loc.edge_support, loc.inlier_rms_px);
            }
            continue;
        }
        let score = loc.matches.len() as f64 + 4.0 * loc.edge_support;
        let dist = loc
            .alignment
            .camera_T_object
            .map(|p| (p.rotation.inverse() * camera_T_object_guess.rotation).angle())
            .unwrap_or(f64::INFINITY);
        let better = match &best {
            None => true,
            Some((s, d, _)) => score > s + 0.5 || ((score - s).abs() <= 0.5 && dist < *d),
        };
        if better {
            best = Some((score, dist, loc));
        }
    }
    match best {
        Some((_, _, loc)) => Ok(loc),
        None => Err(MatchError::NotVerified {
            best_matches: best_fail.0,
            best_support: best_fail.1,
            best_rms: best_fail.2,
        }),
    }
}

/// Seeds, best first: (score, (model vertex, junction index) pairs).
fn seeds(
    view: &WireframeView,
    junctions: &[ImagePoint],
    params: &MatchParams,
) -> Vec<(f64, Vec<(usize, usize)>)> {
    let pos = |i: usize| view.vertices.iter().find(|v| v.index == i).map(|v| v.position);
    let mut out: Vec<(f64, Vec<(usize, usize)>)> = Vec::new();
    let (smin, smax) = (1.0 / params.max_scale, params.max_scale);
    let max_rot = params.max_rotation_deg.to_radians();
    let tol2 = params.seed_tol_px * params.seed_tol_px;
    for e in view.edges.iter().filter(|e| e.s0 == 0.0 && e.s1 == 1.0) {
        let (Some(pa), Some(pb)) = (pos(e.a), pos(e.b)) else { continue };
        let d = pb - pa;
        let len = d.norm();
        if len < 5.0 {
            continue;
        }
        for (ja, a) in junctions.iter().enumerate() {
            for (jb, b) in junctions.iter().enumerate() {
                if ja == jb {
                    continue;
                }
                let q = b.position - a.position;
                let s = q.norm() / len;
                if !(smin..=smax).contains(&s) {
                    continue;
                }
                let rot = (d.x * q.y - d.y * q.x).atan2(d.x * q.x + d.y * q.y);
                if rot.abs() > max_rot {
                    continue;
                }
                let (c, sn) = (s * rot.cos(), s * rot.sin());
                let map = |p: Point2| {
                    let r = p - pa;
                    Point2::new(a.position.x + c * r.x - sn * r.y, a.position.y + sn * r.x + c * r.y)
                };
                let mut score = 0.0;
                let mut pairs = Vec::with_capacity(view.vertices.len());
                for v in &view.vertices {
                    let m = map(v.position);
                    let near = junctions
                        .iter()
                        .enumerate()
                        .map(|(k, j)| (k, (j.position - m).norm_squared()))
                        .filter(|&(_, d2)| d2 < tol2)
                        .min_by(|x, y| x.1.total_cmp(&y.1));
                    if let Some((k, _)) = near {
                        score += 1.0;
                        if v.kind == Some(junctions[k].kind) {
                            score += 0.5;
                        }
                        pairs.push((v.index, k));
                    }
                }
                if pairs.len() >= params.min_matches.max(6) {
                    out.push((score, pairs));
                }
            }
        }
    }
    out.sort_by(|x, y| y.0.total_cmp(&x.0));
    // Drop seeds with the same association as a better one.
    let mut unique: Vec<(f64, Vec<(usize, usize)>)> = Vec::new();
    for s in out {
        if !unique.iter().any(|u| u.1 == s.1) {
            unique.push(s);
        }
        if unique.len() >= params.max_hypotheses {
            break;
        }
    }
    unique
}

fn fit(
    model: &Polyhedron,
    pairs: &[(usize, Point2)],
    image_size: (u32, u32),
    robust: bool,
) -> Option<Alignment> {
    let n = model.vertices().len();
    let mut image_points = vec![None; n];
    for &(i, p) in pairs {
        image_points[i] = Some(p);
    }
    let input = AlignInput {
        object_points: model.vertices().to_vec(),
        image_points,
        gripper_points: Vec::new(),
        object_T_gripper: Pose::identity(),
        image_size,
    };
    let options = AlignOptions { model: CameraModel::FocalOnly, robust, ..AlignOptions::default() };
    align(&input, &options).ok()
}

fn verify(
    model: &Polyhedron,
    seed: &[(usize, usize)],
    junctions: &[ImagePoint],
    segments: &[Segment],
    image_size: (u32, u32),
    params: &MatchParams,
) -> Option<Localization> {
    let pairs: Vec<(usize, Point2)> = seed.iter().map(|&(i, k)| (i, junctions[k].position)).collect();
    let mut a = fit(model, &pairs, image_size, true)?;
    let mut matches: Vec<(usize, Point2)> = Vec::new();
    for _ in 0..2 {
        let (k, pose) = (a.intrinsics?, a.camera_T_object?);
        let view = project_wireframe(model, &k, &pose, params.collinear_tol_deg).ok()?;
        matches = associate(&view, junctions, params.verify_tol_px);
        if matches.len() < 6 {
            return None;
        }
        a = fit(model, &matches, image_size, true)?;
    }
    // Keep the inliers that fit M tightly (half the association radius): a junction displaced by clutter
    // or an occlusion can pass the 3 px consensus and still not be the vertex.
    let m = a.camera_matrix;
    let residual = |i: usize, p: &Point2| {
        let v = model.vertices()[i];
        let h = m * nalgebra::Vector4::new(v.x, v.y, v.z, 1.0);
        (Point2::new(h.x / h.z, h.y / h.z) - p).norm()
    };
    matches.retain(|(i, p)| a.inliers.contains(i) && residual(*i, p) <= 0.5 * params.verify_tol_px);
    let (k, pose) = (a.intrinsics?, a.camera_T_object?);
    let view = project_wireframe(model, &k, &pose, params.collinear_tol_deg).ok()?;
    let rms = if matches.is_empty() {
        f64::INFINITY
    } else {
        (matches.iter().map(|(i, p)| residual(*i, p).powi(2)).sum::<f64>() / matches.len() as f64).sqrt()
    };
    let support = edge_support(&view, segments, params.support_tol_px);
    Some(Localization { matches, alignment: a, inlier_rms_px: rms, edge_support: support, view })
}

/// Each visible predicted vertex with its nearest junction within `tol` (mutually nearest).
fn associate(view: &WireframeView, junctions: &[ImagePoint], tol: f64) -> Vec<(usize, Point2)> {
    let mut out = Vec::new();
    for v in &view.vertices {
        let near = junctions
            .iter()
            .enumerate()
            .map(|(k, j)| (k, (j.position - v.position).norm()))
            .min_by(|x, y| x.1.total_cmp(&y.1));
        let Some((k, d)) = near else { continue };
        if d > tol {
            continue;
        }
        // Mutual: no other predicted vertex closer to this junction.
        let jp = junctions[k].position;
        let mutual = view.vertices.iter().all(|w| w.index == v.index || (w.position - jp).norm() > d);
        if mutual {
            out.push((v.index, jp));
        }
    }
    out.sort_by_key(|m| m.0);
    out
}

/// Fraction of the visible predicted edge length within `tol` of a detected segment of similar direction.
pub fn edge_support(view: &WireframeView, segments: &[Segment], tol: f64) -> f64 {
    let cos_tol = 5f64.to_radians().cos();
    let (mut total, mut on) = (0.0, 0.0);
    for e in &view.edges {
        let d = e.p1 - e.p0;
        let len = d.norm();
        if len < 3.0 {
            continue;
        }
        let dir = d / len;
        let cands: Vec<&Segment> = segments
            .iter()
            .filter(|s| {
                let sd = s.direction();
                (sd[0] * dir.x + sd[1] * dir.y).abs() >= cos_tol
            })
            .collect();
        let n = (len / 2.0).ceil() as usize;
        for i in 0..n {
            let p = e.p0 + d * ((i as f64 + 0.5) / n as f64);
            total += len / n as f64;
            let hit = cands.iter().any(|s| {
                let sd = s.direction();
                let t = (p.x - s.p0.x) * sd[0] + (p.y - s.p0.y) * sd[1];
                t >= -tol && t <= s.length() + tol && s.signed_distance(&p).abs() <= tol
            });
            if hit {
                on += len / n as f64;
            }
        }
    }
    if total > 0.0 { on / total } else { 0.0 }
}

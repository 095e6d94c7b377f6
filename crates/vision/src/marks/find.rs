//! Finding the `n` marks of a set at any size the camera gives: whole-image detection from coarse to fine
//! seed grids, and the selection of the `n` blobs that are most alike one another (size, contrast,
//! background, and shape: the marks lie on one plane, so their image ellipses are alike).

use super::detect::Detector;
use super::label::{Labelling, fit_pattern};
use super::measure::Blob;
use super::{MarkConfig, MarkError};
use crate::image::GrayImage;
use geometry::{Intrinsics, Point3};

/// Ratio of the smallest mark radius of one pass to the previous one's.
const SCALE_STEP: f64 = 0.6;

/// Smallest radius the finest pass looks for, pixels (a 4:1 ellipse of this equivalent radius has a minor
/// semi-axis of 0.75 px).
const FINEST_RADIUS: f64 = 1.5;

/// Greatest score per mark of a set that ends the passes early (see [`MarkFinder::find`]).
const FINAL_SCORE: f64 = 4.0;

/// Candidates kept for the set search (the most regular ones).
const MAX_CANDIDATES: usize = 64;

/// Sets tried against the pattern after each pass of [`MarkFinder::find_model`] (the most alike first).
pub const MODEL_SETS: usize = 8;

/// Greatest spread of a set's shapes: `‖N_i − N̄‖ / ‖N̄‖` (Frobenius) for every mark.
const MAX_SHAPE_SPREAD: f64 = 0.35;

/// Finds a set of alike marks over a whole image; reuses its detectors from call to call.
#[derive(Debug, Clone)]
pub struct MarkFinder {
    /// One detector per pass, from the configured smallest radius down to [`FINEST_RADIUS`].
    passes: Vec<Detector>,
    candidates: Vec<Blob>,
}

impl MarkFinder {
    /// A finder for `cfg` (validated): the first pass uses `cfg` itself, each next one looks for marks
    /// 0.6 times smaller (a seed grid 0.6 times finer, a seed test and blob box scaled alike), down to
    /// radius 1.5 px.
    pub fn new(cfg: &MarkConfig) -> Result<Self, MarkError> {
        cfg.validate()?;
        let mut passes = vec![Detector::new(cfg)?];
        let mut r = cfg.min_radius * SCALE_STEP;
        while r >= FINEST_RADIUS - 1e-9 {
            // The blobs new to this pass have radii up to r / 0.6 (the larger ones were the previous passes'),
            // so up to 2 r / 0.6 in semi-major axis at aspect 4:1: the seed test's reach (max_radius + 2)
            // and the flood-fill box follow, so that a mark near the plate's edge is still seeded.
            let max_radius = cfg.max_radius.min(3.4 * r).max(r);
            passes.push(Detector::new(&MarkConfig { min_radius: r, max_radius, ..*cfg })?);
            r *= SCALE_STEP;
        }
        Ok(Self { passes, candidates: Vec::with_capacity(64) })
    }

    /// The `n` marks, sorted by `v` then `u`: the passes run from coarse to fine until the candidates hold a
    /// consistent set ([`select_consistent`]) whose marks are large enough that an alike mark could not have
    /// been missed by the pass; the last pass's set or reason otherwise.
    pub fn find(&mut self, img: &GrayImage, n: usize) -> Result<Vec<Blob>, MarkError> {
        self.candidates.clear();
        let mut last = Err(MarkError::TooFew { found: 0, expected: n });
        let mut floor = 0.0f64;
        for pass in 0..self.passes.len() {
            self.add_pass(pass, img, floor);
            let best = best_set(&self.candidates, n);
            if let Ok((set, score)) = &best
                && self.settle(pass, set, *score, &mut floor)
            {
                return Ok(set.clone());
            }
            last = best.map(|(set, _)| set);
        }
        last
    }

    /// The 4 marks of a known pattern, in the pattern's order (slot `j` is `marks[j]`, gripper or plate
    /// frame, metres), seen by a camera of intrinsics `k` (with its lens distortion: the centres are
    /// undistorted for the fit; the blobs returned are in image pixels): the passes of [`Self::find`], and after each one the [`MODEL_SETS`] most alike sets, best
    /// first, each kept only when a pose of the pattern reprojects onto it within `max_rms_px` (RMS over the
    /// 4 marks, the best of the 24 assignments, [`fit_pattern`]; coplanar patterns too, such as a plate's
    /// printed disks) and each blob has the shape the pose gives a disk at its mark ([`shapes_fit`]). A set
    /// of clutter blobs alike in size and shape seldom fits the projected pattern.
    /// [`MarkError::PatternMismatch`] when no set fits.
    pub fn find_model(
        &mut self,
        img: &GrayImage,
        marks: &[Point3],
        k: &Intrinsics,
        max_rms_px: f64,
    ) -> Result<(Vec<Blob>, Labelling), MarkError> {
        if marks.len() != 4 {
            return Err(MarkError::BadLabellingInput("give exactly 4 model marks"));
        }
        self.candidates.clear();
        let pinhole = k.pinhole();
        let (mut floor, mut best_rms) = (0.0f64, f64::INFINITY);
        for pass in 0..self.passes.len() {
            self.add_pass(pass, img, floor);
            let Ok(sets) = best_sets(&self.candidates, 4, MODEL_SETS) else { continue };
            for (set, _) in sets.iter().flatten() {
                // In pinhole pixels (the pattern's projection has no distortion).
                let Some(centres) =
                    set.iter().map(|b| k.undistort_pixel(&b.centre)).collect::<Option<Vec<_>>>()
                else {
                    continue;
                };
                let Ok(lab) = fit_pattern(&centres, marks, &pinhole) else { continue };
                if lab.error <= max_rms_px && shapes_fit(set, &lab, marks, &pinhole) {
                    return Ok((lab.order.iter().map(|&i| set[i]).collect(), lab));
                }
                best_rms = best_rms.min(lab.error);
            }
            if let Some(Ok((set, score))) = sets.first() {
                self.settle(pass, set, *score, &mut floor);
            }
        }
        Err(MarkError::PatternMismatch { rms_px: best_rms })
    }

    /// Adds the blobs of pass `pass` not already among the candidates and at least `floor` in radius.
    fn add_pass(&mut self, pass: usize, img: &GrayImage, floor: f64) {
        for b in self.passes[pass].detect(img) {
            let known =
                self.candidates.iter().any(|c| (c.centre - b.centre).norm() < 0.5 * c.radius.min(b.radius));
            if !known && b.radius >= floor {
                self.candidates.push(*b);
            }
        }
    }

    /// Whether the best `set` of pass `pass` (score per mark `score`) is final: closely alike (score at most
    /// [`FINAL_SCORE`]) and a mark alike its largest one could not have been missed by this pass (smallest
    /// area 0.7 π min_radius²); else a finer pass may find a better one. Once a closely alike set is found,
    /// a finer pass looks only for the marks it may have missed: blobs alike its largest one (radius ratio up
    /// to √2.5, the new `floor`), not for a new set of smaller specks.
    fn settle(&self, pass: usize, set: &[Blob], score: f64, floor: &mut f64) -> bool {
        if score > FINAL_SCORE {
            return false;
        }
        let limit = self.passes[pass].config().min_radius * 0.7f64.sqrt();
        let alike = set.iter().map(|b| b.radius).fold(0.0, f64::max) / 2.5f64.sqrt();
        if alike >= limit {
            return true;
        }
        *floor = floor.max(alike);
        false
    }

    /// All candidates of the last [`Self::find`].
    pub fn candidates(&self) -> &[Blob] {
        &self.candidates
    }
}

/// Whether each blob of `set` has the shape that the labelling's pose gives a small disk at its mark, in
/// the pattern's x-y plane (the marks face along its z axis): the image of a circle under the projection's
/// local linear map `J` (2×2, pixels per metre along the plane's x and y) has moments `∝ J Jᵀ`, so its
/// shape is `N = (J Jᵀ)⁻¹ √det(J Jᵀ)`; within [`MAX_SHAPE_SPREAD`] of the blob's (relative Frobenius). A
/// set of clutter blobs that happens to fit the pattern's positions seldom has the pose's foreshortening.
fn shapes_fit(set: &[Blob], lab: &Labelling, marks: &[Point3], k: &Intrinsics) -> bool {
    let pose = &lab.camera_T_gripper;
    let (ex, ey) = (pose.rotation * geometry::Vec3::x(), pose.rotation * geometry::Vec3::y());
    lab.order.iter().zip(marks).all(|(&i, m)| {
        let x = pose * m;
        if x.z <= 0.0 {
            return false;
        }
        // d(pixel)/d(camera point) applied to the plane's axes.
        let d = |e: geometry::Vec3| {
            [
                k.fx * (e.x - x.x * e.z / x.z) / x.z + k.skew * (e.y - x.y * e.z / x.z) / x.z,
                k.fy * (e.y - x.y * e.z / x.z) / x.z,
            ]
        };
        let (jx, jy) = (d(ex), d(ey));
        let (a, b, c) =
            (jx[0] * jx[0] + jy[0] * jy[0], jx[0] * jx[1] + jy[0] * jy[1], jx[1] * jx[1] + jy[1] * jy[1]);
        let det = a * c - b * b;
        if det.is_nan() || det <= 0.0 {
            return false;
        }
        let sd = det.sqrt();
        let want = [c / sd, -b / sd, a / sd];
        let got = set[i].shape;
        frob([got[0] - want[0], got[1] - want[1], got[2] - want[2]]) <= MAX_SHAPE_SPREAD * frob(want)
    })
}

/// Per-blob features of the set score: log-area, log-contrast, log-background, shape `N`, irregularity.
struct Features {
    area: f64,
    contrast: f64,
    background: f64,
    shape: [f64; 3],
    irregular: f64,
}

impl Features {
    fn of(b: &Blob) -> Self {
        Self {
            area: b.area.ln(),
            contrast: b.contrast.max(1.0).ln(),
            background: (b.background.max(0.0) + 16.0).ln(),
            shape: b.shape,
            irregular: b.residual + 0.3 * (b.fill - 1.0).abs(),
        }
    }
}

/// Frobenius norm of a symmetric 2×2 `[a, b, c]`.
fn frob(s: [f64; 3]) -> f64 {
    (s[0] * s[0] + 2.0 * s[1] * s[1] + s[2] * s[2]).sqrt()
}

/// Score of a set (lower is better) and its largest shape spread.
fn score(f: &[Features], idx: &[usize]) -> (f64, f64) {
    let m = idx.len() as f64;
    let mean = |g: &dyn Fn(&Features) -> f64| idx.iter().map(|&i| g(&f[i])).sum::<f64>() / m;
    let (ma, mc, mb) = (mean(&|x| x.area), mean(&|x| x.contrast), mean(&|x| x.background));
    let ms = [mean(&|x| x.shape[0]), mean(&|x| x.shape[1]), mean(&|x| x.shape[2])];
    let norm = frob(ms).max(1e-9);
    let mut total = 0.0;
    let mut spread = 0.0f64;
    for &i in idx {
        let x = &f[i];
        let ds = frob([x.shape[0] - ms[0], x.shape[1] - ms[1], x.shape[2] - ms[2]]) / norm;
        spread = spread.max(ds);
        total += ((x.area - ma) / 0.15).powi(2)
            + ((x.contrast - mc) / 0.15).powi(2)
            + ((x.background - mb) / 0.3).powi(2)
            + (ds / 0.1).powi(2)
            + (x.irregular / 0.1).powi(2);
    }
    (total, spread)
}

/// The `n` blobs most alike one another in size, contrast, background and shape (the image ellipses of
/// disks on one plane are alike), sorted by `v` then `u`. An error when there are fewer than `n` blobs or
/// the best set is not consistent: area ratio above 2.5, contrast ratio above 2, or a shape further than
/// 0.35 (relative Frobenius distance of `N`) from the set's mean.
pub fn select_consistent(blobs: &[Blob], n: usize) -> Result<Vec<Blob>, MarkError> {
    best_set(blobs, n).map(|(set, _)| set)
}

/// [`select_consistent`] with the set's score per mark (lower is more alike).
fn best_set(blobs: &[Blob], n: usize) -> Result<(Vec<Blob>, f64), MarkError> {
    let mut sets = best_sets(blobs, n, 1)?;
    sets.pop().ok_or(MarkError::TooFew { found: 0, expected: n })?
}

/// A set sorted by `v` then `u` with its score per mark, or why it is not consistent.
type Scored = Result<(Vec<Blob>, f64), MarkError>;

/// The `keep` best-scoring `n`-subsets, best first, each as [`best_set`] gives it: the consistent set
/// with its score per mark, or why it is not consistent.
fn best_sets(blobs: &[Blob], n: usize, keep: usize) -> Result<Vec<Scored>, MarkError> {
    if n == 0 {
        return Ok(vec![Ok((Vec::new(), 0.0))]);
    }
    if blobs.len() < n {
        return Err(MarkError::TooFew { found: blobs.len(), expected: n });
    }
    let mut cand: Vec<Blob> = blobs.to_vec();
    cand.sort_by(|a, b| Features::of(a).irregular.total_cmp(&Features::of(b).irregular));
    cand.truncate(MAX_CANDIDATES.max(n));
    let feats: Vec<Features> = cand.iter().map(Features::of).collect();
    let mut search = SetSearch {
        irregular: feats.iter().map(|f| (f.irregular / 0.1).powi(2)).collect(),
        feats: &feats,
        idx: Vec::with_capacity(n),
        best: Vec::with_capacity(keep + 1),
        keep: keep.max(1),
    };
    search.descend(n, 0, 0.0);
    let sets = search.best.iter().map(|(total, spread, set)| {
        let mut out: Vec<Blob> = set.iter().map(|&i| cand[i]).collect();
        let ar = ratio(out.iter().map(|b| b.area));
        let cr = ratio(out.iter().map(|b| b.contrast));
        if ar > 2.5 || cr > 2.0 || *spread > MAX_SHAPE_SPREAD {
            return Err(MarkError::NotAlike { expected: n, area_ratio: ar, contrast_ratio: cr });
        }
        out.sort_by(|a, b| a.centre.y.total_cmp(&b.centre.y).then(a.centre.x.total_cmp(&b.centre.x)));
        Ok((out, total / n as f64))
    });
    Ok(sets.collect())
}

/// Branch and bound over the `n`-subsets of the candidates sorted by irregularity. A partial set is dropped
/// when its lower bound reaches the best score so far: the spread of its own log-area, log-contrast and
/// log-background about its own mean (the full set's spread about the full mean cannot be less), plus the
/// irregularity of its members and of the most regular candidates left. The result is the exhaustive
/// search's.
struct SetSearch<'a> {
    feats: &'a [Features],
    /// `(irregular / 0.1)²` per candidate, ascending.
    irregular: Vec<f64>,
    idx: Vec<usize>,
    /// The best sets so far, best first: score, shape spread, set.
    best: Vec<(f64, f64, Vec<usize>)>,
    /// How many best sets to keep.
    keep: usize,
}

impl SetSearch<'_> {
    /// Extends the partial set `idx` (irregularity terms `irr`) with candidates from `from` on.
    fn descend(&mut self, n: usize, from: usize, irr: f64) {
        let left = n - self.idx.len();
        if left == 0 {
            let (s, spread) = score(self.feats, &self.idx);
            if self.best.len() < self.keep || s < self.best[self.best.len() - 1].0 {
                let at = self.best.partition_point(|b| b.0 <= s);
                self.best.insert(at, (s, spread, self.idx.clone()));
                self.best.truncate(self.keep);
            }
            return;
        }
        // A partial set is dropped when its bound reaches the worst of the kept sets (once there are enough).
        let beaten = |best: &Vec<(f64, f64, Vec<usize>)>, keep: usize, bound: f64| {
            best.len() >= keep && best.last().is_some_and(|b| bound >= b.0)
        };
        for j in from..=self.feats.len() - left {
            // The most regular `left` candidates from j on (the list is sorted) bound the irregularity.
            let bound = irr + self.irregular[j..j + left].iter().sum::<f64>();
            if beaten(&self.best, self.keep, bound) {
                break;
            }
            self.idx.push(j);
            if !beaten(&self.best, self.keep, bound + spread_bound(self.feats, &self.idx)) {
                self.descend(n, j + 1, irr + self.irregular[j]);
            }
            self.idx.pop();
        }
    }
}

/// The spread terms of [`score`] in log-area, log-contrast and log-background of the partial set `idx` about
/// its own mean: a lower bound of those of any set that holds it.
fn spread_bound(f: &[Features], idx: &[usize]) -> f64 {
    if idx.len() < 2 {
        return 0.0;
    }
    let m = idx.len() as f64;
    let mean = |g: &dyn Fn(&Features) -> f64| idx.iter().map(|&i| g(&f[i])).sum::<f64>() / m;
    let (ma, mc, mb) = (mean(&|x| x.area), mean(&|x| x.contrast), mean(&|x| x.background));
    let term = |x: &Features| {
        ((x.area - ma) / 0.15).powi(2)
            + ((x.contrast - mc) / 0.15).powi(2)
            + ((x.background - mb) / 0.3).powi(2)
    };
    idx.iter().map(|&i| term(&f[i])).sum()
}

fn ratio(vals: impl Iterator<Item = f64>) -> f64 {
    let (lo, hi) = vals.fold((f64::INFINITY, 0.0f64), |(lo, hi), v| (lo.min(v), hi.max(v)));
    hi / lo.max(1e-9)
}

#[cfg(test)]
mod tests {
    use super::*;
    use geometry::Point2;
    use proptest::prelude::*;

    fn blob(i: usize, (area, contrast, background, irr, sk): (f64, f64, f64, f64, f64)) -> Blob {
        let shape = [1.0 + sk, 0.3 * sk, 1.0 / (1.0 + sk) + 0.09 * sk * sk];
        Blob {
            centre: Point2::new(10.0 * i as f64, 3.0 * i as f64),
            area,
            radius: (area / std::f64::consts::PI).sqrt(),
            contrast,
            background,
            aspect: 0.8,
            fill: 1.0,
            residual: irr,
            shape,
        }
    }

    /// The scores of every `n`-subset, ascending, by enumeration.
    fn exhaustive(blobs: &[Blob], n: usize) -> Vec<f64> {
        let f: Vec<Features> = blobs.iter().map(Features::of).collect();
        let mut best = Vec::new();
        let mut pick = |idx: &[usize]| best.push(score(&f, idx).0);
        let k = f.len();
        for a in 0..k {
            for b in a + 1..k {
                if n == 2 {
                    pick(&[a, b]);
                    continue;
                }
                for c in b + 1..k {
                    for d in c + 1..k {
                        pick(&[a, b, c, d]);
                    }
                }
            }
        }
        best.sort_by(f64::total_cmp);
        best
    }

    proptest! {
        #[test]
        fn branch_and_bound_finds_the_exhaustive_searchs_best_sets(
            feats in prop::collection::vec((5.0..400.0f64, 20.0..220.0f64, 0.0..200.0f64, 0.0..0.4f64, 0.0..2.0f64), 4..14),
            n in prop::sample::select(vec![2usize, 4]),
            keep in 1usize..4,
        ) {
            let blobs: Vec<Blob> = feats.iter().enumerate().map(|(i, &x)| blob(i, x)).collect();
            let f: Vec<Features> = blobs.iter().map(Features::of).collect();
            let mut search = SetSearch {
                irregular: Vec::new(),
                feats: &[],
                idx: Vec::new(),
                best: Vec::new(),
                keep,
            };
            // The search over the candidates sorted by irregularity, as `best_set` runs it.
            let mut order: Vec<usize> = (0..f.len()).collect();
            order.sort_by(|&a, &b| f[a].irregular.total_cmp(&f[b].irregular));
            let sorted: Vec<Features> = order.iter().map(|&i| Features::of(&blobs[i])).collect();
            search.irregular = sorted.iter().map(|x| (x.irregular / 0.1).powi(2)).collect();
            search.feats = &sorted;
            search.descend(n, 0, 0.0);
            // The `keep` best sets are the `keep` lowest scores of the enumeration.
            let e = exhaustive(&blobs, n);
            prop_assert_eq!(search.best.len(), keep.min(e.len()));
            for ((s, _, _), e) in search.best.iter().zip(&e) {
                prop_assert!((s - e).abs() <= 1e-9 * e.max(1.0), "branch and bound {s}, exhaustive {e}");
            }
        }
    }
}

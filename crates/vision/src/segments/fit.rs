//! Cutting chains into straight pieces, total-least-squares fits, merging, validation.

use super::edges::EdgeMap;
use super::nfa::{COS_TAU, Nfa};
use super::{Segment, SegmentParams};
use geometry::Point2;

/// Running sums of points for a total-least-squares line fit.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct LineSums {
    n: f64,
    sx: f64,
    sy: f64,
    sxx: f64,
    sxy: f64,
    syy: f64,
}

/// A fitted line: unit normal `n`, offset `c` (`n . x = c`), residual variance.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Line {
    pub n: [f64; 2],
    pub c: f64,
    pub var: f64,
}

impl Line {
    pub fn dist(&self, p: [f64; 2]) -> f64 {
        (self.n[0] * p[0] + self.n[1] * p[1] - self.c).abs()
    }
}

impl LineSums {
    pub fn add(&mut self, p: [f64; 2]) {
        self.n += 1.0;
        self.sx += p[0];
        self.sy += p[1];
        self.sxx += p[0] * p[0];
        self.sxy += p[0] * p[1];
        self.syy += p[1] * p[1];
    }

    /// Removes a point [`Self::add`]ed before (to rounding).
    pub fn remove(&mut self, p: [f64; 2]) {
        self.n -= 1.0;
        self.sx -= p[0];
        self.sy -= p[1];
        self.sxx -= p[0] * p[0];
        self.sxy -= p[0] * p[1];
        self.syy -= p[1] * p[1];
    }

    pub fn merged(&self, o: &LineSums) -> LineSums {
        LineSums {
            n: self.n + o.n,
            sx: self.sx + o.sx,
            sy: self.sy + o.sy,
            sxx: self.sxx + o.sxx,
            sxy: self.sxy + o.sxy,
            syy: self.syy + o.syy,
        }
    }

    /// The total-least-squares line (needs at least two distinct points).
    pub fn line(&self) -> Line {
        let inv = 1.0 / self.n;
        let (mx, my) = (self.sx * inv, self.sy * inv);
        let cxx = (self.sxx * inv - mx * mx).max(0.0);
        let cyy = (self.syy * inv - my * my).max(0.0);
        let cxy = self.sxy * inv - mx * my;
        // Smallest eigenvalue and its eigenvector (the normal) of [[cxx, cxy], [cxy, cyy]], without trigonometry.
        let half = 0.5 * (cxx + cyy);
        let root = (0.25 * (cxx - cyy) * (cxx - cyy) + cxy * cxy).sqrt();
        let var = (half - root).max(0.0);
        let lam = half - root;
        // (cxy, lam - cxx) and (lam - cyy, cxy) are both eigenvectors; take the longer one.
        let (ax, ay) = (cxy, lam - cxx);
        let (bx, by) = (lam - cyy, cxy);
        let (la, lb) = (ax * ax + ay * ay, bx * bx + by * by);
        let n = if la.max(lb) <= 1e-300 {
            [0.0, 1.0]
        } else if la >= lb {
            let r = la.sqrt();
            [ax / r, ay / r]
        } else {
            let r = lb.sqrt();
            [bx / r, by / r]
        };
        Line { n, c: n[0] * mx + n[1] * my, var }
    }
}

/// Distance beyond the fit tolerance at which [`SlidingWindow::bent`] refuses a window: far above the
/// rounding of its sliding sums (about 1e-9 px), so that it refuses only windows the exact fit refuses.
const SLIDING_MARGIN_PX: f64 = 1e-6;

/// Consecutive slides of the window's sums before they are summed afresh (bounds their rounding).
const SLIDES_PER_REFRESH: usize = 32;

/// The running sums of a chain's initial window `[i, i + m)` as it slides one point at a time (one point
/// removed, one added), relative to the chain's first point: a cheap test that refuses the windows that the
/// exact fit (fresh sums, `Fitter::cut_chain`) would refuse, so that only the others are fitted exactly.
struct SlidingWindow {
    origin: [f64; 2],
    start: Option<usize>,
    sums: LineSums,
    slides: usize,
}

impl SlidingWindow {
    fn new(origin: [f64; 2]) -> Self {
        Self { origin, start: None, sums: LineSums::default(), slides: 0 }
    }

    /// True when a point of the window `[i, i + m)` lies more than `tol` + [`SLIDING_MARGIN_PX`] from the
    /// window's total-least-squares line.
    fn bent(&mut self, i: usize, m: usize, tol: f64, at: impl Fn(usize) -> [f64; 2]) -> bool {
        let rel = |k: usize| {
            let p = at(k);
            [p[0] - self.origin[0], p[1] - self.origin[1]]
        };
        if self.start == Some(i.wrapping_sub(1)) && self.slides < SLIDES_PER_REFRESH && i > 0 {
            self.sums.remove(rel(i - 1));
            self.sums.add(rel(i + m - 1));
            self.slides += 1;
        } else {
            self.sums = LineSums::default();
            for k in i..i + m {
                self.sums.add(rel(k));
            }
            self.slides = 0;
        }
        self.start = Some(i);
        let line = self.sums.line();
        (i..i + m).any(|k| line.dist(rel(k)) > tol + SLIDING_MARGIN_PX)
    }
}

/// A straight piece of a chain.
#[derive(Clone, Copy, Debug)]
struct Piece {
    sums: LineSums,
    line: Line,
    /// End points projected on the line, ordered along `dir`.
    a: [f64; 2],
    b: [f64; 2],
    /// Sum of the gradient vectors (polarity).
    g: [f64; 2],
    alive: bool,
}

impl Piece {
    fn dir(&self) -> [f64; 2] {
        [self.line.n[1], -self.line.n[0]]
    }

    fn len(&self) -> f64 {
        ((self.b[0] - self.a[0]).powi(2) + (self.b[1] - self.a[1]).powi(2)).sqrt()
    }
}

/// Working buffers of the fitting stage (kept from one image to the next).
#[derive(Debug, Default)]
pub(crate) struct Fitter {
    pieces: Vec<Piece>,
    bins: SpatialBins,
    cand: Vec<u32>,
}

fn project(line: &Line, p: [f64; 2]) -> [f64; 2] {
    let d = line.n[0] * p[0] + line.n[1] * p[1] - line.c;
    [p[0] - d * line.n[0], p[1] - d * line.n[1]]
}

impl Fitter {
    pub fn run(&mut self, map: &mut EdgeMap, params: &SegmentParams, nfa: &Nfa, out: &mut Vec<Segment>) {
        self.pieces.clear();
        let tol = params.fit_tolerance;
        // Points of the initial window: a chain step is between 1 and sqrt(2) pixels long.
        let m = ((params.min_length / std::f64::consts::SQRT_2).ceil() as usize).max(4);
        for ci in 0..map.chains.len() {
            let (s, e) = map.chains[ci];
            let pts = &map.chain_points[s as usize..e as usize];
            if pts.len() < m {
                continue;
            }
            self.cut_chain(map, pts, m, tol);
        }
        self.merge(params);
        for p in self.pieces.iter().filter(|p| p.alive) {
            if p.len() < params.min_length {
                continue;
            }
            if let Some(seg) = validate(map, nfa, p, params.log_eps) {
                out.push(seg);
            }
        }
    }

    fn cut_chain(&mut self, map: &EdgeMap, pts: &[u32], m: usize, tol: f64) {
        let at = |i: usize| {
            let q = map.sub[pts[i] as usize];
            [q[0] as f64, q[1] as f64]
        };
        let n = pts.len();
        let mut window = SlidingWindow::new(at(0));
        let mut i = 0;
        while i + m <= n {
            if window.bent(i, m, tol, at) {
                i += 1;
                continue;
            }
            let mut sums = LineSums::default();
            for k in i..i + m {
                sums.add(at(k));
            }
            let mut line = sums.line();
            if (i..i + m).any(|k| line.dist(at(k)) > tol) {
                i += 1;
                continue;
            }
            let mut j = i + m;
            let mut last = j - 1;
            while j < n {
                let p = at(j);
                if line.dist(p) <= tol {
                    sums.add(p);
                    line = sums.line();
                    last = j;
                    j += 1;
                    continue;
                }
                // One outlier is skipped when the next two points are back on the line.
                if j + 2 < n && line.dist(at(j + 1)) <= tol && line.dist(at(j + 2)) <= tol {
                    j += 1;
                    continue;
                }
                break;
            }
            self.push_piece(map, pts, i, last + 1, tol);
            i = last + 1;
        }
    }

    /// Refits points `[i, j)` of a chain, dropping the two points at each end (their gradient mixes with the
    /// neighbouring edge at a corner) when the piece is long enough.
    fn push_piece(&mut self, map: &EdgeMap, pts: &[u32], i: usize, j: usize, tol: f64) {
        let at = |k: usize| {
            let q = map.sub[pts[k] as usize];
            [q[0] as f64, q[1] as f64]
        };
        let trim = if j - i >= 12 { 2 } else { 0 };
        let mut rough = LineSums::default();
        for k in i + trim..j - trim {
            rough.add(at(k));
        }
        let rough_line = rough.line();
        let mut sums = LineSums::default();
        let mut g = [0.0, 0.0];
        for k in i + trim..j - trim {
            let p = at(k);
            if rough_line.dist(p) <= tol {
                sums.add(p);
            }
            let idx = pts[k] as usize;
            g[0] += map.gx[idx] as f64;
            g[1] += map.gy[idx] as f64;
        }
        if sums.n < 3.0 {
            return;
        }
        let mut line = sums.line();
        if line.n[0] * g[0] + line.n[1] * g[1] < 0.0 {
            line.n = [-line.n[0], -line.n[1]];
            line.c = -line.c;
        }
        let mut a = project(&line, at(i));
        let mut b = project(&line, at(j - 1));
        let d = [line.n[1], -line.n[0]];
        if (b[0] - a[0]) * d[0] + (b[1] - a[1]) * d[1] < 0.0 {
            std::mem::swap(&mut a, &mut b);
        }
        self.pieces.push(Piece { sums, line, a, b, g, alive: true });
    }

    /// Greedily merges near-collinear pieces of the same polarity separated by a small gap: for each piece in
    /// turn, every other piece in index order (the candidates of its grid cells, [`SpatialBins`]), the
    /// merged piece taking the first one's place; until a pass merges nothing.
    fn merge(&mut self, params: &SegmentParams) {
        let limits = MergeLimits {
            cos_max: params.merge_angle_deg.to_radians().cos(),
            off_tol: params.fit_tolerance.max(1.0),
            gap_max: params.merge_gap,
        };
        let (mut bins, mut cand) = (std::mem::take(&mut self.bins), std::mem::take(&mut self.cand));
        loop {
            let mut merged_any = false;
            let n = self.pieces.len();
            bins.reset(&self.pieces, &limits);
            for (i, p) in self.pieces.iter().enumerate().filter(|(_, p)| p.alive) {
                bins.insert(i, p);
            }
            for x in 0..n {
                if !self.pieces[x].alive {
                    continue;
                }
                bins.candidates(&self.pieces[x], n, &mut cand);
                let mut c = 0;
                while c < cand.len() {
                    let y = cand[c] as usize;
                    c += 1;
                    if x == y || !self.pieces[y].alive {
                        continue;
                    }
                    let Some(m) = merged(&self.pieces[x], &self.pieces[y], &limits) else { continue };
                    self.pieces[x] = m;
                    self.pieces[y].alive = false;
                    merged_any = true;
                    // The merged piece is longer: its candidates after `y` again.
                    bins.insert(x, &m);
                    bins.candidates(&m, n, &mut cand);
                    c = cand.partition_point(|&v| v as usize <= y);
                }
            }
            if !merged_any {
                break;
            }
        }
        (self.bins, self.cand) = (bins, cand);
    }
}

/// When two pieces merge ([`Fitter::merge`]).
struct MergeLimits {
    /// Least cosine between their normals.
    cos_max: f64,
    /// Largest distance of an end point to the other's line, and to the merged line.
    off_tol: f64,
    /// Largest gap between them along the first one's direction.
    gap_max: f64,
}

/// The piece `p` merged with `q` (one total-least-squares fit over both), when they pass `limits`.
fn merged(p: &Piece, q: &Piece, limits: &MergeLimits) -> Option<Piece> {
    let cos = p.line.n[0] * q.line.n[0] + p.line.n[1] * q.line.n[1];
    if cos < limits.cos_max {
        return None;
    }
    // Gap between the two intervals along p's direction (negative when they overlap: duplicates, e.g. both
    // halves of a staircase edge).
    let d = p.dir();
    let along = |e: [f64; 2]| (e[0] - p.a[0]) * d[0] + (e[1] - p.a[1]) * d[1];
    let (qa, qb) = (along(q.a), along(q.b));
    let (pa, pb) = (0.0, along(p.b));
    let gap = (qa.min(qb) - pb).max(pa - qa.max(qb));
    let lateral = p.line.dist(q.a).max(p.line.dist(q.b));
    if gap > limits.gap_max || lateral > limits.off_tol {
        return None;
    }
    let sums = p.sums.merged(&q.sums);
    let mut line = sums.line();
    if line.n[0] * p.line.n[0] + line.n[1] * p.line.n[1] < 0.0 {
        line.n = [-line.n[0], -line.n[1]];
        line.c = -line.c;
    }
    if [p.a, p.b, q.a, q.b].iter().any(|&e| line.dist(e) > limits.off_tol) {
        return None;
    }
    // New ends: the extreme projections along the merged direction.
    let dm = [line.n[1], -line.n[0]];
    let ends = [p.a, p.b, q.a, q.b];
    let key = |e: &[f64; 2]| e[0] * dm[0] + e[1] * dm[1];
    let lo = ends.iter().min_by(|x, y| key(x).total_cmp(&key(y))).copied().unwrap_or(p.a);
    let hi = ends.iter().max_by(|x, y| key(x).total_cmp(&key(y))).copied().unwrap_or(p.b);
    let (a, b) = (project(&line, lo), project(&line, hi));
    let g = [p.g[0] + q.g[0], p.g[1] + q.g[1]];
    Some(Piece { sums, line, a, b, g, alive: true })
}

/// Spacing of the points at which a piece is entered in [`SpatialBins`], pixels (half a cell).
const BIN_SAMPLE_PX: f64 = 4.0;

/// Piece indices by the grid cells (8 px) of points every [`BIN_SAMPLE_PX`] along them. Two pieces that
/// merge ([`merged`]) come within `off_tol + gap_max` of each other (a point of the second lies within
/// `off_tol` of the first's line, at most `gap_max` beyond its ends): the candidates of a piece, the pieces of
/// the cells within `off_tol + gap_max + BIN_SAMPLE_PX + 1` of its points, hold every piece it can merge
/// with. Pieces with a non-finite end are candidates of every piece. Reused from one merge pass (and image)
/// to the next ([`Self::reset`]): the cells keep their buffers.
#[derive(Debug, Default)]
struct SpatialBins {
    /// The pieces of each cell (at least `dims.0 * dims.1` cells; only those in `touched` are not empty).
    cells: Vec<Vec<u32>>,
    touched: Vec<u32>,
    origin: [f64; 2],
    cell_px: f64,
    dims: (usize, usize),
    reach: f64,
    wild: Vec<u32>,
    /// `stamp` on the cells and the pieces one call of [`Self::candidates`] has taken already.
    cell_seen: Vec<u32>,
    piece_seen: Vec<u32>,
    stamp: u32,
}

impl SpatialBins {
    /// Empty bins for `pieces` (a fresh grid over their finite ends).
    #[cfg(test)]
    fn new(pieces: &[Piece], limits: &MergeLimits) -> Self {
        let mut bins = Self::default();
        bins.reset(pieces, limits);
        bins
    }

    /// Empties the bins and sets their grid for `pieces`, as [`Self::new`] would.
    fn reset(&mut self, pieces: &[Piece], limits: &MergeLimits) {
        let ends = pieces.iter().filter(|p| p.alive).flat_map(|p| [p.a, p.b]);
        let finite = ends.filter(|e| e[0].is_finite() && e[1].is_finite());
        let (lo, hi) = finite.fold(([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]), |(lo, hi), e| {
            ([lo[0].min(e[0]), lo[1].min(e[1])], [hi[0].max(e[0]), hi[1].max(e[1])])
        });
        let reach = limits.off_tol + limits.gap_max + BIN_SAMPLE_PX + 1.0;
        let margin = reach + 2.0;
        let origin = [lo[0] - margin, lo[1] - margin];
        let extent = (hi[0] - lo[0]).max(hi[1] - lo[1]) + 2.0 * margin;
        // 8 px cells, coarser when the pieces spread over more than 2048 cells across.
        let cell_px = if extent.is_finite() { (extent / 2048.0).max(8.0) } else { 8.0 };
        let dims = if extent.is_finite() {
            (
                ((hi[0] - origin[0] + margin) / cell_px) as usize + 1,
                ((hi[1] - origin[1] + margin) / cell_px) as usize + 1,
            )
        } else {
            (1, 1)
        };
        let cells = dims.0 * dims.1;
        for &c in &self.touched {
            self.cells[c as usize].clear();
        }
        self.touched.clear();
        if self.cells.len() < cells {
            self.cells.resize_with(cells, Vec::new);
        }
        (self.origin, self.cell_px, self.dims, self.reach) = (origin, cell_px, dims, reach);
        self.wild.clear();
        self.cell_seen.clear();
        self.cell_seen.resize(cells, 0);
        self.piece_seen.clear();
        self.piece_seen.resize(pieces.len(), 0);
        self.stamp = 0;
    }

    /// Points at most [`BIN_SAMPLE_PX`] apart from `a` to `b` (both included); None when an end is not
    /// finite.
    fn points(a: [f64; 2], b: [f64; 2]) -> Option<impl Iterator<Item = [f64; 2]>> {
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let len = dx.hypot(dy);
        if !len.is_finite() {
            return None;
        }
        let n = (len / BIN_SAMPLE_PX).ceil().max(1.0) as usize;
        Some((0..=n).map(move |i| {
            let t = i as f64 / n as f64;
            [a[0] + t * dx, a[1] + t * dy]
        }))
    }

    fn cell(&self, x: f64, y: f64) -> (usize, usize) {
        let cx = ((x - self.origin[0]) / self.cell_px).floor().clamp(0.0, (self.dims.0 - 1) as f64);
        let cy = ((y - self.origin[1]) / self.cell_px).floor().clamp(0.0, (self.dims.1 - 1) as f64);
        (cx as usize, cy as usize)
    }

    fn insert(&mut self, i: usize, p: &Piece) {
        let Some(points) = Self::points(p.a, p.b) else {
            self.wild.push(i as u32);
            return;
        };
        let mut last = usize::MAX;
        for q in points {
            let (cx, cy) = self.cell(q[0], q[1]);
            let c = cy * self.dims.0 + cx;
            if c != last && self.cells[c].last() != Some(&(i as u32)) {
                if self.cells[c].is_empty() {
                    self.touched.push(c as u32);
                }
                self.cells[c].push(i as u32);
            }
            last = c;
        }
    }

    /// The candidates of piece `p` among `count` pieces (the pieces the bins were made for), sorted, each
    /// once: the pieces of the cells within `reach` of its points, and the wild ones. A cell whose windows
    /// overlap is visited once and a piece entered once (stamps), so only the distinct pieces are sorted.
    fn candidates(&mut self, p: &Piece, count: usize, out: &mut Vec<u32>) {
        out.clear();
        let Some(points) = Self::points(p.a, p.b) else {
            out.extend(0..count as u32);
            return;
        };
        self.stamp = self.stamp.wrapping_add(1);
        if self.stamp == 0 {
            self.cell_seen.fill(0);
            self.piece_seen.fill(0);
            self.stamp = 1;
        }
        let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
        for q in points {
            let (ax, ay) = self.cell(q[0] - self.reach, q[1] - self.reach);
            let (bx, by) = self.cell(q[0] + self.reach, q[1] + self.reach);
            if (ax, ay, bx, by) == (x0, y0, x1, y1) {
                continue;
            }
            (x0, y0, x1, y1) = (ax, ay, bx, by);
            for cy in ay..=by {
                for cx in ax..=bx {
                    let c = cy * self.dims.0 + cx;
                    if self.cell_seen[c] != self.stamp {
                        self.cell_seen[c] = self.stamp;
                        take_unseen(&self.cells[c], &mut self.piece_seen, self.stamp, out);
                    }
                }
            }
        }
        take_unseen(&self.wild, &mut self.piece_seen, self.stamp, out);
        out.sort_unstable();
    }
}

/// Appends to `out` the pieces of `list` not yet marked with `stamp` in `seen`, and marks them.
fn take_unseen(list: &[u32], seen: &mut [u32], stamp: u32, out: &mut Vec<u32>) {
    for &i in list {
        if let Some(s) = seen.get_mut(i as usize).filter(|s| **s != stamp) {
            *s = stamp;
            out.push(i);
        }
    }
}

/// The a contrario test along the piece; returns the segment when it is meaningful.
fn validate(map: &EdgeMap, nfa: &Nfa, p: &Piece, log_eps: f64) -> Option<Segment> {
    let len = p.len();
    let steps = len.floor() as usize;
    let d = p.dir();
    let (w, h) = (map.width as i64, map.height as i64);
    let (mut n, mut k) = (0usize, 0usize);
    let mut contrast = 0.0;
    for s in 0..=steps {
        let t = s as f64 + 0.5 * (len - steps as f64);
        let u = (p.a[0] + t * d[0]).round() as i64;
        let v = (p.a[1] + t * d[1]).round() as i64;
        if u < 1 || v < 1 || u >= w - 1 || v >= h - 1 {
            continue;
        }
        let idx = (v * w + u) as usize;
        let (gx, gy) = (map.gx[idx] as f64, map.gy[idx] as f64);
        let g = (gx * gx + gy * gy).sqrt();
        n += 1;
        contrast += g;
        if g > 0.0 && gx * p.line.n[0] + gy * p.line.n[1] >= COS_TAU * g {
            k += 1;
        }
    }
    let log_nfa = nfa.log_nfa(n, k);
    if log_nfa > log_eps {
        return None;
    }
    let rms = p.line.var.sqrt();
    Some(Segment {
        p0: Point2::new(p.a[0], p.a[1]),
        p1: Point2::new(p.b[0], p.b[1]),
        normal: p.line.n,
        offset: p.line.c,
        rms,
        contrast: contrast / (8.0 * n as f64),
        log_nfa,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, RngExt, SeedableRng};

    /// A piece fitted to points along `p0 -> p1` (each moved across the line by up to `wobble` px), with the
    /// normal's polarity `sign`.
    fn piece(p0: [f64; 2], p1: [f64; 2], wobble: f64, sign: f64, rng: &mut impl Rng) -> Piece {
        let mut sums = LineSums::default();
        let (dx, dy) = (p1[0] - p0[0], p1[1] - p0[1]);
        let len = dx.hypot(dy);
        for i in 0..=8 {
            let t = i as f64 / 8.0;
            let off = rng.random_range(-wobble..=wobble);
            sums.add([p0[0] + t * dx - off * dy / len, p0[1] + t * dy + off * dx / len]);
        }
        let mut line = sums.line();
        let g = [-dy * sign, dx * sign];
        if line.n[0] * g[0] + line.n[1] * g[1] < 0.0 {
            line.n = [-line.n[0], -line.n[1]];
            line.c = -line.c;
        }
        let (mut a, mut b) = (project(&line, p0), project(&line, p1));
        let d = [line.n[1], -line.n[0]];
        if (b[0] - a[0]) * d[0] + (b[1] - a[1]) * d[1] < 0.0 {
            std::mem::swap(&mut a, &mut b);
        }
        Piece { sums, line, a, b, g, alive: true }
    }

    /// On random chains (straight stretches at any angle, sub-pixel noise, corners and wiggles, up to 2000 px
    /// from the origin) every window the sliding test refuses is refused by the exact fit, and the test
    /// refuses most of the windows that are bent.
    #[test]
    fn sliding_window_refuses_only_windows_the_exact_fit_refuses() {
        let (m, tol) = (9, 1.0);
        let (mut refused, mut bent) = (0, 0);
        for seed in 0..20u64 {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let mut p = [rng.random_range(0.0..2000.0), rng.random_range(0.0..2000.0)];
            let mut angle: f64 = rng.random_range(0.0..std::f64::consts::TAU);
            let mut pts = Vec::new();
            for _ in 0..3000 {
                if rng.random_bool(0.08) {
                    angle += rng.random_range(-1.5..1.5);
                }
                p = [p[0] + angle.cos(), p[1] + angle.sin()];
                let wiggle = if rng.random_bool(0.3) { 0.9 } else { 0.05 };
                pts.push([
                    p[0] + rng.random_range(-wiggle..wiggle),
                    p[1] + rng.random_range(-wiggle..wiggle),
                ]);
            }
            let at = |k: usize| pts[k];
            let mut window = SlidingWindow::new(at(0));
            for i in 0..pts.len() - m {
                let mut sums = LineSums::default();
                (i..i + m).for_each(|k| sums.add(at(k)));
                let line = sums.line();
                let exact = (i..i + m).any(|k| line.dist(at(k)) > tol);
                let sliding = window.bent(i, m, tol, at);
                assert!(!sliding || exact, "seed {seed}, window {i}");
                refused += sliding as usize;
                bent += exact as usize;
            }
        }
        assert!(refused as f64 > 0.99 * bent as f64, "{refused} of {bent} bent windows refused");
    }

    /// The merge over every pair in index order (what the direction bins must reproduce).
    fn merge_all_pairs(pieces: &mut [Piece], limits: &MergeLimits) {
        loop {
            let mut merged_any = false;
            for x in 0..pieces.len() {
                for y in 0..pieces.len() {
                    if x == y || !pieces[x].alive || !pieces[y].alive {
                        continue;
                    }
                    if let Some(m) = merged(&pieces[x], &pieces[y], limits) {
                        pieces[x] = m;
                        pieces[y].alive = false;
                        merged_any = true;
                    }
                }
            }
            if !merged_any {
                return;
            }
        }
    }

    /// The candidates as they were gathered before the stamps: every window's cells appended, sorted, deduped.
    fn candidates_appending_every_window(bins: &SpatialBins, p: &Piece, count: usize) -> Vec<u32> {
        let Some(points) = SpatialBins::points(p.a, p.b) else { return (0..count as u32).collect() };
        let mut out = Vec::new();
        for q in points {
            let (ax, ay) = bins.cell(q[0] - bins.reach, q[1] - bins.reach);
            let (bx, by) = bins.cell(q[0] + bins.reach, q[1] + bins.reach);
            for cy in ay..=by {
                for cx in ax..=bx {
                    out.extend_from_slice(&bins.cells[cy * bins.dims.0 + cx]);
                }
            }
        }
        out.extend_from_slice(&bins.wild);
        out.sort_unstable();
        out.dedup();
        out
    }

    /// The stamped candidates are the former ones (every window's cells, sorted and deduped), call after call,
    /// with wild pieces (a non-finite end) among them and the stamp wrapping around.
    #[test]
    fn stamped_candidates_equal_every_window_appended() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut pieces: Vec<Piece> = (0..400)
            .map(|_| {
                let p0 = [rng.random_range(0.0..300.0), rng.random_range(0.0..200.0)];
                let (a, len): (f64, f64) =
                    (rng.random_range(0.0..std::f64::consts::TAU), rng.random_range(2.0..80.0));
                piece(p0, [p0[0] + len * a.cos(), p0[1] + len * a.sin()], 0.3, 1.0, &mut rng)
            })
            .collect();
        pieces[17].b = [f64::NAN, 3.0];
        pieces[230].a = [f64::INFINITY, 3.0];
        let limits = MergeLimits { cos_max: 0.99, off_tol: 1.0, gap_max: 3.0 };
        // Bins reset from another piece set (far off: another grid) before these pieces.
        let other: Vec<Piece> =
            pieces[..50].iter().map(|p| Piece { a: [p.a[0] + 900.0, p.a[1]], ..*p }).collect();
        let mut bins = SpatialBins::new(&other, &limits);
        for (i, p) in other.iter().enumerate() {
            bins.insert(i, p);
        }
        bins.reset(&pieces, &limits);
        for (i, p) in pieces.iter().enumerate() {
            bins.insert(i, p);
        }
        let mut out = Vec::new();
        for round in 0..3 {
            if round == 2 {
                bins.stamp = u32::MAX - 150;
            }
            for (i, p) in pieces.iter().enumerate() {
                bins.candidates(p, pieces.len(), &mut out);
                assert_eq!(
                    out,
                    candidates_appending_every_window(&bins, p, pieces.len()),
                    "round {round}, piece {i}"
                );
            }
        }
    }

    /// Broken lines (pieces with gaps of 0-4 px, directions within a few degrees, both polarities) among
    /// random short pieces, at several merge angles: the merge through the grid cells leaves exactly the
    /// pieces of the all-pairs merge, bit for bit, with the cells reused from case to case.
    #[test]
    fn spatial_bins_merge_exactly_as_all_pairs() {
        // One fitter for every case: its bins are reused from one piece set to the next.
        let mut fitter = Fitter::default();
        for seed in 0..12u64 {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let mut pieces = Vec::new();
            for _ in 0..20 {
                let (x, y) = (rng.random_range(0.0..600.0), rng.random_range(0.0..400.0));
                let angle: f64 = rng.random_range(0.0..std::f64::consts::TAU);
                let sign = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
                let mut t = 0.0;
                for _ in 0..rng.random_range(2..8) {
                    let a = angle + rng.random_range(-0.04..0.04);
                    let len = rng.random_range(8.0..40.0);
                    let p0 = [x + t * angle.cos(), y + t * angle.sin()];
                    let p1 = [p0[0] + len * a.cos(), p0[1] + len * a.sin()];
                    pieces.push(piece(p0, p1, 0.3, sign, &mut rng));
                    t += len + rng.random_range(-1.0..4.0);
                }
            }
            for _ in 0..200 {
                let p0 = [rng.random_range(0.0..600.0), rng.random_range(0.0..400.0)];
                let a: f64 = rng.random_range(0.0..std::f64::consts::TAU);
                let p1 = [p0[0] + 10.0 * a.cos(), p0[1] + 10.0 * a.sin()];
                pieces.push(piece(p0, p1, 0.5, 1.0, &mut rng));
            }
            for angle_deg in [0.0, 3.0, 10.0, 44.0] {
                let params = SegmentParams { merge_angle_deg: angle_deg, ..SegmentParams::default() };
                let limits = MergeLimits {
                    cos_max: params.merge_angle_deg.to_radians().cos(),
                    off_tol: params.fit_tolerance.max(1.0),
                    gap_max: params.merge_gap,
                };
                let mut reference = pieces.clone();
                merge_all_pairs(&mut reference, &limits);
                fitter.pieces = pieces.clone();
                fitter.merge(&params);
                let key = |p: &Piece| (p.alive, p.a, p.b, p.line.n, p.line.c);
                let (got, want): (Vec<_>, Vec<_>) =
                    (fitter.pieces.iter().map(key).collect(), reference.iter().map(key).collect());
                assert_eq!(got, want, "seed {seed}, merge angle {angle_deg}");
                let alive = reference.iter().filter(|p| p.alive).count();
                assert!(angle_deg == 0.0 || alive < pieces.len(), "seed {seed}: nothing merged");
            }
        }
    }
}

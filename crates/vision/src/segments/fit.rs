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

/// Working buffers of the fitting stage.
#[derive(Debug, Default)]
pub(crate) struct Fitter {
    pieces: Vec<Piece>,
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
        let mut i = 0;
        while i + m <= n {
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

    /// Greedily merges near-collinear pieces of the same polarity separated by a small gap.
    fn merge(&mut self, params: &SegmentParams) {
        let cos_max = params.merge_angle_deg.to_radians().cos();
        let off_tol = params.fit_tolerance.max(1.0);
        let gap_max = params.merge_gap;
        loop {
            let mut merged_any = false;
            for x in 0..self.pieces.len() {
                if !self.pieces[x].alive {
                    continue;
                }
                for y in 0..self.pieces.len() {
                    if x == y || !self.pieces[y].alive {
                        continue;
                    }
                    let (p, q) = (&self.pieces[x], &self.pieces[y]);
                    let cos = p.line.n[0] * q.line.n[0] + p.line.n[1] * q.line.n[1];
                    if cos < cos_max {
                        continue;
                    }
                    // Gap between the two intervals along p's direction (negative when they overlap:
                    // duplicates, e.g. both halves of a staircase edge).
                    let d = p.dir();
                    let along = |e: [f64; 2]| (e[0] - p.a[0]) * d[0] + (e[1] - p.a[1]) * d[1];
                    let (qa, qb) = (along(q.a), along(q.b));
                    let (pa, pb) = (0.0, along(p.b));
                    let gap = (qa.min(qb) - pb).max(pa - qa.max(qb));
                    let lateral = p.line.dist(q.a).max(p.line.dist(q.b));
                    if gap > gap_max || lateral > off_tol {
                        continue;
                    }
                    let sums = p.sums.merged(&q.sums);
                    let mut line = sums.line();
                    if line.n[0] * p.line.n[0] + line.n[1] * p.line.n[1] < 0.0 {
                        line.n = [-line.n[0], -line.n[1]];
                        line.c = -line.c;
                    }
                    if [p.a, p.b, q.a, q.b].iter().any(|&e| line.dist(e) > off_tol) {
                        continue;
                    }
                    // New ends: the extreme projections along the merged direction.
                    let dm = [line.n[1], -line.n[0]];
                    let ends = [p.a, p.b, q.a, q.b];
                    let key = |e: &[f64; 2]| e[0] * dm[0] + e[1] * dm[1];
                    let lo = ends.iter().min_by(|x, y| key(x).total_cmp(&key(y))).copied().unwrap_or(p.a);
                    let hi = ends.iter().max_by(|x, y| key(x).total_cmp(&key(y))).copied().unwrap_or(p.b);
                    let a = project(&line, lo);
                    let b = project(&line, hi);
                    let g = [p.g[0] + q.g[0], p.g[1] + q.g[1]];
                    self.pieces[x] = Piece { sums, line, a, b, g, alive: true };
                    self.pieces[y].alive = false;
                    merged_any = true;
                }
            }
            if !merged_any {
                break;
            }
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

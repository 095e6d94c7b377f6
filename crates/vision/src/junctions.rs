//! Junctions from segment end points: L, T, Y (fork) and arrow, with the vertex at the least-squares
//! intersection of the supporting lines.
//!
//! Two end points of different segments belong to one junction when their supporting lines cross within
//! `radius` of both (and the lines differ in direction by at least `min_angle_deg`); clusters are the connected
//! components of that relation (union-find). An end point whose line meets the interior of another segment
//! within `radius` makes that segment pass through the junction (the bar of a T). The type follows from the
//! rays leaving the vertex along its segments (the paper's section 4, step 2): two rays make an L; three make a
//! T when the largest angular gap between consecutive rays is 180 degrees within `collinear_tol_deg`, an arrow
//! when it is larger, a fork (Y) when all gaps are below 180 degrees; four or more make a multiple junction.

use crate::segments::Segment;
use geometry::Point2;
use geometry::union_find::UnionFind;
use nalgebra::{Matrix2, Vector2};
use thiserror::Error;

/// The shape of a junction.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JunctionKind {
    /// Two segments meeting at a corner.
    L,
    /// Three rays, two of them collinear (often an occlusion: a weak vertex).
    T,
    /// Three rays, every angle between neighbours below 180 degrees.
    Fork,
    /// Three rays, one angle between neighbours above 180 degrees.
    Arrow,
    /// Four or more rays.
    Multi,
}

/// One end of a segment: `end` 0 is `p0`, 1 is `p1`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct SegmentEnd {
    /// Index of the segment in the slice given to [`find_junctions`].
    pub segment: usize,
    /// 0 for `p0`, 1 for `p1`.
    pub end: u8,
}

/// A junction of segments.
#[derive(Clone, Debug, PartialEq)]
pub struct Junction {
    /// Least-squares intersection of the supporting lines, pixels.
    pub position: Point2,
    /// The shape.
    pub kind: JunctionKind,
    /// Segment ends that meet here.
    pub ends: Vec<SegmentEnd>,
    /// Segments whose interior passes through the junction (the bar of a T).
    pub through: Vec<usize>,
    /// Root-mean-square distance of `position` to the supporting lines, pixels.
    pub residual: f64,
    /// The junction's information in units of its segments' end-point variance: `W = Σ n nᵀ / k` over the
    /// supporting lines (unit normals `n`), `k` the variance of the line at the junction over that at the
    /// segment's ends ([`extrapolation`]); `s² W⁻¹` is the covariance of `position` when each segment end
    /// lies off its true line with variance `s²`.
    pub weight: Matrix2<f64>,
    /// Unit directions of the rays leaving the vertex, sorted by angle `atan2(v, u)`.
    pub rays: Vec<[f64; 2]>,
}

/// Tuning of the junction search.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct JunctionParams {
    /// Largest distance from an end point to the junction vertex, pixels.
    pub radius: f64,
    /// Smallest angle between the supporting lines of two segments that meet, degrees.
    pub min_angle_deg: f64,
    /// Tolerance on 180 degrees that makes three rays a T, degrees.
    pub collinear_tol_deg: f64,
}

impl Default for JunctionParams {
    fn default() -> Self {
        Self { radius: 6.0, min_angle_deg: 12.0, collinear_tol_deg: 8.0 }
    }
}

/// Errors of the junction search.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum JunctionError {
    /// A parameter is out of range.
    #[error("junction parameter `{name}` {what}")]
    BadParameter {
        /// The field name in [`JunctionParams`].
        name: &'static str,
        /// What is wrong with it.
        what: &'static str,
    },
}

impl JunctionParams {
    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), JunctionError> {
        let bad = |name, what| Err(JunctionError::BadParameter { name, what });
        if !(self.radius.is_finite() && self.radius > 0.0) {
            return bad("radius", "must be a positive distance in pixels");
        }
        if !(self.min_angle_deg.is_finite() && (0.0..90.0).contains(&self.min_angle_deg)) {
            return bad("min_angle_deg", "must be in [0, 90) degrees");
        }
        if !(self.collinear_tol_deg.is_finite() && (0.0..60.0).contains(&self.collinear_tol_deg)) {
            return bad("collinear_tol_deg", "must be in [0, 60) degrees");
        }
        Ok(())
    }
}

fn end_point(s: &Segment, end: u8) -> Point2 {
    if end == 0 { s.p0 } else { s.p1 }
}

/// Intersection of the supporting lines of two segments; None when they are parallel.
fn intersect(a: &Segment, b: &Segment) -> Option<Point2> {
    let det = a.normal[0] * b.normal[1] - a.normal[1] * b.normal[0];
    if det.abs() < 1e-9 {
        return None;
    }
    let x = (a.offset * b.normal[1] - a.normal[1] * b.offset) / det;
    let y = (a.normal[0] * b.offset - a.offset * b.normal[0]) / det;
    Some(Point2::new(x, y))
}

/// |sin| of the angle between the supporting lines of two segments.
fn sin_between(a: &Segment, b: &Segment) -> f64 {
    (a.normal[0] * b.normal[1] - a.normal[1] * b.normal[0]).abs()
}

/// A uniform grid of ids over the plane (cells of side `cell`, pixels).
#[derive(Clone, Debug)]
pub(crate) struct Grid {
    cell: f64,
    ox: f64,
    oy: f64,
    nx: usize,
    ny: usize,
    cells: Vec<Vec<u32>>,
}

impl Grid {
    /// A grid covering `points` (finite), with cells of at least `cell` pixels (larger when the extent is huge).
    fn new(points: impl Iterator<Item = Point2>, cell: f64) -> Grid {
        let (mut x0, mut y0, mut x1, mut y1) =
            (f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
        for p in points {
            (x0, y0, x1, y1) = (x0.min(p.x), y0.min(p.y), x1.max(p.x), y1.max(p.y));
        }
        if x0 > x1 {
            (x0, y0, x1, y1) = (0.0, 0.0, 0.0, 0.0);
        }
        let mut cell = cell;
        let dims = |c: f64| (((x1 - x0) / c) as usize + 1, ((y1 - y0) / c) as usize + 1);
        while {
            let (nx, ny) = dims(cell);
            nx.saturating_mul(ny) > 1 << 20
        } {
            cell *= 2.0;
        }
        let (nx, ny) = dims(cell);
        Grid { cell, ox: x0, oy: y0, nx, ny, cells: vec![Vec::new(); nx * ny] }
    }

    fn clone_empty(&self) -> Grid {
        Grid { cells: Vec::new(), ..*self }
    }

    fn coords(&self, p: Point2) -> Option<(usize, usize)> {
        let (fx, fy) = ((p.x - self.ox) / self.cell, (p.y - self.oy) / self.cell);
        if !(fx >= 0.0 && fy >= 0.0) || fx >= self.nx as f64 || fy >= self.ny as f64 {
            return None;
        }
        Some((fx as usize, fy as usize))
    }

    fn insert(&mut self, p: Point2, id: u32) {
        if let Some((x, y)) = self.coords(p) {
            self.cells[y * self.nx + x].push(id);
        }
    }

    /// Inserts `id` in the cell of `p` and its eight neighbours, once per cell as long as all the insertions of
    /// one id come in a row.
    fn insert_around(&mut self, p: Point2, id: u32) {
        let (fx, fy) = ((p.x - self.ox) / self.cell, (p.y - self.oy) / self.cell);
        if !(fx.is_finite() && fy.is_finite()) {
            return;
        }
        let (cx, cy) = (fx.floor() as i64, fy.floor() as i64);
        for y in cy - 1..=cy + 1 {
            for x in cx - 1..=cx + 1 {
                if x < 0 || y < 0 || x >= self.nx as i64 || y >= self.ny as i64 {
                    continue;
                }
                // The insertions of one id come in a row, so a cell that has it has it last.
                let list = &mut self.cells[y as usize * self.nx + x as usize];
                if list.last() != Some(&id) {
                    list.push(id);
                }
            }
        }
    }

    /// A grid of `points` (the finite ones, each under its index), cells of at least `cell` pixels.
    pub(crate) fn of_points(points: &[Point2], cell: f64) -> Grid {
        let finite = |p: &&Point2| p.x.is_finite() && p.y.is_finite();
        let mut grid = Grid::new(points.iter().filter(finite).copied(), cell);
        for (k, p) in points.iter().enumerate().filter(|(_, p)| finite(p)) {
            grid.insert(*p, k as u32);
        }
        grid
    }

    /// The index `k` of [`Grid::of_points`]'s `points` with the smallest `(points[k] - p).norm_squared()`
    /// below `tol2`, the first of equal ones: what a scan of every point in index order finds.
    pub(crate) fn nearest_within(&self, points: &[Point2], p: Point2, tol2: f64) -> Option<usize> {
        let tol = tol2.max(0.0).sqrt();
        // The cells a point within `tol` of `p` may lie in, one more either side (rounding).
        let span = |c: f64, o: f64, n: usize| {
            let (a, b) =
                (((c - tol - o) / self.cell).floor() - 1.0, ((c + tol - o) / self.cell).floor() + 1.0);
            let (a, b) = (a.max(0.0), b.min(n as f64 - 1.0));
            (a <= b).then_some((a as usize, b as usize))
        };
        let ((x0, x1), (y0, y1)) = (span(p.x, self.ox, self.nx)?, span(p.y, self.oy, self.ny)?);
        let mut best: Option<(f64, usize)> = None;
        for y in y0..=y1 {
            for &k in self.cells[y * self.nx + x0..=y * self.nx + x1].iter().flatten() {
                let (k, d2) = (k as usize, (points[k as usize] - p).norm_squared());
                if d2 < tol2 && best.is_none_or(|(b, j)| d2 < b || (d2 == b && k < j)) {
                    best = Some((d2, k));
                }
            }
        }
        best.map(|b| b.1)
    }

    /// The ids in the cell of `p`.
    fn cell_list(&self, p: Point2, out: &mut Vec<u32>) {
        out.clear();
        if let Some((x, y)) = self.coords(p) {
            out.extend_from_slice(&self.cells[y * self.nx + x]);
        }
    }

    /// The ids in the cell of `p` and its eight neighbours.
    fn neighbours(&self, p: Point2, out: &mut Vec<u32>) {
        out.clear();
        let Some((cx, cy)) = self.coords(p) else { return };
        for y in cy.saturating_sub(1)..=(cy + 1).min(self.ny - 1) {
            for x in cx.saturating_sub(1)..=(cx + 1).min(self.nx - 1) {
                out.extend_from_slice(&self.cells[y * self.nx + x]);
            }
        }
    }
}

/// Finds the junctions of `segments` (see the module documentation).
pub fn find_junctions(segments: &[Segment], params: &JunctionParams) -> Result<Vec<Junction>, JunctionError> {
    find_junctions_grid(segments, params, 2.0 * params.radius)
}

/// [`find_junctions`] with grid cells of at least `cell` pixels (a huge cell makes it the brute-force search).
fn find_junctions_grid(
    segments: &[Segment],
    params: &JunctionParams,
    cell: f64,
) -> Result<Vec<Junction>, JunctionError> {
    params.validate()?;
    let r = params.radius;
    let search = Search { segments, r, r2: r * r, sin_min: params.min_angle_deg.to_radians().sin() };
    // Uniform grids (cell 2r) keep both searches linear in the number of segments.
    let mut grid =
        Grid::new(segments.iter().filter(|s| finite(s)).flat_map(|s| [s.p0, s.p1]), cell.max(2.0 * r));
    for i in 0..2 * segments.len() {
        if search.finite_end(i) {
            grid.insert(search.end(i), i as u32);
        }
    }
    let (cluster_of, clusters) = search.end_clusters(&grid);
    let through = search.through(&grid, &cluster_of, &clusters);
    let mut out = Vec::new();
    for (c, members) in clusters.iter().enumerate() {
        if members.len() < 2 && through[c].is_empty() {
            continue;
        }
        // A segment with both ends in one cluster is too short to tell a direction: skip the cluster's use
        // of it.
        let ends: Vec<SegmentEnd> = members
            .iter()
            .filter(|&&e| !members.contains(&(e ^ 1)))
            .map(|&e| SegmentEnd { segment: e / 2, end: (e % 2) as u8 })
            .collect();
        if ends.len() + through[c].len() < 2 || (ends.is_empty()) {
            continue;
        }
        if let Some(j) = build(segments, ends, through[c].clone(), params) {
            out.push(j);
        }
    }
    Ok(out)
}

/// Whether a segment's coordinates are all finite (the others take no part in any junction).
fn finite(s: &Segment) -> bool {
    s.p0.x.is_finite()
        && s.p0.y.is_finite()
        && s.p1.x.is_finite()
        && s.p1.y.is_finite()
        && s.offset.is_finite()
}

/// The junction search over segment ends `i` (end `i % 2` of segment `i / 2`) within radius `r`.
struct Search<'a> {
    segments: &'a [Segment],
    r: f64,
    r2: f64,
    sin_min: f64,
}

impl Search<'_> {
    fn end(&self, i: usize) -> Point2 {
        end_point(&self.segments[i / 2], (i % 2) as u8)
    }

    fn finite_end(&self, i: usize) -> bool {
        finite(&self.segments[i / 2])
    }

    /// End `i`'s segment and point, `None` when the segment is not finite.
    fn segment_and_end(&self, i: usize) -> Option<(usize, Point2)> {
        self.finite_end(i).then(|| (i / 2, self.end(i)))
    }

    /// Clusters of end points: two ends at most 2r apart, of segments at least the minimum angle apart,
    /// whose lines meet within r of both, are in one cluster (transitively). Returns each end's cluster
    /// and each cluster's ends.
    fn end_clusters(&self, grid: &Grid) -> (Vec<usize>, Vec<Vec<usize>>) {
        let segments = self.segments;
        let n_ends = 2 * segments.len();
        let mut uf = UnionFind::new(n_ends);
        // End point pairs: at most 2r apart, so in neighbouring cells.
        let mut near = Vec::new();
        for i in 0..n_ends {
            let Some((si, pi)) = self.segment_and_end(i) else { continue };
            grid.neighbours(pi, &mut near);
            for &j in &near {
                let j = j as usize;
                let sj = j / 2;
                if j <= i || si == sj {
                    continue;
                }
                let pj = self.end(j);
                if (pi - pj).norm_squared() > 4.0 * self.r2 {
                    continue;
                }
                let (a, b) = (&segments[si], &segments[sj]);
                if sin_between(a, b) < self.sin_min {
                    continue;
                }
                let Some(x) = intersect(a, b) else { continue };
                if (x - pi).norm_squared() <= self.r2 && (x - pj).norm_squared() <= self.r2 {
                    uf.union(i, j);
                }
            }
        }
        uf.sets()
    }

    /// Segments passing through each cluster (T bars): an end point's line meets another segment's interior
    /// (at least r from its ends) within r of the end point. Each segment is registered in the cells around
    /// its samples (every r along it): a segment passing within r of a point is then listed in the point's
    /// cell.
    fn through(&self, grid: &Grid, cluster_of: &[usize], clusters: &[Vec<usize>]) -> Vec<Vec<usize>> {
        let (segments, r) = (self.segments, self.r);
        let mut bars = Grid { cells: vec![Vec::new(); grid.cells.len()], ..grid.clone_empty() };
        for (sb, b) in segments.iter().enumerate() {
            if !finite(b) {
                continue;
            }
            let steps = (b.length() / r).ceil().max(1.0) as usize;
            for k in 0..=steps {
                let t = k as f64 / steps as f64;
                let q = Point2::new(b.p0.x + t * (b.p1.x - b.p0.x), b.p0.y + t * (b.p1.y - b.p0.y));
                bars.insert_around(q, sb as u32);
            }
        }
        let mut through: Vec<Vec<usize>> = vec![Vec::new(); clusters.len()];
        let mut cands = Vec::new();
        for (i, &c) in cluster_of.iter().enumerate() {
            let Some((si, pi)) = self.segment_and_end(i) else { continue };
            bars.cell_list(pi, &mut cands);
            for &sb in &cands {
                let sb = sb as usize;
                let b = &segments[sb];
                if sb == si || through[c].contains(&sb) || clusters[c].iter().any(|&e| e / 2 == sb) {
                    continue;
                }
                let a = &segments[si];
                if sin_between(a, b) < self.sin_min || b.signed_distance(&pi).abs() > r {
                    continue;
                }
                let Some(x) = intersect(a, b) else { continue };
                if (x - pi).norm_squared() > self.r2 {
                    continue;
                }
                let d = b.direction();
                let t = (x.x - b.p0.x) * d[0] + (x.y - b.p0.y) * d[1];
                if t >= r && t <= b.length() - r {
                    through[c].push(sb);
                }
            }
        }
        through
    }
}

/// The vertex, rays and type of one cluster.
fn build(
    segments: &[Segment],
    ends: Vec<SegmentEnd>,
    through: Vec<usize>,
    params: &JunctionParams,
) -> Option<Junction> {
    let lines = ends.iter().map(|e| e.segment).chain(through.iter().copied());
    // Normal equations of sum (n . x - c)^2.
    let (mut a11, mut a12, mut a22, mut b1, mut b2) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let mut count = 0.0;
    for s in lines.clone() {
        let sg = &segments[s];
        let (n, c) = (sg.normal, sg.offset);
        a11 += n[0] * n[0];
        a12 += n[0] * n[1];
        a22 += n[1] * n[1];
        b1 += n[0] * c;
        b2 += n[1] * c;
        count += 1.0;
    }
    let det = a11 * a22 - a12 * a12;
    // det / count^2 is the mean squared sine between lines, up to a factor: reject near-parallel sets.
    if det < 1e-6 * count * count {
        return None;
    }
    let position = Point2::new((a22 * b1 - a12 * b2) / det, (a11 * b2 - a12 * b1) / det);
    let residual =
        (lines.clone().map(|s| segments[s].signed_distance(&position).powi(2)).sum::<f64>() / count).sqrt();
    let weight = lines.fold(Matrix2::zeros(), |w, s| {
        let n = Vector2::from(segments[s].normal);
        w + n * n.transpose() / extrapolation(&segments[s], &position)
    });
    let mut rays: Vec<[f64; 2]> = Vec::new();
    for e in &ends {
        let d = segments[e.segment].direction();
        rays.push(if e.end == 0 { d } else { [-d[0], -d[1]] });
    }
    for &s in &through {
        let d = segments[s].direction();
        rays.push(d);
        rays.push([-d[0], -d[1]]);
    }
    rays.sort_by(|a, b| a[1].atan2(a[0]).total_cmp(&b[1].atan2(b[0])));
    let kind = classify(&rays, params.collinear_tol_deg.to_radians());
    Some(Junction { position, kind, ends, through, residual, weight, rays })
}

/// The variance of segment `sg`'s fitted line at point `p` over its variance at the segment's ends (never
/// under one). A line fitted to `N` points spread evenly over length `L`, each off by `σ` across it, has
/// offset variance `σ²/N` at its centre and slope variance `12 σ² / (N L²)`, so at `u` from the centre along
/// it `σ²/N (1 + 12 u²/L²)`: `4 σ²/N` at the ends, and the ratio `(1 + 12 u²/L²) / 4`. An error that
/// displaces the whole line (the edge's own offset) is the same at the junction as at the ends, hence the
/// floor of one.
pub fn extrapolation(sg: &Segment, p: &Point2) -> f64 {
    let len = sg.length();
    if len <= 1e-9 {
        return 1.0;
    }
    let d = sg.direction();
    let u = (p.x - 0.5 * (sg.p0.x + sg.p1.x)) * d[0] + (p.y - 0.5 * (sg.p0.y + sg.p1.y)) * d[1];
    (0.25 * (1.0 + 12.0 * u * u / (len * len))).max(1.0)
}

/// The type of a junction from its rays sorted by angle.
pub(crate) fn classify(rays: &[[f64; 2]], tol: f64) -> JunctionKind {
    use std::f64::consts::PI;
    match rays.len() {
        0..=2 => JunctionKind::L,
        3 => {
            let ang: Vec<f64> = rays.iter().map(|r| r[1].atan2(r[0])).collect();
            let gaps = [ang[1] - ang[0], ang[2] - ang[1], 2.0 * PI - (ang[2] - ang[0])];
            let max = gaps.iter().copied().fold(0.0, f64::max);
            if (max - PI).abs() <= tol {
                JunctionKind::T
            } else if max > PI {
                JunctionKind::Arrow
            } else {
                JunctionKind::Fork
            }
        }
        _ => JunctionKind::Multi,
    }
}

/// An image junction as the matcher sees it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImagePoint {
    /// Vertex position, pixels.
    pub position: Point2,
    /// Junction type.
    pub kind: JunctionKind,
    /// The junction's own scatter: the RMS distance of `position` to the lines that meet there, pixels (0
    /// where two lines meet; [`Junction::residual`]).
    pub spread: f64,
    /// The junction's information from its own lines, in units of their ends' variance
    /// ([`Junction::weight`]).
    pub weight: Matrix2<f64>,
}

impl From<&Junction> for ImagePoint {
    fn from(j: &Junction) -> Self {
        Self { position: j.position, kind: j.kind, spread: j.residual, weight: j.weight }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::segments::test_segment as seg;

    /// The grid's nearest point within a tolerance is a scan's (smallest squared distance below `tol2`, the
    /// first of equal ones): points on a 5 px lattice (many ties) and random ones, some repeated, some NaN,
    /// queries inside, at the border and far outside the points' extent.
    #[test]
    fn grid_nearest_within_is_the_scan_of_every_point() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for trial in 0..40 {
            let n = rng.random_range(0..80);
            let mut pts: Vec<Point2> = (0..n)
                .map(|i| match i % 4 {
                    0 => Point2::new(
                        5.0 * rng.random_range(0..20) as f64,
                        5.0 * rng.random_range(0..12) as f64,
                    ),
                    1 => Point2::new(rng.random_range(-10.0..110.0), rng.random_range(-10.0..70.0)),
                    2 if i > 2 => pts_copy(i),
                    _ => Point2::new(rng.random_range(0.0..100.0), f64::NAN),
                })
                .collect();
            if n > 3 {
                pts[n - 1] = pts[1];
            }
            let tol = [0.5, 3.0, 10.0, 40.0][trial % 4];
            let grid = Grid::of_points(&pts, 2.0 * tol);
            for _ in 0..300 {
                let q = Point2::new(
                    2.5 * rng.random_range(-40..90) as f64
                        + rng.random_range(-0.01..0.01) * (trial % 2) as f64,
                    2.5 * rng.random_range(-40..60) as f64,
                );
                let scan = pts
                    .iter()
                    .enumerate()
                    .map(|(k, p)| (k, (p - q).norm_squared()))
                    .filter(|&(_, d2)| d2 < tol * tol)
                    .min_by(|x, y| x.1.total_cmp(&y.1))
                    .map(|b| b.0);
                assert_eq!(grid.nearest_within(&pts, q, tol * tol), scan, "trial {trial}, {q:?}");
            }
        }
        // Points repeated from earlier ones of the same kind: exact ties.
        fn pts_copy(i: usize) -> Point2 {
            Point2::new(5.0 * (i % 7) as f64, 5.0 * (i % 5) as f64)
        }
    }

    /// A segment along the ray from `v` at angle `deg`, starting `gap` px from `v`, `len` px long.
    fn ray(v: [f64; 2], deg: f64, gap: f64, len: f64, reversed: bool) -> Segment {
        let (s, c) = deg.to_radians().sin_cos();
        let a = [v[0] + gap * c, v[1] + gap * s];
        let b = [v[0] + (gap + len) * c, v[1] + (gap + len) * s];
        if reversed { seg(b, a) } else { seg(a, b) }
    }

    fn one(segs: &[Segment]) -> Junction {
        let js = find_junctions(segs, &JunctionParams::default()).unwrap();
        assert_eq!(js.len(), 1, "{js:?}");
        js.into_iter().next().unwrap()
    }

    #[test]
    fn kinds_and_exact_vertices() {
        let v = [100.3, 57.9];
        let cases: [(&[f64], JunctionKind); 4] = [
            (&[10.0, 100.0], JunctionKind::L),
            (&[0.0, 120.0, 240.0], JunctionKind::Fork),
            (&[0.0, 40.0, 90.0], JunctionKind::Arrow),
            (&[0.0, 100.0, 200.0, 290.0], JunctionKind::Multi),
        ];
        for (angles, kind) in cases {
            for rev in [false, true] {
                let segs: Vec<Segment> = angles
                    .iter()
                    .enumerate()
                    .map(|(k, &a)| ray(v, a + 7.0, 2.0 + k as f64, 40.0, rev))
                    .collect();
                let j = one(&segs);
                assert_eq!(j.kind, kind, "{angles:?}");
                assert!((j.position - Point2::new(v[0], v[1])).norm() < 1e-9);
                assert!(j.residual < 1e-9);
                assert_eq!(j.ends.len(), angles.len());
            }
        }
    }

    #[test]
    fn t_from_a_bar_and_a_stem() {
        let v = [50.0, 50.0];
        let bar = seg([10.0, 50.0], [90.0, 50.0]);
        let stem = ray(v, 80.0, 3.0, 30.0, false);
        let j = one(&[bar, stem]);
        assert_eq!(j.kind, JunctionKind::T);
        assert_eq!(j.through, vec![0]);
        assert!((j.position - Point2::new(50.0, 50.0)).norm() < 1e-9);
    }

    #[test]
    fn t_from_three_ends_with_two_collinear() {
        let v = [20.0, 30.0];
        let segs =
            [ray(v, 0.0, 2.0, 30.0, false), ray(v, 180.0, 2.0, 30.0, true), ray(v, 95.0, 2.0, 30.0, false)];
        // The two collinear ends are not paired with each other (parallel lines) but both pair with the stem.
        let j = one(&segs);
        assert_eq!(j.kind, JunctionKind::T);
    }

    #[test]
    fn far_or_parallel_ends_make_no_junction() {
        let v = [0.0, 0.0];
        let far = [ray(v, 0.0, 8.0, 30.0, false), ray(v, 90.0, 8.0, 30.0, false)];
        assert!(find_junctions(&far, &JunctionParams::default()).unwrap().is_empty());
        let parallel = [seg([0.0, 0.0], [30.0, 0.0]), seg([32.0, 0.5], [60.0, 0.5])];
        assert!(find_junctions(&parallel, &JunctionParams::default()).unwrap().is_empty());
    }

    #[test]
    fn least_squares_vertex_with_inconsistent_lines() {
        // Three lines that do not meet at one point: the vertex minimizes the squared distances.
        let segs =
            [seg([1.0, 0.0], [40.0, 0.0]), seg([0.0, 1.0], [0.0, 40.0]), seg([2.0, 2.0], [30.0, 30.0])];
        let j = one(&segs);
        let p = j.position;
        let cost = |q: Point2| segs.iter().map(|s| s.signed_distance(&q).powi(2)).sum::<f64>();
        for (dx, dy) in [(1e-4, 0.0), (-1e-4, 0.0), (0.0, 1e-4), (0.0, -1e-4)] {
            assert!(cost(Point2::new(p.x + dx, p.y + dy)) > cost(p));
        }
    }

    #[test]
    fn bad_parameters_are_named() {
        let p = JunctionParams { radius: -1.0, ..Default::default() };
        assert_eq!(
            find_junctions(&[], &p),
            Err(JunctionError::BadParameter {
                name: "radius",
                what: "must be a positive distance in pixels"
            })
        );
    }

    #[test]
    fn grid_search_equals_brute_force_on_random_segments() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        // Many short segments in a small area: lots of near ends, T candidates and cluster merges.
        let segs: Vec<Segment> = (0..400)
            .map(|_| {
                let a = [rng.random_range(0.0..300.0), rng.random_range(0.0..200.0)];
                let ang: f64 = rng.random_range(0.0..std::f64::consts::TAU);
                let l = rng.random_range(8.0..60.0);
                seg(a, [a[0] + l * ang.cos(), a[1] + l * ang.sin()])
            })
            .collect();
        let p = JunctionParams::default();
        let norm = |mut js: Vec<Junction>| {
            for j in &mut js {
                j.through.sort();
            }
            js
        };
        let fast = norm(find_junctions(&segs, &p).unwrap());
        let brute = norm(find_junctions_grid(&segs, &p, 1e9).unwrap());
        assert!(fast.len() > 50);
        assert_eq!(fast, brute);
    }

    /// A segment fitted (total least squares, [`crate::segments::fit::LineSums`]) to one point per pixel along
    /// the ray from `v` at angle `deg`, from `gap` to `gap + len` px, each displaced across the ray by `noise`;
    /// its ends are the first and last points projected on the fitted line.
    fn fitted(v: [f64; 2], deg: f64, (gap, len): (f64, f64), noise: &[f64]) -> Segment {
        let (s, c) = deg.to_radians().sin_cos();
        let pts: Vec<[f64; 2]> = noise
            .iter()
            .enumerate()
            .map(|(k, e)| {
                let t = gap + len * k as f64 / (noise.len() - 1) as f64;
                [v[0] + t * c - e * s, v[1] + t * s + e * c]
            })
            .collect();
        let mut sums = crate::segments::fit::LineSums::default();
        pts.iter().for_each(|p| sums.add(*p));
        let line = sums.line();
        let on = |p: [f64; 2]| {
            let d = line.n[0] * p[0] + line.n[1] * p[1] - line.c;
            [p[0] - d * line.n[0], p[1] - d * line.n[1]]
        };
        seg(on(pts[0]), on(pts[pts.len() - 1]))
    }

    /// The junction's weight predicts its error (Monte Carlo of two fitted lines): with `s²` the variance of
    /// the fitted segments' ends about their true lines (measured in the same draws), `eᵀ W e / s²` of the
    /// junction's error `e` has mean 2 (a chi-square of 2 degrees of freedom) within 8%, for perpendicular
    /// lines, a 25 degree corner of a 17 px and a 44 px segment (the 1280x960 L-block's vertex 4 in the cells)
    /// and a 10 px segment ending 3 px before its corner; the plain `Σ n nᵀ` (every line as certain at the
    /// junction as at its ends) is over 10% high for the latter two.
    #[test]
    fn the_junction_weight_predicts_its_error() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let g = Normal::new(0.0, 0.3).unwrap();
        let v = [200.3, 150.8];
        for (angle, la, lb, gap) in
            [(90.0, 40.0, 40.0, 2.0), (25.0, 17.0, 44.0, 1.5), (60.0, 10.0, 80.0, 3.0)]
        {
            let trials = 3000;
            let (mut end2, mut q, mut plain) = (0.0, 0.0, 0.0);
            for _ in 0..trials {
                let segs: Vec<Segment> = [(11.0, la), (11.0 + angle, lb)]
                    .iter()
                    .map(|&(deg, len): &(f64, f64)| {
                        let noise: Vec<f64> = (0..=len as usize).map(|_| g.sample(&mut rng)).collect();
                        fitted(v, deg, (gap, len), &noise)
                    })
                    .collect();
                let j = one(&segs);
                let e = j.position - Point2::new(v[0], v[1]);
                q += (e.transpose() * j.weight * e)[0];
                let a: Matrix2<f64> =
                    segs.iter().map(|s| Vector2::from(s.normal) * Vector2::from(s.normal).transpose()).sum();
                plain += (e.transpose() * a * e)[0];
                for (s, deg) in segs.iter().zip([11.0f64, 11.0 + angle]) {
                    // Distance of each end to the true line through v at angle deg.
                    let n = [-deg.to_radians().sin(), deg.to_radians().cos()];
                    for p in [s.p0, s.p1] {
                        end2 += (n[0] * (p.x - v[0]) + n[1] * (p.y - v[1])).powi(2);
                    }
                }
            }
            let s2 = end2 / (4 * trials) as f64;
            let (q, plain) = (q / (s2 * trials as f64), plain / (s2 * trials as f64));
            assert!((q - 2.0).abs() < 0.16, "angle {angle}, {la}/{lb} px, gap {gap}: mean {q:.3}");
            if la < 20.0 {
                assert!(plain > 2.2, "angle {angle}, {la}/{lb} px, gap {gap}: plain mean {plain:.3}");
            }
        }
    }
}

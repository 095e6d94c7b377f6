//! The model side of matching: a polyhedron's wire frame projected with a (rough) camera, hidden edges removed.
//!
//! Input is the project's model, [`geometry::polyhedron::Polyhedron`] (vertices in metres in the object frame,
//! faces as planar polygons listed counter-clockwise seen from outside; validated when it is built).
//!
//! An edge shows in the image when one of its faces is front-facing and the other is back-facing (silhouette)
//! or front-facing on another plane (crease). Its visible parts are found exactly, in the edge's own parameter
//! `s` in [0, 1]: for every front-facing face not incident to the edge, the edge is hidden where its point lies
//! behind the face's plane (one interval, the plane equation is linear in `s`) and its projection lies inside the
//! face's projection (intervals between the crossings of the edge with the planes through the camera centre and
//! the face's sides; works for non-convex faces). Vertices show when no face hides them; their junction type
//! follows from the visible edges leaving them, as for image junctions.

use crate::junctions::{JunctionKind, classify};
use crate::network::ComponentPrior;
use geometry::camera::Intrinsics;
use geometry::polyhedron::Polyhedron;
use geometry::{Point2, Point3, Pose};
use thiserror::Error;

/// Why a wire frame cannot be projected.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum WireframeError {
    /// A face has no area (collinear vertices) or a coordinate is not finite.
    #[error("face {0} is degenerate (zero area or non-finite coordinates)")]
    Degenerate(usize),
    /// A vertex is on or behind the camera's focal plane.
    #[error("vertex {0} is not in front of the camera")]
    BehindCamera(usize),
}

/// The visible part of a model edge in the image.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProjectedEdge {
    /// First model vertex of the edge.
    pub a: usize,
    /// Second model vertex.
    pub b: usize,
    /// Parameters of the visible part along the 3-D edge from `a` (0) to `b` (1).
    pub s0: f64,
    /// End of the visible part.
    pub s1: f64,
    /// Image of the point at `s0`, pixels.
    pub p0: Point2,
    /// Image of the point at `s1`, pixels.
    pub p1: Point2,
    /// True when one of the edge's faces is back-facing (an occluding contour).
    pub silhouette: bool,
    /// The image ends of the whole visible part this part was clipped from ([`WireframeView::clipped`]);
    /// `[p0, p1]` when it was not clipped. The samplers lay their samples along the whole part and take those
    /// on this one ([`ProjectedEdge::lattice`]): a clipped part gives the same samples inside the image.
    pub whole: [Point2; 2],
}

/// The whole visible part an edge part was clipped from, as its samplers see it: its start, unit direction
/// and image length, and the span of the (clipped) part along it, pixels from the start.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lattice {
    /// Image of the whole part's start, pixels.
    pub origin: Point2,
    /// Unit image direction from the start to the end.
    pub dir: nalgebra::Vector2<f64>,
    /// Image length of the whole part, pixels.
    pub length_px: f64,
    /// The part's span along the whole part, pixels from `origin` (`(0, length_px)` when not clipped).
    pub span: (f64, f64),
}

impl Lattice {
    /// The point `x` pixels along the whole part from its start.
    pub fn at(&self, x: f64) -> Point2 {
        self.origin + self.dir * x
    }

    /// The indices `i` in `0..count` whose sample position `x(i)` (pixels from the start, increasing in `i`)
    /// lies on the part, and, given `within` (a box `[lo, hi]`, pixels), inside that box too: a range, found
    /// by bisection (its length is bounded by the part's length, never by `count`).
    pub fn indices(
        &self,
        count: usize,
        x: impl Fn(usize) -> f64,
        within: Option<(Point2, Point2)>,
    ) -> std::ops::Range<usize> {
        let (mut lo, mut hi) = self.span;
        if let Some(b) = within {
            match line_in_box(self.origin, self.dir, b) {
                Some((a, z)) => (lo, hi) = (lo.max(a), hi.min(z)),
                None => return 0..0,
            }
        }
        if lo.is_nan() || hi.is_nan() || lo > hi {
            return 0..0;
        }
        let first = partition(count, |i| x(i) < lo);
        let end = partition(count, |i| x(i) <= hi);
        first..end.max(first)
    }
}

/// The first index in `0..count` where `below` (true then false along the indices) is false.
fn partition(count: usize, below: impl Fn(usize) -> bool) -> usize {
    let (mut lo, mut hi) = (0usize, count);
    while lo < hi {
        let mid = lo + (hi - lo) / 2;
        if below(mid) { lo = mid + 1 } else { hi = mid }
    }
    lo
}

/// The parameters `(t0, t1)` (`t0 <= t1`) of the points `origin + t dir` inside the box `[lo, hi]`
/// (Liang-Barsky); None when the line misses it or a coordinate is not finite.
fn line_in_box(
    origin: Point2,
    dir: nalgebra::Vector2<f64>,
    (lo, hi): (Point2, Point2),
) -> Option<(f64, f64)> {
    let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
    for k in 0..2 {
        let (o, d) = (origin[k], dir[k]);
        if !(o.is_finite() && d.is_finite()) {
            return None;
        }
        if d == 0.0 {
            if o < lo[k] || o > hi[k] {
                return None;
            }
            continue;
        }
        let (a, b) = ((lo[k] - o) / d, (hi[k] - o) / d);
        t0 = t0.max(a.min(b));
        t1 = t1.min(a.max(b));
    }
    (t0 <= t1).then_some((t0, t1))
}

/// How far beyond the image the edge parts of [`WireframeView::clipped`] reach, pixels: beyond the reach of
/// every sampler's reads across and along an edge (a profile's half-length, a search radius, a contrast
/// offset, the segment support's tolerance), so that what a sampler reads in the image is the same on the
/// clipped part as on the whole one.
pub const CLIP_MARGIN_PX: f64 = 32.0;

/// The box of a `width x height` image grown by `margin` pixels on every side (pixel centres at integers).
pub fn image_box((width, height): (u32, u32), margin: f64) -> (Point2, Point2) {
    let lo = Point2::new(-0.5 - margin, -0.5 - margin);
    (lo, Point2::new(width as f64 - 0.5 + margin, height as f64 - 0.5 + margin))
}

impl ProjectedEdge {
    /// The whole part this one was clipped from and this part's span along it. A part whose ends do not lie
    /// on `whole` (ends moved after the part was made) is its own whole.
    pub fn lattice(&self) -> Lattice {
        let own = |[w0, w1]: [Point2; 2]| {
            let length_px = (w1 - w0).norm();
            Lattice { origin: w0, dir: (w1 - w0) / length_px, length_px, span: (0.0, length_px) }
        };
        if self.whole == [self.p0, self.p1] {
            return own(self.whole);
        }
        let l = own(self.whole);
        let (a, b) = ((self.p0 - l.origin).dot(&l.dir), (self.p1 - l.origin).dot(&l.dir));
        let off = |p: Point2| (p - l.origin).perp(&l.dir).abs();
        let tol = 1e-6 + 1e-9 * l.length_px;
        let on = off(self.p0).max(off(self.p1)) <= tol && a >= -tol && b <= l.length_px + tol && a <= b;
        if on { Lattice { span: (a, b), ..l } } else { own([self.p0, self.p1]) }
    }
}

/// A model vertex in the image.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProjectedVertex {
    /// Model vertex index.
    pub index: usize,
    /// Image position, pixels.
    pub position: Point2,
    /// The expected junction type, from the visible edges leaving the vertex (None: fewer than two).
    pub kind: Option<JunctionKind>,
}

/// The predicted image of a model.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct WireframeView {
    /// Visible edge parts.
    pub edges: Vec<ProjectedEdge>,
    /// Visible vertices with at least one visible edge part ending at them.
    pub vertices: Vec<ProjectedVertex>,
    /// The visible parts wholly outside the box [`WireframeView::clipped`] keeps (empty spans at their whole
    /// part's end): never sampled, counted as unsupported by the supports that count every sample of the
    /// wire frame ([`crate::matching::gradient_support`], [`crate::matching::edge_support`]).
    pub outside: Vec<ProjectedEdge>,
}

impl WireframeView {
    /// What this predicted view says about the object's image component: the numbers of visible vertices and
    /// of visible edge parts, the centre and radius of the visible vertices (pixels). None when nothing shows.
    pub fn component_prior(&self) -> Option<ComponentPrior> {
        if self.vertices.is_empty() {
            return None;
        }
        let n = self.vertices.len() as f64;
        let (sx, sy) = self.vertices.iter().fold((0.0, 0.0), |a, v| (a.0 + v.position.x, a.1 + v.position.y));
        let centre = Point2::new(sx / n, sy / n);
        let radius = self.vertices.iter().map(|v| (v.position - centre).norm()).fold(0.0, f64::max);
        Some(ComponentPrior { vertices: self.vertices.len(), edges: self.edges.len(), centre, radius })
    }

    /// This view with every edge part clipped to the image of `image_size` grown by [`CLIP_MARGIN_PX`]
    /// (exactly: each kept part is the piece of its whole part inside that box; `whole` keeps the whole
    /// part's ends for the samplers' lattices). A part wholly outside goes to [`WireframeView::outside`].
    /// Every sampler over a clipped view takes at most one sample per step along the box's diagonal for each
    /// part, whatever the camera.
    pub fn clipped(&self, image_size: (u32, u32)) -> WireframeView {
        let b = image_box(image_size, CLIP_MARGIN_PX);
        let mut out = WireframeView { vertices: self.vertices.clone(), ..WireframeView::default() };
        for e in self.edges.iter().chain(&self.outside) {
            let l = e.lattice();
            let span = line_in_box(l.origin, l.dir, b).map(|(a, z)| (a.max(l.span.0), z.min(l.span.1)));
            match span {
                Some((a, z)) if a <= z && l.length_px.is_finite() => {
                    if (a, z) == l.span {
                        out.edges.push(*e);
                        continue;
                    }
                    // The clipped ends' 3-D parameters, interpolated in the image (as for the parts of
                    // [`without_like_faced_silhouettes`]): strictly between the part's own where it was cut,
                    // so that `s0 == 0` and `s1 == 1` still say that an end is the vertex's image.
                    let s_at = |x: f64| {
                        let (t, u) = ((x - l.span.0) / (l.span.1 - l.span.0), e.s1 - e.s0);
                        e.s0 + u * t.clamp(0.0, 1.0)
                    };
                    let (p0, p1) = (l.at(a), l.at(z));
                    out.edges.push(ProjectedEdge { s0: s_at(a), s1: s_at(z), p0, p1, ..*e });
                }
                _ => out.outside.push(ProjectedEdge { p0: e.whole[1], p1: e.whole[1], ..*e }),
            }
        }
        out
    }
}

/// Newell normal of the polygon `cam[f[0]], cam[f[1]], ...` (points outwards for a counter-clockwise face).
fn newell(cam: &[Point3], f: &[usize]) -> nalgebra::Vector3<f64> {
    let mut n = nalgebra::Vector3::zeros();
    for i in 0..f.len() {
        let (p, q) = (cam[f[i]], cam[f[(i + 1) % f.len()]]);
        n.x += (p.y - q.y) * (p.z + q.z);
        n.y += (p.z - q.z) * (p.x + q.x);
        n.z += (p.x - q.x) * (p.y + q.y);
    }
    n
}

/// Projects the visible wire frame of `model` seen by a camera with `intrinsics` at `camera_T_object`.
/// Collinear tolerance for T-type vertices: `collinear_tol_deg` (as in [`crate::junctions::JunctionParams`]).
pub fn project_wireframe(
    model: &Polyhedron,
    intrinsics: &Intrinsics,
    camera_T_object: &Pose,
    collinear_tol_deg: f64,
) -> Result<WireframeView, WireframeError> {
    let cam: Vec<Point3> = model.vertices().iter().map(|p| camera_T_object * p).collect();
    let proj = |p: &Point3| intrinsics.denormalize(p.x / p.z, p.y / p.z);
    for (i, p) in cam.iter().enumerate() {
        // A vertex so near the focal plane that its image is not finite is not in front either.
        let image = proj(p);
        if !(geometry::camera::in_front(p.z) && image.x.is_finite() && image.y.is_finite()) {
            return Err(WireframeError::BehindCamera(i));
        }
    }
    let planes = face_planes(model, &cam)?;
    let front: Vec<bool> = planes.iter().map(|(_, d)| *d < 0.0).collect();
    let edges = edges_with_faces(model);
    let mut view = WireframeView::default();
    // Each visible edge part's image direction away from a vertex it ends at, in the order found.
    let mut rays: Vec<(usize, [f64; 2])> = Vec::with_capacity(2 * edges.len());
    // Scratch of the hidden-line removal, reused edge after edge.
    let (mut hidden, mut cuts, mut shown) = (Vec::new(), Vec::new(), Vec::new());
    for e in &edges {
        let (a, b, fs) = (&e.a, &e.b, e.faces());
        let any_front = fs.iter().any(|&f| front[f]);
        let all_front = fs.iter().all(|&f| front[f]);
        let coplanar = fs.len() == 2 && planes[fs[0]].0.dot(&planes[fs[1]].0) > 1.0 - 1e-9;
        if !any_front || (all_front && coplanar) {
            continue;
        }
        let silhouette = !all_front || fs.len() < 2;
        let (pa, pb) = (cam[*a], cam[*b]);
        hidden.clear();
        for (fi, f) in model.faces().iter().enumerate() {
            if !front[fi] || fs.contains(&fi) {
                continue;
            }
            hidden_by_face(&cam, f, planes[fi], (pa, pb), (*a, *b), (&mut cuts, &mut hidden));
        }
        complement(&mut hidden, &mut shown);
        for &(s0, s1) in &shown {
            let at = |s: f64| Point3::from(pa.coords + s * (pb.coords - pa.coords));
            let (p0, p1) = (proj(&at(s0)), proj(&at(s1)));
            if (p1 - p0).norm() < 1e-6 {
                continue;
            }
            if s0 == 0.0 {
                rays.push((*a, [p1.x - p0.x, p1.y - p0.y]));
            }
            if s1 == 1.0 {
                rays.push((*b, [p0.x - p1.x, p0.y - p1.y]));
            }
            view.edges.push(ProjectedEdge { a: *a, b: *b, s0, s1, p0, p1, silhouette, whole: [p0, p1] });
        }
    }
    view.vertices = vertices(rays, &cam, &proj, collinear_tol_deg.to_radians());
    Ok(view)
}

/// [`project_wireframe`] clipped to a `width x height` image ([`WireframeView::clipped`]): the view the
/// matcher's samplers read, bounded by the image whatever the camera.
pub fn project_wireframe_in(
    model: &Polyhedron,
    intrinsics: &Intrinsics,
    camera_T_object: &Pose,
    collinear_tol_deg: f64,
    image_size: (u32, u32),
) -> Result<WireframeView, WireframeError> {
    project_wireframe(model, intrinsics, camera_T_object, collinear_tol_deg).map(|v| v.clipped(image_size))
}

/// Face planes in the camera frame: `n · x = d`, `n` outwards (unit, Newell's normal), `d` the mean over the
/// face's vertices; a face is front-facing when the camera (origin) is outside, `d < 0`.
fn face_planes(
    model: &Polyhedron,
    cam: &[Point3],
) -> Result<Vec<(nalgebra::Vector3<f64>, f64)>, WireframeError> {
    let mut planes = Vec::with_capacity(model.faces().len());
    for (fi, f) in model.faces().iter().enumerate() {
        let n = newell(cam, f);
        let norm = n.norm();
        if !(norm.is_finite() && norm > 1e-15) {
            return Err(WireframeError::Degenerate(fi));
        }
        let n = n / norm;
        let d = f.iter().map(|&i| n.dot(&cam[i].coords)).sum::<f64>() / f.len() as f64;
        planes.push((n, d));
    }
    Ok(planes)
}

/// A model edge `a b` (`a < b`) with the faces it borders (two on a closed 2-manifold, which a
/// [`Polyhedron`] is: every directed edge once).
#[derive(Clone, Copy, Debug)]
struct EdgeFaces {
    a: usize,
    b: usize,
    faces: [usize; 2],
    count: usize,
}

impl EdgeFaces {
    /// The faces it borders, in order of appearance.
    fn faces(&self) -> &[usize] {
        &self.faces[..self.count.min(2)]
    }
}

/// The model's edges with the faces each borders, in order of first appearance.
fn edges_with_faces(model: &Polyhedron) -> Vec<EdgeFaces> {
    let mut edges: Vec<EdgeFaces> = Vec::with_capacity(model.edges().len());
    for (fi, f) in model.faces().iter().enumerate() {
        for i in 0..f.len() {
            let (p, q) = (f[i], f[(i + 1) % f.len()]);
            let (a, b) = (p.min(q), p.max(q));
            match edges.iter_mut().find(|e| e.a == a && e.b == b) {
                Some(e) => {
                    if e.count < 2 {
                        e.faces[e.count] = fi;
                    }
                    e.count += 1;
                }
                None => edges.push(EdgeFaces { a, b, faces: [fi, 0], count: 1 }),
            }
        }
    }
    edges
}

/// The visible vertices: those with a visible edge leaving them, their image position and, with two rays
/// or more (unit image directions, sorted by angle), their type; `rays` holds each edge part's direction
/// away from the vertex it leaves, `(vertex, direction)`, in the order found.
fn vertices(
    mut rays: Vec<(usize, [f64; 2])>,
    cam: &[Point3],
    proj: &dyn Fn(&Point3) -> Point2,
    tol: f64,
) -> Vec<ProjectedVertex> {
    // By vertex, each vertex's rays in the order found (a stable sort).
    rays.sort_by_key(|r| r.0);
    let mut dirs: Vec<[f64; 2]> = Vec::with_capacity(rays.len());
    let mut out = Vec::new();
    let mut start = 0;
    while start < rays.len() {
        let i = rays[start].0;
        let end = start + rays[start..].iter().take_while(|r| r.0 == i).count();
        dirs.clear();
        dirs.extend(rays[start..end].iter().map(|r| r.1));
        start = end;
        let rs = &mut dirs[..];
        for r in rs.iter_mut() {
            let l = (r[0] * r[0] + r[1] * r[1]).sqrt();
            *r = [r[0] / l, r[1] / l];
        }
        rs.sort_by(|p, q| p[1].atan2(p[0]).total_cmp(&q[1].atan2(q[0])));
        let kind = (rs.len() >= 2).then(|| classify(rs, tol));
        out.push(ProjectedVertex { index: i, position: proj(&cam[i]), kind });
    }
    out
}

/// Appends to `out` the parameter intervals of edge `pa -> pb` (vertices `a`, `b`) hidden by face `f` (camera
/// frame; plane `(n, d)`); `cuts` is scratch.
fn hidden_by_face(
    cam: &[Point3],
    f: &[usize],
    (n, d): (nalgebra::Vector3<f64>, f64),
    (pa, pb): (Point3, Point3),
    (a, b): (usize, usize),
    (cuts, out): (&mut Vec<f64>, &mut Vec<(f64, f64)>),
) {
    let dir = pb.coords - pa.coords;
    // Behind the plane (opposite side from the camera, which has n . 0 - d = -d > 0): n . x - d < 0.
    let (ga, gb) = (n.dot(&pa.coords) - d, n.dot(&dir));
    let eps = 1e-12;
    let (lo, hi) = if gb.abs() < 1e-15 {
        if ga < -eps { (0.0, 1.0) } else { return }
    } else {
        let s = -ga / gb;
        if gb > 0.0 { (0.0, s.min(1.0)) } else { (s.max(0.0), 1.0) }
    };
    if hi - lo <= 0.0 {
        return;
    }
    // Crossings with the planes through the camera centre and each side of the face.
    cuts.clear();
    cuts.extend([lo, hi]);
    for i in 0..f.len() {
        let (p, q) = (cam[f[i]].coords, cam[f[(i + 1) % f.len()]].coords);
        // A side sharing a vertex with the edge crosses it only at that vertex: nothing new inside (0, 1).
        if f[i] == a || f[i] == b || f[(i + 1) % f.len()] == a || f[(i + 1) % f.len()] == b {
            continue;
        }
        let m = p.cross(&q);
        let den = m.dot(&dir);
        if den.abs() > 1e-18 {
            let s = -m.dot(&pa.coords) / den;
            if s > lo && s < hi {
                cuts.push(s);
            }
        }
    }
    cuts.sort_by(|x, y| x.total_cmp(y));
    for w in cuts.windows(2) {
        if w[1] - w[0] <= 1e-12 {
            continue;
        }
        let mid = Point3::from(pa.coords + 0.5 * (w[0] + w[1]) * dir);
        if ray_inside(cam, f, n, &mid) {
            out.push((w[0], w[1]));
        }
    }
}

/// Whether the ray from the camera centre through `x` meets the polygon `f` (plane normal `n`).
fn ray_inside(cam: &[Point3], f: &[usize], n: nalgebra::Vector3<f64>, x: &Point3) -> bool {
    // Intersect the ray with the face plane, then a crossing-number test in the plane's dominant projection.
    let d = n.dot(&cam[f[0]].coords);
    let den = n.dot(&x.coords);
    if den.abs() < 1e-18 {
        return false;
    }
    let t = d / den;
    if t <= 0.0 {
        return false;
    }
    let y = x.coords * t;
    let k = (0..3).max_by(|&i, &j| n[i].abs().total_cmp(&n[j].abs())).unwrap_or(2);
    let (i0, i1) = ((k + 1) % 3, (k + 2) % 3);
    let mut inside = false;
    for e in 0..f.len() {
        let (p, q) = (cam[f[e]].coords, cam[f[(e + 1) % f.len()]].coords);
        if (p[i1] > y[i1]) != (q[i1] > y[i1]) {
            let xc = p[i0] + (y[i1] - p[i1]) / (q[i1] - p[i1]) * (q[i0] - p[i0]);
            if y[i0] < xc {
                inside = !inside;
            }
        }
    }
    inside
}

/// The parts of [0, 1] not covered by `hidden` (sorted in place), into `out`.
fn complement(hidden: &mut [(f64, f64)], out: &mut Vec<(f64, f64)>) {
    hidden.sort_by(|x, y| x.0.total_cmp(&y.0));
    out.clear();
    let mut cur = 0.0;
    for &(s0, s1) in hidden.iter() {
        if s0 > cur + 1e-9 {
            out.push((cur, s0));
        }
        cur = f64::max(cur, s1);
    }
    if cur < 1.0 - 1e-9 {
        out.push((cur, 1.0));
    }
}

/// The predicted image's size (largest extent of the visible vertices), pixels.
pub fn object_px(view: &WireframeView) -> f64 {
    let (mut lo, mut hi) =
        (nalgebra::Vector2::repeat(f64::INFINITY), nalgebra::Vector2::repeat(f64::NEG_INFINITY));
    for v in &view.vertices {
        lo = lo.inf(&v.position.coords);
        hi = hi.sup(&v.position.coords);
    }
    (hi - lo).max().max(0.0)
}

/// Largest angle between two face normals of one orientation for [`without_like_faced_silhouettes`], degrees.
pub const LIKE_FACE_DEG: f64 = 5.0;

/// The model's faces seen by one camera, computed once per hypothesis for [`without_like_faced_silhouettes`]
/// and [`edge_sides`]: the face planes in the camera frame, the image polygons of the front faces and the
/// model's edges with the faces they border. A model with a degenerate face has no faces here (every query
/// then finds none).
pub struct FaceImages {
    intrinsics: Intrinsics,
    planes: Vec<(nalgebra::Vector3<f64>, f64)>,
    polys: Vec<Option<Vec<[f64; 2]>>>,
    edges: Vec<EdgeFaces>,
}

impl FaceImages {
    /// The faces of `model` seen with `intrinsics` at `camera_T_object`.
    pub fn new(model: &Polyhedron, intrinsics: &Intrinsics, camera_T_object: &Pose) -> Self {
        let cam: Vec<Point3> = model.vertices().iter().map(|v| camera_T_object * v).collect();
        let planes = face_planes(model, &cam).unwrap_or_default();
        let polys = planes
            .iter()
            .zip(model.faces())
            .map(|(pl, f)| {
                (pl.1 < 0.0)
                    .then(|| {
                        f.iter().map(|&i| intrinsics.project(&cam[i]).ok().map(|q| [q.x, q.y])).collect()
                    })
                    .flatten()
            })
            .collect();
        let edges = if planes.is_empty() { Vec::new() } else { edges_with_faces(model) };
        Self { intrinsics: *intrinsics, planes, polys, edges }
    }

    /// The faces the model's edge `a b` borders (None: not an edge of the model).
    fn faces_of(&self, a: usize, b: usize) -> Option<&[usize]> {
        self.edges.iter().find(|x| x.a == a.min(b) && x.b == a.max(b)).map(EdgeFaces::faces)
    }

    /// Whether face `f` is front-facing and its image holds `q`.
    fn inside(&self, f: usize, q: Point2) -> bool {
        self.polys[f].as_ref().is_some_and(|p| geometry::polyhedron::point_in_polygon_2d([q.x, q.y], p))
    }

    /// The nearest front face whose image holds `q` (the ray's depth at its plane), other than `skip`.
    fn seen(&self, q: Point2, skip: usize) -> Option<usize> {
        let (x, y) = self.intrinsics.normalize(&q);
        let r = nalgebra::Vector3::new(x, y, 1.0);
        (0..self.planes.len())
            .filter(|&f| f != skip && self.inside(f, q))
            .map(|f| (f, self.planes[f].1 / self.planes[f].0.dot(&r)))
            .filter(|&(_, z)| z > 0.0)
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(f, _)| f)
    }

    /// Whether the point at `t` of the silhouette part `e` (front face `front`) has a front face of the model
    /// parallel to `front` (normals within `cos_like`) 2 px beyond it.
    fn like_beyond(&self, e: &ProjectedEdge, front: usize, t: f64, cos_like: f64) -> bool {
        let d = e.p1 - e.p0;
        let n = nalgebra::Vector2::new(-d.y, d.x) / d.norm();
        let q = e.p0 + d * t;
        let side = match (self.inside(front, q + n), self.inside(front, q - n)) {
            (true, false) => -1.0,
            (false, true) => 1.0,
            _ => return false,
        };
        self.seen(q + n * (2.0 * side), front)
            .is_some_and(|g| self.planes[g].0.dot(&self.planes[front].0) >= cos_like)
    }
}

/// `view` (the model seen as `faces` says) without the silhouette edge parts the model itself predicts to
/// show no contrast: beyond the silhouette (at 2 px, one test every 4 px along the part) the nearest front
/// face of the model is parallel to the silhouette's own front face (within [`LIKE_FACE_DEG`]). Under one
/// distant light and one material, faces of one orientation have one gray (a U block's arm top seen against
/// the floor of its slot), so no image edge is to be expected there: such a part is neither evidence for nor
/// against a hypothesis.
pub fn without_like_faced_silhouettes(faces: &FaceImages, view: &WireframeView) -> WireframeView {
    let cos_like = LIKE_FACE_DEG.to_radians().cos();
    let mut kept = Vec::with_capacity(view.edges.len());
    for e in &view.edges {
        let front =
            faces.faces_of(e.a, e.b).and_then(|f| f.iter().copied().find(|&f| faces.planes[f].1 < 0.0));
        let len = (e.p1 - e.p0).norm();
        let (Some(front), true) = (front, e.silhouette && len > 1e-9) else {
            kept.push(*e);
            continue;
        };
        // One test every 4 px (3 to 16 along the part); the runs without a like face beyond are kept.
        let count = ((len / 4.0).round() as usize).clamp(3, 16);
        let like: Vec<bool> = (0..count)
            .map(|i| faces.like_beyond(e, front, (i as f64 + 0.5) / count as f64, cos_like))
            .collect();
        let mut i = 0;
        while i < count {
            if like[i] {
                i += 1;
                continue;
            }
            let start = i;
            while i < count && !like[i] {
                i += 1;
            }
            let (t0, t1) = (start as f64 / count as f64, i as f64 / count as f64);
            let at = |t: f64| e.p0 + (e.p1 - e.p0) * t;
            let s_at = |t: f64| e.s0 + (e.s1 - e.s0) * t;
            // A piece ending where a clipped part ends keeps the whole part's end (the samplers' lattice).
            let clipped = e.whole != [e.p0, e.p1];
            let whole = [
                if start == 0 && clipped { e.whole[0] } else { at(t0) },
                if i == count && clipped { e.whole[1] } else { at(t1) },
            ];
            kept.push(ProjectedEdge { s0: s_at(t0), s1: s_at(t1), p0: at(t0), p1: at(t1), whole, ..*e });
        }
    }
    WireframeView { edges: kept, vertices: view.vertices.clone(), outside: view.outside.clone() }
}

/// For each edge part of `view` (the model seen as `faces` says): the model's front faces of the edge on the
/// side its normal points to (`p1 - p0` turned by +90 degrees) and on the other side, tested 1 px off the
/// part's middle (None: no face of the edge there, the background or another part of the model).
pub fn edge_sides(faces: &FaceImages, view: &WireframeView) -> Vec<[Option<usize>; 2]> {
    view.edges
        .iter()
        .map(|e| {
            let d = e.p1 - e.p0;
            let len = d.norm();
            let (Some(fs), true) = (faces.faces_of(e.a, e.b), len > 1e-9) else { return [None, None] };
            let n = nalgebra::Vector2::new(-d.y, d.x) / len;
            let mid = e.p0 + d * 0.5;
            let on = |q: Point2| fs.iter().copied().find(|&f| faces.inside(f, q));
            [on(mid + n), on(mid - n)]
        })
        .collect()
}

/// Whether `q` lies within `tol` of an edge part of `view` other than `skip` running within 20 degrees of
/// `dir`.
pub(crate) fn parallel_edge_near(
    view: &WireframeView,
    skip: usize,
    q: Point2,
    dir: nalgebra::Vector2<f64>,
    tol: f64,
) -> bool {
    parallel_edge_distance(view, skip, q, dir) <= tol
}

/// Distance from `q` to the nearest edge part of `view` other than `skip` running within 20 degrees of `dir`
/// (infinite when there is none), pixels.
pub(crate) fn parallel_edge_distance(
    view: &WireframeView,
    skip: usize,
    q: Point2,
    dir: nalgebra::Vector2<f64>,
) -> f64 {
    edge_distance(view, skip, q, Some(dir))
}

/// Distance from `q` to the nearest edge part of `view` other than `skip`, of any direction when `dir` is
/// None, else running within 20 degrees of `dir` (infinite when there is none), pixels.
pub(crate) fn edge_distance(
    view: &WireframeView,
    skip: usize,
    q: Point2,
    dir: Option<nalgebra::Vector2<f64>>,
) -> f64 {
    let cos_tol = 20f64.to_radians().cos();
    let mut best = f64::INFINITY;
    for (i, f) in view.edges.iter().enumerate() {
        let d = f.p1 - f.p0;
        let len = d.norm();
        if i == skip || len < 1e-9 || dir.is_some_and(|dir| (d.dot(&dir) / len).abs() < cos_tol) {
            continue;
        }
        let t = ((q - f.p0).dot(&d) / (len * len)).clamp(0.0, 1.0);
        best = best.min((f.p0 + d * t - q).norm());
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use geometry::se3::pose_from_parts;

    /// The visible vertices from the rays in the order found equal those of one list of rays per vertex
    /// (each list in the order found, normalized, sorted by angle), with ties of angle and vertices of one,
    /// two and four rays.
    #[test]
    fn vertices_from_the_rays_in_order_equal_those_of_per_vertex_lists() {
        let cam: Vec<Point3> =
            (0..6).map(|i| Point3::new(0.1 * i as f64, -0.05 * i as f64, 1.0 + 0.1 * i as f64)).collect();
        let proj = |p: &Point3| Point2::new(800.0 * p.x / p.z + 320.0, 800.0 * p.y / p.z + 240.0);
        let rays: Vec<(usize, [f64; 2])> = vec![
            (3, [1.0, 0.0]),
            (0, [0.0, 2.0]),
            (3, [0.0, -1.0]),
            (5, [-1.0, 1.0]),
            (3, [2.0, 0.0]),
            (0, [3.0, 0.1]),
            (3, [-1.0, 0.02]),
            (4, [1.0, 1.0]),
        ];
        let tol = 8f64.to_radians();
        let mut lists: Vec<Vec<[f64; 2]>> = vec![Vec::new(); cam.len()];
        for &(i, r) in &rays {
            lists[i].push(r);
        }
        let mut want = Vec::new();
        for (i, rs) in lists.iter_mut().enumerate().filter(|(_, rs)| !rs.is_empty()) {
            for r in rs.iter_mut() {
                let l = (r[0] * r[0] + r[1] * r[1]).sqrt();
                *r = [r[0] / l, r[1] / l];
            }
            rs.sort_by(|p, q| p[1].atan2(p[0]).total_cmp(&q[1].atan2(q[0])));
            let kind = (rs.len() >= 2).then(|| classify(rs, tol));
            want.push((i, proj(&cam[i]), kind));
        }
        let got: Vec<_> =
            vertices(rays, &cam, &proj, tol).into_iter().map(|v| (v.index, v.position, v.kind)).collect();
        assert_eq!(got, want);
        assert_eq!(got.len(), 4);
    }

    /// An axis-aligned box `[x0, x1] x [y0, y1] x [z0, z1]`, vertices from index `base`.
    fn box_faces(lo: [f64; 3], hi: [f64; 3], base: usize) -> (Vec<Point3>, Vec<Vec<usize>>) {
        let v = |x: usize, y: usize, z: usize| {
            Point3::new([lo[0], hi[0]][x], [lo[1], hi[1]][y], [lo[2], hi[2]][z])
        };
        let vertices = vec![
            v(0, 0, 0),
            v(1, 0, 0),
            v(1, 1, 0),
            v(0, 1, 0),
            v(0, 0, 1),
            v(1, 0, 1),
            v(1, 1, 1),
            v(0, 1, 1),
        ];
        let f = |a: [usize; 4]| a.iter().map(|i| i + base).collect::<Vec<_>>();
        let faces = vec![
            f([0, 3, 2, 1]),
            f([4, 5, 6, 7]),
            f([0, 1, 5, 4]),
            f([2, 3, 7, 6]),
            f([1, 2, 6, 5]),
            f([0, 4, 7, 3]),
        ];
        (vertices, faces)
    }

    fn cube() -> Polyhedron {
        let (v, f) = box_faces([-0.05; 3], [0.05; 3], 0);
        Polyhedron::new(v, f).unwrap()
    }

    fn look(rx: f64, ry: f64, z: f64) -> Pose {
        let r = nalgebra::Rotation3::from_euler_angles(rx, ry, 0.3);
        pose_from_parts(r.matrix(), &nalgebra::Vector3::new(0.01, -0.02, z))
    }

    /// An L block (profile in x, z: foot top at z = 0.025, upright top at 0.07, inner wall at x = -0.01) seen
    /// straight down from above `x`.
    fn l_block_from_above(x: f64) -> (Polyhedron, Intrinsics, Pose, WireframeView) {
        let profile =
            [[-0.035, 0.0], [0.035, 0.0], [0.035, 0.025], [-0.01, 0.025], [-0.01, 0.07], [-0.035, 0.07]];
        let m = Polyhedron::prism(&profile, 0.05).unwrap();
        let r = nalgebra::Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
        let pose = pose_from_parts(&r, &nalgebra::Vector3::new(-x, 0.0, 0.6));
        let k = Intrinsics::centred(800.0, 640, 480);
        let view = project_wireframe(&m, &k, &pose, 8.0).unwrap();
        (m, k, pose, view)
    }

    #[test]
    fn a_silhouette_seen_against_a_parallel_face_of_the_model_is_left_out() {
        // From above the upright the inner wall faces away: the upright top's edge on it (vertices 4 and 10)
        // is a silhouette seen against the foot's top, parallel to the upright's top.
        let (m, k, pose, view) = l_block_from_above(-0.03);
        let is_wall_top = |e: &ProjectedEdge| (e.a.min(e.b), e.a.max(e.b)) == (4, 10);
        assert!(view.edges.iter().any(|e| is_wall_top(e) && e.silhouette));
        let kept = without_like_faced_silhouettes(&FaceImages::new(&m, &k, &pose), &view);
        let others = |v: &WireframeView| -> Vec<ProjectedEdge> {
            v.edges.iter().filter(|e| !is_wall_top(e)).copied().collect()
        };
        assert_eq!(others(&kept), others(&view));
        assert_eq!(kept.vertices, view.vertices);
        // The foot's top is farther than the upright's: near the ends the silhouette is seen against the
        // table. Only those ends stay, within one test (1/16 of the edge) of the foot top's image (its edges
        // 2-3 and 8-9 end on the wall's line).
        let wall = view.edges.iter().find(|e| is_wall_top(e)).unwrap();
        let foot = |a: usize| view.edges.iter().find(|e| e.a == a).unwrap().p1.y;
        let (lo, hi) = (foot(8).min(foot(2)), foot(8).max(foot(2)));
        let step = (wall.p1 - wall.p0).norm() / 16.0;
        for e in kept.edges.iter().filter(|e| is_wall_top(e)) {
            for p in [e.p0, e.p1] {
                assert!(p.y <= lo + step || p.y >= hi - step, "{e:?} inside {lo}..{hi}");
            }
        }
        // From above the foot the wall faces the camera: the edge is a crease and nothing is left out.
        let (m, k, pose, view) = l_block_from_above(0.02);
        assert_eq!(without_like_faced_silhouettes(&FaceImages::new(&m, &k, &pose), &view), view);
    }

    #[test]
    fn cube_in_general_view_shows_nine_full_edges_and_seven_vertices() {
        let k = Intrinsics::centred(800.0, 640, 480);
        let view = project_wireframe(&cube(), &k, &look(0.6, 0.7, 0.7), 8.0).unwrap();
        assert_eq!(view.edges.len(), 9);
        assert!(view.edges.iter().all(|e| e.s0 == 0.0 && e.s1 == 1.0));
        assert_eq!(view.edges.iter().filter(|e| e.silhouette).count(), 6);
        assert_eq!(view.vertices.len(), 7);
        let count = |k: JunctionKind| view.vertices.iter().filter(|v| v.kind == Some(k)).count();
        assert_eq!(
            (count(JunctionKind::Fork), count(JunctionKind::Arrow), count(JunctionKind::L)),
            (1, 3, 3)
        );
    }

    #[test]
    fn a_face_on_view_shows_one_square() {
        let k = Intrinsics::centred(800.0, 640, 480);
        let pose = pose_from_parts(&nalgebra::Matrix3::identity(), &nalgebra::Vector3::new(0.0, 0.0, 0.5));
        let view = project_wireframe(&cube(), &k, &pose, 8.0).unwrap();
        // Only the face z = -0.05 faces the camera: its 4 edges, all silhouettes, 4 L vertices.
        assert_eq!(view.edges.len(), 4);
        assert!(view.vertices.iter().all(|v| v.kind == Some(JunctionKind::L)));
    }

    #[test]
    fn an_occluded_edge_is_cut_where_the_occluder_covers_it() {
        // A thin square plate in front of a long thin bar: the bar's visible edges are cut at the plate's
        // projected border. Camera frame = object frame.
        let (mut v, mut f) = box_faces([-0.05, -0.05, 0.4], [0.05, 0.05, 0.41], 0);
        let (v2, f2) = box_faces([-0.2, -0.01, 0.6], [0.2, 0.01, 0.61], 8);
        v.extend(v2);
        f.extend(f2);
        let m = Polyhedron::new(v, f).unwrap();
        let k = Intrinsics::centred(800.0, 640, 480);
        let view = project_wireframe(&m, &k, &Pose::identity(), 8.0).unwrap();
        // The bar's front lower edge: vertices 8 (-0.2, -0.01, 0.6) and 9 (0.2, -0.01, 0.6).
        let long: Vec<&ProjectedEdge> = view.edges.iter().filter(|e| (e.a, e.b) == (8, 9)).collect();
        assert_eq!(long.len(), 2);
        // The plate's border x = +-0.05 at z = 0.4 projects to u = cx +- 100; the bar point seen there is at
        // x = +-0.075 at z = 0.6, s = (0.2 -+ 0.075) / 0.4.
        let mut cuts: Vec<f64> = long.iter().flat_map(|e| [e.s0, e.s1]).collect();
        cuts.sort_by(|a, b| a.total_cmp(b));
        let want = [0.0, 0.125 / 0.4, 0.275 / 0.4, 1.0];
        for (c, w) in cuts.iter().zip(want) {
            assert!((c - w).abs() < 1e-9, "{cuts:?}");
        }
    }

    #[test]
    fn a_model_behind_the_camera_is_a_typed_error() {
        let k = Intrinsics::centred(800.0, 640, 480);
        let behind = look(0.6, 0.7, -0.7);
        assert!(matches!(project_wireframe(&cube(), &k, &behind, 8.0), Err(WireframeError::BehindCamera(_))));
    }
}

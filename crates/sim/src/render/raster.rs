//! Scan conversion of convex polygons and disks (ellipses in the image) into float colour and inverse-depth
//! buffers. Pixels wholly inside a polygon get a depth test and a copy; the pixels its edges cross are
//! listed and later given their exact area coverage after occlusion ([`super::coverage`]); disks are
//! anti-aliased by analytic edge coverage and blended over the surface they lie on.

use super::coverage::{EdgeLine, FaceRecord, PixelCoverage};
use geometry::{Intrinsics, Mat3, Point3, Vec3};

/// Near clipping plane, metres.
const NEAR: f64 = 1e-3;

/// The frame being drawn: `CH` floats per pixel and one inverse depth (0 = nothing drawn); the face that
/// wholly covers each pixel nearest ([`super::coverage::NONE`]: none), the faces drawn so far and their edge lines, and the
/// (pixel, face) pairs of the pixels that a face's edges cross.
pub(crate) struct Frame<'a, const CH: usize> {
    pub w: usize,
    pub h: usize,
    pub color: &'a mut [f32],
    pub depth: &'a mut [f32],
    pub ids: &'a mut [u32],
    pub faces: &'a mut Vec<FaceRecord>,
    pub lines: &'a mut Vec<EdgeLine>,
    pub fragments: &'a mut Vec<u64>,
}

impl<const CH: usize> Frame<'_, CH> {
    /// Blends `col` with coverage `alpha` at pixel `i` if `iz` is nearer than what is there; pixels
    /// at least half covered also write the depth.
    #[inline]
    fn blend(&mut self, i: usize, alpha: f32, iz: f32, col: &[f32; CH], tolerance: f32) {
        if iz * (1.0 + tolerance) < self.depth[i] {
            return;
        }
        let px = &mut self.color[i * CH..(i + 1) * CH];
        if alpha >= 1.0 {
            px.copy_from_slice(col);
        } else {
            for c in 0..CH {
                px[c] += alpha * (col[c] - px[c]);
            }
        }
        if alpha >= 0.5 && iz > self.depth[i] {
            self.depth[i] = iz;
        }
    }
}

/// Most vertices a drawn polygon may have after clipping.
const MAX_VERTS: usize = 24;

/// Draws a convex planar polygon given in the camera frame (clipped at the near plane).
pub(crate) fn polygon<const CH: usize>(
    fb: &mut Frame<'_, CH>,
    k: &Intrinsics,
    verts: &[Point3],
    col: &[f32; CH],
) {
    let mut clipped = [Point3::origin(); MAX_VERTS];
    let n = clip_near(verts, &mut clipped);
    if n < 3 {
        return;
    }
    let poly = &clipped[..n];
    let Some((normal, d)) = supporting_plane(poly) else {
        return; // seen edge-on
    };
    let depth_plane = inverse_depth_plane(k, &normal, d);
    let mut px = [(0.0f64, 0.0f64); MAX_VERTS];
    for (q, p) in px.iter_mut().zip(poly) {
        *q = (k.fx * p.x / p.z + k.skew * p.y / p.z + k.cx, k.fy * p.y / p.z + k.cy);
    }
    let px = &px[..n];
    let mut edges = [(0.0f64, 0.0f64, 0.0f64); MAX_VERTS];
    if !edge_lines(px, &mut edges[..n]) {
        return;
    }
    let Some((v0, v1)) = row_range(px, fb.w, fb.h) else {
        return;
    };
    let first = fb.lines.len() as u32;
    fb.lines.extend_from_slice(&edges[..n]);
    let mut c3 = [col[0]; 3];
    c3[..CH].copy_from_slice(col);
    let id = fb.faces.len() as u32;
    fb.faces.push(FaceRecord { lines: (first, first + n as u32), iz: depth_plane, col: c3 });
    for v in v0..=v1 {
        scan_row(fb, v, &edges[..n], depth_plane, id);
    }
}

/// Gives every listed edge pixel the exact area coverage of the faces that cross it over the face that
/// covers it wholly (or the background `bg`), and the inverse depth of the surface seen at its centre.
pub(crate) fn resolve_edge_pixels<const CH: usize>(
    fb: &mut Frame<'_, CH>,
    cover: &mut PixelCoverage,
    bg: &[f32; 3],
) {
    fb.fragments.sort_unstable();
    let mut i = 0;
    while i < fb.fragments.len() {
        let pixel = (fb.fragments[i] >> 32) as usize;
        let (uc, vc) = ((pixel % fb.w) as f64, (pixel / fb.w) as f64);
        cover.start(fb.ids[pixel]);
        while i < fb.fragments.len() && (fb.fragments[i] >> 32) as usize == pixel {
            cover.insert(fb.faces, fb.lines, fb.fragments[i] as u32, uc, vc);
            i += 1;
        }
        let (col, iz) = cover.resolve::<CH>(fb.faces, bg, uc, vc);
        fb.color[pixel * CH..(pixel + 1) * CH].copy_from_slice(&col);
        fb.depth[pixel] = iz;
    }
}

/// Clips a polygon against `z = NEAR` (Sutherland–Hodgman, one plane); returns the clipped vertex count.
fn clip_near(verts: &[Point3], clipped: &mut [Point3; MAX_VERTS]) -> usize {
    let mut n = 0;
    for i in 0..verts.len() {
        let (a, b) = (verts[i], verts[(i + 1) % verts.len()]);
        let (ina, inb) = (a.z >= NEAR, b.z >= NEAR);
        if ina && n < MAX_VERTS {
            clipped[n] = a;
            n += 1;
        }
        if ina != inb && n < MAX_VERTS {
            let t = (NEAR - a.z) / (b.z - a.z);
            clipped[n] = a + (b - a) * t;
            n += 1;
        }
    }
    n
}

/// The polygon's plane `n·X = d` (camera frame), or `None` when it passes through the camera centre.
fn supporting_plane(poly: &[Point3]) -> Option<(Vec3, f64)> {
    let mut normal = (poly[1] - poly[0]).cross(&(poly[2] - poly[0]));
    for i in 2..poly.len() - 1 {
        if normal.norm() > 1e-18 {
            break;
        }
        normal = (poly[i] - poly[0]).cross(&(poly[i + 1] - poly[0]));
    }
    let d = normal.dot(&poly[0].coords);
    (d.abs() >= 1e-15).then_some((normal, d))
}

/// The edge lines of a projected polygon, oriented inwards; `false` when it has no area.
fn edge_lines(px: &[(f64, f64)], edges: &mut [EdgeLine]) -> bool {
    let n = px.len();
    let mut area = 0.0;
    for i in 0..n {
        let (a, b) = (px[i], px[(i + 1) % n]);
        area += a.0 * b.1 - b.0 * a.1;
    }
    if area.abs() < 1e-12 {
        return false;
    }
    let sign = area.signum();
    for i in 0..n {
        let (a, b) = (px[i], px[(i + 1) % n]);
        let (ea, eb) = (-(b.1 - a.1) * sign, (b.0 - a.0) * sign);
        let len = ea.hypot(eb);
        edges[i] =
            if len < 1e-12 { (0.0, 0.0, 1.0) } else { (ea / len, eb / len, -(ea * a.0 + eb * a.1) / len) };
    }
    true
}

/// The image rows a projected polygon may cover, or `None` when it is outside a `w × h` image.
fn row_range(px: &[(f64, f64)], w: usize, h: usize) -> Option<(usize, usize)> {
    let (mut umin, mut umax, mut vmin, mut vmax) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(u, v) in px {
        umin = umin.min(u);
        umax = umax.max(u);
        vmin = vmin.min(v);
        vmax = vmax.max(v);
    }
    let v0 = (vmin - 1.0).floor().max(0.0) as usize;
    let v1 = ((vmax + 1.0).ceil()).min(h as f64 - 1.0);
    if v1 < 0.0 || umax < -1.0 || umin > w as f64 {
        return None;
    }
    Some((v0, v1 as usize))
}

/// The u-interval of pixels that no edge line leaves outside (every edge's distance to the pixel centre
/// above minus the square's half-extent `(|a| + |b|)/2` along its normal) and of pixels wholly inside (every
/// distance at least that) in row `v`.
fn row_spans(edges: &[EdgeLine], vf: f64, wmax: f64) -> ((f64, f64), (f64, f64)) {
    let (mut lo_any, mut hi_any, mut lo_full, mut hi_full) = (0.0f64, wmax, 0.0f64, wmax);
    for &(a, b, c) in edges {
        let r = b * vf + c;
        let s = 0.5 * (a.abs() + b.abs());
        if a.abs() < 1e-12 {
            if r <= -s {
                lo_any = f64::MAX;
            }
            if r < s {
                lo_full = f64::MAX;
            }
        } else if a > 0.0 {
            lo_any = lo_any.max((-s - r) / a);
            lo_full = lo_full.max((s - r) / a);
        } else {
            hi_any = hi_any.min((-s - r) / a);
            hi_full = hi_full.min((s - r) / a);
        }
    }
    ((lo_any, hi_any), (lo_full, hi_full))
}

/// Draws row `v` of polygon `id`: the wholly covered span by a depth test and a copy (and the polygon's
/// id), the pixels its edges cross listed for [`resolve_edge_pixels`].
fn scan_row<const CH: usize>(
    fb: &mut Frame<'_, CH>,
    v: usize,
    edges: &[EdgeLine],
    (izu, izv, iz0): (f64, f64, f64),
    id: u32,
) {
    let vf = v as f64;
    let wmax = fb.w as f64 - 1.0;
    let ((lo_any, hi_any), (lo_full, hi_full)) = row_spans(edges, vf, wmax);
    if lo_any > hi_any {
        return;
    }
    let ua = lo_any.ceil().max(0.0) as usize;
    let ub = hi_any.floor().min(wmax) as usize;
    let (fa, fbu) = if lo_full <= hi_full {
        (lo_full.ceil().max(0.0) as usize, hi_full.floor().min(wmax) as usize)
    } else {
        (1, 0)
    };
    let row = v * fb.w;
    let izr = izv * vf + iz0;
    let edge_pixel = |fb: &mut Frame<'_, CH>, u: usize| {
        fb.fragments.push(((row + u) as u64) << 32 | u64::from(id));
    };
    if fa > fbu {
        (ua..=ub).for_each(|u| edge_pixel(fb, u));
        return;
    }
    (ua..fa.min(ub + 1)).for_each(|u| edge_pixel(fb, u));
    let (s0, s1) = (fa.max(ua), fbu.min(ub));
    if s0 <= s1 {
        let col: [f32; CH] = std::array::from_fn(|c| fb.faces[id as usize].col[c]);
        let depth = &mut fb.depth[row + s0..=row + s1];
        let ids = &mut fb.ids[row + s0..=row + s1];
        let color = &mut fb.color[(row + s0) * CH..(row + s1 + 1) * CH];
        for (j, ((d, px), pid)) in depth.iter_mut().zip(color.chunks_exact_mut(CH)).zip(ids).enumerate() {
            let iz = (izu * (s0 + j) as f64 + izr) as f32;
            if iz >= *d {
                *d = iz;
                *pid = id;
                px.copy_from_slice(&col);
            }
        }
    }
    (fbu.max(ua.saturating_sub(1)) + 1..=ub).for_each(|u| edge_pixel(fb, u));
}

/// Coefficients of `1/z = izu u + izv v + iz0` over the plane `n·X = d` (camera frame).
fn inverse_depth_plane(k: &Intrinsics, n: &Vec3, d: f64) -> (f64, f64, f64) {
    // x̄ = (u − cx − skew ȳ)/fx, ȳ = (v − cy)/fy.
    let (a, b, c) = (n.x / d, n.y / d, n.z / d);
    let yv = 1.0 / k.fy;
    let xu = 1.0 / k.fx;
    let xv = -k.skew / (k.fx * k.fy);
    let x0 = (-k.cx + k.skew * k.cy / k.fy) / k.fx;
    let y0 = -k.cy / k.fy;
    (a * xu, a * xv + b * yv, a * x0 + b * y0 + c)
}

/// Draws a one-sided disk (centre `c`, normal `n`, radius `r`, camera frame): its image is the ellipse
/// `pᵀ Q p ≤ 0`, `Q = H⁻ᵀ diag(1, 1, −1) H⁻¹`, `H = K [r e1 | r e2 | c]`; coverage from the first-order
/// distance `−f/|∇f|` to the conic, which is centrally symmetric about the ellipse's centre.
pub(crate) fn disk<const CH: usize>(
    fb: &mut Frame<'_, CH>,
    k: &Intrinsics,
    c: &Point3,
    n: &Vec3,
    r: f64,
    col: [f32; CH],
) {
    if n.dot(&c.coords) >= 0.0 {
        return; // seen from behind or edge-on
    }
    let e1 = n.cross(&if n.x.abs() < 0.9 { Vec3::x() } else { Vec3::y() }).normalize();
    let e2 = n.cross(&e1);
    // The disk must lie in front of the camera: its nearest point along z.
    let zmin = c.z - r * (e1.z.hypot(e2.z));
    if zmin <= NEAR {
        return;
    }
    let km = k.matrix();
    let h = km * Mat3::from_columns(&[e1 * r, e2 * r, c.coords]);
    let Some(hi) = h.try_inverse() else { return };
    let q = hi.transpose() * Mat3::from_diagonal(&Vec3::new(1.0, 1.0, -1.0)) * hi;
    let a2 = nalgebra::Matrix2::new(q[(0, 0)], q[(0, 1)], q[(1, 0)], q[(1, 1)]);
    let bvec = nalgebra::Vector2::new(q[(0, 2)], q[(1, 2)]);
    let Some(a2i) = a2.try_inverse() else { return };
    let centre = -(a2i * bvec);
    let kk = -(q[(2, 2)] - bvec.dot(&(a2i * bvec)));
    if kk <= 0.0 || a2.determinant() <= 0.0 {
        return;
    }
    // f(p) = (p − centre)ᵀ A (p − centre) − 1 with A = A2 / kk.
    let a = a2 / kk;
    let ai = a2i * kk;
    let (hu, hv) = (ai[(0, 0)].sqrt() + 1.5, ai[(1, 1)].sqrt() + 1.5);
    let u0 = (centre.x - hu).floor().max(0.0);
    let u1 = (centre.x + hu).ceil().min(fb.w as f64 - 1.0);
    let v0 = (centre.y - hv).floor().max(0.0);
    let v1 = (centre.y + hv).ceil().min(fb.h as f64 - 1.0);
    if u1 < u0 || v1 < v0 {
        return;
    }
    let (izu, izv, iz0) = inverse_depth_plane(k, n, n.dot(&c.coords));
    let (auu, auv, avv) = (a[(0, 0)], a[(0, 1)], a[(1, 1)]);
    for v in v0 as usize..=v1 as usize {
        let qv = v as f64 - centre.y;
        for u in u0 as usize..=u1 as usize {
            let qu = u as f64 - centre.x;
            let (gu, gv) = (auu * qu + auv * qv, auv * qu + avv * qv);
            let f = qu * gu + qv * gv - 1.0;
            let grad = 2.0 * gu.hypot(gv);
            let dist = if grad > 1e-12 { -f / grad } else { 1.0 };
            let cov = (dist + 0.5).clamp(0.0, 1.0);
            if cov > 0.0 {
                let iz = (izu * u as f64 + izv * v as f64 + iz0) as f32;
                fb.blend(v * fb.w + u, cov as f32, iz, &col, 2e-3);
            }
        }
    }
}

/// The centre of the image ellipse of a disk (centre `c`, normal `n`, radius `r`, camera frame), pixels;
/// `None` when the disk is not entirely in front of the camera. This is the analytic reference for
/// centroid accuracy: the centre of symmetry (and centroid) of the projected disk, not the projection of
/// the disk's centre (they differ by up to a few hundredths of a pixel when the disk is tilted).
pub fn disk_image_centre(k: &Intrinsics, c: &Point3, n: &Vec3, r: f64) -> Option<geometry::Point2> {
    let n = n.try_normalize(1e-300)?;
    let e1 = n.cross(&if n.x.abs() < 0.9 { Vec3::x() } else { Vec3::y() }).normalize();
    let e2 = n.cross(&e1);
    if c.z - r * e1.z.hypot(e2.z) <= NEAR {
        return None;
    }
    let h = k.matrix() * Mat3::from_columns(&[e1 * r, e2 * r, c.coords]);
    let hi = h.try_inverse()?;
    let q = hi.transpose() * Mat3::from_diagonal(&Vec3::new(1.0, 1.0, -1.0)) * hi;
    let a2 = nalgebra::Matrix2::new(q[(0, 0)], q[(0, 1)], q[(1, 0)], q[(1, 1)]);
    let centre = -(a2.try_inverse()? * nalgebra::Vector2::new(q[(0, 2)], q[(1, 2)]));
    Some(geometry::Point2::new(centre.x, centre.y))
}

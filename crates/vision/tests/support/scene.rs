//! Test scenes: projected convex polyhedra with flat-shaded faces, anti-aliased (tiny-skia, 4x supersampled on
//! top of its own coverage), Gaussian noise and background clutter; with the true projected edges and vertices.
//! Ground truth lives only here, in the tests.
#![allow(dead_code)]

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tiny_skia::{FillRule, Paint, PathBuilder, Pixmap, Stroke, Transform};

/// Image size of the scenes.
pub const W: usize = 640;
/// Image height.
pub const H: usize = 480;
/// Focal length of the scene camera, pixels.
pub const F: f64 = 800.0;

/// A convex polyhedron: vertices (metres, object frame) and faces (counter-clockwise seen from outside).
#[derive(Clone, Debug)]
pub struct Solid {
    pub vertices: Vec<[f64; 3]>,
    pub faces: Vec<Vec<usize>>,
    /// Convex solids are drawn with tiny-skia (front faces never overlap); others are ray-cast.
    pub convex: bool,
}

/// An axis-aligned box centred at the origin.
pub fn cuboid(a: f64, b: f64, c: f64) -> Solid {
    let (x, y, z) = (a / 2.0, b / 2.0, c / 2.0);
    let vertices = vec![
        [-x, -y, -z],
        [x, -y, -z],
        [x, y, -z],
        [-x, y, -z],
        [-x, -y, z],
        [x, -y, z],
        [x, y, z],
        [-x, y, z],
    ];
    let faces = vec![
        vec![0, 3, 2, 1],
        vec![4, 5, 6, 7],
        vec![0, 1, 5, 4],
        vec![2, 3, 7, 6],
        vec![1, 2, 6, 5],
        vec![0, 4, 7, 3],
    ];
    Solid { vertices, faces, convex: true }
}

/// A wedge (triangular prism): right triangle of legs a (x) and c (z), extruded along y by b.
pub fn wedge(a: f64, b: f64, c: f64) -> Solid {
    let (x, y, z) = (a / 2.0, b / 2.0, c / 2.0);
    let vertices = vec![[-x, -y, -z], [x, -y, -z], [-x, -y, z], [-x, y, -z], [x, y, -z], [-x, y, z]];
    let faces = vec![
        vec![0, 2, 1],    // y = -b/2
        vec![3, 4, 5],    // y = +b/2
        vec![0, 1, 4, 3], // bottom z = -c/2
        vec![0, 3, 5, 2], // back x = -a/2
        vec![1, 2, 5, 4], // slanted
    ];
    let s = Solid { vertices, faces, convex: true };
    fix_orientation(s)
}

/// An L-shaped block (non-convex): the L profile in the x-z plane (a x c foot, a2 x d upright), extruded along y
/// by b, centred near the origin.
pub fn l_block(a: f64, a2: f64, b: f64, c: f64, d: f64) -> Solid {
    let prof = [[0.0, 0.0], [a, 0.0], [a, c], [a2, c], [a2, c + d], [0.0, c + d]]; // (x, z), counter-clockwise
    let (ox, oz, h) = (a / 2.0, (c + d) / 2.0, b / 2.0);
    let mut vertices = Vec::new();
    for &y in &[-h, h] {
        for p in &prof {
            vertices.push([p[0] - ox, y, p[1] - oz]);
        }
    }
    let n = prof.len();
    let mut faces: Vec<Vec<usize>> = vec![(0..n).collect(), (n..2 * n).collect()];
    let mut outward = vec![[0.0, -1.0, 0.0], [0.0, 1.0, 0.0]];
    for k in 0..n {
        let q = (k + 1) % n;
        faces.push(vec![k, q, n + q, n + k]);
        let (dx, dz) = (prof[q][0] - prof[k][0], prof[q][1] - prof[k][1]);
        // Counter-clockwise in (x, z) with z up: the outside of edge (dx, dz) is (dz, -dx).
        outward.push([dz, 0.0, -dx]);
    }
    for (f, out) in faces.iter_mut().zip(&outward) {
        if dot(newell(&vertices, f), *out) < 0.0 {
            f.reverse();
        }
    }
    Solid { vertices, faces, convex: false }
}

/// Newell's normal of a planar polygon (counter-clockwise: points outwards).
pub fn newell(vs: &[[f64; 3]], f: &[usize]) -> [f64; 3] {
    let mut n = [0.0; 3];
    for i in 0..f.len() {
        let (p, q) = (vs[f[i]], vs[f[(i + 1) % f.len()]]);
        n[0] += (p[1] - q[1]) * (p[2] + q[2]);
        n[1] += (p[2] - q[2]) * (p[0] + q[0]);
        n[2] += (p[0] - q[0]) * (p[1] + q[1]);
    }
    n
}

/// Reorders each face so that it is counter-clockwise seen from outside (convex solids: outside = away from
/// the centroid).
fn fix_orientation(mut s: Solid) -> Solid {
    let n = s.vertices.len() as f64;
    let mut c = [0.0; 3];
    for v in &s.vertices {
        for k in 0..3 {
            c[k] += v[k] / n;
        }
    }
    for f in &mut s.faces {
        let (a, b, d) = (s.vertices[f[0]], s.vertices[f[1]], s.vertices[f[2]]);
        let nrm = cross(sub(b, a), sub(d, a));
        if dot(nrm, sub(a, c)) < 0.0 {
            f.reverse();
        }
    }
    s
}

pub fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
pub fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
pub fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

/// What a vertex looks like in the image.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TrueKind {
    /// Two visible edges.
    L,
    /// Three visible edges, all three faces visible.
    Fork,
    /// Three visible edges, on the silhouette.
    Arrow,
}

/// A rendered scene with its ground truth.
pub struct Scene {
    pub pixels: Vec<u8>,
    /// Visible edges: (u0, v0, u1, v1) in pixels.
    pub edges: Vec<[f64; 4]>,
    /// Visible vertices: pixel position and kind.
    pub vertices: Vec<([f64; 2], TrueKind)>,
    /// Bounding box of the object: (umin, vmin, umax, vmax).
    pub bbox: [f64; 4],
    /// The pose: camera-frame point = rotation * object point + translation (metres).
    pub rotation: [[f64; 3]; 3],
    /// Translation of the pose, metres.
    pub translation: [f64; 3],
}

/// Options of a scene.
#[derive(Clone, Copy, Debug)]
pub struct SceneOptions {
    pub noise_sigma: f64,
    /// Number of clutter shapes in the background.
    pub clutter: usize,
}

fn rotation(rng: &mut ChaCha8Rng) -> [[f64; 3]; 3] {
    // Uniform random rotation from a random unit quaternion.
    loop {
        let q: [f64; 4] = [
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        ];
        let n2: f64 = q.iter().map(|x| x * x).sum();
        if !(0.01..=1.0).contains(&n2) {
            continue;
        }
        let n = n2.sqrt();
        let (w, x, y, z) = (q[0] / n, q[1] / n, q[2] / n, q[3] / n);
        return [
            [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
            [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
            [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
        ];
    }
}

fn gauss(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.random_range(1e-12..1.0);
    let u2: f64 = rng.random_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

/// Renders `solid` in a random pose (seeded), with all visible faces clearly front-facing and the object well
/// inside the image.
pub fn render(solid: &Solid, seed: u64, opts: SceneOptions) -> Scene {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (cx, cy) = ((W as f64 - 1.0) / 2.0, (H as f64 - 1.0) / 2.0);
    let (uv, cam, visible, rotation, translation) = loop {
        let r = rotation(&mut rng);
        let z = rng.random_range(0.6..1.0);
        let t = [rng.random_range(-0.1..0.1) * z, rng.random_range(-0.08..0.08) * z, z];
        let cam: Vec<[f64; 3]> = solid
            .vertices
            .iter()
            .map(|v| {
                let mut p = t;
                for i in 0..3 {
                    for j in 0..3 {
                        p[i] += r[i][j] * v[j];
                    }
                }
                p
            })
            .collect();
        let uv: Vec<[f64; 2]> = cam.iter().map(|p| [F * p[0] / p[2] + cx, F * p[1] / p[2] + cy]).collect();
        let mut ok =
            uv.iter().all(|p| p[0] > 20.0 && p[0] < W as f64 - 20.0 && p[1] > 20.0 && p[1] < H as f64 - 20.0);
        let mut visible = Vec::new();
        for (fi, f) in solid.faces.iter().enumerate() {
            let a = cam[f[0]];
            let nrm = newell(&cam, f);
            let cosang = -dot(nrm, a) / (dot(nrm, nrm).sqrt() * dot(a, a).sqrt());
            if cosang.abs() < 0.15 {
                ok = false;
            }
            if cosang > 0.0 {
                visible.push(fi);
            }
        }
        if ok {
            break (uv, cam, visible, r, t);
        }
    };
    let ss = 4.0f32;
    let mut pm = Pixmap::new((W * 4) as u32, (H * 4) as u32).expect("pixmap");
    pm.fill(tiny_skia::Color::from_rgba8(30, 30, 30, 255));
    let tr = Transform::from_scale(ss, ss);
    let mut paint = Paint { anti_alias: true, ..Paint::default() };
    // Background clutter: disks, strokes and quadrilaterals in dark grays.
    for _ in 0..opts.clutter {
        let g: u8 = rng.random_range(45..85);
        paint.set_color_rgba8(g, g, g, 255);
        let kind = rng.random_range(0..3);
        let (x, y) = (rng.random_range(0.0..W as f32), rng.random_range(0.0..H as f32));
        match kind {
            0 => {
                let r = rng.random_range(5.0..40.0f32);
                if let Some(p) = PathBuilder::from_circle(x + 0.5, y + 0.5, r) {
                    pm.fill_path(&p, &paint, FillRule::Winding, tr, None);
                }
            }
            1 => {
                let mut pb = PathBuilder::new();
                pb.move_to(x + 0.5, y + 0.5);
                pb.line_to(
                    x + 0.5 + rng.random_range(-120.0..120.0f32),
                    y + 0.5 + rng.random_range(-120.0..120.0f32),
                );
                if let Some(p) = pb.finish() {
                    let st = Stroke { width: rng.random_range(1.5..4.0f32), ..Stroke::default() };
                    pm.stroke_path(&p, &paint, &st, tr, None);
                }
            }
            _ => {
                let mut pb = PathBuilder::new();
                let a0 = rng.random_range(0.0..6.3f32);
                let s = rng.random_range(15.0..60.0f32);
                for k in 0..4 {
                    let a = a0 + k as f32 * std::f32::consts::FRAC_PI_2 + rng.random_range(-0.3..0.3f32);
                    let (px, py) = (x + 0.5 + s * a.cos(), y + 0.5 + s * a.sin());
                    if k == 0 { pb.move_to(px, py) } else { pb.line_to(px, py) }
                }
                pb.close();
                if let Some(p) = pb.finish() {
                    pm.fill_path(&p, &paint, FillRule::Winding, tr, None);
                }
            }
        }
    }
    // Faces: distinct gray levels (adjacent faces differ by >= 30).
    const GRAYS: [u8; 5] = [225, 165, 115, 195, 140];
    if solid.convex {
        for (k, &fi) in visible.iter().enumerate() {
            let g = GRAYS[k % GRAYS.len()];
            paint.set_color_rgba8(g, g, g, 255);
            let mut pb = PathBuilder::new();
            for (i, &vi) in solid.faces[fi].iter().enumerate() {
                let (x, y) = (uv[vi][0] as f32 + 0.5, uv[vi][1] as f32 + 0.5);
                if i == 0 { pb.move_to(x, y) } else { pb.line_to(x, y) }
            }
            pb.close();
            let p = pb.finish().expect("face path");
            pm.fill_path(&p, &paint, FillRule::Winding, tr, None);
        }
    }
    // 4x4 box downsampling.
    let data = pm.data();
    let big_w = W * 4;
    let mut clean = vec![0f64; W * H];
    for v in 0..H {
        for u in 0..W {
            let mut s = 0u32;
            for dv in 0..4 {
                let row = (v * 4 + dv) * big_w;
                for du in 0..4 {
                    s += data[(row + u * 4 + du) * 4] as u32;
                }
            }
            clean[v * W + u] = s as f64 / 16.0;
        }
    }
    let (edges, vertices) = if solid.convex {
        convex_truth(solid, &uv, &visible)
    } else {
        raycast(solid, &cam, &uv, &mut clean);
        sampled_truth(solid, &cam, &uv)
    };
    let pixels = clean
        .iter()
        .map(|&x| (x + opts.noise_sigma * gauss(&mut rng)).round().clamp(0.0, 255.0) as u8)
        .collect();
    let mut bbox = [f64::MAX, f64::MAX, f64::MIN, f64::MIN];
    for p in &uv {
        bbox = [bbox[0].min(p[0]), bbox[1].min(p[1]), bbox[2].max(p[0]), bbox[3].max(p[1])];
    }
    Scene { pixels, edges, vertices, bbox, rotation, translation }
}

/// Matching statistics of detected segments against the true edges (as the OpenCV peer script does: angle
/// below 3 degrees, both end points within 2 px of the true line and overlapping the true edge).
#[derive(Default, Debug)]
pub struct MatchStats {
    /// Perpendicular distances of matched segments' end points to their true lines, pixels.
    pub dists: Vec<f64>,
    pub segments: usize,
    pub matched: usize,
    /// Per true edge: fraction of its length covered by matched segments.
    pub coverage: Vec<f64>,
    /// Matched segments per true edge, summed over edges.
    pub fragments: usize,
}

pub fn match_segments(segs: &[[f64; 4]], gt: &[[f64; 4]], stats: &mut MatchStats) {
    let mut cover: Vec<Vec<(f64, f64)>> = vec![Vec::new(); gt.len()];
    stats.segments += segs.len();
    for s in segs {
        let (p, q) = ([s[0], s[1]], [s[2], s[3]]);
        let d = [q[0] - p[0], q[1] - p[1]];
        let l = (d[0] * d[0] + d[1] * d[1]).sqrt();
        if l < 1e-6 {
            continue;
        }
        let mut best: Option<(usize, f64, f64, f64, f64, f64)> = None;
        for (gi, g) in gt.iter().enumerate() {
            let e = [g[2] - g[0], g[3] - g[1]];
            let ge = (e[0] * e[0] + e[1] * e[1]).sqrt();
            let c = ((d[0] * e[0] + d[1] * e[1]).abs() / (l * ge)).min(1.0);
            if c.acos().to_degrees() > 3.0 {
                continue;
            }
            let nrm = [-e[1] / ge, e[0] / ge];
            let dp = ((p[0] - g[0]) * nrm[0] + (p[1] - g[1]) * nrm[1]).abs();
            let dq = ((q[0] - g[0]) * nrm[0] + (q[1] - g[1]) * nrm[1]).abs();
            let tp = ((p[0] - g[0]) * e[0] + (p[1] - g[1]) * e[1]) / (ge * ge);
            let tq = ((q[0] - g[0]) * e[0] + (q[1] - g[1]) * e[1]) / (ge * ge);
            if dp.max(dq) > 2.0 || tp.max(tq) < 0.0 || tp.min(tq) > 1.0 {
                continue;
            }
            if best.is_none_or(|b| dp.max(dq) < b.1) {
                best = Some((gi, dp.max(dq), dp, dq, tp.min(tq), tp.max(tq)));
            }
        }
        if let Some(b) = best {
            stats.matched += 1;
            stats.dists.push(b.2);
            stats.dists.push(b.3);
            cover[b.0].push((b.4, b.5));
        }
    }
    for iv in &mut cover {
        stats.fragments += iv.len();
        iv.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut tot = 0.0;
        let mut cur: Option<(f64, f64)> = None;
        for &(s, e) in iv.iter() {
            match cur {
                Some((cs, ce)) if s <= ce => cur = Some((cs, ce.max(e))),
                Some((cs, ce)) => {
                    tot += ce.min(1.0) - cs.max(0.0);
                    cur = Some((s, e));
                }
                None => cur = Some((s, e)),
            }
        }
        if let Some((cs, ce)) = cur {
            tot += ce.min(1.0) - cs.max(0.0);
        }
        stats.coverage.push(tot);
    }
}

/// Median of a slice (sorted copy).
pub fn median(x: &[f64]) -> f64 {
    let mut v = x.to_vec();
    v.sort_by(|a, b| a.total_cmp(b));
    if v.is_empty() { f64::NAN } else { v[v.len() / 2] }
}

/// A percentile (0..100) of a slice.
pub fn percentile(x: &[f64], q: f64) -> f64 {
    let mut v = x.to_vec();
    v.sort_by(|a, b| a.total_cmp(b));
    if v.is_empty() { f64::NAN } else { v[((v.len() - 1) as f64 * q / 100.0).round() as usize] }
}

/// Visible edges (u0, v0, u1, v1) and visible vertices with their kind.
type Truth = (Vec<[f64; 4]>, Vec<([f64; 2], TrueKind)>);

/// Ground truth of a convex solid: the edges of the visible faces; vertex kinds from the face topology.
fn convex_truth(solid: &Solid, uv: &[[f64; 2]], visible: &[usize]) -> Truth {
    let mut edges_idx: Vec<(usize, usize)> = Vec::new();
    for &fi in visible {
        let f = &solid.faces[fi];
        for i in 0..f.len() {
            let (a, b) = (f[i], f[(i + 1) % f.len()]);
            let e = (a.min(b), a.max(b));
            if !edges_idx.contains(&e) {
                edges_idx.push(e);
            }
        }
    }
    let edges = edges_idx.iter().map(|&(a, b)| [uv[a][0], uv[a][1], uv[b][0], uv[b][1]]).collect();
    let mut vertices = Vec::new();
    for vi in 0..solid.vertices.len() {
        let deg = edges_idx.iter().filter(|&&(a, b)| a == vi || b == vi).count();
        let faces_vis = visible.iter().filter(|&&fi| solid.faces[fi].contains(&vi)).count();
        let faces_all = solid.faces.iter().filter(|f| f.contains(&vi)).count();
        let kind = match deg {
            0 | 1 => continue,
            2 => TrueKind::L,
            _ if faces_vis == faces_all => TrueKind::Fork,
            _ => TrueKind::Arrow,
        };
        vertices.push((uv[vi], kind));
    }
    (edges, vertices)
}

/// Gray level of a face of a non-convex solid, by the direction of its normal in the object frame: x faces
/// 235/215, y 170/150, z 115/100; parallel faces with the same normal (the two tops of an L-block) differ by 25,
/// so that an occluding contour between them shows.
fn face_gray(solid: &Solid, f: usize) -> f64 {
    let class = |f: usize| {
        let n = newell(&solid.vertices, &solid.faces[f]);
        let k = (0..3).max_by(|&i, &j| n[i].abs().total_cmp(&n[j].abs())).unwrap_or(0);
        (k, n[k] < 0.0)
    };
    let (k, neg) = class(f);
    let rank = (0..f).filter(|&g| class(g) == (k, neg)).count();
    const G: [[f64; 2]; 3] = [[235.0, 215.0], [170.0, 150.0], [115.0, 100.0]];
    G[k][neg as usize] + 25.0 * (rank % 2) as f64
}

/// Nearest face hit by the ray through camera point direction `r` (camera frame), with its depth parameter.
pub fn first_hit(solid: &Solid, cam: &[[f64; 3]], r: [f64; 3], skip: &[usize]) -> Option<(usize, f64)> {
    let mut best: Option<(usize, f64)> = None;
    for (fi, f) in solid.faces.iter().enumerate() {
        if skip.contains(&fi) {
            continue;
        }
        let n = newell(cam, f);
        let den = dot(n, r);
        if den.abs() < 1e-12 {
            continue;
        }
        let t = dot(n, cam[f[0]]) / den;
        if t <= 0.0 || best.is_some_and(|b| b.1 <= t) {
            continue;
        }
        let x = [r[0] * t, r[1] * t, r[2] * t];
        // Point in polygon: drop the dominant axis of the normal, crossing number.
        let k = (0..3).max_by(|&i, &j| n[i].abs().total_cmp(&n[j].abs())).unwrap_or(2);
        let (i0, i1) = ((k + 1) % 3, (k + 2) % 3);
        let mut inside = false;
        for e in 0..f.len() {
            let (p, q) = (cam[f[e]], cam[f[(e + 1) % f.len()]]);
            if (p[i1] > x[i1]) != (q[i1] > x[i1]) {
                let xc = p[i0] + (x[i1] - p[i1]) / (q[i1] - p[i1]) * (q[i0] - p[i0]);
                if x[i0] < xc {
                    inside = !inside;
                }
            }
        }
        if inside {
            best = Some((fi, t));
        }
    }
    best
}

fn ray(u: f64, v: f64) -> [f64; 3] {
    let (cx, cy) = ((W as f64 - 1.0) / 2.0, (H as f64 - 1.0) / 2.0);
    [(u - cx) / F, (v - cy) / F, 1.0]
}

/// Composites a non-convex solid over `img` by ray casting 4x4 samples per pixel over its bounding box.
fn raycast(solid: &Solid, cam: &[[f64; 3]], uv: &[[f64; 2]], img: &mut [f64]) {
    let (mut u0, mut v0, mut u1, mut v1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for p in uv {
        (u0, v0, u1, v1) = (u0.min(p[0]), v0.min(p[1]), u1.max(p[0]), v1.max(p[1]));
    }
    let grays: Vec<f64> = (0..solid.faces.len()).map(|f| face_gray(solid, f)).collect();
    for v in (v0.floor() as usize).saturating_sub(1)..=((v1.ceil() as usize) + 1).min(H - 1) {
        for u in (u0.floor() as usize).saturating_sub(1)..=((u1.ceil() as usize) + 1).min(W - 1) {
            let (mut sum, mut hits) = (0.0, 0);
            for sv in 0..4 {
                for su in 0..4 {
                    let (x, y) = (u as f64 - 0.375 + 0.25 * su as f64, v as f64 - 0.375 + 0.25 * sv as f64);
                    if let Some((f, _)) = first_hit(solid, cam, ray(x, y), &[]) {
                        sum += grays[f];
                        hits += 1;
                    }
                }
            }
            let i = v * W + u;
            img[i] = sum / 16.0 + img[i] * (16 - hits) as f64 / 16.0;
        }
    }
}

/// Ground truth of a non-convex solid by sampling: the visible runs of each edge (an edge shows when one of its
/// faces is front-facing and its two faces differ in gray or one is back-facing, and nothing lies in front of it),
/// and the visible vertices with their kind from the rays of the visible edges leaving them.
fn sampled_truth(solid: &Solid, cam: &[[f64; 3]], uv: &[[f64; 2]]) -> Truth {
    let mut pairs: Vec<(usize, usize, Vec<usize>)> = Vec::new();
    for (fi, f) in solid.faces.iter().enumerate() {
        for i in 0..f.len() {
            let (a, b) = (f[i].min(f[(i + 1) % f.len()]), f[i].max(f[(i + 1) % f.len()]));
            match pairs.iter_mut().find(|p| p.0 == a && p.1 == b) {
                Some(p) => p.2.push(fi),
                None => pairs.push((a, b, vec![fi])),
            }
        }
    }
    let front = |fi: usize| dot(newell(cam, &solid.faces[fi]), cam[solid.faces[fi][0]]) < 0.0;
    let mut edges = Vec::new();
    // Per vertex: directions of visible edges leaving it.
    let mut rays: Vec<Vec<[f64; 2]>> = vec![Vec::new(); solid.vertices.len()];
    for (a, b, fs) in &pairs {
        let shows = fs.iter().any(|&f| front(f))
            && (fs.len() < 2
                || !(front(fs[0]) && front(fs[1]))
                || face_gray(solid, fs[0]) != face_gray(solid, fs[1]));
        if !shows {
            continue;
        }
        let (pa, pb) = (uv[*a], uv[*b]);
        let len = (pb[0] - pa[0]).hypot(pb[1] - pa[1]);
        let n = (len * 4.0).ceil() as usize;
        let visible_at = |t: f64| {
            let x = [
                cam[*a][0] + t * (cam[*b][0] - cam[*a][0]),
                cam[*a][1] + t * (cam[*b][1] - cam[*a][1]),
                cam[*a][2] + t * (cam[*b][2] - cam[*a][2]),
            ];
            let r = [x[0] / x[2], x[1] / x[2], 1.0];
            match first_hit(solid, cam, r, fs) {
                Some((_, t_hit)) => t_hit >= x[2] * (1.0 - 1e-9),
                None => true,
            }
        };
        let mut run: Option<f64> = None;
        for k in 0..=n {
            let t = k as f64 / n as f64;
            let vis = visible_at(t.clamp(1e-6, 1.0 - 1e-6));
            match (vis, run) {
                (true, None) => run = Some(t),
                (false, Some(t0)) | (true, Some(t0)) if !vis || k == n => {
                    let t1 = if vis { t } else { (k - 1) as f64 / n as f64 };
                    if (t1 - t0) * len > 2.0 {
                        // The image of the 3-D point at parameter t (perspective: not linear in t).
                        let p = |t: f64| {
                            let x: Vec<f64> =
                                (0..3).map(|i| cam[*a][i] + t * (cam[*b][i] - cam[*a][i])).collect();
                            let (cx, cy) = ((W as f64 - 1.0) / 2.0, (H as f64 - 1.0) / 2.0);
                            [F * x[0] / x[2] + cx, F * x[1] / x[2] + cy]
                        };
                        let (p0, p1) = (p(t0), p(t1));
                        edges.push([p0[0], p0[1], p1[0], p1[1]]);
                        if t0 == 0.0 {
                            rays[*a].push([pb[0] - pa[0], pb[1] - pa[1]]);
                        }
                        if t1 == 1.0 {
                            rays[*b].push([pa[0] - pb[0], pa[1] - pb[1]]);
                        }
                    }
                    run = None;
                }
                _ => {}
            }
        }
    }
    let mut vertices = Vec::new();
    for (vi, rs) in rays.iter().enumerate() {
        let kind = match rs.len() {
            2 => TrueKind::L,
            3 => {
                let mut ang: Vec<f64> = rs.iter().map(|r| r[1].atan2(r[0])).collect();
                ang.sort_by(|x, y| x.total_cmp(y));
                let gaps = [ang[1] - ang[0], ang[2] - ang[1], std::f64::consts::TAU - (ang[2] - ang[0])];
                if gaps.iter().any(|&g| g > std::f64::consts::PI) { TrueKind::Arrow } else { TrueKind::Fork }
            }
            _ => continue,
        };
        vertices.push((uv[vi], kind));
    }
    (edges, vertices)
}

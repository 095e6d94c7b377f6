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
    Solid { vertices, faces }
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
    let s = Solid { vertices, faces };
    fix_orientation(s)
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
    let (uv, cam, visible) = loop {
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
            let (a, b, c) = (cam[f[0]], cam[f[1]], cam[f[2]]);
            let nrm = cross(sub(b, a), sub(c, a));
            let cosang = -dot(nrm, a) / (dot(nrm, nrm).sqrt() * dot(a, a).sqrt());
            if cosang.abs() < 0.15 {
                ok = false;
            }
            if cosang > 0.0 {
                visible.push(fi);
            }
        }
        if ok {
            break (uv, cam, visible);
        }
    };
    let _ = cam;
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
    // 4x4 box downsampling, noise, rounding.
    let data = pm.data();
    let big_w = W * 4;
    let mut pixels = vec![0u8; W * H];
    for v in 0..H {
        for u in 0..W {
            let mut s = 0u32;
            for dv in 0..4 {
                let row = (v * 4 + dv) * big_w;
                for du in 0..4 {
                    s += data[(row + u * 4 + du) * 4] as u32;
                }
            }
            let x = s as f64 / 16.0 + opts.noise_sigma * gauss(&mut rng);
            pixels[v * W + u] = x.round().clamp(0.0, 255.0) as u8;
        }
    }
    // Ground truth: edges of visible faces, and visible vertices with their kind.
    let mut edges_idx: Vec<(usize, usize)> = Vec::new();
    for &fi in &visible {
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
    let mut bbox = [f64::MAX, f64::MAX, f64::MIN, f64::MIN];
    for p in &uv {
        bbox = [bbox[0].min(p[0]), bbox[1].min(p[1]), bbox[2].max(p[0]), bbox[3].max(p[1])];
    }
    Scene { pixels, edges, vertices, bbox }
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

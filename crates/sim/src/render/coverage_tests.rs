//! The edge pixels' coverage against independent references: exact areas of hand-placed polygons, a
//! point-sampled renderer (64 x 64 samples per pixel, ray casting), and area invariants by proptest.

use super::*;
use geometry::{Intrinsics, Pose};
use nalgebra::{Translation3, UnitQuaternion};
use proptest::prelude::*;

/// The float frame (before noise and rounding) of a gray scene.
fn float_frame(scene: &Scene) -> Vec<f32> {
    let mut r = Renderer::new();
    r.draw::<1>(scene, &RenderOptions::default()).unwrap();
    r.color.clone()
}

/// A one-face mesh of gray `g` (ambient light only), its vertices ordered to face the camera at the origin.
fn flat_face(mut verts: Vec<Point3>, g: f32) -> Mesh {
    let n = polygon_normal(&verts);
    if n.dot(&(Point3::origin() - verts[0])) < 0.0 {
        verts.reverse();
    }
    Mesh { world_T_mesh: Pose::identity(), faces: vec![verts], albedo: [g / 100.0; 3] }
}

/// A camera at the origin looking along +z, f = 100 px, lit by ambient light 100 only (a face's gray is
/// 100 x its albedo).
fn flat_scene(w: u32, h: u32, cx: f64, cy: f64, bg: f32) -> Scene {
    let mut k = Intrinsics::centred(100.0, w, h);
    k.cx = cx;
    k.cy = cy;
    let mut s = Scene::empty(k, Pose::identity(), bg);
    s.light = Light { direction: Vec3::z(), intensity: 0.0, ambient: 100.0 };
    s
}

/// A rectangle `[u0, u1] x [v0, v1]` (pixels) of the camera of [`flat_scene`] at depth `z`.
fn rect(k: &Intrinsics, (u0, u1): (f64, f64), (v0, v1): (f64, f64), z: f64) -> Vec<Point3> {
    let p = |u: f64, v: f64| Point3::new((u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z, z);
    vec![p(u0, v0), p(u1, v0), p(u1, v1), p(u0, v1)]
}

#[test]
fn a_crease_pixel_holds_each_faces_area_and_no_background() {
    let mut s = flat_scene(40, 30, 20.0, 15.0, 200.0);
    let k = s.intrinsics;
    // Faces 150 and 60 meet at u = 20.3: pixel 20 spans 19.5..20.5, 0.8 of it the first face.
    s.meshes.push(flat_face(rect(&k, (10.0, 20.3), (5.0, 25.0), 1.0), 150.0));
    s.meshes.push(flat_face(rect(&k, (20.3, 30.0), (5.0, 25.0), 1.5), 60.0));
    let f = float_frame(&s);
    let at = |u: usize, v: usize| f[v * 40 + u];
    assert!((at(20, 15) - (0.8 * 150.0 + 0.2 * 60.0)).abs() < 1e-3, "crease {}", at(20, 15));
    assert!((at(19, 15) - 150.0).abs() < 1e-3 && (at(21, 15) - 60.0).abs() < 1e-3);
    // The silhouette at u = 10 (pixel boundary 9.5..10.5: half covered) and the top edge at v = 5.
    assert!((at(10, 15) - (0.5 * 150.0 + 0.5 * 200.0)).abs() < 1e-3);
    assert!((at(15, 5) - (0.5 * 150.0 + 0.5 * 200.0)).abs() < 1e-3);
}

#[test]
fn a_t_junction_pixel_holds_the_visible_areas() {
    let mut s = flat_scene(40, 30, 20.0, 15.0, 200.0);
    let k = s.intrinsics;
    s.meshes.push(flat_face(rect(&k, (10.0, 20.3), (5.0, 25.0), 2.0), 150.0));
    s.meshes.push(flat_face(rect(&k, (20.3, 30.0), (5.0, 25.0), 2.0), 60.0));
    // In front: a face whose bottom edge v = 15.25 crosses the crease; pixel (20, 15) spans v 14.5..15.5.
    s.meshes.push(flat_face(rect(&k, (12.0, 28.0), (8.0, 15.25), 1.0), 100.0));
    let f = float_frame(&s);
    let want = 0.75 * 100.0 + 0.25 * (0.8 * 150.0 + 0.2 * 60.0);
    assert!((f[15 * 40 + 20] - want).abs() < 1e-3, "T-junction {} want {want}", f[15 * 40 + 20]);
    // The occluder's corner at (12, 8) over the back face: a quarter of pixel (12, 8) is the occluder.
    assert!((f[8 * 40 + 12] - (0.25 * 100.0 + 0.75 * 150.0)).abs() < 1e-3);
}

#[test]
fn a_contact_edge_pixel_holds_the_upright_face_and_the_nearer_floor() {
    // A floor y = 0.1 m from z = 0.5 to 3 m and an upright face at z = 1 m standing on it: the contact edge
    // is at v = cy + 10 = 25.3; pixel 25 spans 24.5..25.5, 0.8 of it the upright face, the rest the floor
    // nearer than the face.
    let mut s = flat_scene(40, 40, 20.0, 15.3, 200.0);
    let floor = vec![
        Point3::new(-1.0, 0.1, 0.5),
        Point3::new(1.0, 0.1, 0.5),
        Point3::new(1.0, 0.1, 3.0),
        Point3::new(-1.0, 0.1, 3.0),
    ];
    s.meshes.push(flat_face(floor, 50.0));
    let k = s.intrinsics;
    s.meshes.push(flat_face(rect(&k, (10.0, 30.0), (5.3, 25.3), 1.0), 150.0));
    let f = float_frame(&s);
    assert!((f[25 * 40 + 20] - (0.8 * 150.0 + 0.2 * 50.0)).abs() < 1e-3, "contact {}", f[25 * 40 + 20]);
    assert!((f[26 * 40 + 20] - 50.0).abs() < 1e-3 && (f[24 * 40 + 20] - 150.0).abs() < 1e-3);
}

/// Point-sampled reference: at each of `ss x ss` sample points of a pixel the ray is cast against every
/// front face of `scene` and the nearest hit's Lambertian gray taken (the background where none).
struct Sampler<'a> {
    scene: &'a Scene,
    faces: Vec<(Vec<Point3>, Vec3, f32)>,
}

impl<'a> Sampler<'a> {
    fn new(scene: &'a Scene) -> Self {
        let cam = &scene.camera_T_world;
        let light = scene.light.direction.normalize();
        let mut faces = Vec::new();
        for m in &scene.meshes {
            for f in &m.faces {
                let n_world = m.world_T_mesh.rotation * polygon_normal(f);
                let verts: Vec<Point3> = f.iter().map(|p| cam * (m.world_T_mesh * p)).collect();
                let n = cam.rotation * n_world;
                if n.dot(&(Point3::origin() - verts[0])) <= 0.0 {
                    continue;
                }
                let lambert =
                    scene.light.ambient + scene.light.intensity * n_world.dot(&light).max(0.0) as f32;
                let c = m.albedo.map(|a| a * lambert);
                faces.push((verts, n, 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]));
            }
        }
        Self { scene, faces }
    }

    /// The gray seen along the ray through image point `(u, v)`.
    fn sample(&self, u: f64, v: f64) -> f32 {
        let k = &self.scene.intrinsics;
        let (x, y) = k.normalize(&geometry::Point2::new(u, v));
        let ray = Vec3::new(x, y, 1.0);
        let mut best = (f64::MAX, self.scene.background[0]);
        for (verts, n, g) in &self.faces {
            let t = n.dot(&verts[0].coords) / n.dot(&ray);
            if !(t > 0.0 && t < best.0) {
                continue;
            }
            let hit = ray * t;
            let m = verts.len();
            let inside = (0..m).all(|i| {
                let (a, b) = (verts[i].coords, verts[(i + 1) % m].coords);
                (b - a).cross(&(hit - a)).dot(n) >= 0.0
            });
            if inside {
                best = (t, *g);
            }
        }
        best.1
    }

    fn pixel(&self, u: usize, v: usize, ss: usize) -> f32 {
        let mut sum = 0.0f64;
        for j in 0..ss {
            for i in 0..ss {
                let du = (i as f64 + 0.5) / ss as f64 - 0.5;
                let dv = (j as f64 + 0.5) / ss as f64 - 0.5;
                sum += f64::from(self.sample(u as f64 + du, v as f64 + dv));
            }
        }
        (sum / (ss * ss) as f64) as f32
    }
}

/// A cuboid on a table with a second one partly in front of it (creases, silhouettes, contact edges,
/// T-junctions), 120 x 90 px.
fn two_boxes_on_a_table() -> Scene {
    let k = Intrinsics::centred(220.0, 120, 90);
    let cam = look_at(&Point3::new(0.25, -0.45, 0.42), &Point3::new(0.0, 0.0, 0.03), &Vec3::z());
    let mut s = Scene::empty(k, cam.inverse(), 30.0);
    let place = |x: f64, y: f64, yaw: f64, h: f64| {
        Pose::from_parts(Translation3::new(x, y, h / 2.0), UnitQuaternion::from_euler_angles(0.0, 0.0, yaw))
    };
    s.meshes.push(Mesh::cuboid(place(0.0, 0.0, 0.0, -0.02), Vec3::new(0.5, 0.5, 0.02), [0.45; 3]));
    s.meshes.push(Mesh::cuboid(place(0.0, 0.0, 0.4, 0.06), Vec3::new(0.08, 0.05, 0.06), [0.9, 0.7, 0.5]));
    s.meshes.push(Mesh::cuboid(place(0.04, -0.08, -0.3, 0.04), Vec3::new(0.05, 0.04, 0.04), [0.3, 0.5, 0.8]));
    s
}

#[test]
fn edge_pixels_match_a_point_sampled_reference() {
    let s = two_boxes_on_a_table();
    let f = float_frame(&s);
    let refr = Sampler::new(&s);
    let (w, h) = (120usize, 90usize);
    let (mut n_edge, mut sum_err, mut max_err) = (0usize, 0.0f64, 0.0f64);
    for v in 0..h {
        for u in 0..w {
            // A pixel whose corners and centre see the gray the renderer gives it is taken as inside a
            // face; every other one is compared with the full reference.
            let probe: Vec<f32> = [(-0.5, -0.5), (0.5, -0.5), (-0.5, 0.5), (0.5, 0.5), (0.0, 0.0)]
                .iter()
                .map(|(du, dv)| refr.sample(u as f64 + du, v as f64 + dv))
                .collect();
            let got = f[v * w + u];
            if probe.iter().all(|&g| (g - got).abs() < 1e-3) {
                continue;
            }
            let want = refr.pixel(u, v, 64);
            let err = f64::from(got - want);
            n_edge += 1;
            sum_err += err;
            max_err = max_err.max(err.abs());
        }
    }
    let mean = sum_err / n_edge as f64;
    // 64 x 64 point samples place a straight edge within about 1/64 of the pixel area; their errors average
    // out over the edge pixels (measured: largest 0.13, mean 1e-4 gray levels).
    assert!(n_edge > 300, "{n_edge} edge pixels");
    assert!(max_err < 0.5, "largest edge-pixel error {max_err:.3} gray levels");
    eprintln!("{n_edge} edge pixels: largest error {max_err:.3}, mean {mean:.4} gray levels");
    assert!(mean.abs() < 0.05, "mean edge-pixel error {mean:.4} over {n_edge}");
}

/// A convex polygon: `n` points on an ellipse with random phase, in a plane tilted by `(rx, ry)` at depth `z`.
fn random_polygon(
    n: usize,
    c: (f64, f64),
    r: (f64, f64),
    phase: f64,
    tilt: (f64, f64),
    z: f64,
) -> Vec<Point3> {
    let rot = UnitQuaternion::from_euler_angles(tilt.0, tilt.1, 0.0);
    (0..n)
        .map(|i| {
            let t = phase + std::f64::consts::TAU * i as f64 / n as f64;
            let p = rot * Vec3::new(r.0 * t.cos(), r.1 * t.sin(), 0.0);
            Point3::new(c.0 + p.x, c.1 + p.y, z + p.z)
        })
        .collect()
}

/// The area of the image of a polygon (camera frame), pixels², by the shoelace formula.
fn image_area(k: &Intrinsics, poly: &[Point3]) -> f64 {
    let px: Vec<(f64, f64)> =
        poly.iter().map(|p| (k.fx * p.x / p.z + k.cx, k.fy * p.y / p.z + k.cy)).collect();
    let m = px.len();
    0.5 * (0..m).map(|i| px[i].0 * px[(i + 1) % m].1 - px[(i + 1) % m].0 * px[i].1).sum::<f64>().abs()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// Over the background, the frame's total light is the polygon's image area times its contrast, and a
    /// polygon cut along a chord into two renders as the whole (no seam, no background in the cut).
    #[test]
    fn coverage_sums_to_the_image_area_and_a_cut_leaves_no_seam(
        n in 3usize..8, cx in -0.03f64..0.03, cy in -0.03f64..0.03, rx in 0.01f64..0.05, ry in 0.01f64..0.05,
        phase in 0.0f64..6.3, tx in -0.6f64..0.6, ty in -0.6f64..0.6, z in 1.0f64..1.5, cut in 1usize..3,
    ) {
        let mut s = flat_scene(64, 64, 31.7, 32.2, 40.0);
        s.intrinsics.fx = 300.0;
        s.intrinsics.fy = 300.0;
        let k = s.intrinsics;
        let poly = random_polygon(n, (cx, cy), (rx, ry), phase, (tx, ty), z);
        let area = image_area(&k, &poly);
        s.meshes.push(flat_face(poly.clone(), 170.0));
        let whole = float_frame(&s);
        let light: f64 = whole.iter().map(|&g| f64::from(g) - 40.0).sum();
        prop_assert!((light - 130.0 * area).abs() < 1e-3 * 130.0 * area.max(1.0), "{light} vs {}", 130.0 * area);
        // Cut between vertex 0 and vertex `cut + 1` (both parts convex).
        let j = (cut + 1).min(n - 1);
        if j >= 2 {
            s.meshes.clear();
            s.meshes.push(flat_face(poly[..=j].to_vec(), 170.0));
            let mut rest = poly[j..].to_vec();
            rest.push(poly[0]);
            if rest.len() >= 3 {
                s.meshes.push(flat_face(rest, 170.0));
                let cutf = float_frame(&s);
                let worst = whole.iter().zip(&cutf).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
                prop_assert!(worst < 1e-3, "a cut changes a pixel by {worst}");
            }
        }
    }

    /// A polygon in front of a larger one in front of the background: the total light is each one's
    /// visible area times its gray (the front one's whole area, the back one's area less the front's).
    #[test]
    fn occlusion_gives_the_back_face_only_its_visible_area(
        n in 3usize..7, cx in -0.02f64..0.02, cy in -0.02f64..0.02, r in 0.01f64..0.025, phase in 0.0f64..6.3,
        tx in -0.5f64..0.5, ty in -0.5f64..0.5,
    ) {
        let mut s = flat_scene(64, 64, 32.4, 31.9, 40.0);
        s.intrinsics.fx = 300.0;
        s.intrinsics.fy = 300.0;
        let k = s.intrinsics;
        let back = random_polygon(8, (0.0, 0.0), (0.09, 0.09), 0.1, (0.1, -0.2), 1.2);
        let front = random_polygon(n, (cx, cy), (r, r), phase, (tx, ty), 0.9);
        let (ab, af) = (image_area(&k, &back), image_area(&k, &front));
        s.meshes.push(flat_face(back, 100.0));
        s.meshes.push(flat_face(front, 220.0));
        let f = float_frame(&s);
        let light: f64 = f.iter().map(|&g| f64::from(g) - 40.0).sum();
        let want = 180.0 * af + 60.0 * (ab - af);
        prop_assert!((light - want).abs() < 1e-3 * want, "{light} vs {want}");
    }
}

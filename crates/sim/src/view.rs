//! The scene the scenario's true camera sees: the table, the object, the gripper (palm, fingers, a plate
//! carrying the marks, posts under raised marks) and its 4 white marks, built from a [`World`] for
//! [`crate::render`]; and an optional occluder in front of one mark.
//!
//! [`View`] keeps the scene between frames and only moves the gripper's parts (no allocation per frame).

use crate::render::{Disk, Light, Mesh, Scene};
use crate::world::{SimError, World};
use geometry::{Point3, Pose, Vec3};
use nalgebra::{Translation3, UnitQuaternion};

/// Gray level of the rendered marks.
pub const MARK_INTENSITY: f32 = 220.0;

/// Albedo of the gripper's parts.
const BODY_ALBEDO: [f32; 3] = [0.26, 0.26, 0.28];

/// Thickness of the plate that carries the marks behind the palm (m).
const PLATE_M: f64 = 0.004;

/// Margin of the cap under a raised mark beyond the disk (m): about 4.5 px at 0.55 m with f = 800, the
/// background band of the marks' centroids (up to 4.2 px beyond the disk's edge).
const CAP_MARGIN_M: f64 = 0.003;

/// Thickness of that cap (m).
const CAP_M: f64 = 0.001;

/// The scene seen by the scenario's true camera with the gripper at `base_T_gripper` (W).
pub fn scene(world: &World, base_T_gripper: &Pose) -> Scene {
    let mut v = View::new(world);
    v.set_gripper(base_T_gripper);
    v.scene
}

/// The gripper's pose (W) at the scenario's start, the first frame of a run.
pub fn start_pose(world: &World) -> Result<Pose, SimError> {
    let q_pre = world.pregrasp_joints()?;
    Ok(world.true_arm.forward(&world.start(&q_pre)?))
}

/// The object's mesh in W: its polyhedron's faces, each as one polygon when it is convex (no seams), as
/// its triangles otherwise (the renderer draws convex polygons), counter-clockwise seen from outside.
fn object_mesh(world: &World) -> Mesh {
    let poly = &world.object;
    let mut faces = Vec::with_capacity(poly.faces().len());
    for i in 0..poly.faces().len() {
        let n = poly.face_normal(i);
        let mut pts = poly.face_points(i);
        if crate::render::polygon_normal(&pts).dot(&n) < 0.0 {
            pts.reverse();
        }
        let m = pts.len();
        let convex = (0..m).all(|k| {
            let (a, b, c) = (pts[k], pts[(k + 1) % m], pts[(k + 2) % m]);
            (b - a).cross(&(c - b)).dot(&n) >= -1e-12
        });
        if convex {
            faces.push(pts);
        } else {
            let v = poly.vertices();
            for (t, _) in poly.triangles().iter().zip(poly.triangle_faces()).filter(|(_, f)| **f == i) {
                faces.push(t.iter().map(|&k| v[k]).collect());
            }
        }
    }
    Mesh { world_T_mesh: world.base_T_object, faces, albedo: [0.85, 0.75, 0.6] }
}

/// A box of full sizes `size` centred at `centre` (G), with its vertices baked into G.
fn part(centre: Vec3, size: Vec3) -> Mesh {
    let mut m = Mesh::cuboid(Pose::from(Translation3::from(centre)), size, BODY_ALBEDO);
    for f in &mut m.faces {
        for p in f.iter_mut() {
            *p += centre;
        }
    }
    m.world_T_mesh = Pose::identity();
    m
}

/// The gripper's parts in G: palm, two open fingers, the mark plate and posts under raised marks.
fn gripper_parts(world: &World) -> Vec<Mesh> {
    let g = &world.scenario.gripper;
    let [ft, fw, fl] = g.finger_m;
    let zc = g.fingertip_m - fl / 2.0;
    let mut parts = Vec::new();
    for side in [1.0, -1.0] {
        parts.push(part(Vec3::new(0.0, side * (g.opening_m / 2.0 + ft / 2.0), zc), Vec3::new(fw, ft, fl)));
    }
    let [px, py, pz] = g.palm_m;
    let palm_back = g.fingertip_m - fl - pz;
    parts.push(part(Vec3::new(0.0, 0.0, palm_back + pz / 2.0), Vec3::new(px, py, pz)));
    // A plate flush with the palm's back face, under the marks' footprint (marks may sit beyond the palm's
    // edge), on the fingers' side of that face; posts carry the marks further back.
    let marks = &world.marks;
    let behind: Vec<&Point3> = marks.iter().filter(|b| b.z <= palm_back + 1e-4).collect();
    if behind.is_empty() {
        return parts;
    }
    let r = world.scenario.camera.mark_radius_m;
    let (mut lo, mut hi) = (Vec3::new(-px / 2.0, -py / 2.0, 0.0), Vec3::new(px / 2.0, py / 2.0, 0.0));
    for b in &behind {
        lo = lo.inf(&Vec3::new(b.x - 3.0 * r, b.y - 3.0 * r, 0.0));
        hi = hi.sup(&Vec3::new(b.x + 3.0 * r, b.y + 3.0 * r, 0.0));
    }
    let c = (lo + hi) / 2.0;
    parts.push(part(
        Vec3::new(c.x, c.y, palm_back + PLATE_M / 2.0),
        Vec3::new(hi.x - lo.x, hi.y - lo.y, PLATE_M),
    ));
    for b in behind {
        // From the back face to just under the disk.
        let len = palm_back - b.z - 1e-3;
        if len > 1e-3 {
            let s = (0.8 * r).max(0.002);
            parts.push(part(Vec3::new(b.x, b.y, b.z + 1e-3 + len / 2.0), Vec3::new(s, s, len)));
            // A thin cap right behind the disk, CAP_MARGIN_M beyond it on every side: the disk's surroundings
            // are the cap's face (shaded as the plate, whose normal it shares) for the few pixels that the
            // marks' centroids read around a disk, wherever the plate's edge or the scene behind lies by
            // parallax. Small, so that it hides no other mark (a cap 3 radii beyond the disk did).
            let cap = 2.0 * (r + CAP_MARGIN_M);
            let t = CAP_M.min(len / 2.0);
            parts.push(part(Vec3::new(b.x, b.y, b.z + 1e-3 + t / 2.0), Vec3::new(cap, cap, t)));
        }
    }
    parts
}

/// A scene kept between frames: the static part (table, object) and the gripper, moved by
/// [`View::set_gripper`]; optionally a dark square in front of one mark ([`View::set_occluder`]).
#[derive(Debug, Clone)]
pub struct View {
    /// The scene (meshes: static ones, then the gripper's parts, then the occluder when on).
    pub scene: Scene,
    /// The marks `B_j` in G (m).
    marks: [Point3; 4],
    /// Index of the first gripper mesh.
    first_part: usize,
    /// Number of gripper meshes.
    parts: usize,
    /// Mark radius (m).
    radius: f64,
    /// The occluder (one face in its own frame, normal +z), drawn when `occluding` is set.
    occluder: Mesh,
    occluding: bool,
}

impl View {
    /// The view of a world, gripper at the origin until [`View::set_gripper`] is called.
    pub fn new(world: &World) -> Self {
        let mut s = Scene::empty(world.k_true, world.camera_T_base, 30.0);
        s.light = Light { direction: Vec3::new(0.3, -0.2, 1.0), intensity: 150.0, ambient: 55.0 };
        let table = {
            let o = world.base_T_object.translation.vector;
            Pose::translation(o.x, o.y, -0.01)
        };
        s.meshes.push(Mesh::cuboid(table, Vec3::new(1.2, 1.0, 0.02), [0.55, 0.45, 0.35]));
        s.meshes.push(object_mesh(world));
        let first_part = s.meshes.len();
        let parts = gripper_parts(world);
        let n = parts.len();
        s.meshes.extend(parts);
        let radius = world.scenario.camera.mark_radius_m;
        for b in &world.marks {
            s.disks.push(Disk { centre: *b, normal: -Vec3::z(), radius, intensity: MARK_INTENSITY });
        }
        let h = 1.6 * radius;
        let face = vec![
            Point3::new(-h, -h, 0.0),
            Point3::new(h, -h, 0.0),
            Point3::new(h, h, 0.0),
            Point3::new(-h, h, 0.0),
        ];
        let occluder = Mesh { world_T_mesh: Pose::identity(), faces: vec![face], albedo: [0.12, 0.12, 0.12] };
        Self { scene: s, marks: world.marks, first_part, parts: n, radius, occluder, occluding: false }
    }

    /// Moves the gripper (and its marks) to `base_T_gripper` (W).
    pub fn set_gripper(&mut self, base_T_gripper: &Pose) {
        for m in &mut self.scene.meshes[self.first_part..self.first_part + self.parts] {
            m.world_T_mesh = *base_T_gripper;
        }
        let normal = base_T_gripper.rotation * -Vec3::z();
        for (d, b) in self.scene.disks.iter_mut().zip(&self.marks) {
            d.centre = base_T_gripper * b;
            d.normal = normal;
        }
    }

    /// Hides mark `j` (0-based) behind a dark square 3 cm in front of it towards the camera (call after
    /// [`View::set_gripper`]), or removes the occluder (`None`).
    pub fn set_occluder(&mut self, mark: Option<usize>) {
        if self.occluding {
            self.scene.meshes.pop();
            self.occluding = false;
        }
        let Some(j) = mark.filter(|&j| j < 4) else { return };
        let centre = self.scene.disks[j].centre;
        let eye = self.scene.camera_T_world.inverse_transform_point(&Point3::origin());
        let towards = (eye - centre).normalize();
        let at = centre + towards * 0.03;
        let q =
            UnitQuaternion::rotation_between(&Vec3::z(), &towards).unwrap_or_else(UnitQuaternion::identity);
        let mut m = self.occluder.clone();
        m.world_T_mesh = Pose::from_parts(Translation3::from(at.coords), q);
        self.scene.meshes.push(m);
        self.occluding = true;
    }

    /// Mark radius (m).
    pub fn mark_radius(&self) -> f64 {
        self.radius
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::{RenderOptions, Renderer, disk_image_centre};
    use crate::scenario::Scenario;

    #[test]
    fn the_marks_are_white_where_the_true_camera_projects_them_and_the_occluder_hides_one() {
        let world = World::new(&Scenario::default()).unwrap();
        let g = start_pose(&world).unwrap();
        let mut v = View::new(&world);
        v.set_gripper(&g);
        let s = world.true_image(&g).unwrap();
        let mut r = Renderer::new();
        let img = r.render_gray(&v.scene, &RenderOptions::default()).unwrap();
        let cam = &v.scene.camera_T_world;
        for (j, d) in v.scene.disks.iter().enumerate() {
            let c = disk_image_centre(&world.k_true, &(cam * d.centre), &(cam.rotation * d.normal), d.radius)
                .unwrap();
            // The disk's image centre is within a few hundredths of a pixel of the projected centre.
            assert!((c - s[j]).norm() < 0.1, "mark {j}: {c} vs {}", s[j]);
            let px = img.get(s[j].x.round() as usize, s[j].y.round() as usize);
            assert!(px > 200, "mark {j}: {px}");
        }
        v.set_occluder(Some(1));
        let img = r.render_gray(&v.scene, &RenderOptions::default()).unwrap();
        for (j, p) in s.iter().enumerate() {
            let px = img.get(p.x.round() as usize, p.y.round() as usize);
            if j == 1 {
                assert!(px < 60, "hidden mark: {px}");
            } else {
                assert!(px > 200, "mark {j}: {px}");
            }
        }
        v.set_occluder(None);
        assert_eq!(v.scene.meshes.len(), v.first_part + v.parts);
    }

    #[test]
    fn the_scene_function_and_the_moved_view_agree() {
        let world = World::new(&Scenario::default()).unwrap();
        let g = start_pose(&world).unwrap();
        let mut v = View::new(&world);
        v.set_gripper(&Pose::translation(0.3, 0.0, 0.5));
        v.set_gripper(&g);
        assert_eq!(scene(&world, &g), v.scene);
    }
}

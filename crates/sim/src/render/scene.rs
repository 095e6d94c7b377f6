//! What the renderer draws: the camera, meshes of convex polygons, disk marks, light; rendering options; and
//! a built-in default scene (table, object, clutter, gripper with 4 marks).

use super::RenderError;
use geometry::{Intrinsics, Point3, Pose, Vec3};
use nalgebra::{Translation3, UnitQuaternion};

/// A rigid mesh: convex planar polygons in the mesh frame, vertices counter-clockwise seen from outside.
#[derive(Debug, Clone, PartialEq)]
pub struct Mesh {
    /// Pose of the mesh frame in the world frame.
    pub world_T_mesh: Pose,
    /// Convex planar faces (mesh frame, metres), each with at least 3 vertices.
    pub faces: Vec<Vec<Point3>>,
    /// Lambertian albedo per channel (R, G, B), 0..1.
    pub albedo: [f32; 3],
}

/// A flat, one-sided disk (a mark), drawn with a constant gray level, visible from the side its normal
/// points to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Disk {
    /// Centre, world frame, metres.
    pub centre: Point3,
    /// Normal, world frame (need not be unit).
    pub normal: Vec3,
    /// Radius, metres.
    pub radius: f64,
    /// Gray level (0..255) in every channel.
    pub intensity: f32,
}

/// A directional light plus ambient light.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Light {
    /// Direction towards the light, world frame.
    pub direction: Vec3,
    /// Gray level of a white face lit head-on, beyond the ambient level.
    pub intensity: f32,
    /// Gray level of a white face in shadow.
    pub ambient: f32,
}

/// A scene seen by the fixed camera.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// Pinhole intrinsics and image size.
    pub intrinsics: Intrinsics,
    /// Pose of the world in the camera frame.
    pub camera_T_world: Pose,
    /// Gray level (per channel) where nothing is drawn.
    pub background: [f32; 3],
    /// Meshes (table, object, clutter, gripper body and fingers).
    pub meshes: Vec<Mesh>,
    /// Disk marks.
    pub disks: Vec<Disk>,
    /// The light.
    pub light: Light,
}

/// Rendering options applied after drawing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderOptions {
    /// Standard deviation of additive Gaussian noise, gray levels (0 = none).
    pub noise_sigma: f32,
    /// Standard deviation of a Gaussian blur, pixels (0 = none).
    pub blur_sigma: f32,
    /// Radial distortion `(k1, k2)`: a pinhole point at normalized radius `r` appears at `r (1 + k1 r² + k2 r⁴)`.
    pub distortion: [f64; 2],
    /// Seed of the noise.
    pub seed: u64,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self { noise_sigma: 0.0, blur_sigma: 0.0, distortion: [0.0, 0.0], seed: 0 }
    }
}

impl RenderOptions {
    pub(crate) fn validate(&self) -> Result<(), RenderError> {
        let ok = self.noise_sigma.is_finite()
            && self.noise_sigma >= 0.0
            && self.blur_sigma.is_finite()
            && (0.0..=20.0).contains(&self.blur_sigma)
            && self.distortion.iter().all(|k| k.is_finite() && k.abs() < 10.0);
        if ok {
            Ok(())
        } else {
            Err(RenderError::BadScene("options: noise >= 0, 0 <= blur <= 20, |k| < 10".into()))
        }
    }
}

impl Mesh {
    /// An axis-aligned box of full side lengths `size` centred on the mesh origin.
    pub fn cuboid(world_T_mesh: Pose, size: Vec3, albedo: [f32; 3]) -> Self {
        let (x, y, z) = (size.x / 2.0, size.y / 2.0, size.z / 2.0);
        let p = |sx: f64, sy: f64, sz: f64| Point3::new(sx * x, sy * y, sz * z);
        let faces = vec![
            vec![p(1., -1., -1.), p(1., 1., -1.), p(1., 1., 1.), p(1., -1., 1.)],
            vec![p(-1., -1., -1.), p(-1., -1., 1.), p(-1., 1., 1.), p(-1., 1., -1.)],
            vec![p(-1., 1., -1.), p(-1., 1., 1.), p(1., 1., 1.), p(1., 1., -1.)],
            vec![p(-1., -1., -1.), p(1., -1., -1.), p(1., -1., 1.), p(-1., -1., 1.)],
            vec![p(-1., -1., 1.), p(1., -1., 1.), p(1., 1., 1.), p(-1., 1., 1.)],
            vec![p(-1., -1., -1.), p(-1., 1., -1.), p(1., 1., -1.), p(1., -1., -1.)],
        ];
        Self { world_T_mesh, faces, albedo }
    }

    /// A right prism over a convex base polygon (counter-clockwise seen from +z, in the plane z = 0) of
    /// height `height` along +z.
    pub fn prism(world_T_mesh: Pose, base: &[[f64; 2]], height: f64, albedo: [f32; 3]) -> Self {
        let n = base.len();
        let bottom: Vec<Point3> = base.iter().rev().map(|q| Point3::new(q[0], q[1], 0.0)).collect();
        let top: Vec<Point3> = base.iter().map(|q| Point3::new(q[0], q[1], height)).collect();
        let mut faces = vec![bottom, top];
        for i in 0..n {
            let (a, b) = (base[i], base[(i + 1) % n]);
            faces.push(vec![
                Point3::new(a[0], a[1], 0.0),
                Point3::new(b[0], b[1], 0.0),
                Point3::new(b[0], b[1], height),
                Point3::new(a[0], a[1], height),
            ]);
        }
        Self { world_T_mesh, faces, albedo }
    }
}

impl Scene {
    /// An empty scene of uniform `background` gray.
    pub fn empty(intrinsics: Intrinsics, camera_T_world: Pose, background: f32) -> Self {
        Self {
            intrinsics,
            camera_T_world,
            background: [background; 3],
            meshes: Vec::new(),
            disks: Vec::new(),
            light: Light { direction: Vec3::new(0.3, -0.2, 1.0), intensity: 170.0, ambient: 60.0 },
        }
    }

    pub(crate) fn validate(&self) -> Result<(), RenderError> {
        let k = &self.intrinsics;
        k.validate().map_err(|e| RenderError::BadCamera(e.to_string()))?;
        if k.width == 0 || k.height == 0 || k.width > 16384 || k.height > 16384 {
            return Err(RenderError::BadCamera(format!(
                "image size {}x{} out of 1..16384",
                k.width, k.height
            )));
        }
        let finite = |p: &Point3| p.iter().all(|v| v.is_finite());
        for (i, m) in self.meshes.iter().enumerate() {
            if m.faces.iter().any(|f| f.len() < 3 || !f.iter().all(finite)) {
                return Err(RenderError::BadScene(format!("mesh {i}: a face has < 3 vertices or a NaN")));
            }
        }
        for (i, d) in self.disks.iter().enumerate() {
            let ok = finite(&d.centre) && d.radius > 0.0 && d.radius.is_finite() && d.normal.norm() > 1e-12;
            if !ok || !d.normal.iter().all(|v| v.is_finite()) || !d.intensity.is_finite() {
                return Err(RenderError::BadScene(format!("disk {i}: radius <= 0, zero normal or a NaN")));
            }
        }
        Ok(())
    }

    /// Adds a gripper (body and two fingers as boxes, gripper frame per docs/CONVENTIONS.md: z = approach,
    /// y = closing direction) and one white disk per mark `B_j` (gripper frame) facing −z (away from the
    /// fingers), of radius `mark_radius` metres.
    pub fn add_gripper(&mut self, world_T_gripper: &Pose, marks: &[Point3], mark_radius: f64) {
        let at = |x: f64, y: f64, z: f64| {
            world_T_gripper * Pose::from_parts(Translation3::new(x, y, z), UnitQuaternion::identity())
        };
        let body = [0.26f32, 0.26, 0.28];
        self.meshes.push(Mesh::cuboid(at(0.0, 0.0, -0.02), Vec3::new(0.11, 0.09, 0.02), body));
        for y in [-0.03, 0.03] {
            self.meshes.push(Mesh::cuboid(at(0.0, y, 0.025), Vec3::new(0.02, 0.012, 0.07), body));
        }
        let normal = world_T_gripper.rotation * -Vec3::z();
        for b in marks {
            self.disks.push(Disk {
                centre: world_T_gripper * b,
                normal,
                radius: mark_radius,
                intensity: 220.0,
            });
            if b.z < -0.032 {
                // A post carrying a raised mark, from the body's back face up to just under the disk.
                let len = -0.03 - b.z - 0.001;
                self.meshes.push(Mesh::cuboid(
                    at(b.x, b.y, b.z + 0.001 + len / 2.0),
                    Vec3::new(0.006, 0.006, len),
                    body,
                ));
            }
        }
    }
}

/// The built-in default scene and what it contains.
#[derive(Debug, Clone)]
pub struct DefaultScene {
    /// The scene.
    pub scene: Scene,
    /// The marks `B_j`, gripper frame, metres.
    pub marks: [Point3; 4],
    /// Pose of the gripper in the world frame.
    pub world_T_gripper: Pose,
}

/// The marks' layout: a tetrahedron without mirror symmetry (all 6 edges of different lengths), 3 marks on
/// the body's back face and one on a 5 cm post (gripper frame, metres).
pub const DEFAULT_MARKS: [[f64; 3]; 4] =
    [[-0.03, -0.02, -0.031], [0.04, -0.01, -0.031], [-0.005, 0.03, -0.031], [0.01, 0.0, -0.081]];

/// A 640x480 camera 0.9 m above a table at an oblique view, a hexagonal-prism object, two clutter boxes,
/// and the gripper 25 cm above the object with its 4 marks (7 mm radius, about 8 px in the image).
pub fn default_scene() -> DefaultScene {
    let intrinsics = Intrinsics::centred(800.0, 640, 480);
    // Camera looking down at the table origin from (0, -0.45, 0.8): x right, y down in the image.
    let eye = Point3::new(0.0, -0.45, 0.8);
    let target = Point3::new(0.0, 0.0, 0.17);
    let world_T_camera = look_at(&eye, &target, &Vec3::z());
    let mut scene = Scene::empty(intrinsics, world_T_camera.inverse(), 25.0);
    scene.light = Light { direction: Vec3::new(0.4, -0.3, 1.0), intensity: 150.0, ambient: 50.0 };
    let id = |x: f64, y: f64, z: f64, yaw: f64| {
        Pose::from_parts(Translation3::new(x, y, z), UnitQuaternion::from_euler_angles(0.0, 0.0, yaw))
    };
    // Table: a 1.2 x 1.0 m slab, top at z = 0.
    scene.meshes.push(Mesh::cuboid(id(0.0, 0.1, -0.01, 0.0), Vec3::new(1.2, 1.0, 0.02), [0.55, 0.45, 0.35]));
    let hex: Vec<[f64; 2]> = (0..6)
        .map(|i| {
            let a = i as f64 * std::f64::consts::PI / 3.0;
            [0.04 * a.cos(), 0.04 * a.sin()]
        })
        .collect();
    scene.meshes.push(Mesh::prism(id(0.0, 0.0, 0.0, 0.2), &hex, 0.06, [0.7, 0.2, 0.2]));
    scene.meshes.push(Mesh::cuboid(id(-0.2, 0.12, 0.03, 0.5), Vec3::new(0.08, 0.05, 0.06), [0.2, 0.5, 0.3]));
    scene.meshes.push(Mesh::cuboid(
        id(0.22, -0.05, 0.02, -0.3),
        Vec3::new(0.05, 0.05, 0.04),
        [0.3, 0.3, 0.6],
    ));
    // Gripper above the object, approach (z) pointing down, tilted a little.
    let world_T_gripper = Pose::from_parts(
        Translation3::new(0.03, -0.02, 0.3),
        UnitQuaternion::from_euler_angles(std::f64::consts::PI - 0.25, 0.1, 0.4),
    );
    let marks = DEFAULT_MARKS.map(|m| Point3::new(m[0], m[1], m[2]));
    scene.add_gripper(&world_T_gripper, &marks, 0.007);
    DefaultScene { scene, marks, world_T_gripper }
}

/// The pose `world_T_camera` of a camera at `eye` looking at `target` (optical axis +z, image y down,
/// `up` roughly towards image −y).
pub fn look_at(eye: &Point3, target: &Point3, up: &Vec3) -> Pose {
    let z = (target - eye).normalize();
    let x = z.cross(up).normalize();
    let y = z.cross(&x);
    let r = geometry::Mat3::from_columns(&[x, y, z]);
    geometry::se3::pose_from_parts(&r, &eye.coords)
}

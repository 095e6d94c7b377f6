//! A headless software renderer for the simulated fixed camera: 8-bit grayscale or RGB images of convex
//! polygon meshes (table, object, clutter, gripper) with Lambertian shading, and of flat disk marks, with
//! occlusion by an inverse-depth buffer. A pixel that polygon edges cross holds each visible surface's colour
//! weighted by the area of the pixel it covers after occlusion (exact, [`coverage`]); disks are anti-aliased
//! by analytic edge coverage. Then optional blur, radial lens distortion and Gaussian noise, deterministic for
//! a seed.
//!
//! Pixel coordinates follow docs/CONVENTIONS.md: the centre of pixel (column `u`, row `v`) is at
//! `(u, v)`. Lengths are in metres.

mod coverage;
mod post;
mod raster;
mod scene;

pub use raster::disk_image_centre;
pub use scene::{
    DEFAULT_MARKS, DefaultScene, Disk, Light, Mesh, RenderOptions, Scene, default_scene, look_at,
};

use geometry::{Point3, Vec3};
use vision::{GrayImage, RgbImage};

/// Reasons a scene cannot be rendered.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RenderError {
    /// The intrinsics are invalid or the image size is zero or above 16384.
    #[error("invalid camera: {0}")]
    BadCamera(String),
    /// A parameter of the scene or the options is not finite or out of range.
    #[error("invalid scene: {0}")]
    BadScene(String),
}

/// Renders scenes; keeps its frame, depth and noise buffers between frames (no allocation per frame
/// once sized).
#[derive(Debug, Default)]
pub struct Renderer {
    color: Vec<f32>,
    depth: Vec<f32>,
    scratch: Vec<f32>,
    order: Vec<(f32, usize, usize)>,
    ids: Vec<u32>,
    faces: Vec<coverage::FaceRecord>,
    lines: Vec<coverage::EdgeLine>,
    fragments: Vec<u64>,
    cover: coverage::PixelCoverage,
}

impl Renderer {
    /// An empty renderer (buffers grow on first use).
    pub fn new() -> Self {
        Self::default()
    }

    /// Renders `scene` as an 8-bit grayscale image.
    pub fn render_gray(&mut self, scene: &Scene, opts: &RenderOptions) -> Result<GrayImage, RenderError> {
        let (w, h) = self.draw::<1>(scene, opts)?;
        let mut out = vec![0u8; w * h];
        post::quantize(&self.color, &mut out, opts.noise_sigma, opts.seed);
        GrayImage::from_vec(w, h, out).map_err(|e| RenderError::BadCamera(e.to_string()))
    }

    /// Renders `scene` as an 8-bit grayscale image into `img`, reusing its buffer when it has the
    /// camera's size (no allocation per frame then).
    pub fn render_gray_into(
        &mut self,
        scene: &Scene,
        opts: &RenderOptions,
        img: &mut GrayImage,
    ) -> Result<(), RenderError> {
        let (w, h) = self.draw::<1>(scene, opts)?;
        if img.width() != w || img.height() != h {
            *img = GrayImage::filled(w, h, 0);
        }
        post::quantize(&self.color, img.data_mut(), opts.noise_sigma, opts.seed);
        Ok(())
    }

    /// Renders `scene` as an 8-bit RGB image.
    pub fn render_rgb(&mut self, scene: &Scene, opts: &RenderOptions) -> Result<RgbImage, RenderError> {
        let (w, h) = self.draw::<3>(scene, opts)?;
        let mut out = vec![0u8; 3 * w * h];
        post::quantize(&self.color, &mut out, opts.noise_sigma, opts.seed);
        RgbImage::from_vec(w, h, out).map_err(|e| RenderError::BadCamera(e.to_string()))
    }

    /// Sizes the buffers for a `w × h` frame: colour `bg`, nothing drawn.
    fn reset<const CH: usize>(&mut self, w: usize, h: usize, bg: &[f32; 3]) {
        self.color.resize(w * h * CH, 0.0);
        if CH == 1 {
            self.color.fill(bg[0]);
        } else {
            for px in self.color.chunks_exact_mut(CH) {
                px.copy_from_slice(&bg[..CH]);
            }
        }
        self.color.truncate(w * h * CH);
        self.depth.resize(w * h, 0.0);
        self.depth.truncate(w * h);
        self.depth.fill(0.0);
        self.ids.clear();
        self.ids.resize(w * h, coverage::NONE);
        self.faces.clear();
        self.lines.clear();
        self.fragments.clear();
    }

    /// Draws into the float buffers, applies blur and distortion; returns the size.
    fn draw<const CH: usize>(
        &mut self,
        scene: &Scene,
        opts: &RenderOptions,
    ) -> Result<(usize, usize), RenderError> {
        scene.validate()?;
        opts.validate()?;
        let k = &scene.intrinsics;
        let (w, h) = (k.width as usize, k.height as usize);
        let bg = scene.background;
        self.reset::<CH>(w, h, &bg);
        let mut fb = raster::Frame::<CH> {
            w,
            h,
            color: &mut self.color,
            depth: &mut self.depth,
            ids: &mut self.ids,
            faces: &mut self.faces,
            lines: &mut self.lines,
            fragments: &mut self.fragments,
        };
        let cam = &scene.camera_T_world;
        let cam_centre_world = cam.inverse_transform_point(&Point3::origin());
        // Faces far to near (the order of equal depths); the depth buffer and the edge pixels' exact
        // coverage do the occlusion.
        self.order.clear();
        for (mi, mesh) in scene.meshes.iter().enumerate() {
            let camera_T_mesh = cam * mesh.world_T_mesh;
            for (fi, face) in mesh.faces.iter().enumerate() {
                let z = face.iter().map(|p| (camera_T_mesh * p).z).sum::<f64>() / face.len() as f64;
                self.order.push((z as f32, mi, fi));
            }
        }
        self.order.sort_by(|a, b| b.0.total_cmp(&a.0));
        let light = scene.light.direction.normalize();
        let mut verts: Vec<Point3> = Vec::with_capacity(16);
        for &(_, mi, fi) in &self.order {
            let mesh = &scene.meshes[mi];
            let face = &mesh.faces[fi];
            let camera_T_mesh = cam * mesh.world_T_mesh;
            // Outward normal (counter-clockwise vertices seen from outside), in the world frame.
            let n_mesh = polygon_normal(face);
            let n_world = mesh.world_T_mesh.rotation * n_mesh;
            let p_world = mesh.world_T_mesh * face[0];
            if n_world.dot(&(cam_centre_world - p_world)) <= 0.0 {
                continue; // back face
            }
            let lambert = scene.light.ambient + scene.light.intensity * n_world.dot(&light).max(0.0) as f32;
            let c3 = [mesh.albedo[0] * lambert, mesh.albedo[1] * lambert, mesh.albedo[2] * lambert];
            let col: [f32; CH] = if CH == 1 {
                [0.2126 * c3[0] + 0.7152 * c3[1] + 0.0722 * c3[2]; CH]
            } else {
                std::array::from_fn(|i| c3[i])
            };
            verts.clear();
            verts.extend(face.iter().map(|p| camera_T_mesh * p));
            raster::polygon(&mut fb, k, &verts, &col);
        }
        raster::resolve_edge_pixels(&mut fb, &mut self.cover, &bg);
        // Disks after the meshes (they are marks on surfaces), far to near.
        let mut disks: Vec<(f64, usize)> =
            scene.disks.iter().enumerate().map(|(i, d)| ((cam * d.centre).z, i)).collect();
        disks.sort_by(|a, b| b.0.total_cmp(&a.0));
        for &(_, i) in &disks {
            let d = &scene.disks[i];
            let c = cam * d.centre;
            let n: Vec3 = (cam.rotation * d.normal).normalize();
            raster::disk(&mut fb, k, &c, &n, d.radius, [d.intensity; CH]);
        }
        if opts.blur_sigma > 0.0 {
            post::blur::<CH>(&mut self.color, &mut self.scratch, w, h, opts.blur_sigma);
        }
        if opts.distortion != [0.0, 0.0] {
            post::distort::<CH>(&mut self.color, &mut self.scratch, k, opts.distortion);
        }
        Ok((w, h))
    }
}

/// The unit normal of a planar polygon by Newell's method (counter-clockwise = towards the viewer).
pub(crate) fn polygon_normal(face: &[Point3]) -> Vec3 {
    let mut n = Vec3::zeros();
    for i in 0..face.len() {
        let (a, b) = (face[i], face[(i + 1) % face.len()]);
        n += Vec3::new((a.y - b.y) * (a.z + b.z), (a.z - b.z) * (a.x + b.x), (a.x - b.x) * (a.y + b.y));
    }
    n.try_normalize(1e-300).unwrap_or_else(Vec3::z)
}

#[cfg(test)]
mod coverage_tests;
#[cfg(test)]
mod tests;

//! The simulated camera: each frame is rendered through the TRUE camera with the gripper at its true pose
//! (the renderer's noise instead of analytic pixel noise). What the controller does with the frames (find,
//! label and track the marks) is the cell runtime's (`cell::Controller`): nothing here measures the marks.

pub use crate::error::ObserveError;
use crate::scenario::HideMark;
use crate::view::View;
use crate::world::World;
use geometry::Pose;
use std::time::Instant;
use vision::GrayImage;

/// A simulated camera rendering the scene's frames.
#[derive(Debug)]
pub struct RenderedCamera {
    view: View,
    renderer: crate::render::Renderer,
    image: GrayImage,
    noise: f32,
    seed: u64,
    hide: Option<HideMark>,
    /// Seconds per rendered frame.
    pub render_seconds: Vec<f64>,
}

impl RenderedCamera {
    /// The camera of a world (noise, seed and the hidden mark from the scenario's `[camera]`).
    pub fn new(world: &World) -> Self {
        let cam = &world.scenario.camera;
        Self {
            view: View::new(world),
            renderer: crate::render::Renderer::new(),
            image: GrayImage::filled(world.k_true.width as usize, world.k_true.height as usize, 0),
            noise: cam.image_noise as f32,
            seed: cam.seed,
            hide: cam.hide_mark,
            render_seconds: Vec::with_capacity(1024),
        }
    }

    /// The last rendered frame.
    pub fn image(&self) -> &GrayImage {
        &self.image
    }

    /// Whether the scenario hides a mark (0-based) in `frame`.
    pub fn hidden_mark(&self, frame: u32) -> Option<usize> {
        self.hide.filter(|h| frame >= h.first_frame && frame - h.first_frame < h.frames).map(|h| h.mark - 1)
    }

    /// Renders frame `frame` with the gripper at `base_T_gripper` (W, the true pose: this is the scene,
    /// not a measurement).
    pub fn render(&mut self, frame: u32, base_T_gripper: &Pose) -> Result<&GrayImage, ObserveError> {
        let t0 = Instant::now();
        self.view.set_gripper(base_T_gripper);
        self.view.set_occluder(self.hidden_mark(frame));
        let opts = crate::render::RenderOptions {
            noise_sigma: self.noise,
            seed: frame_seed(self.seed, frame),
            ..Default::default()
        };
        self.renderer
            .render_gray_into(&self.view.scene, &opts, &mut self.image)
            .map_err(ObserveError::Render)?;
        self.render_seconds.push(t0.elapsed().as_secs_f64());
        Ok(&self.image)
    }
}

/// The noise seed of frame `frame` (SplitMix64 of the camera seed and the frame).
pub fn frame_seed(seed: u64, frame: u32) -> u64 {
    let mut z = seed ^ (frame as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The median of `v` (sorts it); `None` when empty.
pub fn median(v: &mut [f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(v[v.len() / 2])
}

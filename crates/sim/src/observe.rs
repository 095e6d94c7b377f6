//! Rendered observations for the servo loop: each frame is rendered through the TRUE camera with the
//! gripper at its true pose (the renderer's noise instead of analytic pixel noise); the marks are found
//! in the first frame over the whole image (`vision::marks::Detector` + `select_alike`), labelled
//! (`label_marks_near`: the controller's intrinsics guess, the marks' model and, for plausibility, the pose
//! the arm model's rough kinematics give), then tracked from frame to frame (`vision::marks::Tracker`) at
//! the positions the loop predicts from its last command. Nothing here measures from the ground truth:
//! the marks' pixels come from the image only.

use crate::scenario::HideMark;
use crate::view::View;
use crate::world::World;
use geometry::{Intrinsics, Point2, Point3, Pose};
use std::time::Instant;
use vision::GrayImage;
use vision::marks::{Blob, Detector, MarkConfig, MarkError, Tracker, label_marks_near, select_alike};

/// Largest angle between the labelled pose and the arm model's rough pose (rad): labellings further away
/// are implausible.
pub const LABEL_MAX_ANGLE_RAD: f64 = 0.6;

/// The noise the servo expects on tracked marks (px per coordinate) when `servo.noise_px` is 0: the
/// tracker's centroid error is 0.01–0.03 px at image noise σ 3–5 (docs/marks.md), with a margin for the
/// bias next to posts and plate edges. (`camera.noise_px` is the analytic noise of ideal observations.)
pub const RENDERED_MARK_NOISE_PX: f64 = 0.05;

/// Why the marks could not be observed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ObserveError {
    /// The frame could not be rendered.
    #[error("cannot render the frame: {0}")]
    Render(String),
    /// The first frame does not show 4 alike marks.
    #[error("the marks cannot be found: {0}")]
    NotFound(MarkError),
    /// The 4 marks found cannot be labelled (no plausible pose for any assignment).
    #[error("the marks cannot be labelled: {0}")]
    NotLabelled(MarkError),
}

impl ObserveError {
    /// The stop reason of a run that fails here: `marks_not_found` or `marks_not_labelled`.
    pub fn stop_reason(&self) -> &'static str {
        match self {
            Self::Render(_) | Self::NotFound(_) => "marks_not_found",
            Self::NotLabelled(_) => "marks_not_labelled",
        }
    }
}

/// The detection and tracking parameters of the rendered camera: the defaults, but marks down to 3 px in
/// radius and seen at up to about 72 deg from their normal (aspect 0.3), so that a gripper turned far from
/// the camera is still seen while its marks are.
pub fn mark_config() -> MarkConfig {
    MarkConfig { min_radius: 3.0, min_aspect: 0.3, ..MarkConfig::default() }
}

/// A simulated camera giving the marks' pixels from rendered frames.
#[derive(Debug)]
pub struct RenderedCamera {
    view: View,
    renderer: crate::render::Renderer,
    image: GrayImage,
    detector: Detector,
    config: MarkConfig,
    tracker: Option<Tracker>,
    noise: f32,
    seed: u64,
    hide: Option<HideMark>,
    /// Seconds per rendered frame.
    pub render_seconds: Vec<f64>,
    /// Seconds per tracked frame.
    pub track_seconds: Vec<f64>,
    /// Seconds spent in whole-image detection, selection and labelling.
    pub detect_seconds: f64,
}

impl RenderedCamera {
    /// The camera of a world (noise, seed and the hidden mark from the scenario's `[camera]`).
    pub fn new(world: &World) -> Result<Self, ObserveError> {
        let config = mark_config();
        let cam = &world.scenario.camera;
        Ok(Self {
            view: View::new(world),
            renderer: crate::render::Renderer::new(),
            image: GrayImage::filled(world.k_true.width as usize, world.k_true.height as usize, 0),
            detector: Detector::new(&config).map_err(ObserveError::NotFound)?,
            config,
            tracker: None,
            noise: cam.image_noise as f32,
            seed: cam.seed,
            hide: cam.hide_mark,
            render_seconds: Vec::with_capacity(1024),
            track_seconds: Vec::with_capacity(1024),
            detect_seconds: 0.0,
        })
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
    /// not a measurement) and returns the marks `B_1..B_4` found in it (`None`: not found in this frame).
    ///
    /// The first call detects and labels: `prior` is the `camera_T_gripper` the arm model's rough
    /// kinematics give, `k` the controller's intrinsics, `model` the marks in G. Later calls track, with
    /// `predicted` the pixels the loop expects from its last command (constant-velocity prediction when
    /// `None`).
    pub fn observe(
        &mut self,
        frame: u32,
        base_T_gripper: &Pose,
        predicted: Option<&[Point2; 4]>,
        prior: &Pose,
        k: &Intrinsics,
        model: &[Point3; 4],
    ) -> Result<[Option<Point2>; 4], ObserveError> {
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
            .map_err(|e| ObserveError::Render(e.to_string()))?;
        let t1 = Instant::now();
        self.render_seconds.push((t1 - t0).as_secs_f64());
        if let Some(tr) = &mut self.tracker {
            let out = tr.update(&self.image, predicted.map(|p| p.as_slice()));
            self.track_seconds.push(t1.elapsed().as_secs_f64());
            return Ok(std::array::from_fn(|j| out[j]));
        }
        let labelled = self.detect_and_label(prior, k, model);
        self.detect_seconds += t1.elapsed().as_secs_f64();
        let blobs = labelled?;
        let out = blobs.map(|b| Some(b.centre));
        self.tracker = Some(Tracker::new(&blobs, &self.config).map_err(ObserveError::NotFound)?);
        Ok(out)
    }

    /// Whole-image detection, selection of 4 alike blobs and labelling; the blobs in the order B_1..B_4.
    fn detect_and_label(
        &mut self,
        prior: &Pose,
        k: &Intrinsics,
        model: &[Point3; 4],
    ) -> Result<[Blob; 4], ObserveError> {
        let blobs = self.detector.detect(&self.image);
        let chosen = select_alike(blobs, 4).map_err(ObserveError::NotFound)?;
        let centres: Vec<Point2> = chosen.iter().map(|b| b.centre).collect();
        let order = match label_marks_near(&centres, model, k, prior, LABEL_MAX_ANGLE_RAD) {
            Ok(l) => l.order,
            // Coplanar marks (a square plate is symmetric: no image-only labelling exists): the arm
            // model's rough pose alone decides, when it does so clearly.
            Err(MarkError::BadLabellingInput(_)) => {
                label_by_prior(&centres, model, k, prior).map_err(ObserveError::NotLabelled)?
            }
            Err(e) => return Err(ObserveError::NotLabelled(e)),
        };
        Ok(order.map(|i| chosen[i]))
    }
}

/// Labels 4 image points by the marks' projection at the `prior` pose (the arm model's rough
/// kinematics): the assignment with the least sum of squared distances, if the runner-up's sum is at least
/// 4 times larger (otherwise `NoPose`: the prior does not tell the marks apart).
pub fn label_by_prior(
    image: &[Point2],
    model: &[Point3; 4],
    k: &Intrinsics,
    prior: &Pose,
) -> Result<[usize; 4], MarkError> {
    if image.len() != 4 {
        return Err(MarkError::BadLabellingInput("give exactly 4 image marks"));
    }
    let expected = servo::project_marks(k, prior, model).map_err(|_| MarkError::NoPose)?;
    let mut best = (f64::INFINITY, [0usize; 4]);
    let mut second = f64::INFINITY;
    for a in 0..4 {
        for b in 0..4 {
            for c in 0..4 {
                if a == b || a == c || b == c {
                    continue;
                }
                let d = 6 - a - b - c;
                let order = [a, b, c, d];
                let cost: f64 = (0..4).map(|j| (image[order[j]] - expected[j]).norm_squared()).sum();
                if cost < best.0 {
                    second = best.0;
                    best = (cost, order);
                } else if cost < second {
                    second = cost;
                }
            }
        }
    }
    if second < 4.0 * best.0 {
        return Err(MarkError::NoPose);
    }
    Ok(best.1)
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

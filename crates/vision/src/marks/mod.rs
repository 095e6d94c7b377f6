//! The gripper's white marks: detection over the whole image, selection of a set of alike marks, labelling
//! (which blob is which mark `B_j`) and tracking from frame to frame.
//!
//! Method (details in `docs/marks.md`):
//! 1. **Seeds**: a sparse scan (stride ≈ 1.2 × the smallest mark radius) keeps pixels brighter by
//!    `min_contrast` than both samples `max_radius + 2` away along the row, or both along the column (a
//!    locally adaptive test).
//! 2. **Blob**: from a seed, hill-climb to the local maximum, threshold half-way between the local background
//!    and that peak, flood-fill (4-connected) inside a box, take the area and second moments: the shape
//!    checks (area, aspect ratio, fill of the moment ellipse) reject specular spots, edges and other blobs.
//! 3. **Centre**: Gauss–Newton fit of an ellipse-shaped edge template (shape from the moments, smooth edge
//!    of half-width 1 px) on the edge ring only, with background and contrast re-estimated each iteration
//!    (intensity-weighted, over the locally adaptive threshold). The template is centrally symmetric, so its
//!    fixed point is the blob's centre of symmetry whatever the blur; it weighs only the pixels that carry
//!    position information (the edge), which halves the noise of a plain weighted centroid.
//! 4. **A set at any size** ([`MarkFinder`]): passes from coarse to fine seed grids (smallest radius × 0.6
//!    each, down to 1.5 px) until the candidates hold `n` blobs alike in size, contrast, background and
//!    shape ([`select_consistent`]: disks on one plane have alike image ellipses).
//! 5. **Tracking**: around the predicted position, the centroid of the soft-thresholded image
//!    `clamp(I − b, 0, a)` (an intensity-weighted centroid over the mark's own adaptive threshold) over a
//!    tight elliptic window, with integer sums and no fit; the seeded search with the edge fit only when
//!    that fails ([`Measurer::refine`], [`Tracker`]).
//!
//! Pixel coordinates: the centre of pixel (column `u`, row `v`) is at `(u, v)`.
//!
//! **Lens distortion.** The measurements (detection, [`Blob::centre`], [`Tracker::blobs`]) are in the pixels of
//! the image as it was taken: the marks are measured where they are imaged, and a distorted disk is still a
//! centrally symmetric blob to first order over its few pixels. With a camera set ([`Tracker::set_camera`],
//! `geometry::Intrinsics` with its `distortion`), [`Tracker::update`] returns *pinhole* pixels (the pixels a
//! camera with the same `K` and no distortion would see, `Intrinsics::undistort_pixel`), the image points `s`
//! of the servo, and takes its predictions in pinhole pixels too; without one, every position is in image
//! pixels and the caller undistorts. `servograsp marks --intrinsics` and `track --intrinsics`/`--model` print
//! pinhole pixels when the intrinsics carry distortion.

mod detect;
mod find;
mod label;
mod measure;
mod soft;
mod track;

pub use detect::{Detector, select_alike};
pub use find::{MODEL_SETS, MarkFinder, select_consistent};
pub use label::{Labelling, fit_pattern, label_marks, label_marks_near};
pub use measure::{Blob, Measurer};
pub use track::Tracker;

/// Parameters of mark detection and tracking (pixels and gray levels).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MarkConfig {
    /// Smallest mark radius looked for, pixels (sets the seed-scan stride `⌊1.2 min_radius⌋`; an ellipse
    /// whose minor semi-axis is at least 0.75 `min_radius` is still seeded).
    pub min_radius: f64,
    /// Largest mark radius, pixels (bigger bright regions are rejected).
    pub max_radius: f64,
    /// Least contrast of a mark over its local background, gray levels.
    pub min_contrast: f64,
    /// Least ratio of minor to major axis of the moment ellipse (1 = circle; 0.22: a disk seen 15° from
    /// grazing has 0.26, and the moments of a blob whose minor semi-axis is under 2 px read it up to about
    /// 0.02 off).
    pub min_aspect: f64,
    /// Least and greatest ratio of the area to the area of the moment ellipse (1 for an ellipse).
    pub fill_range: (f64, f64),
    /// Greatest RMS residual of the edge fit, as a fraction of the contrast.
    pub max_residual: f64,
    /// Half-width of the square searched around a mark's predicted position when tracking, pixels.
    pub search_radius: f64,
}

impl Default for MarkConfig {
    fn default() -> Self {
        Self {
            min_radius: 5.0,
            max_radius: 25.0,
            min_contrast: 40.0,
            min_aspect: 0.22,
            fill_range: (0.8, 1.2),
            max_residual: 0.35,
            search_radius: 24.0,
        }
    }
}

impl MarkConfig {
    /// Checks that the parameters are finite and consistent.
    pub fn validate(&self) -> Result<(), MarkError> {
        let all = [
            self.min_radius,
            self.max_radius,
            self.min_contrast,
            self.min_aspect,
            self.fill_range.0,
            self.fill_range.1,
            self.max_residual,
            self.search_radius,
        ];
        if all.iter().any(|v| !v.is_finite()) {
            return Err(MarkError::BadConfig("a parameter is not finite"));
        }
        if self.min_radius < 1.0 || self.max_radius < self.min_radius || self.max_radius > 200.0 {
            return Err(MarkError::BadConfig("need 1 <= min_radius <= max_radius <= 200"));
        }
        if self.min_contrast <= 0.0 || self.search_radius < 1.0 {
            return Err(MarkError::BadConfig("min_contrast and search_radius must be positive"));
        }
        Ok(())
    }
}

/// Reasons marks cannot be found, selected or labelled.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MarkError {
    /// A configuration parameter is invalid.
    #[error("invalid mark configuration: {0}")]
    BadConfig(&'static str),
    /// Fewer mark-like blobs than expected.
    #[error("found {found} mark-like blob(s), expected {expected}")]
    TooFew {
        /// Mark-like blobs found.
        found: usize,
        /// Marks expected.
        expected: usize,
    },
    /// The candidates do not contain `expected` blobs alike in size and contrast.
    #[error(
        "no {expected} blobs alike in size and contrast (best set: area ratio {area_ratio:.2}, contrast ratio {contrast_ratio:.2})"
    )]
    NotAlike {
        /// Marks expected.
        expected: usize,
        /// Largest / smallest area in the best set.
        area_ratio: f64,
        /// Largest / smallest contrast in the best set.
        contrast_ratio: f64,
    },
    /// Labelling needs exactly 4 image points and 4 non-coplanar model points.
    #[error("labelling needs 4 image marks and 4 non-coplanar model marks: {0}")]
    BadLabellingInput(&'static str),
    /// No set of alike blobs is the projected pattern of the model's marks.
    #[error(
        "no set of 4 alike blobs fits the model's projected marks (best fit {rms_px:.2} px RMS); check the model's intrinsics and marks"
    )]
    PatternMismatch {
        /// The least RMS reprojection error of a set tried, pixels (infinite when no set had a pose).
        rms_px: f64,
    },
    /// No labelling gives a pose in front of the camera.
    #[error("no labelling of the marks gives a pose in front of the camera")]
    NoPose,
}

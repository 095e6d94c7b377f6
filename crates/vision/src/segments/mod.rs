//! Straight line segments of an 8-bit grayscale image, sub-pixel and validated a contrario.
//!
//! Pipeline (see `docs/localization.md`):
//! 1. Sobel gradient; non-maximum suppression along the quantized gradient direction; each edge pixel gets a
//!    sub-pixel position on the ridge of the gradient magnitude (parabola through three samples).
//! 2. Edge pixels are linked into chains that follow the edge tangent and keep the gradient polarity.
//! 3. Chains are cut into straight pieces by growing a total-least-squares line while every new sub-pixel point
//!    stays within `fit_tolerance` of it (EDLines-style, linear time).
//! 4. Near-collinear pieces separated by a small gap are merged (one TLS fit over the union of their points).
//! 5. Each piece is validated a contrario (Desolneux-Moisan-Morel, as in LSD and EDLines): along the segment,
//!    count the pixels whose gradient direction agrees with the segment normal within 22.5 degrees; keep the
//!    segment when the number of false alarms `N_tests * B(n, k, 1/8)` is at most `10^log_eps`.
//!
//! Pixel convention (docs/CONVENTIONS.md): the centre of the pixel in column j, row i is `(u, v) = (j, i)`.
//!
//! ```
//! use vision::segments::{GrayView, SegmentDetector, SegmentParams};
//! // A 64x48 image, dark left of the column boundary u = 20.5, bright right of it.
//! let (w, h) = (64, 48);
//! let pixels: Vec<u8> = (0..w * h).map(|i| if i % w > 20 { 200 } else { 50 }).collect();
//! let mut detector = SegmentDetector::new(SegmentParams::default()).unwrap();
//! let segments = detector.detect(&GrayView::new(w, h, &pixels).unwrap());
//! assert_eq!(segments.len(), 1);
//! let s = &segments[0];
//! assert!((s.p0.x - 20.5).abs() < 0.01 && (s.p1.x - 20.5).abs() < 0.01);
//! assert!(s.normal[0] > 0.99); // the brighter side is towards +u
//! ```

mod edges;
pub(crate) mod fit;
mod nfa;

use geometry::Point2;
use thiserror::Error;

/// A borrowed row-major 8-bit grayscale image: `data[v * stride + u]` is the pixel in column u, row v.
#[derive(Clone, Copy, Debug)]
pub struct GrayView<'a> {
    width: usize,
    height: usize,
    stride: usize,
    data: &'a [u8],
}

impl<'a> GrayView<'a> {
    /// A view of a tightly packed image (`stride == width`).
    pub fn new(width: usize, height: usize, data: &'a [u8]) -> Result<Self, SegmentError> {
        Self::with_stride(width, height, width, data)
    }

    /// A view whose rows start `stride` bytes apart.
    pub fn with_stride(
        width: usize,
        height: usize,
        stride: usize,
        data: &'a [u8],
    ) -> Result<Self, SegmentError> {
        if width < 3 || height < 3 {
            return Err(SegmentError::TooSmall { width, height });
        }
        if stride < width {
            return Err(SegmentError::BadStride { stride, width });
        }
        let too_large = width.checked_mul(height).is_none_or(|n| n >= u32::MAX as usize);
        let needed = (height - 1).checked_mul(stride).and_then(|n| n.checked_add(width));
        let Some(needed) = needed.filter(|_| !too_large) else {
            return Err(SegmentError::TooLarge { width, height });
        };
        if data.len() < needed {
            return Err(SegmentError::BufferTooShort { needed, got: data.len() });
        }
        Ok(Self { width, height, stride, data })
    }

    /// Width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Bytes from one row's start to the next.
    pub(crate) fn stride(&self) -> usize {
        self.stride
    }

    /// The pixels, `data()[v * stride + u]` for column u, row v (at least `(height - 1) stride + width`).
    pub(crate) fn data(&self) -> &'a [u8] {
        self.data
    }

    /// Row `v` (exactly `width` pixels).
    pub fn row(&self, v: usize) -> &'a [u8] {
        &self.data[v * self.stride..v * self.stride + self.width]
    }

    /// The pixels `(u, v), (u + 1, v)` and `(u, v + 1), (u + 1, v + 1)`; None beyond the image.
    #[inline]
    pub(crate) fn quad(&self, u: usize, v: usize) -> Option<[[u8; 2]; 2]> {
        if u + 1 >= self.width || v + 1 >= self.height {
            return None;
        }
        let i = v * self.stride + u;
        let (top, bottom) = (self.data.get(i..i + 2)?, self.data.get(i + self.stride..i + self.stride + 2)?);
        Some([[top[0], top[1]], [bottom[0], bottom[1]]])
    }
}

/// Errors of the segment detector.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum SegmentError {
    /// The image is smaller than 3x3.
    #[error("image is {width}x{height}; the segment detector needs at least 3x3 pixels")]
    TooSmall {
        /// Width in pixels.
        width: usize,
        /// Height in pixels.
        height: usize,
    },
    /// The image is too large for 32-bit pixel indices.
    #[error("image is {width}x{height}; at most 2^32 - 1 pixels are supported")]
    TooLarge {
        /// Width in pixels.
        width: usize,
        /// Height in pixels.
        height: usize,
    },
    /// The row stride is smaller than the width.
    #[error("row stride {stride} is smaller than the width {width}")]
    BadStride {
        /// Stride in bytes.
        stride: usize,
        /// Width in pixels.
        width: usize,
    },
    /// The buffer holds fewer bytes than the image needs.
    #[error("pixel buffer holds {got} bytes, the image needs {needed}")]
    BufferTooShort {
        /// Bytes needed.
        needed: usize,
        /// Bytes given.
        got: usize,
    },
    /// A parameter is out of range.
    #[error("segment parameter `{name}` {what}")]
    BadParameter {
        /// The parameter's field name in [`SegmentParams`].
        name: &'static str,
        /// What is wrong with it.
        what: &'static str,
    },
}

/// Tuning of the detector; the defaults suit 8-bit images with noise up to sigma ~5 gray levels.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SegmentParams {
    /// Smallest gradient magnitude of an edge pixel, gray levels per pixel.
    pub gradient_threshold: f64,
    /// Shortest segment kept, pixels.
    pub min_length: f64,
    /// Largest distance of a sub-pixel edge point from the line being grown, pixels.
    pub fit_tolerance: f64,
    /// Merge two pieces when their directions differ by less than this, degrees.
    pub merge_angle_deg: f64,
    /// ... and the gap between their facing end points is below this, pixels.
    pub merge_gap: f64,
    /// The gradient threshold is raised to this many standard deviations of the Sobel derivative noise, the
    /// noise being estimated from the image (median absolute Laplacian-type response, Immerkaer's mask); 0 turns
    /// the adaptation off.
    pub noise_factor: f64,
    /// Keep a segment when log10 of its number of false alarms is at most this (0: one false alarm per image).
    pub log_eps: f64,
}

impl Default for SegmentParams {
    fn default() -> Self {
        Self {
            gradient_threshold: 5.0,
            min_length: 12.0,
            fit_tolerance: 1.0,
            merge_angle_deg: 3.0,
            merge_gap: 3.0,
            noise_factor: 3.5,
            log_eps: 0.0,
        }
    }
}

impl SegmentParams {
    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), SegmentError> {
        let bad = |name, what| Err(SegmentError::BadParameter { name, what });
        if !(self.gradient_threshold.is_finite() && self.gradient_threshold > 0.0) {
            return bad("gradient_threshold", "must be a positive number of gray levels per pixel");
        }
        if !(self.min_length.is_finite() && self.min_length >= 3.0) {
            return bad("min_length", "must be at least 3 pixels");
        }
        if !(self.fit_tolerance.is_finite() && self.fit_tolerance > 0.0) {
            return bad("fit_tolerance", "must be a positive distance in pixels");
        }
        if !(self.merge_angle_deg.is_finite() && (0.0..45.0).contains(&self.merge_angle_deg)) {
            return bad("merge_angle_deg", "must be in [0, 45) degrees");
        }
        if !(self.merge_gap.is_finite() && self.merge_gap >= 0.0) {
            return bad("merge_gap", "must be a non-negative distance in pixels");
        }
        if !(self.noise_factor.is_finite() && self.noise_factor >= 0.0) {
            return bad("noise_factor", "must be a non-negative number of standard deviations");
        }
        if !self.log_eps.is_finite() {
            return bad("log_eps", "must be a finite number");
        }
        Ok(())
    }
}

/// A detected line segment in pixel coordinates.
///
/// Orientation: walking from `p0` to `p1` with direction `d`, the image gets brighter towards `(-d.y, d.x)`
/// (the right-hand side on screen, where v points down): the gradient polarity is kept.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    /// First end point, pixels.
    pub p0: Point2,
    /// Second end point, pixels.
    pub p1: Point2,
    /// Unit normal of the supporting line, pointing towards the brighter side.
    pub normal: [f64; 2],
    /// Offset of the supporting line: points x on it satisfy `normal . x = offset`.
    pub offset: f64,
    /// Root-mean-square distance of the fitted sub-pixel edge points to the line, pixels.
    pub rms: f64,
    /// Mean gradient magnitude along the segment, gray levels per pixel.
    pub contrast: f64,
    /// log10 of the number of false alarms (more negative: more meaningful).
    pub log_nfa: f64,
}

impl Segment {
    /// Length in pixels.
    pub fn length(&self) -> f64 {
        (self.p1 - self.p0).norm()
    }

    /// Unit direction from `p0` to `p1`.
    pub fn direction(&self) -> [f64; 2] {
        [self.normal[1], -self.normal[0]]
    }

    /// Signed distance of a point from the supporting line (positive on the brighter side), pixels.
    pub fn signed_distance(&self, p: &Point2) -> f64 {
        self.normal[0] * p.x + self.normal[1] * p.y - self.offset
    }

    /// Midpoint, pixels.
    pub fn midpoint(&self) -> Point2 {
        Point2::new(0.5 * (self.p0.x + self.p1.x), 0.5 * (self.p0.y + self.p1.y))
    }
}

/// A reusable segment detector: owns its working buffers, so repeated calls on images of one size allocate
/// nothing beyond the growth of the output vector.
#[derive(Debug, Default)]
pub struct SegmentDetector {
    params: SegmentParams,
    work: edges::EdgeMap,
    fitter: fit::Fitter,
    nfa: nfa::Nfa,
    noise: edges::NoiseWork,
    threshold: f64,
}

impl SegmentDetector {
    /// A detector with the given parameters (checked).
    pub fn new(params: SegmentParams) -> Result<Self, SegmentError> {
        params.validate()?;
        Ok(Self { params, ..Default::default() })
    }

    /// The parameters in use.
    pub fn params(&self) -> &SegmentParams {
        &self.params
    }

    /// Detects the segments of `image` into `out` (cleared first).
    pub fn detect_into(&mut self, image: &GrayView<'_>, out: &mut Vec<Segment>) {
        out.clear();
        let mut threshold = self.params.gradient_threshold;
        if self.params.noise_factor > 0.0 {
            // Sobel derivative noise per component, gray levels per pixel: sigma * sqrt(12) / 8.
            let sigma = edges::noise_sigma(image, &mut self.noise);
            threshold = threshold.max(self.params.noise_factor * sigma * 12f64.sqrt() / 8.0);
        }
        self.threshold = threshold;
        self.work.compute(image, threshold);
        self.nfa.prepare(image.width(), image.height());
        self.fitter.run(&mut self.work, &self.params, &self.nfa, out);
    }

    /// The gradient threshold (gray levels per pixel, Sobel / 8) of the last [`SegmentDetector::detect_into`]
    /// call, after its noise adaptation; 0 before the first call.
    pub fn last_threshold(&self) -> f64 {
        self.threshold
    }

    /// The image noise standard deviation estimated by the detector (gray levels), as used for the threshold.
    pub fn estimate_noise(&mut self, image: &GrayView<'_>) -> f64 {
        edges::noise_sigma(image, &mut self.noise)
    }

    /// Detects the segments of `image`.
    pub fn detect(&mut self, image: &GrayView<'_>) -> Vec<Segment> {
        let mut out = Vec::new();
        self.detect_into(image, &mut out);
        out
    }
}

/// One-shot convenience: detects the segments of a `width x height` row-major 8-bit image with default
/// parameters.
pub fn detect_segments(width: usize, height: usize, data: &[u8]) -> Result<Vec<Segment>, SegmentError> {
    let view = GrayView::new(width, height, data)?;
    let mut det = SegmentDetector::new(SegmentParams::default())?;
    Ok(det.detect(&view))
}

/// A segment from `a` to `b` with plausible fit statistics, for the unit tests of the stages that consume
/// segments (the brighter side does not matter there).
#[cfg(test)]
pub(crate) fn test_segment(a: [f64; 2], b: [f64; 2]) -> Segment {
    let l = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
    let d = [(b[0] - a[0]) / l, (b[1] - a[1]) / l];
    let normal = [-d[1], d[0]];
    Segment {
        p0: Point2::new(a[0], a[1]),
        p1: Point2::new(b[0], b[1]),
        normal,
        offset: normal[0] * a[0] + normal[1] * a[1],
        rms: 0.0,
        contrast: 50.0,
        log_nfa: -10.0,
    }
}

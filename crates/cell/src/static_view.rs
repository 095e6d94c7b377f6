//! The static object seen over several frames of the fixed camera, fused into one image before it is
//! localized.
//!
//! The camera does not move and the object stands still, so every frame shows the same view under fresh
//! sensor noise (and, while the arm moves, partly hidden by the gripper). The per-pixel temporal median of
//! `m` frames keeps the view and divides the noise's variance by about `(2m − 2 + π)/π` (the median of `m`
//! Gaussian samples, [`median_noise_factor`]); a pixel hidden in fewer than half of the frames keeps the
//! object's value. The vertices and edges found in the fused image are then `median_noise_factor(m)` times
//! less noisy, and so is the localization's `s*`; a bias of the view (the same in every frame) stays.

use vision::GrayImage;

/// The most frames fused (a few seconds at 25 Hz; beyond it the noise left is far below the edges' bias).
pub const MAX_FRAMES: usize = 64;

/// Why frames cannot be fused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum FuseError {
    /// No frame, or more than [`MAX_FRAMES`].
    #[error("frames to fuse: need 1 to {MAX_FRAMES}, got {0}")]
    FrameCount(usize),
    /// A frame's size differs from the first one's.
    #[error("frame {index} is {width}x{height}, the first one {first_width}x{first_height}")]
    SizeMismatch {
        /// The frame's index.
        index: usize,
        /// Its width (px).
        width: usize,
        /// Its height (px).
        height: usize,
        /// The first frame's width (px).
        first_width: usize,
        /// The first frame's height (px).
        first_height: usize,
    },
}

/// The per-pixel median of `frames` (all of one size): the middle value for an odd count, the rounded mean
/// of the two middle values for an even one. One frame is returned as it is.
pub fn temporal_median(frames: &[&GrayImage]) -> Result<GrayImage, FuseError> {
    let (first, m) = match frames {
        [] => return Err(FuseError::FrameCount(0)),
        [f, ..] if frames.len() <= MAX_FRAMES => (*f, frames.len()),
        _ => return Err(FuseError::FrameCount(frames.len())),
    };
    let (w, h) = (first.width(), first.height());
    for (index, f) in frames.iter().enumerate() {
        if f.width() != w || f.height() != h {
            return Err(FuseError::SizeMismatch {
                index,
                width: f.width(),
                height: f.height(),
                first_width: w,
                first_height: h,
            });
        }
    }
    let mut out = first.clone();
    if m == 1 {
        return Ok(out);
    }
    let mut column = [0u8; MAX_FRAMES];
    for (i, o) in out.data_mut().iter_mut().enumerate() {
        for (c, f) in column.iter_mut().zip(frames) {
            *c = f.data()[i];
        }
        let v = &mut column[..m];
        v.sort_unstable();
        *o = if m % 2 == 1 {
            v[m / 2]
        } else {
            (u16::from(v[m / 2 - 1]) + u16::from(v[m / 2])).div_ceil(2) as u8
        };
    }
    Ok(out)
}

/// The standard deviation of the median of `m` independent Gaussian samples relative to one sample's:
/// `√(π / (2m − 2 + π))` (1 for one frame; within 2% of the exact order statistic for odd `m` from 3 on,
/// 5-7% off it for even `m` of 4-6, whose median averages the two middle samples; `√(π / 2m)` for large
/// `m`, the median's asymptotic efficiency `2/π`). `m = 0` counts as one frame.
pub fn median_noise_factor(m: usize) -> f64 {
    let m = m.max(1) as f64;
    (std::f64::consts::PI / (2.0 * m - 2.0 + std::f64::consts::PI)).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    /// A frame of a gray ramp plus Gaussian noise of `sigma` gray levels, rounded to 8 bits.
    fn noisy_ramp(w: usize, h: usize, sigma: f64, rng: &mut ChaCha8Rng) -> GrayImage {
        let n = Normal::new(0.0, sigma).unwrap();
        let data = (0..w * h)
            .map(|i| (60.0 + (i % w) as f64 + n.sample(rng)).round().clamp(0.0, 255.0) as u8)
            .collect();
        GrayImage::from_vec(w, h, data).unwrap()
    }

    /// The RMS difference of `a` from the noise-free ramp (gray levels).
    fn rms_from_ramp(a: &GrayImage) -> f64 {
        let w = a.width();
        let ss: f64 =
            a.data().iter().enumerate().map(|(i, &v)| (f64::from(v) - (60.0 + (i % w) as f64)).powi(2)).sum();
        (ss / a.data().len() as f64).sqrt()
    }

    #[test]
    fn the_median_of_noisy_frames_has_the_predicted_noise() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let sigma = 6.0;
        for m in [1usize, 3, 4, 5, 9] {
            let frames: Vec<GrayImage> = (0..m).map(|_| noisy_ramp(100, 100, sigma, &mut rng)).collect();
            let refs: Vec<&GrayImage> = frames.iter().collect();
            let fused = temporal_median(&refs).unwrap();
            // The 8-bit rounding adds 1/12 gray level² of its own.
            let measured = rms_from_ramp(&fused);
            let predicted = (median_noise_factor(m).powi(2) * sigma * sigma + 1.0 / 12.0).sqrt();
            let tolerance = if m % 2 == 0 { 0.12 } else { 0.04 };
            assert!((measured / predicted - 1.0).abs() < tolerance, "m {m}: {measured} against {predicted}");
        }
        assert_eq!(median_noise_factor(1), 1.0);
        assert!((median_noise_factor(1000) / (std::f64::consts::PI / 2000.0).sqrt() - 1.0).abs() < 1e-3);
    }

    #[test]
    fn a_pixel_hidden_in_fewer_than_half_of_the_frames_keeps_its_value() {
        let mut frames: Vec<GrayImage> = (0..7).map(|_| GrayImage::filled(8, 4, 100)).collect();
        // An occluder passing over columns 2..6, one frame each, and over pixel (0, 0) in 3 of 7 frames.
        for (f, u) in frames.iter_mut().zip(2..6) {
            f.set(u, 1, 250);
        }
        for f in frames.iter_mut().take(3) {
            f.set(0, 0, 10);
        }
        let refs: Vec<&GrayImage> = frames.iter().collect();
        assert_eq!(temporal_median(&refs).unwrap(), GrayImage::filled(8, 4, 100));
        // Hidden in 4 of 7: the occluder wins.
        frames[3].set(0, 0, 10);
        let refs: Vec<&GrayImage> = frames.iter().collect();
        assert_eq!(temporal_median(&refs).unwrap().get(0, 0), 10);
    }

    #[test]
    fn bad_frame_sets_are_refused() {
        assert_eq!(temporal_median(&[]), Err(FuseError::FrameCount(0)));
        let a = GrayImage::filled(4, 3, 1);
        let b = GrayImage::filled(3, 4, 1);
        assert!(matches!(temporal_median(&[&a, &b]), Err(FuseError::SizeMismatch { index: 1, .. })));
        let many = vec![&a; MAX_FRAMES + 1];
        assert_eq!(temporal_median(&many), Err(FuseError::FrameCount(MAX_FRAMES + 1)));
        assert_eq!(temporal_median(&vec![&a; MAX_FRAMES]).unwrap(), a);
        // Even counts: the rounded mean of the two middle values.
        let c = GrayImage::filled(4, 3, 4);
        assert_eq!(temporal_median(&[&a, &c]).unwrap(), GrayImage::filled(4, 3, 3));
    }
}

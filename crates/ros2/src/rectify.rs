//! The pinhole image of a distorted camera's frame, by a precomputed map: each output pixel `(u, v)`
//! takes the input at the pixel the distorted camera sees for it (`Camera::distort`), bilinearly
//! interpolated with 8-bit weights; samples beyond the image take the nearest border pixel. The map is
//! built once per calibration and image size, so a frame costs one pass of 4 taps per pixel. The cell
//! runtime then finds, tracks and servos on ideal pinhole pixels, as the servo's model assumes.

use crate::camera::Camera;
use geometry::Point2;
use vision::GrayImage;

/// One output pixel: the top-left input index and the horizontal and vertical weights (1/256).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Tap {
    index: u32,
    right: u16,
    down: u16,
    fx: u16,
    fy: u16,
}

/// The undistortion map of one camera and image size.
#[derive(Debug, Clone, PartialEq)]
pub struct Rectifier {
    camera: Camera,
    width: usize,
    height: usize,
    taps: Vec<Tap>,
}

impl Rectifier {
    /// The map for `camera` and `width × height` frames.
    pub fn new(camera: &Camera, width: usize, height: usize) -> Self {
        let mut taps = Vec::with_capacity(width * height);
        let (wmax, hmax) = (width.saturating_sub(1) as f64, height.saturating_sub(1) as f64);
        for v in 0..height {
            for u in 0..width {
                let s = camera.distort(&Point2::new(u as f64, v as f64));
                let x = if s.x.is_finite() { s.x.clamp(0.0, wmax) } else { 0.0 };
                let y = if s.y.is_finite() { s.y.clamp(0.0, hmax) } else { 0.0 };
                let (x0, y0) = (x.floor() as usize, y.floor() as usize);
                taps.push(Tap {
                    index: (y0 * width + x0) as u32,
                    right: u16::from(x0 + 1 < width),
                    down: u16::from(y0 + 1 < height),
                    fx: ((x - x0 as f64) * 256.0).round() as u16,
                    fy: ((y - y0 as f64) * 256.0).round() as u16,
                });
            }
        }
        Self { camera: *camera, width, height, taps }
    }

    /// Whether this map is for `camera` and this frame size.
    pub fn fits(&self, camera: &Camera, width: usize, height: usize) -> bool {
        self.camera == *camera && self.width == width && self.height == height
    }

    /// The pinhole image of `src` (of the map's size) into `dst` (resized as needed).
    pub fn apply(&self, src: &GrayImage, dst: &mut GrayImage) {
        if dst.width() != self.width || dst.height() != self.height {
            *dst = GrayImage::filled(self.width, self.height, 0);
        }
        let s = src.data();
        let w = self.width;
        for (out, t) in dst.data_mut().iter_mut().zip(&self.taps) {
            let i = t.index as usize;
            let (r, d) = (t.right as usize, t.down as usize * w);
            let (fx, fy) = (u32::from(t.fx), u32::from(t.fy));
            let top = u32::from(s[i]) * (256 - fx) + u32::from(s[i + r]) * fx;
            let bottom = u32::from(s[i + d]) * (256 - fx) + u32::from(s[i + d + r]) * fx;
            *out = ((top * (256 - fy) + bottom * fy + 32768) >> 16) as u8;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use geometry::Intrinsics;

    fn camera() -> Camera {
        Camera {
            intrinsics: Intrinsics::new(200.0, 200.0, 79.5, 59.5, 160, 120),
            d: [-0.25, 0.05, 0.001, -0.001, 0.0],
        }
    }

    /// A gray ramp in u and v: bilinear interpolation reproduces it exactly, so the output at a pixel is
    /// the ramp at its distorted position.
    #[test]
    fn a_ramp_is_sampled_at_the_distorted_positions() {
        let (w, h) = (160, 120);
        let mut src = GrayImage::filled(w, h, 0);
        for v in 0..h {
            for u in 0..w {
                src.set(u, v, (u + v) as u8);
            }
        }
        let c = camera();
        let r = Rectifier::new(&c, w, h);
        assert!(r.fits(&c, w, h) && !r.fits(&c, w, h + 1));
        let mut dst = GrayImage::filled(1, 1, 0);
        r.apply(&src, &mut dst);
        for (u, v) in [(10, 10), (80, 60), (150, 20), (40, 110)] {
            let s = c.distort(&Point2::new(u as f64, v as f64));
            let want = (s.x.clamp(0.0, 159.0) + s.y.clamp(0.0, 119.0)).round();
            assert!(
                (f64::from(dst.get(u, v)) - want).abs() <= 1.0,
                "({u}, {v}): {} vs {want}",
                dst.get(u, v)
            );
        }
    }

    #[test]
    fn without_distortion_it_is_the_identity() {
        let mut src = GrayImage::filled(7, 5, 0);
        for (i, p) in src.data_mut().iter_mut().enumerate() {
            *p = (i * 7) as u8;
        }
        let c = Camera::pinhole(Intrinsics::new(10.0, 10.0, 3.0, 2.0, 7, 5));
        let mut dst = GrayImage::filled(7, 5, 0);
        Rectifier::new(&c, 7, 5).apply(&src, &mut dst);
        assert_eq!(dst, src);
    }
}

//! The pinhole image of a distorted one: every pixel of the output shows what the camera with the same `K`
//! and no lens distortion would see there, so that straight 3-D edges image as straight segments.

use crate::segments::GrayView;
use geometry::Point2;
use geometry::camera::Intrinsics;

/// The undistorted image (same size, row-major, no padding): the output pixel `(u, v)` takes the input at
/// `k.distort_pixel((u, v))`, interpolated bilinearly; samples beyond the image take the nearest border pixel.
/// A copy of the input when `k` has no distortion.
pub fn undistort_image(image: &GrayView<'_>, k: &Intrinsics) -> Vec<u8> {
    let (w, h) = (image.width(), image.height());
    let mut out = Vec::with_capacity(w * h);
    if !k.is_distorted() {
        for v in 0..h {
            out.extend_from_slice(&image.row(v)[..w]);
        }
        return out;
    }
    let at = |x: usize, y: usize| image.row(y)[x] as f64;
    for v in 0..h {
        for u in 0..w {
            let s = k.distort_pixel(&Point2::new(u as f64, v as f64));
            let x = s.x.clamp(0.0, (w - 1) as f64);
            let y = s.y.clamp(0.0, (h - 1) as f64);
            let (x0, y0) = (x.floor() as usize, y.floor() as usize);
            let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
            let (fx, fy) = (x - x0 as f64, y - y0 as f64);
            let top = at(x0, y0) * (1.0 - fx) + at(x1, y0) * fx;
            let bottom = at(x0, y1) * (1.0 - fx) + at(x1, y1) * fx;
            out.push((top * (1.0 - fy) + bottom * fy).round().clamp(0.0, 255.0) as u8);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use geometry::Distortion;

    #[test]
    fn a_dot_moves_to_its_pinhole_position() {
        let (w, h) = (160usize, 120usize);
        let k = Intrinsics::centred(150.0, w as u32, h as u32).with_distortion(Distortion {
            k1: -0.3,
            p1: 0.002,
            ..Distortion::NONE
        });
        // A bright 3x3 dot drawn where the distorted camera sees the pinhole point (40, 30).
        let seen = k.distort_pixel(&Point2::new(40.0, 30.0));
        let mut img = vec![20u8; w * h];
        let (cu, cv) = (seen.x.round() as usize, seen.y.round() as usize);
        for dv in 0..3 {
            for du in 0..3 {
                img[(cv + dv - 1) * w + cu + du - 1] = 220;
            }
        }
        let out = undistort_image(&GrayView::new(w, h, &img).unwrap(), &k);
        let (mut sx, mut sy, mut sw) = (0.0, 0.0, 0.0);
        for v in 0..h {
            for u in 0..w {
                let g = out[v * w + u] as f64 - 20.0;
                (sx, sy, sw) = (sx + g * u as f64, sy + g * v as f64, sw + g);
            }
        }
        let centroid = Point2::new(sx / sw, sy / sw);
        let expect = k.undistort_pixel(&Point2::new(cu as f64, cv as f64)).unwrap();
        assert!((centroid - expect).norm() < 0.3, "{centroid} vs {expect}");
        assert!((centroid - Point2::new(40.0, 30.0)).norm() < 1.0);
        let plain = undistort_image(&GrayView::new(w, h, &img).unwrap(), &k.pinhole());
        assert_eq!(plain, img);
    }
}

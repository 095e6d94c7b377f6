//! `sensor_msgs/CameraInfo` as the controller's camera: the pinhole intrinsics from `k` and the plumb-bob
//! distortion `d = [k1, k2, t1, t2, k3]` (Brown–Conrady, as OpenCV and ROS `camera_calibration`), used to
//! map measured (distorted) pixels to the ideal pinhole pixels the servo's model assumes.

use crate::msg::CameraInfo;
use geometry::{Intrinsics, Point2};

/// Why a `CameraInfo` cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CameraInfoError {
    /// `k` is not a pinhole intrinsic matrix.
    #[error("camera_info.k is not an intrinsic matrix (fx, fy > 0, k[3] = k[6] = k[7] = 0, k[8] = 1): {0:?}")]
    BadK([f64; 9]),
    /// A distortion model other than plumb-bob with non-zero coefficients.
    #[error("camera_info distortion model `{0}` is not supported; give plumb_bob or zero coefficients")]
    Model(String),
    /// Not finite, or more than 5 plumb-bob coefficients.
    #[error("camera_info.d must be at most 5 finite plumb_bob coefficients, got {0:?}")]
    BadD(Vec<f64>),
}

/// A calibrated camera: pinhole intrinsics and plumb-bob distortion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// The pinhole intrinsics (pixels).
    pub intrinsics: Intrinsics,
    /// `[k1, k2, t1, t2, k3]`, all zero without distortion.
    pub d: [f64; 5],
}

impl Camera {
    /// A distortion-free camera.
    pub fn pinhole(intrinsics: Intrinsics) -> Self {
        Self { intrinsics, d: [0.0; 5] }
    }

    /// The camera of a `CameraInfo` (`width`/`height` of 0 are taken from `image_size`).
    pub fn from_info(info: &CameraInfo, image_size: (u32, u32)) -> Result<Self, CameraInfoError> {
        let k = info.k;
        let ok = k.iter().all(|x| x.is_finite())
            && k[0] > 0.0
            && k[4] > 0.0
            && k[3] == 0.0
            && k[6] == 0.0
            && k[7] == 0.0
            && (k[8] - 1.0).abs() < 1e-9;
        if !ok {
            return Err(CameraInfoError::BadK(k));
        }
        if info.d.iter().any(|x| !x.is_finite()) {
            return Err(CameraInfoError::BadD(info.d.clone()));
        }
        let zero = info.d.iter().all(|&x| x == 0.0);
        if !zero && info.distortion_model != "plumb_bob" {
            return Err(CameraInfoError::Model(info.distortion_model.clone()));
        }
        if !zero && info.d.len() > 5 {
            return Err(CameraInfoError::BadD(info.d.clone()));
        }
        let mut d = [0.0; 5];
        if !zero {
            d[..info.d.len()].copy_from_slice(&info.d);
        }
        let (w, h) = if info.width > 0 && info.height > 0 { (info.width, info.height) } else { image_size };
        let intrinsics = Intrinsics { skew: k[1], ..Intrinsics::new(k[0], k[4], k[2], k[5], w, h) };
        Ok(Self { intrinsics, d })
    }

    /// Whether the camera has distortion.
    pub fn is_distorted(&self) -> bool {
        self.d.iter().any(|&x| x != 0.0)
    }

    fn normalized(&self, p: &Point2) -> (f64, f64) {
        let k = &self.intrinsics;
        let y = (p.y - k.cy) / k.fy;
        ((p.x - k.cx - k.skew * y) / k.fx, y)
    }

    fn pixel_of(&self, x: f64, y: f64) -> Point2 {
        let k = &self.intrinsics;
        Point2::new(k.fx * x + k.skew * y + k.cx, k.fy * y + k.cy)
    }

    /// The plumb-bob model: an ideal normalized point to its distorted normalized point.
    fn distort_normalized(&self, x: f64, y: f64) -> (f64, f64) {
        let [k1, k2, t1, t2, k3] = self.d;
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        (
            x * radial + 2.0 * t1 * x * y + t2 * (r2 + 2.0 * x * x),
            y * radial + t1 * (r2 + 2.0 * y * y) + 2.0 * t2 * x * y,
        )
    }

    /// An ideal pinhole pixel to the pixel the distorted camera sees.
    pub fn distort(&self, p: &Point2) -> Point2 {
        let (x, y) = self.normalized(p);
        let (xd, yd) = self.distort_normalized(x, y);
        self.pixel_of(xd, yd)
    }

    /// A measured (distorted) pixel to the ideal pinhole pixel: the plumb-bob model inverted by fixed-point
    /// iteration (as OpenCV's `undistortPoints`), 20 iterations at most, to 1e-12 in normalized units.
    pub fn undistort(&self, p: &Point2) -> Point2 {
        if !self.is_distorted() {
            return *p;
        }
        let (xd, yd) = self.normalized(p);
        let (mut x, mut y) = (xd, yd);
        for _ in 0..20 {
            let (fx, fy) = self.distort_normalized(x, y);
            let (ex, ey) = (xd - fx, yd - fy);
            x += ex;
            y += ey;
            if ex.abs().max(ey.abs()) < 1e-12 {
                break;
            }
        }
        self.pixel_of(x, y)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn info(k: [f64; 9], model: &str, d: Vec<f64>) -> CameraInfo {
        CameraInfo { width: 640, height: 480, distortion_model: model.into(), d, k, ..Default::default() }
    }

    const K: [f64; 9] = [800.0, 0.5, 320.0, 0.0, 790.0, 240.0, 0.0, 0.0, 1.0];

    #[test]
    fn k_gives_the_intrinsics() {
        let c = Camera::from_info(&info(K, "plumb_bob", vec![0.0; 5]), (1, 1)).unwrap();
        let i = c.intrinsics;
        assert_eq!(
            (i.fx, i.fy, i.cx, i.cy, i.skew, i.width, i.height),
            (800.0, 790.0, 320.0, 240.0, 0.5, 640, 480)
        );
        assert!(!c.is_distorted());
        // A pixel maps through K^-1 then K back to itself.
        let p = Point2::new(100.0, 400.0);
        let (x, y) = c.normalized(&p);
        assert!((c.pixel_of(x, y) - p).norm() < 1e-12);
        // Unknown model with zero coefficients: fine; with coefficients: an error.
        assert!(Camera::from_info(&info(K, "equidistant", vec![]), (1, 1)).is_ok());
        assert!(matches!(
            Camera::from_info(&info(K, "equidistant", vec![0.1]), (1, 1)),
            Err(CameraInfoError::Model(_))
        ));
        let mut bad = K;
        bad[8] = 0.0;
        assert!(matches!(
            Camera::from_info(&info(bad, "plumb_bob", vec![]), (1, 1)),
            Err(CameraInfoError::BadK(_))
        ));
        assert!(Camera::from_info(&info(K, "plumb_bob", vec![f64::NAN]), (1, 1)).is_err());
    }

    #[test]
    fn distortion_follows_the_plumb_bob_formula() {
        // k1 only: a normalized point (0.5, 0) moves radially to 0.5 (1 + k1 0.25).
        let c = Camera::from_info(&info(K, "plumb_bob", vec![0.2]), (1, 1)).unwrap();
        let ideal = c.pixel_of(0.5, 0.0);
        let seen = c.distort(&ideal);
        assert!((seen - c.pixel_of(0.5 * (1.0 + 0.2 * 0.25), 0.0)).norm() < 1e-9);
    }

    proptest! {
        #[test]
        fn undistort_inverts_distort(
            u in 0.0..640.0f64, v in 0.0..480.0f64,
            k1 in -0.3..0.3f64, k2 in -0.1..0.1f64, t1 in -0.01..0.01f64, t2 in -0.01..0.01f64,
            k3 in -0.05..0.05f64,
        ) {
            let c = Camera::from_info(&info(K, "plumb_bob", vec![k1, k2, t1, t2, k3]), (1, 1)).unwrap();
            let p = Point2::new(u, v);
            let back = c.undistort(&c.distort(&p));
            prop_assert!((back - p).norm() < 1e-6, "{p} -> {back}");
        }
    }
}

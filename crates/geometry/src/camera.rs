//! Cameras: pinhole intrinsics with optional lens distortion, projection and back-projection, and the 3×4
//! projective camera with its RQ decomposition into `K [R | t]`.

use crate::distortion::Distortion;
use crate::{Mat3, Point2, Point3, Vec3};
use nalgebra::{Matrix3x4, Vector4};

/// Reasons a camera cannot do what was asked.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CameraError {
    /// The point is on or behind the camera's focal plane (`z ≤ 0`, metres).
    #[error("the point is not in front of the camera (z = {0})")]
    BehindCamera(f64),
    /// A parameter is NaN or infinite, or a focal length is not positive.
    #[error("invalid intrinsics: {0}")]
    InvalidIntrinsics(&'static str),
    /// The left 3×3 block of a 3×4 camera is singular: the camera centre is at infinity.
    #[error("the 3x4 camera is not finite (its left 3x3 block is singular)")]
    NotFinite,
}

/// Whether a camera-frame point can be projected: its depth `z` (metres) is positive and finite. The one
/// depth rule of every projection in the workspace ([`Intrinsics::project`], [`Intrinsics::project_pinhole`],
/// [`ProjectiveCamera::project_in_front`]).
#[inline]
#[allow(clippy::eq_op)] // `z − z` on purpose: the finiteness test below.
pub fn in_front(z: f64) -> bool {
    // Two floating-point comparisons: `z − z` is 0 exactly for a finite `z` and NaN for ±∞ and NaN (NaN fails
    // both). Written `z < ∞` (or `is_finite`), the test compiled to a bit test of about 17 integer
    // instructions.
    z > 0.0 && z - z == 0.0
}

/// The normalized image coordinates `(x/z, y/z)` of a camera-frame point [`in_front`] of the camera.
#[inline]
pub fn normalized(p_camera: &Point3) -> Result<(f64, f64), CameraError> {
    if !in_front(p_camera.z) {
        return Err(CameraError::BehindCamera(p_camera.z));
    }
    Ok((p_camera.x / p_camera.z, p_camera.y / p_camera.z))
}

/// Intrinsics: `u = fx x_d + skew y_d + cx`, `v = fy y_d + cy` (pixels), with `(x_d, y_d)` the normalized
/// coordinates `(x/z, y/z)` after the lens [`Distortion`] (none by default: a pinhole camera), and the image
/// size. [`Self::normalize`] and [`Self::denormalize`] are the pinhole part only; [`Self::project`],
/// [`Self::backproject`] and [`Self::ray`] include the distortion; [`Self::undistort_pixel`] maps a seen
/// pixel to the pixel a pinhole camera with the same `K` would see.
///
/// As JSON: `{"fx", "fy", "cx", "cy", "skew" (0 when absent), "width" (640), "height" (480), "distortion"
/// (none)}`; unknown keys are refused, so a typo names the key.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Intrinsics {
    /// Focal length along u, pixels (the paper's `a_u`).
    pub fx: f64,
    /// Focal length along v, pixels (the paper's `a_v`).
    pub fy: f64,
    /// Principal point u, pixels.
    pub cx: f64,
    /// Principal point v, pixels.
    pub cy: f64,
    /// Skew, pixels (zero for square-pixel sensors).
    #[serde(default)]
    pub skew: f64,
    /// Image width, pixels.
    #[serde(default = "default_width")]
    pub width: u32,
    /// Image height, pixels.
    #[serde(default = "default_height")]
    pub height: u32,
    /// Lens distortion (OpenCV's `k1, k2, p1, p2, k3`); none when absent.
    #[serde(default, skip_serializing_if = "Distortion::is_none")]
    pub distortion: Distortion,
}

fn default_width() -> u32 {
    640
}
fn default_height() -> u32 {
    480
}

impl Intrinsics {
    /// Intrinsics with zero skew for a `width × height` image.
    pub fn new(fx: f64, fy: f64, cx: f64, cy: f64, width: u32, height: u32) -> Self {
        Self { fx, fy, cx, cy, skew: 0.0, width, height, distortion: Distortion::NONE }
    }

    /// The same intrinsics with lens distortion `d`.
    pub fn with_distortion(self, d: Distortion) -> Self {
        Self { distortion: d, ..self }
    }

    /// Square pixels with focal length `f` and the principal point at the image centre
    /// `((w − 1)/2, (h − 1)/2)`.
    pub fn centred(f: f64, width: u32, height: u32) -> Self {
        let (cx, cy) = image_centre(width, height);
        Self::new(f, f, cx, cy, width, height)
    }

    /// Checks that every parameter is finite and the focal lengths are positive.
    pub fn validate(&self) -> Result<(), CameraError> {
        if ![self.fx, self.fy, self.cx, self.cy, self.skew].iter().all(|v| v.is_finite()) {
            return Err(CameraError::InvalidIntrinsics("a parameter is not finite"));
        }
        if self.fx <= 0.0 || self.fy <= 0.0 {
            return Err(CameraError::InvalidIntrinsics("focal lengths must be positive"));
        }
        if !self.distortion.is_finite() {
            return Err(CameraError::InvalidIntrinsics("a distortion coefficient is not finite"));
        }
        Ok(())
    }

    /// The calibration matrix `K = [[fx, skew, cx], [0, fy, cy], [0, 0, 1]]`.
    pub fn matrix(&self) -> Mat3 {
        Mat3::new(self.fx, self.skew, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0)
    }

    /// Intrinsics from an upper-triangular `K` (scaled so that `K[2,2] = 1`) and an image size (no
    /// distortion).
    pub fn from_matrix(k: &Mat3, width: u32, height: u32) -> Self {
        let k = k / k[(2, 2)];
        let (fx, fy, cx, cy) = (k[(0, 0)], k[(1, 1)], k[(0, 2)], k[(1, 2)]);
        Self { skew: k[(0, 1)], ..Self::new(fx, fy, cx, cy, width, height) }
    }

    /// Whether the camera has lens distortion.
    #[inline]
    pub fn is_distorted(&self) -> bool {
        !self.distortion.is_none()
    }

    /// The seen pixel of a pinhole pixel (the pixel `K (x, y, 1)` of the same ray, without distortion).
    #[inline]
    pub fn distort_pixel(&self, pinhole: &Point2) -> Point2 {
        if !self.is_distorted() {
            return *pinhole;
        }
        let (x, y) = self.normalize(pinhole);
        let (xd, yd) = self.distortion.distort(x, y);
        self.denormalize(xd, yd)
    }

    /// The pinhole pixel of a seen pixel (inverse of [`Self::distort_pixel`]); `None` beyond the lens's usable
    /// field, where the distortion model folds back.
    #[inline]
    pub fn undistort_pixel(&self, seen: &Point2) -> Option<Point2> {
        if !self.is_distorted() {
            return Some(*seen);
        }
        let (xd, yd) = self.normalize(seen);
        let (x, y) = self.distortion.undistort(xd, yd)?;
        Some(self.denormalize(x, y))
    }

    /// The same intrinsics without distortion (the pinhole camera of [`Self::undistort_pixel`]).
    pub fn pinhole(&self) -> Self {
        Self { distortion: Distortion::NONE, ..*self }
    }

    /// Pixel of normalized image coordinates `(x̄, ȳ) = (x/z, y/z)` through the pinhole part (no distortion).
    #[inline]
    pub fn denormalize(&self, xn: f64, yn: f64) -> Point2 {
        Point2::new(self.fx * xn + self.skew * yn + self.cx, self.fy * yn + self.cy)
    }

    /// Normalized image coordinates of a pixel through the pinhole part (inverse of [`Self::denormalize`]).
    #[inline]
    pub fn normalize(&self, pixel: &Point2) -> (f64, f64) {
        let yn = (pixel.y - self.cy) / self.fy;
        let xn = (pixel.x - self.cx - self.skew * yn) / self.fx;
        (xn, yn)
    }

    /// Projects a point in the camera frame (metres) to pixels, distortion included; an error unless it is
    /// [`in_front`] of the camera.
    #[inline]
    pub fn project(&self, p_camera: &Point3) -> Result<Point2, CameraError> {
        let (x, y) = normalized(p_camera)?;
        let (x, y) = self.distortion.distort(x, y);
        Ok(self.denormalize(x, y))
    }

    /// Projects a point in the camera frame (metres) through the pinhole part only (no distortion: the
    /// undistorted image the servo loop and the camera fits work in); an error unless it is [`in_front`].
    #[inline]
    pub fn project_pinhole(&self, p_camera: &Point3) -> Result<Point2, CameraError> {
        let (x, y) = normalized(p_camera)?;
        Ok(self.denormalize(x, y))
    }

    /// Undistorted normalized coordinates of a seen pixel (the pinhole ones beyond the lens's usable field).
    fn ray_coordinates(&self, pixel: &Point2) -> (f64, f64) {
        let (xd, yd) = self.normalize(pixel);
        self.distortion.undistort(xd, yd).unwrap_or((xd, yd))
    }

    /// The camera-frame point at depth `z` (metres, along the optical axis) seen at `pixel` (distortion
    /// removed).
    pub fn backproject(&self, pixel: &Point2, z: f64) -> Point3 {
        let (xn, yn) = self.ray_coordinates(pixel);
        Point3::new(xn * z, yn * z, z)
    }

    /// The unit ray through a seen pixel, in the camera frame (distortion removed).
    pub fn ray(&self, pixel: &Point2) -> Vec3 {
        let (xn, yn) = self.ray_coordinates(pixel);
        Vec3::new(xn, yn, 1.0).normalize()
    }

    /// Whether a pixel lies inside the image, at least `margin` pixels from its border.
    pub fn contains(&self, pixel: &Point2, margin: f64) -> bool {
        let (w, h) = (self.width as f64, self.height as f64);
        pixel.x >= -0.5 + margin
            && pixel.y >= -0.5 + margin
            && pixel.x <= w - 0.5 - margin
            && pixel.y <= h - 0.5 - margin
    }

    /// Distance of a pixel to the nearest image border (negative when outside), pixels.
    pub fn border_margin(&self, pixel: &Point2) -> f64 {
        let (w, h) = (self.width as f64, self.height as f64);
        (pixel.x + 0.5).min(pixel.y + 0.5).min(w - 0.5 - pixel.x).min(h - 0.5 - pixel.y)
    }
}

/// The centre of a `width × height` image, `((w − 1)/2, (h − 1)/2)` (pixel centres at integers).
pub fn image_centre(width: u32, height: u32) -> (f64, f64) {
    ((width as f64 - 1.0) / 2.0, (height as f64 - 1.0) / 2.0)
}

/// A 3×4 projective camera `x ∝ M X` acting on homogeneous 4-vectors (object or projective coordinates).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProjectiveCamera {
    /// The 3×4 matrix, defined up to scale.
    pub matrix: Matrix3x4<f64>,
}

/// The parts of a finite camera `M = λ K [R | t]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraParts {
    /// Upper-triangular calibration, positive diagonal, `K[2,2] = 1`.
    pub k: Mat3,
    /// Rotation of `camera_T_world` (det +1).
    pub rotation: Mat3,
    /// Translation of `camera_T_world`, metres (in the world's units).
    pub translation: Vec3,
}

impl ProjectiveCamera {
    /// The camera `K [R | t]` of intrinsics and `camera_T_world = (R, t)`.
    pub fn from_parts(k: &Mat3, camera_T_world: &crate::Pose) -> Self {
        let rt = camera_T_world.to_homogeneous().fixed_view::<3, 4>(0, 0).into_owned();
        Self { matrix: k * rt }
    }

    /// The camera scaled so that its left 3×3 block has a positive determinant and its last row's first
    /// three entries have unit norm (then `M X` has third coordinate = depth for a Euclidean `M`).
    pub fn normalized(&self) -> Self {
        let a = self.matrix.fixed_view::<3, 3>(0, 0).into_owned();
        let s = a.determinant().signum();
        let n = self.matrix.fixed_view::<1, 3>(2, 0).norm();
        let s = if s == 0.0 { 1.0 } else { s };
        Self { matrix: self.matrix * (s / n) }
    }

    /// Projects a homogeneous 4-vector to pixels; an error when it maps to (or behind) infinity.
    #[inline]
    pub fn project_h(&self, x: &Vector4<f64>) -> Result<Point2, CameraError> {
        let p = self.matrix * x;
        if p.z.abs() < 1e-300 || !p.z.is_finite() {
            return Err(CameraError::BehindCamera(p.z));
        }
        Ok(Point2::new(p.x / p.z, p.y / p.z))
    }

    /// Projects a Euclidean point (homogeneous coordinate 1).
    #[inline]
    pub fn project(&self, x: &Point3) -> Result<Point2, CameraError> {
        self.project_h(&x.to_homogeneous())
    }

    /// Projects a Euclidean point seen in front of a [`Self::normalized`] camera (whose third coordinate is
    /// then the depth): an error unless that coordinate is [`in_front`].
    #[inline]
    pub fn project_in_front(&self, x: &Point3) -> Result<Point2, CameraError> {
        let p = self.matrix * x.to_homogeneous();
        if !in_front(p.z) {
            return Err(CameraError::BehindCamera(p.z));
        }
        Ok(Point2::new(p.x / p.z, p.y / p.z))
    }

    /// RQ decomposition `M = λ K [R | t]` of a finite camera, with `K` upper triangular, positive diagonal
    /// and `K[2,2] = 1`, and `R` a rotation. The sign of `λ` is chosen so that `det R = +1`.
    pub fn decompose(&self) -> Result<CameraParts, CameraError> {
        let m = self.normalized().matrix;
        if m.iter().any(|v| !v.is_finite()) {
            return Err(CameraError::NotFinite);
        }
        let a = m.fixed_view::<3, 3>(0, 0).into_owned();
        if a.determinant().abs() < 1e-14 * a.norm().powi(3) {
            return Err(CameraError::NotFinite);
        }
        let (mut k, mut r) = rq3(&a);
        // Make the diagonal of K positive: K D, D R with D = diag(±1).
        let d = Mat3::from_diagonal(&Vec3::new(k[(0, 0)].signum(), k[(1, 1)].signum(), k[(2, 2)].signum()));
        k *= d;
        r = d * r;
        // det(A) > 0 and diag(K) > 0 give det(R) > 0.
        let scale = k[(2, 2)];
        let t = k.try_inverse().ok_or(CameraError::NotFinite)? * m.fixed_view::<3, 1>(0, 3).into_owned();
        Ok(CameraParts { k: k / scale, rotation: r, translation: t })
    }
}

/// RQ decomposition of a 3×3 matrix, `A = K R` with `K` upper triangular and `R` orthogonal (signs free).
pub fn rq3(a: &Mat3) -> (Mat3, Mat3) {
    // With the reversal permutation P: P A = (P Aᵀ-QR)... use QR of (P A)ᵀ = Q U, so P A = Uᵀ Qᵀ and
    // A = (P Uᵀ P) (P Qᵀ), where P Uᵀ P is upper triangular.
    let p = Mat3::new(0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0);
    let qr = (p * a).transpose().qr();
    let (q, u) = (qr.q(), qr.r());
    (p * u.transpose() * p, p * q.transpose())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The depth rule is "positive and finite" (`z > 0 && z.is_finite()`), whatever the form it is written in:
    /// the edge values and a sweep over the bit patterns' exponents.
    #[test]
    fn in_front_is_positive_and_finite() {
        let edges = [0.0, -0.0, f64::MIN_POSITIVE, 5e-324, -5e-324, 1e-300, 1.0, -1.0, f64::MAX, -f64::MAX];
        let specials = [f64::INFINITY, f64::NEG_INFINITY, f64::NAN, -f64::NAN];
        let sweep = (0..2048u64)
            .flat_map(|e| [f64::from_bits(e << 52 | 12345), f64::from_bits(1 << 63 | e << 52 | 7)]);
        for z in edges.into_iter().chain(specials).chain(sweep) {
            assert_eq!(in_front(z), z > 0.0 && z.is_finite(), "{z:e} ({:#x})", z.to_bits());
        }
    }

    /// The JSON form: the keys of the command line's and the goal file's inputs, defaults for the optional
    /// ones, skew and distortion kept, unknown keys refused, and a lossless round trip.
    #[test]
    fn json_keys_defaults_and_round_trip() {
        let k: Intrinsics = serde_json::from_str(r#"{"fx": 800, "fy": 810, "cx": 320, "cy": 240}"#).unwrap();
        assert_eq!(k, Intrinsics::new(800.0, 810.0, 320.0, 240.0, 640, 480));
        let text = r#"{"fx": 800, "fy": 810, "cx": 320, "cy": 240, "skew": 0.5, "width": 1280, "height": 960,
                       "distortion": {"k1": -0.1}}"#;
        let k: Intrinsics = serde_json::from_str(text).unwrap();
        assert_eq!((k.skew, k.width, k.height, k.distortion.k1), (0.5, 1280, 960, -0.1));
        let back: Intrinsics = serde_json::from_str(&serde_json::to_string(&k).unwrap()).unwrap();
        assert_eq!(back, k);
        let e =
            serde_json::from_str::<Intrinsics>(r#"{"fx": 800, "fy": 800, "cx": 320, "cy": 240, "fz": 1}"#)
                .unwrap_err();
        assert!(e.to_string().contains("fz"), "{e}");
    }
    use crate::se3::{self, Pose};
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    #[test]
    fn project_and_backproject_round_trip() {
        let k = Intrinsics { skew: 0.7, ..Intrinsics::new(800.0, 790.0, 321.0, 238.5, 640, 480) };
        let p = Point3::new(0.05, -0.03, 0.7);
        let px = k.project(&p).unwrap();
        let back = k.backproject(&px, 0.7);
        assert_relative_eq!(back, p, epsilon = 1e-14);
        let m = k.matrix() * p.coords;
        assert_relative_eq!(px, Point2::new(m.x / m.z, m.y / m.z), epsilon = 1e-12);
        assert!(matches!(k.project(&Point3::new(0.0, 0.0, -1.0)), Err(CameraError::BehindCamera(_))));
        assert_eq!(image_centre(640, 480), (319.5, 239.5));
        assert!(k.contains(&Point2::new(-0.5, 0.0), 0.0));
        assert!(!k.contains(&Point2::new(639.6, 0.0), 0.0));
        assert!(Intrinsics::new(-1.0, 1.0, 0.0, 0.0, 1, 1).validate().is_err());
    }

    #[test]
    fn distorted_projection_round_trips_and_keeps_the_json_format() {
        let d = Distortion::from_opencv([-0.21, 0.05, 0.0012, -0.0008, 0.01]);
        let k = Intrinsics::new(800.0, 790.0, 321.0, 238.5, 640, 480).with_distortion(d);
        let p = Point3::new(0.2, -0.13, 0.7);
        let px = k.project(&p).unwrap();
        let pin = k.pinhole().project(&p).unwrap();
        assert!((px - pin).norm() > 1.0, "the distortion moves the point");
        assert_relative_eq!(k.distort_pixel(&pin), px, epsilon = 1e-9);
        assert_relative_eq!(k.undistort_pixel(&px).unwrap(), pin, epsilon = 1e-8);
        assert_relative_eq!(k.backproject(&px, 0.7), p, epsilon = 1e-10);
        assert_relative_eq!(k.ray(&px), p.coords.normalize(), epsilon = 1e-10);
        // JSON: absent means none, and none is not written.
        let plain: Intrinsics =
            serde_json::from_str(r#"{"fx": 800, "fy": 800, "cx": 320, "cy": 240}"#).unwrap();
        assert!(!plain.is_distorted());
        assert!(!serde_json::to_string(&plain).unwrap().contains("distortion"));
        let back: Intrinsics = serde_json::from_str(&serde_json::to_string(&k).unwrap()).unwrap();
        assert_eq!(back, k);
        let bad = k.with_distortion(Distortion { k2: f64::NAN, ..d });
        assert!(bad.validate().is_err());
    }

    proptest! {
        #[test]
        fn distorted_pixels_round_trip(
            k1 in -0.3..0.3f64, k2 in -0.1..0.1f64, p1 in -0.003..0.003f64, p2 in -0.003..0.003f64,
            u in 0.0..640.0f64, v in 0.0..480.0f64,
        ) {
            let k = Intrinsics::centred(700.0, 640, 480)
                .with_distortion(Distortion { k1, k2, p1, p2, k3: 0.0 });
            let seen = Point2::new(u, v);
            let pin = k.undistort_pixel(&seen).expect("inside the usable field at these coefficients");
            prop_assert!((k.distort_pixel(&pin) - seen).norm() < 1e-7);
            let z = 0.8;
            prop_assert!((k.project(&k.backproject(&seen, z)).unwrap() - seen).norm() < 1e-7);
        }

        #[test]
        fn the_three_projections_agree_and_share_one_depth_rule(
            f in 300.0..2000.0f64, s in -5.0..5.0f64,
            w in prop::array::uniform3(-3.0..3.0f64), t in prop::array::uniform3(-1.0..1.0f64),
            p in prop::array::uniform3(-2.0..2.0f64),
        ) {
            let k = Intrinsics { skew: s, ..Intrinsics::new(f, 0.97 * f, 320.0, 240.0, 640, 480) };
            let camera_T_object: Pose = se3::exp(&crate::Vec6::new(t[0], t[1], t[2], w[0], w[1], w[2]));
            let p = Point3::new(p[0], p[1], p[2]);
            let c = camera_T_object * p;
            let cam = ProjectiveCamera::from_parts(&k.matrix(), &camera_T_object);
            match (k.project(&c), k.project_pinhole(&c), cam.project_in_front(&p)) {
                (Ok(a), Ok(b), Ok(m)) => {
                    prop_assert!(c.z > 0.0);
                    prop_assert_eq!(a, b);
                    // M X = K (R X + t): the same pixel up to rounding, relative to the pixel's size.
                    prop_assert!((a - m).norm() <= 1e-9 * a.coords.norm().max(1.0) / c.z.min(1.0));
                }
                (Err(_), Err(_), Err(_)) => prop_assert!(c.z <= 0.0),
                other => prop_assert!(false, "the depth rules disagree at z = {}: {:?}", c.z, other),
            }
        }

        #[test]
        fn rq_recovers_a_finite_camera(
            f in 300.0..2000.0f64, aspect in 0.8..1.2f64, s in -5.0..5.0f64,
            cx in 100.0..500.0f64, cy in 100.0..400.0f64,
            w in prop::array::uniform3(-3.0..3.0f64), t in prop::array::uniform3(-1.0..1.0f64),
            scale in prop::num::f64::NORMAL,
        ) {
            prop_assume!(scale.abs() > 1e-100 && scale.abs() < 1e100);
            let k = Mat3::new(f, s, cx, 0.0, f * aspect, cy, 0.0, 0.0, 1.0);
            let pose: Pose = se3::exp(&crate::Vec6::new(t[0], t[1], t[2], w[0], w[1], w[2]));
            let cam = ProjectiveCamera { matrix: ProjectiveCamera::from_parts(&k, &pose).matrix * scale };
            let parts = cam.decompose().unwrap();
            prop_assert!((parts.k - k).norm() / k.norm() < 1e-9, "{} vs {}", parts.k, k);
            let r = pose.rotation.to_rotation_matrix().into_inner();
            prop_assert!((parts.rotation - r).norm() < 1e-9);
            prop_assert!((parts.translation - pose.translation.vector).norm() < 1e-9);
        }
    }

    #[test]
    fn singular_camera_is_not_finite() {
        let cam = ProjectiveCamera {
            matrix: Matrix3x4::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0),
        };
        assert_eq!(cam.decompose(), Err(CameraError::NotFinite));
    }
}

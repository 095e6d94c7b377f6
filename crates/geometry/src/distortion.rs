//! Radial-tangential lens distortion (Brown–Conrady), OpenCV's model and coefficient order
//! `(k1, k2, p1, p2, k3)`, acting on normalized image coordinates `(x, y) = (X/Z, Y/Z)`:
//!
//! `r² = x² + y²`, `c = 1 + k1 r² + k2 r⁴ + k3 r⁶`,
//! `x_d = x c + 2 p1 x y + p2 (r² + 2 x²)`, `y_d = y c + p1 (r² + 2 y²) + 2 p2 x y`.

/// Lens distortion coefficients (all zero: a pinhole camera, the default).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Distortion {
    /// Radial coefficient of `r²`.
    pub k1: f64,
    /// Radial coefficient of `r⁴`.
    pub k2: f64,
    /// First tangential coefficient.
    pub p1: f64,
    /// Second tangential coefficient.
    pub p2: f64,
    /// Radial coefficient of `r⁶`.
    pub k3: f64,
}

impl Distortion {
    /// No distortion.
    pub const NONE: Distortion = Distortion { k1: 0.0, k2: 0.0, p1: 0.0, p2: 0.0, k3: 0.0 };

    /// The coefficients in OpenCV's order `[k1, k2, p1, p2, k3]`.
    pub fn from_opencv(c: [f64; 5]) -> Self {
        Self { k1: c[0], k2: c[1], p1: c[2], p2: c[3], k3: c[4] }
    }

    /// The coefficients in OpenCV's order `[k1, k2, p1, p2, k3]`.
    pub fn to_opencv(&self) -> [f64; 5] {
        [self.k1, self.k2, self.p1, self.p2, self.k3]
    }

    /// Whether every coefficient is zero (a pinhole camera).
    #[inline]
    pub fn is_none(&self) -> bool {
        self.k1 == 0.0 && self.k2 == 0.0 && self.p1 == 0.0 && self.p2 == 0.0 && self.k3 == 0.0
    }

    /// Whether every coefficient is finite.
    pub fn is_finite(&self) -> bool {
        self.to_opencv().iter().all(|c| c.is_finite())
    }

    /// Distorted normalized coordinates of the pinhole normalized coordinates `(x, y)`.
    #[inline]
    pub fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        if self.is_none() {
            return (x, y);
        }
        let r2 = x * x + y * y;
        let c = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        let xd = x * c + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x);
        let yd = y * c + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y;
        (xd, yd)
    }

    /// The Jacobian `∂(x_d, y_d)/∂(x, y)` of [`Self::distort`], rows `[∂x_d, ∂y_d]`.
    pub fn jacobian(&self, x: f64, y: f64) -> [[f64; 2]; 2] {
        let r2 = x * x + y * y;
        let c = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        // dc/d(r²), and d(r²)/dx = 2x.
        let dc = self.k1 + r2 * (2.0 * self.k2 + 3.0 * r2 * self.k3);
        let (dcx, dcy) = (2.0 * x * dc, 2.0 * y * dc);
        [
            [
                c + x * dcx + 2.0 * self.p1 * y + 6.0 * self.p2 * x,
                x * dcy + 2.0 * self.p1 * x + 2.0 * self.p2 * y,
            ],
            [
                y * dcx + 2.0 * self.p1 * x + 2.0 * self.p2 * y,
                c + y * dcy + 6.0 * self.p1 * y + 2.0 * self.p2 * x,
            ],
        ]
    }

    /// Pinhole normalized coordinates whose distorted image is `(xd, yd)` (Newton's method from `(xd, yd)`);
    /// `None` when it does not converge to a point where the distortion is locally invertible (beyond the
    /// lens's usable field, where the model folds back).
    pub fn undistort(&self, xd: f64, yd: f64) -> Option<(f64, f64)> {
        if self.is_none() {
            return Some((xd, yd));
        }
        if !(xd.is_finite() && yd.is_finite()) {
            return None;
        }
        let (mut x, mut y) = (xd, yd);
        for _ in 0..30 {
            let (fx, fy) = self.distort(x, y);
            let (ex, ey) = (fx - xd, fy - yd);
            let j = self.jacobian(x, y);
            let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
            if det <= 1e-9 || !det.is_finite() {
                return None;
            }
            let dx = (j[1][1] * ex - j[0][1] * ey) / det;
            let dy = (j[0][0] * ey - j[1][0] * ex) / det;
            x -= dx;
            y -= dy;
            if dx.abs() + dy.abs() < 1e-15 * (1.0 + x.abs() + y.abs()) {
                break;
            }
        }
        let (fx, fy) = self.distort(x, y);
        let ok = (fx - xd).abs() + (fy - yd).abs() < 1e-10 * (1.0 + xd.abs() + yd.abs());
        ok.then_some((x, y))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn no_distortion_is_the_identity_and_the_formula_matches_a_hand_computation() {
        assert_eq!(Distortion::NONE.distort(0.3, -0.2), (0.3, -0.2));
        assert!(Distortion::default().is_none());
        let d = Distortion::from_opencv([0.1, 0.01, 0.001, 0.002, 0.0005]);
        let (x, y) = (0.3, -0.2);
        let r2: f64 = 0.13;
        let c = 1.0 + 0.1 * r2 + 0.01 * r2 * r2 + 0.0005 * r2 * r2 * r2;
        let xd = x * c + 2.0 * 0.001 * x * y + 0.002 * (r2 + 2.0 * x * x);
        let yd = y * c + 0.001 * (r2 + 2.0 * y * y) + 2.0 * 0.002 * x * y;
        let (a, b) = d.distort(x, y);
        assert!((a - xd).abs() < 1e-15 && (b - yd).abs() < 1e-15);
        assert_eq!(d.to_opencv(), [0.1, 0.01, 0.001, 0.002, 0.0005]);
    }

    #[test]
    fn json_uses_opencv_names_and_defaults_to_zero() {
        let d: Distortion = serde_json::from_str(r#"{"k1": -0.2, "p2": 0.001}"#).unwrap();
        assert_eq!(d, Distortion { k1: -0.2, p2: 0.001, ..Distortion::NONE });
        assert!(serde_json::from_str::<Distortion>(r#"{"k4": 1.0}"#).is_err());
    }

    #[test]
    fn undistort_refuses_points_beyond_the_fold() {
        // Strong barrel distortion folds back beyond r = 1/sqrt(3 |k1|): no pinhole point maps there.
        let d = Distortion { k1: -0.5, ..Distortion::NONE };
        assert!(d.undistort(0.9, 0.0).is_none());
        assert!(d.undistort(f64::NAN, 0.0).is_none());
    }

    proptest! {
        #[test]
        fn distort_then_undistort_is_the_identity(
            k1 in -0.4..0.4f64, k2 in -0.2..0.2f64, p1 in -0.005..0.005f64, p2 in -0.005..0.005f64,
            k3 in -0.05..0.05f64, x in -0.6..0.6f64, y in -0.45..0.45f64,
        ) {
            let d = Distortion { k1, k2, p1, p2, k3 };
            let (xd, yd) = d.distort(x, y);
            let j = d.jacobian(x, y);
            // Only where the model is invertible (the lens's usable field).
            prop_assume!(j[0][0] * j[1][1] - j[0][1] * j[1][0] > 0.2);
            let (u, v) = d.undistort(xd, yd).expect("converges inside the usable field");
            prop_assert!((u - x).abs() < 1e-9 && (v - y).abs() < 1e-9, "{u} {v} vs {x} {y}");
        }

        #[test]
        fn jacobian_matches_finite_differences(
            k1 in -0.4..0.4f64, k2 in -0.2..0.2f64, p1 in -0.01..0.01f64, p2 in -0.01..0.01f64,
            k3 in -0.1..0.1f64, x in -0.7..0.7f64, y in -0.7..0.7f64,
        ) {
            let d = Distortion { k1, k2, p1, p2, k3 };
            let j = d.jacobian(x, y);
            let h = 1e-6;
            let (a, b) = (d.distort(x + h, y), d.distort(x - h, y));
            let (c, e) = (d.distort(x, y + h), d.distort(x, y - h));
            let fd = [[(a.0 - b.0) / (2.0 * h), (c.0 - e.0) / (2.0 * h)], [(a.1 - b.1) / (2.0 * h), (c.1 - e.1) / (2.0 * h)]];
            for r in 0..2 {
                for s in 0..2 {
                    prop_assert!((j[r][s] - fd[r][s]).abs() < 1e-7, "{r}{s}: {} vs {}", j[r][s], fd[r][s]);
                }
            }
        }
    }
}

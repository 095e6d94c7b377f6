//! The scatter of a planar point set: its centroid and central second moments.

use crate::Point2;

/// The centroid `c` of `points` and their central second moments `[Σ dx², Σ dx dy, Σ dy²]` with
/// `d = p − c` (sums, not means). Empty input gives a NaN centroid and NaN moments.
///
/// ```
/// use geometry::{Point2, scatter::scatter};
/// let (c, [sxx, sxy, syy]) = scatter(&[Point2::new(0.0, 0.0), Point2::new(2.0, 0.0), Point2::new(1.0, 3.0)]);
/// assert_eq!(c, Point2::new(1.0, 1.0));
/// assert_eq!([sxx, sxy, syy], [2.0, 0.0, 6.0]);
/// ```
pub fn scatter(points: &[Point2]) -> (Point2, [f64; 3]) {
    let n = points.len() as f64;
    let c = points.iter().fold(nalgebra::Vector2::zeros(), |a, p| a + p.coords) / n;
    let mut m = [0.0; 3];
    for p in points {
        let d = p.coords - c;
        m[0] += d.x * d.x;
        m[1] += d.x * d.y;
        m[2] += d.y * d.y;
    }
    (Point2::from(c), m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// The central moments are the raw moments less `n c cᵀ`.
        #[test]
        fn central_moments_are_raw_moments_less_the_centroid_s(
            pts in prop::collection::vec((-100.0..100.0f64, -100.0..100.0f64), 1..20)
        ) {
            let points: Vec<Point2> = pts.iter().map(|&(x, y)| Point2::new(x, y)).collect();
            let (c, m) = scatter(&points);
            let n = points.len() as f64;
            let raw = |f: &dyn Fn(&Point2) -> f64| points.iter().map(f).sum::<f64>();
            let expected = [raw(&|p| p.x * p.x) - n * c.x * c.x, raw(&|p| p.x * p.y) - n * c.x * c.y, raw(&|p| p.y * p.y) - n * c.y * c.y];
            for (a, b) in m.iter().zip(expected) {
                prop_assert!((a - b).abs() <= 1e-9 * (1.0 + b.abs()), "{m:?} against {expected:?}");
            }
        }
    }
}

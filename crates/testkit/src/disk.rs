//! Supersampled disks: the coverage of a pixel by a disk, for synthetic images of bright marks.

/// How many of the `n × n` sub-pixel centres of the pixel at offset `(du, dv)` (px) from a disk's centre lie
/// in the disk of radius `r` (px); the pixel's coverage is this over `n²`.
pub fn subpixels_inside(du: f64, dv: f64, r: f64, n: usize) -> u32 {
    crate::coverage::subpixels(du, dv, n, |x, y| x * x + y * y <= r * r)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Pixels well inside and outside, and the total over a disk near its area `π r²`.
    #[test]
    fn coverage_inside_outside_and_area() {
        assert_eq!(subpixels_inside(0.0, 0.0, 3.0, 8), 64);
        assert_eq!(subpixels_inside(5.0, 0.0, 3.0, 8), 0);
        let r = 4.3;
        let total: u32 =
            (-6..=6).flat_map(|v| (-6..=6).map(move |u| subpixels_inside(u as f64, v as f64, r, 16))).sum();
        let area = total as f64 / 256.0;
        assert!((area - std::f64::consts::PI * r * r).abs() < 0.05 * area, "{area}");
    }
}

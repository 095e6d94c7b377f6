//! Supersampled coverage: how much of a pixel a shape covers, for anti-aliased synthetic images.

/// How many of the `n × n` sub-pixel centres `(x − 0.5 + (i + 0.5)/n, y − 0.5 + (j + 0.5)/n)` of the pixel
/// centred at `(x, y)` (px) lie in the shape `inside`; the pixel's coverage is this over `n²`.
pub fn subpixels(x: f64, y: f64, n: usize, inside: impl Fn(f64, f64) -> bool) -> u32 {
    let mut count = 0;
    for i in 0..n {
        for j in 0..n {
            let sx = x - 0.5 + (i as f64 + 0.5) / n as f64;
            let sy = y - 0.5 + (j as f64 + 0.5) / n as f64;
            count += inside(sx, sy) as u32;
        }
    }
    count
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A half-plane through the pixel's centre covers half of it; one through a corner, none or all; a
    /// half-plane at a quarter of the pixel covers `n²/4` sub-pixels (the centres lie on a regular grid).
    #[test]
    fn half_planes_cover_their_share() {
        assert_eq!(subpixels(3.0, 4.0, 8, |x, _| x < 3.0), 32);
        assert_eq!(subpixels(3.0, 4.0, 8, |x, _| x < 2.5), 0);
        assert_eq!(subpixels(3.0, 4.0, 8, |_, y| y < 4.5), 64);
        assert_eq!(subpixels(3.0, 4.0, 16, |x, _| x < 2.75), 64);
    }
}

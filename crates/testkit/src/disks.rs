//! Frames of bright disks on a dark background, for tests that feed images to mark detection: each pixel
//! takes the disk's covered fraction along the radial distance (a one-pixel linear edge).

use geometry::Point2;

/// A `width × height` gray frame (row-major) of value `background`, with disks of radius `radius` px and
/// value `disk` centred at `centres` (pixel centres at integer coordinates).
pub fn draw_disks(
    width: usize,
    height: usize,
    background: u8,
    disk: u8,
    centres: &[Point2],
    radius: f64,
) -> Vec<u8> {
    let mut img = vec![background; width * height];
    let (bg, fg) = (f64::from(background), f64::from(disk));
    for p in centres {
        let (u0, u1) = ((p.x - radius - 1.0).max(0.0) as usize, (p.x + radius + 1.0).max(0.0) as usize);
        let (v0, v1) = ((p.y - radius - 1.0).max(0.0) as usize, (p.y + radius + 1.0).max(0.0) as usize);
        for v in v0..=v1.min(height.saturating_sub(1)) {
            for u in u0..=u1.min(width.saturating_sub(1)) {
                let d = (Point2::new(u as f64, v as f64) - p).norm();
                let cover = (radius + 0.5 - d).clamp(0.0, 1.0);
                if cover > 0.0 {
                    let px = &mut img[v * width + u];
                    *px = (f64::from(*px) + cover * (fg - bg)).round().clamp(0.0, 255.0) as u8;
                }
            }
        }
    }
    img
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_disk_has_its_area_and_its_centroid() {
        let c = Point2::new(20.3, 14.6);
        let img = draw_disks(40, 30, 0, 100, &[c], 6.0);
        let (mut m, mut mu, mut mv) = (0.0, 0.0, 0.0);
        for (i, &p) in img.iter().enumerate() {
            let w = f64::from(p) / 100.0;
            m += w;
            mu += w * (i % 40) as f64;
            mv += w * (i / 40) as f64;
        }
        assert!((m - std::f64::consts::PI * 36.0).abs() < 1.5, "area {m}");
        assert!((mu / m - c.x).abs() < 0.02 && (mv / m - c.y).abs() < 0.02, "{} {}", mu / m, mv / m);
    }
}

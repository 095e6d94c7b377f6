//! Whole-image detection: a sparse, locally adaptive seed scan followed by local measurement; and the
//! selection of the `N` blobs that best fit a set of alike marks.

use super::measure::{Blob, Measurer};
use super::{MarkConfig, MarkError};
use crate::image::GrayImage;

/// Finds mark-like blobs over a whole image; reuses its buffers from call to call.
#[derive(Debug, Clone)]
pub struct Detector {
    measurer: Measurer,
    blobs: Vec<Blob>,
    rejected: Vec<(i32, i32, i32)>,
    /// The seed test of one row (1 where it passes).
    dark: Vec<u8>,
}

impl Detector {
    /// A detector for `cfg` (validated).
    pub fn new(cfg: &MarkConfig) -> Result<Self, MarkError> {
        cfg.validate()?;
        Ok(Self {
            measurer: Measurer::new(cfg),
            blobs: Vec::with_capacity(64),
            rejected: Vec::with_capacity(64),
            dark: Vec::new(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &MarkConfig {
        self.measurer.config()
    }

    /// All mark-like blobs of the image (shape checks passed), in scan order.
    ///
    /// Seeds: every `stride`-th pixel (`stride = ⌊1.2 min_radius⌋`, so each mark holds a seed in its inner
    /// half) that is brighter by `min_contrast` than both pixels `max_radius + 2` away along its row, or
    /// than both along its column. Seeds inside an already measured blob or a rejected region are skipped.
    pub fn detect(&mut self, img: &GrayImage) -> &[Blob] {
        self.blobs.clear();
        self.rejected.clear();
        let cfg = *self.measurer.config();
        let (w, h) = (img.width(), img.height());
        let stride = ((1.2 * cfg.min_radius).floor() as usize).max(1);
        let d = cfg.max_radius.ceil() as usize + 2;
        let contrast = cfg.min_contrast.ceil().clamp(1.0, 255.0) as u8;
        let data = img.data();
        let mut dark = std::mem::take(&mut self.dark);
        dark.resize(w, 0);
        let mut v = stride / 2;
        while v < h {
            let row = &data[v * w..(v + 1) * w];
            let up = if v >= d { Some(&data[(v - d) * w..(v - d + 1) * w]) } else { None };
            let down = if v + d < h { Some(&data[(v + d) * w..(v + d + 1) * w]) } else { None };
            // Most rows hold no seed: the test's vectorized OR over the row skips them.
            if !seed_test(row, up, down, d, contrast, &mut dark) {
                v += stride;
                continue;
            }
            let mut u = stride / 2;
            while u < w {
                if dark[u] != 0 && !self.covered(u as f64, v as f64) {
                    self.seed(img, (u, v), d, stride);
                }
                u += stride;
            }
            v += stride;
        }
        self.dark = dark;
        &self.blobs
    }

    /// Measures the blob of seed `(u, v)` (its background: the darkest of the seed test's samples `d` px
    /// away inside the image), keeping it when it is not inside a blob already measured, or marking the
    /// seed's neighbourhood rejected.
    fn seed(&mut self, img: &GrayImage, (u, v): (usize, usize), d: usize, stride: usize) {
        let (w, h) = (img.width(), img.height());
        let mut bg = 255u8;
        if u >= d {
            bg = bg.min(img.get(u - d, v));
        }
        if u + d < w {
            bg = bg.min(img.get(u + d, v));
        }
        if v >= d {
            bg = bg.min(img.get(u, v - d));
        }
        if v + d < h {
            bg = bg.min(img.get(u, v + d));
        }
        match self.measurer.measure(img, (u, v), bg as f64) {
            Ok(b) if !self.covered(b.centre.x, b.centre.y) => self.blobs.push(b),
            Ok(_) => {}
            Err(_) => {
                // Skip later seeds near a failed one (a region that is not a mark).
                let r = (stride as i32).max(2);
                self.rejected.push((u as i32, v as i32, r));
            }
        }
    }

    fn covered(&self, u: f64, v: f64) -> bool {
        self.blobs
            .iter()
            .any(|b| (b.centre.x - u).powi(2) + (b.centre.y - v).powi(2) <= (b.radius + 1.5).powi(2))
            || self
                .rejected
                .iter()
                .any(|&(ru, rv, r)| (u - ru as f64).abs() <= r as f64 && (v - rv as f64).abs() <= r as f64)
    }
}

/// The seed test of one image row, for every pixel `u` (`out[u]` = 1 when it passes): `row[u]` is brighter by
/// `c` than both `row[u ∓ d]`, or than both `up[u]` and `down[u]` (the rows `d` above and below); a sample
/// outside the image counts as black. Contiguous byte loops (vectorized; an AVX2 build is chosen at run
/// time): testing the whole row costs less than testing the strided seeds one by one. Returns whether any
/// pixel passes.
fn seed_test(row: &[u8], up: Option<&[u8]>, down: Option<&[u8]>, d: usize, c: u8, out: &mut [u8]) -> bool {
    crate::simd::avx2_or_generic!(seed_test_generic(
        row: &[u8], up: Option<&[u8]>, down: Option<&[u8]>, d: usize, c: u8, out: &mut [u8]
    ) -> bool)
}

/// The body of [`seed_test`].
#[inline(always)]
fn seed_test_generic(
    row: &[u8],
    up: Option<&[u8]>,
    down: Option<&[u8]>,
    d: usize,
    c: u8,
    out: &mut [u8],
) -> bool {
    let w = row.len();
    let out = &mut out[..w];
    // `x` brighter by `c` than `y`: x ⊖ y ≥ c (saturating; c ≥ 1, so x ≤ y fails).
    let above = |x: u8, y: u8| (x.saturating_sub(y) >= c) as u8;
    let zeros = [0u8; 0];
    let (a, b) = (up.unwrap_or(&zeros), down.unwrap_or(&zeros));
    match (a.len() == w, b.len() == w) {
        (true, true) => out.iter_mut().zip(row).zip(a.iter().zip(b)).for_each(|((o, &x), (&t, &bt))| {
            *o = above(x, t) & above(x, bt);
        }),
        (true, false) => {
            out.iter_mut().zip(row).zip(a).for_each(|((o, &x), &t)| *o = above(x, t) & above(x, 0))
        }
        (false, true) => {
            out.iter_mut().zip(row).zip(b).for_each(|((o, &x), &t)| *o = above(x, t) & above(x, 0))
        }
        (false, false) => out.iter_mut().zip(row).for_each(|(o, &x)| *o = above(x, 0)),
    }
    // Along the row: the middle with both sides inside the image, then the two borders.
    if w > 2 * d {
        // Equal-length slices, indexed: the loop vectorizes.
        let n = w - 2 * d;
        let (o, mid, left, right) = (&mut out[d..d + n], &row[d..d + n], &row[..n], &row[2 * d..2 * d + n]);
        for i in 0..n {
            o[i] |= above(mid[i], left[i]) & above(mid[i], right[i]);
        }
        // The borders, where one side is outside the image (black): equal-length slices again.
        let (o, x, right) = (&mut out[..d], &row[..d], &row[d..2 * d]);
        for i in 0..d {
            o[i] |= above(x[i], 0) & above(x[i], right[i]);
        }
        let (o, x, left) = (&mut out[w - d..], &row[w - d..], &row[w - 2 * d..w - d]);
        for i in 0..d {
            o[i] |= above(x[i], left[i]) & above(x[i], 0);
        }
        return out.iter().fold(0u8, |a, &x| a | x) != 0;
    }
    // A row narrower than 2 d: every pixel has a side outside the image.
    for u in 0..w {
        let l = if u >= d { row[u - d] } else { 0 };
        let r = if u + d < w { row[u + d] } else { 0 };
        out[u] |= above(row[u], l) & above(row[u], r);
    }
    out.iter().fold(0u8, |a, &x| a | x) != 0
}

/// The `n` blobs that best fit a set of alike marks (equal size and contrast, most regular shape), sorted by
/// `v` then `u`; an error when fewer than `n` blobs are given or the best set is not alike (area ratio above
/// 2.5 or contrast ratio above 2).
pub fn select_alike(blobs: &[Blob], n: usize) -> Result<Vec<Blob>, MarkError> {
    if n == 0 {
        return Ok(Vec::new());
    }
    if blobs.len() < n {
        return Err(MarkError::TooFew { found: blobs.len(), expected: n });
    }
    // Keep the 16 best-fitting candidates (smallest edge-fit residual) to bound the search.
    let mut cand: Vec<Blob> = blobs.to_vec();
    cand.sort_by(|a, b| a.residual.total_cmp(&b.residual));
    cand.truncate(16.max(n));
    let k = cand.len();
    let feats: Vec<(f64, f64, f64)> =
        cand.iter().map(|b| (b.area.ln(), b.contrast.max(1.0).ln(), b.residual + (1.0 - b.aspect))).collect();
    let mut best: Option<(f64, Vec<usize>)> = None;
    let mut idx: Vec<usize> = (0..n).collect();
    loop {
        // Score: spread of log-area and log-contrast about the set's mean, plus shape irregularity.
        let m = n as f64;
        let (ma, mc) = idx.iter().fold((0.0, 0.0), |(a, c), &i| (a + feats[i].0 / m, c + feats[i].1 / m));
        let score: f64 = idx
            .iter()
            .map(|&i| {
                let f = feats[i];
                ((f.0 - ma) / 0.15).powi(2) + ((f.1 - mc) / 0.15).powi(2) + (f.2 / 0.1).powi(2)
            })
            .sum();
        if best.as_ref().is_none_or(|(s, _)| score < *s) {
            best = Some((score, idx.clone()));
        }
        // Next combination of n out of k.
        let mut i = n;
        loop {
            if i == 0 {
                let (_, set) = best.expect("at least one combination");
                let mut out: Vec<Blob> = set.iter().map(|&i| cand[i]).collect();
                let ar = ratio(out.iter().map(|b| b.area));
                let cr = ratio(out.iter().map(|b| b.contrast));
                if ar > 2.5 || cr > 2.0 {
                    return Err(MarkError::NotAlike { expected: n, area_ratio: ar, contrast_ratio: cr });
                }
                out.sort_by(|a, b| a.centre.y.total_cmp(&b.centre.y).then(a.centre.x.total_cmp(&b.centre.x)));
                return Ok(out);
            }
            i -= 1;
            if idx[i] < k - n + i {
                idx[i] += 1;
                for j in i + 1..n {
                    idx[j] = idx[j - 1] + 1;
                }
                break;
            }
        }
    }
}

fn ratio(vals: impl Iterator<Item = f64>) -> f64 {
    let (lo, hi) = vals.fold((f64::INFINITY, 0.0f64), |(lo, hi), v| (lo.min(v), hi.max(v)));
    hi / lo.max(1e-9)
}

#[cfg(test)]
mod tests {
    use super::super::measure::tests::disk_image;
    use super::*;
    use geometry::Point2;

    fn paste(dst: &mut GrayImage, src: &GrayImage, bg: u8) {
        for (d, s) in dst.data_mut().iter_mut().zip(src.data()) {
            if *s != bg {
                *d = (*d).max(*s);
            }
        }
    }

    proptest::proptest! {
        /// The row-wide seed test is the per-pixel definition: brighter by `c` than both samples `d` away
        /// along the row, or than both along the column (outside the image: black).
        #[test]
        fn the_seed_test_is_its_definition(
            row in proptest::collection::vec(0u8..=255, 1..120),
            up in proptest::option::of(proptest::collection::vec(0u8..=255, 120)),
            down in proptest::option::of(proptest::collection::vec(0u8..=255, 120)),
            d in 1usize..70,
            c in 1u8..=255,
        ) {
            let w = row.len();
            let (up, down) = (up.as_ref().map(|r| &r[..w]), down.as_ref().map(|r| &r[..w]));
            let mut out = vec![7u8; w];
            let any = seed_test(&row, up, down, d, c, &mut out);
            proptest::prop_assert_eq!(any, out.contains(&1));
            let brighter = |x: u8, y: u8| x as i32 - y as i32 >= c as i32;
            for u in 0..w {
                let (l, r) = (if u >= d { row[u - d] } else { 0 }, row.get(u + d).copied().unwrap_or(0));
                let (t, b) = (up.map_or(0, |r| r[u]), down.map_or(0, |r| r[u]));
                let want = (brighter(row[u], l) && brighter(row[u], r)) || (brighter(row[u], t) && brighter(row[u], b));
                proptest::prop_assert_eq!(out[u], want as u8, "u {}", u);
            }
        }
    }

    #[test]
    fn finds_disks_and_rejects_distractors() {
        let mut img = GrayImage::filled(320, 240, 40);
        let centres = [(60.3, 50.7), (200.2, 60.1), (80.6, 180.4), (250.5, 170.9)];
        for &(u, v) in &centres {
            paste(&mut img, &disk_image(320, 240, u, v, 8.0, 40.0, 220.0), 40);
        }
        // Distractors: a small specular spot, a big bright disk, a bright bar, a faint disk.
        paste(&mut img, &disk_image(320, 240, 150.0, 120.0, 2.0, 40.0, 255.0), 40);
        paste(&mut img, &disk_image(320, 240, 150.0, 200.0, 20.0, 40.0, 230.0), 40);
        for v in 20..26 {
            for u in 120..170 {
                img.set(u, v, 210);
            }
        }
        paste(&mut img, &disk_image(320, 240, 290.0, 100.0, 8.0, 40.0, 100.0), 40);
        let mut det = Detector::new(&MarkConfig::default()).unwrap();
        let blobs = det.detect(&img).to_vec();
        for &(u, v) in &centres {
            assert!(
                blobs.iter().any(|b| (b.centre - Point2::new(u, v)).norm() < 0.02),
                "mark at ({u},{v}) not found in {blobs:?}"
            );
        }
        let four = select_alike(&blobs, 4).unwrap();
        for &(u, v) in &centres {
            assert!(four.iter().any(|b| (b.centre - Point2::new(u, v)).norm() < 0.02));
        }
        assert!(matches!(select_alike(&blobs[..1], 2), Err(MarkError::TooFew { found: 1, expected: 2 })));
    }
}

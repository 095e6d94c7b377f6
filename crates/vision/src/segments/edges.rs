//! Sobel gradient, non-maximum suppression with sub-pixel ridge positions, and edge chains.

use super::GrayView;

/// Edge flag values.
const NONE: u8 = 0;
const EDGE: u8 = 1;
const USED: u8 = 2;

/// Working buffers: gradient, edge flags, sub-pixel positions and the chains found in one image.
#[derive(Debug, Default)]
pub(crate) struct EdgeMap {
    pub width: usize,
    pub height: usize,
    /// Sobel derivative along u (8 x gray levels per pixel).
    pub gx: Vec<i16>,
    /// Sobel derivative along v.
    pub gy: Vec<i16>,
    /// Squared Sobel magnitude.
    m2: Vec<u32>,
    flag: Vec<u8>,
    /// Sub-pixel ridge position of each edge pixel (valid where an edge was found).
    pub sub: Vec<[f32; 2]>,
    /// Pixel indices of all chains, concatenated.
    pub chain_points: Vec<u32>,
    /// `[start, end)` ranges into `chain_points`.
    pub chains: Vec<(u32, u32)>,
    back: Vec<u32>,
    /// Edge pixels in raster order.
    edge_list: Vec<u32>,
    /// Pixels whose gradient exceeds the threshold, raster order (the first `n_candidates`).
    candidates: Vec<u32>,
    n_candidates: usize,
}

impl EdgeMap {
    /// Gradient, edges and chains of `image`; `threshold` in gray levels per pixel.
    pub fn compute(&mut self, image: &GrayView<'_>, threshold: f64) {
        let (w, h) = (image.width(), image.height());
        let n = w * h;
        if (self.width, self.height) != (w, h) || self.flag.len() != n {
            // New size: fresh buffers. Border pixels keep a zero gradient for good.
            self.width = w;
            self.height = h;
            self.gx = vec![0; n];
            self.gy = vec![0; n];
            self.m2 = vec![0; n];
            self.flag = vec![NONE; n];
            self.sub = vec![[0.0; 2]; n];
            self.edge_list.clear();
        } else {
            // Same size: only the pixels flagged last time need resetting.
            for &i in &self.edge_list {
                self.flag[i as usize] = NONE;
            }
        }
        let t = (threshold * 8.0).min(4000.0);
        let t2 = (t * t) as u32;
        self.sobel(image, t2);
        self.suppress();
        self.link();
    }

    fn sobel(&mut self, image: &GrayView<'_>, t2: u32) {
        // The candidate buffer keeps its length (no zero-fill per image); `n_candidates` says how much is valid.
        let len = self.width * self.height + 1;
        if self.candidates.len() != len {
            self.candidates = vec![0; len];
        }
        let (gx, gy, m2, cand) =
            (&mut self.gx[..], &mut self.gy[..], &mut self.m2[..], &mut self.candidates[..]);
        self.n_candidates = crate::simd::avx2_or_generic!(sobel_generic(
            image: &GrayView<'_>, t2: u32, gx: &mut [i16], gy: &mut [i16], m2: &mut [u32], cand: &mut [u32]
        ) -> usize);
    }

    /// Non-maximum suppression over the candidate pixels (gradient above the threshold).
    fn suppress(&mut self) {
        let w = self.width;
        self.edge_list.clear();
        let mut rows = RowCursor::default();
        for ci in 0..self.n_candidates {
            let idx = self.candidates[ci] as usize;
            let (u, v) = rows.at(idx, w);
            // Pixels next to the border see its zero gradient as a neighbour: their sub-pixel position would
            // be biased, so edges stop one pixel inside.
            if u < 2 || v < 2 || u + 2 >= w || v + 2 >= self.height {
                continue;
            }
            // The pixel and its neighbours read by index (the border test above keeps them inside).
            let m = self.m2[idx];
            let (x, y) = (self.gx[idx] as i32, self.gy[idx] as i32);
            // Neighbours before (a) and after (b) along the quantized gradient direction (su, sv).
            // Two sectors only, horizontal and vertical: along a diagonal the samples are sqrt(2) apart and
            // the chain keeps pixels of some phases only, which biased the sub-pixel line by up to 0.27 px
            // for edges near 45 degrees (measured on ideal steps; 0.002 px with these two sectors).
            let (ma, mb, su, sv) = if y.abs() <= x.abs() {
                (self.m2[idx - 1], self.m2[idx + 1], 1.0f32, 0.0f32)
            } else {
                (self.m2[idx - w], self.m2[idx + w], 0.0, 1.0)
            };
            if !(m > ma && m >= mb) {
                continue;
            }
            self.flag[idx] = EDGE;
            self.edge_list.push(idx as u32);
            let (sa, s, sb) = ((ma as f32).sqrt(), (m as f32).sqrt(), (mb as f32).sqrt());
            let den = sa - 2.0 * s + sb;
            let off = if den < 0.0 { (0.5 * (sa - sb) / den).clamp(-0.5, 0.5) } else { 0.0 };
            self.sub[idx] = [u as f32 + off * su, v as f32 + off * sv];
        }
    }

    /// Links edge pixels into chains along the edge tangent, keeping the gradient polarity.
    fn link(&mut self) {
        self.chain_points.clear();
        self.chains.clear();
        let edges = std::mem::take(&mut self.edge_list);
        for &start in &edges {
            let start = start as usize;
            if self.flag[start] != EDGE {
                continue;
            }
            self.flag[start] = USED;
            let (tx, ty) = self.tangent(start);
            let begin = self.chain_points.len();
            // Backward half first (collected in `back`, reversed), then the start, then the forward half.
            let mut back = std::mem::take(&mut self.back);
            back.clear();
            self.walk(start, -tx, -ty, &mut back);
            self.chain_points.extend(back.iter().rev());
            self.chain_points.push(start as u32);
            let mut fwd = std::mem::take(&mut back);
            fwd.clear();
            self.walk(start, tx, ty, &mut fwd);
            self.chain_points.extend_from_slice(&fwd);
            self.back = fwd;
            let end = self.chain_points.len();
            if end - begin >= 3 {
                self.chains.push((begin as u32, end as u32));
            } else {
                self.chain_points.truncate(begin);
            }
        }
        self.edge_list = edges;
    }

    /// Unit edge tangent at a pixel: the gradient turned by +90 degrees.
    fn tangent(&self, idx: usize) -> (f32, f32) {
        let (x, y) = (self.gx[idx] as f32, self.gy[idx] as f32);
        let r = (x * x + y * y).sqrt().max(1e-6);
        (-y / r, x / r)
    }

    fn walk(&mut self, start: usize, mut dx: f32, mut dy: f32, out: &mut Vec<u32>) {
        const OFF: [(isize, isize); 8] =
            [(1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1)];
        const INV_SQRT2: f32 = std::f32::consts::FRAC_1_SQRT_2;
        let wi = self.width as isize;
        let mut cur = start;
        loop {
            let (gcx, gcy) = (self.gx[cur] as f32, self.gy[cur] as f32);
            let gc = (gcx * gcx + gcy * gcy).sqrt();
            let (mut best, mut step) = (usize::MAX, (0, 0));
            let mut best_score = 0.25f32;
            for (k, &(ou, ov)) in OFF.iter().enumerate() {
                let nb = (cur as isize + ov * wi + ou) as usize;
                if self.flag[nb] != EDGE {
                    continue;
                }
                let s = if k % 2 == 1 { INV_SQRT2 } else { 1.0 };
                let score = (ou as f32 * dx + ov as f32 * dy) * s;
                if score <= best_score {
                    continue;
                }
                let (gnx, gny) = (self.gx[nb] as f32, self.gy[nb] as f32);
                let gn = (gnx * gnx + gny * gny).sqrt();
                // Same polarity, directions within 45 degrees.
                if gnx * gcx + gny * gcy < 0.707 * gn * gc {
                    continue;
                }
                (best, step) = (nb, (ou, ov));
                best_score = score;
            }
            if best == usize::MAX {
                return;
            }
            self.flag[best] = USED;
            out.push(best as u32);
            // Edge pixels next to both the current and the chosen pixel, ahead of the current one, are the
            // other half of a staircase (edges near 45 degrees): absorb them so that they do not start a
            // parallel duplicate chain. Offsets from the current pixel: edge pixels lie at least two pixels
            // inside the image, so a neighbour's column and row are the current one's plus the offset.
            // (The flag is tested first: most neighbours are not free edge pixels.)
            for &(ou, ov) in OFF.iter() {
                let nb = (cur as isize + ov * wi + ou) as usize;
                if self.flag[nb] != EDGE
                    || (ou - step.0).abs() > 1
                    || (ov - step.1).abs() > 1
                    || (ou as f32 * dx + ov as f32 * dy) <= 0.0
                {
                    continue;
                }
                self.flag[nb] = USED;
            }
            let (tx, ty) = self.tangent(best);
            if tx * dx + ty * dy >= 0.0 {
                (dx, dy) = (tx, ty);
            } else {
                (dx, dy) = (-tx, -ty);
            }
            cur = best;
        }
    }
}

/// Column and row of pixel indices given in raster order (ascending): the row is carried from one index to
/// the next, a division only when an index lies beyond the next row.
#[derive(Debug, Default)]
struct RowCursor {
    v: usize,
    row_start: usize,
}

impl RowCursor {
    /// `(idx % w, idx / w)`, for `idx` not below the previous one.
    #[inline]
    fn at(&mut self, idx: usize, w: usize) -> (usize, usize) {
        let ahead = idx.wrapping_sub(self.row_start);
        if ahead >= w {
            if ahead < 2 * w {
                (self.v, self.row_start) = (self.v + 1, self.row_start + w);
            } else {
                (self.v, self.row_start) = (idx / w, idx / w * w);
            }
        }
        (idx - self.row_start, self.v)
    }
}

/// Pixels of one block of the candidates' compaction in [`sobel_generic`]: a block without a pixel above the
/// threshold is skipped whole.
const CANDIDATE_BLOCK: usize = 16;

/// Sobel derivatives and squared magnitude of the interior pixels; appends the indices of pixels whose squared
/// magnitude exceeds `t2` to `cand` (which must hold `w * h + 1` entries) and returns their count. The
/// derivatives are summed in 16-bit lanes (at most 4 x 255 in magnitude), the squares in 32-bit ones.
#[inline(always)]
fn sobel_generic(
    image: &GrayView<'_>,
    t2: u32,
    gx: &mut [i16],
    gy: &mut [i16],
    m2: &mut [u32],
    cand: &mut [u32],
) -> usize {
    let (w, h) = (image.width(), image.height());
    let n = w - 2;
    let mut count = 0;
    for v in 1..h - 1 {
        let r0 = &image.row(v - 1)[..n + 2];
        let r1 = &image.row(v)[..n + 2];
        let r2 = &image.row(v + 1)[..n + 2];
        let base = v * w + 1;
        let gxr = &mut gx[base..base + n];
        let gyr = &mut gy[base..base + n];
        let mr = &mut m2[base..base + n];
        for k in 0..n {
            let a = r0[k] as i16;
            let b = r0[k + 1] as i16;
            let c = r0[k + 2] as i16;
            let d = r1[k] as i16;
            let f = r1[k + 2] as i16;
            let g = r2[k] as i16;
            let hh = r2[k + 1] as i16;
            let i = r2[k + 2] as i16;
            let x = (c + 2 * f + i) - (a + 2 * d + g);
            let y = (g + 2 * hh + i) - (a + 2 * b + c);
            gxr[k] = x;
            gyr[k] = y;
            let (x, y) = (x as i32, y as i32);
            mr[k] = (x * x + y * y) as u32;
        }
        // Branch-free compaction of the pixels above the threshold, block by block.
        let cr = &mut cand[count..count + n + 1];
        let mut c = 0;
        for (j, block) in mr.chunks(CANDIDATE_BLOCK).enumerate() {
            if block.iter().fold(0, |a, &m| a.max(m)) <= t2 {
                continue;
            }
            let first = base + j * CANDIDATE_BLOCK;
            for (k, &m) in block.iter().enumerate() {
                cr[c] = (first + k) as u32;
                c += (m > t2) as usize;
            }
        }
        count += c;
    }
    count
}

/// Working buffers of [`noise_sigma`]: the histogram of the responses and one row of them.
#[derive(Debug, Default)]
pub(crate) struct NoiseWork {
    hist: Vec<u32>,
    row: Vec<u16>,
}

/// `|response|` of Immerkaer's mask `[1 -2 1; -2 4 -2; 1 -2 1]` at the columns `1..w - 1` of the row `r1`
/// (rows `r0` above and `r2` below, `w` pixels each) into `out[..w - 2]`; 16-bit lanes (at most 8 x 255 in
/// magnitude), which the vectorizer widens to 256-bit ones.
#[inline(always)]
fn laplacian_row_generic(r0: &[u8], r1: &[u8], r2: &[u8], out: &mut [u16]) {
    let n = out
        .len()
        .min(r0.len().saturating_sub(2))
        .min(r1.len().saturating_sub(2))
        .min(r2.len().saturating_sub(2));
    let (r0, r1, r2, out) = (&r0[..n + 2], &r1[..n + 2], &r2[..n + 2], &mut out[..n]);
    for k in 0..n {
        let corners = r0[k] as i16 + r0[k + 2] as i16 + r2[k] as i16 + r2[k + 2] as i16;
        let sides = r0[k + 1] as i16 + r2[k + 1] as i16 + r1[k] as i16 + r1[k + 2] as i16;
        out[k] = (corners - 2 * sides + 4 * r1[k + 1] as i16).unsigned_abs();
    }
}

/// [`laplacian_row_generic`], vectorized for AVX2 where the CPU has it (the same integers).
fn laplacian_row(r0: &[u8], r1: &[u8], r2: &[u8], out: &mut [u16]) {
    crate::simd::avx2_or_generic!(laplacian_row_generic(r0: &[u8], r1: &[u8], r2: &[u8], out: &mut [u16]) -> ())
}

/// Robust estimate of the standard deviation of additive white noise (gray levels): the median absolute response
/// to Immerkaer's mask `[1 -2 1; -2 4 -2; 1 -2 1]` (which cancels planar intensity; its response to noise has
/// standard deviation 6 sigma), on every fourth row and every other column. The median ignores edges as long as they cover less than half
/// of the image.
pub(crate) fn noise_sigma(image: &GrayView<'_>, work: &mut NoiseWork) -> f64 {
    const BINS: usize = 4096;
    let NoiseWork { hist, row } = work;
    hist.clear();
    hist.resize(BINS, 0);
    let (w, h) = (image.width(), image.height());
    row.resize(w - 2, 0);
    let mut count = 0u64;
    for v in (1..h - 1).step_by(4) {
        // Every column's response, then the histogram of every other one (columns 1, 3, ...).
        laplacian_row(image.row(v - 1), image.row(v), image.row(v + 1), row);
        for &s in row.iter().step_by(2) {
            hist[(s as usize).min(BINS - 1)] += 1;
        }
        count += (w - 2).div_ceil(2) as u64;
    }
    // Median of |response|, linearly interpolated inside its bin (responses are integers).
    let half = count as f64 / 2.0;
    let mut acc = 0.0;
    for (b, &c) in hist.iter().enumerate() {
        let next = acc + c as f64;
        if next >= half && c > 0 {
            let median = b as f64 - 0.5 + (half - acc) / c as f64;
            // |N(0, (6 sigma)^2)| has median 0.6745 * 6 sigma.
            return median.max(0.0) / (0.674_489_750 * 6.0);
        }
        acc = next;
    }
    0.0
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The carried row gives the division's column and row at every ascending index: steps within a row, to
    /// the next row, across many rows, on rows 1 and 5000 pixels wide.
    #[test]
    fn row_cursor_equals_division() {
        for w in [1usize, 3, 97, 5000] {
            let mut rows = RowCursor::default();
            let mut idx = 0usize;
            for step in
                (0..4000usize).map(|i| ((i * 2_654_435_761usize) >> 7) % [2, 3 * w, 40 * w + 7][i % 3])
            {
                idx += step;
                assert_eq!(rows.at(idx, w), (idx % w, idx / w), "width {w}, index {idx}");
            }
        }
    }

    /// The Sobel kernel, portable and dispatched (AVX2 where the CPU has it), equals its per-pixel
    /// definition: the derivatives and squared magnitude of every interior pixel, and the candidates (the
    /// pixels above the threshold, in raster order), on images with flat regions (blocks skipped whole) and
    /// texture, widths that leave a short last block, at several thresholds.
    #[test]
    fn sobel_equals_its_per_pixel_definition_in_both_builds() {
        for (w, h) in [(3usize, 3usize), (19, 7), (64, 40), (101, 33)] {
            let img: Vec<u8> = (0..w * h)
                .map(|i| {
                    let (u, v) = (i % w, i / w);
                    if (u / 8 + v / 5) % 3 == 0 { 90 } else { ((i * 2_654_435_761usize) >> 11) as u8 }
                })
                .collect();
            let view = GrayView::new(w, h, &img).unwrap();
            let px = |u: usize, v: usize| img[v * w + u] as i32;
            let mut partial = false;
            for t2 in [0u32, 5_000, 200_000, 3_000_000] {
                let mut want = Vec::new();
                let mut want_g = vec![(0i16, 0i16, 0u32); w * h];
                for v in 1..h - 1 {
                    for u in 1..w - 1 {
                        // The kernels as tables: row `dy`, column `dx` of the 3x3 neighbourhood.
                        let apply = |kernel: [[i32; 3]; 3]| -> i32 {
                            (0..3)
                                .map(|dy| {
                                    (0..3).map(|dx| kernel[dy][dx] * px(u + dx - 1, v + dy - 1)).sum::<i32>()
                                })
                                .sum()
                        };
                        let x = apply([[-1, 0, 1], [-2, 0, 2], [-1, 0, 1]]);
                        let y = apply([[-1, -2, -1], [0, 0, 0], [1, 2, 1]]);
                        let m = (x * x + y * y) as u32;
                        want_g[v * w + u] = (x as i16, y as i16, m);
                        if m > t2 {
                            want.push((v * w + u) as u32);
                        }
                    }
                }
                let mut map = EdgeMap { width: w, height: h, ..EdgeMap::default() };
                (map.gx, map.gy, map.m2) = (vec![0; w * h], vec![0; w * h], vec![0; w * h]);
                map.sobel(&view, t2);
                let got_g: Vec<_> = (0..w * h).map(|i| (map.gx[i], map.gy[i], map.m2[i])).collect();
                assert_eq!(got_g, want_g, "{w}x{h}, dispatched");
                assert_eq!(&map.candidates[..map.n_candidates], &want[..], "{w}x{h} t2 {t2}, dispatched");
                let (mut gx, mut gy, mut m2) = (vec![0; w * h], vec![0; w * h], vec![0; w * h]);
                let mut cand = vec![0; w * h + 1];
                let count = sobel_generic(&view, t2, &mut gx, &mut gy, &mut m2, &mut cand);
                let got_g: Vec<_> = (0..w * h).map(|i| (gx[i], gy[i], m2[i])).collect();
                assert_eq!(got_g, want_g, "{w}x{h}, portable");
                assert_eq!(&cand[..count], &want[..], "{w}x{h} t2 {t2}, portable");
                partial |= count > 0 && count < (w - 2) * (h - 2);
            }
            assert!(partial || w < 64, "{w}x{h}: no threshold keeps some pixels and not others");
        }
    }

    /// The noise estimate as it was written per sample (the mask's response at every fourth row and every
    /// other column, into the histogram): the same value bit for bit; and the mask's rows, portable and
    /// dispatched (AVX2 where the CPU has it), equal the per-pixel response.
    #[test]
    fn noise_sigma_equals_the_per_sample_histogram_in_both_builds() {
        let reference = |image: &GrayView<'_>| {
            let mut hist = vec![0u32; 4096];
            let (w, h) = (image.width(), image.height());
            let mut count = 0u64;
            for v in (1..h - 1).step_by(4) {
                let (r0, r1, r2) = (image.row(v - 1), image.row(v), image.row(v + 1));
                for u in (1..w - 1).step_by(2) {
                    let s = r0[u - 1] as i32 + r0[u + 1] as i32 + r2[u - 1] as i32 + r2[u + 1] as i32
                        - 2 * (r0[u] as i32 + r2[u] as i32 + r1[u - 1] as i32 + r1[u + 1] as i32)
                        + 4 * r1[u] as i32;
                    hist[(s.unsigned_abs() as usize).min(4095)] += 1;
                }
                count += (w - 2).div_ceil(2) as u64;
            }
            let (half, mut acc) = (count as f64 / 2.0, 0.0);
            for (b, &c) in hist.iter().enumerate() {
                let next = acc + c as f64;
                if next >= half && c > 0 {
                    return (b as f64 - 0.5 + (half - acc) / c as f64).max(0.0) / (0.674_489_750 * 6.0);
                }
                acc = next;
            }
            0.0
        };
        let mut work = NoiseWork::default();
        for (w, h, amplitude) in [(3usize, 3usize, 255usize), (40, 17, 9), (97, 61, 40), (128, 9, 255)] {
            let img: Vec<u8> =
                (0..w * h).map(|i| (100 + ((i * 2_654_435_761usize) >> 9) % amplitude) as u8).collect();
            let view = GrayView::new(w, h, &img).unwrap();
            let (got, want) = (noise_sigma(&view, &mut work), reference(&view));
            assert_eq!(got.to_bits(), want.to_bits(), "{w}x{h}: {got} vs {want}");
            assert!(want > 0.0 || w == 3, "{w}x{h}: no noise measured");
            for v in 1..h - 1 {
                let (r0, r1, r2) = (view.row(v - 1), view.row(v), view.row(v + 1));
                let (mut generic, mut dispatched) = (vec![0u16; w - 2], vec![0u16; w - 2]);
                laplacian_row_generic(r0, r1, r2, &mut generic);
                laplacian_row(r0, r1, r2, &mut dispatched);
                let want: Vec<u16> = (1..w - 1)
                    .map(|u| {
                        let p = |r: &[u8], du: usize| r[u + du - 1] as i32;
                        let s = p(r0, 0) + p(r0, 2) + p(r2, 0) + p(r2, 2)
                            - 2 * (p(r0, 1) + p(r2, 1))
                            - 2 * (p(r1, 0) + p(r1, 2))
                            + 4 * p(r1, 1);
                        s.unsigned_abs() as u16
                    })
                    .collect();
                assert_eq!((&generic, &dispatched), (&want, &want), "{w}x{h} row {v}");
            }
        }
    }

    /// The suppression over the candidates equals its definition scanned over every pixel two or more inside
    /// the image: a pixel above the threshold is an edge when its squared magnitude exceeds the one before and
    /// is not below the one after along the horizontal or vertical gradient sector, at the parabola's
    /// sub-pixel position; the same edge pixels in raster order and the same positions bit for bit.
    #[test]
    fn suppression_equals_the_per_pixel_scan() {
        let (w, h) = (83usize, 57usize);
        let img: Vec<u8> = (0..w * h)
            .map(|i| {
                let (u, v) = (i % w, i / w);
                if (u + 2 * v) % 29 < 12 {
                    60 + (u % 7) as u8 * 20
                } else {
                    ((i * 2_654_435_761usize) >> 12) as u8
                }
            })
            .collect();
        let view = GrayView::new(w, h, &img).unwrap();
        let mut map = EdgeMap::default();
        for threshold in [1.0, 8.0, 30.0] {
            map.compute(&view, threshold);
            let t = (threshold * 8.0).min(4000.0);
            let t2 = (t * t) as u32;
            let (mut want, mut got) = (Vec::new(), Vec::new());
            for v in 2..h - 2 {
                for u in 2..w - 2 {
                    let i = v * w + u;
                    let m = map.m2[i];
                    let horizontal = (map.gy[i] as i32).abs() <= (map.gx[i] as i32).abs();
                    let (a, b) = if horizontal { (i - 1, i + 1) } else { (i - w, i + w) };
                    let (ma, mb) = (map.m2[a], map.m2[b]);
                    if m <= t2 || !(m > ma && m >= mb) {
                        continue;
                    }
                    let (sa, s, sb) = ((ma as f32).sqrt(), (m as f32).sqrt(), (mb as f32).sqrt());
                    let den = sa - 2.0 * s + sb;
                    let off = if den < 0.0 { (0.5 * (sa - sb) / den).clamp(-0.5, 0.5) } else { 0.0 };
                    let p = if horizontal { [u as f32 + off, v as f32] } else { [u as f32, v as f32 + off] };
                    want.push((i, p[0].to_bits(), p[1].to_bits()));
                }
            }
            for &i in &map.edge_list {
                let p = map.sub[i as usize];
                got.push((i as usize, p[0].to_bits(), p[1].to_bits()));
            }
            assert!(want.len() > 50, "threshold {threshold}: {} edge pixels", want.len());
            assert_eq!(got, want, "threshold {threshold}");
        }
    }

    /// Every chained pixel lies at least two pixels inside the image (what `walk` relies on to step by
    /// offsets), on texture that runs up to the border, at a low and a high threshold.
    #[test]
    fn chained_pixels_lie_two_pixels_inside() {
        let (w, h) = (97usize, 61usize);
        let img: Vec<u8> =
            (0..w * h).map(|i| ((i * 2_654_435_761usize) >> 13) as u8 ^ ((i % w) * 9) as u8).collect();
        let view = GrayView::new(w, h, &img).unwrap();
        let mut map = EdgeMap::default();
        for threshold in [2.0, 20.0] {
            map.compute(&view, threshold);
            assert!(map.chain_points.len() > 100, "{} chained pixels", map.chain_points.len());
            for &i in &map.chain_points {
                let (u, v) = (i as usize % w, i as usize / w);
                assert!((2..w - 2).contains(&u) && (2..h - 2).contains(&v), "pixel ({u}, {v})");
            }
        }
    }
}

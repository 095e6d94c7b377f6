//! Sobel gradient, non-maximum suppression with sub-pixel ridge positions, and edge chains.

use super::GrayView;

/// Edge flag values.
const NONE: u8 = 0;
const EDGE: u8 = 1;
const USED: u8 = 2;

/// tan(22.5 deg) in parts per 1024, for the direction sectors of the non-maximum suppression.
const TAN_22_5_Q10: i32 = 424;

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
}

impl EdgeMap {
    /// Gradient, edges and chains of `image`; `threshold` in gray levels per pixel.
    pub fn compute(&mut self, image: &GrayView<'_>, threshold: f64) {
        let (w, h) = (image.width(), image.height());
        let n = w * h;
        self.width = w;
        self.height = h;
        self.gx.resize(n, 0);
        self.gy.resize(n, 0);
        self.m2.clear();
        self.m2.resize(n, 0);
        self.flag.clear();
        self.flag.resize(n, NONE);
        self.sub.resize(n, [0.0; 2]);
        self.sobel(image);
        let t = (threshold * 8.0).min(4000.0);
        self.suppress((t * t) as u32);
        self.link();
    }

    fn sobel(&mut self, image: &GrayView<'_>) {
        let (w, h) = (self.width, self.height);
        for v in 1..h - 1 {
            let r0 = image.row(v - 1);
            let r1 = image.row(v);
            let r2 = image.row(v + 1);
            let base = v * w;
            let gx = &mut self.gx[base + 1..base + w - 1];
            let gy = &mut self.gy[base + 1..base + w - 1];
            let m2 = &mut self.m2[base + 1..base + w - 1];
            for k in 0..w - 2 {
                // k is u - 1.
                let a = r0[k] as i32;
                let b = r0[k + 1] as i32;
                let c = r0[k + 2] as i32;
                let d = r1[k] as i32;
                let f = r1[k + 2] as i32;
                let g = r2[k] as i32;
                let hh = r2[k + 1] as i32;
                let i = r2[k + 2] as i32;
                let x = (c + 2 * f + i) - (a + 2 * d + g);
                let y = (g + 2 * hh + i) - (a + 2 * b + c);
                gx[k] = x as i16;
                gy[k] = y as i16;
                m2[k] = (x * x + y * y) as u32;
            }
        }
    }

    fn suppress(&mut self, t2: u32) {
        let (w, h) = (self.width, self.height);
        let wi = w as isize;
        for v in 1..h - 1 {
            let base = v * w;
            for u in 1..w - 1 {
                let idx = base + u;
                let m = self.m2[idx];
                if m <= t2 {
                    continue;
                }
                let x = self.gx[idx] as i32;
                let y = self.gy[idx] as i32;
                let (ax, ay) = (x.abs(), y.abs());
                let (su, sv): (isize, isize) = if ay * 1024 <= ax * TAN_22_5_Q10 {
                    (1, 0)
                } else if ax * 1024 <= ay * TAN_22_5_Q10 {
                    (0, 1)
                } else if (x > 0) == (y > 0) {
                    (1, 1)
                } else {
                    (1, -1)
                };
                let step = sv * wi + su;
                let ma = self.m2[(idx as isize - step) as usize];
                let mb = self.m2[(idx as isize + step) as usize];
                if !(m > ma && m >= mb) {
                    continue;
                }
                self.flag[idx] = EDGE;
                let (sa, s, sb) = ((ma as f32).sqrt(), (m as f32).sqrt(), (mb as f32).sqrt());
                let den = sa - 2.0 * s + sb;
                let off = if den < 0.0 { (0.5 * (sa - sb) / den).clamp(-0.5, 0.5) } else { 0.0 };
                self.sub[idx] = [u as f32 + off * su as f32, v as f32 + off * sv as f32];
            }
        }
    }

    /// Links edge pixels into chains along the edge tangent, keeping the gradient polarity.
    fn link(&mut self) {
        self.chain_points.clear();
        self.chains.clear();
        let n = self.width * self.height;
        for start in 0..n {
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
            let mut best = usize::MAX;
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
                best = nb;
                best_score = score;
            }
            if best == usize::MAX {
                return;
            }
            self.flag[best] = USED;
            out.push(best as u32);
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

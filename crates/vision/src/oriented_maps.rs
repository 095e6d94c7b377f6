//! Oriented edge-strength maps of one image level and the best image shift of a set of oriented samples on
//! them, found by branch and bound (the coarse stage of [`crate::guess_search`]).
//!
//! The level is the image averaged over `k x k` blocks (on a window of it: the part the search can reach). Its
//! 3x3 Sobel gradient magnitude `m` is made **contrast-relative** ([`Strength::Relative`]):
//! `min(1, m / (factor * E + f))`, `E` the mean magnitude over the `(2 radius + 1)^2` window about the pixel (the local texture energy)
//! and `f` the magnitude of a step of `cap` gray levels (the floor that keeps noise in calm regions low), so
//! an edge beside calm surfaces scores 1 whatever its contrast and the image's resolution, and texture about
//! `1 / factor` (on photographic tables the strength of a fixed-threshold map saturates everywhere).
//! Quantized to `0..=255`, it goes to one of four maps by the
//! orientation of the gradient (normals at 0, 45, 90, 135 degrees, modulo 180), each dilated by one level pixel
//! (3x3 maximum), less the weaker of its values about 3 level pixels either side across the edge (texture is
//! busy on both sides of any line through it, an object's edge has at least one calm side). The **score** of
//! samples `(u, v, bin)` at an integer shift `s` is the mean of
//! `map[bin][(u, v) + s]` (0 outside the level).
//!
//! **Shift search** over the shifts `2 i` (`|i| <= steps` on each axis): the maps dilated twice more (5x5
//! maximum) bound the score of the 3x3 block of shifts `s + {-2, 0, 2}^2` from above. The blocks are visited in
//! decreasing order of their bound, and a block whose bound cannot beat the best shift found (or the caller's
//! floor) is skipped: the result is the exhaustive search's, at a fraction of its cost.

/// Four orientation maps and their bounds on a window of one image level.
pub struct OrientedMaps {
    /// Window width, level pixels.
    pub w: usize,
    /// Window height, level pixels.
    pub h: usize,
    /// The window's first column and row on the level.
    pub origin: (i32, i32),
    maps: [Vec<u8>; 4],
    bounds: [Vec<u8>; 4],
    padded: Padded,
}

/// The four maps and the four bound maps on the rectangle the caller asked for (`origin`, `w x h`): the maps 0
/// outside the level window, the bounds extended with the window's nearest value (the values of
/// [`OrientedMaps::sum`]), so that a shifted sample is read without a border test. The maps are stored for
/// the shifts of 2 level pixels and the bounds for the block centres, 6 apart ([`Phased`]).
#[derive(Default)]
struct Padded {
    origin: (i32, i32),
    w: usize,
    h: usize,
    maps: Phased,
    bounds: Phased,
}

/// Four planes of `w x h` (one per orientation bin) with their columns split by their remainder modulo the
/// shift stride `q`: plane `(b, r)` holds the columns `q j + r` one after the other, so the values one sample
/// reads at the shifts `q i, q (i + 1), ...` of a row are neighbours in memory ([`WindowSums`]).
#[derive(Default)]
struct Phased {
    q: usize,
    /// Columns per phase plane, `ceil(w / q)`.
    qw: usize,
    h: usize,
    data: Vec<u8>,
}

/// Bytes after a [`Phased`] buffer's last plane: a 16-byte read of [`window_group`] may overhang it.
const PHASED_SLACK: usize = 16;

impl Phased {
    /// The planes of the rows `row(b, y, out)` (each `w` values) on `[0, w) x [0, h)`, stride `q`.
    fn new(q: usize, w: usize, h: usize, row: impl Fn(usize, usize, &mut [u8])) -> Self {
        let qw = w.div_ceil(q);
        let mut data = vec![0u8; 4 * q * qw * h + PHASED_SLACK];
        let mut line = vec![0u8; w];
        for b in 0..4 {
            for y in 0..h {
                row(b, y, &mut line);
                for r in 0..q.min(w) {
                    let base = ((b * q + r) * h + y) * qw;
                    for (d, &v) in data[base..base + qw].iter_mut().zip(line[r..].iter().step_by(q)) {
                        *d = v;
                    }
                }
            }
        }
        Self { q, qw, h, data }
    }
}

/// Row `src` (a window row) on the padded columns, the first at window column `x0`: `fill` outside the
/// window, or the nearest window value without it.
fn padded_row(src: &[u8], x0: i64, fill: Option<u8>, out: &mut [u8]) {
    let (w, pw) = (src.len() as i64, out.len() as i64);
    if w == 0 {
        out.fill(fill.unwrap_or(0));
        return;
    }
    // Padded columns `[a, b)` fall inside the window.
    let (a, b) = ((-x0).clamp(0, pw), (w - x0).clamp(0, pw));
    let (a, b) = (a as usize, b.max(a) as usize);
    out[..a].fill(fill.unwrap_or(src[0]));
    out[b..].fill(fill.unwrap_or(src[src.len() - 1]));
    if b > a {
        let s0 = (a as i64 + x0) as usize;
        out[a..b].copy_from_slice(&src[s0..s0 + b - a]);
    }
}

impl Padded {
    /// The planes of `maps` and `bounds` (window `w x h` at `origin`) on the rectangle `[lo, hi)`.
    fn new(
        maps: &[Vec<u8>; 4],
        bounds: &[Vec<u8>; 4],
        (w, h, origin): (usize, usize, (i32, i32)),
        lo: (i32, i32),
        hi: (i32, i32),
    ) -> Self {
        let (pw, ph) = ((hi.0 - lo.0).max(0) as usize, (hi.1 - lo.1).max(0) as usize);
        if w == 0 || h == 0 || pw * ph > 1 << 22 {
            return Self::default();
        }
        let (x0, y0) = (lo.0 as i64 - origin.0 as i64, lo.1 as i64 - origin.1 as i64);
        let window_row = |y: usize| y as i64 + y0;
        let maps = Phased::new(2, pw, ph, |b, y, out| {
            let wy = window_row(y);
            if (0..h as i64).contains(&wy) {
                let wy = wy as usize;
                padded_row(&maps[b][wy * w..(wy + 1) * w], x0, Some(0), out);
            } else {
                out.fill(0);
            }
        });
        let bounds = Phased::new(6, pw, ph, |b, y, out| {
            let cy = window_row(y).clamp(0, h as i64 - 1) as usize;
            padded_row(&bounds[b][cy * w..(cy + 1) * w], x0, None, out);
        });
        Self { origin: lo, w: pw, h: ph, maps, bounds }
    }

    /// The samples as `(bin, x, y)` on the padded rectangle, when every shift within `reach` (either axis)
    /// keeps them inside.
    fn indices(&self, s: &LevelSamples, reach: i32) -> Option<Vec<(usize, usize, usize)>> {
        let ((u0, v0), (u1, v1)) = s.bounds()?;
        let (ox, oy) = self.origin;
        let inside = u0 - reach >= ox
            && v0 - reach >= oy
            && (u1 as i64 + reach as i64) < ox as i64 + self.w as i64
            && (v1 as i64 + reach as i64) < oy as i64 + self.h as i64;
        if !inside {
            return None;
        }
        let mut out = Vec::with_capacity(s.len());
        for (b, pts) in s.by_bin.iter().enumerate() {
            out.extend(pts.iter().map(|&(u, v)| (b, (u - ox) as usize, (v - oy) as usize)));
        }
        Some(out)
    }
}

/// The first read of each sample `(b, x, y)` on `planes` for the shifts `q (i, j)`, `|i|, |j| <= reach`
/// ([`WindowSums`]); None when a shift would leave the planes.
fn window_bases(planes: &Phased, pts: &[(usize, usize, usize)], reach: usize) -> Option<Vec<usize>> {
    let (q, qw, h) = (planes.q, planes.qw, planes.h);
    let n = 2 * reach + 1;
    let mut out = Vec::with_capacity(pts.len());
    for &(b, x, y) in pts {
        if x < q * reach || y < q * reach || x / q + reach >= qw || y + q * reach >= h || b >= 4 {
            return None;
        }
        out.push(((b * q + x % q) * h + y - q * reach) * qw + x / q - reach);
    }
    // The last read of a row: a 16-byte read from the start of its last group of 16 shifts.
    let last = out.iter().max().map_or(0, |&m| m + (n - 1) * q * qw + 16 * n.div_ceil(16));
    (last <= planes.data.len()).then_some(out)
}

/// Width of a group of shifts summed at once by [`window_group`] (16-bit lanes).
const GROUP: usize = 16;

/// Up to [`GROUP`] consecutive sums of one row of shifts: `out[l]` is the sum of `planes` at every base
/// ([`window_bases`]) moved by `offset + l` (a row offset plus the group's first column). Summed in 16-bit
/// lanes over at most 257 samples at a time (257 x 255 fits), which the vectorizer widens to 256-bit lanes.
#[inline(always)]
fn window_group_generic(data: &[u8], bases: &[usize], offset: usize, out: &mut [u32]) {
    let mut total = [0u32; GROUP];
    for chunk in bases.chunks(257) {
        let mut acc = [0u16; GROUP];
        for &b in chunk {
            let at = b + offset;
            let src = &data[at..at + GROUP];
            for l in 0..GROUP {
                acc[l] = acc[l].wrapping_add(src[l] as u16);
            }
        }
        for l in 0..GROUP {
            total[l] += acc[l] as u32;
        }
    }
    let m = out.len().min(GROUP);
    out[..m].copy_from_slice(&total[..m]);
}

/// [`window_group_generic`], vectorized for AVX2 where the CPU has it (the same integer sums).
fn window_group(data: &[u8], bases: &[usize], offset: usize, out: &mut [u32]) {
    crate::simd::avx2_or_generic!(window_group_generic(
        data: &[u8],
        bases: &[usize],
        offset: usize,
        out: &mut [u32],
    ) -> ())
}

/// The sums of the samples' values on `planes` at every shift `q (i, j)`, `|i|, |j| <= reach`, computed a
/// group of [`GROUP`] shifts of a row at a time when first asked for (`(2 reach + 1)^2` values, row-major
/// from `(-reach, -reach)`): the branch and bound reads a few blocks of shifts, not whole rows.
struct WindowSums<'a> {
    planes: &'a Phased,
    bases: Vec<usize>,
    reach: usize,
    sums: Vec<u32>,
    /// Groups per row, and which groups are computed (row-major).
    groups: usize,
    done: Vec<bool>,
}

impl<'a> WindowSums<'a> {
    fn new(planes: &'a Phased, pts: &[(usize, usize, usize)], reach: usize) -> Option<Self> {
        let bases = window_bases(planes, pts, reach)?;
        let n = 2 * reach + 1;
        let groups = n.div_ceil(GROUP);
        Some(Self { planes, bases, reach, sums: vec![0; n * n], groups, done: vec![false; n * groups] })
    }

    /// The sum at shift `q (i, j)` (`|i|, |j| <= reach`).
    fn at(&mut self, i: i32, j: i32) -> u32 {
        let n = 2 * self.reach + 1;
        let (c, r) = ((i + self.reach as i32) as usize, (j + self.reach as i32) as usize);
        let g = r * self.groups + c / GROUP;
        if !self.done[g] {
            let c0 = c / GROUP * GROUP;
            let offset = r * self.planes.q * self.planes.qw + c0;
            let out = &mut self.sums[r * n + c0..(r + 1) * n];
            window_group(&self.planes.data, &self.bases, offset, out);
            self.done[g] = true;
        }
        self.sums[r * n + c]
    }
}

/// Samples of one hypothesis on a level, grouped by orientation bin: the level pixel `(u, v)` of each.
#[derive(Clone, Debug, Default)]
pub struct LevelSamples {
    by_bin: [Vec<(i32, i32)>; 4],
    count: usize,
}

impl LevelSamples {
    /// Adds a sample at level position `(x, y)` (rounded to the nearest pixel) in orientation `bin`.
    pub fn push(&mut self, x: f64, y: f64, bin: usize) {
        let (u, v) = (x.round(), y.round());
        if u.abs() < 1e9 && v.abs() < 1e9 {
            self.by_bin[bin % 4].push((u as i32, v as i32));
            self.count += 1;
        }
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.count
    }

    /// No sample.
    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// The smallest and largest level pixel of the samples (None without samples).
    pub fn bounds(&self) -> Option<((i32, i32), (i32, i32))> {
        let mut it = self.by_bin.iter().flatten();
        let first = *it.next()?;
        Some(it.fold((first, first), |(lo, hi), &(u, v)| {
            ((lo.0.min(u), lo.1.min(v)), (hi.0.max(u), hi.1.max(v)))
        }))
    }
}

/// Orientation bin (0, 45, 90, 135 degrees, modulo 180) of a direction: the nearest of the four.
pub fn bin(x: f64, y: f64) -> usize {
    // tan(22.5 deg): the sector borders.
    const T: f64 = 0.414_213_562_373_095_1;
    let (x, y) = if y < 0.0 || (y == 0.0 && x < 0.0) { (-x, -y) } else { (x, y) };
    if y <= T * x.abs() {
        0
    } else if x.abs() <= T * y {
        2
    } else if x > 0.0 {
        1
    } else {
        3
    }
}

/// 3x3 maximum filter, in place (separable; plain index loops, which the compiler vectorizes).
fn dilate(m: &mut [u8], w: usize, h: usize) {
    if w == 0 || h == 0 {
        return;
    }
    let mut tmp = vec![0u8; w * h];
    for (src, dst) in m.chunks_exact(w).zip(tmp.chunks_exact_mut(w)) {
        dst[0] = src[0].max(src[(1).min(w - 1)]);
        if w > 2 {
            let inner = src[..w - 2].iter().zip(&src[1..w - 1]).zip(&src[2..]);
            for (d, ((&a, &b), &c)) in dst[1..w - 1].iter_mut().zip(inner) {
                *d = a.max(b).max(c);
            }
        }
        if w > 1 {
            dst[w - 1] = src[w - 2].max(src[w - 1]);
        }
    }
    for v in 0..h {
        let (a, b) = (v.saturating_sub(1), (v + 1).min(h - 1));
        let (ra, rv, rb) = (&tmp[a * w..a * w + w], &tmp[v * w..v * w + w], &tmp[b * w..b * w + w]);
        for (out, ((&x, &y), &z)) in m[v * w..v * w + w].iter_mut().zip(ra.iter().zip(rv).zip(rb)) {
            *out = x.max(y).max(z);
        }
    }
}

/// The step across an edge of each orientation bin (its normal, about 3 level pixels long).
const RIDGE_STEP: [(i32, i32); 4] = [(3, 0), (2, 2), (0, 3), (-2, 2)];

/// The edge strength minus the weaker of the strengths a step `(dx, dy)` either side across the edge (0 at
/// least): an edge beside a calm side keeps its strength, texture (busy on both sides) loses it.
fn isolated(m: &[u8], w: usize, h: usize, (dx, dy): (i32, i32)) -> Vec<u8> {
    // `m` with a border of zeros as wide as the step: the sides are read without a border test.
    let r = dx.unsigned_abs().max(dy.unsigned_abs()) as usize;
    let pw = w + 2 * r;
    let mut pad = vec![0u8; pw * (h + 2 * r)];
    for v in 0..h {
        pad[(v + r) * pw + r..(v + r) * pw + r + w].copy_from_slice(&m[v * w..(v + 1) * w]);
    }
    let at = |v: usize, dx: i32, dy: i32| {
        ((v + r) as i64 + dy as i64) as usize * pw + (r as i64 + dx as i64) as usize
    };
    let mut out = vec![0u8; w * h];
    for v in 0..h {
        let (a, b) = (at(v, dx, dy), at(v, -dx, -dy));
        let sides = pad[a..a + w].iter().zip(&pad[b..b + w]);
        for ((o, &c), (&x, &y)) in out[v * w..(v + 1) * w].iter_mut().zip(&m[v * w..(v + 1) * w]).zip(sides) {
            *o = c.saturating_sub(x.min(y));
        }
    }
    out
}

/// Block averages of `img` over `k x k` pixels, on the level window `(x0, y0, w, h)` (inside the level).
fn level(
    img: &crate::segments::GrayView<'_>,
    k: usize,
    (x0, y0, w, h): (usize, usize, usize, usize),
) -> Vec<f32> {
    let mut g = vec![0f32; w * h];
    for v in 0..h {
        for y in 0..k {
            let row = img.row((y0 + v) * k + y);
            for u in 0..w {
                let c = (x0 + u) * k;
                g[v * w + u] += row[c..c + k].iter().map(|&x| x as f32).sum::<f32>();
            }
        }
    }
    let norm = 1.0 / (k * k) as f32;
    g.iter_mut().for_each(|x| *x *= norm);
    g
}

/// How a level's gradient magnitude becomes a map value in `[0, 1]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Strength {
    /// `min(1, m / (factor * E + f))` (module documentation): contrast-relative.
    Relative {
        /// Half-width of the window of the local texture energy `E`, level pixels.
        radius: usize,
        /// Weight of the local texture energy.
        factor: f64,
    },
    /// `min(1, m / (8 k cap))`: the gradient capped at `cap` gray levels per full-resolution pixel.
    Capped,
}

impl Default for Strength {
    /// Contrast-relative over a 9x9 window (the level shows the object about 64 level pixels across: a
    /// seventh of it), weight 4: texture, whose pixels are about as strong as their window's mean, stays
    /// about 1/4.
    fn default() -> Self {
        Strength::Relative { radius: 4, factor: 4.0 }
    }
}

/// The 3x3 Sobel gradient of a level window: magnitude (0 on the border) and orientation bin of each pixel.
fn sobel(g: &[f32], w: usize, h: usize) -> (Vec<f32>, Vec<u8>) {
    let mut mag = vec![0f32; w * h];
    let mut dir = vec![0u8; w * h];
    let at = |u: usize, v: usize| g[v * w + u];
    for v in 1..h.saturating_sub(1) {
        for u in 1..w.saturating_sub(1) {
            let gx = at(u + 1, v - 1) + 2.0 * at(u + 1, v) + at(u + 1, v + 1)
                - at(u - 1, v - 1)
                - 2.0 * at(u - 1, v)
                - at(u - 1, v + 1);
            let gy = at(u - 1, v + 1) + 2.0 * at(u, v + 1) + at(u + 1, v + 1)
                - at(u - 1, v - 1)
                - 2.0 * at(u, v - 1)
                - at(u + 1, v - 1);
            mag[v * w + u] = (gx * gx + gy * gy).sqrt();
            dir[v * w + u] = bin(gx as f64, gy as f64) as u8;
        }
    }
    (mag, dir)
}

/// Mean of `m` over the `(2 r + 1)^2` window about each pixel (clipped to the image), from an integral image.
fn local_mean(m: &[f32], w: usize, h: usize, r: usize) -> Vec<f32> {
    let mut sat = vec![0f64; (w + 1) * (h + 1)];
    for v in 0..h {
        let mut row = 0f64;
        for u in 0..w {
            row += m[v * w + u] as f64;
            sat[(v + 1) * (w + 1) + u + 1] = sat[v * (w + 1) + u + 1] + row;
        }
    }
    let mut out = vec![0f32; w * h];
    for v in 0..h {
        let (y0, y1) = (v.saturating_sub(r), (v + r + 1).min(h));
        for u in 0..w {
            let (x0, x1) = (u.saturating_sub(r), (u + r + 1).min(w));
            let s = sat[y1 * (w + 1) + x1] - sat[y0 * (w + 1) + x1] - sat[y1 * (w + 1) + x0]
                + sat[y0 * (w + 1) + x0];
            out[v * w + u] = (s / ((y1 - y0) * (x1 - x0)) as f64) as f32;
        }
    }
    out
}

impl OrientedMaps {
    /// The maps of level `k` of `img` (module documentation), the gradient capped at `cap`, on the level
    /// pixels `[lo.0, hi.0) x [lo.1, hi.1)` (clipped to the level).
    pub fn new(
        img: &crate::segments::GrayView<'_>,
        k: usize,
        cap: f64,
        strength: Strength,
        lo: (i64, i64),
        hi: (i64, i64),
    ) -> Self {
        let k = k.max(1);
        let (lw, lh) = ((img.width() / k) as i64, (img.height() / k) as i64);
        let (x0, y0) = (lo.0.clamp(0, lw), lo.1.clamp(0, lh));
        let (x1, y1) = (hi.0.clamp(x0, lw), hi.1.clamp(y0, lh));
        let (w, h) = ((x1 - x0) as usize, (y1 - y0) as usize);
        let g = level(img, k, (x0 as usize, y0 as usize, w, h));
        let mut maps: [Vec<u8>; 4] = std::array::from_fn(|_| vec![0u8; w * h]);
        let (mag, dir) = sobel(&g, w, h);
        let cap = cap.max(1e-6) as f32;
        let (energy, factor, floor) = match strength {
            // The floor: the Sobel magnitude (4 steps) of a step of `cap` gray levels between level pixels.
            Strength::Relative { radius, factor } => {
                (local_mean(&mag, w, h, radius), factor as f32, 4.0 * cap)
            }
            Strength::Capped => (Vec::new(), 0.0, 8.0 * k as f32 * cap),
        };
        for (i, (&m, &b)) in mag.iter().zip(&dir).enumerate() {
            if m > 0.0 {
                let e = energy.get(i).copied().unwrap_or(0.0);
                let x = m / (factor * e + floor);
                maps[b as usize][i] = (x.min(1.0) * 255.0).round() as u8;
            }
        }
        for (b, m) in maps.iter_mut().enumerate() {
            dilate(m, w, h);
            *m = isolated(m, w, h, RIDGE_STEP[b]);
        }
        let mut bounds = maps.clone();
        for b in &mut bounds {
            dilate(b, w, h);
            dilate(b, w, h);
        }
        let origin = (x0 as i32, y0 as i32);
        let clip = |x: i64| x.clamp(-(1 << 24), 1 << 24) as i32;
        let padded = Padded::new(
            &maps,
            &bounds,
            (w, h, origin),
            (clip(lo.0.min(x0)), clip(lo.1.min(y0))),
            (clip(hi.0.max(x1)), clip(hi.1.max(y1))),
        );
        Self { w, h, origin, maps, bounds, padded }
    }

    /// Sum of `planes[bin][(u, v) + (dx, dy)]` over the samples: 0 outside the window, or with `clamp` the
    /// nearest window pixel's value (which keeps the bound maps' sums upper bounds at the border).
    fn sum(&self, planes: &[Vec<u8>; 4], s: &LevelSamples, dx: i32, dy: i32, clamp: bool) -> u32 {
        let (w, h) = (self.w as i32, self.h as i32);
        if w == 0 || h == 0 {
            return 0;
        }
        let (dx, dy) = (dx.saturating_sub(self.origin.0), dy.saturating_sub(self.origin.1));
        let mut total = 0u32;
        for (plane, pts) in planes.iter().zip(&s.by_bin) {
            for &(u, v) in pts {
                let (mut x, mut y) = (u.saturating_add(dx), v.saturating_add(dy));
                if clamp {
                    (x, y) = (x.clamp(0, w - 1), y.clamp(0, h - 1));
                }
                if x >= 0 && y >= 0 && x < w && y < h {
                    total += plane[(y * w + x) as usize] as u32;
                }
            }
        }
        total
    }

    /// Score of the samples at shift `(dx, dy)` level pixels: mean map value, in `[0, 1]`.
    pub fn score(&self, s: &LevelSamples, dx: i32, dy: i32) -> f64 {
        self.sum(&self.maps, s, dx, dy, false) as f64 / (255.0 * s.len().max(1) as f64)
    }

    /// The best shift `(score, dx, dy)` among `2 i`, `|i| <= steps` on each axis (module documentation);
    /// shifts scoring at most `floor` may be skipped (then the result is `(floor, 0, 0)` or below it when
    /// nothing beats `floor`).
    pub fn best_shift(&self, s: &LevelSamples, steps: i32, floor: f64) -> (f64, i32, i32) {
        // Block centres every 3 shifts (6 level pixels); each covers the shifts 2 (3 j + {-1, 0, 1}).
        let blocks = (steps + 1).div_euclid(3);
        // The padded planes when every shift read keeps the samples on them (the same sums, no border test).
        let tables = self.padded.indices(s, (6 * blocks + 2).max(2 * steps)).and_then(|pts| {
            let bounds = WindowSums::new(&self.padded.bounds, &pts, blocks.max(0) as usize)?;
            Some((bounds, WindowSums::new(&self.padded.maps, &pts, steps.max(0) as usize)?))
        });
        match tables {
            Some((mut bounds, mut maps)) => {
                self.branch_and_bound(s, steps, floor, |bx, by| bounds.at(bx, by), |ix, iy| maps.at(ix, iy))
            }
            None => self.branch_and_bound(
                s,
                steps,
                floor,
                |bx, by| self.sum(&self.bounds, s, 6 * bx, 6 * by, true),
                |ix, iy| self.sum(&self.maps, s, 2 * ix, 2 * iy, false),
            ),
        }
    }

    /// [`OrientedMaps::best_shift`] from the bound sum of each block (`bound(bx, by)`, the bound maps at the
    /// shift `6 (bx, by)`) and the map sum at each shift (`sum(ix, iy)`, at `2 (ix, iy)`): the blocks in
    /// decreasing order of their bound, each shift within `steps`, until a bound cannot beat the best.
    fn branch_and_bound(
        &self,
        s: &LevelSamples,
        steps: i32,
        floor: f64,
        mut bound: impl FnMut(i32, i32) -> u32,
        mut sum: impl FnMut(i32, i32) -> u32,
    ) -> (f64, i32, i32) {
        let n = 255.0 * s.len().max(1) as f64;
        let blocks = (steps + 1).div_euclid(3);
        let mut order: Vec<(u32, i32, i32)> =
            Vec::with_capacity(((2 * blocks + 1) * (2 * blocks + 1)).max(0) as usize);
        for by in -blocks..=blocks {
            for bx in -blocks..=blocks {
                order.push((bound(bx, by), bx, by));
            }
        }
        order.sort_unstable_by_key(|b| std::cmp::Reverse(b.0));
        let mut best = (f64::NEG_INFINITY, 0, 0);
        for (b, bx, by) in order {
            let b = b as f64 / n;
            if b <= best.0 || b <= floor {
                break;
            }
            for iy in 3 * by - 1..=3 * by + 1 {
                for ix in 3 * bx - 1..=3 * bx + 1 {
                    if ix.abs() > steps || iy.abs() > steps {
                        continue;
                    }
                    let sc = sum(ix, iy) as f64 / n;
                    if sc > best.0 {
                        best = (sc, 2 * ix, 2 * iy);
                    }
                }
            }
        }
        if best.0 == f64::NEG_INFINITY { (floor, 0, 0) } else { best }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::segments::GrayView;

    /// Pseudo-random blocks with a bright rectangle: the branch and bound finds the exhaustive search's best
    /// shift, and that shift puts the samples of the rectangle's outline on its edges.
    #[test]
    fn branch_and_bound_finds_the_exhaustive_best_shift() {
        let (w, h) = (160usize, 120usize);
        let mut img = vec![0u8; w * h];
        for (i, px) in img.iter_mut().enumerate() {
            let (u, v) = (i % w, i / w);
            let x = (((u / 5) as u32 * 7919 + (v / 5) as u32 * 104729) ^ 0x9e37).wrapping_mul(2654435761);
            *px = 40 + (x >> 27) as u8;
            if (60..100).contains(&u) && (40..80).contains(&v) {
                *px = 200;
            }
        }
        let g = GrayView::new(w, h, &img).unwrap();
        let maps = OrientedMaps::new(&g, 1, 20.0, Strength::Capped, (0, 0), (w as i64, h as i64));
        // The rectangle's outline 8 px right and 6 px down of where it is.
        let mut s = LevelSamples::default();
        for t in 0..40 {
            let t = t as f64;
            s.push(59.5 - 8.0 + t, 39.5 - 6.0, bin(0.0, 1.0));
            s.push(59.5 - 8.0 + t, 79.5 - 6.0, bin(0.0, 1.0));
            s.push(59.5 - 8.0, 39.5 - 6.0 + t, bin(1.0, 0.0));
            s.push(99.5 - 8.0, 39.5 - 6.0 + t, bin(1.0, 0.0));
        }
        let steps = 10;
        let mut exhaustive = (f64::NEG_INFINITY, 0, 0);
        for iy in -steps..=steps {
            for ix in -steps..=steps {
                let sc = maps.score(&s, 2 * ix, 2 * iy);
                if sc > exhaustive.0 {
                    exhaustive = (sc, 2 * ix, 2 * iy);
                }
            }
        }
        let found = maps.best_shift(&s, steps, 0.0);
        assert_eq!(found.0, exhaustive.0, "{found:?} vs {exhaustive:?}");
        assert_eq!((found.1, found.2), (8, 6), "{found:?}");
        // The same on a window around the rectangle and the shifts searched.
        let window = OrientedMaps::new(&g, 1, 20.0, Strength::Capped, (25, 10), (130, 110));
        assert_eq!(window.best_shift(&s, steps, 0.0), found);
        // A floor above the best skips everything.
        assert_eq!(maps.best_shift(&s, steps, 1.0).0, 1.0);
    }

    /// Maps asked for beyond the level (clipped to it) on samples near its corner: the padded planes' sums
    /// at every shift are the bordered sums (0 outside for the maps, the nearest window value for the
    /// bounds), and the branch and bound on them returns what it returns on the bordered sums, at every floor.
    #[test]
    fn padded_planes_read_as_the_bordered_maps() {
        let (w, h) = (90usize, 70usize);
        let img: Vec<u8> = (0..w * h).map(|i| ((i % w) / 6 * 37 + (i / w) / 5 * 91) as u8).collect();
        let g = GrayView::new(w, h, &img).unwrap();
        let maps =
            OrientedMaps::new(&g, 1, 20.0, Strength::default(), (-30, -25), (w as i64 + 30, h as i64 + 30));
        let mut s = LevelSamples::default();
        // 600 samples: the window sums' 16-bit lanes are emptied on the way.
        for t in 0..200 {
            let t = 0.15 * t as f64;
            s.push(2.0 + t, 3.0, 0);
            s.push(4.0, 1.0 + t, 2);
            s.push(80.0 - t, 50.0 + 0.5 * t, 1 + t as usize % 3);
        }
        let steps = 12;
        let blocks = (steps + 1) / 3;
        let pts = maps.padded.indices(&s, 2 * steps + 2).expect("inside the padded planes");
        let mut map_sums = WindowSums::new(&maps.padded.maps, &pts, steps as usize).unwrap();
        let mut bound_sums = WindowSums::new(&maps.padded.bounds, &pts, blocks as usize).unwrap();
        // Asked for in an order that computes the rows and their groups of shifts out of turn (25 shifts a
        // row: two groups), every shift twice.
        let n = 2 * steps + 1;
        for k in 0..2 * n * n {
            let at = (k * 7919) % (n * n);
            let (i, j) = (at % n - steps, at / n - steps);
            assert_eq!(map_sums.at(i, j), maps.sum(&maps.maps, &s, 2 * i, 2 * j, false), "({i}, {j})");
        }
        for j in -blocks..=blocks {
            for i in -blocks..=blocks {
                let bordered = maps.sum(&maps.bounds, &s, 6 * i, 6 * j, true);
                assert_eq!(bound_sums.at(i, j), bordered, "block ({i}, {j})");
            }
        }
        for floor in [f64::NEG_INFINITY, 0.0, 0.1, 0.2, 0.3, 1.0] {
            let bordered = maps.branch_and_bound(
                &s,
                steps,
                floor,
                |bx, by| maps.sum(&maps.bounds, &s, 6 * bx, 6 * by, true),
                |ix, iy| maps.sum(&maps.maps, &s, 2 * ix, 2 * iy, false),
            );
            assert_eq!(maps.best_shift(&s, steps, floor), bordered, "floor {floor}");
        }
        // Beyond the padded planes: none, and the bordered sums are used.
        assert!(maps.padded.indices(&s, 40).is_none());
        assert!(WindowSums::new(&maps.padded.maps, &pts, 40).is_none());
    }

    /// A group of window sums, portable and dispatched (AVX2 where the CPU has it), equals the plain sum of
    /// every base's byte at each lane, over 0 to 900 bases (the 16-bit lanes emptied every 257) and groups
    /// cut short at the row's end.
    #[test]
    fn window_groups_equal_the_plain_sums_in_both_builds() {
        let mut seed = 0x9e37_79b9u32;
        let mut next = move || {
            seed ^= seed << 13;
            seed ^= seed >> 17;
            seed ^= seed << 5;
            seed
        };
        let data: Vec<u8> = (0..5000).map(|_| next() as u8 | 0xc0).collect();
        for count in [0usize, 1, 256, 257, 258, 900] {
            let bases: Vec<usize> = (0..count).map(|_| next() as usize % 4000).collect();
            for (offset, len) in [(0usize, 16usize), (37, 16), (500, 9), (983, 1)] {
                let want: Vec<u32> =
                    (0..len).map(|l| bases.iter().map(|&b| data[b + offset + l] as u32).sum()).collect();
                let (mut generic, mut dispatched) = (vec![0u32; len], vec![0u32; len]);
                window_group_generic(&data, &bases, offset, &mut generic);
                window_group(&data, &bases, offset, &mut dispatched);
                assert_eq!(generic, want, "{count} bases at {offset}");
                assert_eq!(dispatched, want, "{count} bases at {offset}");
            }
        }
    }

    /// The 3x3 maximum and the isolation against their per-pixel definitions (every neighbour read with a
    /// border test, outside the map: absent for the maximum, 0 for the isolation), on random maps of sizes
    /// from 1 x 1 up, at the four steps.
    #[test]
    fn dilation_and_isolation_equal_their_per_pixel_definitions() {
        let value = |m: &[u8], w: usize, h: usize, u: i64, v: i64| {
            (u >= 0 && v >= 0 && (u as usize) < w && (v as usize) < h).then(|| m[v as usize * w + u as usize])
        };
        let mut seed = 0x2545_f491u32;
        for (w, h) in [(1, 1), (1, 5), (2, 2), (3, 7), (17, 4), (40, 31)] {
            let m: Vec<u8> = (0..w * h)
                .map(|_| {
                    seed ^= seed << 13;
                    seed ^= seed >> 17;
                    seed ^= seed << 5;
                    if seed.is_multiple_of(3) { 0 } else { (seed >> 8) as u8 }
                })
                .collect();
            let mut dilated = m.clone();
            dilate(&mut dilated, w, h);
            for v in 0..h as i64 {
                for u in 0..w as i64 {
                    let around = (-1..=1).flat_map(|dy| (-1..=1).map(move |dx| (dx, dy)));
                    let max = around.filter_map(|(dx, dy)| value(&m, w, h, u + dx, v + dy)).max();
                    assert_eq!(Some(dilated[v as usize * w + u as usize]), max, "{w}x{h} at ({u}, {v})");
                }
            }
            for step in RIDGE_STEP {
                let out = isolated(&m, w, h, step);
                for v in 0..h as i64 {
                    for u in 0..w as i64 {
                        let at = |du: i64, dv: i64| value(&m, w, h, u + du, v + dv).unwrap_or(0);
                        let (dx, dy) = (step.0 as i64, step.1 as i64);
                        let want = at(0, 0).saturating_sub(at(dx, dy).min(at(-dx, -dy)));
                        assert_eq!(out[v as usize * w + u as usize], want, "{w}x{h} {step:?} at ({u}, {v})");
                    }
                }
            }
        }
    }

    /// Samples along the horizontal line `y` from `x0` to `x1` (normals vertical).
    fn horizontal(y: f64, x0: usize, x1: usize) -> LevelSamples {
        let mut s = LevelSamples::default();
        for x in x0..x1 {
            s.push(x as f64, y, bin(0.0, 1.0));
        }
        s
    }

    /// Texture (pseudo-random 2 px blocks, 60 gray levels of range) on the left, a flat surface with a bright
    /// rectangle on the right: contrast-relative, the edge scores near 1 and the texture under half, and a
    /// third of the contrast changes neither; with the fixed cap the edge's score falls with its contrast.
    #[test]
    fn contrast_relative_strength_sets_edges_apart_from_texture() {
        let (w, h) = (160usize, 120usize);
        let draw = |gain: f64| {
            let mut img = vec![0u8; w * h];
            for (i, px) in img.iter_mut().enumerate() {
                let (u, v) = (i % w, i / w);
                let x = (((u / 2) as u32 * 7919 + (v / 2) as u32 * 104729) ^ 0x9e37).wrapping_mul(2654435761);
                let g = if u < 70 {
                    100.0 + ((x >> 26) as f64 - 32.0)
                } else if (95..145).contains(&u) && (40..80).contains(&v) {
                    160.0
                } else {
                    100.0
                };
                *px = (100.0 + (g - 100.0) * gain).round() as u8;
            }
            img
        };
        let (edge, texture) = (horizontal(39.5, 100, 140), horizontal(60.0, 10, 60));
        for gain in [1.0, 1.0 / 3.0] {
            let img = draw(gain);
            let g = GrayView::new(w, h, &img).unwrap();
            let relative = OrientedMaps::new(&g, 1, 5.0, Strength::default(), (0, 0), (w as i64, h as i64));
            let (e, t) = (relative.score(&edge, 0, 0), relative.score(&texture, 0, 0));
            assert!(e > 0.8 && t < 0.5, "gain {gain}: edge {e:.2}, texture {t:.2}");
        }
        // The fixed cap (at 20 gray levels per pixel): a third of the contrast, a third of the edge's score.
        let img = draw(1.0 / 3.0);
        let g = GrayView::new(w, h, &img).unwrap();
        let capped = OrientedMaps::new(&g, 1, 20.0, Strength::Capped, (0, 0), (w as i64, h as i64));
        let e = capped.score(&edge, 0, 0);
        assert!(e < 0.6, "capped: edge {e:.2}");
    }
}

//! The tracker's fast path: one pass of the soft-thresholded centroid over elliptic windows (integer sums
//! over analytic row spans), in a portable build and an AVX2 build of 16-pixel lanes.

use crate::image::GrayImage;
use geometry::Point2;

/// Radii of the windows of [`soft_pass`] (in `ρ`, the shape's equivalent-circle distance), pixels.
#[derive(Debug, Clone, Copy)]
pub(super) struct Radii {
    /// Interior (contrast): `ρ ≤ inner`.
    pub(super) inner: f64,
    /// Centroid window: `ρ ≤ window`.
    pub(super) window: f64,
    /// Outer limit of the background band `window < ρ ≤ outer`.
    pub(super) outer: f64,
}

/// One pass's windows about `c` (shape `N`, det 1; radii in `ρ`) and soft threshold `(lo, hi, mid)`: the
/// weight `clamp(I − lo, 0, hi − lo)`, the band's dark pixels those below `mid`.
#[derive(Debug, Clone, Copy)]
pub(super) struct Window {
    /// Centre, pixels.
    pub(super) c: Point2,
    /// Shape `[N_uu, N_uv, N_vv]`.
    pub(super) shape: [f64; 3],
    /// Radii of the interior, the centroid window and the band's outer limit.
    pub(super) radii: Radii,
    /// Soft threshold, gray levels.
    pub(super) thr: (i32, i32, i32),
}

impl Window {
    /// `1 / N_uu` and the squared outer, window and inner radii over `N_uu` (the spans' discriminants).
    #[inline(always)]
    fn span_terms(&self) -> (f64, [f64; 3]) {
        let (inv_nuu, r) = (1.0 / self.shape[0], &self.radii);
        (inv_nuu, [r.outer.powi(2) * inv_nuu, r.window.powi(2) * inv_nuu, r.inner.max(0.0).powi(2) * inv_nuu])
    }
}

/// Soft-threshold moments over a window (`w` in gray levels, `0..=hi − lo`; `du, dv` about an integer
/// origin): Σ w, Σ w du, Σ w dv, Σ w du², Σ w du dv, Σ w dv².
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub(super) struct SoftSums {
    pub(super) m: i64,
    pub(super) mu: i64,
    pub(super) mv: i64,
    pub(super) muu: i64,
    pub(super) muv: i64,
    pub(super) mvv: i64,
}

/// What one pass of [`Measurer::refine`](super::Measurer::refine) sums.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub(super) struct Pass {
    /// Integer origin of `du, dv` (the pixel nearest the window's centre).
    pub(super) origin: (i64, i64),
    /// Soft moments over the centroid window.
    pub(super) t: SoftSums,
    /// Σ w, Σ w du, Σ w dv over the background band.
    pub(super) band_m: i64,
    pub(super) band_mu: i64,
    pub(super) band_mv: i64,
    /// Count and sum of the interior pixels.
    pub(super) n_in: i64,
    pub(super) s_in: i64,
    /// Count and sum of the band's pixels below half contrast.
    pub(super) n_bg: i64,
    pub(super) s_bg: i64,
}

/// `⌊x⌋` and `⌈x⌉` for −4096 < x < 2³¹ − 4096 (one addition and one truncating conversion, not the libm
/// call that `f64::floor` costs on baseline x86-64); outside that range they are off by at most one, which
/// only matters for windows that [`soft_pass`] rejects anyway.
#[inline]
fn ifloor(x: f64) -> i64 {
    (x + 4096.0) as i64 - 4096
}

#[inline]
fn iceil(x: f64) -> i64 {
    4096 - (4096.0 - x) as i64
}

/// One pass of [`Measurer::refine`](super::Measurer::refine): the windows are the ellipses
/// `ρ(q) = √(qᵀ N q) ≤ r` about `c` (`shape` = `N`, det 1), walked row by row over analytic spans; `None`
/// when the outer window leaves the image. With AVX2, each row's outer span in lanes of 16 pixels with masks
/// for the three spans ([`soft_pass_lanes`]); else branch-free integer loops over each span (vectorized by
/// the compiler). Both give the same sums.
pub(super) fn soft_pass(img: &GrayImage, win: &Window, spans: &mut [[i32; 6]]) -> Option<Pass> {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            return unsafe { lanes::soft_pass_lanes(img, win, spans) };
        }
    }
    soft_pass_generic(img, win, spans)
}

/// The origin `(cu, cv)` (the pixel nearest `c`), the first row `v0` and the number of rows of a pass;
/// `None` when the window leaves the image's rows or a span buffer of `len` rows.
#[inline(always)]
fn pass_window(img: &GrayImage, win: &Window, len: usize) -> Option<((i64, i64), i64, usize)> {
    let Window { c, shape, radii, .. } = *win;
    let h = img.height() as i64;
    let (cu, cv) = (c.x.round() as i64, c.y.round() as i64);
    // Half-extent along v of ρ ≤ r is r √(N_uu / det N) = r √N_uu.
    let ext = radii.outer * shape[0].sqrt();
    let (v0, v1) = (iceil(c.y - ext), ifloor(c.y + ext));
    if v0 < 0 || v1 >= h || v1 < v0 || (v1 - v0) as usize >= len {
        return None;
    }
    Some(((cu, cv), v0, (v1 - v0) as usize + 1))
}

/// The rows `v0 + k` of a pass (image width `w`) with their spans `spans[k]`, leaving out the rows whose outer
/// span is empty; `None` for a row whose outer span leaves the image (then the pass has no result).
#[inline(always)]
fn pass_rows(spans: &[[i32; 6]], v0: i64, w: i64) -> impl Iterator<Item = Option<(i64, &[i32; 6])>> {
    spans.iter().enumerate().filter_map(move |(k, sp)| {
        let (a, b) = (sp[0] as i64, sp[1] as i64);
        (b >= a).then_some((a >= 0 && b < w).then_some((v0 + k as i64, sp)))
    })
}

/// [`soft_pass`] without AVX2: loops over each span.
fn soft_pass_generic(img: &GrayImage, win: &Window, spans: &mut [[i32; 6]]) -> Option<Pass> {
    let thr = win.thr;
    let (lo, hi, mid) = thr;
    let (lo16, range16, mid16) = (lo as i16, (hi - lo) as i16, mid as i16);
    let w = img.width() as i64;
    let data = img.data();
    let ((cu, cv), v0, n) = pass_window(img, win, spans.len())?;
    row_spans(&mut spans[..n], v0, win);
    let mut p = Pass { origin: (cu, cv), ..Default::default() };
    for row in pass_rows(&spans[..n], v0, w) {
        let (iv, sp) = row?;
        let [o_lo, o_hi, t_lo, t_hi, i_lo, i_hi] = sp.map(|x| x as i64);
        let row = &data[(iv * w) as usize..((iv + 1) * w) as usize];
        let dv = iv - cv;
        let (mut bm, mut bmu, mut nb, mut sb) = (0i32, 0i32, 0i32, 0i32);
        if t_hi >= t_lo {
            let seg = &row[t_lo as usize..=t_hi as usize];
            let off = (t_lo - cu) as i32;
            let (mut rm, mut rmu, mut rmuu) = (0i32, 0i32, 0i32);
            for (j, &px) in seg.iter().enumerate() {
                // i16 products (|du| ≤ 61, w ≤ 255, |w du| < 2¹⁵) widened to i32: multiply-add vector code.
                let du = (j as i32 + off) as i16;
                let wt = (px as i16 - lo16).clamp(0, range16);
                let wdu = wt * du;
                rm += wt as i32;
                rmu += wdu as i32;
                rmuu += wdu as i32 * du as i32;
            }
            let (rm, rmu) = (rm as i64, rmu as i64);
            p.t.m += rm;
            p.t.mu += rmu;
            p.t.mv += rm * dv;
            p.t.muu += rmuu as i64;
            p.t.muv += rmu * dv;
            p.t.mvv += rm * dv * dv;
            if i_hi >= i_lo {
                p.n_in += i_hi - i_lo + 1;
                p.s_in += row[i_lo as usize..=i_hi as usize].iter().map(|&x| x as u32).sum::<u32>() as i64;
            }
            for (a, b) in [(o_lo, t_lo - 1), (t_hi + 1, o_hi)] {
                band_sums(row, a, b, cu, (lo16, range16, mid16), (&mut bm, &mut bmu, &mut nb, &mut sb));
            }
        } else {
            band_sums(row, o_lo, o_hi, cu, (lo16, range16, mid16), (&mut bm, &mut bmu, &mut nb, &mut sb));
        }
        p.band_m += bm as i64;
        p.band_mu += bmu as i64;
        p.band_mv += bm as i64 * dv;
        p.n_bg += nb as i64;
        p.s_bg += sb as i64;
    }
    Some(p)
}

/// The soft centroid's mass and first moments over one ellipse `ρ ≤ window.radii.outer` about `c`:
/// `(origin, Σ w, Σ w du, Σ w dv)` with `w = clamp(I − lo, 0, hi − lo)` and `du, dv` about the pixel
/// nearest `c` (at most `spans.len()` rows; `spans` is scratch for the rows' spans); `None` when the
/// ellipse leaves the image. Three sums a pixel instead of [`soft_pass`]'s thirteen: it re-centres a window on a
/// blob when the prediction is off, before the full pass. With AVX2 (chosen at run time) 16 pixels a step
/// in lanes; the same integer sums either way.
pub(super) fn soft_centroid(
    img: &GrayImage,
    win: &Window,
    spans: &mut [[i32; 6]],
) -> Option<((i64, i64), i64, i64, i64)> {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            return unsafe { lanes::soft_centroid_lanes(img, win, spans) };
        }
    }
    soft_centroid_generic(img, win, spans)
}

/// The row terms of the ellipse spans at `qv = v − c_y`: `ρ² = N_uu (qu + pb)² − N_uu pb² + N_vv qv²`, so the
/// span of `ρ² ≤ r²` is `u ∈ x0 ± √(base + r²/N_uu)` with `x0 = c_u − pb`, `base = pb² − N_vv qv² / N_uu`
/// (`pb = N_uv qv / N_uu`); returns `(x0, base)`. The one home of the formula (the AVX2 lanes compute the same
/// operations four rows at a time).
#[inline(always)]
fn row_terms(win: &Window, qv: f64, inv_nuu: f64) -> (f64, f64) {
    let Window { c, shape: [_, nuv, nvv], .. } = *win;
    let pb = nuv * qv * inv_nuu;
    (c.x - pb, pb * pb - nvv * qv * qv * inv_nuu)
}

/// The inclusive pixel span `[⌈x0 − hw⌉, ⌊x0 + hw⌋]`, `hw = √(base + r2)`, of a row with [`row_terms`]
/// `(x0, base)`; `(1, 0)` (empty) when `base + r2 < 0`. Branch-free square root, so rows pipeline.
#[inline(always)]
fn span(x0: f64, base: f64, r2: f64) -> (i64, i64) {
    let d = base + r2;
    let hw = d.max(0.0).sqrt();
    if d < 0.0 { (1, 0) } else { (iceil(x0 - hw), ifloor(x0 + hw)) }
}

/// The span `[a, b]` of row `iv` of the ellipse `ρ² ≤ r2` (`r2` over `N_uu`, as [`Window::span_terms`]
/// gives it) about `win.c`; `b < a` when the row misses it.
#[inline(always)]
fn outer_span(win: &Window, iv: i64, inv_nuu: f64, r2: f64) -> (i64, i64) {
    let (x0, base) = row_terms(win, iv as f64 - win.c.y, inv_nuu);
    span(x0, base, r2)
}

/// [`soft_centroid`] without AVX2.
fn soft_centroid_generic(
    img: &GrayImage,
    win: &Window,
    spans: &[[i32; 6]],
) -> Option<((i64, i64), i64, i64, i64)> {
    let rows = spans.len();
    let (lo, hi, _) = win.thr;
    let (lo16, range16) = (lo as i16, (hi - lo) as i16);
    let (w, data) = (img.width() as i64, img.data());
    let ((cu, cv), v0, n) = pass_window(img, win, rows)?;
    let (inv_nuu, [r2, _, _]) = win.span_terms();
    let (mut m, mut mu, mut mv) = (0i64, 0i64, 0i64);
    for k in 0..n as i64 {
        let iv = v0 + k;
        let (a, b) = outer_span(win, iv, inv_nuu, r2);
        if b < a {
            continue;
        }
        if a < 0 || b >= w {
            return None;
        }
        let seg = &data[(iv * w + a) as usize..=(iv * w + b) as usize];
        let off = (a - cu) as i32;
        let (mut rm, mut rmu) = (0i32, 0i32);
        for (j, &px) in seg.iter().enumerate() {
            // |w du| ≤ 255 × 61 < 2¹⁵: i16 products widened to i32.
            let wt = (px as i16 - lo16).clamp(0, range16);
            rm += wt as i32;
            rmu += (wt * (j as i32 + off) as i16) as i32;
        }
        m += rm as i64;
        mu += rmu as i64;
        mv += rm as i64 * (iv - cv);
    }
    Some(((cu, cv), m, mu, mv))
}

/// The rows' spans of [`soft_pass`] from row `v0` on: per row the inclusive u-spans `[lo, hi]` of the
/// outer, window and inner ellipses (empty as `(1, 0)`). All the rows' spans first (independent square
/// roots, pipelined), then the pixels.
#[inline(always)]
fn row_spans(rows: &mut [[i32; 6]], v0: i64, win: &Window) {
    let (inv_nuu, r2) = win.span_terms();
    for (k, sp) in rows.iter_mut().enumerate() {
        let (x0, base) = row_terms(win, (v0 + k as i64) as f64 - win.c.y, inv_nuu);
        for (i, &r2) in r2.iter().enumerate() {
            let (a, b) = span(x0, base, r2);
            (sp[2 * i], sp[2 * i + 1]) = (a as i32, b as i32);
        }
    }
    if win.radii.inner <= 0.0 {
        rows.iter_mut().for_each(|sp| (sp[4], sp[5]) = (1, 0));
    }
}

/// Adds the background band's pixels `row[a..=b]` to Σ w, Σ w du (`du = u − cu`) and to the count and sum of
/// the pixels below `mid`. Short spans: a plain loop.
#[inline(always)]
fn band_sums(
    row: &[u8],
    a: i64,
    b: i64,
    cu: i64,
    thr: (i16, i16, i16),
    acc: (&mut i32, &mut i32, &mut i32, &mut i32),
) {
    let (lo16, range16, mid16) = thr;
    let mut u = a;
    while u <= b {
        let x = row[u as usize] as i16;
        let wt = (x - lo16).clamp(0, range16);
        *acc.0 += wt as i32;
        *acc.1 += (wt * (u - cu) as i16) as i32;
        let dark = (x < mid16) as i32;
        *acc.2 += dark;
        *acc.3 += dark * x as i32;
        u += 1;
    }
}

/// The AVX2 build of [`soft_pass`]: 16 pixels a step in `i16` lanes, multiply-adds into `i32` lanes.
#[cfg(target_arch = "x86_64")]
mod lanes {
    use super::{Pass, Window, pass_window};
    use crate::image::GrayImage;
    use std::arch::x86_64::*;

    /// Steps between flushes of the lane sums into `Pass`: at most 255 × 120 in an `i16` lane and
    /// 120 × 2 × 255 × 61² in an `i32` one.
    const FLUSH: u32 = 120;

    /// Per-lane sums over the rows so far: `i16` for Σ w, Σ w over the band and the band's dark pixels
    /// (count, sum) and the interior's sum; `i32` for the moments. The sums with a factor `dv` (constant
    /// along a row) are not summed pixel by pixel: the row's Σ w, Σ w du and band Σ w ([`RowAcc`]) are
    /// multiplied by `dv` (and `dv²`) once a row ([`Acc::fold`]), which keeps the per-pixel sums within the
    /// 16 vector registers. The same integer sums either way (no term overflows).
    struct Acc {
        m: __m256i,
        bm: __m256i,
        nb: __m256i,
        sb: __m256i,
        si: __m256i,
        mu: __m256i,
        mv: __m256i,
        muu: __m256i,
        muv: __m256i,
        mvv: __m256i,
        bmu: __m256i,
        bmv: __m256i,
    }

    /// The sums kept in registers while the rows are summed: one row's Σ w and Σ w du over the window and
    /// Σ w over the band (added to [`Acc`] by [`Acc::fold`] with their `dv` factors), and since the last
    /// flush Σ w du over the band, Σ w du², the band's dark pixels (count, sum) and the interior's sum
    /// (added by [`Acc::take`]).
    struct RowAcc {
        m: __m256i,
        mu: __m256i,
        bm: __m256i,
        bmu: __m256i,
        muu: __m256i,
        nb: __m256i,
        sb: __m256i,
        si: __m256i,
    }

    /// The sum of the 8 `i32` lanes.
    #[target_feature(enable = "avx2")]
    fn hsum32(v: __m256i) -> i64 {
        let mut a = [0i32; 8];
        // SAFETY: `a` holds 32 bytes; the store is unaligned.
        unsafe { _mm256_storeu_si256(a.as_mut_ptr() as *mut __m256i, v) };
        a.iter().map(|&x| x as i64).sum()
    }

    /// The sum of the 16 `i16` lanes.
    #[target_feature(enable = "avx2")]
    fn hsum16(v: __m256i) -> i64 {
        hsum32(_mm256_madd_epi16(v, _mm256_set1_epi16(1)))
    }

    impl Acc {
        #[target_feature(enable = "avx2")]
        fn zero() -> Self {
            let z = _mm256_setzero_si256();
            Self { m: z, bm: z, nb: z, sb: z, si: z, mu: z, mv: z, muu: z, muv: z, mvv: z, bmu: z, bmv: z }
        }

        /// Adds a row's sums (row offset `dv`, in `i16` lanes): Σ w dv = dv Σ w, Σ w dv² = dv² Σ w and
        /// Σ w du dv = dv Σ w du (`|dv| ≤ 128`, so `dv²` fits an `i16` lane and the products the `i32`
        /// ones).
        #[target_feature(enable = "avx2")]
        fn fold(&mut self, r: &RowAcc, dv: __m256i) {
            let dv2 = _mm256_mullo_epi16(dv, dv);
            self.m = _mm256_add_epi16(self.m, r.m);
            self.mv = _mm256_add_epi32(self.mv, _mm256_madd_epi16(r.m, dv));
            self.mvv = _mm256_add_epi32(self.mvv, _mm256_madd_epi16(r.m, dv2));
            self.mu = _mm256_add_epi32(self.mu, r.mu);
            // dv in both halves of each i32 lane: `srai 16` gives it as i32 lanes.
            self.muv = _mm256_add_epi32(self.muv, _mm256_mullo_epi32(r.mu, _mm256_srai_epi32::<16>(dv)));
            self.bm = _mm256_add_epi16(self.bm, r.bm);
            self.bmv = _mm256_add_epi32(self.bmv, _mm256_madd_epi16(r.bm, dv));
        }

        /// Adds the sums that need no `dv` factor and clears them in `r`.
        #[target_feature(enable = "avx2")]
        fn take(&mut self, r: &mut RowAcc) {
            let z = _mm256_setzero_si256();
            self.bmu = _mm256_add_epi32(self.bmu, r.bmu);
            self.muu = _mm256_add_epi32(self.muu, r.muu);
            self.nb = _mm256_add_epi16(self.nb, r.nb);
            self.sb = _mm256_add_epi16(self.sb, r.sb);
            self.si = _mm256_add_epi16(self.si, r.si);
            (r.bmu, r.muu, r.nb, r.sb, r.si) = (z, z, z, z, z);
        }

        /// Adds the lanes to `p` and clears them.
        #[target_feature(enable = "avx2")]
        fn flush(&mut self, p: &mut Pass) {
            p.t.m += hsum16(self.m);
            p.band_m += hsum16(self.bm);
            p.n_bg += hsum16(self.nb);
            p.s_bg += hsum16(self.sb);
            p.s_in += hsum16(self.si);
            p.t.mu += hsum32(self.mu);
            p.t.mv += hsum32(self.mv);
            p.t.muu += hsum32(self.muu);
            p.t.muv += hsum32(self.muv);
            p.t.mvv += hsum32(self.mvv);
            p.band_mu += hsum32(self.bmu);
            p.band_mv += hsum32(self.bmv);
            *self = Self::zero();
        }
    }

    /// Lanes whose `du` lies in `[a, b]` (all ones) or not (zero).
    #[target_feature(enable = "avx2")]
    fn inside(du: __m256i, (a, b): (__m256i, __m256i)) -> __m256i {
        let out = _mm256_or_si256(_mm256_cmpgt_epi16(a, du), _mm256_cmpgt_epi16(du, b));
        _mm256_andnot_si256(out, _mm256_set1_epi16(-1))
    }

    /// A row's three spans ([`super::row_spans`]: outer, window, interior) as bounds on `du = u − cu` in
    /// `i16` lanes, from one saturating conversion of the six offsets: an empty span `(1, 0)` stays one
    /// that no lane falls in, and the lanes' `du` (within ±(60 + 16)) compare with the saturated bounds as
    /// with the exact ones.
    #[target_feature(enable = "avx2")]
    fn span_bounds(sp: &[i32; 6], cu: i64) -> [(__m256i, __m256i); 3] {
        let c = _mm_set1_epi32(cu as i32);
        // SAFETY: `sp` holds 24 bytes: 16 from its start, 8 from its fifth element; unaligned loads.
        let (a, b) = unsafe {
            (
                _mm_loadu_si128(sp.as_ptr() as *const __m128i),
                _mm_loadl_epi64(sp[4..].as_ptr() as *const __m128i),
            )
        };
        let mut q = [0i16; 8];
        // SAFETY: `q` holds 16 bytes; the store is unaligned.
        unsafe {
            _mm_storeu_si128(
                q.as_mut_ptr() as *mut __m128i,
                _mm_packs_epi32(_mm_sub_epi32(a, c), _mm_sub_epi32(b, c)),
            )
        };
        [0, 2, 4].map(|i| (_mm256_set1_epi16(q[i]), _mm256_set1_epi16(q[i + 1])))
    }

    /// 16 pixels from `data[off..]` (the caller checks that they lie within `data`: no copy of a short
    /// tail, whose library call would make the compiler keep the lane sums in memory around it).
    #[target_feature(enable = "avx2")]
    fn load16(data: &[u8], off: usize) -> __m256i {
        let src = &data[off..off + 16];
        // SAFETY: `src` holds 16 bytes; the load is unaligned.
        _mm256_cvtepu8_epi16(unsafe { _mm_loadu_si128(src.as_ptr() as *const __m128i) })
    }

    /// Whether 16-pixel steps from anywhere in rows `v0..v0 + n` stay within the image's data: a step
    /// starts at most at a row's last pixel, so it reads at most 15 bytes past that row's end.
    fn steps_fit(img: &GrayImage, v0: i64, n: usize) -> bool {
        (v0 as usize + n) * img.width() + 15 <= img.data().len()
    }

    /// A pass's rows set up for the lanes, or the portable loops' turn.
    enum Rows {
        /// The window's integer centre `(cu, cv)`, its first row `v0` and its `n` rows, whose spans are set.
        Lanes((i64, i64), i64, usize),
        /// The window reaches the image's last row: the portable loops (the same sums).
        Portable,
    }

    /// The rows of the pass over `win` (`None` when it is empty or leaves the image), with the first `count`
    /// spans of each row set ([`row_spans_lanes`]) when the lanes can read them.
    #[target_feature(enable = "avx2")]
    fn lane_rows(img: &GrayImage, win: &Window, spans: &mut [[i32; 6]], count: usize) -> Option<Rows> {
        let (centre, v0, n) = pass_window(img, win, spans.len())?;
        if !steps_fit(img, v0, n) {
            return Some(Rows::Portable);
        }
        row_spans_lanes(&mut spans[..n], v0, win, count);
        Some(Rows::Lanes(centre, v0, n))
    }

    /// The 16-pixel steps added to the `i16` lanes since they were last flushed: at most 8 a row, and the
    /// lanes are flushed before a row that would take them beyond FLUSH steps.
    struct Steps(u32);

    impl Steps {
        /// Counts the steps of a row's span `a..=b`; true when the lanes must be flushed before it.
        #[inline(always)]
        fn row(&mut self, a: i64, b: i64) -> bool {
            let row_steps = ((b - a) / 16 + 1) as u32;
            let flush = self.0 + row_steps > FLUSH;
            if flush {
                self.0 = 0;
            }
            self.0 += row_steps;
            flush
        }
    }

    /// [`super::row_spans`] 4 rows at a time in `f64` lanes (the same operations in the same order, so the
    /// same spans), for the first `count` of the three radii (1: the outer span only).
    #[target_feature(enable = "avx2")]
    fn row_spans_lanes(rows: &mut [[i32; 6]], v0: i64, win: &Window, count: usize) {
        let Window { c, shape: [_, nuv, nvv], radii, .. } = *win;
        let (inv_nuu, r2) = win.span_terms();
        let (inv, b, d) = (_mm256_set1_pd(inv_nuu), _mm256_set1_pd(nuv), _mm256_set1_pd(nvv));
        let (c4096, zero) = (_mm256_set1_pd(4096.0), _mm256_setzero_pd());
        let step = _mm256_setr_pd(0.0, 1.0, 2.0, 3.0);
        for (g, group) in rows.chunks_mut(4).enumerate() {
            let rowv = _mm256_add_pd(_mm256_set1_pd((v0 + 4 * g as i64) as f64), step);
            let qv = _mm256_sub_pd(rowv, _mm256_set1_pd(c.y));
            let pb = _mm256_mul_pd(_mm256_mul_pd(b, qv), inv);
            let base = _mm256_sub_pd(
                _mm256_mul_pd(pb, pb),
                _mm256_mul_pd(_mm256_mul_pd(_mm256_mul_pd(d, qv), qv), inv),
            );
            let x0 = _mm256_sub_pd(_mm256_set1_pd(c.x), pb);
            for (i, &r2) in r2.iter().enumerate().take(count) {
                let dd = _mm256_add_pd(base, _mm256_set1_pd(r2));
                let hw = _mm256_sqrt_pd(_mm256_max_pd(dd, zero));
                let empty = _mm256_castpd_si256(_mm256_cmp_pd::<_CMP_LT_OQ>(dd, zero));
                // iceil(x) = 4096 − ⌊4096 − x⌋ and ifloor(x) = ⌊x + 4096⌋ − 4096, as in the scalar spans.
                let lo = _mm256_sub_pd(c4096, _mm256_floor_pd(_mm256_sub_pd(c4096, _mm256_sub_pd(x0, hw))));
                let hi = _mm256_sub_pd(_mm256_floor_pd(_mm256_add_pd(_mm256_add_pd(x0, hw), c4096)), c4096);
                let (mut l, mut h) = ([0i32; 4], [0i32; 4]);
                let (lo, hi) = (
                    _mm256_blendv_epi8(
                        _mm256_castpd_si256(lo),
                        _mm256_castpd_si256(_mm256_set1_pd(1.0)),
                        empty,
                    ),
                    _mm256_blendv_epi8(_mm256_castpd_si256(hi), _mm256_castpd_si256(zero), empty),
                );
                let (lo, hi) = (_mm256_castsi256_pd(lo), _mm256_castsi256_pd(hi));
                // SAFETY: `l` and `h` hold 16 bytes each; the stores are unaligned.
                unsafe {
                    _mm_storeu_si128(l.as_mut_ptr() as *mut __m128i, _mm256_cvttpd_epi32(lo));
                    _mm_storeu_si128(h.as_mut_ptr() as *mut __m128i, _mm256_cvttpd_epi32(hi));
                }
                for (j, sp) in group.iter_mut().enumerate() {
                    sp[2 * i] = l[j];
                    sp[2 * i + 1] = h[j];
                }
            }
        }
        if radii.inner <= 0.0 {
            rows.iter_mut().for_each(|sp| (sp[4], sp[5]) = (1, 0));
        }
    }

    /// [`super::soft_centroid`] with AVX2: the rows' spans 4 at a time, each row's span 16 pixels a step,
    /// Σ w in `i16` lanes and Σ w du by multiply-adds into `i32` lanes; Σ w dv as `dv` times the row's Σ w.
    #[target_feature(enable = "avx2")]
    pub(super) fn soft_centroid_lanes(
        img: &GrayImage,
        win: &Window,
        spans: &mut [[i32; 6]],
    ) -> Option<((i64, i64), i64, i64, i64)> {
        let (lo, hi, _) = win.thr;
        let (lo16, range16) = (_mm256_set1_epi16(lo as i16), _mm256_set1_epi16((hi - lo) as i16));
        let zero = _mm256_setzero_si256();
        let iota = _mm256_setr_epi16(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
        let (w, data) = (img.width() as i64, img.data());
        let Rows::Lanes((cu, cv), v0, n) = lane_rows(img, win, spans, 1)? else {
            return super::soft_centroid_generic(img, win, spans);
        };
        let (mut m, mut mu, mut mv) = (zero, zero, zero);
        let (mut tm, mut tmu, mut tmv) = (0i64, 0i64, 0i64);
        let mut steps = Steps(0);
        for row in super::pass_rows(&spans[..n], v0, w) {
            let (iv, sp) = row?;
            let (a, b) = (sp[0] as i64, sp[1] as i64);
            if steps.row(a, b) {
                (tm, tmu, tmv) = (tm + hsum16(m), tmu + hsum32(mu), tmv + hsum32(mv));
                (m, mu, mv) = (zero, zero, zero);
            }
            let (dv, [ob, _, _]) = (_mm256_set1_epi16((iv - cv) as i16), span_bounds(sp, cu));
            let mut rm = zero;
            let mut start = a;
            while start <= b {
                let px = load16(data, (iv * w + start) as usize);
                let du = _mm256_add_epi16(iota, _mm256_set1_epi16((start - cu) as i16));
                let wt = _mm256_min_epi16(_mm256_max_epi16(_mm256_sub_epi16(px, lo16), zero), range16);
                let wt = _mm256_and_si256(wt, inside(du, ob));
                rm = _mm256_add_epi16(rm, wt);
                mu = _mm256_add_epi32(mu, _mm256_madd_epi16(wt, du));
                start += 16;
            }
            m = _mm256_add_epi16(m, rm);
            mv = _mm256_add_epi32(mv, _mm256_madd_epi16(rm, dv));
        }
        Some(((cu, cv), tm + hsum16(m), tmu + hsum32(mu), tmv + hsum32(mv)))
    }

    /// [`super::soft_pass`] with AVX2: each row's outer span 16 pixels a step, the window, band and
    /// interior by lane masks.
    #[target_feature(enable = "avx2")]
    pub(super) fn soft_pass_lanes(img: &GrayImage, win: &Window, spans: &mut [[i32; 6]]) -> Option<Pass> {
        let thr = win.thr;
        let (lo, hi, mid) = thr;
        let (lo16, range16, mid16) = (
            _mm256_set1_epi16(lo as i16),
            _mm256_set1_epi16((hi - lo) as i16),
            _mm256_set1_epi16(mid as i16),
        );
        let zero = _mm256_setzero_si256();
        let iota = _mm256_setr_epi16(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
        let (w, data) = (img.width() as i64, img.data());
        let Rows::Lanes((cu, cv), v0, n) = lane_rows(img, win, spans, 3)? else {
            return super::soft_pass_generic(img, win, spans);
        };
        let mut p = Pass { origin: (cu, cv), ..Default::default() };
        let mut acc = Acc::zero();
        let mut r =
            RowAcc { m: zero, mu: zero, bm: zero, bmu: zero, muu: zero, nb: zero, sb: zero, si: zero };
        let mut steps = Steps(0);
        for row in super::pass_rows(&spans[..n], v0, w) {
            let (iv, sp) = row?;
            let [o_lo, o_hi, _, _, i_lo, i_hi] = sp.map(|x| x as i64);
            if steps.row(o_lo, o_hi) {
                acc.take(&mut r);
                acc.flush(&mut p);
            }
            // The interior's span lies within the outer one (same ellipse, smaller radius): its count is
            // the span's length.
            p.n_in += (i_hi - i_lo + 1).max(0);
            let dv = _mm256_set1_epi16((iv - cv) as i16);
            let [ob, tb, ib] = span_bounds(sp, cu);
            (r.m, r.mu, r.bm) = (zero, zero, zero);
            let mut start = o_lo;
            while start <= o_hi {
                let px = load16(data, (iv * w + start) as usize);
                let du = _mm256_add_epi16(iota, _mm256_set1_epi16((start - cu) as i16));
                let (in_o, in_t, in_i) = (inside(du, ob), inside(du, tb), inside(du, ib));
                let wt = _mm256_min_epi16(_mm256_max_epi16(_mm256_sub_epi16(px, lo16), zero), range16);
                let wt_o = _mm256_and_si256(wt, in_o);
                let wt_t = _mm256_and_si256(wt_o, in_t);
                let wt_b = _mm256_andnot_si256(in_t, wt_o);
                let dark = _mm256_and_si256(_mm256_andnot_si256(in_t, in_o), _mm256_cmpgt_epi16(mid16, px));
                r.m = _mm256_add_epi16(r.m, wt_t);
                r.bm = _mm256_add_epi16(r.bm, wt_b);
                r.nb = _mm256_sub_epi16(r.nb, dark);
                r.sb = _mm256_add_epi16(r.sb, _mm256_and_si256(px, dark));
                r.si = _mm256_add_epi16(r.si, _mm256_and_si256(px, in_i));
                // |w du| ≤ 255 × 76 < 2¹⁵: i16 products, then multiply-adds into i32.
                let wdu = _mm256_mullo_epi16(wt_t, du);
                r.mu = _mm256_add_epi32(r.mu, _mm256_madd_epi16(wt_t, du));
                r.muu = _mm256_add_epi32(r.muu, _mm256_madd_epi16(wdu, du));
                r.bmu = _mm256_add_epi32(r.bmu, _mm256_madd_epi16(wt_b, du));
                start += 16;
            }
            acc.fold(&r, dv);
        }
        acc.take(&mut r);
        acc.flush(&mut p);
        Some(p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use rand::{RngExt, SeedableRng};

    /// A `w`×`h` image of uniform noise with a bright ellipse, from `seed`.
    fn image(w: usize, h: usize, seed: u64) -> GrayImage {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut img = GrayImage::filled(w, h, 0);
        let (eu, ev) = (rng.random_range(0.0..w as f64), rng.random_range(0.0..h as f64));
        for v in 0..h {
            for u in 0..w {
                let (du, dv) = (u as f64 - eu, v as f64 - ev);
                let base = if du * du / 4.0 + dv * dv < 36.0 { 200 } else { 30 };
                img.set(u, v, (base + rng.random_range(0..56u32)) as u8);
            }
        }
        img
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(400))]
        /// The AVX2 lanes and the portable loops give the same integer sums (and the same `None`), also for
        /// windows at the image's borders, on its last rows and wider than 16 pixels.
        #[test]
        fn the_lane_build_gives_the_portable_sums(
            seed in 0u64..1000,
            (w, h) in (30usize..90, 30usize..90),
            (fu, fv) in (-0.05..1.05f64, -0.05..1.05f64),
            (k, angle) in (1.0..4.5f64, 0.0..3.2f64),
            s in 0.6..14.0f64,
            wide in any::<bool>(),
            (lo, range, midf) in (0i32..220, 1i32..255, 0.0..1.0f64),
        ) {
            #[cfg(target_arch = "x86_64")]
            {
                if !std::arch::is_x86_feature_detected!("avx2") {
                    return Ok(());
                }
                let img = image(w, h, seed);
                let c = Point2::new(fu * w as f64, fv * h as f64);
                // N = R diag(k, 1/k) Rᵀ (det 1).
                let (cs, sn) = (angle.cos(), angle.sin());
                let (a, b) = (k, 1.0 / k);
                let shape = [a * cs * cs + b * sn * sn, (a - b) * cs * sn, a * sn * sn + b * cs * cs];
                let radii = Radii { inner: s - 1.2, window: s + 1.2, outer: s + 2.2 + if wide { 2.0 } else { 0.0 } };
                let hi = (lo + range).min(255);
                let mid = lo + ((hi - lo) as f64 * midf) as i32;
                let thr = (lo, hi.max(lo + 1), mid);
                let mut spans = vec![[0i32; 6]; 122];
                let win = Window { c, shape, radii, thr };
                let portable = soft_pass_generic(&img, &win, &mut spans);
                // SAFETY: AVX2 is supported (checked above).
                let lanes = unsafe { lanes::soft_pass_lanes(&img, &win, &mut spans) };
                prop_assert_eq!(portable, lanes);
                // The centroid's three sums over the outer ellipse: those of the full pass's window and
                // band together, in both builds.
                let centroid = soft_centroid_generic(&img, &win, &spans);
                let full = portable.map(|p| (p.origin, p.t.m + p.band_m, p.t.mu + p.band_mu, p.t.mv + p.band_mv));
                prop_assert_eq!(centroid, full);
                // SAFETY: AVX2 is supported (checked above).
                let centroid_lanes = unsafe { lanes::soft_centroid_lanes(&img, &win, &mut spans) };
                prop_assert_eq!(centroid, centroid_lanes);
            }
        }
    }
}

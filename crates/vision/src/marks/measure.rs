//! Local measurement of one bright blob from a seed pixel: threshold, flood fill, shape checks, and the
//! sub-pixel centre by an edge-template fit.

use super::MarkConfig;
use super::soft::{Pass, Radii, Window, soft_centroid, soft_pass};
use crate::image::GrayImage;
use geometry::Point2;

/// One measured bright blob (pixels, gray levels).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Blob {
    /// Sub-pixel centre (centre of symmetry of the blob), pixels.
    pub centre: Point2,
    /// Area, pixels² (`π r²` of the fitted equivalent radius).
    pub area: f64,
    /// Equivalent radius `√(a b)` of the fitted ellipse, pixels.
    pub radius: f64,
    /// Mean gray level inside the blob minus the local background.
    pub contrast: f64,
    /// Local background gray level around the blob.
    pub background: f64,
    /// Ratio of minor to major axis of the moment ellipse (1 = circle).
    pub aspect: f64,
    /// Thresholded area over the area of the moment ellipse (1 for an ellipse).
    pub fill: f64,
    /// RMS residual of the edge fit over the contrast (kept from the last fit while tracking).
    pub residual: f64,
    /// Shape `N = C⁻¹ √det C` of the blob's moment ellipse (covariance `C`, det N = 1), as
    /// `[N_uu, N_uv, N_vv]`: `√(qᵀ N q)` is the distance from the centre in equivalent-circle radii.
    pub shape: [f64; 3],
}

/// Why a seed did not give a mark-like blob.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reject {
    /// The seed is not on a blob brighter than its background by `min_contrast`.
    NoContrast,
    /// The blob is smaller than a disk of `min_radius`.
    TooSmall,
    /// The blob reaches the border of its box (larger than `max_radius`) or of the image.
    TooLarge,
    /// The blob fails the aspect or fill check.
    BadShape,
    /// The edge fit did not converge or fits badly.
    BadFit,
}

/// Measures blobs; holds the scratch buffers, so measuring allocates nothing.
#[derive(Debug, Clone)]
pub struct Measurer {
    cfg: MarkConfig,
    half: usize,
    mask: Vec<u8>,
    stack: Vec<u32>,
    /// Per-row spans (outer, window, interior) of the tracking windows.
    spans: Vec<[i32; 6]>,
}

/// Half-width of the smooth edge of the template, pixels.
const EDGE: f64 = 1.0;

/// Half-width of the soft threshold of [`Measurer::refine`], as a fraction of the contrast: the weight
/// ramps from 0 at `b + (½ − RAMP) a` to 1 at `b + (½ + RAMP) a`.
const RAMP: f64 = 0.5;

/// Largest half-width of the tracking window's rows, pixels (wider blobs are re-measured by flood fill;
/// keeps the per-row sums of [`soft_pass`] within `i32`: 255 × 121 × 61² < 2³¹).
const MAX_TRACK_HALF_WIDTH: f64 = 60.0;

impl Measurer {
    /// Scratch for blobs up to `cfg.max_radius`.
    pub fn new(cfg: &MarkConfig) -> Self {
        let half = cfg.max_radius.ceil() as usize + 5;
        let side = 2 * half + 1;
        Self {
            cfg: *cfg,
            half,
            mask: vec![0; side * side],
            stack: Vec::with_capacity(side * side),
            spans: vec![[0; 6]; 2 * MAX_TRACK_HALF_WIDTH as usize + 2],
        }
    }

    /// The configuration.
    pub fn config(&self) -> &MarkConfig {
        &self.cfg
    }

    /// Measures the blob containing (or next to) pixel `seed`, whose local background is about
    /// `background`; the blob's pixels are those above half-way between background and peak.
    pub fn measure(
        &mut self,
        img: &GrayImage,
        seed: (usize, usize),
        background: f64,
    ) -> Result<Blob, Reject> {
        let (w, h) = (img.width(), img.height());
        if w < 3 || h < 3 {
            return Err(Reject::TooLarge);
        }
        let (u, v, best) = self.climb(img, seed);
        let peak = best / 9.0;
        if peak - background < self.cfg.min_contrast {
            return Err(Reject::NoContrast);
        }
        let threshold = 0.5 * (background + peak);
        let thr = threshold.ceil().clamp(0.0, 255.0) as u8;
        let (m, (bu, bv)) = self.flood(img, (u, v), thr)?;
        self.finish(img, &m, (u as f64, v as f64), background, peak - background, thr, Some((bu, bv)))
    }

    /// Hill-climbs from `seed` on the 3x3 sum to the blob's interior: the pixel reached and its 3x3 sum.
    fn climb(&self, img: &GrayImage, seed: (usize, usize)) -> (usize, usize, f64) {
        let (w, h) = (img.width(), img.height());
        let (mut u, mut v) = (seed.0.clamp(1, w - 2), seed.1.clamp(1, h - 2));
        let mut best = box3(img, u, v);
        for _ in 0..(2.0 * self.cfg.max_radius) as usize {
            let mut moved = false;
            let (cu, cv) = (u, v);
            for (du, dv) in [(-1i32, 0i32), (1, 0), (0, -1), (0, 1), (-1, -1), (1, 1), (-1, 1), (1, -1)] {
                let nu = (cu as i32 + du).clamp(1, w as i32 - 2) as usize;
                let nv = (cv as i32 + dv).clamp(1, h as i32 - 2) as usize;
                let m = box3(img, nu, nv);
                if m > best {
                    best = m;
                    u = nu;
                    v = nv;
                    moved = true;
                }
            }
            if !moved {
                break;
            }
        }
        (u, v, best)
    }

    /// Flood fill (4-connected) of the pixels `>= thr` from `(u, v)` (which is always in) inside the box
    /// centred on it (the mask), by row runs: the moments about `(u, v)` and the box's origin;
    /// [`Reject::TooLarge`] when the fill reaches the box's or the image's border (a filled pixel next to
    /// either). Each run's moments in closed form.
    fn flood(
        &mut self,
        img: &GrayImage,
        (u, v): (usize, usize),
        thr: u8,
    ) -> Result<(Moments, (i64, i64)), Reject> {
        let (w, h) = (img.width() as i64, img.height() as i64);
        let (half, side) = (self.half as i64, 2 * self.half + 1);
        let (u, v) = (u as i64, v as i64);
        let (bu, bv) = (u - half, v - half);
        // Filled pixels must lie 2 px inside the box and 1 px inside the image.
        let ok_u = ((bu + 2).max(1), (bu + side as i64 - 3).min(w - 2));
        let ok_v = ((bv + 2).max(1), (bv + side as i64 - 3).min(h - 2));
        if u < ok_u.0 || u > ok_u.1 || v < ok_v.0 || v > ok_v.1 {
            return Err(Reject::TooLarge);
        }
        self.mask.fill(0);
        self.stack.clear();
        let data = img.data();
        let li = |x: i64, y: i64| ((y - bv) * side as i64 + (x - bu)) as usize;
        self.stack.push(li(u, v) as u32);
        // n, Σ du, Σ dv, Σ du², Σ du dv, Σ dv² about (u, v).
        let mut sums = [0i64; 6];
        while let Some(i) = self.stack.pop() {
            let (x, y) = ((i as usize % side) as i64 + bu, (i as usize / side) as i64 + bv);
            if self.mask[i as usize] != 0 {
                continue;
            }
            if y < ok_v.0 || y > ok_v.1 {
                return Err(Reject::TooLarge);
            }
            // The image row (indexed by x) and the start of its mask row (indexed by x − bu).
            let (row, mrow) = (&data[(y * w) as usize..((y + 1) * w) as usize], li(bu, y));
            let free = |mask: &[u8], x: i64| row[x as usize] >= thr && mask[mrow + (x - bu) as usize] == 0;
            let (mut x0, mut x1) = (x, x);
            while free(&self.mask, x0 - 1) {
                x0 -= 1;
                if x0 < ok_u.0 {
                    return Err(Reject::TooLarge);
                }
            }
            while free(&self.mask, x1 + 1) {
                x1 += 1;
                if x1 > ok_u.1 {
                    return Err(Reject::TooLarge);
                }
            }
            self.mask[li(x0, y)..=li(x1, y)].fill(1);
            add_run(&mut sums, (x0 - u, x1 - u), y - v);
            for yy in [y - 1, y + 1] {
                let outside = yy < ok_v.0 || yy > ok_v.1;
                let px = &data[(yy * w + x0) as usize..=(yy * w + x1) as usize];
                let m0 = li(x0, yy);
                let mk = &self.mask[m0..=m0 + (x1 - x0) as usize];
                let mut run = false;
                for (k, (&p, &mm)) in px.iter().zip(mk).enumerate() {
                    let on = p >= thr && mm == 0;
                    if on && outside {
                        return Err(Reject::TooLarge);
                    }
                    if on && !run {
                        self.stack.push((m0 + k) as u32);
                    }
                    run = on;
                }
            }
        }
        let [n, su, sv, suu, suv, svv] = sums.map(|x| x as f64);
        Ok((Moments { n, su, sv, suu, suv, svv }, (bu, bv)))
    }

    /// Re-measures a blob seen before (`last`) near `guess`, for tracking: no flood fill and no model fit.
    ///
    /// The centre is the centroid of the soft-thresholded image `w = clamp((I − lo) / (hi − lo), 0, 1)`,
    /// `lo, hi = b + (½ ∓ RAMP) a` from `last`'s background `b` and contrast `a` (a locally adaptive
    /// threshold), over the ellipse `ρ ≤ s + 1` of `last`'s shape and radius `s` about the current
    /// estimate. The weight saturates inside the mark and vanishes on the background, so the pixels that
    /// carry noise are mostly the edge ones, as in the edge fit; it is a centrally symmetric function of a
    /// centrally symmetric image, so its centroid is the blob's centre whatever the blur, and a window
    /// centred on it does not bias it. The window starts at the centroid of `w` over the wider ellipse
    /// `ρ ≤ s + 4.2` about the guess (three sums a pixel, [`soft_centroid`]), which holds the whole blob when
    /// the guess is off by up to about 3 px; then one full pass when that start was within 0.4 px of the
    /// result, else it re-centres (at most 3 full passes). Integer sums, no allocation.
    ///
    /// The background is re-estimated from the band `s + 1 < ρ ≤ s + 2.2` (its pixels above half
    /// contrast, another blob's, left out) and the contrast from the interior `ρ ≤ s − 1.2`; the area,
    /// radius, shape, aspect and fill come from the soft moments; `residual` is `last`'s (no fit is made).
    /// Errors send the caller back to the seeded search and [`Self::measure`].
    pub fn refine(&mut self, img: &GrayImage, guess: Point2, last: &Blob) -> Result<Blob, Reject> {
        self.soft_refine(img, guess, last, false)
    }

    /// [`Self::refine`] for a guess expected within about 0.4 px of the centre (the last frame's
    /// prediction was that close): the first full pass is centred on the guess, without the wide centroid
    /// (one pass instead of two when the guess is good; it re-centres as [`Self::refine`] when it is not).
    pub fn refine_near(&mut self, img: &GrayImage, guess: Point2, last: &Blob) -> Result<Blob, Reject> {
        self.soft_refine(img, guess, last, true)
    }

    /// [`Self::refine`] (`near`: [`Self::refine_near`]).
    fn soft_refine(
        &mut self,
        img: &GrayImage,
        guess: Point2,
        last: &Blob,
        near: bool,
    ) -> Result<Blob, Reject> {
        let (b, a, s) = (last.background, last.contrast, last.radius);
        let finite = [b, a, s, guess.x, guess.y, last.shape[0], last.shape[1], last.shape[2]];
        if finite.iter().any(|v| !v.is_finite()) || a < 4.0 {
            return Err(Reject::NoContrast);
        }
        // The widest window's half-extents are (s + 4.2) √N_vv along u and (s + 4.2) √N_uu along v: bounding
        // them keeps the row sums in i32 and the rows within the span buffer.
        let [nuu, _, nvv] = last.shape;
        let half = (s + 4.2) * nvv.max(nuu).sqrt();
        if !(s > 0.5 && nuu > 0.0 && nvv > 0.0 && half < MAX_TRACK_HALF_WIDTH) {
            return Err(Reject::TooLarge);
        }
        let lo = (b + (0.5 - RAMP) * a).round().clamp(0.0, 254.0) as i32;
        let hi = ((b + (0.5 + RAMP) * a).round() as i32).clamp(lo + 1, 255);
        let mid = ((b + 0.5 * a).round() as i32).clamp(lo, hi);
        let range = (hi - lo) as f64;
        let radii = Radii { inner: s - 1.2, window: s + 1.0, outer: s + 2.2 };
        // First the centroid over the wide ellipse ρ ≤ s + 4.2 about the guess (three sums a pixel): it
        // holds the whole blob when the guess is off by up to about 3 px, so the full pass starts centred.
        let wide = Window {
            c: guess,
            shape: last.shape,
            radii: Radii { outer: s + 4.2, ..radii },
            thr: (lo, hi, mid),
        };
        let mut c = guess;
        if !near {
            // Over every row: a start from every other row (half the cost) moved the result at noise σ 20 by
            // up to 0.05 px from that of a start 0.2 px off.
            let Some(((ou, ov), m0, mu0, mv0)) = soft_centroid(img, &wide, &mut self.spans) else {
                return Err(Reject::TooLarge);
            };
            if (m0 as f64) < 0.3 * range * last.area {
                return Err(Reject::NoContrast);
            }
            c = Point2::new(ou as f64 + mu0 as f64 / m0 as f64, ov as f64 + mv0 as f64 / m0 as f64);
        }
        for _ in 0..3 {
            let win = Window { c, shape: last.shape, radii, thr: (lo, hi, mid) };
            let Some(p) = soft_pass(img, &win, &mut self.spans) else {
                return Err(Reject::TooLarge);
            };
            let t = &p.t;
            if (t.m as f64) < 0.3 * range * last.area {
                return Err(Reject::NoContrast);
            }
            let m = t.m as f64;
            let (mu, mv) = (t.mu as f64 / m, t.mv as f64 / m);
            let ct = Point2::new(p.origin.0 as f64 + mu, p.origin.1 as f64 + mv);
            if (ct - c).norm() > 0.4 {
                // Re-centre on the centroid over the wider window (which holds the whole blob when the
                // guess was off by less than its margin).
                let mo = (t.m + p.band_m) as f64;
                c = Point2::new(
                    p.origin.0 as f64 + (t.mu + p.band_mu) as f64 / mo,
                    p.origin.1 as f64 + (t.mv + p.band_mv) as f64 / mo,
                );
                continue;
            }
            return self.soft_blob(&p, ct, range, last);
        }
        Err(Reject::BadFit)
    }

    /// The blob of a converged soft pass centred at `ct`: area, radius and shape from the soft moments,
    /// background and contrast from the band and the interior, with the shape and size checks.
    fn soft_blob(&self, p: &Pass, ct: Point2, range: f64, last: &Blob) -> Result<Blob, Reject> {
        let t = &p.t;
        let m = t.m as f64;
        let (mu, mv) = (t.mu as f64 / m, t.mv as f64 / m);
        let area = m / range;
        let radius = (area / std::f64::consts::PI).sqrt();
        let (cuu, cuv, cvv) = (
            t.muu as f64 / m - mu * mu + 1.0 / 12.0,
            t.muv as f64 / m - mu * mv,
            t.mvv as f64 / m - mv * mv + 1.0 / 12.0,
        );
        let det = cuu * cvv - cuv * cuv;
        if det.is_nan() || det <= 0.0 || p.n_bg < 8 || p.n_in < 4 {
            return Err(Reject::BadShape);
        }
        let sd = det.sqrt();
        let tr = cuu + cvv;
        let disc = (0.25 * tr * tr - det).max(0.0).sqrt();
        let aspect = ((0.5 * tr - disc) / (0.5 * tr + disc)).sqrt();
        let fill = area / (4.0 * std::f64::consts::PI * sd);
        let min_area = std::f64::consts::PI * self.cfg.min_radius * self.cfg.min_radius * 0.7;
        if area < min_area.max(3.0) {
            return Err(Reject::TooSmall);
        }
        if aspect < self.cfg.min_aspect || fill < self.cfg.fill_range.0 || fill > self.cfg.fill_range.1 {
            return Err(Reject::BadShape);
        }
        let background = p.s_bg as f64 / p.n_bg as f64;
        let contrast = p.s_in as f64 / p.n_in as f64 - background;
        if contrast < 0.5 * self.cfg.min_contrast {
            return Err(Reject::NoContrast);
        }
        if radius > self.cfg.max_radius {
            return Err(Reject::TooLarge);
        }
        Ok(Blob {
            centre: ct,
            area,
            radius,
            contrast,
            background,
            aspect,
            fill,
            residual: last.residual,
            shape: [cvv / sd, -cuv / sd, cuu / sd],
        })
    }

    /// Shape checks and the edge fit, from the moments of the thresholded blob about `origin`; `mask` is
    /// the origin of the flood-fill mask box when there is one.
    fn finish(
        &self,
        img: &GrayImage,
        m: &Moments,
        origin: (f64, f64),
        background: f64,
        contrast: f64,
        thr: u8,
        mask: Option<(i64, i64)>,
    ) -> Result<Blob, Reject> {
        let e = self.ellipse(m)?;
        let (u, v) = origin;
        let mut fit = EdgeFit {
            c: Point2::new(u + e.mu, v + e.mv),
            s: (m.n / std::f64::consts::PI).sqrt(),
            a: contrast,
            b: background,
        };
        let residual = self.edge_fit(img, &e, &mut fit, thr, mask)?;
        // Gauss–Newton converges in 2-4 steps from the moment centroid; the residual judges the fit.
        let c = fit.c;
        if residual.is_nan() || residual > self.cfg.max_residual || !c.x.is_finite() || !c.y.is_finite() {
            return Err(Reject::BadFit);
        }
        if fit.s > self.cfg.max_radius {
            return Err(Reject::TooLarge);
        }
        // The area check again on the fitted (sub-pixel) radius: the pixels above the half-way threshold of
        // a blob of 1-2 px (a star, a speck) are more than its area, so the pixel count alone lets them in.
        if fit.s * fit.s < 0.7 * self.cfg.min_radius * self.cfg.min_radius {
            return Err(Reject::TooSmall);
        }
        Ok(Blob {
            centre: c,
            area: std::f64::consts::PI * fit.s * fit.s,
            radius: fit.s,
            contrast: fit.a,
            background: fit.b,
            aspect: e.aspect,
            fill: e.fill,
            residual,
            shape: e.shape,
        })
    }

    /// The moment ellipse of a thresholded blob, with the area, aspect and fill checks.
    fn ellipse(&self, m: &Moments) -> Result<Ellipse, Reject> {
        let min_area = std::f64::consts::PI * self.cfg.min_radius * self.cfg.min_radius * 0.7;
        let Moments { n, su, sv, suu, suv, svv } = *m;
        if n < min_area.max(3.0) {
            return Err(Reject::TooSmall);
        }
        let (mu, mv) = (su / n, sv / n);
        let (cuu, cuv, cvv) =
            (suu / n - mu * mu + 1.0 / 12.0, suv / n - mu * mv, svv / n - mv * mv + 1.0 / 12.0);
        let det = cuu * cvv - cuv * cuv;
        if det <= 0.0 {
            return Err(Reject::BadShape);
        }
        let tr = cuu + cvv;
        let disc = (0.25 * tr * tr - det).max(0.0).sqrt();
        let (l1, l2) = (0.5 * tr + disc, 0.5 * tr - disc);
        let aspect = (l2 / l1).sqrt();
        let fill = n / (4.0 * std::f64::consts::PI * det.sqrt());
        if aspect < self.cfg.min_aspect || fill < self.cfg.fill_range.0 || fill > self.cfg.fill_range.1 {
            return Err(Reject::BadShape);
        }
        // Normalized shape N = C⁻¹ √det C (det N = 1): ρ(q) = √(qᵀ N q) is the equivalent-circle distance.
        let sd = det.sqrt();
        // Half-extent along v of the ellipse ρ ≤ R is R √(C_vv / √det C).
        let ev = (cvv / sd).sqrt();
        Ok(Ellipse { mu, mv, aspect, fill, shape: [cvv / sd, -cuv / sd, cuu / sd], ev })
    }

    /// Gauss–Newton on the smooth-edge template (centre, radius; background and contrast from the first
    /// pass): at most 8 passes, until a ring pass's step is below 20 mpx and 50 mpx in radius (each step is
    /// about 0.13 of the one before, so about 3 mpx is left). Returns the last
    /// pass's residual over the contrast.
    fn edge_fit(
        &self,
        img: &GrayImage,
        e: &Ellipse,
        fit: &mut EdgeFit,
        thr: u8,
        mask: Option<(i64, i64)>,
    ) -> Result<f64, Reject> {
        let mut residual = f64::INFINITY;
        let r_out_max = fit.s + EDGE + 2.0;
        for iter in 0..8 {
            // Pass 0 visits the whole window (background, contrast and edge); later passes only the edge
            // ring, row by row over the spans where s − EDGE < ρ < s + EDGE.
            let full = iter == 0;
            let sums = self.edge_pass(img, e, fit, if full { Some(r_out_max) } else { None }, thr, mask);
            if full {
                if sums.n_in < 1.0 || sums.n_out < 4.0 {
                    return Err(Reject::BadFit);
                }
                fit.b = sums.s_out / sums.n_out;
                fit.a = sums.s_in / sums.n_in - fit.b;
                if fit.a < self.cfg.min_contrast * 0.5 {
                    return Err(Reject::BadFit);
                }
            }
            let acc = &sums.acc;
            if acc.n < 8.0 {
                return Err(Reject::BadFit);
            }
            residual = (acc.ee / acc.n).sqrt() as f64 / fit.a.abs().max(1.0);
            let Some(step) = acc.solve() else {
                return Err(Reject::BadFit);
            };
            let (du, dv, ds) = (step.x.clamp(-1.0, 1.0), step.y.clamp(-1.0, 1.0), step.z.clamp(-1.0, 1.0));
            fit.c.x += du;
            fit.c.y += dv;
            fit.s += ds;
            if fit.s < 0.5 * self.cfg.min_radius {
                return Err(Reject::BadFit);
            }
            if !full && du.abs().max(dv.abs()) < 2e-2 && ds.abs() < 5e-2 {
                break;
            }
        }
        Ok(residual)
    }

    /// One pass of the edge fit over the rows of the window: the normal equations over the edge ring, and
    /// with `full = Some(outer)` the interior's and the outer band's sums too.
    fn edge_pass(
        &self,
        img: &GrayImage,
        e: &Ellipse,
        fit: &EdgeFit,
        full: Option<f64>,
        thr: u8,
        mask: Option<(i64, i64)>,
    ) -> EdgeSums {
        let (c, s) = (fit.c, fit.s);
        let [nuu, nuv, nvv] = e.shape;
        let outer = full.unwrap_or(s + EDGE);
        let (r_in, r_out) = ((s - EDGE).max(0.0), s + EDGE);
        let h = img.height();
        let v0 = ((c.y - outer * e.ev).floor() as i64).max(0);
        let v1 = ((c.y + outer * e.ev).ceil() as i64).min(h as i64 - 1);
        let pass = RowPass {
            c,
            shape: e.shape,
            r2: (outer * outer, r_out * r_out, r_in * r_in),
            r_in,
            full: full.is_some(),
            q32: ((c.x - c.x.floor()) as f32, nuu as f32, nuv as f32, nvv as f32),
            cxi: c.x.floor() as i64,
            sab32: (s as f32, fit.a as f32, fit.b as f32),
            thr,
            mask,
        };
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU supports AVX2 (checked just above).
                return unsafe { self.edge_rows_avx2(img, (v0, v1), &pass) };
            }
        }
        self.edge_rows(img, (v0, v1), &pass)
    }

    /// [`Self::edge_rows`] compiled for AVX2 (8 `f32` lanes for the edge ring).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn edge_rows_avx2(&self, img: &GrayImage, rows: (i64, i64), pass: &RowPass) -> EdgeSums {
        self.edge_rows(img, rows, pass)
    }

    /// The sums of an edge-fit pass over the rows `rows.0..=rows.1`.
    #[inline(always)]
    fn edge_rows(&self, img: &GrayImage, (v0, v1): (i64, i64), pass: &RowPass) -> EdgeSums {
        let mut sums = EdgeSums::default();
        let mut lanes = AccumLanes::default();
        for iv in v0..=v1 {
            self.edge_row(img, iv, pass, &mut sums, &mut lanes);
        }
        sums.acc = lanes.total();
        sums
    }

    /// Adds one row of the window to the edge fit's sums.
    #[inline(always)]
    fn edge_row(
        &self,
        img: &GrayImage,
        iv: i64,
        pass: &RowPass,
        sums: &mut EdgeSums,
        lanes: &mut AccumLanes,
    ) {
        let (data, w) = (img.data(), img.width());
        let side = 2 * self.half + 1;
        let qv = iv as f64 - pass.c.y;
        let Some([(o_lo, o_hi), (r_lo, r_hi), (i_lo, i_hi)]) = edge_spans(pass, qv, w) else {
            return;
        };
        let row = &data[iv as usize * w..(iv as usize + 1) * w];
        let qv32 = qv as f32;
        let (mask, thr) = (pass.mask, pass.thr);
        let (bu, bv) = mask.unwrap_or((0, 0));
        let (lv, in_box_v) = (iv - bv, (iv - bv) >= 0 && (iv - bv) < side as i64);
        // Bright pixels of another blob (above threshold, not in this blob's flood-fill mask) are
        // skipped. Without a mask (tracking), bright pixels of the edge ring are this blob's own and
        // those of the outer band are not. The interior is always its own.
        let in_mask = |iu: i64| {
            let lu = iu - bu;
            in_box_v && lu >= 0 && (lu as usize) < side && self.mask[lv as usize * side + lu as usize] != 0
        };
        if pass.full {
            // Interior: integer sum. Outer band (outside the ring): integer sums of own pixels.
            if i_hi >= i_lo {
                let sum: u32 = row[i_lo as usize..=i_hi as usize].iter().map(|&x| x as u32).sum();
                sums.s_in += sum as f64;
                sums.n_in += (i_hi - i_lo + 1) as f64;
            }
            let mut band = |lo: i64, hi: i64| {
                for iu in lo..=hi {
                    let val = row[iu as usize];
                    if val >= thr && (mask.is_none() || !in_mask(iu)) {
                        continue;
                    }
                    sums.s_out += val as f64;
                    sums.n_out += 1.0;
                }
            };
            if r_hi >= r_lo {
                band(o_lo, r_lo - 1);
                band(r_hi + 1, o_hi);
            } else {
                band(o_lo, o_hi);
            }
        }
        // Edge ring: the ring span minus the interior span, in lanes of 8 pixels. A pixel is skipped when it
        // is bright and outside this blob's mask (another blob's; only with a mask).
        let (mask_row, mask_off) = match mask {
            Some(_) if in_box_v => (Some(&self.mask[lv as usize * side..(lv as usize + 1) * side]), bu),
            _ => (None, 0),
        };
        let mut ring = |lo: i64, hi: i64| {
            let own = RingOwn { mask: mask.is_some(), row: mask_row, offset: mask_off, thr };
            ring_span(row, (lo, hi), qv32, pass, &own, lanes);
        };
        if r_hi >= r_lo {
            if i_hi >= i_lo {
                ring(r_lo, i_lo - 1);
                ring(i_hi + 1, r_hi);
            } else {
                ring(r_lo, r_hi);
            }
        }
    }
}

/// The inclusive u-spans of the outer, ring and inner ellipses of an edge-fit pass on the row at `qv`
/// from the centre, clipped to the image (empty when lo > hi); `None` when the row misses the outer one.
#[inline(always)]
fn edge_spans(pass: &RowPass, qv: f64, w: usize) -> Option<[(i64, i64); 3]> {
    let c = pass.c;
    let [nuu, nuv, nvv] = pass.shape;
    let (outer2, r_out2, r_in2) = pass.r2;
    // ρ² = nuu qu² + 2 nuv qu qv + nvv qv²: u-spans of ρ² ≤ r² for the outer, ring and inner radii.
    let (pb, pc) = (nuv * qv / nuu, nvv * qv * qv / nuu);
    let disc_out = pb * pb - pc + outer2 / nuu;
    if disc_out < 0.0 {
        return None;
    }
    let wmax = w as i64 - 1;
    let span = |r2: f64| -> (i64, i64) {
        let disc = pb * pb - pc + r2 / nuu;
        if disc < 0.0 {
            return (1, 0);
        }
        let hw = disc.sqrt();
        (((c.x - pb - hw).ceil() as i64).max(0), ((c.x - pb + hw).floor() as i64).min(wmax))
    };
    let inner = if pass.r_in > 0.0 { span(r_in2) } else { (1, 0) };
    Some([span(outer2), span(r_out2), inner])
}

/// The moment ellipse of a thresholded blob: centroid about the origin, aspect, fill, normalized shape
/// `N` (`[N_uu, N_uv, N_vv]`) and the half-extent along v of `ρ ≤ 1`.
struct Ellipse {
    mu: f64,
    mv: f64,
    aspect: f64,
    fill: f64,
    shape: [f64; 3],
    ev: f64,
}

/// The edge fit's current estimate: centre (px), radius (px), contrast and background (gray levels).
struct EdgeFit {
    c: Point2,
    s: f64,
    a: f64,
    b: f64,
}

/// The constants of one edge-fit pass over the rows.
struct RowPass {
    c: Point2,
    shape: [f64; 3],
    /// Squared outer, ring and inner radii.
    r2: (f64, f64, f64),
    r_in: f64,
    full: bool,
    /// Fractional centre, `N_uu`, `N_uv`, `N_vv` in `f32`.
    q32: (f32, f32, f32, f32),
    cxi: i64,
    /// Radius, contrast and background in `f32`.
    sab32: (f32, f32, f32),
    thr: u8,
    mask: Option<(i64, i64)>,
}

/// The sums of one edge-fit pass.
#[derive(Default)]
struct EdgeSums {
    acc: Accum,
    s_in: f64,
    n_in: f64,
    s_out: f64,
    n_out: f64,
}

/// Pixel count and first and second moments of a thresholded blob, about an integer origin.
#[derive(Debug, Clone, Copy)]
struct Moments {
    n: f64,
    su: f64,
    sv: f64,
    suu: f64,
    suv: f64,
    svv: f64,
}

/// Gauss–Newton normal equations of the edge fit in (c_u, c_v, s), accumulated in `f32` (the per-pixel
/// terms are small and there are about a hundred of them; the step needs no more precision).
#[derive(Default)]
struct Accum {
    h: [f32; 6],
    g: [f32; 3],
    ee: f32,
    n: f32,
}

impl Accum {
    fn solve(&self) -> Option<nalgebra::Vector3<f64>> {
        let h = self.h.map(|v| v as f64);
        let m = nalgebra::Matrix3::new(h[0], h[1], h[2], h[1], h[3], h[4], h[2], h[4], h[5]);
        m.cholesky()
            .map(|ch| ch.solve(&nalgebra::Vector3::new(self.g[0] as f64, self.g[1] as f64, self.g[2] as f64)))
    }
}

/// Which bright pixels of an edge-ring row are this blob's: with a mask (`mask`), those in its flood-fill
/// mask row `row` (image column `u` at `row[u − offset]`; `None` when the image row is outside the mask's
/// box); every pixel without one.
struct RingOwn<'a> {
    mask: bool,
    row: Option<&'a [u8]>,
    offset: i64,
    thr: u8,
}

/// Lanes of the edge ring's loop.
const RING_LANES: usize = 8;

/// Adds the edge-ring pixels `row[lo..=hi]` (at `qv` from the centre along v) to the lanes of the normal
/// equations, [`RING_LANES`] pixels at a time with masks for the span's end and the pixels that are not the
/// blob's: fixed-size lane code (vector square roots and divisions) in place of a branchy scalar loop.
#[inline(always)]
fn ring_span(
    row: &[u8],
    (lo, hi): (i64, i64),
    qv: f32,
    pass: &RowPass,
    own: &RingOwn,
    lanes: &mut AccumLanes,
) {
    let (cx32, nuu, nuv, nvv) = pass.q32;
    let (s, a, b) = pass.sab32;
    let cxi = pass.cxi;
    let mut start = lo;
    while start <= hi {
        let s0 = start as usize;
        let mut px = [0u8; RING_LANES];
        let n = (row.len() - s0).min(RING_LANES);
        px[..n].copy_from_slice(&row[s0..s0 + n]);
        // This blob's mask bytes over the chunk (0 outside the mask's box).
        let mut mk = [0u8; RING_LANES];
        if let Some(m) = own.row {
            let l0 = start - own.offset;
            let (j0, j1) =
                ((-l0).clamp(0, RING_LANES as i64), (m.len() as i64 - l0).clamp(0, RING_LANES as i64));
            if j1 > j0 {
                mk[j0 as usize..j1 as usize].copy_from_slice(&m[(l0 + j0) as usize..(l0 + j1) as usize]);
            }
        }
        for j in 0..RING_LANES {
            let u = start + j as i64;
            let val = px[j];
            let mine = !own.mask || val < own.thr || mk[j] != 0;
            let qu = (u - cxi) as f32 - cx32;
            let (nq0, nq1) = (nuu * qu + nuv * qv, nuv * qu + nvv * qv);
            let rho2 = qu * nq0 + qv * nq1;
            let inv = 1.0 / rho2.sqrt().max(1e-6);
            let rho = rho2 * inv;
            // Smoothstep edge: x = (s − ρ)/EDGE ∈ (−1, 1), S = ½ + ¾x − ¼x³, S' = ¾(1 − x²)/EDGE; no slope
            // outside (a pixel outside the ring by rounding of its span).
            let x = (s - rho) * (1.0 / EDGE as f32);
            let on = ((u <= hi) & mine & (x.abs() < 1.0)) as u32 as f32;
            let sm = 0.5 + 0.75 * x - 0.25 * x * x * x;
            let ds = 0.75 * (1.0 - x * x) * (1.0 / EDGE as f32) * on;
            let e = (val as f32 - (b + a * sm)) * on;
            let k = a * ds * inv;
            let (g0, g1, g2) = (k * nq0, k * nq1, a * ds);
            lanes.h[0][j] += g0 * g0;
            lanes.h[1][j] += g0 * g1;
            lanes.h[2][j] += g0 * g2;
            lanes.h[3][j] += g1 * g1;
            lanes.h[4][j] += g1 * g2;
            lanes.h[5][j] += g2 * g2;
            lanes.g[0][j] += g0 * e;
            lanes.g[1][j] += g1 * e;
            lanes.g[2][j] += g2 * e;
            lanes.ee[j] += e * e;
            lanes.n[j] += on;
        }
        start += RING_LANES as i64;
    }
}

/// The normal equations of the edge fit per lane of [`ring_span`].
#[derive(Default)]
struct AccumLanes {
    h: [[f32; RING_LANES]; 6],
    g: [[f32; RING_LANES]; 3],
    ee: [f32; RING_LANES],
    n: [f32; RING_LANES],
}

impl AccumLanes {
    /// The lanes' sums.
    fn total(&self) -> Accum {
        let sum = |l: &[f32; RING_LANES]| l.iter().sum::<f32>();
        Accum {
            h: self.h.each_ref().map(sum),
            g: self.g.each_ref().map(sum),
            ee: sum(&self.ee),
            n: sum(&self.n),
        }
    }
}

/// Adds the run `du = a..=b` of row `dv` to the moments `[n, Σ du, Σ dv, Σ du², Σ du dv, Σ dv²]`:
/// `Σ k = G(b) − G(a − 1)`, `Σ k² = F(b) − F(a − 1)` with `G(k) = k(k + 1)/2`, `F(k) = k(k + 1)(2k + 1)/6`
/// (polynomial identities, exact for any integers).
fn add_run(sums: &mut [i64; 6], (a, b): (i64, i64), dv: i64) {
    let g = |k: i64| k * (k + 1) / 2;
    let f = |k: i64| k * (k + 1) * (2 * k + 1) / 6;
    let (cnt, s1, s2) = (b - a + 1, g(b) - g(a - 1), f(b) - f(a - 1));
    for (acc, x) in sums.iter_mut().zip([cnt, s1, cnt * dv, s2, s1 * dv, cnt * dv * dv]) {
        *acc += x;
    }
}

#[inline]
fn box3(img: &GrayImage, u: usize, v: usize) -> f64 {
    let w = img.width();
    let d = img.data();
    let mut s = 0u32;
    for r in v - 1..=v + 1 {
        let i = r * w + u;
        s += d[i - 1] as u32 + d[i] as u32 + d[i + 1] as u32;
    }
    s as f64
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A disk of radius `r` centred at `(cu, cv)`, by 16x16 supersampling per pixel (box filter).
    pub(crate) fn disk_image(w: usize, h: usize, cu: f64, cv: f64, r: f64, bg: f64, fg: f64) -> GrayImage {
        let mut img = GrayImage::filled(w, h, bg as u8);
        for v in 0..h {
            for u in 0..w {
                let (du, dv) = (u as f64 - cu, v as f64 - cv);
                if (du.abs() - 1.0).max(0.0).hypot((dv.abs() - 1.0).max(0.0)) > r {
                    continue;
                }
                let inside = testkit::disk::subpixels_inside(du, dv, r, 16);
                let val = bg + (fg - bg) * inside as f64 / 256.0;
                img.set(u, v, val.round() as u8);
            }
        }
        img
    }

    /// The pixel-by-pixel flood fill that [`Measurer::flood`] replaced, the reference of its test: the same
    /// pixels, moments and rejections.
    fn flood_pixelwise(
        m: &mut Measurer,
        img: &GrayImage,
        (u, v): (usize, usize),
        thr: u8,
    ) -> Result<(Moments, (i64, i64)), Reject> {
        let (w, h) = (img.width(), img.height());
        let half = m.half as i64;
        let side = 2 * m.half + 1;
        let (bu, bv) = (u as i64 - half, v as i64 - half);
        m.mask.fill(0);
        m.stack.clear();
        let local = |uu: i64, vv: i64| ((vv - bv) as usize) * side + (uu - bu) as usize;
        m.mask[local(u as i64, v as i64)] = 1;
        m.stack.push(local(u as i64, v as i64) as u32);
        let (mut n, mut su, mut sv, mut suu, mut suv, mut svv) = (0i64, 0i64, 0i64, 0i64, 0i64, 0i64);
        let data = img.data();
        while let Some(i) = m.stack.pop() {
            let (lu, lv) = ((i as usize % side) as i64, (i as usize / side) as i64);
            let (du, dv) = (lu - half, lv - half);
            n += 1;
            su += du;
            sv += dv;
            suu += du * du;
            suv += du * dv;
            svv += dv * dv;
            for (nu, nv) in [(lu - 1, lv), (lu + 1, lv), (lu, lv - 1), (lu, lv + 1)] {
                if nu <= 0 || nv <= 0 || nu >= side as i64 - 1 || nv >= side as i64 - 1 {
                    return Err(Reject::TooLarge);
                }
                let (iu, iv) = (nu + bu, nv + bv);
                if iu < 0 || iv < 0 || iu >= w as i64 || iv >= h as i64 {
                    return Err(Reject::TooLarge);
                }
                let li = nv as usize * side + nu as usize;
                if m.mask[li] == 0 && data[iv as usize * w + iu as usize] >= thr {
                    m.mask[li] = 1;
                    m.stack.push(li as u32);
                }
            }
        }
        let m = Moments {
            n: n as f64,
            su: su as f64,
            sv: sv as f64,
            suu: suu as f64,
            suv: suv as f64,
            svv: svv as f64,
        };
        Ok((m, (bu, bv)))
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(1000))]
        /// The run-by-run flood fill gives the pixel-by-pixel one's moments, mask and rejections, on noisy
        /// images with bright blobs of any size, at any threshold, next to the box's and the image's borders.
        #[test]
        fn the_run_flood_fill_is_the_pixelwise_one(
            seed in 0u64..10_000,
            (w, h) in (8usize..70, 8usize..70),
            max_radius in 2.0..12.0f64,
            thr in 60u8..200,
            at_blob in proptest::bool::ANY,
            (su, sv) in (0.0..1.0f64, 0.0..1.0f64),
        ) {
            use rand::{RngExt, SeedableRng};
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let mut img = GrayImage::filled(w, h, 0);
            let blobs: Vec<(f64, f64, f64)> = (0..rng.random_range(1..5))
                .map(|_| (rng.random_range(0.0..w as f64), rng.random_range(0.0..h as f64), rng.random_range(1.0..max_radius + 4.0)))
                .collect();
            for v in 0..h {
                for u in 0..w {
                    let inside = blobs.iter().any(|&(bu, bv, r)| (u as f64 - bu).powi(2) + 0.5 * (v as f64 - bv).powi(2) < r * r);
                    img.set(u, v, if inside { 150 + rng.random_range(0..100u8) } else { 30 + rng.random_range(0..40u8) });
                }
            }
            let cfg = MarkConfig { min_radius: 1.0, max_radius, ..MarkConfig::default() };
            let m = &mut Measurer::new(&cfg);
            let (bu, bv, _) = blobs[0];
            let seed_px = if at_blob { (bu as usize, bv as usize) } else { ((su * w as f64) as usize, (sv * h as f64) as usize) };
            let runs = m.flood(&img, seed_px, thr).map(|(mo, o)| (mo.n, mo.su, mo.sv, mo.suu, mo.suv, mo.svv, o));
            let mask = m.mask.clone();
            let pixels = flood_pixelwise(m, &img, seed_px, thr).map(|(mo, o)| (mo.n, mo.su, mo.sv, mo.suu, mo.suv, mo.svv, o));
            proptest::prop_assert_eq!(runs, pixels);
            if runs.is_ok() {
                proptest::prop_assert!(mask == m.mask, "masks differ");
            }
        }
    }

    #[test]
    fn noise_free_disk_centre_is_exact_to_a_hundredth() {
        let m = &mut Measurer::new(&MarkConfig::default());
        for (cu, cv) in [(30.0, 30.0), (30.37, 29.81), (31.5, 30.25), (29.13, 30.66)] {
            let img = disk_image(64, 64, cu, cv, 8.0, 40.0, 220.0);
            let b = m.measure(&img, (30, 30), 40.0).unwrap();
            let err = (b.centre - Point2::new(cu, cv)).norm();
            assert!(err < 0.01, "centre {:?} vs ({cu},{cv}): {err}", b.centre);
            assert!((b.radius - 8.0).abs() < 0.1, "radius {}", b.radius);
            assert!((b.contrast - 180.0).abs() < 2.0 && (b.background - 40.0).abs() < 1.0);
        }
    }

    #[test]
    fn rejects_squares_lines_and_large_regions() {
        let m = &mut Measurer::new(&MarkConfig::default());
        let mut img = GrayImage::filled(120, 120, 40);
        for v in 10..30 {
            for u in 10..30 {
                img.set(u, v, 220); // a 20x20 square
            }
        }
        for v in 60..64 {
            for u in 10..40 {
                img.set(u, v, 220); // a 30x4 bar
            }
        }
        for v in 70..120 {
            for u in 70..120 {
                img.set(u, v, 220); // a large region at the image border
            }
        }
        for (u, v) in [(50, 20), (51, 20), (50, 21), (51, 21)] {
            img.set(u, v, 255); // a 2x2 specular spot
        }
        assert!(m.measure(&img, (20, 20), 40.0).is_err(), "square");
        assert_eq!(m.measure(&img, (25, 62), 40.0), Err(Reject::BadShape));
        assert_eq!(m.measure(&img, (100, 100), 40.0), Err(Reject::TooLarge));
        assert_eq!(m.measure(&img, (50, 20), 40.0), Err(Reject::TooSmall));
        assert_eq!(m.measure(&img, (50, 45), 40.0), Err(Reject::NoContrast));
    }
}

#[cfg(test)]
mod refine_tests {
    use super::tests::disk_image;
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    fn noisy(img: &GrayImage, sigma: f64, rng: &mut rand_chacha::ChaCha8Rng) -> GrayImage {
        let n = Normal::new(0.0, sigma).unwrap();
        let mut out = img.clone();
        for p in out.data_mut() {
            *p = (*p as f64 + n.sample(rng)).round().clamp(0.0, 255.0) as u8;
        }
        out
    }

    /// Median and maximum centre error of [`Measurer::measure`] (edge fit) and of [`Measurer::refine`]
    /// (soft centroid, from a guess 2 px off) over 100 disks of radius 8 at sub-pixel centres.
    fn errors(sigma: f64) -> ((f64, f64), (f64, f64)) {
        let m = &mut Measurer::new(&MarkConfig::default());
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let (mut ef, mut er) = (Vec::new(), Vec::new());
        for k in 0..100 {
            let (cu, cv) = (30.0 + (k as f64 * 0.618) % 1.0, 30.0 + (k as f64 * 0.382) % 1.0);
            let img = noisy(&disk_image(64, 64, cu, cv, 8.0, 40.0, 220.0), sigma, &mut rng);
            let t = Point2::new(cu, cv);
            let bf = m.measure(&img, (30, 30), 40.0).unwrap();
            let br = m.refine(&img, Point2::new(cu + 1.7, cv - 1.2), &bf).unwrap();
            // The same from a guess 0.2 px off (one pass) agrees.
            let b1 = m.refine(&img, Point2::new(br.centre.x + 0.2, br.centre.y), &bf).unwrap();
            assert!(
                (b1.centre - br.centre).norm() < 0.02 + sigma * 1e-3,
                "{:?} vs {:?}",
                b1.centre,
                br.centre
            );
            // Background from about 60 band pixels, contrast from about 150 interior ones.
            let (db, da) = ((br.background - 40.0).abs(), (br.contrast - 180.0).abs());
            assert!(db < 1.0 + 0.4 * sigma && da < 2.0 + 0.5 * sigma, "{br:?}");
            // The soft area loses about 0.4 σ / a of the interior to the weight's clamp at 1.
            let dr = (br.radius - 8.0).abs();
            assert!(dr < 0.1 + 0.015 * sigma && br.aspect > 0.9 && (br.fill - 1.0).abs() < 0.1, "{br:?}");
            ef.push((bf.centre - t).norm());
            er.push((br.centre - t).norm());
        }
        let stats = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            (v[v.len() / 2], v[v.len() - 1])
        };
        (stats(&mut ef), stats(&mut er))
    }

    #[test]
    fn refine_is_exact_without_noise_and_as_accurate_as_the_fit_with_noise() {
        let ((fit0, fit0_max), (med, max)) = errors(0.0);
        println!("sigma 0: edge fit {fit0:.4} / {fit0_max:.4} px, soft centroid {med:.4} / {max:.4} px");
        assert!(med < 0.005 && max < 0.01, "noise-free: median {med}, max {max}");
        for (sigma, bound) in [(5.0, 0.015), (20.0, 0.05)] {
            let ((fit, fit_max), (med, max)) = errors(sigma);
            println!(
                "sigma {sigma}: edge fit {fit:.4} / {fit_max:.4} px, soft centroid {med:.4} / {max:.4} px"
            );
            assert!(med < bound && med < 1.3 * fit, "sigma {sigma}: refine {med} (fit {fit})");
        }
    }

    #[test]
    fn refine_rejects_a_vanished_or_far_blob_and_a_window_off_the_image() {
        let m = &mut Measurer::new(&MarkConfig::default());
        let img = disk_image(64, 64, 30.2, 30.6, 8.0, 40.0, 220.0);
        let last = m.measure(&img, (30, 30), 40.0).unwrap();
        let flat = GrayImage::filled(64, 64, 40);
        assert!(m.refine(&flat, last.centre, &last).is_err());
        // 12 px off: the windows do not converge onto it within the passes, or land on a cut blob.
        assert!(m.refine(&img, Point2::new(5.0, 30.0), &last).is_err());
        assert_eq!(m.refine(&img, Point2::new(60.0, 30.0), &last), Err(Reject::TooLarge));
        assert_eq!(m.refine(&img, Point2::new(f64::NAN, 30.0), &last), Err(Reject::NoContrast));
    }

    /// Separable Gaussian blur of standard deviation `sigma` px (kernel ±3σ, edges clamped).
    fn blur(img: &GrayImage, sigma: f64) -> GrayImage {
        let r = (3.0 * sigma).ceil() as i64;
        let k: Vec<f64> = (-r..=r).map(|i| (-0.5 * (i as f64 / sigma).powi(2)).exp()).collect();
        let sum: f64 = k.iter().sum();
        let (w, h) = (img.width() as i64, img.height() as i64);
        let pass = |src: &[f64], du: i64, dv: i64| -> Vec<f64> {
            let mut out = vec![0.0; src.len()];
            for v in 0..h {
                for u in 0..w {
                    let mut acc = 0.0;
                    for (j, kj) in k.iter().enumerate() {
                        let o = j as i64 - r;
                        let (uu, vv) = ((u + o * du).clamp(0, w - 1), (v + o * dv).clamp(0, h - 1));
                        acc += kj * src[(vv * w + uu) as usize];
                    }
                    out[(v * w + u) as usize] = acc / sum;
                }
            }
            out
        };
        let src: Vec<f64> = img.data().iter().map(|&x| x as f64).collect();
        let out = pass(&pass(&src, 1, 0), 0, 1);
        let mut res = img.clone();
        for (d, s) in res.data_mut().iter_mut().zip(out) {
            *d = s.round().clamp(0.0, 255.0) as u8;
        }
        res
    }

    #[test]
    fn refine_stays_centred_on_blurred_disks() {
        let m = &mut Measurer::new(&MarkConfig::default());
        for (k, blur_sigma) in [0.7, 1.0, 1.5].into_iter().enumerate() {
            let (cu, cv) = (30.31 + 0.2 * k as f64, 29.77 + 0.15 * k as f64);
            let img = blur(&disk_image(64, 64, cu, cv, 8.0, 40.0, 220.0), blur_sigma);
            let last = m.measure(&img, (30, 30), 40.0).unwrap();
            let b = m.refine(&img, Point2::new(cu - 1.5, cv + 1.0), &last).unwrap();
            let err = (b.centre - Point2::new(cu, cv)).norm();
            let fit = (last.centre - Point2::new(cu, cv)).norm();
            // Measured: refine 0.0078 / 0.0062 / 0.0076 px, the edge fit 0.0089 / 0.0065 / 0.0365 px.
            assert!(
                err < 0.015 && err < fit + 0.005,
                "blur {blur_sigma}: {:?}, error {err} (fit {fit})",
                b.centre
            );
            // And from its own result, frame after frame (the shape and thresholds it passes on; the band's
            // background then includes the blurred edge's tail, a few gray levels high): it settles.
            let mut bk = b;
            for _ in 0..20 {
                bk = m.refine(&img, bk.centre, &bk).unwrap();
            }
            let errk = (bk.centre - Point2::new(cu, cv)).norm();
            println!(
                "blur {blur_sigma}: soft centroid {err:.4} px (edge fit {fit:.4}), settled {errk:.4} px"
            );
            // Measured: settles at 0.0078 / 0.0027 / 0.0085 px.
            assert!(errk < 0.025, "blur {blur_sigma}: {bk:?}, error {errk}");
        }
    }
}

#[cfg(test)]
mod edge_tests {
    use super::*;

    /// A disk of radius 8 (gray 220, 16×16 supersampled) at `(cu, cv)` over a background that steps from 40
    /// to `far` along the vertical line `u = cu + 8 + gap` (box-filtered): the plate's edge `gap` px beyond
    /// the mark's edge, or through the mark when `gap < 0` (the disk itself stays whole).
    fn disk_near_step(cu: f64, cv: f64, gap: f64, far: f64) -> GrayImage {
        let mut img = GrayImage::filled(64, 64, 0);
        let x_edge = cu + 8.0 + gap;
        for v in 0..64 {
            for u in 0..64 {
                let bg = 40.0 + (far - 40.0) * (u as f64 + 0.5 - x_edge).clamp(0.0, 1.0);
                let cov =
                    testkit::disk::subpixels_inside(u as f64 - cu, v as f64 - cv, 8.0, 16) as f64 / 256.0;
                img.set(u, v, (bg + (220.0 - bg) * cov).round() as u8);
            }
        }
        img
    }

    /// Largest centre error over 6 sub-pixel centres of detection's measurement (edge fit) and of the
    /// tracker's fast path (soft centroid, from the clean disk's last measurement and a guess 0.3 px off).
    fn worst_errors(gap: f64, far: f64) -> (f64, f64) {
        let m = &mut Measurer::new(&MarkConfig::default());
        let (mut fit, mut soft) = (0.0f64, 0.0f64);
        for k in 0..6 {
            let (cu, cv) = (30.0 + 0.17 * k as f64, 30.4 - 0.13 * k as f64);
            let truth = Point2::new(cu, cv);
            let clean = m.measure(&disk_near_step(cu, cv, 40.0, 40.0), (30, 30), 40.0).unwrap();
            let img = disk_near_step(cu, cv, gap, far);
            let bg = if gap < 0.0 { 40.0f64.min(far) } else { 40.0 };
            fit = fit.max(m.measure(&img, (30, 30), bg).map_or(f64::INFINITY, |b| (b.centre - truth).norm()));
            // The tracker's fast path from a close prediction (the last one was within 0.3 px).
            let guess = Point2::new(cu + 0.3, cv - 0.2);
            soft = soft
                .max(m.refine_near(&img, guess, &clean).map_or(f64::INFINITY, |b| (b.centre - truth).norm()));
        }
        (fit, soft)
    }

    #[test]
    fn a_mark_next_to_an_edge_of_the_background_keeps_its_centre_and_a_cut_one_is_measured() {
        // A darker (0) or brighter (120) background beyond a straight edge `gap` px from the mark's edge, or
        // through the mark (gap < 0). Bound: 0.02 px once the edge is 1 px away (detection's edge fit) or
        // 2 px (the tracker's soft centroid, whose window ends 1.2 px out); nearer and cut marks are printed
        // (docs/marks.md lists the figures).
        for far in [0.0, 120.0] {
            for gap in [-4.0, -2.0, 0.5, 1.0, 2.0, 3.0, 5.0] {
                let (fit, soft) = worst_errors(gap, far);
                println!("far {far}, gap {gap}: edge fit {fit:.4} px, soft centroid {soft:.4} px");
                if gap >= 2.0 {
                    assert!(soft <= 0.02, "far {far}, gap {gap}: soft centroid off by {soft}");
                }
                if gap >= 1.0 {
                    assert!(fit <= 0.02, "far {far}, gap {gap}: edge fit off by {fit}");
                }
                assert!(fit.is_finite() && soft.is_finite(), "far {far}, gap {gap}: not measured");
            }
        }
    }
}

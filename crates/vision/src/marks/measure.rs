//! Local measurement of one bright blob from a seed pixel: threshold, flood fill, shape checks, and the
//! sub-pixel centre by an edge-template fit.

use super::MarkConfig;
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
    /// RMS residual of the edge fit over the contrast.
    pub residual: f64,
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
}

/// Half-width of the smooth edge of the template, pixels.
const EDGE: f64 = 1.0;

impl Measurer {
    /// Scratch for blobs up to `cfg.max_radius`.
    pub fn new(cfg: &MarkConfig) -> Self {
        let half = cfg.max_radius.ceil() as usize + 5;
        let side = 2 * half + 1;
        Self { cfg: *cfg, half, mask: vec![0; side * side], stack: Vec::with_capacity(side * side) }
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
        // Hill-climb on the 3x3 mean to the blob's interior.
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
        let peak = best / 9.0;
        if peak - background < self.cfg.min_contrast {
            return Err(Reject::NoContrast);
        }
        let threshold = 0.5 * (background + peak);
        let thr = threshold.ceil().clamp(0.0, 255.0) as u8;

        // Flood fill inside the box centred on the peak.
        let half = self.half as i64;
        let side = 2 * self.half + 1;
        let (bu, bv) = (u as i64 - half, v as i64 - half);
        self.mask.fill(0);
        self.stack.clear();
        let local = |uu: i64, vv: i64| ((vv - bv) as usize) * side + (uu - bu) as usize;
        self.mask[local(u as i64, v as i64)] = 1;
        self.stack.push(local(u as i64, v as i64) as u32);
        let (mut n, mut su, mut sv, mut suu, mut suv, mut svv) = (0i64, 0i64, 0i64, 0i64, 0i64, 0i64);
        let data = img.data();
        while let Some(i) = self.stack.pop() {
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
                if self.mask[li] == 0 && data[iv as usize * w + iu as usize] >= thr {
                    self.mask[li] = 1;
                    self.stack.push(li as u32);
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
        self.finish(img, &m, (u as f64, v as f64), background, peak - background, thr, Some((bu, bv)))
    }

    /// Re-measures a blob seen before (`last`) near `guess`, without flood fill: the centroid of the pixels
    /// above `last`'s threshold inside a circle around the guess (moved to the centroid up to 3 times),
    /// then the same shape checks and edge fit as [`Self::measure`]. For tracking; errors send the caller
    /// back to the seeded search.
    pub fn refine(&mut self, img: &GrayImage, guess: Point2, last: &Blob) -> Result<Blob, Reject> {
        let (w, h) = (img.width() as i64, img.height() as i64);
        let thr = (last.background + 0.5 * last.contrast).ceil().clamp(1.0, 255.0) as u8;
        let r = last.radius / last.aspect.max(0.2).sqrt() + 2.5;
        let r2 = (r * r) as i64;
        let ri = r.ceil() as i64;
        let mut c = guess;
        let data = img.data();
        for _ in 0..3 {
            let (cu, cv) = (c.x.round() as i64, c.y.round() as i64);
            if cu - ri < 0 || cv - ri < 0 || cu + ri >= w || cv + ri >= h {
                return Err(Reject::TooLarge);
            }
            let (mut n, mut su, mut sv, mut suu, mut suv, mut svv) = (0i64, 0i64, 0i64, 0i64, 0i64, 0i64);
            for dv in -ri..=ri {
                let row = &data[((cv + dv) * w) as usize..((cv + dv + 1) * w) as usize];
                let span = ((r2 - dv * dv) as f64).sqrt() as i64;
                let (mut rn, mut rs, mut rss) = (0i64, 0i64, 0i64);
                for du in -span..=span {
                    let on = (row[(cu + du) as usize] >= thr) as i64;
                    rn += on;
                    rs += on * du;
                    rss += on * du * du;
                }
                n += rn;
                su += rs;
                suu += rss;
                sv += rn * dv;
                suv += rs * dv;
                svv += rn * dv * dv;
            }
            if (n as f64) < 0.4 * last.area {
                return Err(Reject::NoContrast);
            }
            let (mu, mv) = (su as f64 / n as f64, sv as f64 / n as f64);
            let moved = (cu as f64 + mu - c.x).hypot(cv as f64 + mv - c.y);
            c = Point2::new(cu as f64 + mu, cv as f64 + mv);
            if moved < 0.5 {
                let m = Moments {
                    n: n as f64,
                    su: su as f64,
                    sv: sv as f64,
                    suu: suu as f64,
                    suv: suv as f64,
                    svv: svv as f64,
                };
                return self.finish(
                    img,
                    &m,
                    (cu as f64, cv as f64),
                    last.background,
                    last.contrast,
                    thr,
                    None,
                );
            }
        }
        Err(Reject::BadFit)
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
        let min_area = std::f64::consts::PI * self.cfg.min_radius * self.cfg.min_radius * 0.7;
        let Moments { n, su, sv, suu, suv, svv } = *m;
        let (u, v) = origin;
        let data = img.data();
        let (w, h) = (img.width(), img.height());
        let side = 2 * self.half + 1;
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
        let (nuu, nuv, nvv) = (cvv / sd, -cuv / sd, cuu / sd);
        let mut c = Point2::new(u + mu, v + mv);
        let mut s = (n / std::f64::consts::PI).sqrt();
        let mut b = background;
        let mut a = contrast;
        // Half-extent along v of the ellipse ρ ≤ R is R √(C_vv / √det C).
        let ev = (cvv / sd).sqrt();
        let mut residual = f64::INFINITY;
        let r_out_max = s + EDGE + 2.0;
        for iter in 0..8 {
            // Pass 0 visits the whole window (background, contrast and edge); later passes only the edge
            // ring, row by row over the spans where s − EDGE < ρ < s + EDGE.
            let full = iter == 0;
            let outer = if full { r_out_max } else { s + EDGE };
            let (r_in, r_out) = ((s - EDGE).max(0.0), s + EDGE);
            let (r_in2, r_out2, outer2) = (r_in * r_in, r_out * r_out, outer * outer);
            let v0 = ((c.y - outer * ev).floor() as i64).max(0);
            let v1 = ((c.y + outer * ev).ceil() as i64).min(h as i64 - 1);
            let mut acc = Accum::default();
            let (mut s_in, mut n_in, mut s_out, mut n_out) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
            let (cx32, nuu32, nuv32, nvv32) =
                ((c.x - c.x.floor()) as f32, nuu as f32, nuv as f32, nvv as f32);
            let cxi = c.x.floor() as i64;
            let (r_in2f, r_out2f, outer2f) = (r_in2 as f32, r_out2 as f32, outer2 as f32);
            let (s32, a32, b32) = (s as f32, a as f32, b as f32);
            for iv in v0..=v1 {
                let qv = iv as f64 - c.y;
                // ρ² = nuu qu² + 2 nuv qu qv + nvv qv²: the u-span where ρ² ≤ outer² (and ≥ r_in²).
                let (pb, pc) = (nuv * qv / nuu, nvv * qv * qv / nuu);
                let disc_out = pb * pb - pc + outer2 / nuu;
                if disc_out < 0.0 {
                    continue;
                }
                let half_out = disc_out.sqrt();
                let lo = ((c.x - pb - half_out).floor() as i64).max(0);
                let hi = ((c.x - pb + half_out).ceil() as i64).min(w as i64 - 1);
                let disc_in = pb * pb - pc + r_in2 / nuu;
                // The interior span (ρ ≤ s − EDGE, this blob's own pixels): skipped in the ring passes,
                // summed as integers in the full pass.
                let (skip_lo, skip_hi) = if disc_in > 0.0 {
                    let half_in = disc_in.sqrt();
                    let (a0, a1) = ((c.x - pb - half_in).ceil() as i64, (c.x - pb + half_in).floor() as i64);
                    (a0.max(lo), a1.min(hi))
                } else {
                    (1, 0)
                };
                let row = &data[iv as usize * w..(iv as usize + 1) * w];
                let qv32 = qv as f32;
                if full && skip_hi >= skip_lo {
                    let sum: u32 = row[skip_lo as usize..=skip_hi as usize].iter().map(|&x| x as u32).sum();
                    s_in += sum as f64;
                    n_in += (skip_hi - skip_lo + 1) as f64;
                }
                let (bu, bv) = mask.unwrap_or((0, 0));
                let (lv, in_box_v) = (iv - bv, (iv - bv) >= 0 && (iv - bv) < side as i64);
                let mut iu = lo;
                while iu <= hi {
                    if iu == skip_lo && skip_hi >= skip_lo {
                        iu = skip_hi + 1;
                        continue;
                    }
                    let qu = (iu - cxi) as f32 - cx32;
                    let (nq0, nq1) = (nuu32 * qu + nuv32 * qv32, nuv32 * qu + nvv32 * qv32);
                    let rho2 = qu * nq0 + qv32 * nq1;
                    let val = row[iu as usize];
                    iu += 1;
                    if rho2 > outer2f {
                        continue;
                    }
                    // Bright pixels of another blob (above threshold, not in this blob's mask) are skipped;
                    // the interior (ρ ≤ s − EDGE) is this blob's own.
                    if val >= thr && rho2 > r_in2f {
                        let lu = iu - 1 - bu;
                        // Without a mask (tracking), bright pixels in the edge ring are this blob's own.
                        let own = match mask {
                            Some(_) => {
                                in_box_v
                                    && lu >= 0
                                    && (lu as usize) < side
                                    && self.mask[lv as usize * side + lu as usize] != 0
                            }
                            None => rho2 < r_out2f,
                        };
                        if !own {
                            continue;
                        }
                    }
                    if rho2 <= r_in2f {
                        // An interior pixel just outside the integer span (rounding at its ends).
                        s_in += val as f64;
                        n_in += 1.0;
                    } else if rho2 >= r_out2f {
                        s_out += val as f64;
                        n_out += 1.0;
                    } else {
                        acc.add(val as f32, rho2, nq0, nq1, s32, a32, b32);
                    }
                }
            }
            if full {
                if n_in < 1.0 || n_out < 4.0 {
                    return Err(Reject::BadFit);
                }
                b = s_out / n_out;
                a = s_in / n_in - b;
                if a < self.cfg.min_contrast * 0.5 {
                    return Err(Reject::BadFit);
                }
            }
            if acc.n < 8.0 {
                return Err(Reject::BadFit);
            }
            residual = (acc.ee / acc.n).sqrt() as f64 / a.abs().max(1.0);
            let Some(step) = acc.solve() else {
                return Err(Reject::BadFit);
            };
            let (du, dv, ds) = (step.x.clamp(-1.0, 1.0), step.y.clamp(-1.0, 1.0), step.z.clamp(-1.0, 1.0));
            c.x += du;
            c.y += dv;
            s += ds;
            if s < 0.5 * self.cfg.min_radius {
                return Err(Reject::BadFit);
            }
            if !full && du.abs().max(dv.abs()) < 5e-3 && ds.abs() < 2e-2 {
                break;
            }
        }
        // Gauss–Newton converges in 2-4 steps from the moment centroid; the residual judges the fit.
        if residual.is_nan() || residual > self.cfg.max_residual || !c.x.is_finite() || !c.y.is_finite() {
            return Err(Reject::BadFit);
        }
        if s > self.cfg.max_radius {
            return Err(Reject::TooLarge);
        }
        Ok(Blob {
            centre: c,
            area: std::f64::consts::PI * s * s,
            radius: s,
            contrast: a,
            background: b,
            aspect,
            fill,
            residual,
        })
    }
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
    /// Adds an edge-ring pixel of value `val` at `ρ² = rho2` with `N q = (nq0, nq1)`.
    #[inline]
    fn add(&mut self, val: f32, rho2: f32, nq0: f32, nq1: f32, s: f32, a: f32, b: f32) {
        let inv = 1.0 / rho2.sqrt().max(1e-6);
        let rho = rho2 * inv;
        // Smoothstep edge: x = (s − ρ)/EDGE ∈ (−1, 1), S = ½ + ¾x − ¼x³, S' = ¾(1 − x²)/EDGE.
        let x = (s - rho) * (1.0 / EDGE as f32);
        let sm = 0.5 + 0.75 * x - 0.25 * x * x * x;
        let ds = 0.75 * (1.0 - x * x) * (1.0 / EDGE as f32);
        let e = val - (b + a * sm);
        let k = a * ds * inv;
        let (j0, j1, j2) = (k * nq0, k * nq1, a * ds);
        self.h[0] += j0 * j0;
        self.h[1] += j0 * j1;
        self.h[2] += j0 * j2;
        self.h[3] += j1 * j1;
        self.h[4] += j1 * j2;
        self.h[5] += j2 * j2;
        self.g[0] += j0 * e;
        self.g[1] += j1 * e;
        self.g[2] += j2 * e;
        self.ee += e * e;
        self.n += 1.0;
    }

    fn solve(&self) -> Option<nalgebra::Vector3<f64>> {
        let h = self.h.map(|v| v as f64);
        let m = nalgebra::Matrix3::new(h[0], h[1], h[2], h[1], h[3], h[4], h[2], h[4], h[5]);
        m.cholesky()
            .map(|ch| ch.solve(&nalgebra::Vector3::new(self.g[0] as f64, self.g[1] as f64, self.g[2] as f64)))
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
                let mut inside = 0;
                for i in 0..16 {
                    for j in 0..16 {
                        let x = du - 0.5 + (i as f64 + 0.5) / 16.0;
                        let y = dv - 0.5 + (j as f64 + 0.5) / 16.0;
                        inside += (x * x + y * y <= r * r) as i32;
                    }
                }
                let val = bg + (fg - bg) * inside as f64 / 256.0;
                img.set(u, v, val.round() as u8);
            }
        }
        img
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

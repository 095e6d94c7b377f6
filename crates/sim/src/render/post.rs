//! After drawing: Gaussian blur, radial lens distortion, noise and quantization to 8 bits.

use geometry::Intrinsics;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::sync::OnceLock;

/// Bits per noise sample: the Gaussian is drawn by inverse CDF from a table of 4096 quantiles (tails cut at
/// ±3.7σ), 5 samples per 64-bit ChaCha8 output. `rand_distr::StandardNormal` on ChaCha8 cost about 60% of a
/// 640x480 frame (measured with perf); this costs about 1 ns a pixel.
const NOISE_BITS: u32 = 12;

fn normal_table() -> &'static [f32; 1 << NOISE_BITS] {
    static TABLE: OnceLock<Box<[f32; 1 << NOISE_BITS]>> = OnceLock::new();
    TABLE.get_or_init(|| {
        let n = 1usize << NOISE_BITS;
        let mut t = Box::new([0.0f32; 1 << NOISE_BITS]);
        for (i, v) in t.iter_mut().enumerate() {
            *v = inverse_normal_cdf((i as f64 + 0.5) / n as f64) as f32;
        }
        // Rescale so that the table's variance is exactly 1.
        let var = t.iter().map(|&v| (v as f64).powi(2)).sum::<f64>() / n as f64;
        let s = (1.0 / var.sqrt()) as f32;
        t.iter_mut().for_each(|v| *v *= s);
        t
    })
}

/// Φ⁻¹(p) by Acklam's rational approximation (relative error below 1.2e-9), 0 < p < 1.
#[allow(clippy::excessive_precision)]
pub(crate) fn inverse_normal_cdf(p: f64) -> f64 {
    const A: [f64; 6] = [
        -39.69683028665376,
        220.9460984245205,
        -275.9285104469687,
        138.3577518672690,
        -30.66479806614716,
        2.506628277459239,
    ];
    const B: [f64; 5] =
        [-54.47609879822406, 161.5858368580409, -155.6989798598866, 66.80131188771972, -13.28068155288572];
    const C: [f64; 6] = [
        -7.784894002430293e-3,
        -0.3223964580411365,
        -2.400758277161838,
        -2.549732539343734,
        4.374664141464968,
        2.938163982698783,
    ];
    const D: [f64; 4] = [7.784695709041462e-3, 0.3224671290700398, 2.445134137142996, 3.754408661907416];
    let lo = 0.02425;
    if p < lo {
        let q = (-2.0 * p.ln()).sqrt();
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    } else if p <= 1.0 - lo {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    } else {
        -inverse_normal_cdf(1.0 - p)
    }
}

/// Adds Gaussian noise of `sigma` gray levels (seeded) and rounds to 8 bits.
pub(crate) fn quantize(color: &[f32], out: &mut [u8], sigma: f32, seed: u64) {
    // Values are clamped to [0, 255] first, so adding ½ and truncating rounds (half up).
    let to_u8 = |x: f32| (x.clamp(0.0, 255.0) + 0.5) as u8;
    if sigma > 0.0 {
        let table = normal_table();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mask = (1u64 << NOISE_BITS) - 1;
        let per = (64 / NOISE_BITS) as usize;
        for (o, c) in out.chunks_mut(per).zip(color.chunks(per)) {
            let mut bits = rng.next_u64();
            for (o, &c) in o.iter_mut().zip(c) {
                *o = to_u8(c + sigma * table[(bits & mask) as usize]);
                bits >>= NOISE_BITS;
            }
        }
    } else {
        for (o, &c) in out.iter_mut().zip(color) {
            *o = to_u8(c);
        }
    }
}

/// Separable Gaussian blur of standard deviation `sigma` pixels (borders clamped).
pub(crate) fn blur<const CH: usize>(color: &mut [f32], tmp: &mut Vec<f32>, w: usize, h: usize, sigma: f32) {
    let r = (3.0 * sigma).ceil() as usize;
    let mut kernel: Vec<f32> =
        (0..=2 * r).map(|i| (-((i as f32 - r as f32).powi(2)) / (2.0 * sigma * sigma)).exp()).collect();
    let s: f32 = kernel.iter().sum();
    kernel.iter_mut().for_each(|k| *k /= s);
    tmp.clear();
    tmp.resize(color.len(), 0.0);
    // Rows into tmp, then columns back into colour.
    blur_pass::<CH, true>(color, tmp, w, h, &kernel);
    blur_pass::<CH, false>(tmp, color, w, h, &kernel);
}

/// One pass of [`blur`]: `dst` is `src` convolved with `kernel` (odd length, centred) along each row
/// (`ALONG_ROWS`) or each column, the borders clamped.
fn blur_pass<const CH: usize, const ALONG_ROWS: bool>(
    src: &[f32],
    dst: &mut [f32],
    w: usize,
    h: usize,
    kernel: &[f32],
) {
    let r = kernel.len() / 2;
    for v in 0..h {
        for u in 0..w {
            for c in 0..CH {
                let mut acc = 0.0;
                for (i, kv) in kernel.iter().enumerate() {
                    let (uu, vv) = if ALONG_ROWS {
                        ((u + i).saturating_sub(r).min(w - 1), v)
                    } else {
                        (u, (v + i).saturating_sub(r).min(h - 1))
                    };
                    acc += kv * src[(vv * w + uu) * CH + c];
                }
                dst[(v * w + u) * CH + c] = acc;
            }
        }
    }
}

/// Radial distortion: the output pixel at normalized radius `r_d` shows the pinhole image at the radius
/// `r` with `r_d = r (1 + k1 r² + k2 r⁴)` (inverted by fixed-point iteration), sampled bilinearly.
pub(crate) fn distort<const CH: usize>(
    color: &mut [f32],
    tmp: &mut Vec<f32>,
    k: &Intrinsics,
    dist: [f64; 2],
) {
    let (w, h) = (k.width as usize, k.height as usize);
    tmp.clear();
    tmp.extend_from_slice(color);
    for v in 0..h {
        for u in 0..w {
            let (xd, yd) = k.normalize(&geometry::Point2::new(u as f64, v as f64));
            let (mut x, mut y) = (xd, yd);
            for _ in 0..8 {
                let r2 = x * x + y * y;
                let f = 1.0 + dist[0] * r2 + dist[1] * r2 * r2;
                x = xd / f;
                y = yd / f;
            }
            let p = k.denormalize(x, y);
            let (fu, fv) = (p.x.floor(), p.y.floor());
            let (tu, tv) = ((p.x - fu) as f32, (p.y - fv) as f32);
            let at = |uu: f64, vv: f64, c: usize| {
                let uu = uu.clamp(0.0, w as f64 - 1.0) as usize;
                let vv = vv.clamp(0.0, h as f64 - 1.0) as usize;
                tmp[(vv * w + uu) * CH + c]
            };
            for c in 0..CH {
                let top = at(fu, fv, c) * (1.0 - tu) + at(fu + 1.0, fv, c) * tu;
                let bot = at(fu, fv + 1.0, c) * (1.0 - tu) + at(fu + 1.0, fv + 1.0, c) * tu;
                color[(v * w + u) * CH + c] = top * (1.0 - tv) + bot * tv;
            }
        }
    }
}

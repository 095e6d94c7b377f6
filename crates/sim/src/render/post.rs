//! After drawing: Gaussian blur, radial lens distortion, noise and quantization to 8 bits.

use geometry::Intrinsics;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// Adds Gaussian noise of `sigma` gray levels (seeded) and rounds to 8 bits.
pub(crate) fn quantize(color: &[f32], out: &mut [u8], sigma: f32, seed: u64) {
    if sigma > 0.0 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for (o, &c) in out.iter_mut().zip(color) {
            let n: f32 = rng.sample(StandardNormal);
            *o = (c + sigma * n).round().clamp(0.0, 255.0) as u8;
        }
    } else {
        for (o, &c) in out.iter_mut().zip(color) {
            *o = c.round().clamp(0.0, 255.0) as u8;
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
    // Rows into tmp.
    for v in 0..h {
        for u in 0..w {
            for c in 0..CH {
                let mut acc = 0.0;
                for (i, kv) in kernel.iter().enumerate() {
                    let uu = (u + i).saturating_sub(r).min(w - 1);
                    acc += kv * color[(v * w + uu) * CH + c];
                }
                tmp[(v * w + u) * CH + c] = acc;
            }
        }
    }
    // Columns back into colour.
    for v in 0..h {
        for u in 0..w {
            for c in 0..CH {
                let mut acc = 0.0;
                for (i, kv) in kernel.iter().enumerate() {
                    let vv = (v + i).saturating_sub(r).min(h - 1);
                    acc += kv * tmp[(vv * w + u) * CH + c];
                }
                color[(v * w + u) * CH + c] = acc;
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

//! The run-time choice of a hot floating-point kernel's build: compiled for AVX2 and FMA when the CPU has
//! them, as built otherwise (SSE2 on baseline x86-64).
//!
//! A kernel is written once, generic over [`MulAdd`], and inlined (`#[inline(always)]`) into two callers:
//! one with `#[target_feature(enable = "avx2,fma")]` that uses [`Fused`] (`a·b + c` in one rounding, the
//! `vfmadd` instruction), one without that uses [`Separate`] (a product, then a sum: what the baseline
//! build computes). The caller picks with [`avx2_fma`]. The two differ only in rounding (the fused form is
//! the more accurate, by at most one unit in the last place per operation); the VEX encoding of the AVX
//! build also drops the register copies that the two-operand SSE2 forms need.

/// `a·b + c`, fused or not.
pub trait MulAdd: Copy {
    /// `a·b + c`.
    fn mul_add(a: f64, b: f64, c: f64) -> f64;
}

/// `a·b + c` as a product then a sum (two roundings): the form of the baseline build.
#[derive(Debug, Clone, Copy, Default)]
pub struct Separate;

/// `a·b + c` with one rounding ([`f64::mul_add`]); fast only inside a function built with FMA (elsewhere a
/// library call).
#[derive(Debug, Clone, Copy, Default)]
pub struct Fused;

impl MulAdd for Separate {
    #[inline(always)]
    fn mul_add(a: f64, b: f64, c: f64) -> f64 {
        a * b + c
    }
}

impl MulAdd for Fused {
    #[inline(always)]
    fn mul_add(a: f64, b: f64, c: f64) -> f64 {
        a.mul_add(b, c)
    }
}

/// Whether this CPU has AVX2 and FMA (checked once, then a cached flag); `false` off x86-64.
#[inline]
pub fn avx2_fma() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fused_and_separate_agree_to_rounding_and_fused_rounds_once() {
        let (a, b, c) = (1.0 + f64::EPSILON, 1.0 - f64::EPSILON, -1.0);
        // a·b = 1 − ε², lost by the separate product, kept by the fused one.
        assert_eq!(Separate::mul_add(a, b, c), 0.0);
        assert_eq!(Fused::mul_add(a, b, c), -f64::EPSILON * f64::EPSILON);
        for (a, b, c) in [(3.5, -2.25, 7.0), (1e-3, 1e3, 0.5), (0.1, 0.2, 0.3)] {
            let (s, f) = (Separate::mul_add(a, b, c), Fused::mul_add(a, b, c));
            assert!((s - f).abs() <= 2.0 * f64::EPSILON * (a * b).abs().max(c.abs()), "{s} {f}");
        }
    }
}

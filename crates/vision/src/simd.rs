//! The run-time choice between a portable loop compiled for AVX2 and as built (SSE2 on x86-64).

/// `$generic($args)`, with `$generic` (an `#[inline(always)]` portable loop) compiled for AVX2 when the CPU has
/// it: `avx2_or_generic!(f(a: A, b: B) -> R)` calls `f(a, b)` on the locals `a` and `b`. The vectorizer widens
/// the same loop to 256-bit lanes; the result is the same either way (integer arithmetic, or the same float
/// operations in the same order). The CPU's flag is the one home's, [`geometry::simd::avx2_fma`] (AVX2 and
/// FMA; a CPU with AVX2 alone takes the portable build).
#[cfg(target_arch = "x86_64")]
macro_rules! avx2_or_generic {
    ($generic:ident($($arg:ident: $ty:ty),* $(,)?) -> $ret:ty) => {{
        #[target_feature(enable = "avx2")]
        fn avx2($($arg: $ty),*) -> $ret {
            $generic($($arg),*)
        }
        if geometry::simd::avx2_fma() {
            // SAFETY: the CPU supports AVX2 (`avx2_fma` checked it just above).
            unsafe { avx2($($arg),*) }
        } else {
            $generic($($arg),*)
        }
    }};
}

/// `$generic($args)` (no AVX2 on this architecture).
#[cfg(not(target_arch = "x86_64"))]
macro_rules! avx2_or_generic {
    ($generic:ident($($arg:ident: $ty:ty),* $(,)?) -> $ret:ty) => {
        $generic($($arg),*)
    };
}

pub(crate) use avx2_or_generic;

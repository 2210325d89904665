//! Run-time SIMD dispatch for element-wise loops (the `simd!` macro): the binaries are built
//! for any x86-64, and only these functions are compiled for the wider instruction sets.

/// A function over slices compiled for the widest SIMD this CPU has, picked at run time:
/// AVX-512F with FMA, else AVX2 with FMA, else the baseline target (which has neither AVX nor FMA: `mul_add`
/// would be a library call there). No fast-math: every variant gives the same result. The body
/// must be plain Rust the compiler can vectorise; it returns nothing.
#[macro_export]
macro_rules! simd {
    ($(#[$m:meta])* fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $body:block) => {
        $(#[$m])*
        fn $name($($arg: $ty),*) {
            #[inline(always)]
            fn body($($arg: $ty),*) $body
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f,fma")]
                unsafe fn avx512($($arg: $ty),*) {
                    body($($arg),*)
                }
                #[target_feature(enable = "avx2,fma")]
                unsafe fn avx2($($arg: $ty),*) {
                    body($($arg),*)
                }
                if is_x86_feature_detected!("avx512f") && is_x86_feature_detected!("fma") {
                    // SAFETY: the features were just detected.
                    return unsafe { avx512($($arg),*) };
                }
                if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
                    // SAFETY: the features were just detected.
                    return unsafe { avx2($($arg),*) };
                }
            }
            body($($arg),*)
        }
    };
}

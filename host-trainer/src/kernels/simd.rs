//! Wide-vector builds of the element-wise loops, chosen at run time.
//!
//! The trainer is compiled for the baseline x86-64 target, so a plain loop over `f32`s compiles
//! to 128-bit SSE2 instructions, while the matrix products (`gemm`) detect AVX-512 at run time
//! and use 512-bit registers. The element-wise passes between the products (bias and
//! activation, their backward passes, Adam, the soft target updates) then run at a quarter of
//! the width the machine has. [`crate::wide_fn!`] compiles a function body twice, once for the
//! baseline and once with AVX-512F, AVX2 and FMA enabled, and calls the wide one where the CPU
//! has those features (checked once per process).
//!
//! Both builds compute the same IEEE operations in the same order: Rust never contracts
//! `a * b + c` into a fused multiply-add and never reassociates a sum, so enabling the features
//! changes the instruction width, not the results (tested bit for bit in
//! `wide_and_baseline_builds_agree_bit_for_bit`).

use std::sync::OnceLock;

/// Whether this CPU runs the wide builds (AVX-512F, AVX2 and FMA), detected once.
pub fn wide() -> bool {
    static WIDE: OnceLock<bool> = OnceLock::new();
    *WIDE.get_or_init(|| {
        #[cfg(target_arch = "x86_64")]
        {
            std::is_x86_feature_detected!("avx512f")
                && std::is_x86_feature_detected!("avx2")
                && std::is_x86_feature_detected!("fma")
                && std::env::var_os("HOST_TRAINER_NO_WIDE").is_none()
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            false
        }
    })
}

/// Defines `fn name(args) -> ret { body }` whose body is compiled for the baseline target and
/// again with AVX-512F, AVX2 and FMA, the wide build running where [`wide`] says so.
/// Arguments are plain `name: Type` pairs; the function may not be generic.
#[macro_export]
macro_rules! wide_fn {
    (
        $(#[$meta:meta])*
        $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)? $body:block
    ) => {
        $(#[$meta])*
        $vis fn $name($($arg: $ty),*) $(-> $ret)? {
            #[inline(always)]
            fn body($($arg: $ty),*) $(-> $ret)? $body
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f,avx2,fma")]
                unsafe fn wide_body($($arg: $ty),*) $(-> $ret)? {
                    body($($arg),*)
                }
                if $crate::kernels::simd::wide() {
                    // SAFETY: `wide()` checked at run time that this CPU has every feature
                    // `wide_body` is compiled for.
                    return unsafe { wide_body($($arg),*) };
                }
            }
            body($($arg),*)
        }
    };
}

/// 1 when `v` is infinite or NaN, else 0: its exponent bits are all ones. An integer test
/// that loops can OR together and vectorise, where `f32::is_finite` in an early-exit loop
/// does not.
#[inline(always)]
pub fn non_finite_bit(v: f32) -> u32 {
    const EXPONENT: u32 = 0x7f80_0000;
    u32::from(v.to_bits() & EXPONENT == EXPONENT)
}

crate::wide_fn! {
    /// Whether every value is finite (neither infinite nor NaN). It reads every value instead
    /// of stopping at the first bad one, so that the test vectorises: weights are almost
    /// always finite, and an early-exit loop checked one value per cycle (0.49 ms per MASAC
    /// gradient step for the six critics, serial between two parallel phases).
    pub fn all_finite(values: &[f32]) -> bool {
        let mut lanes = [0u32; 16];
        let chunks = values.chunks_exact(16);
        let tail = chunks.remainder();
        for chunk in chunks {
            for (lane, &v) in lanes.iter_mut().zip(chunk) {
                *lane |= non_finite_bit(v);
            }
        }
        for (lane, &v) in lanes.iter_mut().zip(tail) {
            *lane |= non_finite_bit(v);
        }
        lanes.iter().all(|&l| l == 0)
    }
}

/// Starts loading the cache lines of `values` (a hint; reads nothing).
#[inline(always)]
pub fn prefetch_slice(values: &[f32]) {
    #[cfg(target_arch = "x86_64")]
    for line in values.chunks(16) {
        // SAFETY: SSE is part of the x86-64 baseline, and a prefetch neither reads nor writes
        // memory (it cannot fault), whatever the address.
        unsafe {
            std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(
                line.as_ptr().cast(),
            )
        };
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = values;
}

#[cfg(test)]
pub(crate) mod tests {
    /// A little of everything the wide builds run: products, sums, square roots, divisions,
    /// selects. Called directly from the test, it is the baseline build.
    #[inline(always)]
    fn mix_body(out: &mut [f32], a: &[f32], b: &[f32]) -> f32 {
        let mut acc = [0.0f32; 16];
        for (k, ((o, &x), &y)) in out.iter_mut().zip(a).zip(b).enumerate() {
            let z = x * y + 0.25 * x;
            let z = if z < 0.0 { 0.01 * z } else { z };
            *o = z.abs().sqrt() / (1.0 + y * y) - 1e-8;
            acc[k % 16] += z * z;
        }
        acc.iter().sum()
    }

    /// [`mix_body`] compiled as `wide_fn!` compiles its wide build.
    ///
    /// # Safety
    /// The CPU must have AVX-512F, AVX2 and FMA.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx2,fma")]
    unsafe fn mix_wide(out: &mut [f32], a: &[f32], b: &[f32]) -> f32 {
        mix_body(out, a, b)
    }

    /// Whether this CPU can run the wide build, whatever `HOST_TRAINER_NO_WIDE` says (the
    /// tests compare the two builds wherever both can run); says SKIPPED where it cannot.
    pub(crate) fn cpu_has_wide_build(test: &str) -> bool {
        #[cfg(target_arch = "x86_64")]
        let has = std::is_x86_feature_detected!("avx512f")
            && std::is_x86_feature_detected!("avx2")
            && std::is_x86_feature_detected!("fma");
        #[cfg(not(target_arch = "x86_64"))]
        let has = false;
        if !has {
            // Written to the stderr handle directly: the harness captures `eprintln!` of a
            // passing test, and a skip must not be silent.
            use std::io::Write as _;
            let _ = writeln!(
                std::io::stderr(),
                "SKIPPED: {test}: this CPU lacks AVX-512F (with AVX2 and FMA), so the hand-written wide \
                 build is not compared with the baseline here"
            );
        }
        has
    }

    /// Every position and kind of non-finite value is found, in the vector body and in the tail.
    #[test]
    fn all_finite_finds_every_non_finite_value() {
        for n in [0usize, 1, 15, 16, 17, 100, 1037] {
            let ok: Vec<f32> = (0..n).map(|i| ((i % 60) as f32 - 30.0) * 1e37).collect();
            assert!(super::all_finite(&ok), "n {n}");
            for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, -f32::NAN] {
                for pos in [0, n / 2, n.saturating_sub(1)]
                    .into_iter()
                    .filter(|&p| p < n)
                {
                    let mut v = ok.clone();
                    v[pos] = bad;
                    assert!(!super::all_finite(&v), "n {n} pos {pos} {bad}");
                }
            }
        }
        assert!(super::all_finite(&[
            f32::MAX,
            f32::MIN,
            f32::MIN_POSITIVE / 2.0,
            -0.0
        ]));
    }

    /// The wide build's results equal the baseline's bit for bit (where this CPU has it; it
    /// says SKIPPED elsewhere).
    #[test]
    fn wide_and_baseline_builds_agree_bit_for_bit() {
        if !cpu_has_wide_build("wide_and_baseline_builds_agree_bit_for_bit") {
            return;
        }
        let n = 1037;
        let a: Vec<f32> = (0..n)
            .map(|i| ((i * 7919) % 1000) as f32 / 37.0 - 13.0)
            .collect();
        let b: Vec<f32> = (0..n)
            .map(|i| ((i * 104_729) % 997) as f32 / 91.0 - 5.0)
            .collect();
        let (mut wide_out, mut base_out) = (vec![0.0f32; n], vec![0.0f32; n]);
        // SAFETY: `cpu_has_wide_build` checked the features `mix_wide` is compiled for.
        #[cfg(target_arch = "x86_64")]
        let wide_sum = unsafe { mix_wide(&mut wide_out, &a, &b) };
        #[cfg(not(target_arch = "x86_64"))]
        let wide_sum = mix_body(&mut wide_out, &a, &b);
        let base_sum = mix_body(&mut base_out, &a, &b);
        assert_eq!(wide_sum.to_bits(), base_sum.to_bits());
        for (w, b) in wide_out.iter().zip(&base_out) {
            assert_eq!(w.to_bits(), b.to_bits());
        }
    }
}

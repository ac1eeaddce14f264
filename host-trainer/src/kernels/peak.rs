//! The machine's f32 FMA peak, measured (`host-trainer peak`).
//!
//! The FLOP floors of `host-trainer bench` are FLOP counts divided by a peak rate. This measures
//! that rate instead of assuming it: twelve independent chains of fused multiply-adds (enough to
//! cover the FMA latency on two ports) on 256-bit (AVX2) and on 512-bit (AVX-512F) vectors, on one
//! thread and on several at once. The result is an upper bound for any f32 kernel on the machine;
//! matrix kernels also load and store, so they reach a fraction of it.

use std::time::Instant;

/// Independent FMA chains per thread.
const CHAINS: usize = 12;

/// One measured rate.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct PeakRate {
    /// Vector width in bits (256 or 512).
    pub bits: u32,
    /// Threads running the loop at once.
    pub threads: usize,
    /// Total GFLOP/s over all threads (an FMA counts as 2 FLOPs per lane).
    pub gflops: f64,
}

/// Which vector widths this CPU can run.
pub fn available_widths() -> Vec<u32> {
    let mut w = Vec::new();
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            w.push(256);
        }
        if std::arch::is_x86_feature_detected!("avx512f") {
            w.push(512);
        }
    }
    w
}

/// Runs `iters` iterations of the FMA chains at width `bits` on `threads` threads at once;
/// `None` if the CPU lacks that width.
pub fn measure(bits: u32, threads: usize, iters: u64) -> Option<PeakRate> {
    if !available_widths().contains(&bits) || threads == 0 {
        return None;
    }
    let lanes = (bits / 32) as f64;
    let start = Instant::now();
    std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads)
            .map(|_| s.spawn(move || std::hint::black_box(run(bits, iters))))
            .collect();
        for h in handles {
            h.join().expect("the FMA loop does not panic");
        }
    });
    let secs = start.elapsed().as_secs_f64();
    let flops = threads as f64 * iters as f64 * CHAINS as f64 * lanes * 2.0;
    Some(PeakRate {
        bits,
        threads,
        gflops: flops / secs / 1e9,
    })
}

fn run(bits: u32, iters: u64) -> f32 {
    #[cfg(target_arch = "x86_64")]
    {
        // SAFETY: `measure` calls this only for a width that `available_widths` detected.
        unsafe {
            match bits {
                512 => x86::chains_512(iters),
                _ => x86::chains_256(iters),
            }
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = (bits, iters);
        0.0
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::CHAINS;
    use std::arch::x86_64::*;

    /// # Safety
    /// The CPU must support AVX2 and FMA.
    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn chains_256(iters: u64) -> f32 {
        let (b, c) = (_mm256_set1_ps(0.999_999), _mm256_set1_ps(1e-7));
        let mut a = [_mm256_set1_ps(1.0); CHAINS];
        for _ in 0..iters {
            for x in a.iter_mut() {
                *x = _mm256_fmadd_ps(*x, b, c);
            }
        }
        let mut out = [0.0f32; 8];
        let mut sum = 0.0;
        for x in a {
            _mm256_storeu_ps(out.as_mut_ptr(), x);
            sum += out.iter().sum::<f32>();
        }
        sum
    }

    /// # Safety
    /// The CPU must support AVX-512F.
    #[target_feature(enable = "avx512f")]
    pub unsafe fn chains_512(iters: u64) -> f32 {
        let (b, c) = (_mm512_set1_ps(0.999_999), _mm512_set1_ps(1e-7));
        let mut a = [_mm512_set1_ps(1.0); CHAINS];
        for _ in 0..iters {
            for x in a.iter_mut() {
                *x = _mm512_fmadd_ps(*x, b, c);
            }
        }
        a.iter().map(|&x| _mm512_reduce_add_ps(x)).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_measured_rate_is_positive_and_a_missing_width_is_none() {
        for bits in available_widths() {
            let r = measure(bits, 1, 10_000).expect("detected width");
            assert!(r.gflops > 0.0 && r.gflops.is_finite());
        }
        assert!(measure(1024, 1, 10).is_none());
        assert!(measure(256, 0, 10).is_none());
    }
}

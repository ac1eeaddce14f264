//! A `no_std` standard-normal sampler driven by any caller-supplied `rand_core` generator.
//!
//! Box–Muller in f32 with `libm`, one variate per call (the sine partner is discarded so that the
//! sampler holds no state: the caller's generator is the only random stream, as the house rules
//! require). Uniforms use the top 24 bits of a `u32`, which is all an f32 mantissa can hold.

use rand_core::RngCore;

/// 2^-24: spacing of the 24-bit uniforms.
const UNIT: f32 = 1.0 / 16_777_216.0;

/// Draws one sample of N(0, 1).
///
/// `u1` lies in (0, 1] so the logarithm is finite; the largest magnitude produced is
/// `sqrt(-2 ln 2^-24) ≈ 5.77`, i.e. the tails beyond 5.77σ (probability ≈ 8e-9) are cut.
pub fn standard_normal<R: RngCore + ?Sized>(rng: &mut R) -> f32 {
    let u1 = ((rng.next_u32() >> 8) + 1) as f32 * UNIT;
    let u2 = (rng.next_u32() >> 8) as f32 * UNIT;
    let radius = libm::sqrtf(-2.0 * libm::logf(u1));
    radius * libm::cosf(core::f32::consts::TAU * u2)
}

/// Fills `out` with independent N(0, 1) samples.
pub fn fill_standard_normal<R: RngCore + ?Sized>(rng: &mut R, out: &mut [f32]) {
    for x in out {
        *x = standard_normal(rng);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// SplitMix64, written out here so the test does not depend on the sampler's generator.
    struct SplitMix(u64);
    impl RngCore for SplitMix {
        fn next_u32(&mut self) -> u32 {
            (self.next_u64() >> 32) as u32
        }
        fn next_u64(&mut self) -> u64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        }
        fn fill_bytes(&mut self, dst: &mut [u8]) {
            for chunk in dst.chunks_mut(8) {
                let v = self.next_u64().to_le_bytes();
                chunk.copy_from_slice(&v[..chunk.len()]);
            }
        }
    }

    #[test]
    fn moments_match_standard_normal() {
        // n = 200k: the standard error of the mean is 1/sqrt(n) ≈ 0.0022, of the variance
        // sqrt(2/n) ≈ 0.0032; the bounds below are ~5 standard errors.
        let n = 200_000;
        let mut rng = SplitMix(42);
        let (mut s1, mut s2, mut s3, mut s4) = (0f64, 0f64, 0f64, 0f64);
        let mut within_one_sigma = 0usize;
        for _ in 0..n {
            let x = standard_normal(&mut rng) as f64;
            assert!(x.is_finite());
            s1 += x;
            s2 += x * x;
            s3 += x * x * x;
            s4 += x * x * x * x;
            if x.abs() < 1.0 {
                within_one_sigma += 1;
            }
        }
        let nf = n as f64;
        let mean = s1 / nf;
        let var = s2 / nf - mean * mean;
        let skew = s3 / nf;
        let kurt = s4 / nf;
        assert!(mean.abs() < 0.011, "mean {mean}");
        assert!((var - 1.0).abs() < 0.016, "variance {var}");
        // E[x^3] = 0 (se ≈ sqrt(15/n) ≈ 0.0087), E[x^4] = 3 (se ≈ sqrt(96/n) ≈ 0.022).
        assert!(skew.abs() < 0.045, "third moment {skew}");
        assert!((kurt - 3.0).abs() < 0.11, "fourth moment {kurt}");
        // P(|x| < 1) = 0.682689 (se ≈ 0.001).
        let p1 = within_one_sigma as f64 / nf;
        assert!((p1 - 0.682_689).abs() < 0.005, "P(|x|<1) = {p1}");
    }

    #[test]
    fn same_seed_same_stream() {
        let mut a = SplitMix(7);
        let mut b = SplitMix(7);
        let mut xa = [0f32; 16];
        let mut xb = [0f32; 16];
        fill_standard_normal(&mut a, &mut xa);
        fill_standard_normal(&mut b, &mut xb);
        assert_eq!(xa.map(f32::to_bits), xb.map(f32::to_bits));
    }
}

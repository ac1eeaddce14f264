//! The trainer's random streams: one seeded generator per purpose, derived from the run seed.
//!
//! House rule: no global RNG. Every consumer receives its generator explicitly, and each purpose
//! (exploration noise, replay sampling, learner noise, model sampling) has its own stream so that
//! changing how often one of them is drawn from cannot shift the others. The environment's
//! randomness comes from `firmware_sim::world::episode_rng(seed, episode)`, one stream per episode.

use rand_core::{RngCore, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

/// The generator used for every stream.
pub type Rng = Xoshiro256PlusPlus;

/// What a stream is used for; the discriminant enters the seed derivation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stream {
    /// Behaviour-policy noise and the run's first uniform action.
    Exploration = 1,
    /// Row indices of replay batches.
    Replay = 2,
    /// Reparameterisation noise inside gradient steps (target actors, actor loss, α loss).
    Learner = 3,
    /// World-model sampling (MAMBPO): start rows, member choice, Gaussian samples.
    Model = 4,
    /// Noise recorded in exported trajectories.
    Export = 5,
    /// Network initialisation.
    Init = 6,
}

/// SplitMix64 finaliser: a bijective mixer, so distinct (seed, stream) pairs give distinct seeds.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The generator of `stream` for the run seeded with `seed`.
pub fn stream_rng(seed: u64, stream: Stream) -> Rng {
    Rng::seed_from_u64(mix(seed) ^ mix(0xA5A5_0000 + stream as u64))
}

/// A uniform draw in `[0, 1)` with 53 random bits.
#[inline]
pub fn unit_f64<R: RngCore + ?Sized>(rng: &mut R) -> f64 {
    (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// A uniform draw in `[-1, 1)`, as f32 (the first action of a run).
#[inline]
pub fn uniform_pm1<R: RngCore + ?Sized>(rng: &mut R) -> f32 {
    (2.0 * unit_f64(rng) - 1.0) as f32
}

/// A uniform index in `0..n` (`n > 0`) by the multiply-high method; its bias is below
/// `n / 2^64`, far below anything measurable for buffers of at most 10^6 rows.
#[inline]
pub fn index<R: RngCore + ?Sized>(rng: &mut R, n: usize) -> usize {
    ((rng.next_u64() as u128 * n as u128) >> 64) as usize
}

/// One standard-normal sample by Box–Muller in f64, rounded to f32 (the networks' precision).
/// `u1` is in `(0, 1]` so the logarithm is finite.
#[inline]
pub fn standard_normal<R: RngCore + ?Sized>(rng: &mut R) -> f32 {
    let u1 = 1.0 - unit_f64(rng);
    let u2 = unit_f64(rng);
    ((-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()) as f32
}

/// Fills `out` with independent standard-normal samples.
pub fn fill_normal<R: RngCore + ?Sized>(rng: &mut R, out: &mut [f32]) {
    for x in out {
        *x = standard_normal(rng);
    }
}

/// Fills `out` with independent standard normals by Box–Muller, using both values of each
/// pair (`r·cos θ` and `r·sin θ` are independent), so half the logarithms and square roots of
/// [`fill_normal`]. A different sequence from [`fill_normal`] for the same generator: the
/// trainer's exploration noise and blob export keep [`fill_normal`], which matches
/// `policy_core::normal`; the learner's and the rollouts' noise use this.
pub fn fill_normal_pairs<R: RngCore + ?Sized>(rng: &mut R, out: &mut [f32]) {
    for pair in out.chunks_mut(2) {
        let u1 = 1.0 - unit_f64(rng);
        let u2 = unit_f64(rng);
        let r = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (std::f64::consts::TAU * u2).sin_cos();
        pair[0] = (r * c) as f32;
        if let Some(second) = pair.get_mut(1) {
            *second = (r * s) as f32;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_differ_and_repeat() {
        let mut a = stream_rng(7, Stream::Replay);
        let mut b = stream_rng(7, Stream::Replay);
        let mut c = stream_rng(7, Stream::Exploration);
        let mut d = stream_rng(8, Stream::Replay);
        let (x, y, z, w) = (a.next_u64(), b.next_u64(), c.next_u64(), d.next_u64());
        assert_eq!(x, y);
        assert_ne!(x, z);
        assert_ne!(x, w);
    }

    #[test]
    fn normal_moments() {
        // n = 100k: standard error of the mean 0.0032, of the variance 0.0045; bounds ~5 SE.
        let mut rng = stream_rng(1, Stream::Learner);
        let n = 100_000;
        let xs: Vec<f64> = (0..n).map(|_| standard_normal(&mut rng) as f64).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(mean.abs() < 0.016, "mean {mean}");
        assert!((var - 1.0).abs() < 0.023, "var {var}");
    }

    /// The paired samples: moments, no correlation within a pair (ρ has SE 1/√n = 0.0045), and
    /// the first value of each pair equal to [`standard_normal`] on the same draws.
    #[test]
    fn paired_normals_have_standard_moments_and_independent_halves() {
        let n = 100_000;
        let mut xs = vec![0.0f32; 2 * n];
        fill_normal_pairs(&mut stream_rng(2, Stream::Learner), &mut xs);
        let v: Vec<f64> = xs.iter().map(|&x| f64::from(x)).collect();
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / v.len() as f64;
        assert!(mean.abs() < 0.012, "mean {mean}");
        assert!((var - 1.0).abs() < 0.016, "var {var}");
        let rho = v.chunks(2).map(|p| p[0] * p[1]).sum::<f64>() / n as f64;
        assert!(rho.abs() < 0.023, "correlation within pairs {rho}");
        let mut single = stream_rng(2, Stream::Learner);
        for pair in xs.chunks(2).take(100) {
            assert_eq!(pair[0], standard_normal(&mut single));
        }
        // An odd length fills its last value from a pair's first half.
        let mut odd = [0.0f32; 3];
        fill_normal_pairs(&mut stream_rng(2, Stream::Learner), &mut odd);
        assert_eq!(odd, [xs[0], xs[1], xs[2]]);
    }

    #[test]
    fn index_in_range_and_covers() {
        let mut rng = stream_rng(3, Stream::Replay);
        let mut seen = [0usize; 7];
        for _ in 0..7000 {
            seen[index(&mut rng, 7)] += 1;
        }
        // Each bucket expects 1000 with SD ≈ 30.
        assert!(seen.iter().all(|&c| (850..1150).contains(&c)), "{seen:?}");
    }
}

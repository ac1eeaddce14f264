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

/// SplitMix64 finaliser: a bijective mixer, so distinct (seed, stream) pairs give distinct seeds
/// (and every derived seed of the trainer is spread over the whole 64-bit range). The world's
/// evaluation seeding uses the same function; there is one copy, in firmware-sim.
pub use firmware_sim::world::episode::splitmix64;

/// The generator of `stream` for the run seeded with `seed`.
pub fn stream_rng(seed: u64, stream: Stream) -> Rng {
    Rng::seed_from_u64(splitmix64(seed) ^ splitmix64(0xA5A5_0000 + stream as u64))
}

/// Where a learner's random draws come from: a seeded stream ([`Rng`], what `train` uses), or
/// values recorded from another implementation ([`crate::lab::conformance::RecordedDraws`], which
/// replays the authors' own draws through the same code).
pub trait Draws {
    /// A uniform index in `0..n` (`n > 0`).
    fn index(&mut self, n: usize) -> usize;
    /// Fills `out` with independent standard normals.
    fn normals(&mut self, out: &mut [f32]);
}

impl Draws for Rng {
    fn index(&mut self, n: usize) -> usize {
        index(self, n)
    }

    fn normals(&mut self, out: &mut [f32]) {
        fill_normal_pairs(self, out);
    }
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
///
/// The uniforms of up to [`PAIR_BLOCK`] pairs are drawn first, in the same order as one pair at
/// a time (`u1`, then `u2`), and the transform then runs over the block with branch-free f64
/// `ln` and `sin`/`cos` (`box_muller`), so that it vectorises: glibc's scalar calls took
/// about 46 ns per pair, 7 ms for the ~300,000 normals of one MAMBPO rollout.
pub fn fill_normal_pairs<R: RngCore + ?Sized>(rng: &mut R, out: &mut [f32]) {
    let mut u1 = [0.0f64; PAIR_BLOCK];
    let mut u2 = [0.0f64; PAIR_BLOCK];
    let mut first = [0.0f32; PAIR_BLOCK];
    let mut second = [0.0f32; PAIR_BLOCK];
    for block in out.chunks_mut(2 * PAIR_BLOCK) {
        let pairs = block.len().div_ceil(2);
        for (a, b) in u1[..pairs].iter_mut().zip(&mut u2[..pairs]) {
            *a = 1.0 - unit_f64(rng);
            *b = unit_f64(rng);
        }
        box_muller(
            &u1[..pairs],
            &u2[..pairs],
            &mut first[..pairs],
            &mut second[..pairs],
        );
        for (p, pair) in block.chunks_mut(2).enumerate() {
            pair[0] = first[p];
            if let Some(s) = pair.get_mut(1) {
                *s = second[p];
            }
        }
    }
}

/// Pairs transformed per block of [`fill_normal_pairs`].
pub const PAIR_BLOCK: usize = 64;

crate::wide_fn! {
    /// Box–Muller on equal-length slices: `first = r·cos 2πu₂`, `second = r·sin 2πu₂`,
    /// `r = √(−2 ln u₁)`, for `u₁ ∈ (0, 1]`, `u₂ ∈ [0, 1)`.
    fn box_muller(u1: &[f64], u2: &[f64], first: &mut [f32], second: &mut [f32]) {
        let n = first.len();
        let (u1, u2, second) = (&u1[..n], &u2[..n], &mut second[..n]);
        for p in 0..n {
            let r = (-2.0 * ln_unit(u1[p])).sqrt();
            let (s, c) = sin_cos_turns(u2[p]);
            first[p] = (r * c) as f32;
            second[p] = (r * s) as f32;
        }
    }
}

/// `ln x` for a normal, positive, finite `x`, branch-free: `x = 2^e·m` with `m ∈ [√½, √2)`,
/// `ln m = 2 atanh f = 2(f + f³/3 + f⁵/5 + …)` with `f = (m − 1)/(m + 1)`, `|f| ≤ 0.1716`.
/// Eleven terms leave a truncation error below 1e-18 relative; the result is within a few
/// f64 ulps of the correctly rounded logarithm (tested against `f64::ln`).
#[inline(always)]
fn ln_unit(x: f64) -> f64 {
    const LN2_HI: f64 = 6.931_471_803_691_238e-1;
    const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;
    // 1/(2k + 1) for k = 0..=10.
    const ODD_RECIPROCALS: [f64; 11] = [
        1.0,
        1.0 / 3.0,
        1.0 / 5.0,
        1.0 / 7.0,
        1.0 / 9.0,
        1.0 / 11.0,
        1.0 / 13.0,
        1.0 / 15.0,
        1.0 / 17.0,
        1.0 / 19.0,
        1.0 / 21.0,
    ];
    let bits = x.to_bits();
    // The biased exponent as an f64, exactly, without an integer conversion (which would not
    // vectorise without AVX-512DQ): 2^52 + e as bits, minus 2^52.
    const TWO_52: f64 = 4_503_599_627_370_496.0;
    let biased = f64::from_bits(TWO_52.to_bits() | (bits >> 52)) - TWO_52;
    let m = f64::from_bits((bits & 0x000f_ffff_ffff_ffff) | 1f64.to_bits());
    let big = m > std::f64::consts::SQRT_2;
    let m = if big { 0.5 * m } else { m };
    let e = biased - 1023.0 + if big { 1.0 } else { 0.0 };
    let f = (m - 1.0) / (m + 1.0);
    let f2 = f * f;
    let mut series = ODD_RECIPROCALS[10];
    for &c in ODD_RECIPROCALS[..10].iter().rev() {
        series = series * f2 + c;
    }
    e * LN2_HI + (2.0 * f * series + e * LN2_LO)
}

/// `(sin 2πt, cos 2πt)` for `t ∈ [0, 1)`, branch-free: `t` is reduced by the nearest quarter
/// turn `q/4` (exactly: `t` is a multiple of 2⁻⁵³), the rest `y = 2π(t − q/4) ∈ [−π/4, π/4]`
/// goes through the Taylor series of sin (to y¹⁷) and cos (to y¹⁶), truncation below 1e-17,
/// and the quarter turns rotate the pair.
#[inline(always)]
fn sin_cos_turns(t: f64) -> (f64, f64) {
    // Adding and subtracting 1.5·2^52 rounds to the nearest integer (ties to even).
    const ROUND: f64 = 6_755_399_441_055_744.0;
    let q = (4.0 * t + ROUND) - ROUND;
    let y = std::f64::consts::TAU * (t - 0.25 * q);
    let y2 = y * y;
    // sin y = y·Σ (−1)^k y^{2k}/(2k+1)!, cos y = Σ (−1)^k y^{2k}/(2k)!, both to k = 8.
    const SIN: [f64; 9] = [
        1.0,
        -1.0 / 6.0,
        1.0 / 120.0,
        -1.0 / 5_040.0,
        1.0 / 362_880.0,
        -1.0 / 39_916_800.0,
        1.0 / 6_227_020_800.0,
        -1.0 / 1_307_674_368_000.0,
        1.0 / 355_687_428_096_000.0,
    ];
    const COS: [f64; 9] = [
        1.0,
        -1.0 / 2.0,
        1.0 / 24.0,
        -1.0 / 720.0,
        1.0 / 40_320.0,
        -1.0 / 3_628_800.0,
        1.0 / 479_001_600.0,
        -1.0 / 87_178_291_200.0,
        1.0 / 20_922_789_888_000.0,
    ];
    let (mut sp, mut cp) = (SIN[8], COS[8]);
    for k in (0..8).rev() {
        sp = sp * y2 + SIN[k];
        cp = cp * y2 + COS[k];
    }
    let (sy, cy) = (y * sp, cp);
    // q ∈ {0, 1, 2, 3, 4}; 4 is a whole turn.
    let odd = q == 1.0 || q == 3.0;
    let (s, c) = if odd { (cy, sy) } else { (sy, cy) };
    let s = if q == 2.0 || q == 3.0 { -s } else { s };
    let c = if q == 1.0 || q == 2.0 { -c } else { c };
    (s, c)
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
        // Each pair is the scalar Box–Muller of the next two uniforms (glibc's ln, sin, cos),
        // to within one f32 rounding step, and almost always exactly.
        let mut single = stream_rng(2, Stream::Learner);
        let mut exact = 0;
        for pair in xs.chunks(2) {
            let u1 = 1.0 - unit_f64(&mut single);
            let u2 = unit_f64(&mut single);
            let r = (-2.0 * u1.ln()).sqrt();
            let (s, c) = (std::f64::consts::TAU * u2).sin_cos();
            for (got, want) in pair.iter().zip([r * c, r * s]) {
                let step = f64::from(f32::EPSILON) * want.abs().max(1e-30);
                assert!(
                    (f64::from(*got) - want).abs() <= step,
                    "{got} against {want}"
                );
                exact += usize::from(*got == want as f32);
            }
        }
        assert!(
            exact >= 2 * n - 20,
            "{} of {} values differ",
            2 * n - exact,
            2 * n
        );
        // An odd length fills its last value from a pair's first half.
        let mut odd = [0.0f32; 3];
        fill_normal_pairs(&mut stream_rng(2, Stream::Learner), &mut odd);
        assert_eq!(odd, [xs[0], xs[1], xs[2]]);
    }

    /// The branch-free logarithm and sine/cosine agree with the standard library's to a few
    /// f64 ulps over their whole input ranges, ends included.
    #[test]
    fn box_muller_functions_match_the_standard_library() {
        let mut rng = stream_rng(9, Stream::Model);
        let unit = (0..200_000).map(|_| unit_f64(&mut rng));
        let ends = [
            0.0,
            1e-300,
            2f64.powi(-53),
            0.125,
            0.25,
            0.375,
            0.5,
            0.75,
            1.0 - 1e-16,
        ];
        for t in unit.chain(ends) {
            let x = 1.0 - t;
            let ln = ln_unit(x);
            assert!(
                (ln - x.ln()).abs() <= 4.0 * f64::EPSILON * x.ln().abs().max(1e-300),
                "ln {x}"
            );
            if t < 1.0 {
                let (s, c) = sin_cos_turns(t);
                let (ws, wc) = (std::f64::consts::TAU * t).sin_cos();
                // The reference rounds 2πt first (an absolute error up to 4.4e-16 in the angle).
                assert!(
                    (s - ws).abs() <= 1e-15 && (c - wc).abs() <= 1e-15,
                    "sin/cos {t}"
                );
            }
        }
        assert_eq!(ln_unit(1.0), 0.0);
        assert_eq!(sin_cos_turns(0.0), (0.0, 1.0));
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

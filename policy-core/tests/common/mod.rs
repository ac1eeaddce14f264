//! Helpers shared by the integration tests: seeded weights, a plain f64 reference forward pass
//! written straight from SPEC §5, and blob construction.
#![allow(dead_code)]

use policy_core::blob::{self, Algorithm, BlobMeta, GoldenRef, LayerSizes, Scenario};
use rand_core::{RngCore, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

pub fn rng(seed: u64) -> Xoshiro256PlusPlus {
    Xoshiro256PlusPlus::seed_from_u64(seed)
}

/// Uniform in [lo, hi).
pub fn uniform(rng: &mut impl RngCore, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * ((rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64)
}

/// Flat weights in blob order with PyTorch's default init U(±1/√fan_in) (SPEC §5).
pub fn pytorch_init(sizes: (usize, usize, usize, usize), seed: u64) -> Vec<f32> {
    let (obs, h1, h2, act) = sizes;
    let mut r = rng(seed);
    let mut out = Vec::new();
    let mut layer = |out: &mut Vec<f32>, fan_in: usize, n_out: usize| {
        let bound = 1.0 / (fan_in as f64).sqrt();
        for _ in 0..n_out * fan_in + n_out {
            out.push(uniform(&mut r, -bound, bound) as f32);
        }
    };
    layer(&mut out, obs, h1);
    layer(&mut out, h1, h2);
    layer(&mut out, h2, act);
    layer(&mut out, h2, act);
    out
}

/// Reference forward in f64 straight from the blob order: returns (mean, raw log-std).
pub fn reference_heads(
    flat: &[f32],
    sizes: (usize, usize, usize, usize),
    obs: &[f32],
) -> (Vec<f64>, Vec<f64>) {
    let (n_obs, h1, h2, act) = sizes;
    let w: Vec<f64> = flat.iter().map(|&v| v as f64).collect();
    let mut at = 0;
    let mut take = |n: usize| {
        let s = w[at..at + n].to_vec();
        at += n;
        s
    };
    let dense = |wt: &[f64], b: &[f64], x: &[f64], n_out: usize, relu: bool| -> Vec<f64> {
        (0..n_out)
            .map(|j| {
                let mut s = b[j];
                for (i, xi) in x.iter().enumerate() {
                    s += wt[j * x.len() + i] * xi;
                }
                if relu {
                    s.max(0.0)
                } else {
                    s
                }
            })
            .collect()
    };
    let (w1, b1) = (take(h1 * n_obs), take(h1));
    let (w2, b2) = (take(h2 * h1), take(h2));
    let (wm, bm) = (take(act * h2), take(act));
    let (wl, bl) = (take(act * h2), take(act));
    let x: Vec<f64> = obs.iter().map(|&v| v as f64).collect();
    let a1 = dense(&w1, &b1, &x, h1, true);
    let a2 = dense(&w2, &b2, &a1, h2, true);
    (
        dense(&wm, &bm, &a2, act, false),
        dense(&wl, &bl, &a2, act, false),
    )
}

/// A random observation with entries in [-1.5, 1.5).
pub fn random_obs<const N: usize>(r: &mut impl RngCore) -> [f32; N] {
    core::array::from_fn(|_| uniform(r, -1.5, 1.5) as f32)
}

pub fn spread_meta(h1: u16, h2: u16) -> BlobMeta {
    BlobMeta {
        scenario: Scenario::SimpleSpread,
        agent_index: 2,
        algorithm: Algorithm::Mambpo,
        sizes: LayerSizes {
            obs: 18,
            h1,
            h2,
            act: 2,
        },
        log_std_min: -20.0,
        log_std_max: 2.0,
        action_scale: 5.0,
        seed: 0x0123_4567_89AB_CDEF,
        episodes_trained: 12_345,
        run_id: *b"run-2026-12-13-a",
        n_robots: 3,
        fingerprint: policy_core::blob::SIMPLE_SPREAD_FINGERPRINT,
    }
}

/// A spread blob with the given hidden sizes, seeded weights and `n_golden` golden pairs whose
/// actions come from the f64 reference forward (the trainer's role).
pub fn spread_blob(h1: u16, h2: u16, seed: u64, n_golden: usize) -> (Vec<u8>, Vec<f32>) {
    let sizes = (18, h1 as usize, h2 as usize, 2);
    let flat = pytorch_init(sizes, seed);
    let mut r = rng(seed ^ 0xABCD);
    let obs: Vec<[f32; 18]> = (0..n_golden).map(|_| random_obs(&mut r)).collect();
    let actions: Vec<[f32; 2]> = obs
        .iter()
        .map(|o| {
            let (mean, _) = reference_heads(&flat, sizes, o);
            [mean[0].tanh() as f32, mean[1].tanh() as f32]
        })
        .collect();
    let golden: Vec<GoldenRef> = obs
        .iter()
        .zip(&actions)
        .map(|(o, a)| GoldenRef { obs: o, action: a })
        .collect();
    let bytes = blob::encode(&spread_meta(h1, h2), &flat, &golden).expect("valid blob");
    (bytes, flat)
}

/// Recomputes the CRC trailer after a deliberate edit, so a test reaches the check behind it.
pub fn fix_crc(bytes: &mut [u8]) {
    let n = bytes.len() - 4;
    let crc = policy_core::crc::crc32(&bytes[..n]);
    bytes[n..].copy_from_slice(&crc.to_le_bytes());
}

//! The zero-copy view's actions, bit for bit: `view` (any address) and `view_aligned` (a
//! 4-aligned blob, the firmware's fast path) against a plain f32 implementation of the view's
//! documented summation order. That implementation is the view as it was before it was
//! scheduled for the Cortex-M4 (rows eight at a time, zero inputs skipped), so these tests pin the
//! view's results to what they were then. The owned `Actor` sums in another order and agrees only
//! to f32 rounding (`blob.rs` tests that).

mod common;

use common::*;
use policy_core::actor::param_count;
use policy_core::blob::{view, view_aligned, Aligned, MAX_GOLDEN};
use policy_core::{BlobError, Policy};
use rand_core::RngCore;

/// `out[j] = b[j] + W[j]·x` in the view's order: input i into accumulator i % 8 (each from +0, in
/// input order), the accumulators added in lane order, then the `x.len() % 8` tail, then the bias.
fn view_order_layer(w: &[f32], b: &[f32], x: &[f32], relu: bool) -> Vec<f32> {
    let n = x.len();
    let chunks = n / 8;
    b.iter()
        .enumerate()
        .map(|(j, &bias)| {
            let row = &w[j * n..(j + 1) * n];
            let mut acc = [0.0f32; 8];
            for c in 0..chunks {
                for k in 0..8 {
                    acc[k] += row[8 * c + k] * x[8 * c + k];
                }
            }
            let mut total = acc.iter().sum::<f32>();
            for i in chunks * 8..n {
                total += row[i] * x[i];
            }
            let v = bias + total;
            if relu {
                v.max(0.0)
            } else {
                v
            }
        })
        .collect()
}

/// Mean and clamped log-std heads from flat blob-order weights, in the view's order.
fn view_order_heads(
    flat: &[f32],
    (n_obs, h1, h2, act): (usize, usize, usize, usize),
    obs: &[f32],
) -> (Vec<f32>, Vec<f32>) {
    let mut at = 0;
    let mut take = |n: usize| {
        at += n;
        &flat[at - n..at]
    };
    let (w1, b1) = (take(h1 * n_obs), take(h1));
    let (w2, b2) = (take(h2 * h1), take(h2));
    let (wm, bm) = (take(act * h2), take(act));
    let (wl, bl) = (take(act * h2), take(act));
    let a1 = view_order_layer(w1, b1, obs, true);
    let a2 = view_order_layer(w2, b2, &a1, true);
    let log_std = view_order_layer(wl, bl, &a2, false)
        .into_iter()
        .map(|v| v.clamp(-20.0, 2.0))
        .collect();
    (view_order_layer(wm, bm, &a2, false), log_std)
}

/// Equal bits, or both NaN (a NaN's payload is not part of what the view promises).
fn same(a: f32, b: f32) -> bool {
    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
}

/// Observations that exercise every branch of the view's kernel: ordinary values, exact zeros
/// (and −0), large magnitudes that drive most hidden units below zero, and non-finite entries.
fn test_observations(r: &mut impl RngCore, count: usize) -> Vec<[f32; 18]> {
    (0..count)
        .map(|k| {
            let mut o: [f32; 18] = random_obs(r);
            match k % 6 {
                1 => o.iter_mut().step_by(3).for_each(|v| *v = 0.0),
                2 => o[(r.next_u32() % 18) as usize] = -0.0,
                3 => o.iter_mut().for_each(|v| *v *= 40.0),
                4 if k % 24 == 4 => o[(r.next_u32() % 18) as usize] = f32::INFINITY,
                5 if k % 30 == 5 => o[(r.next_u32() % 18) as usize] = f32::NAN,
                _ => {}
            }
            o
        })
        .collect()
}

/// Checks `view` on the blob as given, `view` at an odd address, and `view_aligned` on an
/// aligned copy against the reference, for heads and the deterministic action.
fn check_view_bits<const H1: usize, const H2: usize, const N: usize>(seed: u64) {
    let (bytes, flat) = spread_blob(H1 as u16, H2 as u16, seed, MAX_GOLDEN);
    assert_eq!(
        bytes.len(),
        N,
        "N must be the blob's length for these sizes"
    );
    let mut aligned = Box::new(Aligned([0u8; N]));
    aligned.0.copy_from_slice(&bytes);
    let aligned: Box<Aligned<[u8]>> = aligned;
    let mut shifted = vec![0u8; N + 2];
    let start = if (shifted.as_ptr() as usize + 1) % 4 != 0 {
        1
    } else {
        2
    };
    shifted[start..start + N].copy_from_slice(&bytes);
    let odd = &shifted[start..start + N];
    assert_ne!(odd.as_ptr() as usize % 4, 0);
    assert_eq!(odd, &bytes[..]);

    let (plain, _) = view::<18, H1, H2, 2>(&bytes).unwrap();
    let (unaligned, _) = view::<18, H1, H2, 2>(odd).unwrap();
    let (fast, info) = view_aligned::<18, H1, H2, 2>(&aligned).unwrap();
    assert_eq!(info.golden.len(), MAX_GOLDEN);

    let mut r = rng(seed ^ 0x5EED);
    for obs in test_observations(&mut r, 240) {
        let (mean, log_std) = view_order_heads(&flat, (18, H1, H2, 2), &obs);
        for v in [&plain, &unaligned, &fast] {
            let heads = v.heads(&obs);
            let act = v.act(&obs);
            for d in 0..2 {
                assert!(
                    same(heads.mean[d], mean[d]),
                    "sizes {H1}/{H2} obs {obs:?}: mean[{d}] {:e} vs reference {:e}",
                    heads.mean[d],
                    mean[d]
                );
                assert!(same(heads.log_std[d], log_std[d]), "log_std[{d}]");
                assert!(same(v.mean(&obs)[d], mean[d]));
                assert!(same(act[d], libm::tanhf(mean[d])));
            }
        }
    }
}

const fn blob_len(h1: usize, h2: usize) -> usize {
    // The version-2 header is 88 bytes (it was 76 in version 1, which the encoder wrote then).
    88 + 4 * param_count(18, h1, h2, 2) + 4 * MAX_GOLDEN * (18 + 2) + 4
}

#[test]
fn view_is_bit_identical_to_its_summation_order_at_scenario_sizes() {
    check_view_bits::<128, 128, { blob_len(128, 128) }>(11);
    check_view_bits::<128, 128, { blob_len(128, 128) }>(12);
}

/// Odd widths reach the kernel's leftover paths: groups of 2 and single rows (13 = 8 + 2 + 2 + 1
/// outputs), inputs past the last full chunk of 8, and a layer too wide for the zero masks
/// (300 inputs = 37 chunks > 32), which tests the inputs themselves.
#[test]
fn view_is_bit_identical_to_its_summation_order_at_odd_sizes() {
    check_view_bits::<300, 13, { blob_len(300, 13) }>(21);
    check_view_bits::<13, 300, { blob_len(13, 300) }>(22);
    check_view_bits::<5, 3, { blob_len(5, 3) }>(23);
}

#[test]
fn view_aligned_validates_like_view() {
    const N: usize = blob_len(8, 6);
    let (bytes, _) = spread_blob(8, 6, 3, MAX_GOLDEN);
    let mut blob = Box::new(Aligned([0u8; N]));
    blob.0.copy_from_slice(&bytes);
    let at = 88 + 4 * 17; // a weight byte: past the 88-byte version-2 header
    blob.0[at] ^= 0x10;
    let aligned = view_aligned::<18, 8, 6, 2>(&*blob).map(|_| ());
    let plain = view::<18, 8, 6, 2>(&blob.0).map(|_| ());
    assert!(matches!(aligned, Err(BlobError::CrcMismatch { .. })));
    assert_eq!(aligned, plain);
    blob.0[at] ^= 0x10;
    assert!(matches!(
        view_aligned::<18, 8, 7, 2>(&*blob).map(|_| ()),
        Err(BlobError::SizeMismatch { field: "h2", .. })
    ));
    let (v, _) = view_aligned::<18, 8, 6, 2>(&*blob).unwrap();
    assert!(format!("{v:?}").contains("aligned: true"));
}

//! Blob format: round trip, every error variant, fuzz-style mutation, zero-copy view, self-test.
// Indexing by action dimension mirrors the formulas being checked.
#![allow(clippy::needless_range_loop)]

mod common;

use common::*;
use policy_core::blob::{
    self, decode_into, encode, inspect, self_test, view, GoldenPair, GoldenRef, LayerSizes,
    HEADER_LEN, MAX_GOLDEN, SELF_TEST_TOLERANCE,
};
use policy_core::{Actor, BlobError, Policy, SpreadActor};
use rand_core::RngCore;

/// Small hidden sizes keep the fuzz loops fast; the format does not care.
type Small = Actor<18, 8, 6, 2>;

fn small_blob(n_golden: usize) -> Vec<u8> {
    spread_blob(8, 6, 1, n_golden).0
}

fn decode_small(bytes: &[u8]) -> Result<(), BlobError> {
    let mut a = Small::ZERO;
    decode_into(bytes, &mut a).map(|_| ())
}

#[test]
fn layout_offsets_match_format_md() {
    let (bytes, flat) = spread_blob(8, 6, 1, 2);
    // FORMAT.md: 88-byte version-2 header, weights, golden pairs (obs then action), CRC-32
    // trailer. (Pinned the version-1 bytes until the encoder moved to version 2; version 1 is
    // now pinned by tests/blob_v1.rs, which writes its blobs by hand.)
    assert_eq!(
        bytes.len(),
        HEADER_LEN + 4 * flat.len() + 2 * 4 * (18 + 2) + 4
    );
    assert_eq!(&bytes[0..8], b"MAMBPOpb");
    assert_eq!(&bytes[8..10], &[2, 0]); // version 2, u16 LE
    assert_eq!(bytes[10], 0); // scenario simple_spread
    assert_eq!(bytes[11], 2); // agent index
    assert_eq!(bytes[12], 1); // mambpo
    assert_eq!(&bytes[13..16], &[0, 0, 0]); // ReLU, tanh-Gaussian, reserved
    assert_eq!(&bytes[16..24], &[18, 0, 8, 0, 6, 0, 2, 0]);
    assert_eq!(&bytes[24..28], &(-20.0f32).to_le_bytes());
    assert_eq!(&bytes[28..32], &2.0f32.to_le_bytes());
    assert_eq!(&bytes[32..36], &5.0f32.to_le_bytes());
    assert_eq!(&bytes[36..44], &0x0123_4567_89AB_CDEFu64.to_le_bytes());
    assert_eq!(&bytes[44..52], &12_345u64.to_le_bytes());
    assert_eq!(&bytes[52..68], b"run-2026-12-13-a");
    assert_eq!(&bytes[68..70], &3u16.to_le_bytes()); // n_robots
    assert_eq!(&bytes[70..72], &[0, 0]); // reserved
    assert_eq!(
        &bytes[72..80],
        &blob::SIMPLE_SPREAD_FINGERPRINT.to_le_bytes()
    );
    assert_eq!(&bytes[80..84], &(flat.len() as u32).to_le_bytes());
    assert_eq!(&bytes[84..88], &2u32.to_le_bytes());
    assert_eq!(&bytes[88..92], &flat[0].to_le_bytes());
    let n = bytes.len();
    let crc = policy_core::crc::crc32(&bytes[..n - 4]);
    assert_eq!(&bytes[n - 4..], &crc.to_le_bytes());
}

#[test]
fn round_trip_is_bit_identical() {
    let (bytes, flat) = spread_blob(128, 128, 42, MAX_GOLDEN);
    let mut actor = SpreadActor::boxed_zeroed();
    let info = decode_into(&bytes, &mut *actor).unwrap();
    assert_eq!(info.meta, spread_meta(128, 128));
    assert_eq!(inspect(&bytes).unwrap(), info.meta);
    let mut back = vec![0.0f32; SpreadActor::PARAM_COUNT];
    actor.write_flat(&mut back).unwrap();
    assert!(back
        .iter()
        .zip(&flat)
        .all(|(a, b)| a.to_bits() == b.to_bits()));
    assert_eq!(info.golden.len(), MAX_GOLDEN);
    // Re-encoding the decoded values gives the same bytes.
    let golden: Vec<GoldenRef> = info
        .golden
        .iter()
        .map(|g| GoldenRef {
            obs: &g.obs,
            action: &g.action,
        })
        .collect();
    assert_eq!(encode(&info.meta, &back, &golden).unwrap(), bytes);
}

#[test]
fn zero_copy_view_acts_like_the_owned_actor() {
    let (bytes, flat) = spread_blob(128, 128, 7, 3);
    let (view_actor, info) = view::<18, 128, 128, 2>(&bytes).unwrap();
    let mut owned = SpreadActor::boxed_zeroed();
    owned.load_flat(&flat).unwrap();
    let mut r = rng(3);
    for _ in 0..50 {
        let obs: [f32; 18] = random_obs(&mut r);
        let (a, b) = (view_actor.heads(&obs), owned.heads(&obs));
        // Same weights, different summation order: agree to f32 rounding.
        for d in 0..2 {
            assert!((a.mean[d] - b.mean[d]).abs() < 1e-5);
            assert!((a.log_std[d] - b.log_std[d]).abs() < 1e-5);
        }
        let (mean, _) = reference_heads(&flat, (18, 128, 128, 2), &obs);
        for d in 0..2 {
            assert!((view_actor.act(&obs)[d] as f64 - mean[d].tanh()).abs() < 1e-5);
        }
    }
    let report = self_test(&view_actor, &info.golden, SELF_TEST_TOLERANCE).unwrap();
    assert_eq!(report.pairs, 3);
    assert!(report.max_abs_error <= SELF_TEST_TOLERANCE);
}

#[test]
fn self_test_passes_on_trainer_golden_pairs_and_names_the_failing_pair() {
    let (bytes, _) = spread_blob(128, 128, 9, 4);
    let mut actor = SpreadActor::boxed_zeroed();
    let mut info = decode_into(&bytes, &mut *actor).unwrap();
    let ok = self_test(&*actor, &info.golden, SELF_TEST_TOLERANCE).unwrap();
    assert_eq!(ok.pairs, 4);
    // Corrupt pair 2's action by 1e-3: the report must name pair 2 and the error.
    info.golden[2].action[1] += 1e-3;
    let err = self_test(&*actor, &info.golden, SELF_TEST_TOLERANCE).unwrap_err();
    assert_eq!(err.pair, 2);
    assert!(
        (err.max_abs_error - 1e-3).abs() < 2e-5,
        "{}",
        err.max_abs_error
    );
    assert_eq!(err.tolerance, SELF_TEST_TOLERANCE);
    assert!(err.to_string().contains("pair 2"));
    // A NaN observation makes the actor output NaN, which must fail rather than pass.
    let nan_pair = [GoldenPair {
        obs: [f32::NAN; 18],
        action: [0.0; 2],
    }];
    assert!(self_test(&*actor, &nan_pair, SELF_TEST_TOLERANCE).is_err());
}

#[test]
fn crc_mismatch_on_any_single_bit_flip_of_the_body() {
    let bytes = small_blob(1);
    for (pos, bit) in (0..bytes.len() - 4).flat_map(|p| (0..8).map(move |k| (p, k))) {
        let mut b = bytes.clone();
        b[pos] ^= 1 << bit;
        match inspect(&b) {
            Err(BlobError::CrcMismatch { .. }) | Err(BlobError::BadMagic { .. }) => {}
            Err(BlobError::UnsupportedVersion { .. }) if (8..10).contains(&pos) => {}
            // Count fields change the expected length first.
            Err(BlobError::Truncated { .. })
            | Err(BlobError::TrailingBytes { .. })
            | Err(BlobError::TooManyGoldenPairs { .. })
            | Err(BlobError::LengthOverflow)
                if (16..24).contains(&pos) || (80..88).contains(&pos) => {}
            other => panic!("flip of bit {bit} at {pos}: {other:?}"),
        }
    }
}

/// Edits one header field, fixes the CRC, and returns what decoding says.
fn edited(edit: impl FnOnce(&mut Vec<u8>)) -> Result<(), BlobError> {
    let mut b = small_blob(1);
    edit(&mut b);
    fix_crc(&mut b);
    decode_small(&b)
}

#[test]
fn every_error_variant_is_reachable_and_described() {
    let good = small_blob(1);
    assert_eq!(decode_small(&good), Ok(()));
    let cases: Vec<(Result<(), BlobError>, BlobError)> = vec![
        (
            decode_small(&good[..50]),
            BlobError::Truncated {
                needed: 88,
                available: 50,
            },
        ),
        (
            decode_small(&good[..good.len() - 1]),
            BlobError::Truncated {
                needed: good.len(),
                available: good.len() - 1,
            },
        ),
        (
            decode_small(&[good.as_slice(), &[0]].concat()),
            BlobError::TrailingBytes {
                expected: good.len(),
                available: good.len() + 1,
            },
        ),
        (
            edited(|b| b[0] = b'X'),
            BlobError::BadMagic {
                found: *b"XAMBPOpb",
            },
        ),
        (
            edited(|b| b[8] = 3),
            BlobError::UnsupportedVersion {
                found: 3,
                supported: 2,
            },
        ),
        (edited(|b| b[10] = 9), BlobError::UnknownScenario(9)),
        (edited(|b| b[12] = 5), BlobError::UnknownAlgorithm(5)),
        (edited(|b| b[13] = 1), BlobError::UnknownActivation(1)),
        (edited(|b| b[14] = 3), BlobError::UnknownHead(3)),
        (edited(|b| b[15] = 1), BlobError::ReservedNotZero),
        (
            edited(|b| b[10] = 1),
            BlobError::ScenarioObsMismatch {
                scenario: 1,
                obs: 18,
            },
        ),
        (
            edited(|b| b[24..28].copy_from_slice(&3.0f32.to_le_bytes())),
            BlobError::BadHeadConstants,
        ),
        (
            edited(|b| b[32..36].copy_from_slice(&f32::NAN.to_le_bytes())),
            BlobError::BadHeadConstants,
        ),
        (
            edited(|b| b[84..88].copy_from_slice(&9u32.to_le_bytes())),
            BlobError::TooManyGoldenPairs { count: 9, max: 8 },
        ),
        (
            edited(|b| b[80..84].copy_from_slice(&u32::MAX.to_le_bytes())),
            BlobError::LengthOverflow,
        ),
        (
            edited(|b| b[92..96].copy_from_slice(&f32::INFINITY.to_le_bytes())),
            BlobError::NonFiniteWeight { index: 1 },
        ),
        (
            edited(|b| b[18..20].copy_from_slice(&0u16.to_le_bytes())),
            BlobError::ZeroLayerSize,
        ),
        (
            edited(|b| b[20..22].copy_from_slice(&0u16.to_le_bytes())),
            BlobError::ZeroLayerSize,
        ),
    ];
    for (got, want) in &cases {
        let got = got.expect_err("must be rejected");
        assert_eq!(&got, want);
        assert!(!got.to_string().is_empty());
    }
}

#[test]
fn crc_mismatch_is_reported_with_both_values() {
    let mut b = small_blob(0);
    let n = b.len();
    b[n - 1] ^= 0xFF;
    match decode_small(&b) {
        Err(BlobError::CrcMismatch { stored, computed }) => {
            assert_ne!(stored, computed);
            assert_eq!(computed, policy_core::crc::crc32(&b[..n - 4]));
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn weight_count_mismatch_and_size_mismatch() {
    // A header whose weight count disagrees with its sizes, with the body length kept
    // consistent, must be refused even with a valid CRC.
    let mut b = small_blob(0);
    b[22] = 3; // act = 3: weight count now disagrees with the sizes
    fix_crc(&mut b);
    assert!(matches!(
        decode_small(&b),
        Err(BlobError::WeightCountMismatch { .. })
    ));
    // A valid blob of other sizes gives SizeMismatch naming the field.
    let (big, _) = spread_blob(16, 6, 2, 0);
    assert_eq!(
        decode_small(&big),
        Err(BlobError::SizeMismatch {
            field: "h1",
            expected: 8,
            found: 16
        })
    );
    assert!(view::<18, 8, 6, 2>(&big).is_err());
}

#[test]
fn non_finite_golden_value_is_refused() {
    let mut b = small_blob(2);
    let n = b.len();
    // Second pair's last action value sits just before the CRC.
    b[n - 8..n - 4].copy_from_slice(&f32::NAN.to_le_bytes());
    fix_crc(&mut b);
    assert_eq!(
        decode_small(&b),
        Err(BlobError::NonFiniteGolden { pair: 1 })
    );
}

#[test]
fn failed_decode_leaves_weights_untouched() {
    let (bytes, flat) = spread_blob(8, 6, 5, 0);
    let mut a = Small::ZERO;
    a.load_flat(&flat).unwrap();
    let before = a.clone();
    let mut bad = bytes.clone();
    bad[100] ^= 1;
    assert!(decode_into(&bad, &mut a).is_err());
    assert_eq!(a, before);
}

#[test]
fn encoder_rejects_bad_input() {
    let meta = spread_meta(8, 6);
    let flat = pytorch_init((18, 8, 6, 2), 1);
    assert!(matches!(
        encode(&meta, &flat[1..], &[]),
        Err(BlobError::WeightsLength { .. })
    ));
    let mut nan = flat.clone();
    nan[3] = f32::NAN;
    assert_eq!(
        encode(&meta, &nan, &[]),
        Err(BlobError::NonFiniteWeight { index: 3 })
    );
    let short = GoldenRef {
        obs: &[0.0; 17],
        action: &[0.0; 2],
    };
    assert_eq!(
        encode(&meta, &flat, &[short]),
        Err(BlobError::GoldenShape { pair: 0 })
    );
    let mut tag_meta = meta;
    tag_meta.scenario = blob::Scenario::SimpleTagCoop; // obs 18 is not a tag observation
    assert!(matches!(
        encode(&tag_meta, &flat, &[]),
        Err(BlobError::ScenarioObsMismatch { .. })
    ));
    let mut buf = [0u8; 10];
    assert!(matches!(
        blob::encode_into(&meta, &flat, &[], &mut buf),
        Err(BlobError::BufferTooSmall { .. })
    ));
    // Sizes whose parameter count does not fit the format's u32 lengths: typed errors.
    let huge = LayerSizes {
        obs: 18,
        h1: u16::MAX,
        h2: u16::MAX,
        act: u16::MAX,
    };
    assert_eq!(blob::encoded_len(huge, 0), Err(BlobError::LengthOverflow));
    let mut huge_meta = meta;
    huge_meta.sizes = huge;
    assert_eq!(
        encode(&huge_meta, &flat, &[]),
        Err(BlobError::LengthOverflow)
    );
    let mut buf = vec![0u8; 100];
    assert!(matches!(
        blob::encode_into(&huge_meta, &flat, &[], &mut buf),
        Err(BlobError::WeightsLength { .. })
    ));
    assert_eq!(
        blob::encoded_len(
            LayerSizes {
                obs: 18,
                h1: 128,
                h2: 128,
                act: 2
            },
            8
        )
        .unwrap(),
        88 + 77_840 + 8 * 80 + 4 // the version-2 header is 88 bytes (version 1: 76)
    );
}

/// Fuzz-style: many random mutations (byte flips, truncations, extensions, random overwrites,
/// with and without a repaired CRC) and fully random buffers. Decoding must return (never
/// panic), and anything it accepts must be a consistent blob.
#[test]
fn mutated_and_random_blobs_never_panic() {
    let base = small_blob(2);
    let mut r = rng(2026);
    let mut accepted = 0;
    for round in 0..20_000 {
        let mut b = base.clone();
        match r.next_u32() % 5 {
            0 => {
                let k = (r.next_u32() % 4 + 1) as usize;
                for _ in 0..k {
                    let i = (r.next_u64() % b.len() as u64) as usize;
                    b[i] ^= 1 << (r.next_u32() % 8);
                }
            }
            1 => b.truncate((r.next_u64() % b.len() as u64) as usize),
            2 => b.extend((0..r.next_u32() % 16).map(|_| r.next_u32() as u8)),
            3 => {
                // Overwrite a header byte with anything: exercises the field checks.
                let i = (r.next_u32() % HEADER_LEN as u32) as usize;
                b[i] = r.next_u32() as u8;
            }
            _ => {
                let len = (r.next_u32() % 600) as usize;
                b = (0..len).map(|_| r.next_u32() as u8).collect();
                if round % 2 == 0 && len >= 8 {
                    b[..8].copy_from_slice(b"MAMBPOpb");
                }
            }
        }
        if round % 2 == 0 && b.len() > HEADER_LEN + 4 {
            fix_crc(&mut b);
        }
        let mut a = Small::ZERO;
        let owned = decode_into(&b, &mut a);
        let viewed = view::<18, 8, 6, 2>(&b);
        let meta = inspect(&b);
        assert_eq!(owned.is_ok(), viewed.is_ok());
        if let Ok(info) = owned {
            accepted += 1;
            assert_eq!(meta.unwrap(), info.meta);
            // Accepted blobs act finitely and identically through both loaders.
            let obs = [0.25f32; 18];
            let (v, _) = viewed.unwrap();
            let (x, y) = (a.act(&obs), v.act(&obs));
            assert!(x.iter().chain(&y).all(|t| t.is_finite()));
            assert!((x[0] - y[0]).abs() < 1e-5 && (x[1] - y[1]).abs() < 1e-5);
        }
    }
    // Only mutations that keep the blob valid (e.g. flips of weight bits to other finite values
    // with the CRC repaired) may be accepted; there must be some, and far from all.
    assert!(accepted > 0 && accepted < 10_000, "accepted {accepted}");
}

/// Log-std bounds other than the defaults travel through the blob: the decoded actor holds
/// them, and its sampled action clamps the log-std head to them (a raw log-std far above the
/// bound gives the action of σ = e^max, not of the raw value).
#[test]
fn non_default_log_std_bounds_are_decoded_and_applied() {
    let (bytes, flat) = spread_blob(8, 6, 4, 1);
    let mut meta = spread_meta(8, 6);
    meta.log_std_min = -5.0;
    meta.log_std_max = -1.0;
    // Shift the log-std head's biases far above the bound (the last two weights of the flat
    // layout are that head's biases).
    let mut shifted = flat.clone();
    let n = shifted.len();
    shifted[n - 2] += 30.0;
    shifted[n - 1] += 30.0;
    let golden = blob::inspect(&bytes).unwrap();
    assert_eq!(golden.log_std_min, -20.0);
    let pair_obs = [0.1f32; 18];
    let pair_act = [0.0f32; 2];
    let encoded = encode(
        &meta,
        &shifted,
        &[GoldenRef {
            obs: &pair_obs,
            action: &pair_act,
        }],
    )
    .unwrap();
    let mut a = Small::ZERO;
    let info = decode_into(&encoded, &mut a).unwrap();
    assert_eq!((info.meta.log_std_min, info.meta.log_std_max), (-5.0, -1.0));
    assert_eq!(a.log_std_bounds(), (-5.0, -1.0));
    // With ε = 1 the pre-tanh sample is u = μ + σ, and σ = e^{-1} after the clamp (the raw
    // head is near +30).
    let obs = [0.3f32; 18];
    let mu = a.mean(&obs);
    let s = a.act_with_eps(&obs, &[1.0, 1.0]);
    for d in 0..2 {
        let want = mu[d] as f64 + (-1.0f64).exp();
        assert!(
            (s.u[d] as f64 - want).abs() < 1e-6,
            "dim {d}: {} vs {want}",
            s.u[d]
        );
    }
}

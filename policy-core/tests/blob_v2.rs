//! Format version 2 (team size, scenario fingerprint, the configured-swarm scenario) and the
//! version-1 blobs that must keep loading: hand-written version-1 bytes (an encoder written here
//! from FORMAT.md, not the crate's), the exported blobs under `results/`, and every new way a
//! header can be bad.

mod common;

use common::*;
use policy_core::blob::{
    self, decode_into, encode, inspect, view, Algorithm, BlobMeta, GoldenRef, LayerSizes, Scenario,
    HEADER_LEN, HEADER_LEN_V1, SIMPLE_SPREAD_FINGERPRINT, SIMPLE_TAG_COOP_FINGERPRINT,
};
use policy_core::{Actor, BlobError, Policy};

/// A version-1 blob written byte by byte from FORMAT.md's version-1 table.
fn v1_bytes(meta: &BlobMeta, flat: &[f32], golden: &[(Vec<f32>, [f32; 2])]) -> Vec<u8> {
    let mut b = Vec::new();
    b.extend_from_slice(b"MAMBPOpb");
    b.extend_from_slice(&1u16.to_le_bytes());
    b.extend_from_slice(&[
        meta.scenario.id(),
        meta.agent_index,
        meta.algorithm.id(),
        0,
        0,
        0,
    ]);
    for s in [meta.sizes.obs, meta.sizes.h1, meta.sizes.h2, meta.sizes.act] {
        b.extend_from_slice(&s.to_le_bytes());
    }
    for f in [meta.log_std_min, meta.log_std_max, meta.action_scale] {
        b.extend_from_slice(&f.to_le_bytes());
    }
    b.extend_from_slice(&meta.seed.to_le_bytes());
    b.extend_from_slice(&meta.episodes_trained.to_le_bytes());
    b.extend_from_slice(&meta.run_id);
    b.extend_from_slice(&(flat.len() as u32).to_le_bytes());
    b.extend_from_slice(&(golden.len() as u32).to_le_bytes());
    assert_eq!(b.len(), 76);
    for v in flat
        .iter()
        .chain(golden.iter().flat_map(|(o, a)| o.iter().chain(a)))
    {
        b.extend_from_slice(&v.to_le_bytes());
    }
    let crc = policy_core::crc::crc32(&b);
    b.extend_from_slice(&crc.to_le_bytes());
    b
}

fn small_v1() -> (Vec<u8>, Vec<f32>, BlobMeta) {
    let meta = spread_meta(8, 6);
    let flat = pytorch_init((18, 8, 6, 2), 5);
    let obs: Vec<f32> = (0..18).map(|k| k as f32 * 0.1 - 0.9).collect();
    let mean = reference_heads(&flat, (18, 8, 6, 2), &obs).0;
    let act = [mean[0].tanh() as f32, mean[1].tanh() as f32];
    (v1_bytes(&meta, &flat, &[(obs, act)]), flat, meta)
}

#[test]
fn version_1_blobs_still_load_with_three_robots_and_the_preset_fingerprint() {
    let (bytes, flat, meta) = small_v1();
    let got = inspect(&bytes).unwrap();
    assert_eq!(got.n_robots, 3);
    assert_eq!(got.fingerprint, SIMPLE_SPREAD_FINGERPRINT);
    assert_eq!(got, meta, "every other field as written");
    let mut actor = Actor::<18, 8, 6, 2>::ZERO;
    let info = decode_into(&bytes, &mut actor).unwrap();
    let mut back = vec![0.0; flat.len()];
    actor.write_flat(&mut back).unwrap();
    assert_eq!(back, flat);
    assert_eq!(info.golden.len(), 1);
    let (v, _) = view::<18, 8, 6, 2>(&bytes).unwrap();
    let obs = info.golden[0].obs;
    // The view finds the weights after the 76-byte header: it acts like the owned actor.
    for d in 0..2 {
        assert!((v.act(&obs)[d] - actor.act(&obs)[d]).abs() < 1e-6);
    }
    // Re-encoding writes version 2 with the implied team fields; it decodes to the same meta.
    let again = encode(&got, &flat, &[]).unwrap();
    assert_eq!(&again[8..10], &[2, 0]);
    assert_eq!(
        again.len(),
        bytes.len() - 4 * 20 + (HEADER_LEN - HEADER_LEN_V1)
    );
    assert_eq!(inspect(&again).unwrap(), got);
}

#[test]
fn exported_version_1_blobs_under_results_still_load() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../results");
    let mut seen = 0;
    for dir in ["masac-g1-seed1/spread/export", "masac-g1-seed1/tag/export"] {
        for i in 0..3 {
            let bytes = std::fs::read(root.join(dir).join(format!("robot_{i}.blob"))).unwrap();
            assert_eq!(&bytes[8..10], &[1, 0], "a version-1 blob");
            let meta = inspect(&bytes).unwrap();
            assert_eq!(meta.n_robots, 3);
            assert_eq!(usize::from(meta.agent_index), i);
            let want = match meta.scenario {
                Scenario::SimpleSpread => SIMPLE_SPREAD_FINGERPRINT,
                Scenario::SimpleTagCoop => SIMPLE_TAG_COOP_FINGERPRINT,
                Scenario::Swarm => panic!("version 1 has no swarm scenario"),
            };
            assert_eq!(meta.fingerprint, want);
            seen += 1;
        }
    }
    assert_eq!(seen, 6);
}

/// A configured-swarm meta: scenario 2, six robots, a 22-number observation.
fn swarm_meta(agent: u8) -> BlobMeta {
    BlobMeta {
        scenario: Scenario::Swarm,
        agent_index: agent,
        algorithm: Algorithm::Masac,
        sizes: LayerSizes {
            obs: 22,
            h1: 24,
            h2: 16,
            act: 2,
        },
        log_std_min: -20.0,
        log_std_max: 2.0,
        action_scale: 4.5,
        seed: 9,
        episodes_trained: 77,
        run_id: *b"swarm-run-000001",
        n_robots: 6,
        fingerprint: 0xDEAD_BEEF_0123_4567,
    }
}

#[test]
fn version_2_swarm_blob_round_trips_and_its_header_is_laid_out_as_format_md() {
    let meta = swarm_meta(5);
    let flat = pytorch_init((22, 24, 16, 2), 8);
    let obs = vec![0.25f32; 22];
    let bytes = encode(
        &meta,
        &flat,
        &[GoldenRef {
            obs: &obs,
            action: &[0.5, -0.5],
        }],
    )
    .unwrap();
    assert_eq!(HEADER_LEN % 4, 0, "weights stay 4-aligned");
    assert_eq!(bytes[10], 2, "scenario id 2");
    assert_eq!(&bytes[68..70], &6u16.to_le_bytes());
    assert_eq!(&bytes[70..72], &[0, 0]);
    assert_eq!(&bytes[72..80], &0xDEAD_BEEF_0123_4567u64.to_le_bytes());
    assert_eq!(&bytes[80..84], &(flat.len() as u32).to_le_bytes());
    assert_eq!(&bytes[84..88], &1u32.to_le_bytes());
    assert_eq!(&bytes[88..92], &flat[0].to_le_bytes());
    assert_eq!(bytes.len(), 88 + 4 * flat.len() + 4 * 24 + 4);
    assert_eq!(inspect(&bytes).unwrap(), meta);
    let mut actor = Actor::<22, 24, 16, 2>::ZERO;
    let info = decode_into(&bytes, &mut actor).unwrap();
    assert_eq!(
        info.meta.action_scale, 4.5,
        "the swarm's scale comes from the header"
    );
    assert_eq!(info.golden[0].obs.to_vec(), obs);
}

/// Edits a valid version-2 swarm blob's header, fixes the CRC, and inspects it.
fn edited(edit: impl FnOnce(&mut Vec<u8>)) -> Result<BlobMeta, BlobError> {
    let mut b = encode(&swarm_meta(1), &pytorch_init((22, 24, 16, 2), 1), &[]).unwrap();
    edit(&mut b);
    fix_crc(&mut b);
    inspect(&b)
}

#[test]
fn every_new_header_error_is_typed_and_described() {
    let spread = |edit: fn(&mut Vec<u8>)| {
        let mut b = spread_blob(8, 6, 1, 0).0;
        edit(&mut b);
        fix_crc(&mut b);
        inspect(&b)
    };
    let (v1, _, _) = small_v1();
    let mut v1_swarm = v1.clone();
    v1_swarm[10] = 2;
    fix_crc(&mut v1_swarm);
    let cases: Vec<(Result<BlobMeta, BlobError>, BlobError)> = vec![
        (
            edited(|b| b[68..70].copy_from_slice(&0u16.to_le_bytes())),
            BlobError::ZeroRobots,
        ),
        (edited(|b| b[70] = 1), BlobError::ReservedNotZero),
        (
            edited(|b| b[11] = 6),
            BlobError::AgentOutsideTeam {
                agent_index: 6,
                n_robots: 6,
            },
        ),
        (
            spread(|b| b[68..70].copy_from_slice(&6u16.to_le_bytes())),
            BlobError::PresetTeamSize {
                scenario: 0,
                n_robots: 6,
            },
        ),
        // Version 1 has no scenario 2: a swarm needs the version-2 fingerprint.
        (inspect(&v1_swarm), BlobError::UnknownScenario(2)),
        (edited(|b| b[10] = 3), BlobError::UnknownScenario(3)),
        // A preset scenario id keeps its fixed observation size.
        (
            edited(|b| {
                b[10] = 0;
                b[68..70].copy_from_slice(&3u16.to_le_bytes());
            }),
            BlobError::ScenarioObsMismatch {
                scenario: 0,
                obs: 22,
            },
        ),
        (
            inspect(&v1[..60]),
            BlobError::Truncated {
                needed: 76,
                available: 60,
            },
        ),
        (
            inspect(&v1[..5]),
            BlobError::Truncated {
                needed: 76,
                available: 5,
            },
        ),
    ];
    for (got, want) in cases {
        let got = got.expect_err("must be refused");
        assert_eq!(got, want);
        assert!(!got.to_string().is_empty());
    }
    // The preset fingerprint is free in version 2 (a tag world with the fleeing prey is still
    // scenario 1); only the team size is fixed.
    let flee = spread(|b| b[72..80].copy_from_slice(&7u64.to_le_bytes())).unwrap();
    assert_eq!(flee.fingerprint, 7);
    let msg = BlobError::PresetTeamSize {
        scenario: 0,
        n_robots: 6,
    }
    .to_string();
    assert!(msg.contains("n_robots = 6"), "{msg}");
}

#[test]
fn the_encoder_refuses_what_the_decoder_refuses_and_leaves_the_buffer_alone() {
    let flat = pytorch_init((22, 24, 16, 2), 2);
    let mut buf = vec![0xAAu8; 8192];
    for (edit, want) in [
        (
            (|m: &mut BlobMeta| m.n_robots = 0) as fn(&mut BlobMeta),
            BlobError::ZeroRobots,
        ),
        (
            |m: &mut BlobMeta| m.agent_index = 6,
            BlobError::AgentOutsideTeam {
                agent_index: 6,
                n_robots: 6,
            },
        ),
        (
            |m: &mut BlobMeta| {
                m.scenario = Scenario::SimpleSpread;
                m.sizes.obs = 18;
            },
            BlobError::WeightsLength {
                expected: blob::LayerSizes {
                    obs: 18,
                    h1: 24,
                    h2: 16,
                    act: 2,
                }
                .param_count(),
                found: flat.len(),
            },
        ),
    ] {
        let mut meta = swarm_meta(0);
        edit(&mut meta);
        assert_eq!(blob::encode_into(&meta, &flat, &[], &mut buf), Err(want));
        assert!(buf.iter().all(|&b| b == 0xAA));
    }
}

//! The runtime-sized actor against the const-generic ones, bit for bit: `SumOrder::Owned`
//! against `Actor`, `SumOrder::View` against `ActorView`, on random blobs of several sizes
//! (narrow, odd, the scenario sizes, wider than 128) and on the exported blobs under `results/`;
//! plus its limits and its shape errors.

mod common;

use common::*;
use policy_core::blob::{self, decode_into, view, GoldenRef, LayerSizes, MAX_GOLDEN};
use policy_core::runtime::{RuntimeActor, SumOrder, MAX_HIDDEN};
use policy_core::{Actor, BlobError, Policy, ShapeError};
use rand_core::RngCore;

/// A blob of these sizes with seeded weights and golden pairs from the f64 reference.
fn blob_of(sizes: (usize, usize, usize, usize), seed: u64) -> (Vec<u8>, Vec<f32>) {
    let (obs, h1, h2, act) = sizes;
    let flat = pytorch_init(sizes, seed);
    let mut meta = spread_meta(h1 as u16, h2 as u16);
    meta.sizes = LayerSizes {
        obs: obs as u16,
        h1: h1 as u16,
        h2: h2 as u16,
        act: act as u16,
    };
    if obs != 18 {
        meta.scenario = blob::Scenario::Swarm;
        meta.n_robots = 6;
    }
    let mut r = rng(seed ^ 0x77);
    let golden_obs: Vec<Vec<f32>> = (0..3)
        .map(|_| {
            (0..obs)
                .map(|_| uniform(&mut r, -1.5, 1.5) as f32)
                .collect()
        })
        .collect();
    let golden_act: Vec<Vec<f32>> = golden_obs
        .iter()
        .map(|o| {
            reference_heads(&flat, sizes, o)
                .0
                .iter()
                .map(|m| m.tanh() as f32)
                .collect()
        })
        .collect();
    let golden: Vec<GoldenRef> = golden_obs
        .iter()
        .zip(&golden_act)
        .map(|(o, a)| GoldenRef { obs: o, action: a })
        .collect();
    (blob::encode(&meta, &flat, &golden).unwrap(), flat)
}

/// Observations with exact zeros mixed in (they take the owned order's skipping path).
fn observations<const OBS: usize>(seed: u64, n: usize) -> Vec<[f32; OBS]> {
    let mut r = rng(seed);
    (0..n)
        .map(|_| {
            let mut o: [f32; OBS] = random_obs(&mut r);
            for v in o.iter_mut() {
                if r.next_u32() % 5 == 0 {
                    *v = 0.0;
                }
            }
            o
        })
        .collect()
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// Every output of both runtime orders against the two const-generic actors, bit for bit.
fn check<const OBS: usize, const H1: usize, const H2: usize>(bytes: &[u8], seed: u64) {
    let mut owned = Box::new(Actor::<OBS, H1, H2, 2>::ZERO);
    decode_into(bytes, &mut *owned).unwrap();
    let (view_actor, _) = view::<OBS, H1, H2, 2>(bytes).unwrap();
    let rt_owned = RuntimeActor::<&[u8]>::new(bytes, SumOrder::Owned).unwrap();
    let rt_view = RuntimeActor::<&[u8]>::new(bytes, SumOrder::View).unwrap();
    for obs in observations::<OBS>(seed, 40) {
        let eps = [0.3f32, -1.1];
        for (rt, reference) in [
            (&rt_owned, &*owned as &dyn Reference<OBS>),
            (&rt_view, &view_actor as &dyn Reference<OBS>),
        ] {
            let want = reference.outputs(&obs, &eps);
            let (mut mean, mut log_std, mut act, mut sampled) =
                ([0.0; 2], [0.0; 2], [0.0; 2], [0.0; 2]);
            rt.heads(&obs, &mut mean, &mut log_std).unwrap();
            rt.act(&obs, &mut act).unwrap();
            let log_prob = rt.act_with_eps(&obs, &eps, &mut sampled).unwrap();
            let got = [&mean[..], &log_std, &act, &sampled, &[log_prob]].concat();
            assert_eq!(
                bits(&got),
                bits(&want),
                "{:?} sizes {OBS}-{H1}-{H2}",
                rt.order()
            );
        }
    }
    // The sampled path draws its normals as Policy::sample does.
    let obs = observations::<OBS>(seed + 1, 1)[0];
    let (mut r1, mut r2) = (rng(4), rng(4));
    let want = owned.sample(&obs, &mut r1);
    let mut got = [0.0; 2];
    let log_prob = rt_owned.sample(&obs, &mut r2, &mut got).unwrap();
    assert_eq!(bits(&got), bits(&want.action));
    assert_eq!(log_prob.to_bits(), want.log_prob.to_bits());
    // Weights and golden pairs read back as written; the self-test passes.
    let mut flat = vec![0.0; Actor::<OBS, H1, H2, 2>::PARAM_COUNT];
    let mut want_flat = flat.clone();
    rt_owned.write_flat(&mut flat).unwrap();
    owned.write_flat(&mut want_flat).unwrap();
    assert_eq!(bits(&flat), bits(&want_flat));
    assert_eq!(rt_owned.self_test(1e-5).unwrap().pairs, 3);
    assert_eq!(rt_view.self_test(1e-5).unwrap().pairs, 3);
}

/// What is compared: mean, log-std, deterministic action, sampled action and its log-prob.
trait Reference<const OBS: usize> {
    fn outputs(&self, obs: &[f32; OBS], eps: &[f32; 2]) -> Vec<f32>;
}

impl<const OBS: usize, P: Policy<OBS, 2>> Reference<OBS> for P {
    fn outputs(&self, obs: &[f32; OBS], eps: &[f32; 2]) -> Vec<f32> {
        let h = self.heads(obs);
        let s = self.act_with_eps(obs, eps);
        [
            &h.mean[..],
            &h.log_std,
            &self.act(obs),
            &s.action,
            &[s.log_prob],
        ]
        .concat()
    }
}

#[test]
fn runtime_actor_is_bit_identical_to_the_const_generic_actors_at_many_sizes() {
    check::<18, 128, 128>(&blob_of((18, 128, 128, 2), 1).0, 1);
    check::<18, 64, 64>(&blob_of((18, 64, 64, 2), 2).0, 2);
    check::<16, 128, 128>(&blob_of((16, 128, 128, 2), 3).0, 3);
    check::<22, 13, 7>(&blob_of((22, 13, 7, 2), 4).0, 4);
    check::<5, 3, 9>(&blob_of((5, 3, 9, 2), 5).0, 5);
    check::<40, 256, 200>(&blob_of((40, 256, 200, 2), 6).0, 6);
}

#[test]
fn runtime_actor_matches_on_the_exported_blobs_under_results() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../results/masac-g1-seed1");
    for i in 0..3 {
        let spread = std::fs::read(root.join(format!("spread/export/robot_{i}.blob"))).unwrap();
        check_exported::<18>(&spread);
        let tag = std::fs::read(root.join(format!("tag/export/robot_{i}.blob"))).unwrap();
        check_exported::<16>(&tag);
    }
}

/// A trained (version-1, 128-wide) blob: the runtime actor agrees bit for bit with both actors
/// on random observations and passes the blob's own self-test.
fn check_exported<const OBS: usize>(bytes: &[u8]) {
    let mut owned = Box::new(Actor::<OBS, 128, 128, 2>::ZERO);
    let info = decode_into(bytes, &mut *owned).unwrap();
    let (view_actor, _) = view::<OBS, 128, 128, 2>(bytes).unwrap();
    let rt_owned = RuntimeActor::<&[u8]>::new(bytes, SumOrder::Owned).unwrap();
    let rt_view = RuntimeActor::<&[u8]>::new(bytes, SumOrder::View).unwrap();
    assert_eq!(rt_owned.golden_count(), info.golden.len());
    let mut all: Vec<[f32; OBS]> = observations::<OBS>(9, 20);
    all.extend(info.golden.iter().map(|g| g.obs));
    for obs in all {
        let (mut a, mut b) = ([0.0; 2], [0.0; 2]);
        rt_owned.act(&obs, &mut a).unwrap();
        rt_view.act(&obs, &mut b).unwrap();
        assert_eq!(bits(&a), bits(&owned.act(&obs)));
        assert_eq!(bits(&b), bits(&view_actor.act(&obs)));
    }
    rt_owned.self_test(blob::SELF_TEST_TOLERANCE).unwrap();
}

#[test]
fn a_layer_wider_than_the_maxima_is_refused_by_name() {
    let (bytes, _) = blob_of((18, 300, 8, 2), 7);
    let err = RuntimeActor::<&[u8]>::new(&bytes, SumOrder::Owned).unwrap_err();
    assert_eq!(
        err,
        BlobError::LayerTooLarge {
            field: "h1",
            size: 300,
            max: MAX_HIDDEN
        }
    );
    assert!(err.to_string().contains("h1 is 300"), "{err}");
    // Smaller maxima for a small MCU: the observation is checked too.
    let (bytes, _) = blob_of((18, 8, 8, 2), 7);
    let err = RuntimeActor::<&[u8], 16, 64, 2>::new(&bytes, SumOrder::View).unwrap_err();
    assert!(matches!(
        err,
        BlobError::LayerTooLarge {
            field: "obs",
            size: 18,
            max: 16
        }
    ));
    assert!(RuntimeActor::<&[u8], 18, 8, 2>::new(&bytes, SumOrder::View).is_ok());
    // A bad blob is the same error the decoder gives.
    let mut bad = bytes.clone();
    bad[100] ^= 1;
    assert!(matches!(
        RuntimeActor::<&[u8]>::new(&bad, SumOrder::Owned),
        Err(BlobError::CrcMismatch { .. })
    ));
}

#[test]
fn wrong_buffer_lengths_are_shape_errors_not_panics() {
    let (bytes, _) = blob_of((18, 8, 6, 2), 8);
    let rt = RuntimeActor::<Vec<u8>>::new(bytes, SumOrder::Owned).unwrap();
    let mut out = [0.0; 2];
    assert_eq!(
        rt.act(&[0.0; 17], &mut out),
        Err(ShapeError {
            what: "observation",
            expected: 18,
            found: 17
        })
    );
    assert!(rt.act(&[0.0; 18], &mut [0.0; 3]).is_err());
    assert!(rt.act_with_eps(&[0.0; 18], &[0.0; 1], &mut out).is_err());
    assert!(rt.write_flat(&mut [0.0; 3]).is_err());
    assert!(rt.golden(MAX_GOLDEN, &mut [0.0; 18], &mut out).is_none());
    assert!(rt.golden(0, &mut [0.0; 18], &mut out).is_some());
}

//! Actor forward pass and tanh-Gaussian head against SPEC §5, the T4 vector, and a plain f64
//! forward pass written in the test.
// Indexing by action dimension mirrors the formulas being checked.
#![allow(clippy::needless_range_loop)]

mod common;

use common::*;
use policy_core::actor::{param_count, tanh_gaussian_log_prob, LOG_STD_MAX, LOG_STD_MIN};
use policy_core::{Actor, Policy, SpreadActor, TagActor};

const SPREAD: (usize, usize, usize, usize) = (18, 128, 128, 2);

fn spread_actor(seed: u64) -> (Box<SpreadActor>, Vec<f32>) {
    let flat = pytorch_init(SPREAD, seed);
    let mut actor = SpreadActor::boxed_zeroed();
    actor.load_flat(&flat).unwrap();
    (actor, flat)
}

#[test]
fn t4_tanh_gaussian_log_prob() {
    // SPEC §12 T4: μ = (0, 0.3), log σ = (0, −1), u = (0.5, −0.2).
    let lp = tanh_gaussian_log_prob(&[0.0, 0.3], &[0.0, -1.0], &[0.5, -0.2]);
    // f32 evaluation of a sum of ~8 terms of magnitude ≤ 3: 1e-5 absolute is ~20 ulps.
    assert!((lp as f64 + 1.606_543_921_2).abs() < 1e-5, "log π = {lp}");
}

/// An actor whose heads are constant (zero weights, chosen biases) reproduces T4 through
/// `act_with_eps`, with ε = (u − μ)/σ computed here in f64.
#[test]
fn t4_through_act_with_eps() {
    let mut flat = vec![0.0f32; param_count(18, 4, 4, 2)];
    let n = flat.len();
    // Blob order ends with b_mean (2), W_logstd (2×4), b_logstd (2).
    flat[n - 12] = 0.0;
    flat[n - 11] = 0.3;
    flat[n - 2] = 0.0;
    flat[n - 1] = -1.0;
    let mut actor = Actor::<18, 4, 4, 2>::ZERO;
    actor.load_flat(&flat).unwrap();
    let eps = [
        ((0.5 - 0.0) / 1.0f64) as f32,
        ((-0.2 - 0.3) / (-1.0f64).exp()) as f32,
    ];
    let s = actor.act_with_eps(&[0.7; 18], &eps);
    assert!(
        (s.u[0] - 0.5).abs() < 1e-6 && (s.u[1] + 0.2).abs() < 1e-6,
        "u = {:?}",
        s.u
    );
    assert!((s.action[0] as f64 - 0.462_117_157_3).abs() < 1e-6);
    assert!((s.action[1] as f64 + 0.197_375_320_2).abs() < 1e-6);
    assert!(
        (s.log_prob as f64 + 1.606_543_921_2).abs() < 1e-5,
        "{}",
        s.log_prob
    );
}

#[test]
fn log_prob_is_stable_for_saturated_u() {
    // tanh(±30) rounds to ±1 in f32, so a naive log(1 − tanh²u) would give −inf; the stable form
    // gives the exact value −2·(|u| − ln 2 + softplus(−2|u|)) ≈ −2·(30 − ln 2).
    for u in [30.0f32, -30.0] {
        let lp = tanh_gaussian_log_prob(&[u], &[0.0], &[u]);
        let expected = -0.918_938_533_2 + 2.0 * (30.0 - std::f64::consts::LN_2);
        assert!(lp.is_finite());
        assert!((lp as f64 - expected).abs() < 1e-4, "{lp} vs {expected}");
    }
}

#[test]
fn forward_matches_plain_f64_reference() {
    let (actor, flat) = spread_actor(11);
    let mut r = rng(5);
    let mut worst = 0.0f64;
    for _ in 0..200 {
        let obs: [f32; 18] = random_obs(&mut r);
        let (mean, log_std) = reference_heads(&flat, SPREAD, &obs);
        let heads = actor.heads(&obs);
        let action = actor.act(&obs);
        for d in 0..2 {
            let ls = log_std[d].clamp(-20.0, 2.0);
            worst = worst.max((heads.mean[d] as f64 - mean[d]).abs());
            worst = worst.max((heads.log_std[d] as f64 - ls).abs());
            worst = worst.max((action[d] as f64 - mean[d].tanh()).abs());
        }
    }
    // f32 sums of 128 products of magnitude ≲ 0.1 against exact f64: errors are ~1e-6; 1e-5 is
    // the stated tolerance (the same as the boot self-test's).
    assert!(
        worst < 1e-5,
        "max abs deviation from the f64 reference: {worst:e}"
    );
}

#[test]
fn tag_sizes_forward_matches_reference() {
    let sizes = (16, 128, 128, 2);
    let flat = pytorch_init(sizes, 3);
    let mut actor = TagActor::boxed_zeroed();
    actor.load_flat(&flat).unwrap();
    let obs: [f32; 16] = random_obs(&mut rng(9));
    let (mean, _) = reference_heads(&flat, sizes, &obs);
    let a = actor.act(&obs);
    for d in 0..2 {
        assert!((a[d] as f64 - mean[d].tanh()).abs() < 1e-5);
    }
}

#[test]
fn log_std_is_clamped_to_spec_bounds() {
    let mut flat = vec![0.0f32; param_count(18, 2, 2, 2)];
    let n = flat.len();
    flat[n - 2] = 50.0;
    flat[n - 1] = -50.0;
    let mut actor = Actor::<18, 2, 2, 2>::ZERO;
    actor.load_flat(&flat).unwrap();
    assert_eq!(actor.heads(&[0.0; 18]).log_std, [LOG_STD_MAX, LOG_STD_MIN]);
    assert_eq!((LOG_STD_MIN, LOG_STD_MAX), (-20.0, 2.0));
}

#[test]
fn sample_is_act_with_eps_of_the_drawn_normals() {
    let (actor, _) = spread_actor(4);
    let obs: [f32; 18] = random_obs(&mut rng(1));
    let sampled = actor.sample(&obs, &mut rng(77));
    let mut r = rng(77);
    let eps = [
        policy_core::normal::standard_normal(&mut r),
        policy_core::normal::standard_normal(&mut r),
    ];
    let expected = actor.act_with_eps(&obs, &eps);
    assert_eq!(sampled, expected);
    // And a = tanh(u), u = μ + σ ε by definition (std's exp/tanh and libm's may differ in the
    // last ulp, hence 1e-6).
    let heads = actor.heads(&obs);
    for d in 0..2 {
        let u = heads.mean[d] + heads.log_std[d].exp() * eps[d];
        assert!((sampled.u[d] - u).abs() <= 1e-6 * u.abs().max(1.0));
        assert!((sampled.action[d] - u.tanh()).abs() <= 1e-6);
    }
    // log π agrees with the formula evaluated from u.
    let lp = tanh_gaussian_log_prob(&heads.mean, &heads.log_std, &sampled.u);
    assert!((lp - sampled.log_prob).abs() < 1e-4);
}

#[test]
fn zero_eps_sample_is_the_deterministic_action() {
    let (actor, _) = spread_actor(8);
    let obs: [f32; 18] = random_obs(&mut rng(2));
    assert_eq!(actor.act_with_eps(&obs, &[0.0; 2]).action, actor.act(&obs));
}

#[test]
fn flat_round_trip_is_bit_exact() {
    let (actor, flat) = spread_actor(21);
    let mut back = vec![0.0f32; SpreadActor::PARAM_COUNT];
    actor.write_flat(&mut back).unwrap();
    assert_eq!(
        back.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        flat.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
    );
}

#[test]
fn wrong_flat_length_is_a_typed_error() {
    let mut actor = SpreadActor::boxed_zeroed();
    let err = actor.load_flat(&[0.0; 10]).unwrap_err();
    assert_eq!((err.expected, err.found), (19_460, 10));
    assert!(err.to_string().contains("19460"));
}

#[test]
fn memory_budget() {
    // SPEC §5 sizes: 18·128 + 128 + 128·128 + 128 + 2·(2·128 + 2) = 19,460 parameters.
    assert_eq!(
        SpreadActor::PARAM_COUNT,
        18 * 128 + 128 + 128 * 128 + 128 + 2 * (2 * 128 + 2)
    );
    assert_eq!(SpreadActor::PARAM_COUNT * 4, 77_840);
    // The owned struct is the weights plus the two log-std bounds, nothing else.
    assert_eq!(std::mem::size_of::<SpreadActor>(), 77_840 + 8);
    assert_eq!(
        std::mem::size_of::<TagActor>(),
        (TagActor::PARAM_COUNT + 2) * 4
    );
    // The zero-copy view holds only slices and two bounds.
    assert!(std::mem::size_of::<policy_core::SpreadActorView<'static>>() <= 8 * 16 + 8);
}

//! The networks of MASAC (SPEC §5): the actor and the critics, their parameters and the kernel
//! functions that run them; the world model's ensemble in [`ensemble`].
//!
//! Two layers, so a kernel can be swapped without touching the algorithm:
//! - [`Net`] ([`mlp`]) owns a network's parameters as one flat `Vec<f32>` (per layer: weight
//!   `[in][out]` row-major, then bias). Initialisation, soft updates, optimiser steps,
//!   checkpoints and export all work on this vector.
//! - The kernel functions ([`actor_sample`], [`critic_value`], [`critic_loss_grad`],
//!   [`actor_loss_grad`], ...) take host slices in and write host slices out, and run the
//!   hand-written forward and backward passes of [`fused`]. The burn implementations of
//!   `oracle` (feature `burn-oracle`) compute the same functions; the tests compare the two.
//!   Only the world model's ensemble chooses between them at run time ([`Kernels`]).
//!
//! Actor (SPEC §5): `obs → 128 → ReLU → 128 → ReLU`, heads μ and ρ (`128 → 2` each),
//! `log σ = clamp(ρ, −20, 2)`, `u = μ + σ·ε`, `a = tanh u`,
//! `log π = Σ[−ε²/2 − log σ − ½ log 2π] − Σ 2(log 2 − u − softplus(−2u))` ([`actor`]).
//! (`(u−μ)²/2σ² = ε²/2` exactly, and its gradient through μ and σ is zero either way.)
//! Critic: `[o_joint | a_joint] → 256 → ReLU → 256 → ReLU → 1`.
//!
//! Within the folder the imports run one way: [`mlp`] and [`actor`] (types and element-wise
//! maths) below [`fused`], [`ensemble`] and `oracle` (implementations), below this file (the
//! kernel functions the algorithms call).

pub mod actor;
pub mod ensemble;
pub mod fused;
pub mod mlp;
#[cfg(feature = "burn-oracle")]
pub mod oracle;

pub use actor::{tanh_gaussian_log_prob, ActorLossInputs, ActorLossOut, LogStdClamp};
pub use mlp::{forward_flops_per_row, Net};

use actor::squash_terms;

/// Which implementation runs the world model's ensemble
/// ([`crate::mambpo::model::WorldModel::set_kernels`]). Both compute the same definitions
/// (SPEC §5, §6); they agree to rounding (tested), not bit for bit. Without the `burn-oracle`
/// feature the fused kernels are the only ones; the feature adds burn's, for the tests that
/// compare the two. The actor's and critics' kernel functions of this module always run the
/// fused ones; their tests call [`fused`] and `oracle` directly.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Kernels {
    /// Hand-fused host kernels: matrix products through `gemm`, each layer's bias and
    /// activation in one pass over the product, gradients written out by hand.
    #[default]
    Fused,
    /// burn's tensor operations and autodiff (`oracle`): the reference the fused
    /// kernels are tested against.
    #[cfg(feature = "burn-oracle")]
    Burn,
}

/// Stochastic actions and their log-probabilities for `rows` observations (no gradient):
/// `act[r] = tanh(μ + σ·eps[r])`, `logp[r] = log π(act[r] | obs[r])`.
pub fn actor_sample(
    actor: &Net,
    clamp: LogStdClamp,
    obs: &[f32],
    rows: usize,
    eps: &[f32],
    act: &mut [f32],
    logp: &mut [f32],
) {
    sample_from_heads(fused::actor_heads, actor, clamp, obs, rows, eps, act, logp);
}

/// [`actor_sample`] with the actor's `(μ, log σ)` from `heads` (the fused kernels', or in the
/// tests burn's).
#[allow(clippy::too_many_arguments)]
fn sample_from_heads(
    heads: impl Fn(&Net, LogStdClamp, &[f32], usize, &mut [f32], &mut [f32]),
    actor: &Net,
    clamp: LogStdClamp,
    obs: &[f32],
    rows: usize,
    eps: &[f32],
    act: &mut [f32],
    logp: &mut [f32],
) {
    let mut mu = crate::kernels::scratch::Buf::uninit(rows * 2);
    let mut ls = crate::kernels::scratch::Buf::uninit(rows * 2);
    heads(actor, clamp, obs, rows, &mut mu, &mut ls);
    let mut u = crate::kernels::scratch::Buf::uninit(rows * 2);
    let mut terms = crate::kernels::scratch::Buf::uninit(rows * 2);
    squash_terms(
        &mu,
        &ls,
        &eps[..rows * 2],
        &mut u,
        &mut act[..rows * 2],
        &mut terms,
    );
    for (lp, t) in logp[..rows].iter_mut().zip(terms.chunks_exact(2)) {
        *lp = t[0] + t[1];
    }
}

/// Deterministic actions `tanh(μ)` for `rows` observations.
pub fn actor_deterministic(
    actor: &Net,
    clamp: LogStdClamp,
    obs: &[f32],
    rows: usize,
    act: &mut [f32],
) {
    deterministic_from_heads(fused::actor_heads, actor, clamp, obs, rows, act);
}

/// [`actor_deterministic`] with the actor's `(μ, log σ)` from `heads`.
fn deterministic_from_heads(
    heads: impl Fn(&Net, LogStdClamp, &[f32], usize, &mut [f32], &mut [f32]),
    actor: &Net,
    clamp: LogStdClamp,
    obs: &[f32],
    rows: usize,
    act: &mut [f32],
) {
    let mut ls = vec![0.0; rows * 2];
    heads(actor, clamp, obs, rows, act, &mut ls);
    for a in act.iter_mut() {
        *a = a.tanh();
    }
}

/// Q-values of a critic for `rows` inputs `x = [o_joint | a_joint]` (no gradient).
pub fn critic_value(critic: &Net, x: &[f32], rows: usize, out: &mut [f32]) {
    fused::critic_value(critic, x, rows, out)
}

/// Critic regression loss `mean((Q(x) − y)²)` and its gradient w.r.t. the critic's parameters.
pub fn critic_loss_grad(critic: &Net, x: &[f32], y: &[f32], rows: usize, grads: &mut [f32]) -> f32 {
    fused::critic_loss_grad(critic, x, y, rows, grads)
}

/// The actor loss of SPEC §5 step 2 and its gradient w.r.t. the actor's parameters. The critics
/// are constants (no parameter gradients), but the gradient flows through their action input.
pub fn actor_loss_grad(
    actor: &Net,
    clamp: LogStdClamp,
    critics: [&Net; 2],
    inp: &ActorLossInputs<'_>,
    grads: &mut [f32],
) -> ActorLossOut {
    fused::actor_loss_grad(actor, clamp, critics, inp, grads)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{stream_rng, Stream};

    /// Plain-Rust forward of a ReLU MLP, written independently of the kernels.
    fn plain_forward(net: &Net, x: &[f32], relu_layers: usize, last: usize) -> Vec<f32> {
        let mut h = x.to_vec();
        for l in 0..=last {
            let (i, o) = net.shapes[l];
            let (w, b) = net.layer(l);
            let mut out = vec![0.0f64; o];
            for (k, out_k) in out.iter_mut().enumerate() {
                *out_k = b[k] as f64
                    + (0..i)
                        .map(|j| h[j] as f64 * w[j * o + k] as f64)
                        .sum::<f64>();
            }
            h = out
                .into_iter()
                .map(|v| if l < relu_layers { v.max(0.0) } else { v } as f32)
                .collect();
        }
        h
    }

    #[test]
    fn critic_value_and_gradient_match_plain_computation() {
        let mut rng = stream_rng(5, Stream::Learner);
        let critic = Net::pytorch_init(&Net::critic_shapes(3, 4), &mut rng);
        let x = [0.3f32, -0.7, 1.1, -0.2, 0.5, 0.9];
        let y = [0.25f32, -0.5];
        let mut q = [0.0f32; 2];
        critic_value(&critic, &x, 2, &mut q);
        for r in 0..2 {
            let want = plain_forward(&critic, &x[r * 3..r * 3 + 3], 2, 2)[0];
            assert!((q[r] - want).abs() < 1e-5, "{} vs {want}", q[r]);
        }
        let mut grads = vec![0.0f32; critic.len()];
        let loss = critic_loss_grad(&critic, &x, &y, 2, &mut grads);
        let want_loss = ((q[0] - y[0]).powi(2) + (q[1] - y[1]).powi(2)) / 2.0;
        assert!((loss - want_loss).abs() < 1e-5);
        // Output bias gradient of mean((q−y)²) is mean(2(q−y)).
        let db = grads[critic.len() - 1];
        let want_db = (q[0] - y[0]) + (q[1] - y[1]);
        assert!((db - want_db).abs() < 1e-5, "{db} vs {want_db}");
        // Central finite differences of an f64 loss on every parameter, each with the step the
        // f32 parameters really took; the gradient must match to 1e-5 of its largest entry
        // (measured: below 1e-6; f32 rounding).
        let f = |n: &Net| {
            (0..2)
                .map(|r| (plain_forward64(n, &x[r * 3..r * 3 + 3], 2) - y[r] as f64).powi(2))
                .sum::<f64>()
                / 2.0
        };
        let fd: Vec<f64> = (0..critic.len())
            .map(|k| {
                let (mut plus, mut minus) = (critic.clone(), critic.clone());
                plus.params[k] += 1e-3;
                minus.params[k] -= 1e-3;
                let step = plus.params[k] as f64 - minus.params[k] as f64;
                (f(&plus) - f(&minus)) / step
            })
            .collect();
        let scale = fd.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for (k, (&g, &d)) in grads.iter().zip(&fd).enumerate() {
            assert!(
                (g as f64 - d).abs() <= 1e-5 * scale,
                "param {k}: {g} vs {d} (scale {scale})"
            );
        }
    }

    /// [`plain_forward`] of a one-output network in f64 throughout (no rounding between
    /// layers), for finite differences.
    fn plain_forward64(net: &Net, x: &[f32], relu_layers: usize) -> f64 {
        let mut h: Vec<f64> = x.iter().map(|&v| v as f64).collect();
        for l in 0..net.shapes.len() {
            let (i, o) = net.shapes[l];
            let (w, b) = net.layer(l);
            h = (0..o)
                .map(|k| {
                    let v = b[k] as f64 + (0..i).map(|j| h[j] * w[j * o + k] as f64).sum::<f64>();
                    if l < relu_layers {
                        v.max(0.0)
                    } else {
                        v
                    }
                })
                .collect();
        }
        h[0]
    }

    #[cfg(feature = "burn-oracle")]
    fn close(a: &[f32], b: &[f32], tol: f32, what: &str) {
        assert_eq!(a.len(), b.len(), "{what}: lengths");
        let scale = b.iter().fold(0.0f32, |m, x| m.max(x.abs())).max(1e-3);
        for (k, (x, y)) in a.iter().zip(b).enumerate() {
            assert!(
                (x - y).abs() <= tol * scale,
                "{what}[{k}]: fused {x} vs burn {y} (scale {scale})"
            );
        }
    }

    /// The fused host kernels and burn's kernels compute the same functions: values, losses
    /// and every parameter gradient, on full-size networks (tag: 3 agents, obs 16), with one
    /// log-σ output beyond its clamp so that both clamp branches are exercised.
    #[cfg(feature = "burn-oracle")]
    #[test]
    fn fused_kernels_match_burn() {
        let mut rng = stream_rng(11, Stream::Init);
        let (obs_dim, rows, agents) = (16, 64, 3);
        let in_dim = agents * obs_dim + agents * 2;
        let mut actor = Net::pytorch_init(&Net::actor_shapes(obs_dim, 128), &mut rng);
        // The log-σ head's bias of dimension 0 pushes it past the upper clamp (2) on most rows.
        let ls_bias = {
            let shapes = &actor.shapes;
            let off: usize = shapes[..3].iter().map(|&(i, o)| i * o + o).sum();
            off + shapes[3].0 * shapes[3].1
        };
        actor.params[ls_bias] = 2.5;
        let critics = [
            Net::pytorch_init(&Net::critic_shapes(in_dim, 256), &mut rng),
            Net::pytorch_init(&Net::critic_shapes(in_dim, 256), &mut rng),
        ];
        let draw = |n: usize, rng: &mut crate::rng::Rng| -> Vec<f32> {
            (0..n)
                .map(|_| (2.0 * crate::rng::unit_f64(rng) - 1.0) as f32 * 1.5)
                .collect()
        };
        let obs = draw(rows * obs_dim, &mut rng);
        let eps = draw(rows * 2, &mut rng);
        let x = draw(rows * in_dim, &mut rng);
        let y = draw(rows, &mut rng);
        let clamp = LogStdClamp {
            min: -20.0,
            max: 2.0,
        };

        let mut q = [vec![0.0; rows], vec![0.0; rows]];
        {
            let [qf, qb] = &mut q;
            fused::critic_value(&critics[0], &x, rows, qf);
            oracle::critic_value(&critics[0], &x, rows, qb);
        }
        close(&q[0], &q[1], 1e-5, "critic value");

        let mut g = [vec![0.0; critics[0].len()], vec![0.0; critics[0].len()]];
        let mut loss = [0.0f32; 2];
        {
            let [gf, gb] = &mut g;
            loss[0] = fused::critic_loss_grad(&critics[0], &x, &y, rows, gf);
            loss[1] = oracle::critic_loss_grad(&critics[0], &x, &y, rows, gb);
        }
        close(&loss[..1], &loss[1..], 1e-5, "critic loss");
        close(&g[0], &g[1], 1e-4, "critic gradient");

        let mut act = [vec![0.0; rows * 2], vec![0.0; rows * 2]];
        let mut logp = [vec![0.0; rows], vec![0.0; rows]];
        {
            let ([af, ab], [lf, lb]) = (&mut act, &mut logp);
            sample_from_heads(fused::actor_heads, &actor, clamp, &obs, rows, &eps, af, lf);
            sample_from_heads(oracle::actor_heads, &actor, clamp, &obs, rows, &eps, ab, lb);
        }
        close(&act[0], &act[1], 1e-5, "sampled action");
        close(&logp[0], &logp[1], 1e-5, "log-probability");
        {
            let [af, ab] = &mut act;
            deterministic_from_heads(fused::actor_heads, &actor, clamp, &obs, rows, af);
            deterministic_from_heads(oracle::actor_heads, &actor, clamp, &obs, rows, ab);
        }
        close(&act[0], &act[1], 1e-5, "deterministic action");

        // Agent 1's actor loss: its action sits between agent 0's and agent 2's columns.
        let left_cols = agents * obs_dim + 2;
        let left: Vec<f32> = (0..rows)
            .flat_map(|r| x[r * in_dim..][..left_cols].to_vec())
            .collect();
        let right: Vec<f32> = (0..rows)
            .flat_map(|r| x[r * in_dim + left_cols + 2..][..2].to_vec())
            .collect();
        let inp = ActorLossInputs {
            obs: &obs,
            eps: &eps,
            left: &left,
            left_cols,
            right: &right,
            right_cols: 2,
            rows,
            alpha: 0.7,
        };
        let mut ga = [vec![0.0; actor.len()], vec![0.0; actor.len()]];
        let out = {
            let [gf, gb] = &mut ga;
            let critics = [&critics[0], &critics[1]];
            [
                fused::actor_loss_grad(&actor, clamp, critics, &inp, gf),
                oracle::actor_loss_grad(&actor, clamp, critics, &inp, gb),
            ]
        };
        close(&[out[0].loss], &[out[1].loss], 1e-5, "actor loss");
        close(
            &[out[0].mean_logp],
            &[out[1].mean_logp],
            1e-5,
            "mean log-probability",
        );
        close(&ga[0], &ga[1], 1e-4, "actor gradient");
        // The clamped dimension's head gets no gradient on either path.
        assert_eq!(ga[0][ls_bias], 0.0);
        assert_eq!(ga[1][ls_bias], 0.0);
        assert!(ga[0][ls_bias + 1] != 0.0);
    }
}

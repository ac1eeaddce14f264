//! The networks: host-side flat parameters, and the kernel functions that run them.
//!
//! Two layers, so a kernel can be swapped without touching the algorithm:
//! - [`Net`] owns a network's parameters as one flat `Vec<f32>` (per layer: weight `[in][out]`
//!   row-major — burn's `x·W` layout — then bias). Initialisation, soft updates, optimiser steps,
//!   checkpoints and export all work on this vector.
//! - The kernel functions ([`actor_sample`], [`critic_value`], [`critic_loss_grad`],
//!   [`actor_loss_grad`], ...) take host slices in and write host slices out. With
//!   [`Kernels::Fused`] (the default, and the only choice without the `burn-oracle` feature)
//!   they run the hand-fused host kernels of [`crate::fused_nets`]; with the feature's
//!   `Kernels::Burn` they run the burn implementations of `crate::oracle` (Flex CPU).
//!
//! Actor (SPEC §5): `obs → 128 → ReLU → 128 → ReLU`, heads μ and ρ (`128 → 2` each),
//! `log σ = clamp(ρ, −20, 2)`, `u = μ + σ·ε`, `a = tanh u`,
//! `log π = Σ[−ε²/2 − log σ − ½ log 2π] − Σ 2(log 2 − u − softplus(−2u))`.
//! (`(u−μ)²/2σ² = ε²/2` exactly, and its gradient through μ and σ is zero either way.)
//! Critic: `[o_joint | a_joint] → 256 → ReLU → 256 → ReLU → 1`.

pub use crate::dense::Kernels;
use crate::fused_nets;
#[cfg(feature = "burn-oracle")]
use crate::oracle;
use crate::rng::unit_f64;
use rand_core::RngCore;
use serde::{Deserialize, Serialize};

/// ½·ln(2π).
pub(crate) const HALF_LN_2PI: f32 = 0.918_938_5;

/// A fully connected network's parameters, flat.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct Net {
    /// `(in, out)` of each linear layer, in order.
    pub shapes: Vec<(usize, usize)>,
    /// All weights and biases, layer by layer: `W[in][out]` row-major, then `b[out]`.
    pub params: Vec<f32>,
}

impl Net {
    /// PyTorch's default `nn.Linear` initialisation: `W, b ~ U(−1/√fan_in, 1/√fan_in)`, drawn
    /// layer by layer, weight before bias.
    pub fn pytorch_init<R: RngCore + ?Sized>(shapes: &[(usize, usize)], rng: &mut R) -> Self {
        let total = shapes.iter().map(|&(i, o)| i * o + o).sum();
        let mut params = Vec::with_capacity(total);
        for &(fan_in, out) in shapes {
            let bound = 1.0 / (fan_in as f64).sqrt();
            for _ in 0..fan_in * out + out {
                params.push(((2.0 * unit_f64(rng) - 1.0) * bound) as f32);
            }
        }
        Self {
            shapes: shapes.to_vec(),
            params,
        }
    }

    /// Actor layer shapes for an observation of `obs_dim` and hidden width `hidden`.
    pub fn actor_shapes(obs_dim: usize, hidden: usize) -> Vec<(usize, usize)> {
        vec![
            (obs_dim, hidden),
            (hidden, hidden),
            (hidden, 2),
            (hidden, 2),
        ]
    }

    /// Critic layer shapes for an input of `in_dim` and hidden width `hidden`.
    pub fn critic_shapes(in_dim: usize, hidden: usize) -> Vec<(usize, usize)> {
        vec![(in_dim, hidden), (hidden, hidden), (hidden, 1)]
    }

    /// Number of parameters.
    pub fn len(&self) -> usize {
        self.params.len()
    }

    /// Whether the network has no parameters.
    pub fn is_empty(&self) -> bool {
        self.params.is_empty()
    }

    /// `(weight, bias)` of layer `l`; the weight is `[in][out]` row-major.
    pub fn layer(&self, l: usize) -> (&[f32], &[f32]) {
        let off = self.layer_offset(l);
        let (i, o) = self.shapes[l];
        (
            &self.params[off..off + i * o],
            &self.params[off + i * o..off + i * o + o],
        )
    }

    /// Where layer `l`'s weight starts in [`Net::params`] (its bias follows the weight).
    pub fn layer_offset(&self, l: usize) -> usize {
        self.shapes[..l].iter().map(|&(i, o)| i * o + o).sum()
    }

    /// Polyak averaging `θ' ← (1−τ)θ' + τθ` towards `online`.
    pub fn soft_update_from(&mut self, online: &Net, tau: f32) {
        polyak(&mut self.params, &online.params, tau);
    }

    /// Whether every parameter is finite.
    pub fn is_finite(&self) -> bool {
        crate::simd::all_finite(&self.params)
    }

    /// Whether `other` has the same layer shapes.
    pub fn same_shape(&self, other: &Net) -> bool {
        self.shapes == other.shapes && self.params.len() == other.params.len()
    }
}

/// Which implementation the kernel functions use ([`Kernels`]): the fused host kernels, or with
/// the `burn-oracle` feature burn's, for the tests that compare them.
#[derive(Clone, Debug)]
pub struct Compute {
    kernels: Kernels,
}

impl Compute {
    /// The CPU with the fused host kernels.
    pub fn flex() -> Self {
        Self {
            kernels: Kernels::Fused,
        }
    }

    /// The same device with `kernels` chosen.
    pub fn with_kernels(mut self, kernels: Kernels) -> Self {
        self.kernels = kernels;
        self
    }

    /// The implementation the kernels use.
    pub fn kernels(&self) -> Kernels {
        self.kernels
    }
}

/// Tanh-Gaussian quantities of one sample, on the host (inference paths).
#[inline]
fn squash_log_prob(mu: f32, log_std: f32, eps: f32) -> (f32, f32) {
    let u = mu + log_std.exp() * eps;
    let a = u.tanh();
    let gauss = -0.5 * eps * eps - log_std - HALF_LN_2PI;
    let x = -2.0 * u;
    let softplus = if x > 20.0 { x } else { x.exp().ln_1p() };
    let correction = 2.0 * (std::f32::consts::LN_2 - u - softplus);
    (a, gauss - correction)
}

/// `log π(a|o)` of SPEC §5 for one action dimension pair, given the head outputs and the noise.
/// Host reference of the tensor formula in [`actor_loss_grad`].
pub fn tanh_gaussian_log_prob(mu: [f32; 2], log_std: [f32; 2], u: [f32; 2]) -> f32 {
    (0..2)
        .map(|d| {
            let eps = (u[d] - mu[d]) / log_std[d].exp();
            squash_log_prob(mu[d], log_std[d], eps).1
        })
        .sum()
}

/// Clamp bounds of the actor's log-std head.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LogStdClamp {
    /// Lower bound (−20).
    pub min: f32,
    /// Upper bound (2).
    pub max: f32,
}

/// Runs the actor on `rows` observations and returns `(μ, log σ)` rows of 2, on the host.
fn actor_heads(
    cx: &Compute,
    actor: &Net,
    clamp: LogStdClamp,
    obs: &[f32],
    rows: usize,
    mu: &mut [f32],
    log_std: &mut [f32],
) {
    match cx.kernels {
        Kernels::Fused => fused_nets::actor_heads(actor, clamp, obs, rows, mu, log_std),
        #[cfg(feature = "burn-oracle")]
        Kernels::Burn => oracle::actor_heads(actor, clamp, obs, rows, mu, log_std),
    }
}

/// Stochastic actions and their log-probabilities for `rows` observations (no gradient):
/// `act[r] = tanh(μ + σ·eps[r])`, `logp[r] = log π(act[r] | obs[r])`.
#[allow(clippy::too_many_arguments)]
pub fn actor_sample(
    cx: &Compute,
    actor: &Net,
    clamp: LogStdClamp,
    obs: &[f32],
    rows: usize,
    eps: &[f32],
    act: &mut [f32],
    logp: &mut [f32],
) {
    let mut mu = crate::scratch::Buf::uninit(rows * 2);
    let mut ls = crate::scratch::Buf::uninit(rows * 2);
    actor_heads(cx, actor, clamp, obs, rows, &mut mu, &mut ls);
    let mut u = crate::scratch::Buf::uninit(rows * 2);
    let mut terms = crate::scratch::Buf::uninit(rows * 2);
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

crate::wide_fn! {
    /// The tanh-Gaussian sample of each action value and its log-probability term, over
    /// equal-length slices: `u = μ + e^{log σ}·ε`, `act = tanh u` and
    /// `term = −ε²/2 − log σ − ½ ln 2π − 2(ln 2 − u − softplus(−2u))` (a row's log π is the sum
    /// of its two terms). [`crate::fastmath`]'s functions let the loop vectorise; it agrees with
    /// the scalar [`tanh_gaussian_log_prob`] to rounding (`squash_terms_match_the_scalar_form`).
    pub(crate) fn squash_terms(
        mu: &[f32],
        log_std: &[f32],
        eps: &[f32],
        u: &mut [f32],
        act: &mut [f32],
        terms: &mut [f32],
    ) {
        let n = act.len();
        let (mu, log_std, eps) = (&mu[..n], &log_std[..n], &eps[..n]);
        let (u, terms) = (&mut u[..n], &mut terms[..n]);
        for k in 0..n {
            let uk = mu[k] + crate::fastmath::exp(log_std[k]) * eps[k];
            u[k] = uk;
            act[k] = crate::fastmath::tanh(uk);
            let gauss = -0.5 * eps[k] * eps[k] - log_std[k] - HALF_LN_2PI;
            let correction =
                2.0 * (std::f32::consts::LN_2 - uk - crate::fastmath::softplus(-2.0 * uk));
            terms[k] = gauss - correction;
        }
    }
}

/// Deterministic actions `tanh(μ)` for `rows` observations.
pub fn actor_deterministic(
    cx: &Compute,
    actor: &Net,
    clamp: LogStdClamp,
    obs: &[f32],
    rows: usize,
    act: &mut [f32],
) {
    let mut ls = vec![0.0; rows * 2];
    actor_heads(cx, actor, clamp, obs, rows, act, &mut ls);
    for a in act.iter_mut() {
        *a = a.tanh();
    }
}

/// Q-values of a critic for `rows` inputs `x = [o_joint | a_joint]` (no gradient).
pub fn critic_value(cx: &Compute, critic: &Net, x: &[f32], rows: usize, out: &mut [f32]) {
    match cx.kernels {
        Kernels::Fused => fused_nets::critic_value(critic, x, rows, out),
        #[cfg(feature = "burn-oracle")]
        Kernels::Burn => oracle::critic_value(critic, x, rows, out),
    }
}

/// Critic regression loss `mean((Q(x) − y)²)` and its gradient w.r.t. the critic's parameters.
pub fn critic_loss_grad(
    cx: &Compute,
    critic: &Net,
    x: &[f32],
    y: &[f32],
    rows: usize,
    grads: &mut [f32],
) -> f32 {
    match cx.kernels {
        Kernels::Fused => fused_nets::critic_loss_grad(critic, x, y, rows, grads),
        #[cfg(feature = "burn-oracle")]
        Kernels::Burn => oracle::critic_loss_grad(critic, x, y, rows, grads),
    }
}

/// Everything the actor loss of one agent needs besides the networks.
pub struct ActorLossInputs<'a> {
    /// The agent's observations, `rows × obs_dim`.
    pub obs: &'a [f32],
    /// Reparameterisation noise, `rows × 2`.
    pub eps: &'a [f32],
    /// Critic input columns before the agent's action: `[o_joint | a_0..a_{i-1}]`.
    pub left: &'a [f32],
    /// Width of `left`.
    pub left_cols: usize,
    /// Critic input columns after the agent's action: `[a_{i+1}..]` (may be empty).
    pub right: &'a [f32],
    /// Width of `right`.
    pub right_cols: usize,
    /// Batch rows.
    pub rows: usize,
    /// The agent's current temperature α.
    pub alpha: f32,
}

/// Outputs of [`actor_loss_grad`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActorLossOut {
    /// `mean(α·log π − min(Q1, Q2))`.
    pub loss: f32,
    /// `mean(log π)` of the resampled actions (−entropy estimate).
    pub mean_logp: f32,
}

/// The actor loss of SPEC §5 step 2 and its gradient w.r.t. the actor's parameters. The critics
/// are constants (no parameter gradients), but the gradient flows through their action input.
pub fn actor_loss_grad(
    cx: &Compute,
    actor: &Net,
    clamp: LogStdClamp,
    critics: [&Net; 2],
    inp: &ActorLossInputs<'_>,
    grads: &mut [f32],
) -> ActorLossOut {
    match cx.kernels {
        Kernels::Fused => fused_nets::actor_loss_grad(actor, clamp, critics, inp, grads),
        #[cfg(feature = "burn-oracle")]
        Kernels::Burn => oracle::actor_loss_grad(actor, clamp, critics, inp, grads),
    }
}

/// FLOPs of one forward pass of `net` on one row (2·in·out per layer).
pub fn forward_flops_per_row(net: &Net) -> f64 {
    net.shapes.iter().map(|&(i, o)| 2.0 * (i * o) as f64).sum()
}

crate::wide_fn! {
    /// `target ← (1 − τ)·target + τ·online`, element by element.
    fn polyak(target: &mut [f32], online: &[f32], tau: f32) {
        for (t, &s) in target.iter_mut().zip(online) {
            *t = (1.0 - tau) * *t + tau * s;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{stream_rng, Stream};

    #[test]
    fn log_prob_matches_t4() {
        // SPEC §12 T4: μ = (0, 0.3), log σ = (0, −1), u = (0.5, −0.2).
        let lp = tanh_gaussian_log_prob([0.0, 0.3], [0.0, -1.0], [0.5, -0.2]);
        assert!((lp as f64 - -1.606_543_921_2).abs() < 1e-5, "{lp}");
        let (a0, _) = squash_log_prob(0.0, 0.0, 0.5);
        assert!((a0 as f64 - 0.462_117_157_3).abs() < 1e-6);
    }

    /// The vectorised sample and log-probability against the same formulas in f64, over means,
    /// log-σ and noise that cover both branches of every fast function. The bound grows with
    /// `|σ·ε|` because `fastmath::exp`'s relative error (below 3e-7) moves `u` by that much
    /// times it; libm's `expf` (the scalar form before) moved it by about a fifth of that.
    #[test]
    fn squash_terms_match_f64() {
        let mut rng = stream_rng(4, Stream::Learner);
        let n = 20_000;
        let mu: Vec<f32> = (0..n)
            .map(|_| 4.0 * crate::rng::uniform_pm1(&mut rng))
            .collect();
        let ls: Vec<f32> = (0..n)
            .map(|_| -10.0 + 12.0 * crate::rng::unit_f64(&mut rng) as f32)
            .collect();
        let mut eps = vec![0.0f32; n];
        crate::rng::fill_normal(&mut rng, &mut eps);
        let (mut u, mut act, mut terms) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        squash_terms(&mu, &ls, &eps, &mut u, &mut act, &mut terms);
        for k in 0..n {
            let (m, l, e) = (f64::from(mu[k]), f64::from(ls[k]), f64::from(eps[k]));
            let su = l.exp() * e;
            let uk = m + su;
            let want_act = uk.tanh();
            let softplus = (-2.0 * uk).max(0.0) + (-(2.0 * uk).abs()).exp().ln_1p();
            let want_term = -0.5 * e * e
                - l
                - 0.5 * (2.0 * std::f64::consts::PI).ln()
                - 2.0 * (std::f64::consts::LN_2 - uk - softplus);
            let du = 4e-7 * su.abs() + 1e-7 * uk.abs();
            let got_act = f64::from(act[k]);
            assert!(
                (got_act - want_act).abs() <= 2e-7 + du,
                "act {got_act} against {want_act}"
            );
            let got_term = f64::from(terms[k]);
            assert!(
                (got_term - want_term).abs() <= 2e-6 * want_term.abs().max(1.0) + 2.0 * du,
                "term {got_term} against {want_term}"
            );
        }
    }

    #[test]
    fn pytorch_init_bounds_and_layout() {
        let mut rng = stream_rng(0, Stream::Exploration);
        let net = Net::pytorch_init(&Net::critic_shapes(60, 256), &mut rng);
        assert_eq!(net.len(), 60 * 256 + 256 + 256 * 256 + 256 + 256 + 1);
        let (w0, b0) = net.layer(0);
        let bound0 = 1.0 / 60f32.sqrt();
        assert!(w0.iter().chain(b0).all(|x| x.abs() <= bound0));
        let (w1, _) = net.layer(1);
        let bound1 = 1.0 / 256f32.sqrt();
        assert!(w1.iter().all(|x| x.abs() <= bound1));
        // Uniform on [−b, b]: the max magnitude over 65k draws is within 0.1% of b.
        let max1 = w1.iter().fold(0.0f32, |m, x| m.max(x.abs()));
        assert!(max1 > 0.999 * bound1);
    }

    #[test]
    fn soft_update_is_polyak() {
        let mut target = Net {
            shapes: vec![(1, 1)],
            params: vec![1.0, 2.0],
        };
        let online = Net {
            shapes: vec![(1, 1)],
            params: vec![3.0, -2.0],
        };
        target.soft_update_from(&online, 0.01);
        assert!((target.params[0] - (0.99 * 1.0 + 0.01 * 3.0)).abs() < 1e-7);
        assert!((target.params[1] - (0.99 * 2.0 - 0.01 * 2.0)).abs() < 1e-7);
    }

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
        let cx = Compute::flex();
        let mut rng = stream_rng(5, Stream::Learner);
        let critic = Net::pytorch_init(&Net::critic_shapes(3, 4), &mut rng);
        let x = [0.3f32, -0.7, 1.1, -0.2, 0.5, 0.9];
        let y = [0.25f32, -0.5];
        let mut q = [0.0f32; 2];
        critic_value(&cx, &critic, &x, 2, &mut q);
        for r in 0..2 {
            let want = plain_forward(&critic, &x[r * 3..r * 3 + 3], 2, 2)[0];
            assert!((q[r] - want).abs() < 1e-5, "{} vs {want}", q[r]);
        }
        let mut grads = vec![0.0f32; critic.len()];
        let loss = critic_loss_grad(&cx, &critic, &x, &y, 2, &mut grads);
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
        let fused = Compute::flex();
        assert_eq!(fused.kernels(), Kernels::Fused);
        let burn = Compute::flex().with_kernels(Kernels::Burn);
        assert_eq!(burn.kernels(), Kernels::Burn);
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
                .map(|_| (2.0 * unit_f64(rng) - 1.0) as f32 * 1.5)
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
        for (cx, out) in [&fused, &burn].into_iter().zip(q.iter_mut()) {
            critic_value(cx, &critics[0], &x, rows, out);
        }
        close(&q[0], &q[1], 1e-5, "critic value");

        let mut g = [vec![0.0; critics[0].len()], vec![0.0; critics[0].len()]];
        let mut loss = [0.0f32; 2];
        for ((cx, out), l) in [&fused, &burn].into_iter().zip(g.iter_mut()).zip(&mut loss) {
            *l = critic_loss_grad(cx, &critics[0], &x, &y, rows, out);
        }
        close(&loss[..1], &loss[1..], 1e-5, "critic loss");
        close(&g[0], &g[1], 1e-4, "critic gradient");

        let mut act = [vec![0.0; rows * 2], vec![0.0; rows * 2]];
        let mut logp = [vec![0.0; rows], vec![0.0; rows]];
        for ((cx, a), lp) in [&fused, &burn]
            .into_iter()
            .zip(act.iter_mut())
            .zip(logp.iter_mut())
        {
            actor_sample(cx, &actor, clamp, &obs, rows, &eps, a, lp);
        }
        close(&act[0], &act[1], 1e-5, "sampled action");
        close(&logp[0], &logp[1], 1e-5, "log-probability");
        for (cx, a) in [&fused, &burn].into_iter().zip(act.iter_mut()) {
            actor_deterministic(cx, &actor, clamp, &obs, rows, a);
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
        let mut out = Vec::new();
        for (cx, grads) in [&fused, &burn].into_iter().zip(ga.iter_mut()) {
            out.push(actor_loss_grad(
                cx,
                &actor,
                clamp,
                [&critics[0], &critics[1]],
                &inp,
                grads,
            ));
        }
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

//! Hand-fused host versions of the actor and critic kernels of [`crate::nn`]: the same
//! functions of the same host slices, computed with [`crate::kernels::dense`] instead of burn.
//!
//! The networks are small (256 rows × 256 units), so in burn each bias add, ReLU, clamp, the
//! tanh-Gaussian terms and every backward pass of them is its own pass with a fresh
//! allocation, and the parameters are copied into tensors on every call. Here the parameters
//! are read in place, each layer is one matrix product plus one pass, and the gradients are
//! written out by hand from SPEC §5:
//!
//! * critic: `q = W₂ᵀ relu(W₁ᵀ relu(W₀ᵀ x + b₀) + b₁) + b₂`, loss `mean((q − y)²)`;
//! * actor: `u = μ + e^{log σ}·ε`, `a = tanh u`,
//!   `log π = Σ[−ε²/2 − log σ − ½ ln 2π] − Σ 2(ln 2 − u − softplus(−2u))`, so
//!   `∂ log π/∂u = 2 − 4σ(−2u)` and `∂ log π/∂ log σ = −1` (ε is the fixed noise);
//! * actor loss `mean(α log π − min(Q₁, Q₂))`: the gradient reaches the actor through the
//!   chosen critic's action input, `∂q/∂a = (relu' ⊙ (relu' ⊙ ∂q/∂h₂)·W₁ᵀ)·W₀[a rows]ᵀ`, of
//!   which only the agent's two action columns are computed, and each critic's only on the rows
//!   where it is the minimum.
//!
//! `nn`'s tests check these against the burn oracle and against plain f64 computations.

use crate::kernels::dense::{
    linear, linear_heads, linear_input_grad, linear_param_grads, matmul, scale_by_activation_slope,
    Stored,
};
use crate::kernels::scratch::{Buf, RowList};
use crate::nn::actor::{squash_terms, ActorLossInputs, ActorLossOut, LogStdClamp};
use crate::nn::mlp::Net;

/// ReLU as an activation of slope 0.
const RELU: Option<f32> = Some(0.0);

/// Mutable `(weight, bias)` gradient slices of layer `l` in a flat gradient vector.
fn layer_grads<'g>(net: &Net, grads: &'g mut [f32], l: usize) -> (&'g mut [f32], &'g mut [f32]) {
    let (i, o) = net.shapes[l];
    let (w, rest) = grads[net.layer_offset(l)..].split_at_mut(i * o);
    (w, &mut rest[..o])
}

/// The two ReLU hidden layers both networks start with, on `rows` rows of `x`.
struct Trunk {
    h1: Buf,
    h2: Buf,
}

impl Trunk {
    fn forward(net: &Net, x: &[f32], rows: usize) -> Self {
        let (s0, s1) = (net.shapes[0], net.shapes[1]);
        let mut h1 = Buf::uninit(rows * s0.1);
        linear(&mut h1, x, rows, net.layer(0), s0, RELU);
        let mut h2 = Buf::uninit(rows * s1.1);
        linear(&mut h2, &h1, rows, net.layer(1), s1, RELU);
        Self { h1, h2 }
    }

    /// Back from the gradient at `h2` (consumed) through both ReLU layers: the trunk's parameter
    /// gradients (when `grads` is given) and the gradient at the first layer's pre-activation,
    /// from which a caller reaches the input (`d_x = d_z1·W₀ᵀ`, or some of its columns).
    fn backward(
        &self,
        net: &Net,
        x: &[f32],
        rows: usize,
        mut d_h2: Buf,
        mut grads: Option<&mut [f32]>,
    ) -> Buf {
        let (s0, s1) = (net.shapes[0], net.shapes[1]);
        scale_by_activation_slope(&mut d_h2, &self.h2, 0.0);
        if let Some(g) = grads.as_deref_mut() {
            linear_param_grads(layer_grads(net, g, 1), &self.h1, &d_h2, rows, s1);
        }
        let mut d_z1 = Buf::uninit(rows * s1.0);
        linear_input_grad(&mut d_z1, &d_h2, net.layer(1).0, rows, s1);
        scale_by_activation_slope(&mut d_z1, &self.h1, 0.0);
        if let Some(g) = grads {
            linear_param_grads(layer_grads(net, g, 0), x, &d_z1, rows, s0);
        }
        d_z1
    }
}

/// `(μ, log σ)` of the actor, rows of 2, with the log-σ head clamped.
pub fn actor_heads(
    actor: &Net,
    clamp: LogStdClamp,
    obs: &[f32],
    rows: usize,
    mu: &mut [f32],
    log_std: &mut [f32],
) {
    let trunk = Trunk::forward(actor, obs, rows);
    linear_heads(
        (mu, log_std),
        &trunk.h2,
        rows,
        actor.layer(2),
        actor.layer(3),
        actor.shapes[2].0,
    );
    for v in &mut log_std[..rows * 2] {
        *v = v.clamp(clamp.min, clamp.max);
    }
}

/// Q-values of a critic for `rows` inputs.
pub fn critic_value(critic: &Net, x: &[f32], rows: usize, out: &mut [f32]) {
    let trunk = Trunk::forward(critic, x, rows);
    linear(
        out,
        &trunk.h2,
        rows,
        critic.layer(2),
        critic.shapes[2],
        None,
    );
}

/// Critic regression loss `mean((Q(x) − y)²)` and its gradient.
pub fn critic_loss_grad(critic: &Net, x: &[f32], y: &[f32], rows: usize, grads: &mut [f32]) -> f32 {
    let trunk = Trunk::forward(critic, x, rows);
    let mut q = Buf::uninit(rows);
    linear(
        &mut q,
        &trunk.h2,
        rows,
        critic.layer(2),
        critic.shapes[2],
        None,
    );
    let mut loss = 0.0f64;
    let scale = 2.0 / rows as f32;
    for (qr, &yr) in q.iter_mut().zip(y) {
        let diff = *qr - yr;
        loss += f64::from(diff * diff);
        *qr = scale * diff;
    }
    let s2 = critic.shapes[2];
    linear_param_grads(layer_grads(critic, grads, 2), &trunk.h2, &q, rows, s2);
    let mut d_h2 = Buf::uninit(rows * s2.0);
    linear_input_grad(&mut d_h2, &q, critic.layer(2).0, rows, s2);
    trunk.backward(critic, x, rows, d_h2, Some(grads));
    (loss / rows as f64) as f32
}

/// `σ(z)` without overflow.
#[inline(always)]
fn sigmoid(z: f32) -> f32 {
    let e = crate::kernels::fastmath::exp(-z.abs());
    if z >= 0.0 {
        1.0 / (1.0 + e)
    } else {
        e / (1.0 + e)
    }
}

/// The forward values [`squash_backward`] reads, each `rows × 2`.
struct SquashBack<'a> {
    d_act: &'a [f32],
    act: &'a [f32],
    u: &'a [f32],
    raw_ls: &'a [f32],
    ls: &'a [f32],
    eps: &'a [f32],
}

crate::wide_fn! {
    /// Back through the tanh-Gaussian sample to the heads: `∂/∂u = ∂/∂a·(1 − a²) +
    /// ∂/∂log π·(2 − 4σ(−2u))`, `∂/∂μ = ∂/∂u`, `∂/∂log σ = ∂/∂u·σ·ε − ∂/∂log π` inside the
    /// clamp `[lo, hi]` and 0 outside; over equal-length slices, so that it vectorises.
    fn squash_backward(
        f: SquashBack<'_>,
        d_logp: f32,
        lo: f32,
        hi: f32,
        d_mu: &mut [f32],
        d_ls: &mut [f32],
    ) {
        let n = d_mu.len();
        let (d_act, act, u) = (&f.d_act[..n], &f.act[..n], &f.u[..n]);
        let (raw_ls, ls, eps) = (&f.raw_ls[..n], &f.ls[..n], &f.eps[..n]);
        let d_ls = &mut d_ls[..n];
        for k in 0..n {
            let d_u = d_act[k] * (1.0 - act[k] * act[k])
                + d_logp * (2.0 - 4.0 * sigmoid(-2.0 * u[k]));
            d_mu[k] = d_u;
            let inside = raw_ls[k] >= lo && raw_ls[k] <= hi;
            let through = d_u * crate::kernels::fastmath::exp(ls[k]) * eps[k] - d_logp;
            d_ls[k] = if inside { through } else { 0.0 };
        }
    }
}

/// The actor loss of SPEC §5 step 2 and its gradient with respect to the actor's parameters;
/// the critics are constants reached through their action input.
pub fn actor_loss_grad(
    actor: &Net,
    clamp: LogStdClamp,
    critics: [&Net; 2],
    inp: &ActorLossInputs<'_>,
    grads: &mut [f32],
) -> ActorLossOut {
    let rows = inp.rows;
    let trunk = Trunk::forward(actor, inp.obs, rows);
    let (mut mu, mut raw_ls) = (Buf::uninit(rows * 2), Buf::uninit(rows * 2));
    linear_heads(
        (&mut mu, &mut raw_ls),
        &trunk.h2,
        rows,
        actor.layer(2),
        actor.layer(3),
        actor.shapes[2].0,
    );

    // The squashed sample, its log-probability, and the critics' input [left | a | right].
    let width = inp.left_cols + 2 + inp.right_cols;
    let mut x = Buf::uninit(rows * width);
    let (mut u, mut act) = (Buf::uninit(rows * 2), Buf::uninit(rows * 2));
    let mut ls = Buf::uninit(rows * 2);
    for (l, &raw) in ls.iter_mut().zip(&raw_ls[..rows * 2]) {
        *l = raw.clamp(clamp.min, clamp.max);
    }
    let mut terms = Buf::uninit(rows * 2);
    squash_terms(&mu, &ls, &inp.eps[..rows * 2], &mut u, &mut act, &mut terms);
    let mut logp = Buf::uninit(rows);
    for r in 0..rows {
        let row = &mut x[r * width..][..width];
        row[..inp.left_cols].copy_from_slice(&inp.left[r * inp.left_cols..][..inp.left_cols]);
        row[inp.left_cols..inp.left_cols + 2].copy_from_slice(&act[2 * r..2 * r + 2]);
        row[inp.left_cols + 2..]
            .copy_from_slice(&inp.right[r * inp.right_cols..][..inp.right_cols]);
        logp[r] = terms[2 * r] + terms[2 * r + 1];
    }

    // Both critics forward; the loss picks the smaller value per row.
    let [c1, c2] = critics;
    let trunks = [Trunk::forward(c1, &x, rows), Trunk::forward(c2, &x, rows)];
    let mut q = [Buf::uninit(rows), Buf::uninit(rows)];
    for ((c, t), q) in [c1, c2].iter().zip(&trunks).zip(q.iter_mut()) {
        linear(q, &t.h2, rows, c.layer(2), c.shapes[2], None);
    }
    let inv_rows = 1.0 / rows as f32;
    let (mut loss, mut sum_logp) = (0.0f64, 0.0f64);
    // Gradient of the loss at each critic's output: −1/rows where that critic is the minimum.
    let mut d_q = [Buf::zeroed(rows), Buf::zeroed(rows)];
    for r in 0..rows {
        let first = q[0][r] <= q[1][r];
        let min_q = if first { q[0][r] } else { q[1][r] };
        d_q[usize::from(!first)][r] = -inv_rows;
        loss += f64::from(inp.alpha * logp[r] - min_q);
        sum_logp += f64::from(logp[r]);
    }

    // ∂loss/∂a through each critic's two action columns. A row's gradient flows through the
    // critic that is its minimum only (the other's ∂loss/∂q is 0, and so is everything behind
    // it), so each critic runs its backward pass on its own rows alone: one critic backward per
    // row instead of two, the same values.
    let mut d_act = Buf::zeroed(rows * 2);
    let mut own = RowList::new();
    for (which, (c, t)) in [c1, c2].iter().zip(&trunks).enumerate() {
        own.clear();
        own.extend((0..rows).filter(|&r| d_q[which][r] != 0.0));
        let n = own.len();
        if n == 0 {
            continue;
        }
        let gather = |h: &[f32]| -> Buf {
            let w = h.len() / rows;
            let mut out = Buf::uninit(n * w);
            for (dst, &r) in out.chunks_exact_mut(w).zip(own.iter()) {
                dst.copy_from_slice(&h[r * w..(r + 1) * w]);
            }
            out
        };
        let compact = Trunk {
            h1: gather(&t.h1),
            h2: gather(&t.h2),
        };
        let mut d_q_own = Buf::uninit(n);
        for (d, &r) in d_q_own.iter_mut().zip(own.iter()) {
            *d = d_q[which][r];
        }
        let s2 = c.shapes[2];
        let mut d_h2 = Buf::uninit(n * s2.0);
        linear_input_grad(&mut d_h2, &d_q_own, c.layer(2).0, n, s2);
        // No parameter gradients, so the trunk's input is not read.
        let d_z1 = compact.backward(c, &[], n, d_h2, None);
        let (fan_in, fan_out) = c.shapes[0];
        debug_assert_eq!(fan_in, width);
        // Rows left_cols, left_cols+1 of W₀ ([in][out]) are the action's: d_a = d_z1·W₀[a]ᵀ.
        let w_act = &c.layer(0).0[inp.left_cols * fan_out..][..2 * fan_out];
        let mut d_act_own = Buf::uninit(n * 2);
        matmul(
            &mut d_act_own,
            &d_z1,
            Stored::AsIs,
            w_act,
            Stored::Transposed,
            (n, fan_out, 2),
            false,
        );
        for (k, &r) in own.iter().enumerate() {
            d_act[2 * r] += d_act_own[2 * k];
            d_act[2 * r + 1] += d_act_own[2 * k + 1];
        }
    }

    // Back through the squashing to the heads.
    let d_logp = inp.alpha * inv_rows;
    let (mut d_mu, mut d_ls) = (Buf::uninit(rows * 2), Buf::uninit(rows * 2));
    squash_backward(
        SquashBack {
            d_act: &d_act,
            act: &act,
            u: &u,
            raw_ls: &raw_ls[..rows * 2],
            ls: &ls,
            eps: &inp.eps[..rows * 2],
        },
        d_logp,
        clamp.min,
        clamp.max,
        &mut d_mu,
        &mut d_ls,
    );
    let (s2, s3) = (actor.shapes[2], actor.shapes[3]);
    linear_param_grads(layer_grads(actor, grads, 2), &trunk.h2, &d_mu, rows, s2);
    linear_param_grads(layer_grads(actor, grads, 3), &trunk.h2, &d_ls, rows, s3);
    let mut d_h2 = Buf::uninit(rows * s2.0);
    linear_input_grad(&mut d_h2, &d_mu, actor.layer(2).0, rows, s2);
    matmul(
        &mut d_h2,
        &d_ls,
        Stored::AsIs,
        actor.layer(3).0,
        Stored::Transposed,
        (rows, s3.1, s3.0),
        true,
    );
    trunk.backward(actor, inp.obs, rows, d_h2, Some(grads));
    ActorLossOut {
        loss: (loss / rows as f64) as f32,
        mean_logp: (sum_logp / rows as f64) as f32,
    }
}

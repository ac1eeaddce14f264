//! Hand-fused CPU kernels of the world-model ensemble: forward pass, §6 loss and its gradient,
//! written out on host buffers around one matrix-product routine.
//!
//! # Why
//! The ensemble's networks are small (512 rows × 200 units), so in burn every element-wise
//! operation of the graph (bias add, LeakyReLU, the two softplus of the clamp, the NLL terms and
//! each of their backward passes) is its own pass over memory with a fresh allocation, and those
//! passes cost about as much as the matrix products (`results/bench/README.md`, "Where the time
//! goes"). Here the same computation runs as
//!
//! * the matrix products, through the `gemm` crate (the kernels burn-flex itself calls);
//! * the bias and the LeakyReLU applied in one pass over the product, and the activation's
//!   derivative read back from the stored output (it has the sign of its input, so no
//!   pre-activation needs keeping);
//! * one pass over the head output that computes the clamp, the loss and the loss gradient
//!   together, writing the gradient over the output it read.
//!
//! Members run one after the other on preallocated buffers ([`Workspace`]), so a training step
//! allocates nothing. The arithmetic is the §6 definition, not burn's: results agree with the
//! burn path to rounding (tested in `mambpo::model` against it and against an f64 reference), not
//! bit for bit.
//!
//! # Layout
//! Parameters are the host vectors of [`crate::mambpo::model::WorldModel::parameters`] for one shard:
//! `[w_0, b_0, …, w_head, b_head]`, weights `[members, in, out]` row-major, biases
//! `[members, out]`. The head's `2·T` output columns are `[mean of o' − o | r (T) | raw log-var
//! (T)]` with `T = D_o + 1`.

use crate::kernels::dense::{linear, matmul, scale_by_activation_slope, sum_rows, Stored};
use crate::kernels::fastmath;

/// Upper bound of the soft log-variance clamp (SPEC §6, `max_logvar`).
pub const LOG_VAR_MAX: f32 = -2.0;
/// Lower bound of the soft log-variance clamp (SPEC §6, `min_logvar`).
pub const LOG_VAR_MIN: f32 = -5.0;
/// Negative slope of the hidden activations (LeakyReLU, not swish: SPEC §6).
pub const LEAKY_SLOPE: f64 = 0.01;

/// SPEC T3: raw log-variances and their soft-clamped values (both implementations test it).
#[cfg(test)]
pub(crate) const T3_CLAMP: [(f32, f32); 6] = [
    (-10.0, -4.993287),
    (-5.0, -4.330851),
    (-3.5, -3.460102),
    (-2.0, -2.598224),
    (0.0, -2.071943),
    (5.0, -1.952281),
];

/// The dimensions of one member's network.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Net {
    /// `(fan_in, fan_out)` per layer, the combined head last.
    pub shapes: Vec<(usize, usize)>,
    /// Joint-observation dimension D_o (the residual part of the mean).
    pub obs_dim: usize,
}

impl Net {
    /// Width of the prediction target `[o' | r]`, `T = D_o + 1`.
    pub fn target_dim(&self) -> usize {
        self.obs_dim + 1
    }

    fn input_dim(&self) -> usize {
        self.shapes[0].0
    }

    fn hidden_layers(&self) -> usize {
        self.shapes.len() - 1
    }

    /// Member `m`'s weight `[in, out]` and bias `[out]` of layer `l`.
    fn layer<'p>(&self, params: &'p [Vec<f32>], l: usize, m: usize) -> (&'p [f32], &'p [f32]) {
        let (i, o) = self.shapes[l];
        (
            &params[2 * l][m * i * o..][..i * o],
            &params[2 * l + 1][m * o..][..o],
        )
    }
}

/// Buffers of one member's forward and backward pass, reused from step to step. They hold at
/// least the current call's rows; only their first `rows × width` values are read.
#[derive(Debug, Clone, Default)]
pub struct Workspace {
    /// Post-activation output of every hidden layer, `[rows, fan_out]`.
    hidden: Vec<Vec<f32>>,
    /// Head output, then (in training) the loss gradient with respect to it, `[rows, 2T]`.
    head: Vec<f32>,
    /// Gradients with respect to a hidden layer's output: the current and the next one down.
    grad: [Vec<f32>; 2],
}

impl Workspace {
    /// Sizes the forward buffers for `rows` rows (and, for training, the gradient buffers). The
    /// buffers only grow, so a workspace reused for row counts that vary from call to call (the
    /// rollouts' per-member groups) allocates only when a call needs more than any before it.
    fn fit(&mut self, net: &Net, rows: usize, training: bool) {
        let layers = net.hidden_layers();
        self.hidden.resize_with(layers, Vec::new);
        for (h, &(_, o)) in self.hidden.iter_mut().zip(&net.shapes[..layers]) {
            grow(h, rows * o);
        }
        grow(&mut self.head, rows * net.shapes[layers].1);
        if training {
            let widest = net.shapes.iter().map(|s| s.1).max().unwrap_or(0);
            for g in &mut self.grad {
                grow(g, rows * widest);
            }
        }
    }
}

/// Lengthens `v` to at least `len` values (new ones zero); never shortens it.
fn grow(v: &mut Vec<f32>, len: usize) {
    if v.len() < len {
        v.resize(len, 0.0);
    }
}

thread_local! {
    /// The prediction workspace of this thread, reused from call to call.
    static PREDICT_WORKSPACE: std::cell::RefCell<Workspace> =
        std::cell::RefCell::new(Workspace::default());
}

/// Member `m`'s forward pass on `x` (`[rows, in]`): the hidden activations and the raw head
/// output, left in `ws`.
fn forward(net: &Net, params: &[Vec<f32>], m: usize, x: &[f32], rows: usize, ws: &mut Workspace) {
    let layers = net.hidden_layers();
    for l in 0..=layers {
        let (fan_in, fan_out) = net.shapes[l];
        let (w, b) = net.layer(params, l, m);
        let (done, rest) = ws.hidden.split_at_mut(l);
        let input: &[f32] = if l == 0 { x } else { &done[l - 1] };
        let out: &mut [f32] = if l < layers {
            &mut rest[0]
        } else {
            &mut ws.head
        };
        let slope = (l < layers).then_some(LEAKY_SLOPE as f32);
        linear(out, input, rows, (w, b), (fan_in, fan_out), slope);
    }
}

/// The soft clamp `lv = MIN + softplus(MAX − softplus(MAX − raw) − MIN)`, with `e^{−lv}` and
/// `d lv / d raw`, from one exponential and one logarithm.
///
/// With `a = MAX − raw`, `c = MAX − MIN − softplus(a)` and `K = e^{MAX−MIN}`:
/// `e^c = K / (1 + e^a)`, so `lv = MIN + ln(1 + e^c)`, `e^{−lv} = e^{−MIN} / (1 + e^c)` and
/// `d lv / d raw = σ(c)·σ(a)`, where `σ(a) = e^a / (1 + e^a)` and `σ(c) = e^c / (1 + e^c)`.
/// `e^a` is formed from `e^{−|a|} ≤ 1` so that nothing overflows; `e^c` always lies in
/// `(0, K)`.
/// The exponential and the logarithm are [`crate::kernels::fastmath`]'s, so the loops over the head
/// output vectorise.
#[inline(always)]
fn clamp(raw: f32) -> (f32, f32, f32) {
    let k = (LOG_VAR_MAX - LOG_VAR_MIN).exp();
    let a = LOG_VAR_MAX - raw;
    let e = fastmath::exp(-a.abs());
    let (exp_c, sigma_a) = if a >= 0.0 {
        // e^a = 1/e: K/(1 + 1/e) = K·e/(1 + e); σ(a) = 1/(1 + e).
        (k * e / (1.0 + e), 1.0 / (1.0 + e))
    } else {
        (k / (1.0 + e), e / (1.0 + e))
    };
    // `ln(1 + e^c)` rather than `ln_1p(e^c)`: glibc's `log1pf` costs several times `logf`,
    // and here the sum is added to MIN = −5, so the rounding of `1 + e^c` (relative 2⁻²⁴) moves
    // `lv` by less than a quarter of its own last place.
    let lv = LOG_VAR_MIN + fastmath::ln(1.0 + exp_c);
    let precision = (-LOG_VAR_MIN).exp() / (1.0 + exp_c);
    let sigma_c = exp_c / (1.0 + exp_c);
    (lv, precision, sigma_c * sigma_a)
}

/// Turns the raw head output `[rows, 2T]` into `(mean, clamped log-variance)` rows of `T`, with
/// the residual `o` (the first D_o columns of `x`) added to the mean.
fn read_prediction(net: &Net, head: &[f32], x: &[f32], mean: &mut [f32], log_var: &mut [f32]) {
    prediction_rows(head, x, mean, log_var, net.obs_dim, net.input_dim());
}

crate::wide_fn! {
    /// The rows of [`read_prediction`]: `T = D_o + 1` values per row, the observation's first
    /// (with its residual), the reward's last.
    fn prediction_rows(
        head: &[f32],
        x: &[f32],
        mean: &mut [f32],
        log_var: &mut [f32],
        obs_dim: usize,
        d_in: usize,
    ) {
        let t = obs_dim + 1;
        let rows = mean.chunks_exact_mut(t).zip(log_var.chunks_exact_mut(t));
        for (r, (out, (mean, log_var))) in head.chunks_exact(2 * t).zip(rows).enumerate() {
            let obs = &x[r * d_in..][..obs_dim];
            let (delta, raw) = out.split_at(t);
            for ((m, &d), &o) in mean[..obs_dim].iter_mut().zip(delta).zip(obs) {
                *m = d + o;
            }
            mean[obs_dim] = delta[obs_dim] + 0.0;
            for (lv, &z) in log_var.iter_mut().zip(raw) {
                *lv = clamp(z).0;
            }
        }
    }
}

/// Member `m`'s prediction on `rows` rows of `x`: means and clamped log-variances, `[rows, T]`
/// each. The activations go through this thread's reused workspace; the outputs are the call's
/// own.
pub fn predict(
    net: &Net,
    params: &[Vec<f32>],
    m: usize,
    x: &[f32],
    rows: usize,
) -> (Vec<f32>, Vec<f32>) {
    let t = net.target_dim();
    let (mut mean, mut log_var) = (vec![0.0; rows * t], vec![0.0; rows * t]);
    if rows > 0 {
        PREDICT_WORKSPACE.with_borrow_mut(|ws| {
            ws.fit(net, rows, false);
            forward(net, params, m, x, rows, ws);
            read_prediction(net, &ws.head, x, &mut mean, &mut log_var);
        });
    }
    (mean, log_var)
}

/// Member `m`'s §6 loss on one batch, `mean over rows and T dims of (μ − y)²·e^{−lv} + lv`, with
/// its gradient written into member `m`'s slices of `grads` (same layout as `params`,
/// overwritten).
#[allow(clippy::too_many_arguments)]
pub fn loss_and_gradient(
    net: &Net,
    params: &[Vec<f32>],
    m: usize,
    x: &[f32],
    y: &[f32],
    rows: usize,
    ws: &mut Workspace,
    grads: &mut [Vec<f32>],
) -> f64 {
    ws.fit(net, rows, true);
    forward(net, params, m, x, rows, ws);
    let t = net.target_dim();
    let d_in = net.input_dim();
    let scale = 1.0 / (rows * t) as f32;

    // The loss and its gradient with respect to the head output, over the output in place; the
    // loss terms go to a temporary and are summed in f64 after the (vectorised) pass.
    let mut terms = crate::kernels::scratch::Buf::uninit(rows * t);
    let head = &mut ws.head[..rows * 2 * t];
    loss_rows(head, x, y, &mut terms, net.obs_dim, d_in, scale);
    let loss = terms.iter().map(|&v| f64::from(v)).sum::<f64>() / (rows * t) as f64;

    // Backward, head first. `grad[0]` holds the gradient with respect to the current layer's
    // output (after the activation), `grad[1]` receives the one below.
    let layers = net.hidden_layers();
    for l in (0..=layers).rev() {
        let (fan_in, fan_out) = net.shapes[l];
        let (w, _) = net.layer(params, l, m);
        let [upstream, below] = &mut ws.grad;
        let d_out: &mut [f32] = if l == layers {
            &mut ws.head[..rows * fan_out]
        } else {
            // Through the LeakyReLU: its output has the sign of its input.
            let d = &mut upstream[..rows * fan_out];
            scale_by_activation_slope(d, &ws.hidden[l], LEAKY_SLOPE as f32);
            d
        };
        let input: &[f32] = if l == 0 { x } else { &ws.hidden[l - 1] };
        let (gw, gb) = grads.split_at_mut(2 * l + 1);
        let gw = &mut gw[2 * l][m * fan_in * fan_out..][..fan_in * fan_out];
        let gb = &mut gb[0][m * fan_out..][..fan_out];
        matmul(
            gw,
            input,
            Stored::Transposed,
            d_out,
            Stored::AsIs,
            (fan_in, rows, fan_out),
            false,
        );
        sum_rows(d_out, gb);
        if l > 0 {
            matmul(
                &mut below[..rows * fan_in],
                d_out,
                Stored::AsIs,
                w,
                Stored::Transposed,
                (rows, fan_out, fan_in),
                false,
            );
            std::mem::swap(upstream, below);
        }
    }
    loss
}

crate::wide_fn! {
    /// The §6 loss pass over the head output `[rows, 2T]`: each value's loss term
    /// `(μ − y)²·e^{−lv} + lv` into `terms` (`[rows, T]`), and over the output, the gradient
    /// of the mean loss (`scale` = 1/(rows·T)) with respect to it.
    fn loss_rows(
        head: &mut [f32],
        x: &[f32],
        y: &[f32],
        terms: &mut [f32],
        obs_dim: usize,
        d_in: usize,
        scale: f32,
    ) {
        let t = obs_dim + 1;
        let rows = head.chunks_exact_mut(2 * t).zip(terms.chunks_exact_mut(t));
        for (r, (out, terms)) in rows.enumerate() {
            let obs = &x[r * d_in..][..obs_dim];
            let target = &y[r * t..][..t];
            let (mean, raw) = out.split_at_mut(t);
            let (mean, mean_reward) = mean.split_at_mut(obs_dim);
            let (raw, raw_reward) = raw.split_at_mut(obs_dim);
            let (terms, term_reward) = terms.split_at_mut(obs_dim);
            // Equal-length slices and an index: the form LLVM vectorises (a chain of five
            // zipped iterators stayed scalar).
            let n = obs_dim;
            let (mean, raw, obs) = (&mut mean[..n], &mut raw[..n], &obs[..n]);
            let (target_obs, terms) = (&target[..n], &mut terms[..n]);
            for k in 0..n {
                terms[k] = loss_term(&mut mean[k], &mut raw[k], obs[k], target_obs[k], scale);
            }
            term_reward[0] = loss_term(&mut mean_reward[0], &mut raw_reward[0], 0.0, target[obs_dim], scale);
        }
    }
}

/// One value's loss term `(μ − y)²·e^{−lv} + lv`, with μ = `m + residual`, lv the clamp of `z`;
/// `m` and `z` are overwritten with the gradient of `scale`·term with respect to them.
#[inline(always)]
fn loss_term(m: &mut f32, z: &mut f32, residual: f32, y: f32, scale: f32) -> f32 {
    let diff = *m + residual - y;
    let (lv, precision, slope) = clamp(*z);
    let weighted = diff * diff * precision;
    *m = 2.0 * diff * precision * scale;
    *z = (1.0 - weighted) * scale * slope;
    weighted + lv
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The one-exponential clamp against SPEC T3, its `e^{−lv}` against the exponential of its
    /// value, and its slope against a central difference of an f64 evaluation of the definition.
    #[test]
    fn clamp_matches_t3_and_its_derivative() {
        let softplus = |z: f64| z.max(0.0) + (-z.abs()).exp().ln_1p();
        let definition = |r: f64| {
            let (max, min) = (f64::from(LOG_VAR_MAX), f64::from(LOG_VAR_MIN));
            min + softplus(max - softplus(max - r) - min)
        };
        for (r, want) in T3_CLAMP {
            let (lv, precision, slope) = clamp(r);
            assert!((lv - want).abs() < 2e-6, "clamp({r}) = {lv}, T3 {want}");
            let exp = (-f64::from(lv)).exp();
            assert!(
                (f64::from(precision) - exp).abs() < 1e-5 * exp,
                "e^-lv at {r}"
            );
            let h = 1e-3;
            let fd = (definition(f64::from(r) + h) - definition(f64::from(r) - h)) / (2.0 * h);
            assert!(
                (f64::from(slope) - fd).abs() < 1e-5,
                "slope at {r}: {slope} vs {fd}"
            );
        }
        // Far outside the range nothing overflows: the value saturates and the slope vanishes.
        for r in [-1e30f32, -200.0, 200.0, 1e30] {
            let (lv, precision, slope) = clamp(r);
            assert!(
                lv.is_finite() && precision.is_finite() && slope.is_finite(),
                "{r}"
            );
            assert!(slope.abs() < 1e-6, "{r}");
        }
    }
}

//! burn's implementations of the networks, kept as the oracle of the hand-written kernels.
//!
//! The trainer computes with the kernels of [`crate::nn::fused`] and
//! [`crate::nn::ensemble`]: forward passes and gradients written out by hand. Their tests
//! check them against this module, the same functions written with burn's tensor operations and
//! computed by burn's autodiff, so that a hand-derived gradient is checked against one that was
//! not derived by hand. The module exists only with the `burn-oracle` feature, which is off by
//! default: a plain build never compiles burn.
//!
//! Everything runs on burn's pure-Rust Flex CPU backend.

use crate::nn::actor::{ActorLossInputs, ActorLossOut, LogStdClamp, HALF_LN_2PI};
use crate::nn::ensemble::{Net as EnsembleNet, LEAKY_SLOPE, LOG_VAR_MAX, LOG_VAR_MIN};
use crate::nn::mlp::Net;
use burn::tensor::activation::{relu, softplus};
use burn::tensor::{Device, Tensor, TensorData};

fn plain() -> Device {
    Device::flex()
}

fn grad() -> Device {
    Device::flex().autodiff()
}

fn matrix(data: &[f32], rows: usize, cols: usize, device: &Device) -> Tensor<2> {
    debug_assert_eq!(data.len(), rows * cols);
    Tensor::from_data(TensorData::new(data.to_vec(), [rows, cols]), device)
}

fn to_host(t: Tensor<2>, out: &mut [f32]) {
    let data = t.into_data();
    let values = data
        .as_slice::<f32>()
        .expect("the kernels only produce f32 tensors");
    out.copy_from_slice(values);
}

/// A network's parameters as burn tensors: weights `[in, out]`, biases `[1, out]`.
struct Uploaded {
    w: Vec<Tensor<2>>,
    b: Vec<Tensor<2>>,
}

impl Uploaded {
    fn new(net: &Net, device: &Device, track: bool) -> Self {
        let mut w = Vec::with_capacity(net.shapes.len());
        let mut b = Vec::with_capacity(net.shapes.len());
        for (l, &(i, o)) in net.shapes.iter().enumerate() {
            let (wl, bl) = net.layer(l);
            let (mut wt, mut bt) = (matrix(wl, i, o, device), matrix(bl, 1, o, device));
            if track {
                wt = wt.require_grad();
                bt = bt.require_grad();
            }
            w.push(wt);
            b.push(bt);
        }
        Self { w, b }
    }

    fn linear(&self, l: usize, x: Tensor<2>) -> Tensor<2> {
        x.matmul(self.w[l].clone()) + self.b[l].clone()
    }

    /// Two ReLU hidden layers (both nets start this way).
    fn trunk(&self, x: Tensor<2>) -> Tensor<2> {
        let h = relu(self.linear(0, x));
        relu(self.linear(1, h))
    }

    /// Copies every parameter's gradient into `out` in [`Net`]'s flat order.
    fn gradients_into(&self, grads: &burn::tensor::Gradients, out: &mut [f32]) {
        let mut off = 0;
        for (w, b) in self.w.iter().zip(&self.b) {
            for t in [w, b] {
                let n = t.shape().num_elements();
                match t.grad(grads) {
                    Some(g) => to_host(g, &mut out[off..off + n]),
                    // A parameter the loss does not reach has gradient zero.
                    None => out[off..off + n].fill(0.0),
                }
                off += n;
            }
        }
    }
}

/// `(μ, log σ)` rows of 2 of the actor on `rows` observations.
pub fn actor_heads(
    actor: &Net,
    clamp: LogStdClamp,
    obs: &[f32],
    rows: usize,
    mu: &mut [f32],
    log_std: &mut [f32],
) {
    let dev = plain();
    let p = Uploaded::new(actor, &dev, false);
    let x = matrix(obs, rows, actor.shapes[0].0, &dev);
    let h = p.trunk(x);
    to_host(p.linear(2, h.clone()), mu);
    to_host(p.linear(3, h).clamp(clamp.min, clamp.max), log_std);
}

/// Q-values of a critic for `rows` inputs `x = [o_joint | a_joint]`.
pub fn critic_value(critic: &Net, x: &[f32], rows: usize, out: &mut [f32]) {
    let dev = plain();
    let p = Uploaded::new(critic, &dev, false);
    let h = p.trunk(matrix(x, rows, critic.shapes[0].0, &dev));
    to_host(p.linear(2, h), out);
}

/// `mean((Q(x) − y)²)` and its gradient w.r.t. the critic's parameters, by autodiff.
pub fn critic_loss_grad(critic: &Net, x: &[f32], y: &[f32], rows: usize, grads: &mut [f32]) -> f32 {
    let dev = grad();
    let p = Uploaded::new(critic, &dev, true);
    let h = p.trunk(matrix(x, rows, critic.shapes[0].0, &dev));
    let q = p.linear(2, h);
    let target = matrix(y, rows, 1, &dev);
    let loss = (q - target).square().mean();
    let g = loss.backward();
    p.gradients_into(&g, grads);
    loss.into_scalar::<f32>()
}

/// Tensor form of the tanh-Gaussian sample and log-probability (rows × 2 → rows × 2, rows × 1).
fn squash_tensors(mu: Tensor<2>, log_std: Tensor<2>, eps: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
    let u = mu + log_std.clone().exp() * eps.clone();
    let gauss = (eps.square().mul_scalar(-0.5) - log_std).add_scalar(-HALF_LN_2PI);
    let sp = softplus(u.clone().mul_scalar(-2.0), 1.0);
    let correction = (u.clone().neg() - sp)
        .add_scalar(std::f32::consts::LN_2)
        .mul_scalar(2.0);
    let logp = gauss.sum_dim(1) - correction.sum_dim(1);
    (u.tanh(), logp)
}

/// The actor loss of SPEC §5 step 2 and its gradient w.r.t. the actor's parameters, by
/// autodiff through the (constant) critics' action input.
pub fn actor_loss_grad(
    actor: &Net,
    clamp: LogStdClamp,
    critics: [&Net; 2],
    inp: &ActorLossInputs<'_>,
    grads: &mut [f32],
) -> ActorLossOut {
    let dev = &grad();
    let pa = Uploaded::new(actor, dev, true);
    let h = pa.trunk(matrix(inp.obs, inp.rows, actor.shapes[0].0, dev));
    let mu = pa.linear(2, h.clone());
    let log_std = pa.linear(3, h).clamp(clamp.min, clamp.max);
    let eps = matrix(inp.eps, inp.rows, 2, dev);
    let (act, logp) = squash_tensors(mu, log_std, eps);
    let mut parts = vec![matrix(inp.left, inp.rows, inp.left_cols, dev), act];
    if inp.right_cols > 0 {
        parts.push(matrix(inp.right, inp.rows, inp.right_cols, dev));
    }
    let x = Tensor::cat(parts, 1);
    let q = critics.map(|c| {
        let pc = Uploaded::new(c, dev, false);
        pc.linear(2, pc.trunk(x.clone()))
    });
    let [q1, q2] = q;
    let min_q = q1.min_pair(q2);
    let loss = (logp.clone().mul_scalar(inp.alpha) - min_q).mean();
    let g = loss.backward();
    pa.gradients_into(&g, grads);
    ActorLossOut {
        loss: loss.into_scalar::<f32>(),
        mean_logp: logp.mean().into_scalar::<f32>(),
    }
}

/// The fixed soft clamp of both log-variance heads (SPEC §6):
/// `lv ← MAX − softplus(MAX − raw)`, then `lv ← MIN + softplus(lv − MIN)`.
pub fn soft_clamp_log_var<const D: usize>(raw: Tensor<D>) -> Tensor<D> {
    let upper = softplus(raw.neg().add_scalar(LOG_VAR_MAX), 1.0)
        .neg()
        .add_scalar(LOG_VAR_MAX);
    softplus(upper.sub_scalar(LOG_VAR_MIN), 1.0).add_scalar(LOG_VAR_MIN)
}

/// LeakyReLU with slope [`LEAKY_SLOPE`].
///
/// Under autodiff burn's `leaky_relu` decomposes into a comparison and a `mask_where`, whose
/// forward and backward run as scalar loops in burn-flex; written as `s·x + (1−s)·relu(x)` the
/// graph runs on vectorised kernels only. For `x < 0` that value is exactly `s·x`; for `x ≥ 0`
/// it is `x` to within one rounding. Both forms are tested against the definition.
pub fn leaky_relu<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    if !x.is_autodiff() {
        return burn::tensor::activation::leaky_relu(x, LEAKY_SLOPE);
    }
    let slope = LEAKY_SLOPE as f32;
    relu(x.clone())
        .mul_scalar(1.0 - slope)
        .add(x.mul_scalar(slope))
}

/// `[E_s, in, out]` and `[E_s, 1, out]` of every parameter tensor of `members` members.
fn tensor_shapes(net: &EnsembleNet, members: usize) -> Vec<[usize; 3]> {
    net.shapes
        .iter()
        .flat_map(|&(i, o)| [[members, i, o], [members, 1, o]])
        .collect()
}

/// Host parameters of `members` members as burn tensors (`autodiff`: leaves that require grad).
fn to_tensors(
    params: &[Vec<f32>],
    net: &EnsembleNet,
    members: usize,
    autodiff: bool,
) -> Vec<Tensor<3>> {
    params
        .iter()
        .zip(tensor_shapes(net, members))
        .map(|(v, shape)| {
            let t = Tensor::<3>::from_data(TensorData::new(v.clone(), shape), &plain());
            if autodiff {
                t.autodiff().require_grad()
            } else {
                t
            }
        })
        .collect()
}

/// One row-major `[1, rows, cols]` input tensor.
fn input(data: &[f32], rows: usize, cols: usize, device: &Device) -> Tensor<3> {
    Tensor::<2>::from_data(TensorData::new(data.to_vec(), [rows, cols]), device)
        .unsqueeze_dim::<3>(0)
}

/// Head outputs `(mean, log_var)` of every member of `params`, `[E_s, rows, D_o+1]` each, for
/// inputs shared by all members (`[1, rows, in]`, broadcast) or per member (`[E_s, rows, in]`).
fn forward_heads(
    params: &[Tensor<3>],
    inputs: Tensor<3>,
    obs: Tensor<3>,
    obs_dim: usize,
) -> (Tensor<3>, Tensor<3>) {
    let layers = params.len() / 2;
    let mut h = inputs;
    for l in 0..layers {
        h = h
            .matmul(params[2 * l].clone())
            .add(params[2 * l + 1].clone());
        if l + 1 < layers {
            h = leaky_relu(h);
        }
    }
    let [e, rows, width] = h.dims();
    let target = width / 2;
    let mean = h.clone().slice([0..e, 0..rows, 0..target]);
    let raw_log_var = h.slice([0..e, 0..rows, target..width]);
    // Residual: the obs part of the mean is o + Δ; the reward part has no offset.
    let [oe, _, _] = obs.dims();
    let offset = Tensor::cat(
        vec![
            obs,
            Tensor::zeros([oe, rows, target - obs_dim], &mean.device()),
        ],
        2,
    );
    (mean.add(offset), soft_clamp_log_var(raw_log_var))
}

/// The §6 loss of the members in `params`, summed over them, for one batch, as a scalar
/// tensor (autodiff when `params` are).
fn loss_tensor(
    obs_dim: usize,
    params: &[Tensor<3>],
    inputs: &[f32],
    targets: &[f32],
    rows: usize,
) -> Tensor<1> {
    let device = params[0].device();
    let input_dim = inputs.len() / rows;
    let x = input(inputs, rows, input_dim, &device);
    let obs = x.clone().slice([0..1, 0..rows, 0..obs_dim]);
    let y = input(targets, rows, obs_dim + 1, &device);
    let (mean, log_var) = forward_heads(params, x, obs, obs_dim);
    let per_member_count = (rows * (obs_dim + 1)) as f64;
    let weighted = mean.sub(y).square().mul(log_var.clone().neg().exp());
    weighted.add(log_var).sum().div_scalar(per_member_count)
}

/// A tensor's values on the host; the error names what the backend reported.
fn host<const D: usize>(t: Tensor<D>) -> Result<Vec<f32>, String> {
    t.try_into_vec_as::<f32>().map_err(|e| format!("{e:?}"))
}

/// The §6 loss of `members` members (parameters in the layout of
/// [`crate::mambpo::model::WorldModel::parameters`] for those members), summed over them, with its
/// gradient written to `grads` in the same layout.
pub fn ensemble_loss_and_gradients(
    net: &EnsembleNet,
    params: &[Vec<f32>],
    members: usize,
    inputs: &[f32],
    targets: &[f32],
    rows: usize,
    grads: &mut [Vec<f32>],
) -> Result<f32, String> {
    let params = to_tensors(params, net, members, true);
    let loss = loss_tensor(net.obs_dim, &params, inputs, targets, rows);
    let g = loss.backward();
    for (p, out) in params.iter().zip(grads.iter_mut()) {
        *out = match p.grad(&g) {
            Some(g) => host(g)?,
            None => vec![0.0; out.len()],
        };
    }
    Ok(host(loss.inner())?[0])
}

/// One member's prediction `(mean, log_var)` on `rows` rows of `[o | a]`, `params` holding that
/// member alone.
pub fn ensemble_predict(
    net: &EnsembleNet,
    params: &[Vec<f32>],
    inputs: &[f32],
    rows: usize,
) -> Result<(Vec<f32>, Vec<f32>), String> {
    let params = to_tensors(params, net, 1, false);
    let x = input(inputs, rows, inputs.len() / rows, &plain());
    let obs = x.clone().slice([0..1, 0..rows, 0..net.obs_dim]);
    let (mean, log_var) = forward_heads(&params, x, obs, net.obs_dim);
    Ok((host(mean)?, host(log_var)?))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tensor_log_prob_matches_t4() {
        let dev = plain();
        // eps = (u − μ)/σ = (0.5, (−0.5)·e).
        let eps = [0.5f32, -0.5 * std::f32::consts::E];
        let mu = matrix(&[0.0, 0.3], 1, 2, &dev);
        let ls = matrix(&[0.0, -1.0], 1, 2, &dev);
        let e = matrix(&eps, 1, 2, &dev);
        let (a, lp) = squash_tensors(mu, ls, e);
        let mut a_host = [0.0f32; 2];
        to_host(a, &mut a_host);
        let mut lp_host = [0.0f32; 1];
        to_host(lp, &mut lp_host);
        assert!(
            (lp_host[0] as f64 - -1.606_543_921_2).abs() < 1e-5,
            "{lp_host:?}"
        );
        assert!(
            (a_host[1] as f64 - -0.197_375_320_2).abs() < 1e-6,
            "{a_host:?}"
        );
    }

    /// T3: the soft clamp at the spec's test points.
    #[test]
    fn clamp_matches_t3() {
        let raw = crate::nn::ensemble::T3_CLAMP.map(|(r, _)| r);
        let expected = crate::nn::ensemble::T3_CLAMP.map(|(_, c)| c);
        let t = Tensor::<1>::from_floats(raw, &plain());
        let got = host(soft_clamp_log_var(t)).unwrap();
        for (g, e) in got.iter().zip(expected) {
            assert!((g - e).abs() < 2e-6, "clamp {g} vs {e}");
        }
    }

    /// Both forms of LeakyReLU (autodiff and plain) against the definition `x ≥ 0 ? x : 0.01·x`,
    /// with the gradient (1 for positive inputs, 0.01 for negative ones), over a spread of
    /// magnitudes.
    #[test]
    fn leaky_relu_matches_definition() {
        let xs: Vec<f32> = (-60..=60)
            .map(|i| (i as f32 / 7.0).powi(3) * 1e-2f32.powi(i % 3))
            .chain([0.0, -0.0, 1e-30, -1e-30, 3.0e7, -3.0e7])
            .collect();
        let n = xs.len();
        let x = Tensor::<1>::from_floats(xs.as_slice(), &plain())
            .autodiff()
            .require_grad();
        let y = leaky_relu(x.clone());
        let grads = y.clone().sum().backward();
        let value = host(y.inner()).unwrap();
        let slope = host(x.grad(&grads).unwrap()).unwrap();
        let plain = host(leaky_relu(x.inner())).unwrap();
        assert_eq!(value.len(), n);
        for (((&x, v), g), p) in xs.iter().zip(value).zip(slope).zip(plain) {
            let (want, want_slope) = if x >= 0.0 { (x, 1.0) } else { (0.01 * x, 0.01) };
            let tol = want.abs() * 2.0 * f32::EPSILON;
            assert!(
                (p - want).abs() <= tol,
                "plain leaky({x}) = {p}, want {want}"
            );
            assert!((v - want).abs() <= tol, "leaky({x}) = {v}, want {want}");
            if x != 0.0 {
                assert!(
                    (g - want_slope).abs() < 1e-6,
                    "leaky'({x}) = {g}, want {want_slope}"
                );
            }
        }
    }
}

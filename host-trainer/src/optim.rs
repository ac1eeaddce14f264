//! The one Adam of the trainer: PyTorch's `torch.optim.Adam` with *coupled* L2 weight decay,
//! optionally AMSGrad, plus `clip_grad_norm_`, on flat host-side parameter vectors (SPEC §5
//! "Optimisers"; the world model's AMSGrad, SPEC §6; PyTorch's arithmetic, SPEC §13.1).
//!
//! - [`AdamConfig`]: the hyperparameters, with the `amsgrad` flag; [`AdamConfig::coefficients`]
//!   forms the step's scalars in f64 as PyTorch does in Python floats, in one place for both
//!   variants;
//! - [`AdamState`]: Adam on one flat vector (the actors, critics and temperatures of MASAC);
//! - [`AdamTensors`]: AMSGrad on a list of tensors that share one step counter (the world
//!   model's ensemble, whose parameters are one tensor per layer).
//!
//! burn's optimisers are not used because the spec needs exactly this order — global-L2 clip over
//! *all* parameters of a network, then `g + wd·θ`, then the moment updates — and because keeping
//! parameters as plain `Vec<f32>` makes checkpoints, soft updates and export trivial.

use serde::{Deserialize, Serialize};

/// Hyperparameters of one optimiser.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdamConfig {
    /// Learning rate (f64, as PyTorch holds it; the f32 settings of MASAC widen exactly).
    pub lr: f64,
    /// First-moment decay β1 (f64, as PyTorch holds it: `1 − β1` is formed in f64 and only
    /// then rounded to f32, which is 0.1 exactly where `1 − 0.9f32` is 0.10000002).
    pub beta1: f64,
    /// Second-moment decay β2 (f64, likewise: `1 − 0.999f32` would be 0.0009999871, 1.3e-5
    /// off PyTorch's 0.001, which the conformance vectors measured in every second moment).
    pub beta2: f64,
    /// Denominator epsilon.
    pub eps: f32,
    /// Coupled L2 coefficient (added to the gradient).
    pub weight_decay: f32,
    /// Global L2 norm clip applied to the raw gradient first, if any.
    pub clip_norm: Option<f32>,
    /// AMSGrad: divide by the running maximum of the second moment instead of the second
    /// moment itself (PyTorch's `amsgrad=True`; the world model's optimiser). Steps that keep
    /// no maximum ([`AdamState`]) refuse it.
    pub amsgrad: bool,
}

impl AdamConfig {
    /// PyTorch defaults (β = (0.9, 0.999), eps = 1e-8) with the given rate, no decay, no clip,
    /// no AMSGrad.
    pub fn new(lr: f64) -> Self {
        Self {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay: 0.0,
            clip_norm: None,
            amsgrad: false,
        }
    }

    /// The scalars of step `t` (1-based), formed in f64 as PyTorch computes them in Python
    /// floats and only then rounded to f32: `[1 − β1, β2, 1 − β2, weight decay, ε, step size
    /// lr / (1 − β1^t), √(1 − β2^t)]`.
    pub fn coefficients(&self, t: u64) -> [f32; 7] {
        let t = i32::try_from(t).unwrap_or(i32::MAX);
        let bias1 = 1.0 - self.beta1.powi(t);
        let bias2_sqrt = (1.0 - self.beta2.powi(t)).sqrt();
        [
            (1.0 - self.beta1) as f32,
            self.beta2 as f32,
            (1.0 - self.beta2) as f32,
            self.weight_decay,
            self.eps,
            (self.lr / bias1) as f32,
            bias2_sqrt as f32,
        ]
    }
}

/// Moment estimates and step count of one optimiser.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct AdamState {
    /// Steps taken so far.
    pub step: u64,
    /// First moments.
    pub m: Vec<f32>,
    /// Second moments.
    pub v: Vec<f32>,
}

crate::wide_fn! {
    /// `‖g‖₂`, summed in f64 over 8 independent partial sums: a single running sum is one chain of
    /// dependent additions (about 4 cycles per parameter on this CPU), the partial sums overlap and
    /// vectorise. The order of the additions differs from a running sum only by f64 rounding.
    pub fn l2_norm(grads: &[f32]) -> f32 {
        const LANES: usize = 8;
        let mut acc = [0.0f64; LANES];
        let chunks = grads.chunks_exact(LANES);
        let tail = chunks.remainder();
        for c in chunks {
            for l in 0..LANES {
                acc[l] += f64::from(c[l]) * f64::from(c[l]);
            }
        }
        let tail_sum: f64 = tail.iter().map(|&g| f64::from(g) * f64::from(g)).sum();
        let pairs = [
            acc[0] + acc[4],
            acc[1] + acc[5],
            acc[2] + acc[6],
            acc[3] + acc[7],
        ];
        ((pairs[0] + pairs[2]) + (pairs[1] + pairs[3]) + tail_sum).sqrt() as f32
    }
}

/// Scales `grads` so their global L2 norm is at most `max_norm`, as `clip_grad_norm_` does
/// (`coef = max_norm / (norm + 1e-6)`, applied only when below 1). Returns the norm before
/// clipping.
pub fn clip_grad_norm(grads: &mut [f32], max_norm: f32) -> f32 {
    let norm = l2_norm(grads);
    let coef = max_norm / (norm + 1e-6);
    if coef < 1.0 {
        for g in grads.iter_mut() {
            *g *= coef;
        }
    }
    norm
}

impl AdamState {
    /// Fresh state for `n` parameters.
    pub fn new(n: usize) -> Self {
        Self {
            step: 0,
            m: vec![0.0; n],
            v: vec![0.0; n],
        }
    }

    /// One optimiser step. `grads` is consumed as scratch (clipped and decayed in place).
    /// The gradient's global norm is computed only when `cfg` clips (it costs a pass over the
    /// gradient); its finiteness is checked inside the update pass either way.
    pub fn step(&mut self, cfg: &AdamConfig, params: &mut [f32], grads: &mut [f32]) -> StepReport {
        debug_assert!(params.len() == grads.len() && params.len() == self.m.len());
        assert!(
            !cfg.amsgrad,
            "AMSGrad keeps a maximum per value: use AdamTensors"
        );
        let norm = cfg.clip_norm.map(|max| clip_grad_norm(grads, max));
        self.step += 1;
        let coefs = cfg.coefficients(self.step);
        let finite = adam_update(params, grads, &mut self.m, &mut self.v, coefs);
        StepReport {
            norm,
            finite: finite && norm.is_none_or(f32::is_finite),
        }
    }
}

/// What [`AdamState::step`] saw of the gradient.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepReport {
    /// The global L2 norm before clipping, when the configuration clips.
    pub norm: Option<f32>,
    /// Whether every gradient value (and the norm, if computed) was finite. A non-finite
    /// gradient has already been applied: the caller stops the run.
    pub finite: bool,
}

crate::wide_fn! {
    /// The element-wise Adam update, in the operations of PyTorch's single-tensor Adam (the
    /// path it takes for CPU tensors): `g += wd·θ`, `m.lerp_(g, 1 − β1)` (= `m + (1 − β1)·(g −
    /// m)`), `v = v·β2 + ((1 − β2)·g)·g` (`mul_` then `addcmul_`), then `θ += (−step·m) /
    /// (√v / √(1 − β2^t) + ε)` (`addcdiv_`). `coefs` = `[1 − β1, β2, 1 − β2, weight decay, ε,
    /// step size, √(1 − β2^t)]`. Returns whether every gradient value was finite.
    fn adam_update(
        params: &mut [f32],
        grads: &[f32],
        m: &mut [f32],
        v: &mut [f32],
        coefs: [f32; 7],
    ) -> bool {
        let [one_minus_b1, b2, one_minus_b2, wd, eps, step_size, bias2_sqrt] = coefs;
        let mut bad = 0u32;
        for (((p, g), m), v) in params
            .iter_mut()
            .zip(grads.iter())
            .zip(m.iter_mut())
            .zip(v.iter_mut())
        {
            bad |= crate::kernels::simd::non_finite_bit(*g);
            let g = if wd != 0.0 { *g + wd * *p } else { *g };
            *m += one_minus_b1 * (g - *m);
            *v = *v * b2 + one_minus_b2 * g * g;
            let denom = v.sqrt() / bias2_sqrt + eps;
            *p -= step_size * *m / denom;
        }
        bad == 0
    }
}

/// AMSGrad on a list of tensors that take their steps together (one step counter), as one
/// PyTorch optimiser over several parameters: the world model's ensemble, one tensor per layer
/// weight and bias. Its moments are saved by the model's own state (`model::ModelState`).
#[derive(Debug, Clone)]
pub struct AdamTensors {
    /// The hyperparameters (`amsgrad` set).
    pub config: AdamConfig,
    /// Completed steps t.
    pub step: u64,
    /// First moments, one vector per tensor.
    pub first_moment: Vec<Vec<f32>>,
    /// Second moments.
    pub second_moment: Vec<Vec<f32>>,
    /// Running maxima of the second moments.
    pub max_second_moment: Vec<Vec<f32>>,
}

impl AdamTensors {
    /// A fresh optimiser (zero moments) for tensors of `lens` values each.
    ///
    /// # Panics
    /// If `config` is not AMSGrad (the only variant this form serves) or clips (the model's
    /// optimiser does not).
    pub fn new(config: AdamConfig, lens: &[usize]) -> Self {
        assert!(config.amsgrad && config.clip_norm.is_none());
        let zeros: Vec<Vec<f32>> = lens.iter().map(|&n| vec![0.0; n]).collect();
        Self {
            config,
            step: 0,
            first_moment: zeros.clone(),
            second_moment: zeros.clone(),
            max_second_moment: zeros,
        }
    }

    /// Applies one step to every tensor in place, given its gradient.
    ///
    /// # Panics
    /// If `params` or `grads` do not have the shapes the optimiser was built for.
    pub fn update(&mut self, params: &mut [Vec<f32>], grads: &[Vec<f32>]) {
        assert_eq!(params.len(), self.first_moment.len(), "parameter tensors");
        assert_eq!(grads.len(), self.first_moment.len(), "gradient tensors");
        self.step += 1;
        let coefs = self.config.coefficients(self.step);
        for (i, (p, g)) in params.iter_mut().zip(grads).enumerate() {
            let (m, v, v_max) = (
                &mut self.first_moment[i],
                &mut self.second_moment[i],
                &mut self.max_second_moment[i],
            );
            assert!(p.len() == m.len() && g.len() == m.len(), "tensor {i} size");
            amsgrad_update(p, g, m, v, v_max, coefs);
        }
    }
}

crate::wide_fn! {
    /// The element-wise AMSGrad update of one tensor, in PyTorch's operations (as
    /// [`AdamState`]'s Adam, with `v̂ = max(v̂, v)` in the denominator); `coefs` as
    /// [`AdamConfig::coefficients`].
    fn amsgrad_update(
        p: &mut [f32],
        g: &[f32],
        m: &mut [f32],
        v: &mut [f32],
        v_max: &mut [f32],
        coefs: [f32; 7],
    ) {
        let [one_minus_b1, b2, one_minus_b2, wd, eps, step_size, bias2_sqrt] = coefs;
        // Zipped iterators, no indexing: the loop compiles to vector instructions.
        let moments = m.iter_mut().zip(v.iter_mut()).zip(v_max.iter_mut());
        for ((pk, &gk), ((mk, vk), vmk)) in p.iter_mut().zip(g.iter()).zip(moments) {
            let gk = gk + wd * *pk;
            *mk += one_minus_b1 * (gk - *mk);
            *vk = *vk * b2 + one_minus_b2 * gk * gk;
            *vmk = vmk.max(*vk);
            let denom = vmk.sqrt() / bias2_sqrt + eps;
            *pk -= step_size * *mk / denom;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The lane-parallel norm against a running f64 sum on lengths with and without a tail, and
    /// a non-finite gradient anywhere gives a non-finite norm (the divergence check reads it).
    #[test]
    fn l2_norm_matches_a_running_sum_and_propagates_non_finite_values() {
        for n in [0usize, 1, 7, 8, 9, 1003] {
            let g: Vec<f32> = (0..n)
                .map(|i| ((i * 37 % 101) as f32 - 50.0) * 0.013)
                .collect();
            let want = g.iter().map(|&x| f64::from(x).powi(2)).sum::<f64>().sqrt();
            let got = f64::from(l2_norm(&g));
            assert!(
                (got - want).abs() <= 1e-6 * want.max(1e-30),
                "n = {n}: {got} vs {want}"
            );
        }
        let mut g = vec![0.5f32; 20];
        g[13] = f32::NAN;
        assert!(l2_norm(&g).is_nan());
        g[13] = f32::INFINITY;
        assert_eq!(l2_norm(&g), f32::INFINITY);
        g[19] = f32::NAN; // in the tail
        g[13] = 0.0;
        assert!(l2_norm(&g).is_nan());
    }

    #[test]
    fn clip_scales_to_the_global_norm() {
        // Norm of (3, 4) is 5: clipped to 0.5 the vector becomes (0.3, 0.4)·(1 / (1 + 2e-7)).
        let mut g = [3.0f32, 4.0];
        let norm = clip_grad_norm(&mut g, 0.5);
        assert_eq!(norm, 5.0);
        let coef = 0.5 / (5.0 + 1e-6);
        assert!((g[0] - 3.0 * coef).abs() < 1e-7 && (g[1] - 4.0 * coef).abs() < 1e-7);
        // Under the limit nothing changes.
        let mut small = [0.1f32, 0.2];
        clip_grad_norm(&mut small, 0.5);
        assert_eq!(small, [0.1, 0.2]);
    }

    /// Two steps of Adam with clip 0.5 and coupled decay 0.1 on θ = (1, −2), written out by hand
    /// in f64 from the PyTorch formulas.
    #[test]
    fn two_steps_match_a_hand_computation() {
        let cfg = AdamConfig {
            lr: 0.01,
            weight_decay: 0.1,
            clip_norm: Some(0.5),
            ..AdamConfig::new(0.01)
        };
        let mut theta = [1.0f32, -2.0];
        let mut state = AdamState::new(2);
        let raw = [[3.0f64, 4.0], [0.1, -0.2]];

        let mut th = [1.0f64, -2.0];
        let (mut m, mut v) = ([0.0f64; 2], [0.0f64; 2]);
        for (t, g_raw) in raw.iter().enumerate() {
            let norm = (g_raw[0] * g_raw[0] + g_raw[1] * g_raw[1]).sqrt();
            let coef = (0.5 / (norm + 1e-6)).min(1.0);
            let t = (t + 1) as i32;
            for d in 0..2 {
                let g = g_raw[d] * coef + 0.1 * th[d];
                m[d] = 0.9 * m[d] + 0.1 * g;
                v[d] = 0.999 * v[d] + 0.001 * g * g;
                let m_hat = m[d] / (1.0 - 0.9f64.powi(t));
                let denom = v[d].sqrt() / (1.0 - 0.999f64.powi(t)).sqrt() + 1e-8;
                th[d] -= 0.01 * m_hat / denom;
            }
            let mut g32 = [g_raw[0] as f32, g_raw[1] as f32];
            state.step(&cfg, &mut theta, &mut g32);
            for d in 0..2 {
                assert!(
                    (theta[d] as f64 - th[d]).abs() < 1e-6,
                    "step {t} dim {d}: {} vs {}",
                    theta[d],
                    th[d]
                );
            }
        }
        // First Adam step moves each coordinate by almost exactly lr against the gradient sign.
        assert_eq!(state.step, 2);
    }

    /// A non-finite gradient value anywhere is reported, with and without clipping, and a
    /// finite one is not; the norm is reported exactly when clipping.
    #[test]
    fn step_reports_non_finite_gradients() {
        for clip in [None, Some(0.5)] {
            let cfg = AdamConfig {
                clip_norm: clip,
                ..AdamConfig::new(0.01)
            };
            for bad in [
                None,
                Some(f32::NAN),
                Some(f32::INFINITY),
                Some(f32::NEG_INFINITY),
            ] {
                for pos in [0usize, 17, 36] {
                    let mut state = AdamState::new(37);
                    let mut theta = vec![0.5f32; 37];
                    let mut g: Vec<f32> = (0..37).map(|i| i as f32 * 0.01 - 0.2).collect();
                    if let Some(b) = bad {
                        g[pos] = b;
                    }
                    let report = state.step(&cfg, &mut theta, &mut g);
                    assert_eq!(report.finite, bad.is_none(), "{clip:?} {bad:?} at {pos}");
                    assert_eq!(report.norm.is_some(), clip.is_some());
                }
            }
        }
    }

    #[test]
    fn decay_is_coupled_not_decoupled() {
        // Zero gradient, decay 0.5: coupled decay feeds g = 0.5·θ through Adam, so the first step
        // is −lr·sign(θ) (Adam normalises), not the decoupled −lr·wd·θ.
        let cfg = AdamConfig {
            weight_decay: 0.5,
            ..AdamConfig::new(0.1)
        };
        let mut theta = [4.0f32];
        let mut state = AdamState::new(1);
        state.step(&cfg, &mut theta, &mut [0.0]);
        assert!((theta[0] - 3.9).abs() < 1e-6, "{}", theta[0]);
    }
}

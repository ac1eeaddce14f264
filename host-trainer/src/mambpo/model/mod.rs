//! The centralised world model of MAMBPO (SPEC §6): an ensemble of independent stochastic MLPs.
//!
//! Every member maps `x = [o_joint | a_joint]` (raw, no normalisation) through four
//! `Linear(200) + LeakyReLU(0.01)` layers to four linear heads: the observation delta mean, the
//! observation log-variance, the reward mean and the reward log-variance. Both log-variance heads
//! pass through the fixed soft clamp of SPEC §6, `lv ← MAX − softplus(MAX − raw)`, then
//! `lv ← MIN + softplus(lv − MIN)`. The predicted next-observation
//! mean is residual, `o + Δ`.
//!
//! # Layout
//! All members live in the same tensors, with the member as the leading (batch) dimension: layer
//! `l` has weights `[E, in, out]` and biases `[E, 1, out]`, so one 3-D matmul evaluates every
//! member at once — in training on the same input batch (broadcast over members), in rollouts on
//! per-member inputs. The four heads are stored as one `[E, 200, 2·(D_o+1)]` layer whose output
//! columns are `[Δ-mean (D_o) | reward mean (1) | obs log-var (D_o) | reward log-var (1)]`; a
//! concatenation of the four heads, initialised exactly like four separate PyTorch heads (all have
//! fan-in 200), and arranged so that the first `D_o+1` columns are the means of the prediction
//! target `[o' | r]` and the last `D_o+1` their log-variances.
//!
//! # Training
//! [`WorldModel::train_step`] is one step of the §6 loss (Gaussian NLL, means over batch and the
//! `D_o+1` dims jointly, summed over members) with one Adam (amsgrad, coupled L2) over every
//! parameter; [`crate::optim::AdamTensors`] is that optimiser (the trainer's one Adam, with AMSGrad).

mod config;
mod state;

pub use config::{ModelConfig, ModelError};
pub use state::ModelState;

use crate::kernels::parallel::map_parallel;
use crate::nn::ensemble::{self, Net, Workspace};
use crate::nn::Kernels;
use crate::optim::AdamTensors;
use rand_core::RngCore;

/// Floating-point operations of one member's forward pass on one row: the matrix products,
/// `2·in·out` per layer (a multiply-add counts 2). Bias additions, activations, the clamp and the
/// residual add about 0.5 % and are left out, as in `nets::forward_flops_per_row`.
pub fn forward_flops_per_row(input_dim: usize, obs_dim: usize, config: &ModelConfig) -> u64 {
    layer_shapes(input_dim, obs_dim, config)
        .iter()
        .map(|&(i, o)| 2 * (i * o) as u64)
        .sum()
}

/// Means and clamped log-variances of the prediction target `[o' | r]`, row-major
/// `[rows, D_o + 1]` each (already residual: the obs part is `o + Δ`).
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction {
    /// Number of rows.
    pub rows: usize,
    /// Mean of `[o' | r]` per row.
    pub mean: Vec<f32>,
    /// Clamped log-variance of `[o' | r]` per row.
    pub log_var: Vec<f32>,
}

/// A contiguous group of members with its own parameters and optimiser state. Members are
/// independent, so shards can train and predict on separate threads with results identical to a
/// single shard (each member's arithmetic is the same; only the order in which the reported loss
/// is summed differs).
#[derive(Debug, Clone)]
struct Shard {
    /// Index of the shard's first member in the ensemble.
    first: usize,
    /// Members in this shard.
    members: usize,
    /// `[w_0, b_0, w_1, b_1, …, w_head, b_head]` on the host, weights `[E_s, in, out]`, biases
    /// `[E_s, 1, out]`, row-major.
    params: Vec<Vec<f32>>,
    optimizer: AdamTensors,
    /// Gradients of the last step, same layout (reused from step to step).
    grads: Vec<Vec<f32>>,
    /// Buffers of the fused training step.
    workspace: Workspace,
}

impl Shard {
    /// Member `local`'s parameters alone, as a one-member parameter set.
    #[cfg(feature = "burn-oracle")]
    fn member_params(&self, local: usize) -> Vec<Vec<f32>> {
        self.params
            .iter()
            .map(|v| {
                let per = v.len() / self.members;
                v[local * per..][..per].to_vec()
            })
            .collect()
    }
}

/// `[E_s, in, out]` and `[E_s, 1, out]` of every parameter tensor of a shard of `members`.
fn tensor_shapes(net: &Net, members: usize) -> Vec<[usize; 3]> {
    net.shapes
        .iter()
        .flat_map(|&(i, o)| [[members, i, o], [members, 1, o]])
        .collect()
}

/// The ensemble: parameters, optimiser state and dimensions.
#[derive(Debug, Clone)]
pub struct WorldModel {
    act_dim: usize,
    config: ModelConfig,
    net: Net,
    kernels: Kernels,
    shards: Vec<Shard>,
}

impl WorldModel {
    /// A freshly initialised ensemble for `obs_dim` joint-observation and `act_dim` joint-action
    /// dimensions. Every weight and bias is drawn like PyTorch's default `Linear` init,
    /// U(−1/√fan_in, 1/√fan_in), member after member, layer after layer, from `rng`.
    ///
    /// The model runs on one thread with the fused kernels; see [`WorldModel::set_threads`]
    /// and [`WorldModel::set_kernels`].
    pub fn new(
        obs_dim: usize,
        act_dim: usize,
        config: ModelConfig,
        rng: &mut impl RngCore,
    ) -> Result<Self, ModelError> {
        config.validate()?;
        if obs_dim == 0 || act_dim == 0 {
            return Err(ModelError::Config(
                "obs_dim and act_dim must be positive".into(),
            ));
        }
        let shapes = layer_shapes(obs_dim + act_dim, obs_dim, &config);
        let e = config.members;
        let mut host: Vec<Vec<f32>> = shapes
            .iter()
            .flat_map(|&(i, o)| [vec![0.0; e * i * o], vec![0.0; e * o]])
            .collect();
        for member in 0..e {
            for (layer, &(fan_in, fan_out)) in shapes.iter().enumerate() {
                let bound = 1.0 / (fan_in as f64).sqrt();
                let w = &mut host[2 * layer][member * fan_in * fan_out..][..fan_in * fan_out];
                w.iter_mut().for_each(|x| *x = uniform(rng, bound));
                let b = &mut host[2 * layer + 1][member * fan_out..][..fan_out];
                b.iter_mut().for_each(|x| *x = uniform(rng, bound));
            }
        }
        let zeros: Vec<Vec<f32>> = host.iter().map(|v| vec![0.0; v.len()]).collect();
        Self::from_state(ModelState {
            obs_dim,
            act_dim,
            config,
            parameters: host,
            optimizer_steps: 0,
            first_moment: zeros.clone(),
            second_moment: zeros.clone(),
            max_second_moment: zeros,
        })
    }

    /// Splits the members over `threads` shards (at most one per member) that train and predict
    /// in parallel. Results do not depend on the thread count.
    pub fn set_threads(&mut self, threads: usize) -> Result<(), ModelError> {
        let threads = threads.clamp(1, self.members());
        if threads != self.shards.len() {
            let kernels = self.kernels;
            let state = self.state()?;
            *self = Self::from_state_sharded(state, threads)?;
            self.kernels = kernels;
        }
        Ok(())
    }

    /// Threads (shards) the model uses.
    pub fn threads(&self) -> usize {
        self.shards.len()
    }

    /// Chooses the implementation of training and prediction (parameters and optimiser state
    /// carry over unchanged).
    pub fn set_kernels(&mut self, kernels: Kernels) {
        self.kernels = kernels;
    }

    /// The implementation in use.
    pub fn kernels(&self) -> Kernels {
        self.kernels
    }

    /// Joint-observation dimension D_o.
    pub fn obs_dim(&self) -> usize {
        self.net.obs_dim
    }

    /// Joint-action dimension.
    pub fn act_dim(&self) -> usize {
        self.act_dim
    }

    /// Input dimension `D_o + D_a`.
    pub fn input_dim(&self) -> usize {
        self.net.obs_dim + self.act_dim
    }

    /// Width of the prediction target `[o' | r]`, `D_o + 1`.
    pub fn target_dim(&self) -> usize {
        self.net.target_dim()
    }

    /// Ensemble size E.
    pub fn members(&self) -> usize {
        self.config.members
    }

    /// The configuration the model was built with.
    pub fn config(&self) -> &ModelConfig {
        &self.config
    }

    /// Completed optimiser steps.
    pub fn optimizer_steps(&self) -> u64 {
        self.shards[0].optimizer.step
    }

    /// FLOPs of one member's forward pass on one row.
    pub fn forward_flops_per_row(&self) -> u64 {
        forward_flops_per_row(self.input_dim(), self.net.obs_dim, &self.config)
    }

    fn check_rows(
        &self,
        what: &'static str,
        data: &[f32],
        rows: usize,
        width: usize,
    ) -> Result<(), ModelError> {
        if data.len() != rows * width {
            return Err(ModelError::Dimension {
                what,
                expected: rows * width,
                actual: data.len(),
            });
        }
        Ok(())
    }

    /// The §6 loss of the current parameters on one batch (no gradient), for tests and logging:
    /// each member's prediction through the fused forward pass, its Gaussian NLL accumulated in
    /// f64, summed over the members.
    pub fn loss(&self, inputs: &[f32], targets: &[f32], rows: usize) -> Result<f32, ModelError> {
        self.check_rows("inputs", inputs, rows, self.input_dim())?;
        self.check_rows("targets", targets, rows, self.target_dim())?;
        if rows == 0 {
            return Ok(0.0);
        }
        let count = (rows * self.target_dim()) as f64;
        let mut total = 0.0f64;
        for member in 0..self.members() {
            let p = self.predict_member(member, inputs, rows)?;
            let mut sum = 0.0f64;
            for ((&m, &lv), &y) in p.mean.iter().zip(&p.log_var).zip(targets) {
                let (m, lv, y) = (f64::from(m), f64::from(lv), f64::from(y));
                sum += (m - y).powi(2) * (-lv).exp() + lv;
            }
            total += sum / count;
        }
        Ok(total as f32)
    }

    /// The loss of one shard's members on one batch, summed over them, with the gradient left
    /// in `shard.grads`.
    fn shard_loss_and_gradients(
        net: &Net,
        kernels: Kernels,
        shard: &mut Shard,
        inputs: &[f32],
        targets: &[f32],
        rows: usize,
    ) -> Result<f32, ModelError> {
        match kernels {
            Kernels::Fused => {
                let mut total = 0.0f64;
                for m in 0..shard.members {
                    total += ensemble::loss_and_gradient(
                        net,
                        &shard.params,
                        m,
                        inputs,
                        targets,
                        rows,
                        &mut shard.workspace,
                        &mut shard.grads,
                    );
                }
                Ok(total as f32)
            }
            #[cfg(feature = "burn-oracle")]
            Kernels::Burn => crate::nn::oracle::ensemble_loss_and_gradients(
                net,
                &shard.params,
                shard.members,
                inputs,
                targets,
                rows,
                &mut shard.grads,
            )
            .map_err(ModelError::Readback),
        }
    }

    /// One optimiser step on one batch shared by all members: forward, §6 loss, backward, Adam.
    /// Returns the loss before the step. A non-finite loss is an error and leaves the model
    /// unchanged.
    pub fn train_step(
        &mut self,
        inputs: &[f32],
        targets: &[f32],
        rows: usize,
    ) -> Result<f32, ModelError> {
        self.check_rows("inputs", inputs, rows, self.input_dim())?;
        self.check_rows("targets", targets, rows, self.target_dim())?;
        let (net, kernels) = (&self.net, self.kernels);
        // Phase 1, per shard: loss and gradients.
        let losses = map_parallel(&mut self.shards, |shard| {
            Self::shard_loss_and_gradients(net, kernels, shard, inputs, targets, rows)
        });
        let mut total = 0.0f32;
        for loss in losses {
            total += loss?;
        }
        if !total.is_finite() {
            return Err(ModelError::NonFinite(total));
        }
        // Phase 2, per shard: the Adam update.
        map_parallel(&mut self.shards, |shard| {
            shard.optimizer.update(&mut shard.params, &shard.grads);
        });
        Ok(total)
    }

    /// Gradients of the §6 loss with respect to every parameter, as host vectors in the layout of
    /// [`WorldModel::parameters`] (for tests of the batched computation).
    pub fn loss_gradients(
        &self,
        inputs: &[f32],
        targets: &[f32],
        rows: usize,
    ) -> Result<Vec<Vec<f32>>, ModelError> {
        self.check_rows("inputs", inputs, rows, self.input_dim())?;
        self.check_rows("targets", targets, rows, self.target_dim())?;
        let mut per_shard = Vec::with_capacity(self.shards.len());
        for shard in &self.shards {
            let mut scratch = shard.clone();
            Self::shard_loss_and_gradients(
                &self.net,
                self.kernels,
                &mut scratch,
                inputs,
                targets,
                rows,
            )?;
            per_shard.push(scratch.grads);
        }
        Ok(concat_members(per_shard))
    }

    /// Every member's prediction on the same rows: `[E, rows, D_o+1]` flattened member-major.
    pub fn predict_all(&self, inputs: &[f32], rows: usize) -> Result<Prediction, ModelError> {
        self.check_rows("inputs", inputs, rows, self.input_dim())?;
        let mut shards: Vec<&Shard> = self.shards.iter().collect();
        let parts = map_parallel(&mut shards, |shard| {
            (0..shard.members)
                .map(|local| self.predict_in_shard(shard, local, inputs, rows))
                .collect::<Result<Vec<_>, _>>()
        });
        let mut out = Prediction {
            rows: rows * self.members(),
            mean: Vec::with_capacity(rows * self.members() * self.target_dim()),
            log_var: Vec::with_capacity(rows * self.members() * self.target_dim()),
        };
        for part in parts {
            for p in part? {
                out.mean.extend(p.mean);
                out.log_var.extend(p.log_var);
            }
        }
        Ok(out)
    }

    /// One member's prediction on `rows` rows of `[o | a]`.
    pub fn predict_member(
        &self,
        member: usize,
        inputs: &[f32],
        rows: usize,
    ) -> Result<Prediction, ModelError> {
        if member >= self.members() {
            return Err(ModelError::Member {
                member,
                members: self.members(),
            });
        }
        self.check_rows("inputs", inputs, rows, self.input_dim())?;
        let shard = self
            .shards
            .iter()
            .find(|s| (s.first..s.first + s.members).contains(&member))
            .expect("shards cover every member");
        self.predict_in_shard(shard, member - shard.first, inputs, rows)
    }

    fn predict_in_shard(
        &self,
        shard: &Shard,
        local: usize,
        inputs: &[f32],
        rows: usize,
    ) -> Result<Prediction, ModelError> {
        let mut out = Prediction {
            rows,
            mean: Vec::new(),
            log_var: Vec::new(),
        };
        if rows == 0 {
            return Ok(out);
        }
        match self.kernels {
            Kernels::Fused => {
                (out.mean, out.log_var) =
                    ensemble::predict(&self.net, &shard.params, local, inputs, rows);
            }
            #[cfg(feature = "burn-oracle")]
            Kernels::Burn => {
                (out.mean, out.log_var) = crate::nn::oracle::ensemble_predict(
                    &self.net,
                    &shard.member_params(local),
                    inputs,
                    rows,
                )
                .map_err(ModelError::Readback)?;
            }
        }
        Ok(out)
    }

    /// Each member's prediction on its own rows: `inputs[m]` holds `rows[m]` rows of `[o | a]`
    /// for member m (possibly none). Shards run in parallel; the result is the same as calling
    /// [`WorldModel::predict_member`] for every member.
    pub fn predict_members(
        &self,
        inputs: &[Vec<f32>],
        rows: &[usize],
    ) -> Result<Vec<Prediction>, ModelError> {
        if inputs.len() != self.members() || rows.len() != self.members() {
            return Err(ModelError::Dimension {
                what: "per-member input groups",
                expected: self.members(),
                actual: inputs.len().min(rows.len()),
            });
        }
        for (x, &r) in inputs.iter().zip(rows) {
            self.check_rows("inputs", x, r, self.input_dim())?;
        }
        let mut shards: Vec<&Shard> = self.shards.iter().collect();
        let parts = map_parallel(&mut shards, |shard| {
            (shard.first..shard.first + shard.members)
                .map(|m| self.predict_in_shard(shard, m - shard.first, &inputs[m], rows[m]))
                .collect::<Result<Vec<_>, _>>()
        });
        let mut out = Vec::with_capacity(self.members());
        for part in parts {
            out.extend(part?);
        }
        Ok(out)
    }

    /// Every parameter as a host vector, `[w_0, b_0, …, w_head, b_head]`, each member-major in
    /// the tensor layout described in the module docs.
    pub fn parameters(&self) -> Result<Vec<Vec<f32>>, ModelError> {
        Ok(concat_members(
            self.shards.iter().map(|s| s.params.clone()).collect(),
        ))
    }

    /// Replaces every parameter (same layout as [`WorldModel::parameters`]); the optimiser state
    /// is kept. Lengths are checked.
    pub fn set_parameters(&mut self, values: Vec<Vec<f32>>) -> Result<(), ModelError> {
        let mut state = self.state()?;
        state.parameters = values;
        let kernels = self.kernels;
        *self = Self::from_state_sharded(state, self.shards.len())?;
        self.kernels = kernels;
        Ok(())
    }

    /// Everything needed to resume training bit for bit: parameters and optimiser state.
    pub fn state(&self) -> Result<ModelState, ModelError> {
        let gather = |pick: fn(&AdamTensors) -> &Vec<Vec<f32>>| -> Vec<Vec<f32>> {
            concat_members(
                self.shards
                    .iter()
                    .map(|s| pick(&s.optimizer).clone())
                    .collect(),
            )
        };
        Ok(ModelState {
            obs_dim: self.net.obs_dim,
            act_dim: self.act_dim,
            config: self.config.clone(),
            parameters: self.parameters()?,
            optimizer_steps: self.optimizer_steps(),
            first_moment: gather(|o| &o.first_moment),
            second_moment: gather(|o| &o.second_moment),
            max_second_moment: gather(|o| &o.max_second_moment),
        })
    }

    /// Rebuilds a one-thread, fused-kernel model from [`WorldModel::state`], checking every
    /// shape.
    pub fn from_state(state: ModelState) -> Result<Self, ModelError> {
        Self::from_state_sharded(state, 1)
    }

    fn from_state_sharded(state: ModelState, threads: usize) -> Result<Self, ModelError> {
        state.config.validate()?;
        if state.obs_dim == 0 || state.act_dim == 0 {
            return Err(ModelError::State("zero obs_dim or act_dim".into()));
        }
        let net = Net {
            shapes: layer_shapes(state.obs_dim + state.act_dim, state.obs_dim, &state.config),
            obs_dim: state.obs_dim,
        };
        let e = state.config.members;
        let shapes = tensor_shapes(&net, e);
        let check = |what: &str, values: &Vec<Vec<f32>>| -> Result<(), ModelError> {
            if values.len() != shapes.len() {
                return Err(ModelError::State(format!(
                    "{what}: {} tensors, expected {}",
                    values.len(),
                    shapes.len()
                )));
            }
            for (v, shape) in values.iter().zip(&shapes) {
                if v.len() != shape.iter().product::<usize>() {
                    return Err(ModelError::State(format!(
                        "{what}: tensor of shape {shape:?} given {} values",
                        v.len()
                    )));
                }
                if !crate::kernels::simd::all_finite(v) {
                    return Err(ModelError::State(format!("{what}: non-finite value")));
                }
            }
            Ok(())
        };
        check("parameters", &state.parameters)?;
        check("first moment", &state.first_moment)?;
        check("second moment", &state.second_moment)?;
        check("max second moment", &state.max_second_moment)?;
        let threads = threads.clamp(1, e);
        let mut shards = Vec::with_capacity(threads);
        let mut first = 0;
        for s in 0..threads {
            // Members split as evenly as possible, earlier shards taking the remainder.
            let members = e / threads + usize::from(s < e % threads);
            let part = |values: &Vec<Vec<f32>>| -> Vec<Vec<f32>> {
                values
                    .iter()
                    .zip(&shapes)
                    .map(|(v, &[_, i, o])| v[first * i * o..(first + members) * i * o].to_vec())
                    .collect()
            };
            let params = part(&state.parameters);
            let lens: Vec<usize> = params.iter().map(Vec::len).collect();
            let mut optimizer = AdamTensors::new(state.config.optimizer(), &lens);
            optimizer.step = state.optimizer_steps;
            optimizer.first_moment = part(&state.first_moment);
            optimizer.second_moment = part(&state.second_moment);
            optimizer.max_second_moment = part(&state.max_second_moment);
            shards.push(Shard {
                first,
                members,
                grads: lens.iter().map(|&n| vec![0.0; n]).collect(),
                params,
                optimizer,
                workspace: Workspace::default(),
            });
            first += members;
        }
        Ok(Self {
            act_dim: state.act_dim,
            config: state.config,
            net,
            kernels: Kernels::default(),
            shards,
        })
    }
}

/// Joins per-shard host tensors (each member-major) into whole-ensemble tensors.
fn concat_members(per_shard: Vec<Vec<Vec<f32>>>) -> Vec<Vec<f32>> {
    let mut iter = per_shard.into_iter();
    let mut out = iter.next().unwrap_or_default();
    for shard in iter {
        for (acc, part) in out.iter_mut().zip(shard) {
            acc.extend(part);
        }
    }
    out
}

/// `(fan_in, fan_out)` of every layer, the combined head last.
fn layer_shapes(input_dim: usize, obs_dim: usize, config: &ModelConfig) -> Vec<(usize, usize)> {
    let mut shapes = Vec::with_capacity(config.hidden_layers + 1);
    let mut fan_in = input_dim;
    for _ in 0..config.hidden_layers {
        shapes.push((fan_in, config.hidden));
        fan_in = config.hidden;
    }
    shapes.push((config.hidden, 2 * (obs_dim + 1)));
    shapes
}

/// U(−bound, bound) from the top 24 bits of one draw (exact in f32).
fn uniform(rng: &mut impl RngCore, bound: f64) -> f32 {
    let unit = (rng.next_u32() >> 8) as f64 / (1u32 << 24) as f64;
    ((2.0 * unit - 1.0) * bound) as f32
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_core::SeedableRng;
    use rand_xoshiro::Xoshiro256PlusPlus;

    fn tiny_config(members: usize) -> ModelConfig {
        ModelConfig {
            members,
            hidden: 5,
            hidden_layers: 2,
            ..ModelConfig::default()
        }
    }

    fn rng(seed: u64) -> Xoshiro256PlusPlus {
        Xoshiro256PlusPlus::seed_from_u64(seed)
    }

    fn data(rng: &mut Xoshiro256PlusPlus, n: usize) -> Vec<f32> {
        (0..n).map(|_| uniform(rng, 1.5)).collect()
    }

    /// Plain f64 forward pass of member `m` read from the host parameters; independent of the
    /// tensor code (no burn, no shared helpers), written from SPEC §6.
    fn reference_forward(
        params: &[Vec<f32>],
        shapes: &[(usize, usize)],
        m: usize,
        x: &[f32],
        obs_dim: usize,
    ) -> (Vec<f64>, Vec<f64>) {
        let mut h: Vec<f64> = x.iter().map(|&v| v as f64).collect();
        for (l, &(fi, fo)) in shapes.iter().enumerate() {
            let w = &params[2 * l][m * fi * fo..][..fi * fo];
            let b = &params[2 * l + 1][m * fo..][..fo];
            let mut out = vec![0.0f64; fo];
            for (j, o) in out.iter_mut().enumerate() {
                *o = b[j] as f64 + (0..fi).map(|i| h[i] * w[i * fo + j] as f64).sum::<f64>();
            }
            if l + 1 < shapes.len() {
                out.iter_mut()
                    .for_each(|v| *v = if *v < 0.0 { 0.01 * *v } else { *v });
            }
            h = out;
        }
        let d = obs_dim + 1;
        let softplus = |z: f64| z.max(0.0) + (-z.abs()).exp().ln_1p();
        let mean: Vec<f64> = (0..d)
            .map(|k| h[k] + if k < obs_dim { x[k] as f64 } else { 0.0 })
            .collect();
        let lv: Vec<f64> = (0..d)
            .map(|k| {
                let upper = -2.0 - softplus(-2.0 - h[d + k]);
                -5.0 + softplus(upper + 5.0)
            })
            .collect();
        (mean, lv)
    }

    #[test]
    fn loss_matches_independent_computation() {
        let (obs_dim, act_dim, rows) = (3, 2, 7);
        let config = tiny_config(3);
        let model = WorldModel::new(obs_dim, act_dim, config.clone(), &mut rng(1)).unwrap();
        let mut r = rng(2);
        let x = data(&mut r, rows * (obs_dim + act_dim));
        let y = data(&mut r, rows * (obs_dim + 1));
        let params = model.parameters().unwrap();
        let shapes = layer_shapes(obs_dim + act_dim, obs_dim, &config);
        let d = obs_dim + 1;
        let mut total = 0.0f64;
        for m in 0..config.members {
            let (mut sq, mut lvs) = (0.0, 0.0);
            for row in 0..rows {
                let (mean, lv) =
                    reference_forward(&params, &shapes, m, &x[row * 5..][..5], obs_dim);
                for k in 0..d {
                    sq += (mean[k] - y[row * d + k] as f64).powi(2) * (-lv[k]).exp();
                    lvs += lv[k];
                }
            }
            total += sq / (rows * d) as f64 + lvs / (rows * d) as f64;
        }
        let got = model.loss(&x, &y, rows).unwrap() as f64;
        assert!(
            (got - total).abs() < 1e-4 * total.abs().max(1.0),
            "{got} vs {total}"
        );
    }

    /// The batched (3-D) forward pass equals ten separate per-member passes and the reference.
    #[test]
    fn batched_forward_matches_separate_members() {
        let (obs_dim, act_dim, rows) = (48, 6, 9);
        let model = WorldModel::new(obs_dim, act_dim, ModelConfig::default(), &mut rng(3)).unwrap();
        let x = data(&mut rng(4), rows * 54);
        let all = model.predict_all(&x, rows).unwrap();
        let d = obs_dim + 1;
        let params = model.parameters().unwrap();
        let shapes = layer_shapes(54, obs_dim, model.config());
        for m in 0..10 {
            let one = model.predict_member(m, &x, rows).unwrap();
            for i in 0..rows * d {
                let a = all.mean[m * rows * d + i];
                assert!((a - one.mean[i]).abs() < 1e-5, "member {m} mean {i}");
                let a = all.log_var[m * rows * d + i];
                assert!((a - one.log_var[i]).abs() < 1e-5, "member {m} lv {i}");
            }
            let (mean, lv) = reference_forward(&params, &shapes, m, &x[..54], obs_dim);
            for k in 0..d {
                assert!(
                    (mean[k] - one.mean[k] as f64).abs() < 1e-4,
                    "ref mean m{m} k{k}"
                );
                assert!(
                    (lv[k] - one.log_var[k] as f64).abs() < 1e-4,
                    "ref lv m{m} k{k}"
                );
            }
        }
    }

    /// The gradient of the summed loss w.r.t. member m's parameters equals the gradient of a
    /// one-member model holding the same parameters: members are trained independently even
    /// though they are computed as one batch.
    #[test]
    fn batched_gradients_match_separate_members() {
        let (obs_dim, act_dim, rows) = (3, 2, 6);
        let members = 3;
        let model = WorldModel::new(obs_dim, act_dim, tiny_config(members), &mut rng(5)).unwrap();
        let mut r = rng(6);
        let x = data(&mut r, rows * 5);
        let y = data(&mut r, rows * 4);
        let batched = model.loss_gradients(&x, &y, rows).unwrap();
        let params = model.parameters().unwrap();
        let mut single = WorldModel::new(obs_dim, act_dim, tiny_config(1), &mut rng(7)).unwrap();
        for m in 0..members {
            let slice = |v: &Vec<f32>| {
                let per = v.len() / members;
                v[m * per..(m + 1) * per].to_vec()
            };
            single
                .set_parameters(params.iter().map(slice).collect())
                .unwrap();
            let grads = single.loss_gradients(&x, &y, rows).unwrap();
            for (g_b, g_s) in batched.iter().map(slice).zip(&grads) {
                for (a, b) in g_b.iter().zip(g_s) {
                    assert!(
                        (a - b).abs() < 1e-5 * (1.0 + b.abs()),
                        "member {m}: {a} vs {b}"
                    );
                }
            }
        }
    }

    /// Gradient check of the batched loss against central finite differences (f64 reference).
    #[test]
    fn gradients_match_finite_differences() {
        let (obs_dim, act_dim, rows) = (2, 1, 4);
        let config = tiny_config(2);
        let model = WorldModel::new(obs_dim, act_dim, config.clone(), &mut rng(8)).unwrap();
        let mut r = rng(9);
        let x = data(&mut r, rows * 3);
        let y = data(&mut r, rows * 3);
        let grads = model.loss_gradients(&x, &y, rows).unwrap();
        let shapes = layer_shapes(3, obs_dim, &config);
        let loss_f64 = |params: &[Vec<f32>]| {
            let mut total = 0.0;
            for m in 0..2 {
                for row in 0..rows {
                    let (mean, lv) =
                        reference_forward(params, &shapes, m, &x[row * 3..][..3], obs_dim);
                    for k in 0..3 {
                        total += ((mean[k] - y[row * 3 + k] as f64).powi(2) * (-lv[k]).exp()
                            + lv[k])
                            / (rows * 3) as f64;
                    }
                }
            }
            total
        };
        // Every parameter, each with the step its f32 value really took; the gradient must
        // match to 1e-5 of its largest entry (measured: below 1e-6; f32 rounding).
        let params = model.parameters().unwrap();
        let mut fd: Vec<Vec<f64>> = Vec::new();
        for (t, g) in grads.iter().enumerate() {
            fd.push(
                (0..g.len())
                    .map(|i| {
                        let mut plus = params.clone();
                        plus[t][i] += 1e-3;
                        let mut minus = params.clone();
                        minus[t][i] -= 1e-3;
                        let step = plus[t][i] as f64 - minus[t][i] as f64;
                        (loss_f64(&plus) - loss_f64(&minus)) / step
                    })
                    .collect(),
            );
        }
        let scale = fd.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
        for (t, (g, d)) in grads.iter().zip(&fd).enumerate() {
            for (i, (&g, &d)) in g.iter().zip(d).enumerate() {
                assert!(
                    (d - g as f64).abs() <= 1e-5 * scale,
                    "tensor {t} idx {i}: fd {d} vs {g} (scale {scale})"
                );
            }
        }
    }

    /// Two AMSGrad steps on one scalar, computed by hand with PyTorch's formulas.
    #[test]
    fn amsgrad_step_matches_hand_computation() {
        let config = ModelConfig {
            learning_rate: 0.01,
            weight_decay: 0.001,
            ..ModelConfig::default()
        };
        let mut adam = AdamTensors::new(config.optimizer(), &[1]);
        // Gradients chosen so that v shrinks at step 2 (|g2| < |g1|), where AMSGrad's max matters.
        let (g1, g2) = (2.0f64, 0.1f64);
        let mut p = vec![vec![0.5f32]];
        adam.update(&mut p, &[vec![g1 as f32]]);
        let got1 = p[0][0] as f64;
        adam.update(&mut p, &[vec![g2 as f32]]);
        let got2 = p[0][0] as f64;
        // Hand computation.
        let (b1, b2, lr, wd, eps) = (0.9f64, 0.999f64, 0.01f64, 0.001f64, 1e-8f64);
        let mut p = 0.5f64;
        let (mut m, mut v, mut vmax) = (0.0f64, 0.0f64, 0.0f64);
        let mut expected = Vec::new();
        for (t, g) in [(1, g1), (2, g2)] {
            let g = g + wd * p;
            m = b1 * m + (1.0 - b1) * g;
            v = b2 * v + (1.0 - b2) * g * g;
            vmax = vmax.max(v);
            let denom = vmax.sqrt() / (1.0 - b2.powi(t)).sqrt() + eps;
            p -= lr / (1.0 - b1.powi(t)) * m / denom;
            expected.push(p);
        }
        assert!(
            (got1 - expected[0]).abs() < 1e-6,
            "{got1} vs {}",
            expected[0]
        );
        assert!(
            (got2 - expected[1]).abs() < 1e-6,
            "{got2} vs {}",
            expected[1]
        );
        // Without the max, step 2 would differ visibly: the test can tell AMSGrad from Adam.
        assert!((expected[1] - expected[0]).abs() > 1e-4);
    }

    #[test]
    fn training_lowers_the_loss_and_state_round_trips() {
        let (obs_dim, act_dim, rows) = (3, 2, 32);
        let mut model = WorldModel::new(obs_dim, act_dim, tiny_config(2), &mut rng(10)).unwrap();
        let mut r = rng(11);
        let x = data(&mut r, rows * 5);
        // o' = o + 0.1·a₀, r = a₁: learnable.
        let y: Vec<f32> = (0..rows)
            .flat_map(|i| {
                let row = &x[i * 5..][..5];
                [
                    row[0] + 0.1 * row[3],
                    row[1] + 0.1 * row[3],
                    row[2] + 0.1 * row[3],
                    row[4],
                ]
            })
            .collect();
        let first = model.loss(&x, &y, rows).unwrap();
        for _ in 0..50 {
            model.train_step(&x, &y, rows).unwrap();
        }
        let trained = model.loss(&x, &y, rows).unwrap();
        assert!(trained < first - 1.0, "{first} -> {trained}");
        // Resume: a restored model takes the identical next step.
        let mut restored = WorldModel::from_state(model.state().unwrap()).unwrap();
        assert_eq!(restored.optimizer_steps(), 50);
        model.train_step(&x, &y, rows).unwrap();
        restored.train_step(&x, &y, rows).unwrap();
        assert_eq!(model.parameters().unwrap(), restored.parameters().unwrap());
    }

    /// Sharding over threads changes nothing: same losses, parameters and predictions.
    #[test]
    fn threads_do_not_change_results() {
        let (obs_dim, act_dim, rows) = (3, 2, 16);
        let mut one = WorldModel::new(obs_dim, act_dim, tiny_config(5), &mut rng(20)).unwrap();
        let mut three = one.clone();
        three.set_threads(3).unwrap();
        assert_eq!(three.threads(), 3);
        let mut r = rng(21);
        let x = data(&mut r, rows * 5);
        let y = data(&mut r, rows * 4);
        for _ in 0..5 {
            let a = one.train_step(&x, &y, rows).unwrap();
            let b = three.train_step(&x, &y, rows).unwrap();
            assert!((a - b).abs() < 1e-5 * a.abs().max(1.0));
        }
        assert_eq!(one.parameters().unwrap(), three.parameters().unwrap());
        assert_eq!(one.state().unwrap(), three.state().unwrap());
        assert_eq!(
            one.predict_all(&x, rows).unwrap(),
            three.predict_all(&x, rows).unwrap()
        );
        let groups: Vec<Vec<f32>> = (0..5).map(|m| x[..(m % 3) * 5].to_vec()).collect();
        let counts: Vec<usize> = (0..5).map(|m| m % 3).collect();
        let grouped = three.predict_members(&groups, &counts).unwrap();
        for m in 0..5 {
            assert_eq!(
                grouped[m],
                one.predict_member(m, &groups[m], counts[m]).unwrap()
            );
        }
    }

    #[test]
    fn bad_input_is_a_typed_error() {
        let mut model = WorldModel::new(3, 2, tiny_config(2), &mut rng(12)).unwrap();
        assert!(matches!(
            model.train_step(&[0.0; 9], &[0.0; 8], 2),
            Err(ModelError::Dimension { .. })
        ));
        assert!(matches!(
            model.predict_member(2, &[0.0; 5], 1),
            Err(ModelError::Member { .. })
        ));
        let mut x = vec![0.0f32; 10];
        x[3] = f32::NAN;
        let before = model.parameters().unwrap();
        assert!(matches!(
            model.train_step(&x, &[0.0; 8], 2),
            Err(ModelError::NonFinite(_))
        ));
        assert_eq!(model.parameters().unwrap(), before);
        let bad = ModelConfig {
            learning_rate: -1.0,
            ..ModelConfig::default()
        };
        assert!(matches!(
            WorldModel::new(3, 2, bad, &mut rng(0)),
            Err(ModelError::Config(_))
        ));
        let mut state = model.state().unwrap();
        state.parameters[0].pop();
        assert!(matches!(
            WorldModel::from_state(state),
            Err(ModelError::State(_))
        ));
    }

    /// The fused kernels and burn's compute the same model: gradients, predictions and a few
    /// training steps agree to rounding, at full size (tag's joint dimensions).
    #[cfg(feature = "burn-oracle")]
    #[test]
    fn fused_and_burn_kernels_agree() {
        let (obs_dim, act_dim, rows) = (48, 6, 64);
        let mut fused =
            WorldModel::new(obs_dim, act_dim, ModelConfig::default(), &mut rng(30)).unwrap();
        assert_eq!(fused.kernels(), Kernels::Fused);
        let mut burn = fused.clone();
        burn.set_kernels(Kernels::Burn);
        burn.set_threads(2).unwrap();
        assert_eq!(burn.kernels(), Kernels::Burn, "kept across re-sharding");
        let mut r = rng(31);
        let x = data(&mut r, rows * (obs_dim + act_dim));
        // Targets near o (as in the data) but with rewards and a spread of residuals.
        let y = data(&mut r, rows * (obs_dim + 1));
        let relative = |a: &[f32], b: &[f32], tol: f32, what: &str| {
            let scale = b.iter().fold(0.0f32, |m, v| m.max(v.abs())).max(1e-3);
            for (k, (p, q)) in a.iter().zip(b).enumerate() {
                assert!((p - q).abs() <= tol * scale, "{what}[{k}]: {p} vs {q}");
            }
        };
        let gf = fused.loss_gradients(&x, &y, rows).unwrap();
        let gb = burn.loss_gradients(&x, &y, rows).unwrap();
        for (t, (a, b)) in gf.iter().zip(&gb).enumerate() {
            relative(a, b, 1e-4, &format!("gradient tensor {t}"));
        }
        let pf = fused.predict_all(&x, rows).unwrap();
        let pb = burn.predict_all(&x, rows).unwrap();
        relative(&pf.mean, &pb.mean, 1e-5, "mean");
        relative(&pf.log_var, &pb.log_var, 1e-5, "log-variance");
        let start = fused.parameters().unwrap();
        for _ in 0..5 {
            let lf = fused.train_step(&x, &y, rows).unwrap();
            let lb = burn.train_step(&x, &y, rows).unwrap();
            assert!((lf - lb).abs() <= 1e-4 * lb.abs(), "loss {lf} vs {lb}");
        }
        // Adam divides by √v̂, so a parameter whose gradient is ~0 moves by a rounding-sized
        // direction: compare the updates as a whole, ‖Δ_fused − Δ_burn‖ against ‖Δ_burn‖.
        let (af, ab) = (fused.parameters().unwrap(), burn.parameters().unwrap());
        let (mut diff, mut norm) = (0.0f64, 0.0f64);
        for ((a, b), s0) in af.iter().zip(&ab).zip(&start) {
            for ((&p, &q), &p0) in a.iter().zip(b).zip(s0) {
                diff += f64::from(p - q).powi(2);
                norm += f64::from(q - p0).powi(2);
            }
        }
        assert!(norm > 0.0);
        assert!(
            diff.sqrt() < 1e-3 * norm.sqrt(),
            "updates differ: {} against {}",
            diff.sqrt(),
            norm.sqrt()
        );
    }
}

//! The per-agent buffers a gradient step reuses: the batches, their drawn rows and noise, the
//! critic input and targets, the gradients, and the two row halves of every batch.

use super::{Hyper, ACT_DIM};
use crate::buffer::{Batch, RowDims};

/// Per-agent buffers reused by every gradient step.
pub(super) struct Scratch {
    pub(super) critic_batch: Batch,
    pub(super) actor_batch: Batch,
    /// The rows drawn for each batch, before they are copied.
    pub(super) critic_idx: Vec<usize>,
    pub(super) actor_idx: Vec<usize>,
    /// Noise of the target actors for the critic target, agent-major `N × rows × 2`.
    pub(super) target_eps: Vec<f32>,
    pub(super) actor_eps: Vec<f32>,
    pub(super) alpha_eps: Vec<f32>,
    /// Critic input `[o|a]`, rows × (obs + act).
    pub(super) x: Vec<f32>,
    pub(super) y: Vec<f32>,
    /// Mean critic target y of the batch (metrics).
    pub(super) q1_mean: f32,
    pub(super) critic_grads: [Vec<f32>; 2],
    pub(super) actor_grads: Vec<f32>,
    /// Results of the tasks, read back on the calling thread.
    pub(super) critic_loss: [f32; 2],
    /// Whether each critic's weights are finite after its step (checked in its task, where
    /// they are still in cache).
    pub(super) critic_finite: [bool; 2],
    pub(super) actor_out: (f32, f32),
    pub(super) failure: Option<&'static str>,
}

/// Scratch for one row range `start..start + rows` of an agent's batch.
///
/// The critic targets, the actor loss and the α step's log π are split into two fixed halves of
/// the batch so that every phase has 2·N equal tasks (balanced on two cores). The split does not
/// depend on the thread count, so results are identical for any number of threads; the actor
/// gradient of the whole batch is the row-weighted mean of the two halves' gradients.
pub(super) struct Part {
    pub(super) start: usize,
    pub(super) rows: usize,
    pub(super) obs_slice: Vec<f32>,
    pub(super) act_tmp: Vec<f32>,
    pub(super) next_logp_all: Vec<f32>,
    pub(super) next_act: Vec<f32>,
    pub(super) x: Vec<f32>,
    pub(super) q: [Vec<f32>; 2],
    pub(super) y: Vec<f32>,
    pub(super) left: Vec<f32>,
    pub(super) right: Vec<f32>,
    pub(super) grads: Vec<f32>,
    pub(super) loss: f32,
    pub(super) mean_logp: f32,
    /// log π of the α step's fresh actions on this part's rows, and their sum.
    pub(super) alpha_logp: Vec<f32>,
    pub(super) alpha_logp_sum: f64,
}

impl Part {
    pub(super) fn new(start: usize, rows: usize, h: &Hyper, actor_len: usize) -> Self {
        let (obs_dim, dims) = (h.obs_dim, h.dims);
        let critic_in = dims.obs + dims.act;
        Self {
            start,
            rows,
            obs_slice: vec![0.0; rows * obs_dim],
            act_tmp: vec![0.0; rows * ACT_DIM],
            next_logp_all: vec![0.0; h.n_agents * rows],
            next_act: vec![0.0; rows * dims.act],
            x: vec![0.0; rows * critic_in],
            q: [vec![0.0; rows], vec![0.0; rows]],
            y: vec![0.0; rows],
            left: vec![0.0; rows * critic_in],
            right: vec![0.0; rows * dims.act],
            grads: vec![0.0; actor_len],
            loss: 0.0,
            mean_logp: 0.0,
            alpha_logp: vec![0.0; rows],
            alpha_logp_sum: 0.0,
        }
    }
}

/// Writes `[obs | act]` rows of `batch` into `x` (critic input).
pub(super) fn joint_input(obs: &[f32], act: &[f32], dims: RowDims, rows: usize, x: &mut [f32]) {
    let w = dims.obs + dims.act;
    for r in 0..rows {
        x[r * w..r * w + dims.obs].copy_from_slice(&obs[r * dims.obs..(r + 1) * dims.obs]);
        x[r * w + dims.obs..(r + 1) * w].copy_from_slice(&act[r * dims.act..(r + 1) * dims.act]);
    }
}

/// Copies agent `j`'s observation columns of `rows` joint rows into `out` (rows × obs_dim).
pub(super) fn agent_obs(joint: &[f32], obs_dim: usize, j: usize, rows: usize, out: &mut [f32]) {
    let w = joint.len() / rows.max(1);
    for r in 0..rows {
        out[r * obs_dim..(r + 1) * obs_dim]
            .copy_from_slice(&joint[r * w + j * obs_dim..r * w + (j + 1) * obs_dim]);
    }
}

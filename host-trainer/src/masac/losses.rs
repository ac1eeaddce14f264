//! What one task of a phase computes: on one row half, the critic targets, the actor loss and
//! its gradient, or the α step's log π; per agent, the actor's and α's optimiser steps.

use super::buffers::{agent_obs, joint_input, Part, Scratch};
use super::{AgentState, AgentStats, Hyper, ACT_DIM};
use crate::buffer::Batch;
use crate::nn::{actor_loss_grad, actor_sample, critic_value, ActorLossInputs, Net};

/// Agent i's log π of fresh actions (noise `eps`, whole batch) on the rows of `part` of its
/// own observations in `alpha_obs`, summed into `part.alpha_logp_sum`.
pub(super) fn alpha_logp_part(
    h: &Hyper,
    i: usize,
    alpha_obs: &[f32],
    agent: &AgentState,
    eps: &[f32],
    p: &mut Part,
) {
    let (start, rows) = (p.start, p.rows);
    p.alpha_logp_sum = 0.0;
    if rows == 0 {
        return;
    }
    let obs = &alpha_obs[start * h.dims.obs..(start + rows) * h.dims.obs];
    agent_obs(obs, h.obs_dim, i, rows, &mut p.obs_slice);
    actor_sample(
        &agent.actor,
        h.clamp,
        &p.obs_slice,
        rows,
        &eps[start * ACT_DIM..(start + rows) * ACT_DIM],
        &mut p.act_tmp,
        &mut p.alpha_logp,
    );
    p.alpha_logp_sum = p.alpha_logp.iter().map(|&l| l as f64).sum();
}

/// Agent i's α step from the batch's mean log π: loss = −log α · (mean log π + H̄), so
/// d loss / d log α = −(mean log π + H̄).
pub(super) fn alpha_step(
    h: &Hyper,
    mean_logp: f64,
    agent: &mut AgentState,
    stats: &mut AgentStats,
) {
    let shifted = (mean_logp + h.target_entropy as f64) as f32;
    stats.alpha_loss += (-agent.log_alpha * shifted) as f64;
    let mut grad = [-shifted];
    let mut param = [agent.log_alpha];
    agent.alpha_opt.step(&h.alpha_opt, &mut param, &mut grad);
    agent.log_alpha = param[0];
}

/// y_i = r + γ(1−d)(min(Q'^1_i, Q'^2_i)(o', a') − α_i·log π'_i(a'_i|o'_i)) for the rows of
/// `part`, with a'_j from the target actors and noise `eps` (agent-major, whole batch).
pub(super) fn critic_target_part(
    h: &Hyper,
    i: usize,
    target_actors: &[&Net],
    agent: &AgentState,
    batch: &Batch,
    eps: &[f32],
    p: &mut Part,
) {
    let (start, rows, full) = (p.start, p.rows, batch.rows);
    if rows == 0 {
        return;
    }
    let next_obs = &batch.next_obs[start * h.dims.obs..(start + rows) * h.dims.obs];
    for (j, actor) in target_actors.iter().enumerate() {
        agent_obs(next_obs, h.obs_dim, j, rows, &mut p.obs_slice);
        let e = &eps[(j * full + start) * ACT_DIM..(j * full + start + rows) * ACT_DIM];
        actor_sample(
            actor,
            h.clamp,
            &p.obs_slice,
            rows,
            e,
            &mut p.act_tmp,
            &mut p.next_logp_all[j * rows..(j + 1) * rows],
        );
        for r in 0..rows {
            p.next_act[r * h.dims.act + j * ACT_DIM..r * h.dims.act + (j + 1) * ACT_DIM]
                .copy_from_slice(&p.act_tmp[r * ACT_DIM..(r + 1) * ACT_DIM]);
        }
    }
    joint_input(next_obs, &p.next_act, h.dims, rows, &mut p.x);
    for c in 0..2 {
        critic_value(&agent.critic_targets[c], &p.x, rows, &mut p.q[c]);
    }
    let alpha = agent.log_alpha.exp();
    let own_logp = &p.next_logp_all[i * rows..(i + 1) * rows];
    let rew = &batch.rew[start..start + rows];
    let done = &batch.done[start..start + rows];
    for (r, y) in p.y.iter_mut().enumerate() {
        let min_q = p.q[0][r].min(p.q[1][r]);
        *y = rew[r] + h.gamma * (1.0 - done[r]) * (min_q - alpha * own_logp[r]);
    }
}

/// The actor loss of agent i and its gradient on the rows of `part`: its own action resampled,
/// the other agents' actions from the batch.
pub(super) fn actor_loss_part(
    h: &Hyper,
    i: usize,
    agent: &AgentState,
    batch: &Batch,
    eps: &[f32],
    p: &mut Part,
) {
    let (start, rows) = (p.start, p.rows);
    if rows == 0 {
        return;
    }
    let obs = &batch.obs[start * h.dims.obs..(start + rows) * h.dims.obs];
    let act = &batch.act[start * h.dims.act..(start + rows) * h.dims.act];
    agent_obs(obs, h.obs_dim, i, rows, &mut p.obs_slice);
    let left_cols = h.dims.obs + i * ACT_DIM;
    let right_cols = (h.n_agents - 1 - i) * ACT_DIM;
    for r in 0..rows {
        let o = &obs[r * h.dims.obs..(r + 1) * h.dims.obs];
        let a = &act[r * h.dims.act..(r + 1) * h.dims.act];
        let left = &mut p.left[r * left_cols..(r + 1) * left_cols];
        left[..h.dims.obs].copy_from_slice(o);
        left[h.dims.obs..].copy_from_slice(&a[..i * ACT_DIM]);
        p.right[r * right_cols..(r + 1) * right_cols].copy_from_slice(&a[(i + 1) * ACT_DIM..]);
    }
    let inputs = ActorLossInputs {
        obs: &p.obs_slice,
        eps: &eps[start * ACT_DIM..(start + rows) * ACT_DIM],
        left: &p.left[..rows * left_cols],
        left_cols,
        right: &p.right[..rows * right_cols],
        right_cols,
        rows,
        alpha: agent.log_alpha.exp(),
    };
    let out = actor_loss_grad(
        &agent.actor,
        h.clamp,
        [&agent.critics[0], &agent.critics[1]],
        &inputs,
        &mut p.grads,
    );
    p.loss = out.loss;
    p.mean_logp = out.mean_logp;
}

/// Whole-batch actor loss, mean log π and gradient (into `s.actor_grads`) as the row-weighted
/// means of the two parts.
pub(super) fn combine_actor_parts(s: &mut Scratch, halves: &[Part; 2], rows: usize) {
    let [p0, p1] = halves;
    let (w0, w1) = (p0.rows as f32 / rows as f32, p1.rows as f32 / rows as f32);
    for ((g, &a), &b) in s.actor_grads.iter_mut().zip(&p0.grads).zip(&p1.grads) {
        *g = w0 * a + w1 * b;
    }
    let mix = |a: f32, b: f32| {
        // An empty part contributes nothing (and may hold a stale value).
        (if p0.rows > 0 { w0 * a } else { 0.0 }) + if p1.rows > 0 { w1 * b } else { 0.0 }
    };
    s.actor_out = (mix(p0.loss, p1.loss), mix(p0.mean_logp, p1.mean_logp));
}

/// Clipped, decayed Adam step of the actor from `s.actor_grads`; flags a non-finite loss or
/// gradient in `s.failure`.
pub(super) fn apply_actor_step(h: &Hyper, agent: &mut AgentState, s: &mut Scratch) {
    if !s.actor_out.0.is_finite() {
        s.failure = Some("loss");
        return;
    }
    let report = agent
        .actor_opt
        .step(&h.actor_opt, &mut agent.actor.params, &mut s.actor_grads);
    if !report.finite {
        s.failure = Some("gradient");
    }
}

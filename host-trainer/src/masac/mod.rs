//! Multi-Agent Soft Actor-Critic: the networks of all agents and one gradient step (SPEC §5).
//!
//! A gradient step is: critics (all agents) → actors (all agents) → α (all agents) → soft target
//! updates, each agent drawing a fresh batch for its critic and another for its actor. Agent i's
//! critic update reads only target networks and its own critics, and agent i's actor update reads
//! only its own (already updated) critics, so the agents are independent within each phase. That
//! lets the phases run on several threads ([`crate::kernels::parallel`]) with results identical to
//! the sequential order: every random number is drawn up front on the calling thread, in agent order,
//! and each task only writes its own agent's state.
//!
//! This file holds the learner and the step, readable top to bottom in the paper's order
//! ([`Masac::gradient_step`]). Beside it: `buffers` (the per-agent buffers a step reuses and the
//! two row halves of each batch), `phases` (the four shapes of task list that every parallel
//! phase is built from, so the threading is written once), `losses` (what one task computes:
//! the critic targets, the actor loss and gradient, the α step), and `tests`.

use crate::buffer::{draw_batch_rows, fill_batch, Batch, ReplayBuffer, RowDims, TransitionSource};
use crate::config::TrainConfig;
use crate::kernels::parallel::Tasks;
use crate::nn::{critic_loss_grad, LogStdClamp, Net};
use crate::optim::{AdamConfig, AdamState};
use crate::rng::{Draws, Rng};
use serde::{Deserialize, Serialize};
use std::time::{Duration, Instant};

/// Action dimension of one agent.
pub const ACT_DIM: usize = 2;

/// A non-finite loss, gradient or weight: the run must stop.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("divergence at gradient step {grad_step}: {what} of {network} is not finite")]
pub struct Divergence {
    /// Gradient steps completed before the failing one.
    pub grad_step: u64,
    /// Which network (e.g. "critic 2 of agent 0").
    pub network: String,
    /// What went non-finite ("loss", "gradient", "weights").
    pub what: &'static str,
}

/// Everything one agent learns.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct AgentState {
    /// Online actor π_i.
    pub actor: Net,
    /// Target actor π'_i.
    pub actor_target: Net,
    /// Twin critics Q_i^1, Q_i^2.
    pub critics: [Net; 2],
    /// Their targets.
    pub critic_targets: [Net; 2],
    /// Actor optimiser.
    pub actor_opt: AdamState,
    /// One optimiser per critic.
    pub critic_opts: [AdamState; 2],
    /// log α_i.
    pub log_alpha: f32,
    /// Optimiser of log α_i.
    pub alpha_opt: AdamState,
}

/// Per-agent sums over the gradient steps of one episode (for the metrics).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct AgentStats {
    /// Σ critic-1 losses.
    pub qf1_loss: f64,
    /// Σ critic-2 losses.
    pub qf2_loss: f64,
    /// Σ actor losses.
    pub actor_loss: f64,
    /// Σ α losses.
    pub alpha_loss: f64,
    /// Σ entropy estimates −mean(log π).
    pub entropy: f64,
    /// Σ mean critic target y over the critic batch.
    pub q1_mean: f64,
    /// Gradient steps summed.
    pub count: u64,
}

/// Wall time spent per phase of the gradient step.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PhaseTimes {
    /// Batch sampling and noise generation.
    pub sampling: Duration,
    /// Critic targets and critic updates.
    pub critic: Duration,
    /// Actor updates.
    pub actor: Duration,
    /// α updates.
    pub alpha: Duration,
}

/// The MASAC learner: all agents' networks and the reusable scratch of a gradient step.
pub struct Masac {
    /// Per-agent learnt state.
    pub agents: Vec<AgentState>,
    /// Gradient steps taken.
    pub grad_steps: u64,
    hyper: Hyper,
    scratch: Vec<Scratch>,
    /// Each agent's batch in two row halves, each its own task (see [`Part`]).
    halves: Vec<[Part; 2]>,
    /// Per-agent statistics since the last [`Masac::take_stats`].
    stats: Vec<AgentStats>,
    /// Accumulated phase times.
    pub times: PhaseTimes,
    /// Joint observations of the batch the α updates use.
    alpha_obs: Vec<f32>,
}

#[derive(Debug, Clone, Copy)]
struct Hyper {
    /// Learning agents N (the paper: 3).
    n_agents: usize,
    obs_dim: usize,
    dims: RowDims,
    batch: usize,
    real_rows: usize,
    gamma: f32,
    tau: f32,
    target_entropy: f32,
    clamp: LogStdClamp,
    actor_opt: AdamConfig,
    critic_opt: AdamConfig,
    alpha_opt: AdamConfig,
    threads: usize,
}

mod buffers;
mod losses;
mod phases;
#[cfg(test)]
mod tests;

use buffers::{joint_input, Part, Scratch};
use losses::{
    actor_loss_part, alpha_logp_part, alpha_step, apply_actor_step, combine_actor_parts,
    critic_target_part,
};
use phases::{on_agents, on_batches, on_critics, on_row_halves};

impl Masac {
    /// Fresh networks for `n_agents` agents with observations of `obs_dim` each, initialised
    /// from `init_rng` (agent by agent: actor, critic 1, critic 2; targets are exact copies).
    pub fn new(cfg: &TrainConfig, n_agents: usize, obs_dim: usize, init_rng: &mut Rng) -> Self {
        let dims = RowDims::joint(n_agents, obs_dim, ACT_DIM);
        let critic_in = dims.obs + dims.act;
        let agents = (0..n_agents)
            .map(|_| {
                let actor =
                    Net::pytorch_init(&Net::actor_shapes(obs_dim, cfg.actor_hidden), init_rng);
                let critics = [0, 1].map(|_| {
                    Net::pytorch_init(&Net::critic_shapes(critic_in, cfg.critic_hidden), init_rng)
                });
                AgentState {
                    actor_opt: AdamState::new(actor.len()),
                    critic_opts: [
                        AdamState::new(critics[0].len()),
                        AdamState::new(critics[1].len()),
                    ],
                    actor_target: actor.clone(),
                    critic_targets: critics.clone(),
                    actor,
                    critics,
                    log_alpha: cfg.log_alpha_init,
                    alpha_opt: AdamState::new(1),
                }
            })
            .collect();
        Self::from_agents(cfg, obs_dim, agents, 0)
    }

    /// A learner around existing agent states, one per agent (checkpoint restore).
    pub fn from_agents(
        cfg: &TrainConfig,
        obs_dim: usize,
        agents: Vec<AgentState>,
        grad_steps: u64,
    ) -> Self {
        let n_agents = agents.len();
        let dims = RowDims::joint(n_agents, obs_dim, ACT_DIM);
        let rows = cfg.batch_size;
        let critic_in = dims.obs + dims.act;
        let hyper = Hyper {
            n_agents,
            obs_dim,
            dims,
            batch: rows,
            real_rows: cfg.real_rows,
            gamma: cfg.gamma,
            tau: cfg.tau,
            target_entropy: cfg.target_entropy,
            clamp: LogStdClamp {
                min: cfg.log_std_min,
                max: cfg.log_std_max,
            },
            actor_opt: AdamConfig {
                weight_decay: cfg.actor_weight_decay,
                clip_norm: Some(cfg.actor_grad_clip),
                ..AdamConfig::new(f64::from(cfg.lr_actor))
            },
            critic_opt: AdamConfig::new(f64::from(cfg.lr_critic)),
            alpha_opt: AdamConfig::new(f64::from(cfg.lr_alpha)),
            threads: cfg.threads,
        };
        let half = rows / 2;
        let scratch = agents
            .iter()
            .map(|a| Scratch {
                critic_batch: Batch::new(dims, rows),
                critic_idx: Vec::with_capacity(rows),
                actor_idx: Vec::with_capacity(rows),
                actor_batch: Batch::new(dims, rows),
                target_eps: vec![0.0; n_agents * rows * ACT_DIM],
                actor_eps: vec![0.0; rows * ACT_DIM],
                alpha_eps: vec![0.0; rows * ACT_DIM],
                x: vec![0.0; rows * critic_in],
                y: vec![0.0; rows],
                q1_mean: 0.0,
                critic_grads: [vec![0.0; a.critics[0].len()], vec![0.0; a.critics[1].len()]],
                actor_grads: vec![0.0; a.actor.len()],
                critic_loss: [0.0; 2],
                critic_finite: [true; 2],
                actor_out: (0.0, 0.0),
                failure: None,
            })
            .collect();
        let halves = agents
            .iter()
            .map(|a| {
                [
                    Part::new(0, half, &hyper, a.actor.len()),
                    Part::new(half, rows - half, &hyper, a.actor.len()),
                ]
            })
            .collect();
        Self {
            agents,
            grad_steps,
            hyper,
            scratch,
            halves,
            stats: vec![AgentStats::default(); n_agents],
            times: PhaseTimes::default(),
            alpha_obs: vec![0.0; rows * dims.obs],
        }
    }

    /// Per-agent observation length.
    pub fn obs_dim(&self) -> usize {
        self.hyper.obs_dim
    }

    /// Learning agents N.
    pub fn n_agents(&self) -> usize {
        self.hyper.n_agents
    }

    /// The actor head's log-std clamp.
    pub fn clamp(&self) -> LogStdClamp {
        self.hyper.clamp
    }

    /// α_i = exp(log α_i).
    pub fn alpha(&self, i: usize) -> f32 {
        self.agents[i].log_alpha.exp()
    }

    /// Returns and resets the per-agent statistics.
    pub fn take_stats(&mut self) -> Vec<AgentStats> {
        let fresh = vec![AgentStats::default(); self.hyper.n_agents];
        std::mem::replace(&mut self.stats, fresh)
    }

    /// One gradient step of SPEC §5, in the paper's order: sample the batches, the critics'
    /// loss and step, the actors' loss and step, the temperatures α, the soft target updates.
    /// Batches: `batch − real_rows` rows from `ac`, then `real_rows` from `real` (for MASAC `ac`
    /// is `real`). Batch rows come from `replay_rng`, every reparameterisation noise from
    /// `learner_rng` (the run's streams, or recorded draws).
    ///
    /// Each phase runs its independent tasks (per batch, per row half, per critic or per agent:
    /// the four shapes of `phases`) on `threads` threads; the phases
    /// follow each other on this thread.
    pub fn gradient_step(
        &mut self,
        ac: &dyn TransitionSource,
        real: &ReplayBuffer,
        replay_rng: &mut dyn Draws,
        learner_rng: &mut dyn Draws,
    ) -> Result<(), Divergence> {
        let t0 = Instant::now();
        self.sample_batches(ac, real, replay_rng, learner_rng);
        let t1 = Instant::now();
        self.update_critics()?;
        let t2 = Instant::now();
        self.update_actors()?;
        let t3 = Instant::now();
        self.update_alphas()?;
        let t4 = Instant::now();
        // 4. Soft target updates: each target network moves right after its online network's
        // Adam step (in `update_critics` and `update_actors`). The targets are read only by the
        // critic targets of step 1, so the values are those of updating them here, bit for bit.
        self.record_step();
        self.times.sampling += t1 - t0;
        self.times.critic += t2 - t1;
        self.times.actor += t3 - t2;
        self.times.alpha += t4 - t3;
        self.grad_steps += 1;
        Ok(())
    }

    /// Step 0: every random number of the step first, on this thread, in the spec's order (critic
    /// batches in agent order with their target-actor noise, then the actor batches with their
    /// noise, then the α noise); then the batches' rows are copied, in parallel.
    fn sample_batches(
        &mut self,
        ac: &dyn TransitionSource,
        real: &ReplayBuffer,
        replay_rng: &mut dyn Draws,
        learner_rng: &mut dyn Draws,
    ) {
        let h = self.hyper;
        let rows = h.batch;
        let (n_ac, n_real) = (ac.len(), real.len());
        // One batch: its rows from `replay_rng`, then its noise from `learner_rng`.
        let mut draw = |idx: &mut Vec<usize>, eps: &mut [f32]| {
            draw_batch_rows(n_ac, n_real, h.real_rows, rows, replay_rng, idx);
            learner_rng.normals(eps);
        };
        for s in self.scratch.iter_mut() {
            draw(&mut s.critic_idx, &mut s.target_eps);
        }
        for s in self.scratch.iter_mut() {
            draw(&mut s.actor_idx, &mut s.actor_eps);
        }
        for s in self.scratch.iter_mut() {
            learner_rng.normals(&mut s.alpha_eps);
        }
        on_batches(h.threads, &mut self.scratch, |idx, batch, needs| {
            fill_batch(ac, real, h.real_rows, idx, batch, needs);
        });
    }

    /// Step 1, the critics: the targets `y` from the target actors and critics, then the six
    /// regressions on `mean((Q − y)²)`, each followed by its Adam step and its target's soft
    /// update.
    fn update_critics(&mut self) -> Result<(), Divergence> {
        let h = self.hyper;
        let rows = h.batch;
        let step = self.grad_steps;
        // 1a. Critic targets y_i (target actors and target critics only), on each row half.
        {
            let target_actors: Tasks<&Net> = self.agents.iter().map(|a| &a.actor_target).collect();
            on_row_halves(
                h.threads,
                &self.agents,
                &self.scratch,
                &mut self.halves,
                |i, agent, s, part| {
                    let (batch, eps) = (&s.critic_batch, &s.target_eps);
                    critic_target_part(&h, i, &target_actors, agent, batch, eps, part);
                },
            );
        }
        for (s, halves) in self.scratch.iter_mut().zip(&self.halves) {
            for p in halves {
                s.y[p.start..p.start + p.rows].copy_from_slice(&p.y);
            }
            s.q1_mean = s.y.iter().sum::<f32>() / rows as f32;
            let b = &s.critic_batch;
            joint_input(&b.obs, &b.act, h.dims, rows, &mut s.x);
        }
        // 1b. Six critic regressions, each followed by its target's soft update (step 4 of the
        // spec for the critics): the target critics were last read in 1a and are not read again
        // in this gradient step, so updating them here gives the same values as after the α
        // step, while the online weights are still in cache and inside a balanced phase.
        on_critics(h.threads, &mut self.agents, &mut self.scratch, |c| {
            *c.loss = critic_loss_grad(c.net, c.x, c.y, rows, c.grads);
            if c.loss.is_finite() {
                if c.opt.step(&h.critic_opt, &mut c.net.params, c.grads).finite {
                    c.target.soft_update_from(c.net, h.tau);
                } else {
                    *c.loss = f32::NAN;
                }
            }
            *c.finite = c.net.is_finite();
        });
        for (i, s) in self.scratch.iter().enumerate() {
            for c in 0..2 {
                if !s.critic_loss[c].is_finite() {
                    return Err(diverged(
                        step,
                        format!("critic {} of agent {i}", c + 1),
                        "loss or gradient",
                    ));
                }
                if !s.critic_finite[c] {
                    return Err(diverged(
                        step,
                        format!("critic {} of agent {i}", c + 1),
                        "weights",
                    ));
                }
            }
        }
        Ok(())
    }

    /// Step 2, the actors, each on its own batch through its own updated critics: the loss
    /// `mean(α log π − min(Q₁, Q₂))` and its gradient on two row halves, then the Adam step and
    /// the target actor's soft update.
    fn update_actors(&mut self) -> Result<(), Divergence> {
        let h = self.hyper;
        let rows = h.batch;
        let step = self.grad_steps;
        on_row_halves(
            h.threads,
            &self.agents,
            &self.scratch,
            &mut self.halves,
            |i, agent, s, part| {
                actor_loss_part(&h, i, agent, &s.actor_batch, &s.actor_eps, part);
            },
        );
        on_agents(
            h.threads,
            &mut self.agents,
            &mut self.scratch,
            &self.halves,
            |agent, s, halves| {
                combine_actor_parts(s, halves, rows);
                apply_actor_step(&h, agent, s);
                // Step 4 for the target actor: it was last read in 1a, and the α step reads the
                // online actor only, so this is the value the spec's step 4 gives.
                if s.failure.is_none() {
                    agent.actor_target.soft_update_from(&agent.actor, h.tau);
                    if !agent.actor.is_finite() {
                        s.failure = Some("weights");
                    }
                }
            },
        );
        for (i, s) in self.scratch.iter_mut().enumerate() {
            if let Some(what) = s.failure.take() {
                return Err(diverged(step, format!("actor of agent {i}"), what));
            }
        }
        Ok(())
    }

    /// Step 3, the temperatures: one Adam step per agent on `−log α·(mean log π + H̄)`, with log π of
    /// fresh actions of its updated actor.
    fn update_alphas(&mut self) -> Result<(), Divergence> {
        let h = self.hyper;
        let rows = h.batch;
        let step = self.grad_steps;
        // Every agent uses the batch of the last agent's actor update, with its own obs.
        self.alpha_obs
            .copy_from_slice(&self.scratch[h.n_agents - 1].actor_batch.obs);
        let alpha_obs = &self.alpha_obs;
        on_row_halves(
            h.threads,
            &self.agents,
            &self.scratch,
            &mut self.halves,
            |i, agent, s, part| {
                alpha_logp_part(&h, i, alpha_obs, agent, &s.alpha_eps, part);
            },
        );
        for ((agent, halves), st) in self
            .agents
            .iter_mut()
            .zip(&self.halves)
            .zip(self.stats.iter_mut())
        {
            let sum: f64 = halves.iter().map(|p| p.alpha_logp_sum).sum();
            alpha_step(&h, sum / rows as f64, agent, st);
        }
        for (i, agent) in self.agents.iter().enumerate() {
            if !agent.log_alpha.is_finite() {
                return Err(diverged(step, format!("log alpha of agent {i}"), "weights"));
            }
        }
        Ok(())
    }

    /// The step's losses and estimates, added to the statistics of [`Masac::take_stats`].
    fn record_step(&mut self) {
        for (st, s) in self.stats.iter_mut().zip(&self.scratch) {
            st.qf1_loss += s.critic_loss[0] as f64;
            st.qf2_loss += s.critic_loss[1] as f64;
            st.actor_loss += s.actor_out.0 as f64;
            st.entropy += -s.actor_out.1 as f64;
            st.q1_mean += s.q1_mean as f64;
            st.count += 1;
        }
    }
}

fn diverged(grad_step: u64, network: String, what: &'static str) -> Divergence {
    Divergence {
        grad_step,
        network,
        what,
    }
}

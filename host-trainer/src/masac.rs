//! Multi-Agent Soft Actor-Critic: the networks of all agents and one gradient step (SPEC §5).
//!
//! A gradient step is: critics (all agents) → actors (all agents) → α (all agents) → soft target
//! updates, each agent drawing a fresh batch for its critic and another for its actor. Agent i's
//! critic update reads only target networks and its own critics, and agent i's actor update reads
//! only its own (already updated) critics, so the agents are independent within each phase. That
//! lets the phases run on several threads ([`crate::kernels::parallel`]) with results identical to the
//! sequential order: every random number is drawn up front on the calling thread, in agent order,
//! and each task only writes its own agent's state.

use crate::buffer::{
    draw_batch_rows, fill_batch, Batch, Needs, ReplayBuffer, RowDims, TransitionSource,
};
use crate::config::TrainConfig;
use crate::kernels::parallel::{for_each_parallel, Tasks};
use crate::nn::{
    actor_loss_grad, actor_sample, critic_loss_grad, critic_value, ActorLossInputs, LogStdClamp,
    Net,
};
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

/// Per-agent buffers reused by every gradient step.
struct Scratch {
    critic_batch: Batch,
    actor_batch: Batch,
    /// The rows drawn for each batch, before they are copied.
    critic_idx: Vec<usize>,
    actor_idx: Vec<usize>,
    /// Noise of the target actors for the critic target, agent-major `N × rows × 2`.
    target_eps: Vec<f32>,
    actor_eps: Vec<f32>,
    alpha_eps: Vec<f32>,
    /// Critic input `[o|a]`, rows × (obs + act).
    x: Vec<f32>,
    y: Vec<f32>,
    /// Mean critic target y of the batch (metrics).
    q1_mean: f32,
    critic_grads: [Vec<f32>; 2],
    actor_grads: Vec<f32>,
    /// Results of the tasks, read back on the calling thread.
    critic_loss: [f32; 2],
    /// Whether each critic's weights are finite after its step (checked in its task, where
    /// they are still in cache).
    critic_finite: [bool; 2],
    actor_out: (f32, f32),
    failure: Option<&'static str>,
}

/// Scratch for one row range `start..start + rows` of an agent's batch.
///
/// The critic targets, the actor loss and the α step's log π are split into two fixed halves of
/// the batch so that every phase has 2·N equal tasks (balanced on two cores). The split does not
/// depend on the thread count, so results are identical for any number of threads; the actor
/// gradient of the whole batch is the row-weighted mean of the two halves' gradients.
struct Part {
    start: usize,
    rows: usize,
    obs_slice: Vec<f32>,
    act_tmp: Vec<f32>,
    next_logp_all: Vec<f32>,
    next_act: Vec<f32>,
    x: Vec<f32>,
    q: [Vec<f32>; 2],
    y: Vec<f32>,
    left: Vec<f32>,
    right: Vec<f32>,
    grads: Vec<f32>,
    loss: f32,
    mean_logp: f32,
    /// log π of the α step's fresh actions on this part's rows, and their sum.
    alpha_logp: Vec<f32>,
    alpha_logp_sum: f64,
}

impl Part {
    fn new(start: usize, rows: usize, h: &Hyper, actor_len: usize) -> Self {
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
fn joint_input(obs: &[f32], act: &[f32], dims: RowDims, rows: usize, x: &mut [f32]) {
    let w = dims.obs + dims.act;
    for r in 0..rows {
        x[r * w..r * w + dims.obs].copy_from_slice(&obs[r * dims.obs..(r + 1) * dims.obs]);
        x[r * w + dims.obs..(r + 1) * w].copy_from_slice(&act[r * dims.act..(r + 1) * dims.act]);
    }
}

/// Copies agent `j`'s observation columns of `rows` joint rows into `out` (rows × obs_dim).
fn agent_obs(joint: &[f32], obs_dim: usize, j: usize, rows: usize, out: &mut [f32]) {
    let w = joint.len() / rows.max(1);
    for r in 0..rows {
        out[r * obs_dim..(r + 1) * obs_dim]
            .copy_from_slice(&joint[r * w + j * obs_dim..r * w + (j + 1) * obs_dim]);
    }
}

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
    /// the four shapes of the "parallel phases" section below) on `threads` threads; the phases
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
        for s in self.scratch.iter_mut() {
            draw_batch_rows(
                n_ac,
                n_real,
                h.real_rows,
                rows,
                replay_rng,
                &mut s.critic_idx,
            );
            learner_rng.normals(&mut s.target_eps);
        }
        for s in self.scratch.iter_mut() {
            draw_batch_rows(
                n_ac,
                n_real,
                h.real_rows,
                rows,
                replay_rng,
                &mut s.actor_idx,
            );
            learner_rng.normals(&mut s.actor_eps);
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

// The parallel phases. Each phase of a gradient step is a list of independent tasks for
// `for_each_parallel`, in one of four shapes; the functions below build those lists, so the
// threading is written once and the steps above say only what one task computes. The lists are
// agent-major and fixed, and no task draws random numbers, so the results do not depend on the
// thread count (`crate::kernels::parallel`'s contract).

/// One task per batch to fill (2·N): every agent's critic batch, then every actor batch (which
/// the actor and α updates read `(o, a)` of only), the order of the draws.
fn on_batches(
    threads: usize,
    scratch: &mut [Scratch],
    task: impl Fn(&[usize], &mut Batch, Needs) + Sync,
) {
    let (critic, actor): (Tasks<_>, Tasks<_>) = scratch
        .iter_mut()
        .map(|s| {
            (
                (&s.critic_idx, &mut s.critic_batch, Needs::Transition),
                (&s.actor_idx, &mut s.actor_batch, Needs::ObsAct),
            )
        })
        .unzip();
    let mut tasks: Tasks<_> = critic.into_iter().chain(actor).collect();
    for_each_parallel(&mut tasks, threads, |(idx, batch, needs)| {
        task(idx, batch, *needs)
    });
}

/// One task per row half of every agent's batch (2·N): agent i, its state and buffers (read
/// only), and the half's own scratch.
fn on_row_halves(
    threads: usize,
    agents: &[AgentState],
    scratch: &[Scratch],
    halves: &mut [[Part; 2]],
    task: impl Fn(usize, &AgentState, &Scratch, &mut Part) + Sync,
) {
    let mut tasks = Tasks::new();
    for (i, ((agent, s), [p0, p1])) in agents.iter().zip(scratch).zip(halves).enumerate() {
        tasks.push((i, agent, s, p0));
        tasks.push((i, agent, s, p1));
    }
    for_each_parallel(&mut tasks, threads, |(i, agent, s, part)| {
        task(*i, agent, s, part)
    });
}

/// One twin critic's regression: its networks and optimiser, its gradient buffer and result
/// slots, and its agent's critic input and targets.
struct CriticTask<'a> {
    net: &'a mut Net,
    target: &'a mut Net,
    opt: &'a mut AdamState,
    grads: &'a mut [f32],
    loss: &'a mut f32,
    finite: &'a mut bool,
    x: &'a [f32],
    y: &'a [f32],
}

/// One task per twin critic of every agent (2·N).
fn on_critics(
    threads: usize,
    agents: &mut [AgentState],
    scratch: &mut [Scratch],
    task: impl Fn(&mut CriticTask<'_>) + Sync,
) {
    let mut tasks = Tasks::new();
    for (agent, s) in agents.iter_mut().zip(scratch) {
        let AgentState {
            critics: [c1, c2],
            critic_opts: [o1, o2],
            critic_targets: [t1, t2],
            ..
        } = agent;
        let Scratch {
            x,
            y,
            critic_grads: [g1, g2],
            critic_loss: [l1, l2],
            critic_finite: [f1, f2],
            ..
        } = s;
        let (x, y) = (&x[..], &y[..]);
        for (net, target, opt, grads, loss, finite) in
            [(c1, t1, o1, g1, l1, f1), (c2, t2, o2, g2, l2, f2)]
        {
            tasks.push(CriticTask {
                net,
                target,
                opt,
                grads,
                loss,
                finite,
                x,
                y,
            });
        }
    }
    for_each_parallel(&mut tasks, threads, task);
}

/// One task per agent (N): its state, its buffers, and its two row halves' results.
fn on_agents(
    threads: usize,
    agents: &mut [AgentState],
    scratch: &mut [Scratch],
    halves: &[[Part; 2]],
    task: impl Fn(&mut AgentState, &mut Scratch, &[Part; 2]) + Sync,
) {
    let mut tasks: Tasks<_> = agents.iter_mut().zip(scratch).zip(halves).collect();
    for_each_parallel(&mut tasks, threads, |((agent, s), halves)| {
        task(agent, s, halves)
    });
}

/// Agent i's log π of fresh actions (noise `eps`, whole batch) on the rows of `part` of its
/// own observations in `alpha_obs`, summed into `part.alpha_logp_sum`.
fn alpha_logp_part(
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
fn alpha_step(h: &Hyper, mean_logp: f64, agent: &mut AgentState, stats: &mut AgentStats) {
    let shifted = (mean_logp + h.target_entropy as f64) as f32;
    stats.alpha_loss += (-agent.log_alpha * shifted) as f64;
    let mut grad = [-shifted];
    let mut param = [agent.log_alpha];
    agent.alpha_opt.step(&h.alpha_opt, &mut param, &mut grad);
    agent.log_alpha = param[0];
}

fn diverged(grad_step: u64, network: String, what: &'static str) -> Divergence {
    Divergence {
        grad_step,
        network,
        what,
    }
}

/// y_i = r + γ(1−d)(min(Q'^1_i, Q'^2_i)(o', a') − α_i·log π'_i(a'_i|o'_i)) for the rows of
/// `part`, with a'_j from the target actors and noise `eps` (agent-major, whole batch).
fn critic_target_part(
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
fn actor_loss_part(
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
fn combine_actor_parts(s: &mut Scratch, halves: &[Part; 2], rows: usize) {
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
fn apply_actor_step(h: &Hyper, agent: &mut AgentState, s: &mut Scratch) {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{fill_normal, stream_rng, Stream};

    const OBS: usize = 3;
    /// The paper's team size.
    const N: usize = 3;

    fn tiny_config() -> TrainConfig {
        TrainConfig {
            actor_hidden: 5,
            critic_hidden: 6,
            batch_size: 4,
            real_rows: 1,
            ..TrainConfig::default()
        }
    }

    /// Plain f64 forward of a ReLU MLP (hidden layers 0..2), written independently of `nets`.
    fn forward(net: &Net, layers: &[usize], x: &[f64]) -> Vec<f64> {
        let mut h = x.to_vec();
        for (n, &l) in layers.iter().enumerate() {
            let (i, o) = net.shapes[l];
            let (w, b) = net.layer(l);
            let out: Vec<f64> = (0..o)
                .map(|k| b[k] as f64 + (0..i).map(|j| h[j] * w[j * o + k] as f64).sum::<f64>())
                .collect();
            h = if n < 2 {
                out.into_iter().map(|v| v.max(0.0)).collect()
            } else {
                out
            };
        }
        h
    }

    /// Plain tanh-Gaussian sample: (action, log-prob) from the SPEC §5 formula.
    fn plain_policy(actor: &Net, obs: &[f64], eps: [f64; 2]) -> ([f64; 2], f64) {
        let mu = forward(actor, &[0, 1, 2], obs);
        let rho = forward(actor, &[0, 1, 3], obs);
        let mut a = [0.0; 2];
        let mut logp = 0.0;
        for d in 0..2 {
            let ls = rho[d].clamp(-20.0, 2.0);
            let u = mu[d] + ls.exp() * eps[d];
            a[d] = u.tanh();
            logp += -0.5 * eps[d] * eps[d] - ls - 0.5 * (2.0 * std::f64::consts::PI).ln();
            logp -= 2.0 * (2f64.ln() - u - (-2.0 * u).exp().ln_1p());
        }
        (a, logp)
    }

    /// A learner of `n` agents with random batches and targets that differ from the online
    /// networks. The plain-computation tests run for the paper's three agents and for five.
    fn filled_learner(n: usize) -> (Masac, TrainConfig) {
        let cfg = tiny_config();
        let mut rng = stream_rng(11, Stream::Init);
        let mut m = Masac::new(&cfg, n, OBS, &mut rng);
        // Make the targets differ from the online networks so the test can tell them apart.
        for a in m.agents.iter_mut() {
            for p in a.actor_target.params.iter_mut() {
                *p *= 0.7;
            }
            for c in a.critic_targets.iter_mut() {
                for p in c.params.iter_mut() {
                    *p += 0.05;
                }
            }
            a.log_alpha = -0.4;
        }
        let mut data = stream_rng(12, Stream::Replay);
        for s in m.scratch.iter_mut() {
            for v in s
                .critic_batch
                .obs
                .iter_mut()
                .chain(s.critic_batch.next_obs.iter_mut())
                .chain(s.actor_batch.obs.iter_mut())
            {
                *v = crate::rng::standard_normal(&mut data);
            }
            for v in s
                .critic_batch
                .act
                .iter_mut()
                .chain(s.actor_batch.act.iter_mut())
            {
                *v = crate::rng::standard_normal(&mut data).tanh();
            }
            for (r, v) in s.critic_batch.rew.iter_mut().enumerate() {
                *v = r as f32 - 1.5;
            }
            s.critic_batch.done.fill(0.0);
            fill_normal(&mut data, &mut s.target_eps);
            fill_normal(&mut data, &mut s.actor_eps);
        }
        (m, cfg)
    }

    #[test]
    fn critic_target_matches_plain_computation() {
        for n in [N, 5] {
            critic_target_matches_plain_computation_for(n);
        }
    }

    fn critic_target_matches_plain_computation_for(n: usize) {
        let (mut m, cfg) = filled_learner(n);
        let rows = cfg.batch_size;
        for i in 0..n {
            let targets: Vec<&Net> = m.agents.iter().map(|a| &a.actor_target).collect();
            let h = m.hyper;
            let agent = m.agents[i].clone();
            let s = &mut m.scratch[i];
            for part in m.halves[i].iter_mut() {
                critic_target_part(
                    &h,
                    i,
                    &targets,
                    &agent,
                    &s.critic_batch,
                    &s.target_eps,
                    part,
                );
                s.y[part.start..part.start + part.rows].copy_from_slice(&part.y);
            }
            let s = &m.scratch[i];
            let b = &s.critic_batch;
            for r in 0..rows {
                let next_obs: Vec<f64> = b.next_obs[r * n * OBS..(r + 1) * n * OBS]
                    .iter()
                    .map(|&v| v as f64)
                    .collect();
                let mut joint_act = Vec::new();
                let mut own_logp = 0.0;
                for (j, a) in m.agents.iter().enumerate() {
                    let k = (j * rows + r) * 2;
                    let eps = [s.target_eps[k] as f64, s.target_eps[k + 1] as f64];
                    let own_obs = &next_obs[j * OBS..(j + 1) * OBS];
                    let (act, lp) = plain_policy(&a.actor_target, own_obs, eps);
                    joint_act.extend_from_slice(&act);
                    if j == i {
                        own_logp = lp;
                    }
                }
                let x: Vec<f64> = next_obs.iter().copied().chain(joint_act).collect();
                let q1 = forward(&agent.critic_targets[0], &[0, 1, 2], &x)[0];
                let q2 = forward(&agent.critic_targets[1], &[0, 1, 2], &x)[0];
                let alpha = (-0.4f64).exp();
                let y = b.rew[r] as f64 + 0.95 * (q1.min(q2) - alpha * own_logp);
                assert!(
                    (s.y[r] as f64 - y).abs() < 1e-4,
                    "{n} agents, agent {i} row {r}: {} vs {y}",
                    s.y[r]
                );
            }
        }
    }

    /// The actor loss of agent i with its own action resampled and the others from the batch.
    /// Row r of agent i's actor batch in f64: `(Q₁, Q₂, log π)` with `actor` sampling the
    /// agent's own action (its noise from the batch's), the other actions from the batch.
    fn plain_actor_row(m: &Masac, i: usize, actor: &Net, r: usize) -> (f64, f64, f64) {
        let s = &m.scratch[i];
        let b = &s.actor_batch;
        let n = m.n_agents();
        let obs: Vec<f64> = b.obs[r * n * OBS..(r + 1) * n * OBS]
            .iter()
            .map(|&v| v as f64)
            .collect();
        let eps = [s.actor_eps[2 * r] as f64, s.actor_eps[2 * r + 1] as f64];
        let (a_i, logp) = plain_policy(actor, &obs[i * OBS..(i + 1) * OBS], eps);
        let mut act: Vec<f64> = b.act[r * 2 * n..(r + 1) * 2 * n]
            .iter()
            .map(|&v| v as f64)
            .collect();
        act[2 * i..2 * i + 2].copy_from_slice(&a_i);
        let x: Vec<f64> = obs.into_iter().chain(act).collect();
        let q1 = forward(&m.agents[i].critics[0], &[0, 1, 2], &x)[0];
        let q2 = forward(&m.agents[i].critics[1], &[0, 1, 2], &x)[0];
        (q1, q2, logp)
    }

    fn plain_actor_loss(m: &Masac, i: usize, actor: &Net) -> f64 {
        let rows = m.scratch[i].actor_batch.rows;
        let alpha = (m.agents[i].log_alpha as f64).exp();
        let total: f64 = (0..rows)
            .map(|r| {
                let (q1, q2, logp) = plain_actor_row(m, i, actor, r);
                alpha * logp - q1.min(q2)
            })
            .sum();
        total / rows as f64
    }

    /// `Q₁ − Q₂` of agent i on each row of its actor batch, with the policy's own action.
    fn critic_gaps(m: &Masac, i: usize) -> Vec<f64> {
        (0..m.scratch[i].actor_batch.rows)
            .map(|r| {
                let (q1, q2, _) = plain_actor_row(m, i, &m.agents[i].actor, r);
                q1 - q2
            })
            .collect()
    }

    /// The α step split into its two row halves: the mean log π against the plain policy on the
    /// agent's own observations, and the first Adam step of log α, which for one parameter is
    /// `−lr · g / (|g| + ε)` with `g = −(mean log π + H̄)`.
    #[test]
    fn alpha_step_matches_plain_computation() {
        for n in [N, 5] {
            alpha_step_matches_plain_computation_for(n);
        }
    }

    fn alpha_step_matches_plain_computation_for(n: usize) {
        let (mut m, _) = filled_learner(n);
        let h = m.hyper;
        let mut data = stream_rng(13, Stream::Learner);
        let w = n * OBS;
        let alpha_obs: Vec<f32> = (0..h.batch * w)
            .map(|_| crate::rng::standard_normal(&mut data))
            .collect();
        for i in 0..n {
            fill_normal(&mut data, &mut m.scratch[i].alpha_eps);
            let eps = m.scratch[i].alpha_eps.clone();
            let want_mean = (0..h.batch)
                .map(|r| {
                    let obs: Vec<f64> = alpha_obs[r * w + i * OBS..r * w + (i + 1) * OBS]
                        .iter()
                        .map(|&v| v as f64)
                        .collect();
                    let e = [eps[2 * r] as f64, eps[2 * r + 1] as f64];
                    plain_policy(&m.agents[i].actor, &obs, e).1
                })
                .sum::<f64>()
                / h.batch as f64;
            let agent = m.agents[i].clone();
            let halves = &mut m.halves[i];
            for part in halves.iter_mut() {
                alpha_logp_part(&h, i, &alpha_obs, &agent, &eps, part);
            }
            let mean: f64 = halves.iter().map(|p| p.alpha_logp_sum).sum::<f64>() / h.batch as f64;
            assert!(
                (mean - want_mean).abs() < 1e-4,
                "agent {i}: {mean} vs {want_mean}"
            );
            let before = m.agents[i].log_alpha as f64;
            let mut stats = AgentStats::default();
            alpha_step(&h, mean, &mut m.agents[i], &mut stats);
            let g = -(want_mean + h.target_entropy as f64);
            let want = before - h.alpha_opt.lr * g / (g.abs() + 1e-8);
            let got = m.agents[i].log_alpha as f64;
            assert!(
                (got - want).abs() < 1e-6,
                "agent {i}: log α {got} vs {want}"
            );
            assert!(
                (stats.alpha_loss - before * g).abs() < 1e-4,
                "agent {i}: α loss"
            );
            // A second step with another mean log π: unlike the first (which moves by lr
            // whatever |g|), it depends on the two gradients' sizes. PyTorch's Adam by hand,
            // in f64: m = 0.9m + 0.1g, v = 0.999v + 0.001g², θ −= lr·m̂ / (√v̂ + ε).
            // g₂ = −3·g₁: the step is then about −0.49·lr.
            let mean2 = 3.0 * g - h.target_entropy as f64;
            alpha_step(&h, mean2, &mut m.agents[i], &mut stats);
            let g2 = -(mean2 + h.target_entropy as f64);
            let lr = h.alpha_opt.lr;
            let (m1, v1) = (0.1 * g, 0.001 * g * g);
            let (m2, v2) = (0.9 * m1 + 0.1 * g2, 0.999 * v1 + 0.001 * g2 * g2);
            let step2 = lr * (m2 / (1.0 - 0.81)) / ((v2 / (1.0 - 0.999f64.powi(2))).sqrt() + 1e-8);
            let want2 = want - step2;
            let got2 = m.agents[i].log_alpha as f64;
            assert!(
                (got2 - want2).abs() < 1e-6,
                "agent {i}: log α after two steps {got2} vs {want2}"
            );
            // The second step's size is not lr: it carries the gradients' magnitudes.
            assert!((step2.abs() - lr).abs() > 1e-5, "agent {i}: step {step2}");
        }
    }

    #[test]
    fn actor_loss_and_gradient_match_plain_computation() {
        for n in [N, 5] {
            actor_loss_and_gradient_match_plain_computation_for(n);
        }
    }

    fn actor_loss_and_gradient_match_plain_computation_for(n: usize) {
        let (mut m, _) = filled_learner(n);
        let h = m.hyper;
        for i in 0..n {
            // Each critic's backward pass runs on the rows where it is the minimum: both kinds
            // of row must be present for the test to check that split.
            // Shift critic 1's output bias to the middle of the two gaps around the median,
            // so that it is the minimum on half of the rows and critic 2 on the others.
            let mut gaps = critic_gaps(&m, i);
            gaps.sort_by(f64::total_cmp);
            let mid = (gaps[h.batch / 2 - 1] + gaps[h.batch / 2]) / 2.0;
            let last = m.agents[i].critics[0].params.len() - 1;
            m.agents[i].critics[0].params[last] -= mid as f32;
            let first = critic_gaps(&m, i).iter().filter(|&&g| g <= 0.0).count();
            assert_eq!(first, h.batch / 2, "agent {i}");
            let before = m.agents[i].actor.clone();
            let want = plain_actor_loss(&m, i, &before);
            let agent = m.agents[i].clone();
            let s = &mut m.scratch[i];
            for part in m.halves[i].iter_mut() {
                actor_loss_part(&h, i, &agent, &s.actor_batch, &s.actor_eps, part);
            }
            combine_actor_parts(s, &m.halves[i], h.batch);
            let got = s.actor_out.0 as f64;
            assert!((got - want).abs() < 1e-4, "agent {i}: loss {got} vs {want}");
            let grads = s.actor_grads.clone();
            // The whole-batch gradient against central differences of the plain (f64) loss,
            // for every parameter, each with the step its f32 value really took: within 1e-5
            // of the gradient's largest entry (measured: below 1e-6, f32 rounding and the
            // kernels' fast tanh, exp and softplus; the old bound of 2e-3·(1 + |fd|) accepted
            // 20 % errors on entries near 1e-2). Steps of ±2e-4: at ±1e-3 one row of the
            // five-agent case crosses a ReLU or twin-min kink, which a difference cannot see.
            let fd: Vec<f64> = (0..grads.len())
                .map(|k| {
                    let (mut plus, mut minus) = (before.clone(), before.clone());
                    plus.params[k] += 2e-4;
                    minus.params[k] -= 2e-4;
                    let step = plus.params[k] as f64 - minus.params[k] as f64;
                    (plain_actor_loss(&m, i, &plus) - plain_actor_loss(&m, i, &minus)) / step
                })
                .collect();
            let scale = fd.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            for (k, (&grad, &d)) in grads.iter().zip(&fd).enumerate() {
                assert!(
                    (grad as f64 - d).abs() <= 1e-5 * scale,
                    "agent {i} param {k}: {grad} vs {d} (scale {scale})"
                );
            }
        }
    }

    /// A replay buffer of 8 transitions `(o, a, r, o' = o, done = 0)` of the tests' three agents,
    /// each row filled with the constants `(obs, act, reward)` that `row(t)` gives.
    fn eight_transitions(row: impl Fn(usize) -> (f32, f32, f32)) -> ReplayBuffer {
        let mut buf = ReplayBuffer::new(RowDims { obs: 9, act: 6 }, 16);
        for t in 0..8 {
            let (obs, act, rew) = row(t);
            let o = [obs; 9];
            buf.push(&o, &[act; 6], rew, &o, 0.0);
        }
        buf
    }

    /// SPEC §5 step 4: after a gradient step every target network is `(1−τ)θ'_before + τθ_after`
    /// of its online network (the soft updates run inside the step's phases, right after each
    /// Adam step), and the online networks did change.
    #[test]
    fn targets_are_polyak_averages_of_the_updated_networks() {
        let cfg = tiny_config();
        let mut rng = stream_rng(5, Stream::Init);
        let buf = eight_transitions(|t| (t as f32 * 0.1 - 0.3, 0.2, t as f32 - 4.0));
        let mut m = Masac::new(&cfg, N, OBS, &mut rng);
        for a in m.agents.iter_mut() {
            // Targets unequal to their online networks, so the average is visible.
            a.actor_target.params.iter_mut().for_each(|p| *p *= 0.5);
            for c in a.critic_targets.iter_mut() {
                c.params.iter_mut().for_each(|p| *p -= 0.1);
            }
        }
        let before: Vec<AgentState> = m.agents.clone();
        let (mut replay, mut noise) = (
            stream_rng(5, Stream::Replay),
            stream_rng(5, Stream::Learner),
        );
        m.gradient_step(&buf, &buf, &mut replay, &mut noise)
            .unwrap();
        let tau = f64::from(cfg.tau);
        let check =
            |name: &str, old_target: &Net, online_before: &Net, online: &Net, target: &Net| {
                assert_ne!(online.params, online_before.params, "{name}: no update");
                for (k, &t) in target.params.iter().enumerate() {
                    let want = (1.0 - tau) * f64::from(old_target.params[k])
                        + tau * f64::from(online.params[k]);
                    assert!((f64::from(t) - want).abs() < 1e-6, "{name} parameter {k}");
                }
            };
        for (i, (a, b)) in m.agents.iter().zip(&before).enumerate() {
            check(
                &format!("actor {i}"),
                &b.actor_target,
                &b.actor,
                &a.actor,
                &a.actor_target,
            );
            for c in 0..2 {
                check(
                    &format!("critic {c} of {i}"),
                    &b.critic_targets[c],
                    &b.critics[c],
                    &a.critics[c],
                    &a.critic_targets[c],
                );
            }
        }
    }

    #[test]
    fn non_finite_weights_stop_the_step_naming_the_network() {
        let cfg = tiny_config();
        let mut rng = stream_rng(3, Stream::Init);
        let buf = eight_transitions(|t| (t as f32 * 0.1, 0.1, -1.0));
        let mut replay = stream_rng(3, Stream::Replay);
        let mut noise = stream_rng(3, Stream::Learner);

        let mut m = Masac::new(&cfg, N, OBS, &mut rng);
        m.gradient_step(&buf, &buf, &mut replay, &mut noise)
            .unwrap();
        m.agents[1].critics[1].params[0] = f32::NAN;
        let err = m
            .gradient_step(&buf, &buf, &mut replay, &mut noise)
            .unwrap_err();
        assert_eq!(err.network, "critic 2 of agent 1");
        assert_eq!(err.grad_step, 1);

        let mut m = Masac::new(&cfg, N, OBS, &mut rng);
        m.agents[2].actor.params[1] = f32::INFINITY;
        let err = m
            .gradient_step(&buf, &buf, &mut replay, &mut noise)
            .unwrap_err();
        assert_eq!(err.network, "actor of agent 2");
        assert!(err.to_string().contains("not finite"), "{err}");
    }
}

//! The training run: the episode loop of SPEC §4 and the per-learner-call schedule of §7.
//!
//! The world is the configuration's [`SwarmWorld`] (the paper's presets reproduce its `Env`
//! bit for bit), with N learning agents and episodes of `episode_len` steps (the presets: 3
//! and 25; the text below uses the presets' numbers).
//!
//! Per episode: reset the world from `episode_rng(seed, episode)`, then for t = 0..24 pick each
//! agent's action (uniform for the very first step of the run, else a sample from its actor), make
//! the *learner call* — store `(o_old, a_old, R, o_t, done = 0)`, run the schedule, remember
//! `(o_t, a_t)` — and only then step the world. The 25th transition is therefore never stored
//! (unless `store_final_transition`), and `k` counts 25 learner calls per episode.
//!
//! The schedule of one learner call, in order:
//! 1. store the transition in B_env (FIFO);
//! 2. the model hook, if any (MAMBPO: model training if due → rollout generation into B_model);
//! 3. if `k > warmup_calls` and `|B_env| ≥ batch`: G gradient steps, each batch drawing
//!    `batch − real_rows` rows from the hook's AC source (B_env when there is no hook) and
//!    `real_rows` from B_env.

use crate::buffer::RowDims;
use crate::buffer::{ReplayBuffer, TransitionSource};
use crate::config::TrainConfig;
use crate::masac::{AgentState, AgentStats, Divergence, Masac, ACT_DIM};
use crate::nn::actor_sample;
use crate::rng::{fill_normal, stream_rng, uniform_pm1, Draws, Rng, Stream};
use firmware_sim::world::episode_rng;
use firmware_sim::world::swarm::{SwarmTracker, SwarmWorld};
use serde::{Deserialize, Serialize};

/// The world of a run configuration. A configuration that passed [`TrainConfig::validate`]
/// always builds one; others get the world's own message.
pub fn build_world(cfg: &TrainConfig) -> Result<SwarmWorld, TrainError> {
    SwarmWorld::new(cfg.world_spec()).map_err(|e| TrainError::World(e.to_string()))
}

/// What a run holds in memory at its largest, estimated from its configuration, in bytes. The
/// replay buffer dominates for large swarms: each row holds the joint observation twice, so it
/// grows with N² under the paper's full observation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MemoryEstimate {
    /// B_env at capacity.
    pub replay_buffer: u64,
    /// Every agent's actor and twin critics with their targets, Adam moments and gradients.
    pub networks: u64,
    /// The gradient step's batches and per-row scratch.
    pub batches: u64,
    /// MAMBPO's B_model and ensemble (0 for MASAC).
    pub model: u64,
}

impl MemoryEstimate {
    /// The peak: a resume point serialises a copy of the whole state next to the live one, so
    /// the buffer is counted three times (live, copied, encoded) and the networks twice.
    pub fn peak(&self) -> u64 {
        3 * self.replay_buffer + 2 * self.networks + self.batches + self.model
    }
}

/// The memory a run of `cfg` needs ([`MemoryEstimate`]).
pub fn memory_estimate(cfg: &TrainConfig) -> Result<MemoryEstimate, TrainError> {
    use crate::nn::Net;
    let world = build_world(cfg)?;
    let (n, o) = (world.n_robots() as u64, world.obs_dim() as u64);
    let dims = RowDims::joint(n as usize, o as usize, ACT_DIM);
    let (joint_obs, joint_act) = (dims.obs as u64, dims.act as u64);
    let row = (2 * joint_obs + joint_act + 2) * 4;
    let params = |shapes: Vec<(usize, usize)>| -> u64 {
        shapes.iter().map(|&(i, o)| (i * o + o) as u64).sum()
    };
    let actor = params(Net::actor_shapes(o as usize, cfg.actor_hidden));
    let critic = params(Net::critic_shapes(
        (joint_obs + joint_act) as usize,
        cfg.critic_hidden,
    ));
    let batch = cfg.batch_size as u64;
    // Online, target, two Adam moments, gradient and a spare copy of each network.
    let networks = n * (actor + 2 * critic) * 4 * 6;
    // A critic and an actor batch per agent, and about four critic-input-wide temporaries.
    let batches = n * (2 * batch * row + 4 * batch * (joint_obs + joint_act) * 4);
    let model = match cfg.algo {
        crate::config::Algo::Masac => 0,
        crate::config::Algo::Mambpo => {
            let rows = cfg.model_rollouts_per_grad_step as u64 * u64::from(cfg.grad_steps);
            let (x, y, h) = (
                joint_obs + joint_act,
                joint_obs + 1,
                cfg.model_hidden as u64,
            );
            let member = x * h + 3 * h * h + h * 2 * y + 5 * h + 2 * y;
            let ensemble = cfg.model_ensemble as u64 * member * 4 * 5;
            let activations =
                cfg.model_ensemble as u64 * cfg.model_batch_size as u64 * (4 * h + 2 * y) * 4 * 3;
            rows * row + ensemble + activations
        }
    };
    Ok(MemoryEstimate {
        replay_buffer: cfg.buffer_capacity as u64 * row,
        networks,
        batches,
        model,
    })
}

/// Why training stopped early.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// A non-finite loss, gradient or weight.
    #[error(transparent)]
    Divergence(#[from] Divergence),
    /// The model hook failed.
    #[error("world model: {0}")]
    Model(String),
    /// A restored state does not fit the configuration.
    #[error("state does not match the configuration: {0}")]
    Mismatch(String),
    /// The configured world cannot be built.
    #[error("scenario: {0}")]
    World(String),
}

/// What a model hook sees at a learner call (MAMBPO plugs in here).
pub struct HookContext<'a> {
    /// Learner-call counter k (the call being made).
    pub k: u64,
    /// Whether gradient steps follow in this call (k > warm-up and B_env holds a batch).
    pub policy_due: bool,
    /// Gradient steps per env step, G.
    pub grad_steps: u32,
    /// The real buffer B_env, already holding this call's transition.
    pub real: &'a ReplayBuffer,
    /// The current agents (online actors for rollouts).
    pub masac: &'a Masac,
    /// The model-sampling random stream.
    pub rng: &'a mut Rng,
    /// The replay stream in the state the gradient steps will start from (read-only: MAMBPO's
    /// drawn-rows shortcut replays it to learn which B_model rows the batches will draw).
    pub replay: &'a Rng,
}

/// A world-model extension of the schedule (SPEC §6–§7).
pub trait ModelHook: Send {
    /// Runs after the transition is stored and before the gradient steps: model training if
    /// due, then rollout generation if `policy_due`.
    fn before_policy_updates(&mut self, ctx: HookContext<'_>) -> Result<(), String>;
    /// The AC buffer the gradient steps draw `batch − real_rows` rows from.
    fn ac_source(&self) -> &dyn TransitionSource;
    /// Serialised hook state for checkpoints.
    fn save_state(&self) -> Vec<u8>;
    /// Restores [`ModelHook::save_state`] output.
    fn load_state(&mut self, bytes: &[u8]) -> Result<(), String>;
    /// Metrics of the last episode as (tag, value), e.g. `("losses/model_loss", 0.3)`.
    fn take_metrics(&mut self) -> Vec<(String, f64)> {
        Vec::new()
    }
    /// Checkpoint measurements (MAMBPO's R², SPEC §8) of the checkpoint after `episode`
    /// episodes, for the run's last checkpoint: the hook measures every other checkpoint at the
    /// first learner call after it, which the last one never gets.
    fn final_checkpoint_metrics(
        &self,
        _masac: &Masac,
        _episode: u64,
    ) -> Result<Vec<(String, f64)>, String> {
        Ok(Vec::new())
    }
}

/// The resumable state of a run: everything that influences what happens next.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct TrainState {
    /// The configuration the state was produced with.
    pub config: TrainConfig,
    /// Episodes completed.
    pub episode: u64,
    /// Learner calls made (k of the next call).
    pub k: u64,
    /// Gradient steps taken.
    pub grad_steps: u64,
    /// All agents' networks, optimisers and temperatures.
    pub agents: Vec<AgentState>,
    /// B_env.
    pub buffer: ReplayBuffer,
    /// Exploration stream.
    pub exploration: Rng,
    /// Replay stream.
    pub replay: Rng,
    /// Learner-noise stream.
    pub learner: Rng,
    /// Model stream.
    pub model_rng: Rng,
    /// Opaque state of the model hook (empty for MASAC).
    pub model_state: Vec<u8>,
    /// Training wall time so far, seconds (metrics only).
    pub wall_time_s: f64,
}

/// The result of one training episode.
#[derive(Debug, Clone)]
pub struct EpisodeReport {
    /// Index of the episode (0-based).
    pub episode: u64,
    /// Sum of the episode's team rewards (the logged return of every agent).
    pub ret: f64,
    /// Success flags of the stochastic training episode.
    pub outcome: SwarmTracker,
    /// Per-agent statistics of this episode's gradient steps.
    pub stats: Vec<AgentStats>,
    /// α of each agent at the end of the episode.
    pub alpha: Vec<f32>,
    /// Learner calls made so far.
    pub k: u64,
    /// Gradient steps taken so far.
    pub grad_steps: u64,
    /// Model-hook metrics.
    pub model_metrics: Vec<(String, f64)>,
}

/// A training run in memory.
pub struct Trainer {
    /// Resolved configuration.
    pub cfg: TrainConfig,
    /// The learner.
    pub masac: Masac,
    /// B_env.
    pub buffer: ReplayBuffer,
    exploration: Rng,
    replay: Rng,
    learner: Rng,
    model_rng: Rng,
    /// Episodes completed.
    pub episode: u64,
    /// Learner calls made.
    pub k: u64,
    /// Wall time of previous sessions of this run, seconds.
    pub wall_time_before_s: f64,
    model: Option<Box<dyn ModelHook>>,
    world: SwarmWorld,
    n_agents: usize,
    obs_dim: usize,
    episode_len: usize,
    /// The world's joint observation (f64, N × obs_dim), converted into `joint_obs`.
    obs: Vec<f64>,
    joint_obs: Vec<f32>,
    joint_act: Vec<f32>,
    /// `joint_act` as the world's per-robot forces.
    actions: Vec<[f64; ACT_DIM]>,
    old_obs: Vec<f32>,
    old_act: Vec<f32>,
    eps: [f32; ACT_DIM],
}

impl Trainer {
    /// A fresh run: networks initialised from the seed's init stream, empty buffer.
    pub fn new(cfg: TrainConfig) -> Result<Self, TrainError> {
        let world = build_world(&cfg)?;
        let (n_agents, obs_dim) = (world.n_robots(), world.obs_dim());
        let episode_len = world.episode_len();
        let mut init = stream_rng(cfg.seed, Stream::Init);
        let masac = Masac::new(&cfg, n_agents, obs_dim, &mut init);
        let dims = RowDims::joint(n_agents, obs_dim, ACT_DIM);
        let buffer = ReplayBuffer::new(dims, cfg.buffer_capacity);
        Ok(Self {
            exploration: stream_rng(cfg.seed, Stream::Exploration),
            replay: stream_rng(cfg.seed, Stream::Replay),
            learner: stream_rng(cfg.seed, Stream::Learner),
            model_rng: stream_rng(cfg.seed, Stream::Model),
            masac,
            buffer,
            episode: 0,
            k: 0,
            wall_time_before_s: 0.0,
            model: None,
            world,
            n_agents,
            obs_dim,
            episode_len,
            obs: vec![0.0; dims.obs],
            joint_obs: vec![0.0; dims.obs],
            joint_act: vec![0.0; dims.act],
            actions: vec![[0.0; ACT_DIM]; n_agents],
            old_obs: vec![0.0; dims.obs],
            old_act: vec![0.0; dims.act],
            eps: [0.0; ACT_DIM],
            cfg,
        })
    }

    /// Installs the world-model hook (MAMBPO).
    pub fn set_model_hook(&mut self, hook: Box<dyn ModelHook>) {
        self.model = Some(hook);
    }

    /// Per-agent observation length.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Learning agents N.
    pub fn n_agents(&self) -> usize {
        self.n_agents
    }

    /// Steps (learner calls) per episode.
    pub fn episode_len(&self) -> usize {
        self.episode_len
    }

    /// The state needed to continue this run exactly.
    pub fn state(&self, wall_time_s: f64) -> TrainState {
        TrainState {
            config: self.cfg.clone(),
            episode: self.episode,
            k: self.k,
            grad_steps: self.masac.grad_steps,
            agents: self.masac.agents.clone(),
            buffer: self.buffer.clone(),
            exploration: self.exploration.clone(),
            replay: self.replay.clone(),
            learner: self.learner.clone(),
            model_rng: self.model_rng.clone(),
            model_state: self
                .model
                .as_ref()
                .map(|m| m.save_state())
                .unwrap_or_default(),
            wall_time_s,
        }
    }

    /// Continues a run from `state` with configuration `cfg` (which may differ from the saved
    /// one only in `episodes` and `threads`).
    pub fn from_state(cfg: TrainConfig, state: TrainState) -> Result<Self, TrainError> {
        let comparable = TrainConfig {
            episodes: state.config.episodes,
            threads: state.config.threads,
            resume_every_minutes: state.config.resume_every_minutes,
            ..cfg.clone()
        };
        if comparable != state.config {
            return Err(TrainError::Mismatch(
                "the run's saved config.toml differs from the configuration given (only \
                 `episodes`, `threads` and `resume_every_minutes` may change on resume)"
                    .into(),
            ));
        }
        let mut t = Self::new(cfg)?;
        let fresh = &t.masac.agents;
        let shapes_ok = state.agents.len() == t.n_agents
            && state.agents.iter().zip(fresh).all(|(a, b)| {
                a.actor.same_shape(&b.actor)
                    && a.actor_target.same_shape(&b.actor)
                    && (0..2).all(|c| {
                        a.critics[c].same_shape(&b.critics[c])
                            && a.critic_targets[c].same_shape(&b.critics[c])
                            && a.critic_opts[c].m.len() == b.critics[c].len()
                            && a.critic_opts[c].v.len() == b.critics[c].len()
                    })
                    && a.actor_opt.m.len() == b.actor.len()
                    && a.actor_opt.v.len() == b.actor.len()
                    && a.alpha_opt.m.len() == 1
            });
        if !shapes_ok {
            return Err(TrainError::Mismatch(
                "network shapes differ from the config".into(),
            ));
        }
        if state.buffer.dims() != t.buffer.dims()
            || state.buffer.capacity() != t.buffer.capacity()
            || !state.buffer.fits()
        {
            return Err(TrainError::Mismatch(
                "replay buffer layout differs from the config".into(),
            ));
        }
        if state.k != state.episode * t.episode_len as u64 {
            return Err(TrainError::Mismatch(format!(
                "learner calls {} do not match {} completed episodes",
                state.k, state.episode
            )));
        }
        t.masac = Masac::from_agents(&t.cfg, t.obs_dim, state.agents, state.grad_steps);
        t.buffer = state.buffer;
        t.exploration = state.exploration;
        t.replay = state.replay;
        t.learner = state.learner;
        t.model_rng = state.model_rng;
        t.episode = state.episode;
        t.k = state.k;
        t.wall_time_before_s = state.wall_time_s;
        if let Some(m) = t.model.as_mut() {
            m.load_state(&state.model_state)
                .map_err(TrainError::Model)?;
        }
        Ok(t)
    }

    /// Restores the model hook's part of `state` (call after [`Trainer::set_model_hook`]).
    pub fn load_model_state(&mut self, bytes: &[u8]) -> Result<(), TrainError> {
        match self.model.as_mut() {
            Some(m) => m.load_state(bytes).map_err(TrainError::Model),
            None => Ok(()),
        }
    }

    fn gather_obs(&mut self) {
        self.world
            .observe_all(&mut self.obs)
            .expect("the buffer is sized from the world");
        for (dst, &src) in self.joint_obs.iter_mut().zip(&self.obs) {
            *dst = src as f32;
        }
    }

    /// Picks the behaviour actions for the current observations into `joint_act`.
    fn behaviour_actions(&mut self) {
        let d = self.obs_dim;
        if self.k == 0 {
            // The very first action of the run is uniform (the code's one random step).
            for a in self.joint_act.iter_mut() {
                *a = uniform_pm1(&mut self.exploration);
            }
            return;
        }
        let mut logp = [0.0f32];
        for i in 0..self.n_agents {
            fill_normal(&mut self.exploration, &mut self.eps);
            actor_sample(
                &self.masac.agents[i].actor,
                self.masac.clamp(),
                &self.joint_obs[i * d..(i + 1) * d],
                1,
                &self.eps,
                &mut self.joint_act[i * ACT_DIM..(i + 1) * ACT_DIM],
                &mut logp,
            );
        }
    }

    /// The learner call with `(o_t, prev_reward, a_t)` given from outside, and the gradient
    /// steps' draws from `replay` and `learner` instead of the run's streams: the conformance
    /// check ([`crate::lab::conformance`]) replays the authors' recorded calls through it. `obs` and
    /// `act` are joint rows; `have_old` is false at the first step of an episode.
    pub fn learner_call_recorded(
        &mut self,
        obs: &[f32],
        act: &[f32],
        prev_reward: f32,
        have_old: bool,
        replay: &mut dyn Draws,
        learner: &mut dyn Draws,
    ) -> Result<(), TrainError> {
        if obs.len() != self.joint_obs.len() || act.len() != self.joint_act.len() {
            return Err(TrainError::Mismatch(format!(
                "a learner call takes {} observation and {} action values, given {} and {}",
                self.joint_obs.len(),
                self.joint_act.len(),
                obs.len(),
                act.len()
            )));
        }
        self.joint_obs.copy_from_slice(obs);
        self.joint_act.copy_from_slice(act);
        self.learner_call(prev_reward, have_old, Some((replay, learner)))
    }

    /// The learner call with `(o_t, prev_reward, a_t)`; `have_old` is false at t = 0. The
    /// gradient steps draw from the run's replay and learner streams unless `draws` gives
    /// others.
    fn learner_call(
        &mut self,
        prev_reward: f32,
        have_old: bool,
        draws: Option<(&mut dyn Draws, &mut dyn Draws)>,
    ) -> Result<(), TrainError> {
        if have_old {
            self.buffer.push(
                &self.old_obs,
                &self.old_act,
                prev_reward,
                &self.joint_obs,
                0.0,
            );
        }
        let policy_due = self.k > self.cfg.warmup_calls && self.buffer.len() >= self.cfg.batch_size;
        if let Some(model) = self.model.as_mut() {
            model
                .before_policy_updates(HookContext {
                    k: self.k,
                    policy_due,
                    grad_steps: self.cfg.grad_steps,
                    real: &self.buffer,
                    masac: &self.masac,
                    rng: &mut self.model_rng,
                    replay: &self.replay,
                })
                .map_err(TrainError::Model)?;
        }
        if policy_due {
            let (replay, learner): (&mut dyn Draws, &mut dyn Draws) = match draws {
                Some((replay, learner)) => (replay, learner),
                None => (&mut self.replay, &mut self.learner),
            };
            for _ in 0..self.cfg.grad_steps {
                let ac: &dyn TransitionSource = match self.model.as_ref() {
                    Some(m) => m.ac_source(),
                    None => &self.buffer,
                };
                self.masac
                    .gradient_step(ac, &self.buffer, replay, learner)?;
            }
        }
        self.old_obs.copy_from_slice(&self.joint_obs);
        self.old_act.copy_from_slice(&self.joint_act);
        self.k += 1;
        Ok(())
    }

    /// The checkpoint measurements of the model hook (if any) for the current state, as the
    /// run's last checkpoint ([`ModelHook::final_checkpoint_metrics`]).
    pub fn final_checkpoint_metrics(&self) -> Result<Vec<(String, f64)>, TrainError> {
        match self.model.as_ref() {
            Some(m) => m
                .final_checkpoint_metrics(&self.masac, self.episode)
                .map_err(TrainError::Model),
            None => Ok(Vec::new()),
        }
    }

    /// Runs one training episode (SPEC §4).
    pub fn run_episode(&mut self) -> Result<EpisodeReport, TrainError> {
        let mut env_rng = episode_rng(self.cfg.seed, self.episode);
        self.world.reset(&mut env_rng);
        let mut tracker = SwarmTracker::default();
        let mut prev_reward = 0.0f32;
        for t in 0..self.episode_len {
            self.gather_obs();
            self.behaviour_actions();
            self.learner_call(prev_reward, t > 0, None)?;
            for (a, joint) in self
                .actions
                .iter_mut()
                .zip(self.joint_act.chunks_exact(ACT_DIM))
            {
                *a = [joint[0] as f64, joint[1] as f64];
            }
            let info = self
                .world
                .step(&self.actions, &mut env_rng)
                .expect("one action per robot");
            tracker.record(&info);
            prev_reward = info.team_reward as f32;
        }
        if self.cfg.store_final_transition {
            self.gather_obs();
            self.buffer.push(
                &self.old_obs,
                &self.old_act,
                prev_reward,
                &self.joint_obs,
                0.0,
            );
        }
        self.episode += 1;
        let alpha = (0..self.n_agents).map(|i| self.masac.alpha(i)).collect();
        Ok(EpisodeReport {
            episode: self.episode - 1,
            ret: tracker.ret,
            outcome: tracker,
            stats: self.masac.take_stats(),
            alpha,
            k: self.k,
            grad_steps: self.masac.grad_steps,
            model_metrics: self
                .model
                .as_mut()
                .map(|m| m.take_metrics())
                .unwrap_or_default(),
        })
    }
}

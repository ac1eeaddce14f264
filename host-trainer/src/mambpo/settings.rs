//! The MAMBPO-specific part of the run configuration.

use crate::config::TrainConfig;
use crate::mambpo::model::ModelConfig;
use firmware_sim::world::swarm::ScenarioSpec;

/// The MAMBPO-specific part of the run configuration, resolved from [`TrainConfig`].
#[derive(Debug, Clone, PartialEq)]
pub struct MambpoSettings {
    /// Ensemble and optimiser.
    pub model: ModelConfig,
    /// Learner calls between model trainings (250).
    pub train_every: u64,
    /// Training happens only when B_env holds more than this many rows (256).
    pub train_min_rows: usize,
    /// Adam steps per training (500).
    pub train_steps: u32,
    /// Rows per model batch (512).
    pub train_batch: usize,
    /// Rollouts per gradient step; M = this · G (2000).
    pub rollouts_per_grad_step: usize,
    /// Rows per actor-critic batch (256).
    pub ac_batch: usize,
    /// Real rows per actor-critic batch (25).
    pub real_rows: usize,
    /// Shortcut 1: evaluate only each row's chosen member. Always on in training; off only in
    /// the tests and the bench that compare it with the reference path.
    pub chosen_member_only: bool,
    /// Shortcut 2: generate only the rows the gradient steps will draw. As shortcut 1.
    pub drawn_rows_only: bool,
    /// Shortcut 3 (with shortcut 2): a drawn row that no critic batch draws gets its start
    /// observation and actions only, without the model. As shortcut 1.
    pub critic_rows_only: bool,
    /// Episodes between checkpoints, where the one-step R² is measured (250).
    pub checkpoint_every: u64,
    /// Evaluation episodes of each R² measurement (250; 0 = off).
    pub r2_episodes: u64,
    /// The world: its N and episode length shape the hook, and the R² episodes run in it.
    pub world: ScenarioSpec,
    /// Run seed (derives the R² episodes' streams).
    pub seed: u64,
    /// Threads for model training, model prediction and the rollout actors (results do not
    /// depend on it).
    pub threads: usize,
}

impl MambpoSettings {
    /// The settings of a run configuration.
    pub fn from_config(cfg: &TrainConfig) -> Self {
        Self {
            model: ModelConfig {
                members: cfg.model_ensemble,
                hidden: cfg.model_hidden,
                learning_rate: cfg.model_lr as f64,
                weight_decay: cfg.model_weight_decay as f64,
                ..ModelConfig::default()
            },
            train_every: cfg.model_train_every,
            // SPEC §7: `|B_env| > 256`, the actor-critic batch size in the code.
            train_min_rows: cfg.batch_size,
            train_steps: cfg.model_train_steps,
            train_batch: cfg.model_batch_size,
            rollouts_per_grad_step: cfg.model_rollouts_per_grad_step,
            ac_batch: cfg.batch_size,
            real_rows: cfg.real_rows,
            // The run configuration's `model_chosen_member_only` and `model_drawn_rows_only`
            // are retired and always on (`crate::config::AlwaysOn`).
            chosen_member_only: true,
            drawn_rows_only: true,
            critic_rows_only: true,
            checkpoint_every: cfg.checkpoint_every,
            r2_episodes: cfg.model_r2_episodes,
            world: cfg.world_spec(),
            seed: cfg.seed,
            threads: cfg.threads,
        }
    }
}

impl MambpoSettings {
    /// Learning agents N.
    pub fn n_agents(&self) -> usize {
        self.world.robots.count
    }

    /// Learner calls per episode.
    pub fn episode_len(&self) -> u64 {
        self.world.episode_len as u64
    }
}

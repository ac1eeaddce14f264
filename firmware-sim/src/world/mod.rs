//! The particle world of the paper's MPE fork (`schroederdewitt/multiagent-particle-envs@150150c`),
//! ported exactly (SPEC.md §1–§3) with f64 state.
//!
//! Layers, bottom to top:
//! - [`physics`]: the contact force and the semi-implicit Euler integrator shared by both scenarios;
//! - [`spread`] and [`tag`]: each scenario's constants, seeded reset, observation layout, reward and
//!   benchmark info, plus its world step (fixed-size arrays, no allocation);
//! - [`prey`]: the scripted prey of `simple_tag_coop` (the random force that actually ran, and the
//!   intended fleeing heuristic);
//! - [`env`](mod@env): [`Env`], the one interface that the trainer, the firmware runner, replay and the
//!   benchmark all drive;
//! - [`episode`]: per-episode success bookkeeping ([`EpisodeTracker`]) and the shared evaluation RNG
//!   ([`episode_rng`]);
//! - [`swarm`]: the same physics for any number of robots, landmarks, obstacles and prey, described
//!   by a [`swarm::ScenarioSpec`], with a [`swarm::Task`] trait for new tasks; the paper's two
//!   scenarios are its presets and reproduce [`Env`] bit for bit.
//!
//! Every random draw comes from a generator the caller passes in; the world holds no RNG.

// Entity indices are the physics' identity (they fix force slots and the contact-pair order of the
// fork), so the loops index by entity rather than iterating over one array.
#![allow(clippy::needless_range_loop)]

pub mod env;
pub mod episode;
pub mod error;
pub mod physics;
pub mod prey;
pub mod spread;
pub mod swarm;
pub mod tag;

pub use env::{Env, EnvConfig, PreyPolicy, Scenario, StepInfo};
pub use episode::{episode_rng, EpisodeOutcome, EpisodeTracker, NavFailure};
pub use error::WorldError;

/// Learning agents in both scenarios (spread: the 3 agents; tag: the 3 predators).
pub const N_AGENTS: usize = 3;
/// Action dimension of one learning agent (a 2-D force direction in (-1, 1)²).
pub const ACT_DIM: usize = 2;
/// Steps per episode; episodes end by truncation, the world itself never terminates.
pub const EPISODE_LEN: usize = 25;
/// The largest per-agent observation (spread: 18; tag: 16).
pub const MAX_OBS_DIM: usize = 18;
/// A caller-owned observation buffer: the first `obs_dim()` entries are used, the rest zeroed.
pub type ObsBuf = [f64; MAX_OBS_DIM];
/// A 2-D vector (position, velocity, force).
pub type Vec2 = [f64; 2];

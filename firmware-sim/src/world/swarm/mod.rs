//! Swarms of any size: the particle world for a [`ScenarioSpec`] (N robots, any numbers of
//! landmarks, obstacles and prey, the user's sizes, speeds, arenas, rewards, thresholds and
//! observation layout), with the paper's two scenarios as presets that reproduce
//! [`Env`](crate::world::Env) bit for bit.
//!
//! # Layers, bottom to top
//! - [`physics`](crate::world::physics) (shared with [`Env`](crate::world::Env), unchanged): the
//!   contact force and the integrator. [`SwarmWorld`] visits the same contact pairs in the same
//!   order (agents, then obstacles; landmarks never collide) and accumulates forces with the same
//!   expressions, so a preset's floating-point results are those of `spread.rs` / `tag.rs`.
//! - [`spec`]: [`ScenarioSpec`], the configuration (serde, TOML-friendly, unknown keys refused),
//!   its presets and [`ScenarioSpec::validate`] ([`SpecError`] names the bad key).
//! - [`world`](mod@world): [`SwarmWorld`] and its [`SwarmState`]: buffers sized once from the
//!   spec; reset, step (scripted prey, physics, task evaluation) and observation.
//! - [`observe`]: the two observation layouts of [`ObservationMode`]: `full` (the paper's) and
//!   `k_nearest` (fixed size whatever N is).
//! - [`task`]: the [`Task`] trait (reset layout, reward, success flags, observation extras) with
//!   the paper's [`Navigation`] and [`Pursuit`] written against it, and [`SwarmTracker`] for
//!   per-episode success.
//! - [`coverage`]: [`SweepCoverage`], a task not in the paper, written as a user would.
//!
//! # Invariants
//! - No allocation after construction: [`SwarmWorld::new`] sizes every buffer from the spec;
//!   `reset`, `step`, `step_with_prey_forces`, `observe` and `observe_all` write into them or
//!   into the caller's slices (tests/swarm_no_alloc.rs counts).
//! - Every random draw comes from the generator the caller passes to `reset` or `step`; the
//!   world holds none. The draw order is: reset — agents (robots, then prey), landmarks,
//!   obstacles, x before y; step — each prey's policy in prey order, before the physics.
//! - The world never ends an episode; the caller truncates after
//!   [`SwarmWorld::episode_len`] steps.
//! - Bad input is a typed error ([`SwarmError`], [`SpecError`]), never a panic: a spec that
//!   deserializes is a valid world ([`ScenarioSpec::validate_world`]); what a task needs beyond
//!   that (navigation a landmark, pursuit a prey, a user's task its own counts) is checked when
//!   the world is built ([`Task::check_spec`]). A robot index past N is an error, not a panic.
//! - A task built for one spec is refused by a world of another ([`SpecError::TaskMismatch`]).
//!
//! # Describing your own swarm in TOML
//! A description names its task family and then only what differs from that family's preset
//! (`navigation` = `simple_spread`, `pursuit` = `simple_tag_coop`; every default is documented on
//! the field in [`spec`]). Six robots navigating to six landmarks, each robot seeing only its three
//! nearest neighbours and three nearest landmarks, in a wider arena with a harsher collision
//! penalty:
//!
//! ```toml
//! task = "navigation"
//! episode_len = 40
//!
//! [robots]
//! count = 6        # N
//! size = 0.1       # radius
//! accel = 5.0      # force per unit action
//! max_speed = 1.5  # `inf` for none (the preset)
//! arena = 1.5      # reset positions in [-1.5, 1.5]²
//!
//! [landmarks]
//! count = 6
//! arena = 1.5
//!
//! [reward]
//! distance_weight = 1.0
//! collision_penalty = 2.0
//!
//! [success]
//! occupied_dist = 0.1
//!
//! [observation]
//! mode = "k_nearest"
//! robots = 3       # nearest other robots, [dx, dy, valid] each
//! landmarks = 3    # nearest landmarks, [dx, dy, valid] each
//! ```
//!
//! Its observation has `4 + 3·3 + 3·3 = 22` numbers for any `robots.count`. In Rust:
//! `let spec: ScenarioSpec = toml::from_str(text)?; let world = SwarmWorld::new(spec)?;`
//! (tests/swarm_spec.rs parses this very example). Pursuit adds `[prey]` (`count`, `size`,
//! `accel`, `max_speed`, `arena`, `policy = "random_force" | "flee"`) and `[obstacles]`
//! (`count`, `size`, `arena`); `[reward] catch_reward` and `[success] catch_dist`. JSON works the
//! same way, except that it cannot write `inf`, so a JSON spec leaves `max_speed` out to mean
//! its family's default.

pub mod coverage;
pub mod observe;
pub mod spec;
pub mod task;
pub mod world;

pub use coverage::{CoverageParams, SweepCoverage};
pub use spec::{
    FixtureSpec, ObservationMode, PreySpec, RewardSpec, RobotSpec, ScenarioSpec, SpecError,
    SuccessSpec, TaskFamily, MAX_ENTITIES, MAX_EPISODE_LEN,
};
pub use task::{reset_uniform, Navigation, Pursuit, ResetArena, SwarmInfo, SwarmTracker, Task};
pub use world::{SwarmError, SwarmState, SwarmWorld};

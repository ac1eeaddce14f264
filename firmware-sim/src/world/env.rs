//! [`Env`]: the interface the trainer, the firmware runner, replay and the benchmark share.
//!
//! An episode is `reset` then [`EPISODE_LEN`](super::EPISODE_LEN) calls of `step`; the world never
//! terminates, the caller truncates. Observations go into caller-owned fixed-size buffers and no
//! call allocates.

use core::fmt;
use core::str::FromStr;

use super::spread::{self, SpreadWorld};
use super::tag::{self, TagWorld};
use super::{prey, ObsBuf, Vec2, WorldError, ACT_DIM, N_AGENTS};

/// Which task the world runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Scenario {
    /// Cooperative navigation: 3 agents, 3 landmarks, shared team reward.
    SimpleSpread,
    /// Cooperative predator–prey: 3 predators, 1 scripted prey, 2 obstacles.
    SimpleTagCoop,
}

impl Scenario {
    /// Both scenarios, in a fixed order.
    pub const ALL: [Scenario; 2] = [Scenario::SimpleSpread, Scenario::SimpleTagCoop];

    /// The fork's scenario name (`simple_spread`, `simple_tag_coop`).
    pub fn name(self) -> &'static str {
        match self {
            Scenario::SimpleSpread => "simple_spread",
            Scenario::SimpleTagCoop => "simple_tag_coop",
        }
    }

    /// Observation length of one learning agent (18 or 16).
    pub fn obs_dim(self) -> usize {
        match self {
            Scenario::SimpleSpread => spread::OBS_DIM,
            Scenario::SimpleTagCoop => tag::OBS_DIM,
        }
    }

    /// Length of the joint observation `[o_1|o_2|o_3]` (54 or 48).
    pub fn joint_obs_dim(self) -> usize {
        N_AGENTS * self.obs_dim()
    }

    /// Agents in the world, scripted ones included (3 or 4).
    pub fn n_world_agents(self) -> usize {
        match self {
            Scenario::SimpleSpread => spread::N_SPREAD_AGENTS,
            Scenario::SimpleTagCoop => tag::N_TAG_AGENTS,
        }
    }

    /// Landmarks in the world (3 or 2).
    pub fn n_landmarks(self) -> usize {
        match self {
            Scenario::SimpleSpread => spread::N_LANDMARKS,
            Scenario::SimpleTagCoop => tag::N_OBSTACLES,
        }
    }
}

impl fmt::Display for Scenario {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The name is not one of the scenarios.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown scenario {0:?} (expected \"simple_spread\" or \"simple_tag_coop\")")]
pub struct UnknownScenario(pub String);

impl FromStr for Scenario {
    type Err = UnknownScenario;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Scenario::ALL
            .into_iter()
            .find(|sc| sc.name() == s)
            .ok_or_else(|| UnknownScenario(s.to_owned()))
    }
}

/// How the scripted prey of `simple_tag_coop` picks its force.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PreyPolicy {
    /// What actually ran (the default): a uniform random force in the unit disk every step.
    #[default]
    RandomForce,
    /// The intended fleeing heuristic ("v2"), see [`prey::flee_force`].
    Flee,
}

/// The unknown prey policy name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown prey policy {0:?} (expected \"random_force\" or \"flee\")")]
pub struct UnknownPreyPolicy(pub String);

impl FromStr for PreyPolicy {
    type Err = UnknownPreyPolicy;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "random_force" => Ok(PreyPolicy::RandomForce),
            "flee" => Ok(PreyPolicy::Flee),
            _ => Err(UnknownPreyPolicy(s.to_owned())),
        }
    }
}

/// Everything that selects a world variant.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EnvConfig {
    /// The task.
    pub scenario: Scenario,
    /// The prey's policy (ignored by `simple_spread`).
    pub prey: PreyPolicy,
}

impl EnvConfig {
    /// The scenario with the code-faithful prey.
    pub fn new(scenario: Scenario) -> Self {
        EnvConfig {
            scenario,
            prey: PreyPolicy::default(),
        }
    }
}

/// What one step produced, evaluated on the post-step state.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct StepInfo {
    /// The reward every learning agent receives (spread: `Σ_i r_i`; tag: `10·touching_prey`),
    /// which is also what the learner stores.
    pub team_reward: f64,
    /// Spread: per-agent count of agents within 0.3, self included (so ≥ 1). Tag: zeros.
    pub collisions: [u32; N_AGENTS],
    /// Spread: landmarks whose nearest agent is closer than 0.1. Tag: 0.
    pub occupied: u32,
    /// Tag: predators within 0.125 of the prey. Spread: 0.
    pub touching_prey: u32,
}

/// The scenario-specific state.
#[derive(Clone, Debug, PartialEq)]
enum World {
    Spread(SpreadWorld),
    Tag(TagWorld),
}

/// The particle world of one scenario. Starts in the all-zero state; call [`Env::reset`] (or
/// [`Env::set_state`]) first.
#[derive(Clone, Debug)]
pub struct Env {
    cfg: EnvConfig,
    world: World,
}

impl Env {
    /// A world for `cfg`, all positions and velocities zero.
    pub fn new(cfg: EnvConfig) -> Self {
        let world = match cfg.scenario {
            Scenario::SimpleSpread => World::Spread(SpreadWorld::default()),
            Scenario::SimpleTagCoop => World::Tag(TagWorld::default()),
        };
        Env { cfg, world }
    }

    /// The configuration this world was built with.
    pub fn config(&self) -> EnvConfig {
        self.cfg
    }

    /// The task.
    pub fn scenario(&self) -> Scenario {
        self.cfg.scenario
    }

    /// Observation length of one learning agent.
    pub fn obs_dim(&self) -> usize {
        self.cfg.scenario.obs_dim()
    }

    /// Seeded reset: draws positions from `rng` exactly as SPEC.md §2/§3 say; velocities zero.
    pub fn reset<R: rand_core::RngCore + ?Sized>(&mut self, rng: &mut R) {
        match &mut self.world {
            World::Spread(w) => w.reset(rng),
            World::Tag(w) => w.reset(rng),
        }
    }

    /// Writes the observation of learning agent `agent` (0..3) into `out`; entries past
    /// `obs_dim()` are zeroed.
    ///
    /// # Panics
    /// If `agent >= N_AGENTS` (a programming error, like an out-of-range index).
    pub fn observe(&self, agent: usize, out: &mut ObsBuf) {
        assert!(agent < N_AGENTS, "agent index {agent} out of range");
        match &self.world {
            World::Spread(w) => w.observe(agent, out),
            World::Tag(w) => w.observe(agent, out),
        }
    }

    /// All learning agents' observations.
    pub fn observe_all(&self, out: &mut [ObsBuf; N_AGENTS]) {
        for (i, o) in out.iter_mut().enumerate() {
            self.observe(i, o);
        }
    }

    /// One step with one action per learning agent; `rng` drives the scripted prey (unused by
    /// spread). Actions are scaled by each agent's sensitivity and not clipped.
    pub fn step<R: rand_core::RngCore + ?Sized>(
        &mut self,
        actions: &[[f64; ACT_DIM]; N_AGENTS],
        rng: &mut R,
    ) -> StepInfo {
        match &mut self.world {
            World::Spread(w) => w.step(actions),
            World::Tag(w) => {
                // The scripted prey decides from the pre-step state (step order 1 of §1).
                let prey_force = match self.cfg.prey {
                    PreyPolicy::RandomForce => prey::random_force(rng),
                    PreyPolicy::Flee => {
                        prey::flee_force(rng, w.p[tag::PREY], tag::PREY_SIZE, &w.prey_view())
                    }
                };
                w.step(actions, prey_force)
            }
        }
    }

    /// One step with the prey's force given instead of scripted (replay, conformance);
    /// `prey_force` is ignored by spread.
    pub fn step_with_prey_force(
        &mut self,
        actions: &[[f64; ACT_DIM]; N_AGENTS],
        prey_force: Vec2,
    ) -> StepInfo {
        match &mut self.world {
            World::Spread(w) => w.step(actions),
            World::Tag(w) => w.step(actions, prey_force),
        }
    }

    /// Reward and benchmark info of the current state, as `step` would report it.
    pub fn info(&self) -> StepInfo {
        match &self.world {
            World::Spread(w) => w.info(),
            World::Tag(w) => w.info(),
        }
    }

    /// Agent positions in world order (tag: the prey last).
    pub fn agent_positions(&self) -> &[Vec2] {
        match &self.world {
            World::Spread(w) => &w.p,
            World::Tag(w) => &w.p,
        }
    }

    /// Agent velocities in world order (tag: the prey last).
    pub fn agent_velocities(&self) -> &[Vec2] {
        match &self.world {
            World::Spread(w) => &w.v,
            World::Tag(w) => &w.v,
        }
    }

    /// Landmark (spread) or obstacle (tag) positions.
    pub fn landmark_positions(&self) -> &[Vec2] {
        match &self.world {
            World::Spread(w) => &w.landmarks,
            World::Tag(w) => &w.landmarks,
        }
    }

    /// Loads a state: agent positions and velocities in world order (tag: prey last) and landmark
    /// positions. Checks the counts against the scenario and that every number is finite; on
    /// error the world is unchanged.
    pub fn set_state(
        &mut self,
        positions: &[Vec2],
        velocities: &[Vec2],
        landmarks: &[Vec2],
    ) -> Result<(), WorldError> {
        let sc = self.cfg.scenario;
        check_part("positions", sc, positions, sc.n_world_agents())?;
        check_part("velocities", sc, velocities, sc.n_world_agents())?;
        check_part("landmarks", sc, landmarks, sc.n_landmarks())?;
        match &mut self.world {
            World::Spread(w) => {
                w.p.copy_from_slice(positions);
                w.v.copy_from_slice(velocities);
                w.landmarks.copy_from_slice(landmarks);
            }
            World::Tag(w) => {
                w.p.copy_from_slice(positions);
                w.v.copy_from_slice(velocities);
                w.landmarks.copy_from_slice(landmarks);
            }
        }
        Ok(())
    }
}

/// Count and finiteness check of one part of a state.
fn check_part(
    field: &'static str,
    scenario: Scenario,
    part: &[Vec2],
    expected: usize,
) -> Result<(), WorldError> {
    if part.len() != expected {
        return Err(WorldError::WrongCount {
            field,
            scenario: scenario.name(),
            expected,
            got: part.len(),
        });
    }
    match part
        .iter()
        .position(|v| !(v[0].is_finite() && v[1].is_finite()))
    {
        Some(index) => Err(WorldError::NotFinite {
            field,
            index,
            value: part[index],
        }),
        None => Ok(()),
    }
}

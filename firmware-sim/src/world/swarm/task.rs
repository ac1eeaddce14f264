//! The [`Task`] trait: what a task adds to the swarm's physics (reset layout, reward, success
//! flags, observation extras), and the two families of the paper written against it.
//!
//! # Writing a task
//! A task is a value the world owns (`Box<dyn Task>`), built by the user from the spec before the
//! world exists, so it can size whatever it needs once. The world calls it at four points:
//!
//! 0. [`Task::check_spec`] once, when the world is built: refuse a spec the task was not sized
//!    for (default: accept any), so that a mismatch is an error instead of an index panic later.
//! 1. [`Task::reset`] after zeroing every velocity: place the entities. Draw only from the `rng`
//!    passed in (the world has no generator of its own, so a seed reproduces an episode); the
//!    order of the draws is part of the task's definition. [`reset_uniform`] is the paper's layout.
//! 2. [`Task::evaluate`] after the physics of each step: the team reward and the flags of the
//!    post-step state, plus optional per-robot collision counts (zeroed before the call). It may
//!    update the task's own episode state (visited landmarks, ...), which is why it takes
//!    `&mut self`; it is called exactly once per step and never on the reset state.
//! 3. [`Task::observe_extra`] while writing robot `i`'s observation: `extra_obs_dim(mode)`
//!    numbers appended after the world's layout. It takes `&self`: observing changes nothing.
//!
//! An episode succeeds (see [`SwarmTracker`]) when some step reports [`SwarmInfo::goal`] and no
//! step reports [`SwarmInfo::violation`]; tasks express their success in those two flags. None of
//! these calls may allocate if the hot path is to stay allocation-free.
//! [`SwarmWorld::set_state`](super::SwarmWorld::set_state) loads positions and velocities only:
//! a task's own episode state carries on until the next reset.
//!
//! [`coverage`](super::coverage) is a complete example written only against this public API.

use rand_core::RngCore;

use super::spec::{ObservationMode, ScenarioSpec, SpecError, TaskFamily};
use super::world::SwarmState;
use crate::world::physics::{dist, uniform_point};

/// What a task reports about a post-step state. Per-robot collision counts go to the slice the
/// world passes to [`Task::evaluate`] (see [`SwarmWorld::collisions`](super::SwarmWorld::collisions)).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct SwarmInfo {
    /// The reward every robot receives (and the learner stores).
    pub team_reward: f64,
    /// Landmarks counted as occupied (navigation: nearest robot closer than `occupied_dist`).
    pub occupied: u32,
    /// Robot–prey pairs in contact (pursuit; with one prey, the robots touching it).
    pub touching_prey: u32,
    /// The task's goal holds at this step (navigation: every landmark occupied; pursuit: some
    /// robot touches a prey).
    pub goal: bool,
    /// Something the task forbids happened at this step (navigation: two robots collided).
    pub violation: bool,
}

/// A task on top of the swarm's physics. See the module docs for the contract.
pub trait Task: Send {
    /// A short name for messages and logs.
    fn name(&self) -> &str;

    /// Places every entity of a fresh episode (velocities are already zero).
    fn reset(&mut self, state: &mut SwarmState, rng: &mut dyn RngCore);

    /// Reward and flags of the post-step `state`; `collisions` (one per robot, zeroed) may be
    /// filled with the task's per-robot collision counts.
    fn evaluate(&mut self, state: &SwarmState, collisions: &mut [u32]) -> SwarmInfo;

    /// Refuses a spec the task cannot run on (say, another landmark count than the task sized its
    /// buffers for). [`SwarmWorld::with_task`](super::SwarmWorld::with_task) calls it, so that a
    /// mismatch is an error at construction and never an index panic mid-episode. Default: any.
    fn check_spec(&self, spec: &ScenarioSpec) -> Result<(), SpecError> {
        let _ = spec;
        Ok(())
    }

    /// How many numbers the task appends to each robot's observation in `mode` (default none).
    fn extra_obs_dim(&self, mode: ObservationMode) -> usize {
        let _ = mode;
        0
    }

    /// Writes robot `robot`'s extras; `out` has exactly `extra_obs_dim(mode)` entries.
    fn observe_extra(
        &self,
        state: &SwarmState,
        robot: usize,
        mode: ObservationMode,
        out: &mut [f64],
    ) {
        let _ = (state, robot, mode);
        out.fill(0.0);
    }
}

/// Half-widths of the squares that [`reset_uniform`] draws from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ResetArena {
    /// Robots: `[−robots, robots]²`.
    pub robots: f64,
    /// Prey.
    pub prey: f64,
    /// Landmarks.
    pub landmarks: f64,
    /// Obstacles.
    pub obstacles: f64,
}

impl ResetArena {
    /// The arenas of a spec.
    pub fn from_spec(spec: &ScenarioSpec) -> Self {
        ResetArena {
            robots: spec.robots.arena,
            prey: spec.prey.arena,
            landmarks: spec.landmarks.arena,
            obstacles: spec.obstacles.arena,
        }
    }
}

/// The paper's reset: every agent (robots, then prey) uniform in its square, then every landmark,
/// then every obstacle; x before y. For the presets this is exactly the draw order of
/// `spread.rs` (agents then landmarks) and `tag.rs` (agents then obstacles).
pub fn reset_uniform(state: &mut SwarmState, arena: &ResetArena, rng: &mut dyn RngCore) {
    let n = state.n_robots();
    for (i, p) in state.positions_mut().iter_mut().enumerate() {
        let a = if i < n { arena.robots } else { arena.prey };
        *p = uniform_point(rng, -a, a);
    }
    for l in state.landmarks_mut() {
        *l = uniform_point(rng, -arena.landmarks, arena.landmarks);
    }
    for o in state.obstacles_mut() {
        *o = uniform_point(rng, -arena.obstacles, arena.obstacles);
    }
}

/// Cooperative navigation (`simple_spread` generalised, SPEC.md §2): with `w_d`, `w_c` the
/// reward weights and `c` the collision distance,
/// `r_i = −w_d·Σ_l min_j |p_j − L_l| − w_c·#{j : |p_j − p_i| < c}` (i itself included, as in the
/// fork), team reward `Σ_i r_i`; goal: every landmark occupied; violation: a robot has another
/// within `c`.
#[derive(Clone, Debug, PartialEq)]
pub struct Navigation {
    n_robots: usize,
    arena: ResetArena,
    distance_weight: f64,
    collision_penalty: f64,
    collision_dist: f64,
    occupied_dist: f64,
}

impl Navigation {
    /// The task as the spec describes it (the spec's family is not checked).
    pub fn from_spec(spec: &ScenarioSpec) -> Self {
        Navigation {
            n_robots: spec.robots.count,
            arena: ResetArena::from_spec(spec),
            distance_weight: spec.reward.distance_weight,
            collision_penalty: spec.reward.collision_penalty,
            collision_dist: spec.collision_dist(),
            occupied_dist: spec.success.occupied_dist,
        }
    }
}

impl Task for Navigation {
    fn check_spec(&self, spec: &ScenarioSpec) -> Result<(), SpecError> {
        let mut family = *spec;
        family.task = TaskFamily::Navigation;
        family.validate_family()
    }

    fn name(&self) -> &str {
        "navigation"
    }

    fn reset(&mut self, state: &mut SwarmState, rng: &mut dyn RngCore) {
        reset_uniform(state, &self.arena, rng);
    }

    fn evaluate(&mut self, state: &SwarmState, collisions: &mut [u32]) -> SwarmInfo {
        // Same loops and operation order as spread.rs, so that the preset's rewards are equal
        // to the bit (a weight of 1.0 multiplies exactly).
        let p = state.robots();
        let mut coverage_penalty = 0.0;
        let mut occupied = 0;
        for &landmark in state.landmarks() {
            let mut nearest = f64::INFINITY;
            for &p_j in p {
                nearest = nearest.min(dist(p_j, landmark));
            }
            coverage_penalty -= self.distance_weight * nearest;
            if nearest < self.occupied_dist {
                occupied += 1;
            }
        }
        let mut team_reward = 0.0;
        let mut violation = false;
        for (i, &p_i) in p.iter().enumerate() {
            let mut r_i = coverage_penalty;
            for &p_j in p {
                if dist(p_j, p_i) < self.collision_dist {
                    collisions[i] += 1;
                    r_i -= self.collision_penalty;
                }
            }
            violation |= collisions[i] > 1;
            team_reward += r_i;
        }
        SwarmInfo {
            team_reward,
            occupied,
            touching_prey: 0,
            goal: occupied as usize == state.landmarks().len(),
            violation,
        }
    }

    fn extra_obs_dim(&self, mode: ObservationMode) -> usize {
        // The fork's spread observation ends with the other agents' communication channels
        // (2 each, always zero since every agent is silent); only the paper's layout keeps them.
        match mode {
            ObservationMode::Full => 2 * self.n_robots.saturating_sub(1),
            ObservationMode::KNearest { .. } => 0,
        }
    }

    fn observe_extra(&self, _: &SwarmState, _: usize, _: ObservationMode, out: &mut [f64]) {
        out.fill(0.0);
    }
}

/// Cooperative pursuit (`simple_tag_coop` generalised, SPEC.md §3): the team reward is
/// `catch_reward · #{(robot, prey) : |p_robot − p_prey| < catch_dist}`; goal: some contact; no
/// violation.
#[derive(Clone, Debug, PartialEq)]
pub struct Pursuit {
    arena: ResetArena,
    catch_reward: f64,
    catch_dist: f64,
}

impl Pursuit {
    /// The task as the spec describes it (the spec's family is not checked).
    pub fn from_spec(spec: &ScenarioSpec) -> Self {
        Pursuit {
            arena: ResetArena::from_spec(spec),
            catch_reward: spec.reward.catch_reward,
            catch_dist: spec.catch_dist(),
        }
    }
}

impl Task for Pursuit {
    fn check_spec(&self, spec: &ScenarioSpec) -> Result<(), SpecError> {
        let mut family = *spec;
        family.task = TaskFamily::Pursuit;
        family.validate_family()
    }

    fn name(&self) -> &str {
        "pursuit"
    }

    fn reset(&mut self, state: &mut SwarmState, rng: &mut dyn RngCore) {
        reset_uniform(state, &self.arena, rng);
    }

    fn evaluate(&mut self, state: &SwarmState, _: &mut [u32]) -> SwarmInfo {
        let mut touching = 0;
        for &prey in state.prey() {
            for &p_k in state.robots() {
                if dist(prey, p_k) < self.catch_dist {
                    touching += 1;
                }
            }
        }
        SwarmInfo {
            team_reward: self.catch_reward * f64::from(touching),
            occupied: 0,
            touching_prey: touching,
            goal: touching > 0,
            violation: false,
        }
    }
}

/// Per-episode success bookkeeping for any task: feed it every step's [`SwarmInfo`].
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct SwarmTracker {
    /// Steps recorded.
    pub steps: usize,
    /// The return of each robot: the sum of the team rewards.
    pub ret: f64,
    /// Some step reached the goal (navigation: covered; pursuit: caught).
    pub goal: bool,
    /// Some step had a violation (navigation: a collision).
    pub violation: bool,
}

impl SwarmTracker {
    /// Feeds one step.
    pub fn record(&mut self, info: &SwarmInfo) {
        self.steps += 1;
        self.ret += info.team_reward;
        self.goal |= info.goal;
        self.violation |= info.violation;
    }

    /// The paper's success: the goal at some step and a violation at none.
    pub fn success(&self) -> bool {
        self.goal && !self.violation
    }
}

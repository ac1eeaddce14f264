//! [`SwarmWorld`]: the particle world of any [`ScenarioSpec`], and its state [`SwarmState`].

use rand_core::RngCore;

use super::observe;
use super::spec::{ObservationMode, ScenarioSpec, SpecError, TaskFamily};
use super::task::{Navigation, Pursuit, SwarmInfo, Task};
use crate::world::physics::{contact_force, integrate};
use crate::world::{prey, PreyPolicy, Vec2, ACT_DIM};

/// Why a world call was refused. The world is unchanged after any error.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SwarmError {
    /// The spec does not validate.
    #[error("invalid scenario: {0}")]
    Spec(#[from] SpecError),
    /// A slice has the wrong number of entries for the spec.
    #[error("{field}: expected {expected} entries, got {got}")]
    WrongCount {
        /// Which argument (`actions`, `positions`, `prey_forces`, ...).
        field: &'static str,
        /// What the spec needs.
        expected: usize,
        /// What was given.
        got: usize,
    },
    /// A state coordinate is NaN or infinite.
    #[error("{field}[{index}] is not finite: {value:?}")]
    NotFinite {
        /// Which part of the state.
        field: &'static str,
        /// Entry index in that part.
        index: usize,
        /// The offending vector.
        value: Vec2,
    },
    /// A robot index past the last robot.
    #[error("robot {agent} does not exist (the swarm has {robots})")]
    AgentOutOfRange {
        /// The index asked for.
        agent: usize,
        /// Robots in the world.
        robots: usize,
    },
    /// An output buffer shorter than the observation.
    #[error("observation buffer holds {got} numbers, {needed} needed")]
    BufferTooShort {
        /// `obs_dim()` (or `N·obs_dim()` for the joint observation).
        needed: usize,
        /// The buffer's length.
        got: usize,
    },
}

/// Positions and velocities of every entity. Agents are in world order: robots `0..N`, then the
/// prey; landmarks and obstacles never move. Lengths are fixed by the spec at construction
/// (tasks get slices, never the vectors).
#[derive(Clone, Debug, PartialEq)]
pub struct SwarmState {
    n_robots: usize,
    p: Vec<Vec2>,
    v: Vec<Vec2>,
    landmarks: Vec<Vec2>,
    obstacles: Vec<Vec2>,
}

impl SwarmState {
    /// All-zero state for the spec's counts (checked with [`ScenarioSpec::validate_world`]
    /// first, so that no count can exhaust memory).
    pub fn zeros(spec: &ScenarioSpec) -> Result<Self, SpecError> {
        spec.validate_world()?;
        let agents = spec.robots.count + spec.prey.count;
        Ok(SwarmState {
            n_robots: spec.robots.count,
            p: vec![[0.0; 2]; agents],
            v: vec![[0.0; 2]; agents],
            landmarks: vec![[0.0; 2]; spec.landmarks.count],
            obstacles: vec![[0.0; 2]; spec.obstacles.count],
        })
    }

    /// N, the learning robots.
    pub fn n_robots(&self) -> usize {
        self.n_robots
    }
    /// All agent positions, world order (robots then prey).
    pub fn positions(&self) -> &[Vec2] {
        &self.p
    }
    /// All agent velocities, world order.
    pub fn velocities(&self) -> &[Vec2] {
        &self.v
    }
    /// Mutable agent positions (for a task's reset).
    pub fn positions_mut(&mut self) -> &mut [Vec2] {
        &mut self.p
    }
    /// Mutable agent velocities (for a task's reset; the world zeroes them before).
    pub fn velocities_mut(&mut self) -> &mut [Vec2] {
        &mut self.v
    }
    /// Robot positions.
    pub fn robots(&self) -> &[Vec2] {
        &self.p[..self.n_robots]
    }
    /// Robot velocities.
    pub fn robot_velocities(&self) -> &[Vec2] {
        &self.v[..self.n_robots]
    }
    /// Prey positions.
    pub fn prey(&self) -> &[Vec2] {
        &self.p[self.n_robots..]
    }
    /// Prey velocities.
    pub fn prey_velocities(&self) -> &[Vec2] {
        &self.v[self.n_robots..]
    }
    /// Landmark positions.
    pub fn landmarks(&self) -> &[Vec2] {
        &self.landmarks
    }
    /// Mutable landmark positions.
    pub fn landmarks_mut(&mut self) -> &mut [Vec2] {
        &mut self.landmarks
    }
    /// Obstacle positions.
    pub fn obstacles(&self) -> &[Vec2] {
        &self.obstacles
    }
    /// Mutable obstacle positions.
    pub fn obstacles_mut(&mut self) -> &mut [Vec2] {
        &mut self.obstacles
    }
}

/// The particle world of one spec. Every buffer is sized in [`SwarmWorld::new`]; reset, step and
/// observe never allocate (given a task that does not), and every random draw comes from the
/// generator the caller passes in. Starts in the all-zero state: call `reset` or `set_state`.
pub struct SwarmWorld {
    spec: ScenarioSpec,
    task: Box<dyn Task>,
    state: SwarmState,
    /// Radii of the agents, world order.
    agent_size: Vec<f64>,
    /// Speed caps of the agents (`None`: uncapped).
    agent_max_speed: Vec<Option<f64>>,
    force: Vec<Vec2>,
    prey_force: Vec<Vec2>,
    /// Scratch for the fleeing heuristic: every agent but the deciding prey, with radii.
    flee_view: Vec<(Vec2, f64)>,
    collisions: Vec<u32>,
    last: SwarmInfo,
    extra_dim: usize,
    obs_dim: usize,
}

impl core::fmt::Debug for SwarmWorld {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("SwarmWorld")
            .field("task", &self.task.name())
            .field("spec", &self.spec)
            .field("state", &self.state)
            .finish_non_exhaustive()
    }
}

fn cap(max_speed: f64) -> Option<f64> {
    // `inf` in the spec means no cap; `integrate` with `None` skips the norm altogether, which
    // is what the uncapped preset (spread) does.
    max_speed.is_finite().then_some(max_speed)
}

impl SwarmWorld {
    /// The world of `spec` running its family's built-in task ([`ScenarioSpec::validate`]).
    pub fn new(spec: ScenarioSpec) -> Result<Self, SwarmError> {
        let task: Box<dyn Task> = match spec.task {
            TaskFamily::Navigation => Box::new(Navigation::from_spec(&spec)),
            TaskFamily::Pursuit => Box::new(Pursuit::from_spec(&spec)),
        };
        Self::with_task(spec, task)
    }

    /// The world of `spec` running the caller's `task`; the spec supplies the bodies, counts,
    /// physics, prey policy and observation layout (its `task` family only picked the defaults).
    /// Checks [`ScenarioSpec::validate_world`] and the task's [`Task::check_spec`].
    pub fn with_task(spec: ScenarioSpec, task: Box<dyn Task>) -> Result<Self, SwarmError> {
        let state = SwarmState::zeros(&spec)?;
        task.check_spec(&spec)?;
        let n = spec.robots.count;
        let agents = n + spec.prey.count;
        let mut agent_size = vec![spec.robots.size; n];
        agent_size.resize(agents, spec.prey.size);
        let mut agent_max_speed = vec![cap(spec.robots.max_speed); n];
        agent_max_speed.resize(agents, cap(spec.prey.max_speed));
        let extra_dim = task.extra_obs_dim(spec.observation);
        let obs_dim = observe::base_dim(&spec) + extra_dim;
        Ok(SwarmWorld {
            task,
            state,
            agent_size,
            agent_max_speed,
            force: vec![[0.0; 2]; agents],
            prey_force: vec![[0.0; 2]; spec.prey.count],
            flee_view: vec![([0.0; 2], 0.0); agents.saturating_sub(1)],
            collisions: vec![0; n],
            last: SwarmInfo::default(),
            extra_dim,
            obs_dim,
            spec,
        })
    }

    /// The spec this world was built from.
    pub fn spec(&self) -> &ScenarioSpec {
        &self.spec
    }
    /// The task's name.
    pub fn task_name(&self) -> &str {
        self.task.name()
    }
    /// N, the learning robots.
    pub fn n_robots(&self) -> usize {
        self.spec.robots.count
    }
    /// Action length of one robot.
    pub fn act_dim(&self) -> usize {
        ACT_DIM
    }
    /// Observation length of one robot.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }
    /// Length of the joint observation `[o_0|…|o_{N−1}]`.
    pub fn joint_obs_dim(&self) -> usize {
        self.obs_dim * self.spec.robots.count
    }
    /// Steps per episode (the caller truncates).
    pub fn episode_len(&self) -> usize {
        self.spec.episode_len
    }
    /// The whole state.
    pub fn state(&self) -> &SwarmState {
        &self.state
    }
    /// Agent positions, world order (robots then prey).
    pub fn agent_positions(&self) -> &[Vec2] {
        self.state.positions()
    }
    /// Agent velocities, world order.
    pub fn agent_velocities(&self) -> &[Vec2] {
        self.state.velocities()
    }
    /// Landmark positions.
    pub fn landmark_positions(&self) -> &[Vec2] {
        self.state.landmarks()
    }
    /// Obstacle positions.
    pub fn obstacle_positions(&self) -> &[Vec2] {
        self.state.obstacles()
    }
    /// Per-robot collision counts of the last step (navigation: robots within the collision
    /// distance, itself included; zeros after a reset and for pursuit).
    pub fn collisions(&self) -> &[u32] {
        &self.collisions
    }
    /// What the last step reported (all zero after a reset or `set_state`).
    pub fn last_info(&self) -> SwarmInfo {
        self.last
    }

    /// Seeded reset: velocities zero, then the task places every entity from `rng`.
    pub fn reset(&mut self, rng: &mut dyn RngCore) {
        self.state.v.fill([0.0; 2]);
        self.task.reset(&mut self.state, rng);
        self.collisions.fill(0);
        self.last = SwarmInfo::default();
    }

    /// One step with one action per robot; the scripted prey draw from `rng` (in prey order,
    /// before any physics, from the pre-step state). Actions are scaled by `robots.accel` and not
    /// clipped.
    pub fn step(
        &mut self,
        actions: &[[f64; ACT_DIM]],
        rng: &mut dyn RngCore,
    ) -> Result<SwarmInfo, SwarmError> {
        self.check_actions(actions)?;
        let n = self.spec.robots.count;
        for q in 0..self.spec.prey.count {
            self.prey_force[q] = match self.spec.prey.policy {
                PreyPolicy::RandomForce => prey::random_force(rng),
                PreyPolicy::Flee => {
                    let me = n + q;
                    let mut k = 0;
                    for j in 0..self.state.p.len() {
                        if j != me {
                            self.flee_view[k] = (self.state.p[j], self.agent_size[j]);
                            k += 1;
                        }
                    }
                    prey::flee_force(rng, self.state.p[me], self.spec.prey.size, &self.flee_view)
                }
            };
        }
        Ok(self.physics(actions))
    }

    /// One step with the prey's forces given instead of scripted (replay, conformance).
    pub fn step_with_prey_forces(
        &mut self,
        actions: &[[f64; ACT_DIM]],
        prey_forces: &[Vec2],
    ) -> Result<SwarmInfo, SwarmError> {
        self.check_actions(actions)?;
        if prey_forces.len() != self.spec.prey.count {
            return Err(SwarmError::WrongCount {
                field: "prey_forces",
                expected: self.spec.prey.count,
                got: prey_forces.len(),
            });
        }
        self.prey_force.copy_from_slice(prey_forces);
        Ok(self.physics(actions))
    }

    fn check_actions(&self, actions: &[[f64; ACT_DIM]]) -> Result<(), SwarmError> {
        if actions.len() != self.spec.robots.count {
            return Err(SwarmError::WrongCount {
                field: "actions",
                expected: self.spec.robots.count,
                got: actions.len(),
            });
        }
        Ok(())
    }

    /// Steps 2–4 of SPEC.md §1 in the fork's order, then the task's evaluation.
    fn physics(&mut self, actions: &[[f64; ACT_DIM]]) -> SwarmInfo {
        let n = self.spec.robots.count;
        let accel = self.spec.robots.accel;
        let prey_accel = self.spec.prey.accel;
        for (f, a) in self.force.iter_mut().zip(actions) {
            *f = [a[0] * accel, a[1] * accel];
        }
        for (f, pf) in self.force[n..].iter_mut().zip(&self.prey_force) {
            // A factor of 1.0 (the presets) multiplies exactly, so the fork's unscaled prey
            // force is kept to the bit.
            *f = [pf[0] * prey_accel, pf[1] * prey_accel];
        }
        // Entity order: agents, landmarks (never collide), obstacles (collide, immovable). Pair
        // (a, b) with a < b; the expressions are spread.rs's and tag.rs's, so that the sums are
        // accumulated in the same order and the presets match to the bit.
        let p = &self.state.p;
        let agents = p.len();
        let obstacle_size = self.spec.obstacles.size;
        for a in 0..agents {
            for b in a + 1..agents {
                let f = contact_force(p[a], p[b], self.agent_size[a] + self.agent_size[b]);
                self.force[a] = [f[0] + self.force[a][0], f[1] + self.force[a][1]];
                self.force[b] = [-f[0] + self.force[b][0], -f[1] + self.force[b][1]];
            }
            for &o in &self.state.obstacles {
                let f = contact_force(p[a], o, self.agent_size[a] + obstacle_size);
                self.force[a] = [f[0] + self.force[a][0], f[1] + self.force[a][1]];
            }
        }
        for i in 0..agents {
            integrate(
                &mut self.state.p[i],
                &mut self.state.v[i],
                self.force[i],
                self.agent_max_speed[i],
            );
        }
        self.collisions.fill(0);
        self.last = self.task.evaluate(&self.state, &mut self.collisions);
        self.last
    }

    /// Writes robot `agent`'s observation into `out[..obs_dim()]` and zeroes the rest of `out`.
    pub fn observe(&self, agent: usize, out: &mut [f64]) -> Result<(), SwarmError> {
        if agent >= self.spec.robots.count {
            return Err(SwarmError::AgentOutOfRange {
                agent,
                robots: self.spec.robots.count,
            });
        }
        if out.len() < self.obs_dim {
            return Err(SwarmError::BufferTooShort {
                needed: self.obs_dim,
                got: out.len(),
            });
        }
        let base = self.obs_dim - self.extra_dim;
        match self.spec.observation {
            ObservationMode::Full => observe::full(&self.state, agent, &mut out[..base]),
            ObservationMode::KNearest {
                robots,
                landmarks,
                obstacles,
            } => observe::k_nearest(
                &self.state,
                agent,
                [landmarks, obstacles, robots],
                &mut out[..base],
            ),
        }
        self.task.observe_extra(
            &self.state,
            agent,
            self.spec.observation,
            &mut out[base..self.obs_dim],
        );
        out[self.obs_dim..].fill(0.0);
        Ok(())
    }

    /// Every robot's observation, concatenated: `out[i·obs_dim..(i+1)·obs_dim]` is robot i's.
    pub fn observe_all(&self, out: &mut [f64]) -> Result<(), SwarmError> {
        let needed = self.joint_obs_dim();
        if out.len() < needed {
            return Err(SwarmError::BufferTooShort {
                needed,
                got: out.len(),
            });
        }
        for (i, o) in out[..needed].chunks_exact_mut(self.obs_dim).enumerate() {
            self.observe(i, o)?;
        }
        out[needed..].fill(0.0);
        Ok(())
    }

    /// Loads a state: agent positions and velocities in world order (robots then prey), landmark
    /// and obstacle positions. Checks every count and that every number is finite.
    pub fn set_state(
        &mut self,
        positions: &[Vec2],
        velocities: &[Vec2],
        landmarks: &[Vec2],
        obstacles: &[Vec2],
    ) -> Result<(), SwarmError> {
        let agents = self.state.p.len();
        check_part("positions", positions, agents)?;
        check_part("velocities", velocities, agents)?;
        check_part("landmarks", landmarks, self.state.landmarks.len())?;
        check_part("obstacles", obstacles, self.state.obstacles.len())?;
        self.state.p.copy_from_slice(positions);
        self.state.v.copy_from_slice(velocities);
        self.state.landmarks.copy_from_slice(landmarks);
        self.state.obstacles.copy_from_slice(obstacles);
        self.collisions.fill(0);
        self.last = SwarmInfo::default();
        Ok(())
    }
}

fn check_part(field: &'static str, part: &[Vec2], expected: usize) -> Result<(), SwarmError> {
    if part.len() != expected {
        return Err(SwarmError::WrongCount {
            field,
            expected,
            got: part.len(),
        });
    }
    match part
        .iter()
        .position(|v| !(v[0].is_finite() && v[1].is_finite()))
    {
        Some(index) => Err(SwarmError::NotFinite {
            field,
            index,
            value: part[index],
        }),
        None => Ok(()),
    }
}

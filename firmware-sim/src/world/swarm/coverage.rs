//! Sweep coverage, a task that is not in the paper, written against the public [`Task`] trait
//! only (as a user of this crate would): the swarm must visit every landmark at least once, and
//! there may be many more landmarks than robots, so no static assignment of robots to landmarks
//! solves it.
//!
//! - A landmark becomes *visited* the first step a robot's centre is closer than `visit_dist`.
//! - Team reward of a step: `visit_reward · (landmarks newly visited)
//!   − distance_weight · (distance from the nearest unvisited landmark to its nearest robot)
//!   − collision_penalty · (robot pairs closer than the collision distance)`; the distance term is
//!   0 once everything is visited.
//! - Goal: every landmark visited; violation: a collision. Success is then "swept everything
//!   without a collision", as in navigation.
//! - Observation extra (one number, in both modes): the fraction of landmarks not yet visited, so
//!   the policy can tell an early from a late phase of the sweep.
//! - `SwarmInfo::occupied` reports the landmarks visited so far this episode.
//! - Per-robot collision counts: the *other* robots within the collision distance (unlike the
//!   fork's navigation, a robot does not count itself).
//!
//! The visited flags are episode state held by the task (sized once in [`SweepCoverage::new`]):
//! [`Task::reset`] clears them; [`SwarmWorld::set_state`](crate::world::swarm::SwarmWorld::set_state)
//! does not, so a loaded state continues the current sweep.

use rand_core::RngCore;
use serde::{Deserialize, Serialize};

use crate::world::swarm::{
    reset_uniform, ObservationMode, ResetArena, ScenarioSpec, SpecError, SwarmInfo, SwarmState,
    Task,
};

/// The task's own settings (TOML-friendly; defaults in brackets).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CoverageParams {
    /// Centre distance below which a robot visits a landmark (0.1, navigation's occupied
    /// distance).
    pub visit_dist: f64,
    /// Reward per newly visited landmark (10.0).
    pub visit_reward: f64,
    /// Weight of the distance to the nearest unvisited landmark (1.0).
    pub distance_weight: f64,
    /// Penalty per colliding robot pair (1.0).
    pub collision_penalty: f64,
}

impl CoverageParams {
    /// Checks every field; the error names it (`coverage.visit_dist`, ...).
    pub fn validate(&self) -> Result<(), SpecError> {
        positive("coverage.visit_dist", self.visit_dist)?;
        finite("coverage.visit_reward", self.visit_reward)?;
        finite("coverage.distance_weight", self.distance_weight)?;
        finite("coverage.collision_penalty", self.collision_penalty)
    }
}

fn finite(field: &'static str, value: f64) -> Result<(), SpecError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(SpecError::NotFinite { field, value })
    }
}

fn positive(field: &'static str, value: f64) -> Result<(), SpecError> {
    finite(field, value)?;
    if value > 0.0 {
        Ok(())
    } else {
        Err(SpecError::NotPositive { field, value })
    }
}

impl Default for CoverageParams {
    fn default() -> Self {
        CoverageParams {
            visit_dist: 0.1,
            visit_reward: 10.0,
            distance_weight: 1.0,
            collision_penalty: 1.0,
        }
    }
}

/// Sweep coverage (see the module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct SweepCoverage {
    params: CoverageParams,
    arena: ResetArena,
    collision_dist: f64,
    visited: Vec<bool>,
    n_visited: usize,
}

impl SweepCoverage {
    /// The task on the spec's landmarks, arenas and collision distance. Validates both, since
    /// the visited flags are sized from the spec here.
    pub fn new(spec: &ScenarioSpec, params: CoverageParams) -> Result<Self, SpecError> {
        spec.validate_world()?;
        params.validate()?;
        Ok(SweepCoverage {
            params,
            arena: ResetArena::from_spec(spec),
            collision_dist: spec.collision_dist(),
            visited: vec![false; spec.landmarks.count],
            n_visited: 0,
        })
    }

    /// Which landmarks have been visited this episode.
    pub fn visited(&self) -> &[bool] {
        &self.visited
    }
}

fn distance(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

impl Task for SweepCoverage {
    fn name(&self) -> &str {
        "sweep_coverage"
    }

    fn reset(&mut self, state: &mut SwarmState, rng: &mut dyn RngCore) {
        reset_uniform(state, &self.arena, rng);
        self.visited.fill(false);
        self.n_visited = 0;
    }

    fn evaluate(&mut self, state: &SwarmState, collisions: &mut [u32]) -> SwarmInfo {
        let robots = state.robots();
        let mut newly = 0u32;
        let mut nearest_unvisited = f64::INFINITY;
        for (l, &landmark) in state.landmarks().iter().enumerate() {
            if self.visited[l] {
                continue;
            }
            let d = robots
                .iter()
                .map(|&p| distance(p, landmark))
                .fold(f64::INFINITY, f64::min);
            if d < self.params.visit_dist {
                self.visited[l] = true;
                newly += 1;
            } else {
                nearest_unvisited = nearest_unvisited.min(d);
            }
        }
        self.n_visited += newly as usize;
        let mut pairs = 0u32;
        for a in 0..robots.len() {
            for b in a + 1..robots.len() {
                if distance(robots[a], robots[b]) < self.collision_dist {
                    pairs += 1;
                    collisions[a] += 1;
                    collisions[b] += 1;
                }
            }
        }
        let shaping = if nearest_unvisited.is_finite() {
            nearest_unvisited
        } else {
            0.0
        };
        SwarmInfo {
            team_reward: self.params.visit_reward * f64::from(newly)
                - self.params.distance_weight * shaping
                - self.params.collision_penalty * f64::from(pairs),
            occupied: self.n_visited as u32,
            touching_prey: 0,
            goal: self.n_visited == self.visited.len(),
            violation: pairs > 0,
        }
    }

    fn check_spec(&self, spec: &ScenarioSpec) -> Result<(), SpecError> {
        if spec.landmarks.count == self.visited.len() {
            Ok(())
        } else {
            Err(SpecError::TaskMismatch {
                task: self.name().to_owned(),
                field: "landmarks.count",
                expected: self.visited.len(),
                got: spec.landmarks.count,
            })
        }
    }

    fn extra_obs_dim(&self, _: ObservationMode) -> usize {
        1
    }

    fn observe_extra(&self, _: &SwarmState, _: usize, _: ObservationMode, out: &mut [f64]) {
        let total = self.visited.len();
        out[0] = if total == 0 {
            0.0
        } else {
            (total - self.n_visited) as f64 / total as f64
        };
    }
}

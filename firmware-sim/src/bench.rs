//! Environment throughput (`firmware-sim bench`): full 3-agent steps per second — physics, team
//! reward, benchmark info and all observations — for each scenario, against a baseline measured in
//! the same run.
//!
//! The baseline, [`naive`], is a direct transliteration of the fork's Python structure (a list of
//! entities with heap vectors, optional forces, a fresh vector per observation), so the ratio says
//! what the fixed-size, allocation-free layout buys. It computes the same numbers and doubles as an
//! independent cross-check of [`crate::world`] in the tests.

use std::hint::black_box;
use std::time::Instant;

use rand_core::{RngCore, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::world::physics::uniform;
use crate::world::{Env, EnvConfig, ObsBuf, Scenario, ACT_DIM, EPISODE_LEN, N_AGENTS};

/// How much to measure.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BenchConfig {
    /// Env steps per timed run (resets every [`EPISODE_LEN`] steps included).
    pub steps: u64,
    /// Timed runs per variant; the median is reported.
    pub runs: usize,
    /// Seed of the action and env streams.
    pub seed: u64,
}

/// Medians of one scenario.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ScenarioResult {
    /// The scenario.
    pub scenario: Scenario,
    /// Median env steps per second of [`Env`] (each step is `N_AGENTS` agent-steps).
    pub env_steps_per_s: f64,
    /// `env_steps_per_s · N_AGENTS`.
    pub agent_steps_per_s: f64,
    /// Median env steps per second of the naive baseline.
    pub naive_env_steps_per_s: f64,
    /// `env_steps_per_s / naive_env_steps_per_s`.
    pub speedup_vs_naive: f64,
    /// Every run's env steps per second of [`Env`], in run order.
    pub env_runs: Vec<f64>,
    /// Every run's env steps per second of the naive baseline.
    pub naive_runs: Vec<f64>,
}

/// Runs the benchmark for the given scenarios. Runs of `Env` and of the baseline alternate so
/// that drift in machine load affects both alike.
pub fn run(cfg: &BenchConfig, scenarios: &[Scenario]) -> Vec<ScenarioResult> {
    scenarios
        .iter()
        .map(|&scenario| {
            let mut env_runs = Vec::with_capacity(cfg.runs);
            let mut naive_runs = Vec::with_capacity(cfg.runs);
            for run in 0..cfg.runs {
                let seed = cfg.seed.wrapping_add(run as u64);
                env_runs.push(time_env(scenario, cfg.steps, seed));
                naive_runs.push(time_naive(scenario, cfg.steps, seed));
            }
            let env_med = median(&env_runs);
            let naive_med = median(&naive_runs);
            ScenarioResult {
                scenario,
                env_steps_per_s: env_med,
                agent_steps_per_s: env_med * N_AGENTS as f64,
                naive_env_steps_per_s: naive_med,
                speedup_vs_naive: env_med / naive_med,
                env_runs,
                naive_runs,
            }
        })
        .collect()
}

/// Median of a list (the mean of the middle two for an even length); NaN for an empty one. The
/// workspace's one median: the benches, footprint and the trainer's lab all report it.
pub fn median(xs: &[f64]) -> f64 {
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        return f64::NAN;
    }
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Uniform actions in (-1, 1)², as an untrained stochastic policy would give.
fn draw_actions(rng: &mut Xoshiro256PlusPlus) -> [[f64; ACT_DIM]; N_AGENTS] {
    let mut a = [[0.0; ACT_DIM]; N_AGENTS];
    for ai in a.iter_mut() {
        for x in ai.iter_mut() {
            *x = uniform(rng, -1.0, 1.0);
        }
    }
    a
}

fn time_env(scenario: Scenario, steps: u64, seed: u64) -> f64 {
    let mut env = Env::new(EnvConfig::new(scenario));
    let mut env_rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut act_rng = Xoshiro256PlusPlus::seed_from_u64(!seed);
    let mut obs: [ObsBuf; N_AGENTS] = [[0.0; crate::world::MAX_OBS_DIM]; N_AGENTS];
    let mut checksum = 0.0;
    let start = Instant::now();
    for t in 0..steps {
        if t % EPISODE_LEN as u64 == 0 {
            env.reset(&mut env_rng);
        }
        let actions = draw_actions(&mut act_rng);
        let info = env.step(black_box(&actions), &mut env_rng);
        env.observe_all(&mut obs);
        checksum += info.team_reward + black_box(&obs)[N_AGENTS - 1][3];
    }
    let elapsed = start.elapsed().as_secs_f64();
    black_box(checksum);
    steps as f64 / elapsed
}

fn time_naive(scenario: Scenario, steps: u64, seed: u64) -> f64 {
    let mut world = naive::NaiveWorld::new(scenario);
    let mut env_rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut act_rng = Xoshiro256PlusPlus::seed_from_u64(!seed);
    let mut checksum = 0.0;
    let start = Instant::now();
    for t in 0..steps {
        if t % EPISODE_LEN as u64 == 0 {
            world.reset(&mut env_rng);
        }
        let actions = draw_actions(&mut act_rng);
        let prey_force = crate::world::prey::random_force(&mut env_rng);
        let (obs, rewards) = world.step(black_box(&actions), prey_force);
        checksum += rewards[0] + obs[N_AGENTS - 1][3];
    }
    let elapsed = start.elapsed().as_secs_f64();
    black_box(checksum);
    steps as f64 / elapsed
}

/// The fork's Python structure written out literally in Rust (heap vectors, optional forces,
/// per-step allocation). Baseline for the benchmark and an independent cross-check in tests.
pub mod naive {
    use super::*;

    /// One entity of the fork's `world.entities`.
    #[derive(Clone, Debug)]
    pub struct Entity {
        /// Position.
        pub p: Vec<f64>,
        /// Velocity.
        pub v: Vec<f64>,
        size: f64,
        movable: bool,
        collide: bool,
        max_speed: Option<f64>,
        accel: Option<f64>,
        adversary: bool,
    }

    /// The fork's `World` with its scenario.
    #[derive(Clone, Debug)]
    pub struct NaiveWorld {
        scenario: Scenario,
        /// Agents (tag: predators then prey) followed by landmarks.
        pub entities: Vec<Entity>,
        n_agents: usize,
    }

    fn entity(size: f64, movable: bool, collide: bool) -> Entity {
        Entity {
            p: vec![0.0, 0.0],
            v: vec![0.0, 0.0],
            size,
            movable,
            collide,
            max_speed: None,
            accel: None,
            adversary: false,
        }
    }

    impl NaiveWorld {
        /// `make_world` of the scenario.
        pub fn new(scenario: Scenario) -> Self {
            let mut entities = Vec::new();
            let n_agents = match scenario {
                Scenario::SimpleSpread => {
                    for _ in 0..3 {
                        entities.push(entity(0.15, true, true));
                    }
                    for _ in 0..3 {
                        entities.push(entity(0.05, false, false));
                    }
                    3
                }
                Scenario::SimpleTagCoop => {
                    for _ in 0..3 {
                        let mut e = entity(0.075, true, true);
                        e.accel = Some(3.0);
                        e.max_speed = Some(1.0);
                        e.adversary = true;
                        entities.push(e);
                    }
                    let mut prey = entity(0.05, true, true);
                    prey.max_speed = Some(1.3);
                    entities.push(prey);
                    for _ in 0..2 {
                        entities.push(entity(0.2, false, true));
                    }
                    4
                }
            };
            NaiveWorld {
                scenario,
                entities,
                n_agents,
            }
        }

        /// `reset_world`, drawing in the same order as [`Env::reset`].
        pub fn reset<R: RngCore>(&mut self, rng: &mut R) {
            let landmark_range = match self.scenario {
                Scenario::SimpleSpread => 1.0,
                Scenario::SimpleTagCoop => 0.9,
            };
            for (i, e) in self.entities.iter_mut().enumerate() {
                let r = if i < self.n_agents {
                    1.0
                } else {
                    landmark_range
                };
                e.p = vec![uniform(rng, -r, r), uniform(rng, -r, r)];
                e.v = vec![0.0, 0.0];
            }
        }

        /// `env.step`: returns the observations and rewards of the learning agents.
        pub fn step(
            &mut self,
            actions: &[[f64; ACT_DIM]; N_AGENTS],
            prey_force: [f64; 2],
        ) -> (Vec<Vec<f64>>, Vec<f64>) {
            let n = self.entities.len();
            let mut p_force: Vec<Option<Vec<f64>>> = vec![None; n];
            for i in 0..self.n_agents {
                let e = &self.entities[i];
                p_force[i] = Some(if i < N_AGENTS {
                    let s = e.accel.unwrap_or(5.0);
                    vec![actions[i][0] * s, actions[i][1] * s]
                } else {
                    prey_force.to_vec()
                });
            }
            for a in 0..n {
                for b in 0..n {
                    if b <= a {
                        continue;
                    }
                    let (ea, eb) = (&self.entities[a], &self.entities[b]);
                    if !ea.collide || !eb.collide {
                        continue;
                    }
                    let delta: Vec<f64> = ea.p.iter().zip(&eb.p).map(|(x, y)| x - y).collect();
                    let dist = delta.iter().map(|d| d * d).sum::<f64>().sqrt();
                    let dist_min = ea.size + eb.size;
                    let k = 1e-3;
                    let x = -(dist - dist_min) / k;
                    let penetration = x.max(0.0) + (-x.abs()).exp().ln_1p();
                    let force: Vec<f64> = delta
                        .iter()
                        .map(|d| 100.0 * d / dist * (penetration * k))
                        .collect();
                    if ea.movable {
                        let old = p_force[a].take().unwrap_or_else(|| vec![0.0, 0.0]);
                        p_force[a] = Some(force.iter().zip(&old).map(|(f, o)| f + o).collect());
                    }
                    if eb.movable {
                        let old = p_force[b].take().unwrap_or_else(|| vec![0.0, 0.0]);
                        p_force[b] = Some(force.iter().zip(&old).map(|(f, o)| -f + o).collect());
                    }
                }
            }
            for (i, e) in self.entities.iter_mut().enumerate() {
                if !e.movable {
                    continue;
                }
                e.v = e.v.iter().map(|v| v * (1.0 - 0.25)).collect();
                if let Some(f) = &p_force[i] {
                    e.v = e.v.iter().zip(f).map(|(v, f)| v + f / 1.0 * 0.1).collect();
                }
                if let Some(max) = e.max_speed {
                    let speed = (e.v[0] * e.v[0] + e.v[1] * e.v[1]).sqrt();
                    if speed > max {
                        e.v = e.v.iter().map(|v| v / speed * max).collect();
                    }
                }
                e.p = e.p.iter().zip(&e.v).map(|(p, v)| p + v * 0.1).collect();
            }
            let obs = (0..N_AGENTS).map(|i| self.observation(i)).collect();
            let rewards = match self.scenario {
                Scenario::SimpleSpread => {
                    let total: f64 = (0..N_AGENTS).map(|i| self.spread_reward(i)).sum();
                    vec![total; N_AGENTS]
                }
                Scenario::SimpleTagCoop => (0..N_AGENTS).map(|_| self.tag_reward()).collect(),
            };
            (obs, rewards)
        }

        fn dist(a: &[f64], b: &[f64]) -> f64 {
            a.iter()
                .zip(b)
                .map(|(x, y)| (x - y) * (x - y))
                .sum::<f64>()
                .sqrt()
        }

        /// The scenario's `observation(agent)`.
        pub fn observation(&self, i: usize) -> Vec<f64> {
            let me = &self.entities[i];
            let mut parts: Vec<Vec<f64>> = vec![me.v.clone(), me.p.clone()];
            for l in &self.entities[self.n_agents..] {
                parts.push(vec![l.p[0] - me.p[0], l.p[1] - me.p[1]]);
            }
            let mut comm = Vec::new();
            let mut other_vel = Vec::new();
            for (j, other) in self.entities[..self.n_agents].iter().enumerate() {
                if j == i {
                    continue;
                }
                parts.push(vec![other.p[0] - me.p[0], other.p[1] - me.p[1]]);
                comm.push(vec![0.0, 0.0]);
                if !other.adversary {
                    other_vel.push(other.v.clone());
                }
            }
            match self.scenario {
                Scenario::SimpleSpread => parts.extend(comm),
                Scenario::SimpleTagCoop => parts.extend(other_vel),
            }
            parts.concat()
        }

        fn spread_reward(&self, i: usize) -> f64 {
            let agents = &self.entities[..3];
            let mut rew = 0.0;
            for l in &self.entities[3..] {
                let dists: Vec<f64> = agents.iter().map(|a| Self::dist(&a.p, &l.p)).collect();
                rew -= dists.iter().cloned().fold(f64::INFINITY, f64::min);
            }
            for a in agents {
                if Self::dist(&a.p, &agents[i].p) < a.size + agents[i].size {
                    rew -= 1.0;
                }
            }
            rew
        }

        fn tag_reward(&self) -> f64 {
            let prey = &self.entities[3];
            let mut rew = 0.0;
            for adv in &self.entities[..3] {
                if Self::dist(&prey.p, &adv.p) < prey.size + adv.size {
                    rew += 10.0;
                }
            }
            rew
        }
    }
}

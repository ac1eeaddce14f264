//! `simple_spread`, cooperative navigation (SPEC.md §2): 3 agents must cover 3 landmarks without
//! bumping into each other; every agent receives the team reward.

use super::physics::{contact_force, dist, integrate, sub, uniform_point};
use super::{ObsBuf, StepInfo, Vec2, ACT_DIM, N_AGENTS};

/// Agents (all learning agents).
pub const N_SPREAD_AGENTS: usize = N_AGENTS;
/// Landmarks (non-colliding, immovable).
pub const N_LANDMARKS: usize = 3;
/// Agent radius.
pub const AGENT_SIZE: f64 = 0.15;
/// Landmark radius (the fork's default size; landmarks never collide).
pub const LANDMARK_SIZE: f64 = 0.05;
/// Force per unit action (the env default, since spread agents set no `accel`).
pub const SENSITIVITY: f64 = 5.0;
/// Centre distance below which two agents collide (the sum of their radii).
pub const COLLISION_DIST: f64 = AGENT_SIZE + AGENT_SIZE;
/// A landmark is occupied when its nearest agent is closer than this.
pub const OCCUPIED_DIST: f64 = 0.1;
/// Per-agent observation length.
pub const OBS_DIM: usize = 18;

/// The state of a spread world: agents' positions and velocities, landmark positions.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct SpreadWorld {
    /// Agent positions.
    pub p: [Vec2; N_SPREAD_AGENTS],
    /// Agent velocities.
    pub v: [Vec2; N_SPREAD_AGENTS],
    /// Landmark positions.
    pub landmarks: [Vec2; N_LANDMARKS],
}

impl SpreadWorld {
    /// The fork's `reset_world`: agents' positions ~ U(−1,1)² with zero velocity, then landmarks'
    /// positions ~ U(−1,1)²; agents 0..2 then landmarks 0..2, x before y.
    pub fn reset<R: rand_core::RngCore + ?Sized>(&mut self, rng: &mut R) {
        for i in 0..N_SPREAD_AGENTS {
            self.p[i] = uniform_point(rng, -1.0, 1.0);
            self.v[i] = [0.0, 0.0];
        }
        for l in 0..N_LANDMARKS {
            self.landmarks[l] = uniform_point(rng, -1.0, 1.0);
        }
    }

    /// One world step: forces `SENSITIVITY·a_i`, agent–agent contacts in pair order (landmarks do
    /// not collide), integration without a speed cap; returns reward and info of the new state.
    pub fn step(&mut self, actions: &[[f64; ACT_DIM]; N_AGENTS]) -> StepInfo {
        let mut force = [[0.0; 2]; N_SPREAD_AGENTS];
        for i in 0..N_SPREAD_AGENTS {
            force[i] = [actions[i][0] * SENSITIVITY, actions[i][1] * SENSITIVITY];
        }
        for a in 0..N_SPREAD_AGENTS {
            for b in a + 1..N_SPREAD_AGENTS {
                let f = contact_force(self.p[a], self.p[b], COLLISION_DIST);
                force[a] = [f[0] + force[a][0], f[1] + force[a][1]];
                force[b] = [-f[0] + force[b][0], -f[1] + force[b][1]];
            }
        }
        for i in 0..N_SPREAD_AGENTS {
            integrate(&mut self.p[i], &mut self.v[i], force[i], None);
        }
        self.info()
    }

    /// Reward and benchmark info of the current state (the fork's `reward` and `benchmark_data`).
    ///
    /// `r_i = −Σ_l min_j |p_j − L_l| − #{j : |p_j − p_i| < 0.3}` (self included), and the team
    /// reward is `Σ_i r_i`.
    pub fn info(&self) -> StepInfo {
        let mut coverage_penalty = 0.0;
        let mut occupied = 0;
        for l in 0..N_LANDMARKS {
            let mut nearest = f64::INFINITY;
            for j in 0..N_SPREAD_AGENTS {
                nearest = nearest.min(dist(self.p[j], self.landmarks[l]));
            }
            coverage_penalty -= nearest;
            if nearest < OCCUPIED_DIST {
                occupied += 1;
            }
        }
        let mut collisions = [0u32; N_AGENTS];
        let mut team_reward = 0.0;
        for i in 0..N_SPREAD_AGENTS {
            let mut r_i = coverage_penalty;
            for j in 0..N_SPREAD_AGENTS {
                if dist(self.p[j], self.p[i]) < COLLISION_DIST {
                    collisions[i] += 1;
                    r_i -= 1.0;
                }
            }
            team_reward += r_i;
        }
        StepInfo {
            team_reward,
            collisions,
            occupied,
            touching_prey: 0,
        }
    }

    /// Observation of agent `i`:
    /// `[v_i, p_i, L_0−p_i, L_1−p_i, L_2−p_i, p_j−p_i (j≠i ascending), 0,0,0,0 (silent comm)]`.
    pub fn observe(&self, i: usize, out: &mut ObsBuf) {
        let p_i = self.p[i];
        out[0..2].copy_from_slice(&self.v[i]);
        out[2..4].copy_from_slice(&p_i);
        let mut k = 4;
        for l in 0..N_LANDMARKS {
            out[k..k + 2].copy_from_slice(&sub(self.landmarks[l], p_i));
            k += 2;
        }
        for j in 0..N_SPREAD_AGENTS {
            if j != i {
                out[k..k + 2].copy_from_slice(&sub(self.p[j], p_i));
                k += 2;
            }
        }
        // Other agents' communication channels: always zero (all agents are silent).
        out[k..].fill(0.0);
    }
}

//! `simple_tag_coop`, cooperative predator–prey (SPEC.md §3): 3 learning predators chase one
//! scripted prey among 2 obstacles; every predator receives 10 per predator touching the prey.

use super::physics::{contact_force, dist, integrate, sub, uniform_point};
use super::{ObsBuf, StepInfo, Vec2, ACT_DIM, N_AGENTS};

/// Predators (the learning agents), world indices 0..2.
pub const N_PREDATORS: usize = N_AGENTS;
/// All agents including the prey, which is last (index 3).
pub const N_TAG_AGENTS: usize = N_PREDATORS + 1;
/// World index of the prey.
pub const PREY: usize = N_PREDATORS;
/// Obstacles (colliding, immovable).
pub const N_OBSTACLES: usize = 2;
/// Predator radius.
pub const PREDATOR_SIZE: f64 = 0.075;
/// Prey radius.
pub const PREY_SIZE: f64 = 0.05;
/// Obstacle radius.
pub const OBSTACLE_SIZE: f64 = 0.2;
/// Force per unit action of a predator (`accel`).
pub const PREDATOR_ACCEL: f64 = 3.0;
/// Speed cap of a predator.
pub const PREDATOR_MAX_SPEED: f64 = 1.0;
/// Speed cap of the prey (never reached: its force is at most 1).
pub const PREY_MAX_SPEED: f64 = 1.3;
/// Centre distance below which a predator touches the prey.
pub const TOUCH_DIST: f64 = PREDATOR_SIZE + PREY_SIZE;
/// Reward per touching predator, paid to every predator.
pub const TOUCH_REWARD: f64 = 10.0;
/// Per-predator observation length.
pub const OBS_DIM: usize = 16;

/// Colliding entities in world order: predators, prey, obstacles.
const N_ENTITIES: usize = N_TAG_AGENTS + N_OBSTACLES;
/// Radii in world order.
const SIZES: [f64; N_ENTITIES] = [
    PREDATOR_SIZE,
    PREDATOR_SIZE,
    PREDATOR_SIZE,
    PREY_SIZE,
    OBSTACLE_SIZE,
    OBSTACLE_SIZE,
];

/// The state of a tag world: agents (predators then prey) and obstacle positions.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct TagWorld {
    /// Agent positions, world order (prey last).
    pub p: [Vec2; N_TAG_AGENTS],
    /// Agent velocities, world order (prey last).
    pub v: [Vec2; N_TAG_AGENTS],
    /// Obstacle positions.
    pub landmarks: [Vec2; N_OBSTACLES],
}

impl TagWorld {
    /// The fork's `reset_world`: all 4 agents' positions ~ U(−1,1)² with zero velocity (order
    /// 0..3), then obstacles ~ U(−0.9,0.9)²; x before y.
    pub fn reset<R: rand_core::RngCore + ?Sized>(&mut self, rng: &mut R) {
        for i in 0..N_TAG_AGENTS {
            self.p[i] = uniform_point(rng, -1.0, 1.0);
            self.v[i] = [0.0, 0.0];
        }
        for l in 0..N_OBSTACLES {
            self.landmarks[l] = uniform_point(rng, -0.9, 0.9);
        }
    }

    /// One world step with the prey's force already decided (from the pre-step state):
    /// predator forces `3·a_i`, contacts over every entity pair a<b except obstacle–obstacle,
    /// integration with the speed caps; returns reward and info of the new state.
    pub fn step(&mut self, actions: &[[f64; ACT_DIM]; N_AGENTS], prey_force: Vec2) -> StepInfo {
        let mut force = [[0.0; 2]; N_TAG_AGENTS];
        for i in 0..N_PREDATORS {
            force[i] = [
                actions[i][0] * PREDATOR_ACCEL,
                actions[i][1] * PREDATOR_ACCEL,
            ];
        }
        force[PREY] = prey_force;
        let mut pos = [[0.0; 2]; N_ENTITIES];
        pos[..N_TAG_AGENTS].copy_from_slice(&self.p);
        pos[N_TAG_AGENTS..].copy_from_slice(&self.landmarks);
        // Pairs with a movable first entity: a is always an agent; b may be an obstacle, which
        // receives no force. Obstacle–obstacle pairs are skipped entirely.
        for a in 0..N_TAG_AGENTS {
            for b in a + 1..N_ENTITIES {
                let f = contact_force(pos[a], pos[b], SIZES[a] + SIZES[b]);
                force[a] = [f[0] + force[a][0], f[1] + force[a][1]];
                if b < N_TAG_AGENTS {
                    force[b] = [-f[0] + force[b][0], -f[1] + force[b][1]];
                }
            }
        }
        for i in 0..N_TAG_AGENTS {
            let max_speed = if i == PREY {
                PREY_MAX_SPEED
            } else {
                PREDATOR_MAX_SPEED
            };
            integrate(&mut self.p[i], &mut self.v[i], force[i], Some(max_speed));
        }
        self.info()
    }

    /// Reward of the current state: `10 · #{predators within 0.125 of the prey}`, the same for
    /// every predator.
    pub fn info(&self) -> StepInfo {
        let mut touching = 0;
        for k in 0..N_PREDATORS {
            if dist(self.p[PREY], self.p[k]) < TOUCH_DIST {
                touching += 1;
            }
        }
        StepInfo {
            team_reward: TOUCH_REWARD * f64::from(touching),
            collisions: [0; N_AGENTS],
            occupied: 0,
            touching_prey: touching,
        }
    }

    /// Observation of predator `i`: `[v_i, p_i, L_0−p_i, L_1−p_i, p_j−p_i (j∈0..3, j≠i
    /// ascending, so the prey is last), v_prey]`; entries 16 and 17 of the buffer are zeroed.
    pub fn observe(&self, i: usize, out: &mut ObsBuf) {
        let p_i = self.p[i];
        out[0..2].copy_from_slice(&self.v[i]);
        out[2..4].copy_from_slice(&p_i);
        let mut k = 4;
        for l in 0..N_OBSTACLES {
            out[k..k + 2].copy_from_slice(&sub(self.landmarks[l], p_i));
            k += 2;
        }
        for j in 0..N_TAG_AGENTS {
            if j != i {
                out[k..k + 2].copy_from_slice(&sub(self.p[j], p_i));
                k += 2;
            }
        }
        out[k..k + 2].copy_from_slice(&self.v[PREY]);
        out[k + 2..].fill(0.0);
    }

    /// The other agents seen by the prey, with their radii (input of the fleeing heuristic).
    pub fn prey_view(&self) -> [(Vec2, f64); N_PREDATORS] {
        let mut view = [([0.0; 2], PREDATOR_SIZE); N_PREDATORS];
        for (k, slot) in view.iter_mut().enumerate() {
            slot.0 = self.p[k];
        }
        view
    }
}

//! A six-robot world stepped against a naive implementation written here from docs/SPEC.md §1–§3
//! (plain loops over every pair, the formulas as the spec writes them, no code shared with the
//! world): positions, velocities, rewards, collision counts and occupied landmarks over whole
//! episodes, with non-default sizes, accelerations, speed caps, arenas and weights, obstacles
//! in navigation, and two prey in pursuit.

// Indexing by entity keeps the naive loops as close to the spec's formulas as possible.
#![allow(clippy::needless_range_loop)]

use firmware_sim::world::swarm::{ObservationMode, ScenarioSpec, SwarmWorld};
use firmware_sim::world::PreyPolicy;
use rand_core::{RngCore, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

const TOL: f64 = 1e-12;

/// SPEC.md §1: a draw `U ∈ [0, 1)` from the top 53 bits of one `u64`, `low + (high − low)·U`.
fn uniform(rng: &mut dyn RngCore, low: f64, high: f64) -> f64 {
    let u = (rng.next_u64() >> 11) as f64 / 9_007_199_254_740_992.0;
    low + (high - low) * u
}

struct Body {
    p: [f64; 2],
    v: [f64; 2],
    size: f64,
    movable: bool,
    collide: bool,
    max_speed: Option<f64>,
}

struct Naive {
    n: usize,
    prey: usize,
    /// Agents (robots, prey), landmarks, obstacles: the fork's entity order.
    bodies: Vec<Body>,
    landmarks: usize,
    accel: f64,
}

impl Naive {
    fn new(s: &ScenarioSpec) -> Self {
        let mut bodies = Vec::new();
        let speed = |m: f64| if m.is_finite() { Some(m) } else { None };
        for _ in 0..s.robots.count {
            bodies.push(Body {
                p: [0.0; 2],
                v: [0.0; 2],
                size: s.robots.size,
                movable: true,
                collide: true,
                max_speed: speed(s.robots.max_speed),
            });
        }
        for _ in 0..s.prey.count {
            bodies.push(Body {
                p: [0.0; 2],
                v: [0.0; 2],
                size: s.prey.size,
                movable: true,
                collide: true,
                max_speed: speed(s.prey.max_speed),
            });
        }
        for (count, size, collide) in [
            (s.landmarks.count, s.landmarks.size, false),
            (s.obstacles.count, s.obstacles.size, true),
        ] {
            for _ in 0..count {
                bodies.push(Body {
                    p: [0.0; 2],
                    v: [0.0; 2],
                    size,
                    movable: false,
                    collide,
                    max_speed: None,
                });
            }
        }
        Naive {
            n: s.robots.count,
            prey: s.prey.count,
            bodies,
            landmarks: s.landmarks.count,
            accel: s.robots.accel,
        }
    }

    /// SPEC.md §2/§3 reset, generalised: agents then landmarks then obstacles, x before y.
    fn reset(&mut self, s: &ScenarioSpec, rng: &mut dyn RngCore) {
        let agents = self.n + self.prey;
        for (e, b) in self.bodies.iter_mut().enumerate() {
            let half = if e < self.n {
                s.robots.arena
            } else if e < agents {
                s.prey.arena
            } else if e < agents + self.landmarks {
                s.landmarks.arena
            } else {
                s.obstacles.arena
            };
            b.p = [uniform(rng, -half, half), uniform(rng, -half, half)];
            b.v = [0.0, 0.0];
        }
    }

    /// SPEC.md §1 steps 2–4; `prey_forces` are used as the prey's forces as they stand.
    fn step(&mut self, actions: &[[f64; 2]], prey_forces: &[[f64; 2]]) {
        let count = self.bodies.len();
        let mut force = vec![[0.0f64; 2]; count];
        for i in 0..self.n {
            force[i] = [self.accel * actions[i][0], self.accel * actions[i][1]];
        }
        for q in 0..self.prey {
            force[self.n + q] = prey_forces[q];
        }
        for a in 0..count {
            for b in a + 1..count {
                let (ea, eb) = (&self.bodies[a], &self.bodies[b]);
                if !(ea.collide && eb.collide) {
                    continue;
                }
                let delta = [ea.p[0] - eb.p[0], ea.p[1] - eb.p[1]];
                let d = (delta[0] * delta[0] + delta[1] * delta[1]).sqrt();
                let d_min = ea.size + eb.size;
                let x = (d_min - d) / 1e-3;
                // ln(1 + eˣ), stably: max(x, 0) + ln(1 + e^−|x|).
                let pen = 1e-3 * (x.max(0.0) + (-x.abs()).exp().ln_1p());
                let f = [100.0 * pen * delta[0] / d, 100.0 * pen * delta[1] / d];
                if ea.movable {
                    force[a][0] += f[0];
                    force[a][1] += f[1];
                }
                if eb.movable {
                    force[b][0] -= f[0];
                    force[b][1] -= f[1];
                }
            }
        }
        for (b, f) in self.bodies.iter_mut().zip(&force) {
            if !b.movable {
                continue;
            }
            b.v = [0.75 * b.v[0] + 0.1 * f[0], 0.75 * b.v[1] + 0.1 * f[1]];
            if let Some(m) = b.max_speed {
                let s = (b.v[0] * b.v[0] + b.v[1] * b.v[1]).sqrt();
                if s > m {
                    b.v = [m * b.v[0] / s, m * b.v[1] / s];
                }
            }
            b.p = [b.p[0] + 0.1 * b.v[0], b.p[1] + 0.1 * b.v[1]];
        }
    }

    fn d(a: [f64; 2], b: [f64; 2]) -> f64 {
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
    }

    /// SPEC.md §2 reward and info, weighted: (team reward, per-robot counts, occupied).
    fn navigation(&self, s: &ScenarioSpec) -> (f64, Vec<u32>, u32) {
        let agents = self.n + self.prey;
        let landmarks = &self.bodies[agents..agents + self.landmarks];
        let mut min_sum = 0.0;
        let mut occupied = 0;
        for l in landmarks {
            let m = (0..self.n)
                .map(|j| Self::d(self.bodies[j].p, l.p))
                .fold(f64::INFINITY, f64::min);
            min_sum += m;
            occupied += u32::from(m < s.success.occupied_dist);
        }
        let coll = 2.0 * s.robots.size;
        let mut counts = vec![0u32; self.n];
        let mut team = 0.0;
        for i in 0..self.n {
            counts[i] = (0..self.n)
                .filter(|&j| Self::d(self.bodies[j].p, self.bodies[i].p) < coll)
                .count() as u32;
            team += -s.reward.distance_weight * min_sum
                - s.reward.collision_penalty * f64::from(counts[i]);
        }
        (team, counts, occupied)
    }

    /// SPEC.md §3 reward: catch reward per (robot, prey) pair closer than the radii's sum.
    fn pursuit(&self, s: &ScenarioSpec) -> (f64, u32) {
        let mut touching = 0;
        for q in 0..self.prey {
            for k in 0..self.n {
                let d = Self::d(self.bodies[self.n + q].p, self.bodies[k].p);
                touching += u32::from(d < s.robots.size + s.prey.size);
            }
        }
        (s.reward.catch_reward * f64::from(touching), touching)
    }
}

fn close(got: f64, want: f64, what: &str) {
    assert!(
        (got - want).abs() <= TOL * want.abs().max(1.0),
        "{what}: {got} vs {want}"
    );
}

fn compare_state(naive: &Naive, world: &SwarmWorld, what: &str) {
    let agents = naive.n + naive.prey;
    for e in 0..agents {
        for d in 0..2 {
            close(
                world.agent_positions()[e][d],
                naive.bodies[e].p[d],
                &format!("{what} p[{e}]"),
            );
            close(
                world.agent_velocities()[e][d],
                naive.bodies[e].v[d],
                &format!("{what} v[{e}]"),
            );
        }
    }
    let fixtures = world
        .landmark_positions()
        .iter()
        .chain(world.obstacle_positions());
    for (k, f) in fixtures.enumerate() {
        assert_eq!(*f, naive.bodies[agents + k].p, "{what} fixture {k}");
    }
}

fn random_actions(rng: &mut Xoshiro256PlusPlus, n: usize) -> Vec<[f64; 2]> {
    (0..n)
        .map(|_| [uniform(rng, -1.0, 1.0), uniform(rng, -1.0, 1.0)])
        .collect()
}

#[test]
fn six_robot_navigation_matches_the_naive_world() {
    let mut s = ScenarioSpec::simple_spread();
    s.robots.count = 6;
    s.robots.size = 0.12;
    s.robots.accel = 4.0;
    s.robots.max_speed = 1.2;
    s.robots.arena = 0.8;
    s.landmarks.count = 7;
    s.landmarks.arena = 1.2;
    s.obstacles.count = 2;
    s.obstacles.size = 0.25;
    s.obstacles.arena = 0.5;
    s.reward.distance_weight = 0.5;
    s.reward.collision_penalty = 2.0;
    s.success.occupied_dist = 0.15;
    s.observation = ObservationMode::KNearest {
        robots: 3,
        landmarks: 3,
        obstacles: 1,
    };
    let mut world = SwarmWorld::new(s).unwrap();
    let mut naive = Naive::new(&s);
    let mut act = Xoshiro256PlusPlus::seed_from_u64(6);
    let (mut collisions, mut occupied) = (0, 0);
    for ep in 0..40u64 {
        let mut rng_w = Xoshiro256PlusPlus::seed_from_u64(1000 + ep);
        let mut rng_n = Xoshiro256PlusPlus::seed_from_u64(1000 + ep);
        world.reset(&mut rng_w);
        naive.reset(&s, &mut rng_n);
        // Reset positions are draws, not arithmetic: exactly equal.
        for e in 0..6 {
            assert_eq!(
                world.agent_positions()[e],
                naive.bodies[e].p,
                "ep {ep} reset"
            );
        }
        compare_state(&naive, &world, &format!("ep {ep} reset"));
        for t in 0..25 {
            let what = format!("ep {ep} step {t}");
            let actions = random_actions(&mut act, 6);
            let info = world.step(&actions, &mut rng_w).unwrap();
            naive.step(&actions, &[]);
            compare_state(&naive, &world, &what);
            let (team, counts, occ) = naive.navigation(&s);
            close(info.team_reward, team, &format!("{what} reward"));
            assert_eq!(world.collisions(), &counts[..], "{what} collisions");
            assert_eq!(info.occupied, occ, "{what} occupied");
            assert_eq!(info.goal, occ == 7, "{what} goal");
            assert_eq!(info.violation, counts.iter().any(|&c| c > 1), "{what}");
            collisions += counts.iter().filter(|&&c| c > 1).count();
            occupied += occ;
        }
    }
    assert!(
        collisions > 20,
        "too few collisions to test them: {collisions}"
    );
    assert!(occupied > 0);
}

#[test]
fn six_robot_pursuit_with_two_prey_matches_the_naive_world() {
    let mut s = ScenarioSpec::simple_tag_coop();
    s.robots.count = 6;
    s.prey.count = 2;
    s.prey.accel = 2.5;
    s.prey.max_speed = 0.4;
    s.obstacles.count = 3;
    s.robots.arena = 0.6;
    s.reward.catch_reward = 4.0;
    let mut world = SwarmWorld::new(s).unwrap();
    let mut naive = Naive::new(&s);
    let mut act = Xoshiro256PlusPlus::seed_from_u64(66);
    let mut touching = 0;
    for ep in 0..40u64 {
        let mut rng_w = Xoshiro256PlusPlus::seed_from_u64(2000 + ep);
        let mut rng_n = Xoshiro256PlusPlus::seed_from_u64(2000 + ep);
        world.reset(&mut rng_w);
        naive.reset(&s, &mut rng_n);
        compare_state(&naive, &world, &format!("ep {ep} reset"));
        for t in 0..25 {
            let what = format!("ep {ep} step {t}");
            let actions = random_actions(&mut act, 6);
            let info = world.step(&actions, &mut rng_w).unwrap();
            // SPEC.md §3, the prey as it ran: a point uniform in the unit disk per prey, radius
            // √U₁ and angle 2π·U₂, scaled by the spec's prey accel.
            let mut prey = Vec::new();
            for _ in 0..2 {
                let r = uniform(&mut rng_n, 0.0, 1.0).sqrt();
                let a = std::f64::consts::PI * uniform(&mut rng_n, 0.0, 2.0);
                prey.push([2.5 * r * a.cos(), 2.5 * r * a.sin()]);
            }
            naive.step(&actions, &prey);
            compare_state(&naive, &world, &what);
            let (team, touch) = naive.pursuit(&s);
            close(info.team_reward, team, &format!("{what} reward"));
            assert_eq!(info.touching_prey, touch, "{what} touching");
            assert_eq!(info.goal, touch > 0, "{what} goal");
            assert!(world.collisions().iter().all(|&c| c == 0));
            touching += touch;
        }
        assert_eq!(rng_w.next_u64(), rng_n.next_u64(), "ep {ep}: draws differ");
    }
    assert!(touching > 10, "too few catches to test them: {touching}");
}

#[test]
fn flee_prey_draws_its_candidates_from_the_callers_rng() {
    // Two prey fleeing: each draws 100 lengths and 100 angles per step (SPEC.md §3's v2), so the
    // caller's generator advances by 2·200 draws per step.
    let mut s = ScenarioSpec::simple_tag_coop();
    s.robots.count = 6;
    s.prey.count = 2;
    s.prey.policy = PreyPolicy::Flee;
    let mut world = SwarmWorld::new(s).unwrap();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(9);
    world.reset(&mut rng);
    let mut shadow = rng.clone();
    world.step(&[[0.0; 2]; 6], &mut rng).unwrap();
    for _ in 0..400 {
        shadow.next_u64();
    }
    assert_eq!(rng.next_u64(), shadow.next_u64());
}

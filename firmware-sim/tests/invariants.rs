//! Properties that must hold for any state: contact-force antisymmetry and momentum, the speed
//! clamp, observation layout against positions, reward formulas and bounds, seeded resets,
//! the prey policies and the episode flags.

use firmware_sim::world::physics::contact_force;
use firmware_sim::world::{
    episode_rng, Env, EnvConfig, EpisodeTracker, NavFailure, ObsBuf, PreyPolicy, Scenario,
    StepInfo, MAX_OBS_DIM, N_AGENTS,
};
use rand_core::{RngCore, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

/// A uniform in [lo, hi) written independently of the crate's helper.
fn u(rng: &mut Xoshiro256PlusPlus, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * ((rng.next_u64() >> 11) as f64 / 9007199254740992.0)
}

fn random_actions(rng: &mut Xoshiro256PlusPlus, scale: f64) -> [[f64; 2]; N_AGENTS] {
    let mut a = [[0.0; 2]; N_AGENTS];
    for ai in a.iter_mut() {
        *ai = [u(rng, -scale, scale), u(rng, -scale, scale)];
    }
    a
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

#[test]
fn contact_force_is_antisymmetric_and_along_the_centre_line() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
    for _ in 0..1000 {
        let a = [u(&mut rng, -0.5, 0.5), u(&mut rng, -0.5, 0.5)];
        let b = [u(&mut rng, -0.5, 0.5), u(&mut rng, -0.5, 0.5)];
        let size_sum = u(&mut rng, 0.1, 0.4);
        let fab = contact_force(a, b, size_sum);
        let fba = contact_force(b, a, size_sum);
        assert!((fab[0] + fba[0]).abs() < 1e-12 && (fab[1] + fba[1]).abs() < 1e-12);
        // Parallel to a−b (zero cross product).
        let d = [a[0] - b[0], a[1] - b[1]];
        // Repulsive: F·(a−b) > 0 wherever exp(−gap/k) is representable; beyond that the f64
        // force underflows to zero, as in the fork.
        let gap = dist(a, b) - size_sum;
        let along = fab[0] * d[0] + fab[1] * d[1];
        if gap < 0.7 {
            assert!(along > 0.0, "gap {gap}: F·δ = {along}");
        } else {
            assert!(along >= 0.0);
        }
        assert!((fab[0] * d[1] - fab[1] * d[0]).abs() < 1e-12);
    }
    // Zero distance: guarded, finite, zero.
    assert_eq!(contact_force([0.3, 0.3], [0.3, 0.3], 0.3), [0.0, 0.0]);
}

#[test]
fn spread_contacts_conserve_momentum_up_to_damping() {
    // With zero actions only contact forces act; they cancel pairwise, so Σv' = 0.75·Σv.
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2);
    let mut env = Env::new(EnvConfig::new(Scenario::SimpleSpread));
    for _ in 0..200 {
        let p: Vec<_> = (0..3)
            .map(|_| [u(&mut rng, -0.2, 0.2), u(&mut rng, -0.2, 0.2)])
            .collect();
        let v: Vec<_> = (0..3)
            .map(|_| [u(&mut rng, -1.0, 1.0), u(&mut rng, -1.0, 1.0)])
            .collect();
        env.set_state(&p, &v, &[[0.0; 2]; 3]).unwrap();
        env.step_with_prey_force(&[[0.0; 2]; 3], [0.0; 2]);
        for d in 0..2 {
            let before: f64 = v.iter().map(|x| x[d]).sum();
            let after: f64 = env.agent_velocities().iter().map(|x| x[d]).sum();
            assert!((after - 0.75 * before).abs() < 1e-12, "{after} vs {before}");
        }
    }
}

#[test]
fn speed_clamp_holds_for_predators_and_prey() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
    let mut env_rng = Xoshiro256PlusPlus::seed_from_u64(4);
    let mut env = Env::new(EnvConfig::new(Scenario::SimpleTagCoop));
    let mut clamped = 0;
    for _ in 0..100 {
        env.reset(&mut env_rng);
        for _ in 0..25 {
            // Unclipped, huge actions: the clamp must still hold.
            let actions = random_actions(&mut rng, 20.0);
            env.step(&actions, &mut env_rng);
            let v = env.agent_velocities();
            for (i, vi) in v.iter().enumerate() {
                let speed = (vi[0] * vi[0] + vi[1] * vi[1]).sqrt();
                let cap = if i < 3 { 1.0 } else { 1.3 };
                assert!(speed <= cap + 1e-12, "agent {i} speed {speed}");
                if i < 3 && speed > 1.0 - 1e-12 {
                    clamped += 1;
                }
            }
        }
    }
    assert!(
        clamped > 1000,
        "the clamp was exercised only {clamped} times"
    );
}

#[test]
fn spread_is_uncapped_and_scales_actions_by_5() {
    // One agent far from the others, from rest, action (1, 1): v = 0.1·5·(1, 1), |v| = 0.707.
    let mut env = Env::new(EnvConfig::new(Scenario::SimpleSpread));
    env.set_state(
        &[[0.0, 0.0], [5.0, 0.0], [-5.0, 0.0]],
        &[[0.0; 2]; 3],
        &[[0.0; 2]; 3],
    )
    .unwrap();
    env.step_with_prey_force(&[[1.0, 1.0], [0.0, 0.0], [0.0, 0.0]], [0.0; 2]);
    assert_eq!(env.agent_velocities()[0], [0.5, 0.5]);
    // Actions are not clipped: 4 times the action, 4 times the force.
    env.set_state(
        &[[0.0, 0.0], [5.0, 0.0], [-5.0, 0.0]],
        &[[0.0; 2]; 3],
        &[[0.0; 2]; 3],
    )
    .unwrap();
    env.step_with_prey_force(&[[4.0, 0.0], [0.0, 0.0], [0.0, 0.0]], [0.0; 2]);
    assert_eq!(env.agent_velocities()[0], [2.0, 0.0]);
}

#[test]
fn observation_layout_matches_hand_derived_positions() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(5);
    for scenario in Scenario::ALL {
        let mut env = Env::new(EnvConfig::new(scenario));
        for _ in 0..50 {
            env.reset(&mut rng);
            env.step(&random_actions(&mut rng, 1.0), &mut rng);
            let p = env.agent_positions().to_vec();
            let v = env.agent_velocities().to_vec();
            let l = env.landmark_positions().to_vec();
            for i in 0..N_AGENTS {
                let mut want = vec![v[i][0], v[i][1], p[i][0], p[i][1]];
                for lm in &l {
                    want.extend([lm[0] - p[i][0], lm[1] - p[i][1]]);
                }
                for (j, pj) in p.iter().enumerate() {
                    if j != i {
                        want.extend([pj[0] - p[i][0], pj[1] - p[i][1]]);
                    }
                }
                match scenario {
                    Scenario::SimpleSpread => want.extend([0.0; 4]),
                    Scenario::SimpleTagCoop => want.extend(v[3]),
                }
                assert_eq!(want.len(), scenario.obs_dim());
                let mut obs: ObsBuf = [f64::NAN; MAX_OBS_DIM];
                env.observe(i, &mut obs);
                assert_eq!(&obs[..want.len()], &want[..], "{scenario} agent {i}");
                assert!(obs[want.len()..].iter().all(|&x| x == 0.0));
            }
        }
    }
}

#[test]
fn rewards_follow_the_formulas_and_bounds() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(6);
    let mut spread = Env::new(EnvConfig::new(Scenario::SimpleSpread));
    let mut saw_collision = false;
    for _ in 0..300 {
        spread.reset(&mut rng);
        let info = spread.step(&random_actions(&mut rng, 1.0), &mut rng);
        let p = spread.agent_positions();
        let l = spread.landmark_positions();
        let min_sum: f64 = l
            .iter()
            .map(|lm| {
                p.iter()
                    .map(|pj| dist(*pj, *lm))
                    .fold(f64::INFINITY, f64::min)
            })
            .sum();
        let mut pairs = 0;
        for a in 0..3 {
            for b in a + 1..3 {
                if dist(p[a], p[b]) < 0.3 {
                    pairs += 1;
                }
            }
        }
        saw_collision |= pairs > 0;
        let want = -3.0 * min_sum - 3.0 - 2.0 * pairs as f64;
        assert!((info.team_reward - want).abs() < 1e-12);
        assert!(info.team_reward <= -3.0);
        for i in 0..3 {
            let c = (0..3).filter(|&j| dist(p[j], p[i]) < 0.3).count() as u32;
            assert_eq!(info.collisions[i], c);
            assert!(c >= 1);
        }
        let occupied = l
            .iter()
            .filter(|lm| p.iter().any(|pj| dist(*pj, **lm) < 0.1))
            .count() as u32;
        assert_eq!(info.occupied, occupied);
        assert_eq!(info.touching_prey, 0);
    }
    assert!(saw_collision);

    let mut tag = Env::new(EnvConfig::new(Scenario::SimpleTagCoop));
    let mut saw_touch = false;
    for _ in 0..3000 {
        tag.reset(&mut rng);
        let info = tag.step(&random_actions(&mut rng, 1.0), &mut rng);
        let p = tag.agent_positions();
        let touching = (0..3).filter(|&k| dist(p[k], p[3]) < 0.125).count();
        saw_touch |= touching > 0;
        assert_eq!(info.team_reward, 10.0 * touching as f64);
        assert!([0.0, 10.0, 20.0, 30.0].contains(&info.team_reward));
        assert_eq!(info.collisions, [0; 3]);
        assert_eq!(info.occupied, 0);
    }
    assert!(saw_touch);
}

#[test]
fn seeded_resets_are_deterministic_and_drawn_as_specified() {
    for scenario in Scenario::ALL {
        let mut a = Env::new(EnvConfig::new(scenario));
        let mut b = Env::new(EnvConfig::new(scenario));
        a.reset(&mut Xoshiro256PlusPlus::seed_from_u64(42));
        b.reset(&mut Xoshiro256PlusPlus::seed_from_u64(42));
        assert_eq!(a.agent_positions(), b.agent_positions());
        assert_eq!(a.landmark_positions(), b.landmark_positions());
        b.reset(&mut Xoshiro256PlusPlus::seed_from_u64(43));
        assert_ne!(a.agent_positions(), b.agent_positions());

        // Draw order: agents (x, y) in world order, then landmarks; landmark range per scenario.
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(42);
        let landmark_range = match scenario {
            Scenario::SimpleSpread => 1.0,
            Scenario::SimpleTagCoop => 0.9,
        };
        for p in a.agent_positions() {
            assert_eq!(*p, [u(&mut rng, -1.0, 1.0), u(&mut rng, -1.0, 1.0)]);
        }
        for l in a.landmark_positions() {
            let r = landmark_range;
            assert_eq!(*l, [u(&mut rng, -r, r), u(&mut rng, -r, r)]);
        }
        assert!(a.agent_velocities().iter().all(|v| *v == [0.0, 0.0]));
    }
    // Whole episodes repeat exactly under the same streams.
    let run = || {
        let mut env = Env::new(EnvConfig::new(Scenario::SimpleTagCoop));
        let mut env_rng = episode_rng(7, 3);
        let mut act_rng = Xoshiro256PlusPlus::seed_from_u64(8);
        env.reset(&mut env_rng);
        (0..25)
            .map(|_| {
                env.step(&random_actions(&mut act_rng, 1.0), &mut env_rng);
                env.agent_positions().to_vec()
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(run(), run());
}

#[test]
fn episode_rng_differs_per_episode_and_seed() {
    let mut firsts = std::collections::HashSet::new();
    for seed in 0..10 {
        for ep in 0..100 {
            assert!(firsts.insert(episode_rng(seed, ep).next_u64()));
        }
    }
    assert_eq!(episode_rng(3, 5).next_u64(), episode_rng(3, 5).next_u64());
}

#[test]
fn random_prey_force_is_uniform_in_the_unit_disk() {
    // E[|u|²] = 1/2 and E[u] = 0 for a uniform point in the unit disk.
    let mut env = Env::new(EnvConfig::new(Scenario::SimpleTagCoop));
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(9);
    let n = 20000;
    let (mut r2, mut mx, mut my) = (0.0, 0.0, 0.0);
    for _ in 0..n {
        // Prey at rest far from everything: after one step v = 0.1·force exactly.
        env.set_state(
            &[[5.0, 5.0], [-5.0, 5.0], [5.0, -5.0], [0.0, 0.0]],
            &[[0.0; 2]; 4],
            &[[-5.0, -5.0], [9.0, 9.0]],
        )
        .unwrap();
        env.step(&[[0.0; 2]; 3], &mut rng);
        let v = env.agent_velocities()[3];
        let f = [v[0] / 0.1, v[1] / 0.1];
        let norm2 = f[0] * f[0] + f[1] * f[1];
        assert!(norm2 <= 1.0 + 1e-12);
        r2 += norm2;
        mx += f[0];
        my += f[1];
    }
    let n = n as f64;
    assert!((r2 / n - 0.5).abs() < 0.01, "E|u|² = {}", r2 / n);
    assert!((mx / n).abs() < 0.02 && (my / n).abs() < 0.02);
}

#[test]
fn flee_prey_moves_away_from_predators() {
    // Predators clustered to the prey's east: the fleeing prey's force points west; the random
    // prey (default) has no such bias, which makes the flag observable.
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(10);
    let mean_x_force = |prey: PreyPolicy, rng: &mut Xoshiro256PlusPlus| {
        let mut env = Env::new(EnvConfig {
            scenario: Scenario::SimpleTagCoop,
            prey,
        });
        let mut sum = 0.0;
        for _ in 0..500 {
            env.set_state(
                &[[0.5, 0.1], [0.5, -0.1], [0.6, 0.0], [0.0, 0.0]],
                &[[0.0; 2]; 4],
                &[[-5.0, -5.0], [9.0, 9.0]],
            )
            .unwrap();
            env.step(&[[0.0; 2]; 3], rng);
            sum += env.agent_velocities()[3][0] / 0.1;
        }
        sum / 500.0
    };
    assert!(mean_x_force(PreyPolicy::Flee, &mut rng) < -0.5);
    assert!(mean_x_force(PreyPolicy::RandomForce, &mut rng).abs() < 0.1);
}

#[test]
fn flee_prey_rejects_escapes_through_predators() {
    // All predators on top of the prey: a candidate's first waypoint lies at a fifth of its
    // length, so every candidate shorter than 5·0.125 = 0.625 passes within the size sum of a
    // predator and is rejected; the chosen force is therefore at least 0.625 long. (The
    // coincident positions also exercise the zero-distance guard of the contact force.)
    let mut env = Env::new(EnvConfig {
        scenario: Scenario::SimpleTagCoop,
        prey: PreyPolicy::Flee,
    });
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(11);
    for _ in 0..200 {
        env.set_state(
            &[[0.0, 0.0]; 4],
            &[[0.0; 2]; 4],
            &[[-5.0, -5.0], [9.0, 9.0]],
        )
        .unwrap();
        env.step(&[[0.0; 2]; 3], &mut rng);
        let v = env.agent_velocities()[3];
        assert!(v[0].is_finite() && v[1].is_finite());
        let force = (v[0] * v[0] + v[1] * v[1]).sqrt() / 0.1;
        assert!(
            (0.625 - 1e-12..=1.0 + 1e-12).contains(&force),
            "force {force}"
        );
    }
}

#[test]
fn episode_tracker_flags_and_failure_breakdown() {
    let spread_info = |collisions: [u32; 3], occupied: u32| StepInfo {
        team_reward: -5.0,
        collisions,
        occupied,
        touching_prey: 0,
    };
    let outcome = |steps: &[StepInfo]| {
        let mut t = EpisodeTracker::new(Scenario::SimpleSpread);
        for s in steps {
            t.record(s);
        }
        t.outcome()
    };
    let ok = outcome(&[spread_info([1, 1, 1], 2), spread_info([1, 1, 1], 3)]);
    assert!(ok.success() && ok.covered && !ok.collision);
    assert_eq!(ok.nav_failure(), None);
    assert_eq!(ok.ret, -10.0);
    assert_eq!(ok.steps, 2);
    let coll = outcome(&[spread_info([2, 2, 1], 3)]);
    assert!(!coll.success());
    assert_eq!(coll.nav_failure(), Some(NavFailure::CollisionOnly));
    let uncovered = outcome(&[spread_info([1, 1, 1], 2)]);
    assert_eq!(uncovered.nav_failure(), Some(NavFailure::NotCoveredOnly));
    let both = outcome(&[spread_info([1, 2, 2], 1), spread_info([1, 1, 1], 2)]);
    assert_eq!(both.nav_failure(), Some(NavFailure::Both));

    let mut t = EpisodeTracker::new(Scenario::SimpleTagCoop);
    t.record(&StepInfo::default());
    assert!(!t.outcome().success());
    t.record(&StepInfo {
        team_reward: 10.0,
        touching_prey: 1,
        ..StepInfo::default()
    });
    t.record(&StepInfo::default());
    let o = t.outcome();
    assert!(o.success() && o.caught && o.ret == 10.0);
    assert_eq!(o.nav_failure(), None);
}

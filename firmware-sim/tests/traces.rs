//! Multi-step traces whose expected values come from outside the code under test: closed forms
//! derived by hand, and the naive transliteration of the fork (`bench::naive`, written with the
//! Python structure) run side by side on random episodes with contacts.

use firmware_sim::bench::naive::NaiveWorld;
use firmware_sim::world::{Env, EnvConfig, ObsBuf, Scenario, MAX_OBS_DIM, N_AGENTS};
use rand_core::{RngCore, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

#[test]
fn spread_free_flight_matches_the_closed_form() {
    // Agent 0 under a constant action a, 10 away from the others (no contact force is
    // representable at that distance): v_t = 0.75·v_{t−1} + 0.1·5·a, so v_t = 2a(1 − 0.75^t), and
    // p_t = p_{t−1} + 0.1·v_t. Landmarks 1 and 2 sit under the idle agents (occupied); landmark 0
    // at (0, 3) is nearest to agent 0, so R = −3·|p_0 − (0, 3)| − 3.
    let a = [1.0, 0.5];
    let mut env = Env::new(EnvConfig::new(Scenario::SimpleSpread));
    env.set_state(
        &[[0.0, 0.0], [10.0, 0.0], [-10.0, 0.0]],
        &[[0.0; 2]; 3],
        &[[0.0, 3.0], [10.0, 0.0], [-10.0, 0.0]],
    )
    .unwrap();
    let mut p = [0.0f64, 0.0];
    for t in 1..=25 {
        let info = env.step_with_prey_force(&[a, [0.0; 2], [0.0; 2]], [0.0; 2]);
        let decay = 1.0 - 0.75f64.powi(t);
        let v = [2.0 * a[0] * decay, 2.0 * a[1] * decay];
        p = [p[0] + 0.1 * v[0], p[1] + 0.1 * v[1]];
        let got = env.agent_positions()[0];
        let got_v = env.agent_velocities()[0];
        for d in 0..2 {
            assert!((got[d] - p[d]).abs() < 1e-12, "t {t}: p {got:?} vs {p:?}");
            assert!(
                (got_v[d] - v[d]).abs() < 1e-12,
                "t {t}: v {got_v:?} vs {v:?}"
            );
        }
        assert_eq!(env.agent_positions()[1], [10.0, 0.0]);
        let to_landmark = (p[0] * p[0] + (p[1] - 3.0) * (p[1] - 3.0)).sqrt();
        assert!((info.team_reward - (-3.0 * to_landmark - 3.0)).abs() < 1e-12);
        assert_eq!(info.collisions, [1, 1, 1]);
        assert_eq!(info.occupied, 2);
    }
}

#[test]
fn tag_predator_at_the_speed_cap_moves_a_tenth_per_step() {
    // Predator 0 pushed with action (10, 0): v = 0.75·v + 0.1·3·10 ≥ 3 > 1, clamped to (1, 0)
    // every step, so p_t = (0.1·t, 0). The prey with zero force stays put, as do the others.
    let mut env = Env::new(EnvConfig::new(Scenario::SimpleTagCoop));
    env.set_state(
        &[[0.0, 0.0], [0.0, 5.0], [0.0, -5.0], [-5.0, 0.0]],
        &[[0.0; 2]; 4],
        &[[-8.0, -8.0], [8.0, 8.0]],
    )
    .unwrap();
    for t in 1..=25 {
        let info = env.step_with_prey_force(&[[10.0, 0.0], [0.0; 2], [0.0; 2]], [0.0, 0.0]);
        let p = env.agent_positions();
        assert!((p[0][0] - 0.1 * t as f64).abs() < 1e-12 && p[0][1] == 0.0);
        assert_eq!(env.agent_velocities()[0], [1.0, 0.0]);
        assert_eq!(p[3], [-5.0, 0.0]);
        assert_eq!(info.team_reward, 0.0);
        let mut obs: ObsBuf = [f64::NAN; MAX_OBS_DIM];
        env.observe(0, &mut obs);
        // Prey relative position is the last of the three relative positions.
        assert!((obs[12] - (-5.0 - 0.1 * t as f64)).abs() < 1e-12 && obs[13] == 0.0);
        assert_eq!(&obs[14..18], &[0.0; 4]);
    }
}

#[test]
fn random_episodes_match_the_naive_transliteration() {
    for scenario in Scenario::ALL {
        let mut env = Env::new(EnvConfig::new(scenario));
        let mut naive = NaiveWorld::new(scenario);
        let mut draws = Xoshiro256PlusPlus::seed_from_u64(77);
        let mut contacts = 0;
        for episode in 0..100u64 {
            env.reset(&mut Xoshiro256PlusPlus::seed_from_u64(episode));
            naive.reset(&mut Xoshiro256PlusPlus::seed_from_u64(episode));
            for _ in 0..25 {
                let mut actions = [[0.0; 2]; N_AGENTS];
                for a in actions.iter_mut() {
                    for x in a.iter_mut() {
                        *x = ((draws.next_u64() >> 11) as f64 / 9007199254740992.0) * 3.0 - 1.5;
                    }
                }
                let prey_force = [
                    ((draws.next_u64() >> 11) as f64 / 9007199254740992.0) - 0.5,
                    ((draws.next_u64() >> 11) as f64 / 9007199254740992.0) - 0.5,
                ];
                let info = env.step_with_prey_force(&actions, prey_force);
                let (obs, rewards) = naive.step(&actions, prey_force);
                contacts += info.collisions.iter().filter(|&&c| c > 1).count();
                contacts += info.touching_prey as usize;
                let mut mine: [ObsBuf; N_AGENTS] = [[0.0; MAX_OBS_DIM]; N_AGENTS];
                env.observe_all(&mut mine);
                for i in 0..N_AGENTS {
                    assert_eq!(obs[i].len(), scenario.obs_dim());
                    for (k, &want) in obs[i].iter().enumerate() {
                        assert!(
                            (mine[i][k] - want).abs() < 1e-12,
                            "{scenario} ep {episode} obs[{i}][{k}]"
                        );
                    }
                    assert!((info.team_reward - rewards[i]).abs() < 1e-12);
                }
                for (i, e) in naive
                    .entities
                    .iter()
                    .take(env.agent_positions().len())
                    .enumerate()
                {
                    for d in 0..2 {
                        assert!((env.agent_positions()[i][d] - e.p[d]).abs() < 1e-12);
                        assert!((env.agent_velocities()[i][d] - e.v[d]).abs() < 1e-12);
                    }
                }
            }
        }
        // Overlapping agents (spread) or prey touches (tag) must occur for the check to bite.
        assert!(
            contacts > 10,
            "{scenario}: only {contacts} contacts exercised"
        );
    }
}

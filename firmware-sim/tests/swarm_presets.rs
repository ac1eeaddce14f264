//! The presets of the swarm world are today's world bit for bit: `SwarmWorld` built from
//! `ScenarioSpec::simple_spread()` / `simple_tag_coop()` and `Env` are driven from the same seeds
//! with the same random actions, and every observation, reward, info, state and the generator's
//! position afterwards are compared with exact bit equality. The 12 episodes recorded from the
//! authors' particle world (testdata/mpe_traces.json) also run through the preset swarm worlds.

use firmware_sim::world::swarm::{ScenarioSpec, SwarmTracker, SwarmWorld};
use firmware_sim::world::{
    episode_rng, Env, EnvConfig, EpisodeTracker, ObsBuf, PreyPolicy, Scenario, MAX_OBS_DIM,
    N_AGENTS,
};
use rand_core::{RngCore, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde_json::Value;

fn spec_for(cfg: EnvConfig) -> ScenarioSpec {
    let mut spec = match cfg.scenario {
        Scenario::SimpleSpread => ScenarioSpec::simple_spread(),
        Scenario::SimpleTagCoop => ScenarioSpec::simple_tag_coop(),
    };
    spec.prey.policy = cfg.prey;
    spec
}

fn same_bits(a: &[[f64; 2]], b: &[[f64; 2]], what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: lengths");
    for (k, (x, y)) in a.iter().zip(b).enumerate() {
        for d in 0..2 {
            assert_eq!(
                x[d].to_bits(),
                y[d].to_bits(),
                "{what}[{k}][{d}]: {} vs {}",
                x[d],
                y[d]
            );
        }
    }
}

fn same_state(env: &Env, sw: &SwarmWorld, what: &str) {
    same_bits(
        env.agent_positions(),
        sw.agent_positions(),
        &format!("{what} p"),
    );
    same_bits(
        env.agent_velocities(),
        sw.agent_velocities(),
        &format!("{what} v"),
    );
    // Env keeps tag's obstacles in its landmark slot; the swarm world names them.
    let fixtures = match env.scenario() {
        Scenario::SimpleSpread => {
            assert!(sw.obstacle_positions().is_empty());
            sw.landmark_positions()
        }
        Scenario::SimpleTagCoop => {
            assert!(sw.landmark_positions().is_empty());
            sw.obstacle_positions()
        }
    };
    same_bits(
        env.landmark_positions(),
        fixtures,
        &format!("{what} landmarks"),
    );
}

fn same_obs(env: &Env, sw: &SwarmWorld, what: &str) {
    assert_eq!(env.obs_dim(), sw.obs_dim());
    for i in 0..N_AGENTS {
        let mut want: ObsBuf = [f64::NAN; MAX_OBS_DIM];
        let mut got = [f64::NAN; MAX_OBS_DIM];
        env.observe(i, &mut want);
        sw.observe(i, &mut got).unwrap();
        for k in 0..MAX_OBS_DIM {
            assert_eq!(
                want[k].to_bits(),
                got[k].to_bits(),
                "{what} obs[{i}][{k}]: {} vs {}",
                want[k],
                got[k]
            );
        }
    }
    let mut joint = vec![f64::NAN; sw.joint_obs_dim()];
    sw.observe_all(&mut joint).unwrap();
    for i in 0..N_AGENTS {
        let mut want: ObsBuf = [0.0; MAX_OBS_DIM];
        env.observe(i, &mut want);
        let d = sw.obs_dim();
        assert_eq!(
            &joint[i * d..(i + 1) * d],
            &want[..d],
            "{what} joint obs {i}"
        );
    }
}

/// Actions mostly in (−1, 1) as the policy emits them, sometimes far outside (the world does not
/// clip), so that speed caps and hard contacts are exercised too.
fn random_actions(rng: &mut Xoshiro256PlusPlus) -> [[f64; 2]; N_AGENTS] {
    let mut u = || (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0;
    let scale = if u() > 0.8 { 4.0 } else { 1.0 };
    [
        [scale * u(), scale * u()],
        [scale * u(), scale * u()],
        [scale * u(), scale * u()],
    ]
}

/// In every other episode the agents steer (with the random actions as noise) to landmark i
/// (spread) or to the prey (tag), so that goals are reached and the success bookkeeping is
/// compared on both outcomes.
fn steer_to_targets(env: &Env, actions: &mut [[f64; 2]; N_AGENTS]) {
    let p = env.agent_positions();
    let v = env.agent_velocities();
    for i in 0..N_AGENTS {
        let target = match env.scenario() {
            Scenario::SimpleSpread => env.landmark_positions()[i],
            Scenario::SimpleTagCoop => p[N_AGENTS],
        };
        for d in 0..2 {
            let a = 3.0 * (target[d] - p[i][d]) - v[i][d] + 0.2 * actions[i][d];
            actions[i][d] = a.clamp(-1.0, 1.0);
        }
    }
}

#[test]
fn presets_step_like_env_bit_for_bit() {
    let configs = [
        EnvConfig::new(Scenario::SimpleSpread),
        EnvConfig::new(Scenario::SimpleTagCoop),
        EnvConfig {
            scenario: Scenario::SimpleTagCoop,
            prey: PreyPolicy::Flee,
        },
    ];
    for cfg in configs {
        let mut env = Env::new(cfg);
        let mut sw = SwarmWorld::new(spec_for(cfg)).unwrap();
        let mut act_rng = Xoshiro256PlusPlus::seed_from_u64(0x5eed);
        let (mut contacts, mut goals) = (0, 0);
        let episodes = if cfg.prey == PreyPolicy::Flee {
            150
        } else {
            300
        };
        for ep in 0..episodes {
            let what = format!("{cfg:?} ep {ep}");
            let mut rng_env = episode_rng(7, ep);
            let mut rng_sw = episode_rng(7, ep);
            env.reset(&mut rng_env);
            sw.reset(&mut rng_sw);
            same_state(&env, &sw, &format!("{what} reset"));
            same_obs(&env, &sw, &format!("{what} reset"));
            let mut tracker = EpisodeTracker::new(cfg.scenario);
            let mut swarm_tracker = SwarmTracker::default();
            for t in 0..25 {
                let what = format!("{what} step {t}");
                let mut actions = random_actions(&mut act_rng);
                if ep % 2 == 0 {
                    steer_to_targets(&env, &mut actions);
                }
                let want = env.step(&actions, &mut rng_env);
                let got = sw.step(&actions, &mut rng_sw).unwrap();
                assert_eq!(
                    want.team_reward.to_bits(),
                    got.team_reward.to_bits(),
                    "{what} reward {} vs {}",
                    want.team_reward,
                    got.team_reward
                );
                assert_eq!(&want.collisions[..], sw.collisions(), "{what} collisions");
                assert_eq!(want.occupied, got.occupied, "{what} occupied");
                assert_eq!(want.touching_prey, got.touching_prey, "{what} touching");
                same_state(&env, &sw, &what);
                same_obs(&env, &sw, &what);
                tracker.record(&want);
                swarm_tracker.record(&got);
                contacts += want.collisions.iter().filter(|&&c| c > 1).count()
                    + want.touching_prey as usize;
            }
            let outcome = tracker.outcome();
            assert_eq!(outcome.ret.to_bits(), swarm_tracker.ret.to_bits(), "{what}");
            assert_eq!(outcome.success(), swarm_tracker.success(), "{what} success");
            assert_eq!(
                outcome.covered || outcome.caught,
                swarm_tracker.goal,
                "{what}"
            );
            assert_eq!(outcome.collision, swarm_tracker.violation, "{what}");
            goals += usize::from(swarm_tracker.goal);
            // Both consumed exactly the same draws.
            assert_eq!(rng_env.next_u64(), rng_sw.next_u64(), "{what} rng position");
        }
        // The comparison is only meaningful if contacts (and some goals) happened.
        assert!(contacts > 20, "{cfg:?}: only {contacts} contacts");
        assert!(goals > 0, "{cfg:?}: no episode reached its goal");
    }
}

#[test]
fn set_state_then_step_matches_env_with_given_prey_force() {
    let mut act_rng = Xoshiro256PlusPlus::seed_from_u64(11);
    for scenario in Scenario::ALL {
        let cfg = EnvConfig::new(scenario);
        let mut env = Env::new(cfg);
        let mut sw = SwarmWorld::new(spec_for(cfg)).unwrap();
        for ep in 0..50 {
            env.reset(&mut episode_rng(3, ep));
            let (p, v) = (
                env.agent_positions().to_vec(),
                env.agent_velocities().to_vec(),
            );
            let l = env.landmark_positions().to_vec();
            match scenario {
                Scenario::SimpleSpread => sw.set_state(&p, &v, &l, &[]).unwrap(),
                Scenario::SimpleTagCoop => sw.set_state(&p, &v, &[], &l).unwrap(),
            }
            for t in 0..25 {
                let actions = random_actions(&mut act_rng);
                let f = random_actions(&mut act_rng)[0];
                let prey: &[[f64; 2]] = match scenario {
                    Scenario::SimpleSpread => &[],
                    Scenario::SimpleTagCoop => &[f],
                };
                let want = env.step_with_prey_force(&actions, f);
                let got = sw.step_with_prey_forces(&actions, prey).unwrap();
                assert_eq!(want.team_reward.to_bits(), got.team_reward.to_bits());
                same_state(&env, &sw, &format!("{scenario} ep {ep} step {t}"));
            }
        }
    }
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap()
}

fn vec2(v: &Value) -> [f64; 2] {
    [f(&v[0]), f(&v[1])]
}

#[test]
fn reference_traces_through_the_preset_swarm_worlds() {
    const TOL: f64 = 1e-9;
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/testdata/mpe_traces.json"
    ))
    .unwrap();
    let episodes: Value = serde_json::from_str(&text).unwrap();
    let episodes = episodes.as_array().unwrap();
    assert_eq!(episodes.len(), 12);
    for (e, ep) in episodes.iter().enumerate() {
        let (input, expected) = (&ep["input"], &ep["expected"]);
        let scenario: Scenario = input["scenario"].as_str().unwrap().parse().unwrap();
        let mut sw = SwarmWorld::new(spec_for(EnvConfig::new(scenario))).unwrap();
        let agents = input["agents"].as_array().unwrap();
        let p: Vec<_> = agents.iter().map(|a| vec2(&a["p"])).collect();
        let v: Vec<_> = agents.iter().map(|a| vec2(&a["v"])).collect();
        let l: Vec<_> = input["landmarks"]
            .as_array()
            .unwrap()
            .iter()
            .map(vec2)
            .collect();
        match scenario {
            Scenario::SimpleSpread => sw.set_state(&p, &v, &l, &[]).unwrap(),
            Scenario::SimpleTagCoop => sw.set_state(&p, &v, &[], &l).unwrap(),
        }
        let check_obs = |sw: &SwarmWorld, want: &Value, what: &str| {
            let mut obs = vec![f64::NAN; sw.obs_dim()];
            for i in 0..N_AGENTS {
                sw.observe(i, &mut obs).unwrap();
                let w = want[i].as_array().unwrap();
                assert_eq!(w.len(), obs.len(), "{what}");
                for (k, wk) in w.iter().enumerate() {
                    assert!((obs[k] - f(wk)).abs() <= TOL, "{what} obs[{i}][{k}]");
                }
            }
        };
        check_obs(&sw, &expected["initial_obs"], &format!("ep {e} initial"));
        for (t, step) in input["steps"].as_array().unwrap().iter().enumerate() {
            let what = format!("ep {e} step {t}");
            let actions: Vec<[f64; 2]> = step["actions"]
                .as_array()
                .unwrap()
                .iter()
                .map(vec2)
                .collect();
            let prey: Vec<[f64; 2]> = step.get("prey_force").map(vec2).into_iter().collect();
            let info = sw.step_with_prey_forces(&actions, &prey).unwrap();
            let want = &expected["steps"][t];
            for (i, a) in want["agents"].as_array().unwrap().iter().enumerate() {
                let (wp, wv) = (vec2(&a["p"]), vec2(&a["v"]));
                for d in 0..2 {
                    assert!(
                        (sw.agent_positions()[i][d] - wp[d]).abs() <= TOL,
                        "{what} p"
                    );
                    assert!(
                        (sw.agent_velocities()[i][d] - wv[d]).abs() <= TOL,
                        "{what} v"
                    );
                }
            }
            check_obs(&sw, &want["obs"], &what);
            for r in want["rewards"].as_array().unwrap() {
                assert!((info.team_reward - f(r)).abs() <= TOL, "{what} reward");
            }
            if scenario == Scenario::SimpleSpread {
                let c: Vec<u32> = want["collisions"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|c| c.as_u64().unwrap() as u32)
                    .collect();
                assert_eq!(sw.collisions(), &c[..], "{what} collisions");
                assert_eq!(
                    u64::from(info.occupied),
                    want["occupied"].as_u64().unwrap(),
                    "{what} occupied"
                );
            }
        }
    }
}

#[test]
fn preset_observation_sizes_are_the_papers() {
    // SPEC.md §2 and §3: 18 and 16 numbers per agent.
    assert_eq!(
        SwarmWorld::new(ScenarioSpec::simple_spread())
            .unwrap()
            .obs_dim(),
        18
    );
    assert_eq!(
        SwarmWorld::new(ScenarioSpec::simple_tag_coop())
            .unwrap()
            .obs_dim(),
        16
    );
}

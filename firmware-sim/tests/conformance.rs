//! The 12 reference episodes recorded from the paper's MPE fork (testdata/mpe_traces.json, recorded
//! with the authors' particle world), checked to 1e-9 both through the library and
//! through the replay code path.

use firmware_sim::replay;
use firmware_sim::world::{Env, EnvConfig, ObsBuf, Scenario, MAX_OBS_DIM, N_AGENTS};
use serde_json::Value;

const TOL: f64 = 1e-9;

fn episodes() -> Vec<Value> {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/testdata/mpe_traces.json"
    ))
    .unwrap();
    let v: Value = serde_json::from_str(&text).unwrap();
    let list = v.as_array().unwrap().clone();
    assert_eq!(list.len(), 12);
    list
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap()
}

fn vec2(v: &Value) -> [f64; 2] {
    [f(&v[0]), f(&v[1])]
}

fn close(got: f64, want: f64, what: &str) {
    assert!((got - want).abs() <= TOL, "{what}: got {got}, want {want}");
}

fn check_obs(env: &Env, want: &Value, what: &str) {
    let mut obs: [ObsBuf; N_AGENTS] = [[f64::NAN; MAX_OBS_DIM]; N_AGENTS];
    env.observe_all(&mut obs);
    for i in 0..N_AGENTS {
        let w = want[i].as_array().unwrap();
        assert_eq!(w.len(), env.obs_dim());
        for (k, wk) in w.iter().enumerate() {
            close(obs[i][k], f(wk), &format!("{what} obs[{i}][{k}]"));
        }
        assert!(obs[i][env.obs_dim()..].iter().all(|&x| x == 0.0));
    }
}

#[test]
fn all_episodes_through_the_library() {
    for (e, ep) in episodes().iter().enumerate() {
        let input = &ep["input"];
        let expected = &ep["expected"];
        let scenario: Scenario = input["scenario"].as_str().unwrap().parse().unwrap();
        let mut env = Env::new(EnvConfig::new(scenario));
        let agents = input["agents"].as_array().unwrap();
        let p: Vec<_> = agents.iter().map(|a| vec2(&a["p"])).collect();
        let v: Vec<_> = agents.iter().map(|a| vec2(&a["v"])).collect();
        let l: Vec<_> = input["landmarks"]
            .as_array()
            .unwrap()
            .iter()
            .map(vec2)
            .collect();
        env.set_state(&p, &v, &l).unwrap();
        check_obs(&env, &expected["initial_obs"], &format!("ep {e} initial"));

        let steps = input["steps"].as_array().unwrap();
        assert_eq!(steps.len(), 25);
        for (t, step) in steps.iter().enumerate() {
            let what = format!("ep {e} step {t}");
            let mut actions = [[0.0; 2]; N_AGENTS];
            for (i, a) in step["actions"].as_array().unwrap().iter().enumerate() {
                actions[i] = vec2(a);
            }
            let prey_force = step.get("prey_force").map(vec2).unwrap_or([0.0; 2]);
            let info = env.step_with_prey_force(&actions, prey_force);
            let want = &expected["steps"][t];
            for (i, a) in want["agents"].as_array().unwrap().iter().enumerate() {
                let (wp, wv) = (vec2(&a["p"]), vec2(&a["v"]));
                for d in 0..2 {
                    close(
                        env.agent_positions()[i][d],
                        wp[d],
                        &format!("{what} p[{i}]"),
                    );
                    close(
                        env.agent_velocities()[i][d],
                        wv[d],
                        &format!("{what} v[{i}]"),
                    );
                }
            }
            check_obs(&env, &want["obs"], &what);
            for r in want["rewards"].as_array().unwrap() {
                close(info.team_reward, f(r), &format!("{what} reward"));
            }
            if scenario == Scenario::SimpleSpread {
                let c: Vec<u32> = want["collisions"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|c| c.as_u64().unwrap() as u32)
                    .collect();
                assert_eq!(info.collisions.to_vec(), c, "{what} collisions");
                assert_eq!(
                    u64::from(info.occupied),
                    want["occupied"].as_u64().unwrap(),
                    "{what} occupied"
                );
            } else {
                // The reward counts touching predators.
                assert_eq!(info.team_reward, 10.0 * f64::from(info.touching_prey));
            }
        }
    }
}

/// Same keys and array lengths everywhere, numbers within TOL (integers exactly).
fn assert_json_close(got: &Value, want: &Value, path: &str) {
    match (got, want) {
        (Value::Object(g), Value::Object(w)) => {
            let gk: Vec<_> = g.keys().collect();
            let wk: Vec<_> = w.keys().collect();
            assert_eq!(gk, wk, "{path}: keys differ");
            for k in w.keys() {
                assert_json_close(&g[k], &w[k], &format!("{path}.{k}"));
            }
        }
        (Value::Array(g), Value::Array(w)) => {
            assert_eq!(g.len(), w.len(), "{path}: lengths differ");
            for (i, (gi, wi)) in g.iter().zip(w).enumerate() {
                assert_json_close(gi, wi, &format!("{path}[{i}]"));
            }
        }
        (Value::Number(g), Value::Number(w)) => {
            if w.is_u64() {
                assert_eq!(g.as_u64(), w.as_u64(), "{path}: integer differs");
            } else {
                close(g.as_f64().unwrap(), w.as_f64().unwrap(), path);
            }
        }
        _ => panic!("{path}: got {got}, want {want}"),
    }
}

#[test]
fn all_episodes_through_the_replay_code_path() {
    for (e, ep) in episodes().iter().enumerate() {
        let text = serde_json::to_string(&ep["input"]).unwrap();
        let out = replay::replay_str(&text).unwrap();
        let got = serde_json::to_value(&out).unwrap();
        assert_json_close(&got, &ep["expected"], &format!("episode {e}"));
    }
}

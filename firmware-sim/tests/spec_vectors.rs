//! SPEC.md §12 test vectors T1, T2 and T5, reproduced to 1e-9.

use firmware_sim::world::physics::contact_force;
use firmware_sim::world::{Env, EnvConfig, ObsBuf, Scenario, Vec2};

const TOL: f64 = 1e-9;

fn assert_close(got: f64, want: f64, what: &str) {
    assert!(
        (got - want).abs() <= TOL,
        "{what}: got {got:.12}, want {want:.12}"
    );
}

fn assert_vec(got: Vec2, want: Vec2, what: &str) {
    assert_close(got[0], want[0], &format!("{what}.x"));
    assert_close(got[1], want[1], &format!("{what}.y"));
}

#[test]
fn t1_spread_one_step() {
    let mut env = Env::new(EnvConfig::new(Scenario::SimpleSpread));
    env.set_state(
        &[[0.0, 0.0], [0.25, 0.0], [-0.5, 0.5]],
        &[[0.1, -0.2], [0.0, 0.0], [0.3, 0.3]],
        &[[0.05, 0.0], [0.5, -0.5], [-0.45, 0.55]],
    )
    .unwrap();

    let mut obs: ObsBuf = [f64::NAN; 18];
    env.observe(0, &mut obs);
    let want = [
        0.1, -0.2, 0.0, 0.0, 0.05, 0.0, 0.5, -0.5, -0.45, 0.55, 0.25, 0.0, -0.5, 0.5, 0.0, 0.0,
        0.0, 0.0,
    ];
    for (k, (&g, &w)) in obs.iter().zip(want.iter()).enumerate() {
        assert_close(g, w, &format!("obs0[{k}]"));
    }

    let info = env.step_with_prey_force(&[[1.0, 0.0], [-0.5, 0.5], [0.0, -1.0]], [0.0, 0.0]);
    let p = env.agent_positions();
    let v = env.agent_velocities();
    assert_vec(p[0], [0.0075, -0.015], "p0");
    assert_vec(v[0], [0.075, -0.15], "v0");
    assert_vec(p[1], [0.275, 0.025], "p1");
    assert_vec(v[1], [0.25, 0.25], "v1");
    assert_vec(p[2], [-0.4775, 0.4725], "p2");
    assert_vec(v[2], [0.225, -0.275], "v2");
    assert_close(info.team_reward, -7.0954603847, "team reward");
    assert_eq!(info.collisions, [2, 2, 1]);
    assert_eq!(info.occupied, 2);
}

#[test]
fn t2_tag_one_step_with_fixed_prey_force() {
    let mut env = Env::new(EnvConfig::new(Scenario::SimpleTagCoop));
    env.set_state(
        &[[0.0, 0.0], [0.3, 0.0], [0.6, 0.6], [0.2, 0.0]],
        &[[0.5, 0.0], [-0.4, 0.0], [0.0, 0.0], [0.0, 0.0]],
        &[[0.7, 0.75], [-0.5, -0.5]],
    )
    .unwrap();

    let mut obs: ObsBuf = [f64::NAN; 18];
    env.observe(0, &mut obs);
    let want = [
        0.5, 0.0, 0.0, 0.0, 0.7, 0.75, -0.5, -0.5, 0.3, 0.0, 0.6, 0.6, 0.2, 0.0, 0.0, 0.0, 0.0, 0.0,
    ];
    for (k, (&g, &w)) in obs.iter().zip(want.iter()).enumerate() {
        assert_close(g, w, &format!("obs0[{k}]"));
    }

    let info = env.step_with_prey_force(&[[1.0, 0.0], [-1.0, 0.0], [0.5, 0.5]], [0.3, -0.4]);
    let p = env.agent_positions();
    let v = env.agent_velocities();
    assert_vec(p[0], [0.0675, 0.0], "predator 0 p");
    assert_vec(v[0], [0.675, 0.0], "predator 0 v");
    assert_vec(p[1], [0.265, 0.0], "predator 1 p");
    assert_vec(v[1], [-0.35, 0.0], "predator 1 v");
    assert_vec(p[2], [0.562457446, 0.5361861691], "predator 2 p");
    assert_vec(v[2], [-0.3754255396, -0.6381383094], "predator 2 v");
    assert_vec(p[3], [0.178, -0.004], "prey p");
    assert_vec(v[3], [-0.22, -0.04], "prey v");
    assert_eq!(info.team_reward, 20.0);
    assert_eq!(info.touching_prey, 2);
}

#[test]
fn t5_contact_penetration() {
    // Two entities on the x axis with radii summing to 0.3, at centre distance 0.3 + gap; the
    // force magnitude must match the spec's table (spec values are given to 5–8 digits).
    for (gap, want, tol) in [
        (-0.01, 1.0000045, 1e-7),
        (0.0, 0.0693147, 1e-7),
        (0.001, 0.0313262, 1e-7),
        (0.005, 6.7153e-4, 1e-8),
    ] {
        let f = contact_force([0.3 + gap, 0.0], [0.0, 0.0], 0.3);
        assert!(
            (f[0] - want).abs() <= tol,
            "gap {gap}: force {}, want {want}",
            f[0]
        );
        assert_eq!(f[1], 0.0);
    }
    // Exact closed forms (independent of the spec's rounding): at d = d_min the force is
    // 100·k·ln 2; deep inside it tends to 100·overlap.
    let at_contact = contact_force([0.3, 0.0], [0.0, 0.0], 0.3)[0];
    assert!((at_contact - 0.1 * std::f64::consts::LN_2).abs() <= 1e-12);
    let deep = contact_force([0.1, 0.0], [0.0, 0.0], 0.3)[0];
    assert!((deep - 20.0).abs() <= 1e-12, "deep overlap force {deep}");
}

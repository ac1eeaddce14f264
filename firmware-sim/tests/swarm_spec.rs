//! `ScenarioSpec` as configuration: the TOML example of the module docs, the family defaults, round
//! trips, refusal of unknown keys, and `validate`'s typed errors naming the bad field; and the
//! swarm world's typed errors for bad calls.

use firmware_sim::world::swarm::{
    ObservationMode, ScenarioSpec, SpecError, SwarmError, SwarmWorld, TaskFamily, MAX_ENTITIES,
};
use firmware_sim::world::PreyPolicy;
use rand_core::SeedableRng;

/// The first TOML block of a file, with the given line prefix (`//! ` in Rust docs) removed: the
/// examples the docs show are the ones tested.
fn toml_block(path: &str, prefix: &str) -> String {
    let text = std::fs::read_to_string(format!("{}/{path}", env!("CARGO_MANIFEST_DIR"))).unwrap();
    let fence = format!("{prefix}```");
    let lines: Vec<&str> = text.lines().collect();
    let start = lines
        .iter()
        .position(|l| l.trim_end() == format!("{fence}toml"))
        .unwrap_or_else(|| panic!("{path}: no toml block"));
    let end = start
        + 1
        + lines[start + 1..]
            .iter()
            .position(|l| l.trim_end() == fence)
            .unwrap();
    lines[start + 1..end]
        .iter()
        .map(|l| {
            l.strip_prefix(prefix.trim_end())
                .unwrap()
                .trim_start_matches(' ')
        })
        .map(|l| format!("{l}\n"))
        .collect()
}

fn doc_example() -> String {
    toml_block("src/world/swarm/mod.rs", "//! ")
}

#[test]
fn the_documented_example_parses_and_builds_a_22_number_observation() {
    let spec: ScenarioSpec = toml::from_str(&doc_example()).unwrap();
    assert_eq!(spec.task, TaskFamily::Navigation);
    assert_eq!(spec.robots.count, 6);
    assert_eq!(spec.robots.max_speed, 1.5);
    assert_eq!(spec.landmarks.count, 6);
    assert_eq!(spec.reward.collision_penalty, 2.0);
    assert_eq!(spec.episode_len, 40);
    // Left out: the navigation preset's values.
    assert_eq!(spec.landmarks.size, 0.05);
    assert_eq!(spec.prey.count, 0);
    assert_eq!(spec.obstacles.count, 0);
    assert_eq!(
        spec.observation,
        ObservationMode::KNearest {
            robots: 3,
            landmarks: 3,
            obstacles: 0
        }
    );
    let world = SwarmWorld::new(spec).unwrap();
    assert_eq!(world.obs_dim(), 22);
    assert_eq!(world.joint_obs_dim(), 6 * 22);
    assert_eq!(world.episode_len(), 40);
    // The docs say: 22 numbers for any robots.count.
    let twelve = doc_example().replace("count = 6        # N", "count = 12");
    let spec12: ScenarioSpec = toml::from_str(&twelve).unwrap();
    assert_eq!(spec12.robots.count, 12);
    assert_eq!(SwarmWorld::new(spec12).unwrap().obs_dim(), 22);
}

#[test]
fn the_world_md_example_is_six_robots_with_a_fixed_size_observation() {
    let spec: ScenarioSpec = toml::from_str(&toml_block("WORLD.md", "")).unwrap();
    assert_eq!((spec.robots.count, spec.landmarks.count), (6, 6));
    // 4 + 3·3 + 3·3 numbers.
    assert_eq!(SwarmWorld::new(spec).unwrap().obs_dim(), 22);
}

#[test]
fn a_family_name_alone_is_its_preset() {
    let nav: ScenarioSpec = toml::from_str(r#"task = "navigation""#).unwrap();
    assert_eq!(nav, ScenarioSpec::simple_spread());
    let pursuit: ScenarioSpec = toml::from_str(r#"task = "pursuit""#).unwrap();
    assert_eq!(pursuit, ScenarioSpec::simple_tag_coop());
    // The paper's numbers (SPEC.md §2, §3), stated independently of the preset code.
    assert_eq!(
        (nav.robots.count, nav.robots.size, nav.robots.accel),
        (3, 0.15, 5.0)
    );
    assert!(nav.robots.max_speed.is_infinite());
    assert_eq!((nav.landmarks.count, nav.success.occupied_dist), (3, 0.1));
    assert_eq!(nav.collision_dist(), 0.3);
    assert_eq!(
        (
            pursuit.robots.size,
            pursuit.robots.accel,
            pursuit.robots.max_speed
        ),
        (0.075, 3.0, 1.0)
    );
    assert_eq!(
        (
            pursuit.prey.count,
            pursuit.prey.size,
            pursuit.prey.max_speed
        ),
        (1, 0.05, 1.3)
    );
    assert_eq!(
        (
            pursuit.obstacles.count,
            pursuit.obstacles.size,
            pursuit.obstacles.arena
        ),
        (2, 0.2, 0.9)
    );
    assert_eq!(pursuit.reward.catch_reward, 10.0);
    assert_eq!(pursuit.prey.policy, PreyPolicy::RandomForce);
}

#[test]
fn pursuit_overrides_and_toml_round_trip() {
    let text = r#"
task = "pursuit"
[robots]
count = 5
max_speed = inf
[prey]
count = 2
policy = "flee"
[obstacles]
count = 4
[success]
catch_dist = 0.2
[observation]
mode = "k_nearest"
robots = 2
landmarks = 0
obstacles = 2
"#;
    let spec: ScenarioSpec = toml::from_str(text).unwrap();
    assert_eq!(spec.robots.count, 5);
    assert!(spec.robots.max_speed.is_infinite());
    assert_eq!(spec.robots.accel, 3.0, "pursuit default kept");
    assert_eq!(spec.prey.policy, PreyPolicy::Flee);
    assert_eq!(spec.catch_dist(), 0.2);
    // Integers are fine where a number is meant.
    let wide: ScenarioSpec = toml::from_str("task = \"pursuit\"\n[robots]\narena = 2").unwrap();
    assert_eq!(wide.robots.arena, 2.0);
    let back: ScenarioSpec = toml::from_str(&toml::to_string(&spec).unwrap()).unwrap();
    assert_eq!(back, spec);
    for preset in [
        ScenarioSpec::simple_spread(),
        ScenarioSpec::simple_tag_coop(),
    ] {
        let back: ScenarioSpec = toml::from_str(&toml::to_string(&preset).unwrap()).unwrap();
        assert_eq!(back, preset);
        let json: ScenarioSpec =
            serde_json::from_str(&serde_json::to_string(&preset).unwrap()).unwrap();
        assert_eq!(json, preset);
    }
}

#[test]
fn unknown_keys_are_refused_with_their_name() {
    for (text, key) in [
        ("task = \"navigation\"\nrobot_count = 6", "robot_count"),
        ("task = \"navigation\"\n[robots]\ncuont = 6", "cuont"),
        (
            "task = \"navigation\"\n[observation]\nmode = \"k_nearest\"\nrobots = 1\nlandmarks = 1\nk = 2",
            "k",
        ),
    ] {
        let err = toml::from_str::<ScenarioSpec>(text).unwrap_err().to_string();
        assert!(err.contains(key), "{err}");
    }
    let err = toml::from_str::<ScenarioSpec>("episode_len = 3")
        .unwrap_err()
        .to_string();
    assert!(err.contains("task"), "{err}");
}

#[test]
fn validate_names_the_bad_field() {
    let nav = ScenarioSpec::simple_spread;
    let mut cases: Vec<(ScenarioSpec, SpecError)> = Vec::new();
    let mut s = nav();
    s.robots.count = 0;
    cases.push((
        s,
        SpecError::Zero {
            field: "robots.count",
            why: "a swarm needs a learning robot",
        },
    ));
    let mut s = nav();
    s.landmarks.count = MAX_ENTITIES + 1;
    cases.push((
        s,
        SpecError::TooLarge {
            field: "landmarks.count",
            value: MAX_ENTITIES + 1,
            limit: MAX_ENTITIES,
        },
    ));
    let mut s = nav();
    s.robots.size = -0.1;
    cases.push((
        s,
        SpecError::NotPositive {
            field: "robots.size",
            value: -0.1,
        },
    ));
    let mut s = nav();
    s.reward.collision_penalty = f64::INFINITY;
    cases.push((
        s,
        SpecError::NotFinite {
            field: "reward.collision_penalty",
            value: f64::INFINITY,
        },
    ));
    let mut s = nav();
    s.episode_len = 0;
    cases.push((
        s,
        SpecError::Zero {
            field: "episode_len",
            why: "an episode has at least one step",
        },
    ));
    let mut s = ScenarioSpec::simple_tag_coop();
    s.prey.count = 0;
    cases.push((
        s,
        SpecError::Zero {
            field: "prey.count",
            why: "pursuit needs a prey",
        },
    ));
    let mut s = ScenarioSpec::simple_tag_coop();
    s.prey.max_speed = 0.0;
    cases.push((
        s,
        SpecError::NotPositive {
            field: "prey.max_speed",
            value: 0.0,
        },
    ));
    for (spec, want) in cases {
        assert_eq!(spec.validate(), Err(want.clone()));
        assert_eq!(SwarmWorld::new(spec).unwrap_err(), SwarmError::Spec(want));
    }
    // NaN never equals itself: match the variant.
    let mut s = nav();
    s.obstacles.arena = f64::NAN;
    assert!(matches!(
        s.validate(),
        Err(SpecError::NotFinite {
            field: "obstacles.arena",
            ..
        })
    ));
    // The same checks guard a file: NaN from TOML is refused at parse time, naming the key.
    let err = toml::from_str::<ScenarioSpec>("task = \"navigation\"\n[robots]\nsize = nan")
        .unwrap_err()
        .to_string();
    assert!(err.contains("robots.size"), "{err}");
    // More k-nearest slots than entities is fine (padding); a speed limit of inf is "none".
    let mut s = nav();
    s.observation = ObservationMode::KNearest {
        robots: 100,
        landmarks: 100,
        obstacles: 100,
    };
    s.robots.max_speed = f64::INFINITY;
    assert_eq!(s.validate(), Ok(()));
}

#[test]
fn bad_calls_are_typed_errors() {
    let mut s = ScenarioSpec::simple_spread();
    s.robots.count = 6;
    s.landmarks.count = 6;
    let mut w = SwarmWorld::new(s).unwrap();
    assert_eq!(
        w.step(
            &[[0.0; 2]; 5],
            &mut rand_xoshiro::Xoshiro256PlusPlus::from_seed([1; 32])
        ),
        Err(SwarmError::WrongCount {
            field: "actions",
            expected: 6,
            got: 5
        })
    );
    assert_eq!(
        w.step_with_prey_forces(&[[0.0; 2]; 6], &[[0.0; 2]]),
        Err(SwarmError::WrongCount {
            field: "prey_forces",
            expected: 0,
            got: 1
        })
    );
    let mut obs = vec![0.0; w.obs_dim() - 1];
    assert_eq!(
        w.observe(0, &mut obs),
        Err(SwarmError::BufferTooShort {
            needed: w.obs_dim(),
            got: w.obs_dim() - 1
        })
    );
    obs.push(0.0);
    assert_eq!(
        w.observe(6, &mut obs),
        Err(SwarmError::AgentOutOfRange {
            agent: 6,
            robots: 6
        })
    );
    let before = w.state().clone();
    let mut p = vec![[0.0; 2]; 6];
    p[4] = [f64::NAN, 0.0];
    assert!(matches!(
        w.set_state(&p, &[[0.0; 2]; 6], &[[0.0; 2]; 6], &[]),
        Err(SwarmError::NotFinite {
            field: "positions",
            index: 4,
            ..
        })
    ));
    assert_eq!(
        w.set_state(&[[0.0; 2]; 6], &[[0.0; 2]; 6], &[[0.0; 2]; 5], &[]),
        Err(SwarmError::WrongCount {
            field: "landmarks",
            expected: 6,
            got: 5
        })
    );
    assert_eq!(w.state(), &before, "a refused call changes nothing");
}

/// A minimal user task with neither landmarks nor prey: rendezvous, reward `−Σ_i |p_i − c|`
/// with `c` the robots' centroid, goal when every robot is within 0.2 of it.
struct Rendezvous;

impl firmware_sim::world::swarm::Task for Rendezvous {
    fn name(&self) -> &str {
        "rendezvous"
    }
    fn reset(
        &mut self,
        state: &mut firmware_sim::world::swarm::SwarmState,
        rng: &mut dyn rand_core::RngCore,
    ) {
        for p in state.positions_mut() {
            *p = [rng.next_u32() as f64 / 4e9, rng.next_u32() as f64 / 4e9];
        }
    }
    fn evaluate(
        &mut self,
        state: &firmware_sim::world::swarm::SwarmState,
        _: &mut [u32],
    ) -> firmware_sim::world::swarm::SwarmInfo {
        let r = state.robots();
        let c = [
            r.iter().map(|p| p[0]).sum::<f64>() / r.len() as f64,
            r.iter().map(|p| p[1]).sum::<f64>() / r.len() as f64,
        ];
        let d: Vec<f64> = r.iter().map(|p| (p[0] - c[0]).hypot(p[1] - c[1])).collect();
        firmware_sim::world::swarm::SwarmInfo {
            team_reward: -d.iter().sum::<f64>(),
            goal: d.iter().all(|&x| x < 0.2),
            ..Default::default()
        }
    }
}

#[test]
fn a_world_for_a_users_task_needs_no_landmark() {
    let text = "task = \"navigation\"\n[robots]\ncount = 2\n[landmarks]\ncount = 0";
    let spec: ScenarioSpec = toml::from_str(text).unwrap();
    let missing = SpecError::Zero {
        field: "landmarks.count",
        why: "navigation needs a landmark to cover",
    };
    assert_eq!(spec.validate(), Err(missing.clone()));
    assert_eq!(
        SwarmWorld::new(spec).unwrap_err(),
        SwarmError::Spec(missing)
    );
    let mut w = SwarmWorld::with_task(spec, Box::new(Rendezvous)).unwrap();
    assert_eq!(w.task_name(), "rendezvous");
    // Robots at (0, 0) and (2, 0), beyond any contact force, no action: the centroid is (1, 0)
    // and each is 1 from it, so R = −2 and no goal.
    w.set_state(&[[0.0, 0.0], [2.0, 0.0]], &[[0.0; 2]; 2], &[], &[])
        .unwrap();
    let info = w
        .step(
            &[[0.0; 2]; 2],
            &mut rand_xoshiro::Xoshiro256PlusPlus::from_seed([2; 32]),
        )
        .unwrap();
    assert_eq!(info.team_reward, -2.0);
    assert!(!info.goal);
    // Full layout without landmarks: [v, p, p_other − p]. The silent channels belong to the
    // built-in navigation task; this task adds no extras.
    assert_eq!(w.obs_dim(), 6);
}

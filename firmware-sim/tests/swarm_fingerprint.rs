//! `ScenarioSpec::fingerprint` against an encoding written here from WORLD.md ("Scenario
//! fingerprint"), not by calling the crate's: the presets' values are the constants policy-core
//! implies for version-1 blobs, every single field changes it, and equal worlds (a spec read back
//! from TOML or JSON, an `auto` distance written out) hash equal.

use firmware_sim::world::swarm::{ObservationMode, ScenarioSpec, TaskFamily};
use firmware_sim::world::PreyPolicy;
use policy_core::blob::{SIMPLE_SPREAD_FINGERPRINT, SIMPLE_TAG_COOP_FINGERPRINT};

/// WORLD.md's canonical encoding, field by field.
fn encode(s: &ScenarioSpec) -> Vec<u8> {
    let mut b = b"mambpo-scenario-spec/1".to_vec();
    let u = |b: &mut Vec<u8>, v: usize| b.extend((v as u64).to_le_bytes());
    let f = |b: &mut Vec<u8>, v: f64| b.extend(v.to_bits().to_le_bytes());
    b.push(match s.task {
        TaskFamily::Navigation => 0,
        TaskFamily::Pursuit => 1,
    });
    u(&mut b, s.episode_len);
    u(&mut b, s.robots.count);
    f(&mut b, s.robots.size);
    f(&mut b, s.robots.accel);
    f(&mut b, s.robots.max_speed);
    f(&mut b, s.robots.arena);
    u(&mut b, s.prey.count);
    f(&mut b, s.prey.size);
    f(&mut b, s.prey.accel);
    f(&mut b, s.prey.max_speed);
    f(&mut b, s.prey.arena);
    b.push(match s.prey.policy {
        PreyPolicy::RandomForce => 0,
        PreyPolicy::Flee => 1,
    });
    u(&mut b, s.landmarks.count);
    f(&mut b, s.landmarks.size);
    f(&mut b, s.landmarks.arena);
    u(&mut b, s.obstacles.count);
    f(&mut b, s.obstacles.size);
    f(&mut b, s.obstacles.arena);
    f(&mut b, s.reward.distance_weight);
    f(&mut b, s.reward.collision_penalty);
    f(&mut b, s.reward.catch_reward);
    f(&mut b, s.success.occupied_dist);
    // `auto` distances are the sums of the radii (WORLD.md).
    f(
        &mut b,
        s.success.catch_dist.unwrap_or(s.robots.size + s.prey.size),
    );
    f(
        &mut b,
        s.success
            .collision_dist
            .unwrap_or(s.robots.size + s.robots.size),
    );
    match s.observation {
        ObservationMode::Full => b.push(0),
        ObservationMode::KNearest {
            robots,
            landmarks,
            obstacles,
        } => {
            b.push(1);
            u(&mut b, robots);
            u(&mut b, landmarks);
            u(&mut b, obstacles);
        }
    }
    b
}

/// FNV-1a 64 as published (offset basis and prime), bit by bit in a plain loop.
fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 14_695_981_039_346_656_037;
    for &byte in bytes {
        h ^= u64::from(byte);
        h = h.wrapping_mul(1_099_511_628_211);
    }
    h
}

#[test]
fn fnv1a_matches_its_published_test_vectors() {
    assert_eq!(fnv1a(b""), 0xcbf2_9ce4_8422_2325);
    assert_eq!(fnv1a(b"a"), 0xaf63_dc4c_8601_ec8c);
    assert_eq!(fnv1a(b"foobar"), 0x8594_4171_f739_67e8);
}

fn six_robot_spec() -> ScenarioSpec {
    let mut s = ScenarioSpec::simple_spread();
    s.robots.count = 6;
    s.landmarks.count = 6;
    s.observation = ObservationMode::KNearest {
        robots: 3,
        landmarks: 3,
        obstacles: 0,
    };
    s
}

#[test]
fn the_fingerprint_is_fnv1a_of_the_documented_encoding() {
    let mut flee = ScenarioSpec::simple_tag_coop();
    flee.prey.policy = PreyPolicy::Flee;
    for spec in [
        ScenarioSpec::simple_spread(),
        ScenarioSpec::simple_tag_coop(),
        flee,
        six_robot_spec(),
    ] {
        assert_eq!(spec.canonical_bytes(), encode(&spec));
        assert_eq!(spec.fingerprint(), fnv1a(&encode(&spec)));
    }
    // What every version-1 blob implies (policy-core's constants).
    assert_eq!(
        ScenarioSpec::simple_spread().fingerprint(),
        SIMPLE_SPREAD_FINGERPRINT
    );
    assert_eq!(
        ScenarioSpec::simple_tag_coop().fingerprint(),
        SIMPLE_TAG_COOP_FINGERPRINT
    );
}

#[test]
fn changing_any_one_field_changes_the_fingerprint() {
    let base = six_robot_spec();
    type Edit = fn(&mut ScenarioSpec);
    let edits: Vec<(&str, Edit)> = vec![
        ("task", |s| s.task = TaskFamily::Pursuit),
        ("episode_len", |s| s.episode_len += 1),
        ("robots.count", |s| s.robots.count += 1),
        ("robots.size", |s| s.robots.size *= 1.5),
        ("robots.accel", |s| s.robots.accel += 0.5),
        ("robots.max_speed", |s| s.robots.max_speed = 2.0),
        ("robots.arena", |s| s.robots.arena = 1.5),
        ("prey.count", |s| s.prey.count = 1),
        ("prey.size", |s| s.prey.size = 0.07),
        ("prey.accel", |s| s.prey.accel = 2.0),
        ("prey.max_speed", |s| s.prey.max_speed = 1.0),
        ("prey.arena", |s| s.prey.arena = 0.5),
        ("prey.policy", |s| s.prey.policy = PreyPolicy::Flee),
        ("landmarks.count", |s| s.landmarks.count = 5),
        ("landmarks.size", |s| s.landmarks.size = 0.06),
        ("landmarks.arena", |s| s.landmarks.arena = 2.0),
        ("obstacles.count", |s| s.obstacles.count = 1),
        ("obstacles.size", |s| s.obstacles.size = 0.3),
        ("obstacles.arena", |s| s.obstacles.arena = 0.8),
        ("reward.distance_weight", |s| s.reward.distance_weight = 2.0),
        ("reward.collision_penalty", |s| {
            s.reward.collision_penalty = 2.0
        }),
        ("reward.catch_reward", |s| s.reward.catch_reward = 5.0),
        ("success.occupied_dist", |s| s.success.occupied_dist = 0.2),
        ("success.catch_dist", |s| s.success.catch_dist = Some(0.5)),
        ("success.collision_dist", |s| {
            s.success.collision_dist = Some(0.5)
        }),
        ("observation.mode", |s| {
            s.observation = ObservationMode::Full
        }),
        ("observation.robots", |s| {
            s.observation = ObservationMode::KNearest {
                robots: 2,
                landmarks: 3,
                obstacles: 0,
            }
        }),
        ("observation.landmarks", |s| {
            s.observation = ObservationMode::KNearest {
                robots: 3,
                landmarks: 2,
                obstacles: 0,
            }
        }),
        ("observation.obstacles", |s| {
            s.observation = ObservationMode::KNearest {
                robots: 3,
                landmarks: 3,
                obstacles: 1,
            }
        }),
    ];
    let mut seen = std::collections::HashSet::new();
    seen.insert(base.fingerprint());
    for (field, edit) in edits {
        let mut s = base;
        edit(&mut s);
        assert_ne!(s, base, "{field}: the edit must change the spec");
        assert!(
            seen.insert(s.fingerprint()),
            "{field}: fingerprint unchanged or shared"
        );
        assert_eq!(s.fingerprint(), fnv1a(&encode(&s)), "{field}");
    }
}

#[test]
fn equal_worlds_hash_equal() {
    // `auto` written out as the value it stands for is the same world.
    let mut explicit = ScenarioSpec::simple_spread();
    explicit.success.collision_dist = Some(0.15 + 0.15);
    assert_eq!(
        explicit.fingerprint(),
        ScenarioSpec::simple_spread().fingerprint()
    );
    // A spec read back from TOML (the module docs' example) and from JSON keeps its hash.
    let toml_text = r#"
task = "navigation"
[robots]
count = 6
[landmarks]
count = 6
[observation]
mode = "k_nearest"
robots = 3
landmarks = 3
"#;
    let from_toml: ScenarioSpec = toml::from_str(toml_text).unwrap();
    assert_eq!(from_toml.fingerprint(), six_robot_spec().fingerprint());
    let json = serde_json::to_string(&six_robot_spec()).unwrap();
    let back: ScenarioSpec = serde_json::from_str(&json).unwrap();
    assert_eq!(back.fingerprint(), six_robot_spec().fingerprint());
}

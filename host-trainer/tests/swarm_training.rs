//! Training a configured swarm: the scenario as a `[scenario]` table, `--scenario FILE` and
//! `--set scenario.KEY=V`; N robots through MASAC, MAMBPO, checkpoints, resume and evaluation;
//! the presets untouched.

mod common;
use common::{assert_resume_equals_straight_run, metrics_without_times, scratch};

use firmware_sim::world::swarm::{ObservationMode, ScenarioSpec, SwarmWorld};
use host_trainer::config::{PreyPolicyName, ScenarioName, TrainConfig};
use host_trainer::run::checkpoint::{load_policy, save_policy};
use std::path::Path;
use std::process::{Command, Output};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_host-trainer"))
}

fn ok(o: Output) -> String {
    assert!(
        o.status.success(),
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// Six robots, four landmarks, each robot seeing its two nearest neighbours and two nearest
/// landmarks: observations of 4 + 2·3 + 2·3 = 16 values.
const SIX: &str = r#"
task = "navigation"
[robots]
count = 6
size = 0.1
arena = 1.5
[landmarks]
count = 4
arena = 1.5
[observation]
mode = "k_nearest"
robots = 2
landmarks = 2
"#;

/// Small networks and an early start of learning, so a run of a few episodes trains.
const SMALL: [&str; 7] = [
    "--seed=7",
    "--set=warmup_calls=60",
    "--set=batch_size=32",
    "--set=real_rows=3",
    "--set=actor_hidden=16",
    "--set=critic_hidden=16",
    "--set=threads=1",
];

fn six_file(dir: &Path) -> std::path::PathBuf {
    let path = dir.join("six.toml");
    std::fs::write(&path, SIX).unwrap();
    path
}

fn config_of(run: &Path) -> TrainConfig {
    TrainConfig::from_file(&run.join("config.toml")).unwrap()
}

/// The presets keep the checkpoint encoding they had before swarms existed: the scenario is the
/// configuration's first field and a unit variant, postcard's varint variant index 0 or 1; a
/// swarm survives both the TOML and the binary form.
#[test]
fn presets_keep_their_encoding_and_a_swarm_round_trips() {
    for (scenario, byte) in [
        (ScenarioName::SimpleSpread, 0u8),
        (ScenarioName::SimpleTagCoop, 1u8),
    ] {
        let cfg = TrainConfig {
            scenario,
            ..TrainConfig::default()
        };
        let bytes = postcard::to_allocvec(&cfg).unwrap();
        let algo_default = postcard::to_allocvec(&TrainConfig::default()).unwrap();
        assert_eq!(bytes[0], byte, "{scenario:?}");
        assert_eq!(bytes.len(), algo_default.len(), "{scenario:?}: one byte");
        assert!(cfg
            .to_toml()
            .starts_with(&format!("scenario = \"{}\"\n", scenario.as_str())));
    }
    let spec: ScenarioSpec = toml::from_str(SIX).unwrap();
    let cfg = TrainConfig {
        scenario: ScenarioName::Swarm(spec),
        ..TrainConfig::default()
    };
    cfg.validate().unwrap();
    let bytes = postcard::to_allocvec(&cfg).unwrap();
    assert_eq!(bytes[0], 2, "a swarm is variant 2");
    assert_eq!(postcard::from_bytes::<TrainConfig>(&bytes).unwrap(), cfg);
    let text = cfg.to_toml();
    let back = TrainConfig::default()
        .with_fields(toml::from_str(&text).unwrap())
        .unwrap();
    assert_eq!(back, cfg, "{text}");
    assert_eq!((cfg.n_agents(), cfg.episode_len()), (6, 25));
}

/// `--set scenario.KEY=V` on a preset trains the world the preset describes with that one key
/// changed; a second dotted key keeps the first.
#[test]
fn dotted_set_turns_a_preset_into_its_swarm_with_one_key_changed() {
    let dir = scratch("swarm-dotted");
    let run = dir.join("five");
    ok(bin()
        .args(["train", "--scenario", "simple_tag_coop", "--episodes", "1"])
        .args(["--set", "scenario.robots.count=5"])
        .args(["--set", "scenario.prey.max_speed=2.0"])
        .arg("--out")
        .arg(&run)
        .output()
        .unwrap());
    let mut want = ScenarioSpec::simple_tag_coop();
    want.robots.count = 5;
    want.prey.max_speed = 2.0;
    assert_eq!(config_of(&run).scenario, ScenarioName::Swarm(want));
    let line: serde_json::Value = serde_json::from_str(
        std::fs::read_to_string(run.join("metrics.jsonl"))
            .unwrap()
            .lines()
            .next()
            .unwrap(),
    )
    .unwrap();
    assert!(line.get("charts/alpha_4").is_some() && line.get("charts/alpha_5").is_none());
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Bad descriptions are refused before anything runs, naming the problem, with exit code 2.
#[test]
fn bad_swarm_descriptions_are_refused_by_name() {
    let dir = scratch("swarm-bad");
    let six = six_file(&dir);
    let missing = dir.join("missing.toml");
    let cases: Vec<(Vec<String>, &str)> = vec![
        (
            vec!["--scenario".into(), missing.display().to_string()],
            "missing.toml",
        ),
        (
            vec!["--set".into(), "scenario.robots.count=0".into()],
            "robots.count",
        ),
        (
            vec!["--set".into(), "scenario.robotz.count=2".into()],
            "robotz",
        ),
        (
            vec![
                "--scenario".into(),
                six.display().to_string(),
                "--set".into(),
                "prey_policy=\"flee\"".into(),
            ],
            "scenario.prey.policy",
        ),
        (
            vec!["--set".into(), "seed.x=1".into()],
            "seed is not a table",
        ),
        (
            vec!["--set".into(), "actor_hidden=300".into()],
            "actor_hidden = 300 is wider than the onboard runtime runs",
        ),
    ];
    for (i, (args, needle)) in cases.iter().enumerate() {
        let run = dir.join(format!("bad-{i}"));
        let o = bin()
            .args(["train", "--episodes", "1"])
            .args(args)
            .arg("--out")
            .arg(&run)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {needle:?} not in {err}");
        assert!(!run.join("metrics.jsonl").exists(), "{args:?}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A preset written out as a swarm table trains the very same networks as the preset by name:
/// the swarm path is the preset path, not a look-alike.
#[test]
fn a_preset_described_as_a_table_trains_the_same_networks() {
    let dir = scratch("swarm-preset-table");
    let file = dir.join("spread.toml");
    std::fs::write(
        &file,
        toml::to_string(&ScenarioSpec::simple_spread()).unwrap(),
    )
    .unwrap();
    let (named, table) = (dir.join("named"), dir.join("table"));
    for (run, scenario) in [
        (&named, "simple_spread".to_string()),
        (&table, file.display().to_string()),
    ] {
        ok(bin()
            .args(["train", "--episodes", "4", "--scenario", &scenario])
            .args(SMALL)
            .arg("--out")
            .arg(run)
            .output()
            .unwrap());
    }
    let (a, b) = (
        load_policy(&named.join("checkpoints/ep_000004.ckpt")).unwrap(),
        load_policy(&table.join("checkpoints/ep_000004.ckpt")).unwrap(),
    );
    assert_eq!(config_of(&table).scenario.as_str(), "swarm");
    assert_eq!(a.actors, b.actors);
    assert_eq!(a.critics, b.critics);
    assert_eq!(a.log_alpha, b.log_alpha);
    assert_eq!(metrics_without_times(&named), metrics_without_times(&table));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Six robots with MASAC and with MAMBPO: every robot gets its networks, the MAMBPO model and its
/// drawn-rows shortcut work at this N (a mispredicted row is a hard error), an interrupted run
/// resumes to the bits of a straight one, and evaluation reads the world from the checkpoint.
#[test]
fn six_robots_train_resume_and_evaluate() {
    let dir = scratch("swarm-six");
    let six = six_file(&dir);
    let scenario = format!("--scenario={}", six.display());
    let world = SwarmWorld::new(toml::from_str(SIX).unwrap()).unwrap();
    assert_eq!(world.obs_dim(), 4 + 2 * 3 + 2 * 3);
    let mambpo = [
        "--algo=mambpo",
        "--grad-steps=2",
        "--set=model_hidden=8",
        "--set=model_ensemble=3",
        "--set=model_train_every=50",
        "--set=model_train_steps=2",
        "--set=model_batch_size=16",
        "--set=model_rollouts_per_grad_step=30",
        "--set=model_r2_episodes=2",
        "--set=checkpoint_every=2",
    ];
    for (name, extra) in [
        ("masac", &["--set=checkpoint_every=2"][..]),
        ("mambpo", &mambpo[..]),
    ] {
        let mut flags: Vec<&str> = vec![&scenario];
        flags.extend(SMALL);
        flags.extend(extra);
        let run = dir.join(name);
        ok(bin()
            .args(["train", "--episodes", "4", "--out"])
            .arg(&run)
            .args(&flags)
            .output()
            .unwrap());
        let metrics = assert_resume_equals_straight_run(
            &run,
            &dir.join(format!("{name}-straight")),
            &flags,
            6,
            name,
        );
        // The last episode's line (MAMBPO appends the final checkpoint's R² line after it).
        let last = metrics.iter().rev().find(|l| l.get("grad_steps").is_some());
        let last = last.unwrap();
        assert!(
            last["grad_steps"].as_u64().unwrap() > 0,
            "{name}: learning ran"
        );
        assert!(
            last["losses/qf1_loss_5"].is_number(),
            "{name}: robot 5 learned"
        );
        if name == "mambpo" {
            let r2 = &metrics.last().unwrap()["model/r2_reward"];
            assert!(r2.is_number(), "{r2}");
        }
        let ckpt = load_policy(&run.join("checkpoints/ep_000006.ckpt")).unwrap();
        assert_eq!(ckpt.actors.len(), 6);
        assert_eq!(ckpt.actors[0].shapes[0], (world.obs_dim(), 16));
        let critic_in = 6 * world.obs_dim() + 6 * 2;
        assert_eq!(ckpt.critics[5][1].shapes[0], (critic_in, 16));

        let out = ok(bin()
            .args(["eval"])
            .arg(&run)
            .args(["--episodes", "3"])
            .output()
            .unwrap());
        assert!(out.contains("swarm checkpoint 6 episodes"), "{out}");
        let eval: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(run.join("eval/ep_000006_seed_1000000.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(eval["scenario"], "swarm");
        assert!(eval["nav_failures"].is_object(), "navigation breakdown");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A checkpoint whose actors do not match its world's N is refused on load, naming both counts.
#[test]
fn a_checkpoint_with_the_wrong_number_of_robots_is_refused() {
    let dir = scratch("swarm-ckpt-n");
    let six = six_file(&dir);
    let run = dir.join("run");
    ok(bin()
        .args(["train", "--episodes", "1", "--scenario"])
        .arg(&six)
        .args(SMALL)
        .arg("--out")
        .arg(&run)
        .output()
        .unwrap());
    let path = run.join("checkpoints/ep_000001.ckpt");
    let mut ckpt = load_policy(&path).unwrap();
    ckpt.actors.pop();
    ckpt.critics.pop();
    ckpt.log_alpha.pop();
    let bad = dir.join("five-of-six.ckpt");
    save_policy(&bad, &ckpt).unwrap();
    let err = load_policy(&bad).unwrap_err().to_string();
    assert!(
        err.contains("expected 6 agents") && err.contains("5 actors"),
        "{err}"
    );
    // The preset's prey policy does not leak into a swarm.
    assert_eq!(config_of(&run).prey_policy, PreyPolicyName::Random);
    assert!(matches!(
        toml::from_str::<ScenarioSpec>(SIX).unwrap().observation,
        ObservationMode::KNearest { robots: 2, .. }
    ));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The replay buffer of the paper's navigation run: 100,000 rows of `[o | a | r | o' | done]`
/// with the joint observation of 3 × 18 values and 3 × 2 actions, in f32.
#[test]
fn memory_estimate_counts_the_replay_rows() {
    let est = host_trainer::trainer::memory_estimate(&TrainConfig::default()).unwrap();
    assert_eq!(est.replay_buffer, 100_000 * (2 * 54 + 6 + 2) * 4);
    // Twelve robots under the full observation: 4 + 2·3 + 2·11 + 2·11 = 54 values each.
    let mut spec = ScenarioSpec::simple_spread();
    spec.robots.count = 12;
    let big = TrainConfig {
        scenario: ScenarioName::Swarm(spec),
        ..TrainConfig::default()
    };
    let est12 = host_trainer::trainer::memory_estimate(&big).unwrap();
    assert_eq!(est12.replay_buffer, 100_000 * (2 * 12 * 54 + 24 + 2) * 4);
    assert!(est12.peak() > 3 * est12.replay_buffer);
}

/// A run that cannot fit in memory is refused before anything is written, naming the setting
/// to lower (Linux, where the available memory is known).
#[cfg(target_os = "linux")]
#[test]
fn a_run_larger_than_memory_is_refused_up_front() {
    let dir = scratch("swarm-memory");
    let run = dir.join("huge");
    let o = bin()
        .args([
            "train",
            "--episodes",
            "1",
            "--set",
            "buffer_capacity=10000000000",
        ])
        .arg("--out")
        .arg(&run)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("buffer_capacity = 10000000000") && err.contains("GiB"),
        "{err}"
    );
    assert!(!run.exists(), "nothing is written");
    std::fs::remove_dir_all(&dir).unwrap();
}

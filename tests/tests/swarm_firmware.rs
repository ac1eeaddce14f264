//! Trainer → blob → firmware for actor sizes other than 128 and for the tag preset with the
//! fleeing prey: `host-trainer train --set actor_hidden=64` used to export blobs the firmware
//! refused ("layer size h1 is 64 in the blob but 128 in the actor type"); the runtime-sized
//! actor runs them, bit-identical weights, validation passing open and closed loop. The export
//! is format version 2: every blob carries the team size and the world's fingerprint, and
//! `swarm.json` the world's spec.

mod firmware_support;

use firmware_sim::firmware::{Mixing, Swarm};
use firmware_sim::manifest::SwarmManifest;
use firmware_sim::validate::{validate, TrajectoryFile};
use firmware_sim::world::swarm::ScenarioSpec;
use firmware_sim::world::PreyPolicy;
use firmware_support::{export_to, firmware_sim_binary, scratch_dir};
use host_trainer::config::{PreyPolicyName, ScenarioName, TrainConfig};
use host_trainer::run::checkpoint::PolicyCheckpoint;
use host_trainer::trainer::Trainer;
use policy_core::blob;

/// `firmware_support::short_training` with the actor width and prey policy chosen.
fn train(scenario: ScenarioName, actor_hidden: usize, prey: PreyPolicyName) -> PolicyCheckpoint {
    let cfg = TrainConfig {
        scenario,
        seed: 23,
        episodes: 3,
        actor_hidden,
        prey_policy: prey,
        critic_hidden: 16,
        batch_size: 32,
        real_rows: 5,
        buffer_capacity: 1000,
        warmup_calls: 40,
        grad_steps: 1,
        ..TrainConfig::default()
    };
    let mut t = Trainer::new(cfg.clone()).unwrap();
    for _ in 0..cfg.episodes {
        t.run_episode().unwrap();
    }
    PolicyCheckpoint {
        config: t.cfg.clone(),
        episode: t.episode,
        actors: t.masac.agents.iter().map(|a| a.actor.clone()).collect(),
        critics: t.masac.agents.iter().map(|a| a.critics.clone()).collect(),
        log_alpha: t.masac.agents.iter().map(|a| a.log_alpha).collect(),
    }
}

#[test]
fn a_64_wide_actor_exports_and_runs_onboard() {
    let ckpt = train(ScenarioName::SimpleSpread, 64, PreyPolicyName::Random);
    let dir = scratch_dir("swarm_firmware_64");
    let summary = export_to(&ckpt, &dir, 2, 5);

    let manifest = SwarmManifest::read_if_present(&summary.manifest)
        .unwrap()
        .unwrap();
    assert_eq!(manifest.format_version, 2);
    assert_eq!(manifest.spec, Some(ScenarioSpec::simple_spread()));
    for (i, path) in summary.blobs.iter().enumerate() {
        let bytes = std::fs::read(path).unwrap();
        assert_eq!(&bytes[8..10], &[2, 0], "format version 2");
        let meta = blob::inspect(&bytes).unwrap();
        assert_eq!((meta.sizes.h1, meta.sizes.h2), (64, 64));
        assert_eq!(meta.n_robots, 3);
        assert_eq!(meta.fingerprint, blob::SIMPLE_SPREAD_FINGERPRINT);
        assert_eq!(meta.scenario, blob::Scenario::SimpleSpread);
        assert_eq!(usize::from(meta.agent_index), i);
    }

    let (swarm, check) = Swarm::load_export(&dir, None, Mixing::Refuse).unwrap();
    assert!(check.manifest && check.differences.is_empty());
    let file = TrajectoryFile::read(&summary.trajectories).unwrap();
    assert_eq!(file.spec, Some(ScenarioSpec::simple_spread()));
    let report = validate(&swarm, &file, 1e-5, 1e-4).unwrap();
    assert!(report.pass, "{report:#?}");

    // The CLI as a user runs it, with and without naming the scenario.
    for extra in [&[][..], &["--scenario", "simple_spread"][..]] {
        let out = std::process::Command::new(firmware_sim_binary())
            .args(["run", "--blobs", dir.to_str().unwrap(), "--episodes", "5"])
            .args(extra)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_tag_run_with_the_fleeing_prey_validates_in_its_own_world() {
    let ckpt = train(ScenarioName::SimpleTagCoop, 128, PreyPolicyName::Flee);
    let dir = scratch_dir("swarm_firmware_flee");
    let summary = export_to(&ckpt, &dir, 2, 6);
    let mut flee = ScenarioSpec::simple_tag_coop();
    flee.prey.policy = PreyPolicy::Flee;
    let meta = blob::inspect(&std::fs::read(&summary.blobs[0]).unwrap()).unwrap();
    // Still the paper's scenario 1 (3 robots, 16 numbers, scale 3), in the fleeing-prey world.
    assert_eq!(meta.scenario, blob::Scenario::SimpleTagCoop);
    assert_eq!(meta.fingerprint, flee.fingerprint());
    assert_ne!(meta.fingerprint, blob::SIMPLE_TAG_COOP_FINGERPRINT);
    let (swarm, _) = Swarm::load_export(&dir, None, Mixing::Refuse).unwrap();
    assert_eq!(swarm.world().spec, flee);
    let file = TrajectoryFile::read(&summary.trajectories).unwrap();
    let report = validate(&swarm, &file, 1e-5, 1e-4).unwrap();
    assert!(report.pass, "{report:#?}");
    // The random-prey preset is another world: its swarm refuses these blobs.
    let err = Swarm::load_dir(&dir, firmware_sim::world::Scenario::SimpleTagCoop, None)
        .unwrap_err()
        .to_string();
    assert!(err.contains("scenario fingerprint"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A trained swarm of six robots with the k-nearest observation, through export, the firmware
/// runner's checks, validation open and closed loop, and `firmware-sim run` as a user runs it:
/// the onboard evaluation equals the trainer's on the same episodes.
#[test]
fn a_trained_six_robot_swarm_runs_onboard_as_in_the_trainer() {
    let spec: ScenarioSpec = toml::from_str(
        r#"
        task = "navigation"
        [robots]
        count = 6
        size = 0.1
        arena = 1.5
        [landmarks]
        count = 6
        arena = 1.5
        [observation]
        mode = "k_nearest"
        robots = 3
        landmarks = 3
        "#,
    )
    .unwrap();
    let ckpt = train(ScenarioName::Swarm(spec), 32, PreyPolicyName::Random);
    assert_eq!(ckpt.actors.len(), 6);
    let dir = scratch_dir("swarm_firmware_six");
    let summary = export_to(&ckpt, &dir, 2, 7);
    assert_eq!(summary.blobs.len(), 6);
    for path in &summary.blobs {
        let meta = blob::inspect(&std::fs::read(path).unwrap()).unwrap();
        assert_eq!(meta.scenario, blob::Scenario::Swarm);
        assert_eq!((meta.n_robots, meta.sizes.obs), (6, 4 + 3 * 3 + 3 * 3));
        assert_eq!(meta.fingerprint, spec.fingerprint());
    }
    let (swarm, check) = Swarm::load_export(&dir, None, Mixing::Refuse).unwrap();
    assert!(check.manifest && check.differences.is_empty());
    let file = TrajectoryFile::read(&summary.trajectories).unwrap();
    let report = validate(&swarm, &file, 1e-5, 1e-4).unwrap();
    assert!(report.pass, "{report:#?}");

    let out_json = dir.join("onboard.json");
    let out = std::process::Command::new(firmware_sim_binary())
        .args(["run", "--blobs", dir.to_str().unwrap(), "--episodes", "12"])
        .args(["--seed", "99", "--out", out_json.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let onboard: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out_json).unwrap()).unwrap();
    let trainer = host_trainer::eval::evaluate(&ckpt, 12, 99).unwrap();
    assert_eq!(onboard["n_robots"], 6);
    let onboard_return = onboard["mean_return"].as_f64().unwrap();
    assert!(
        (onboard_return - trainer.mean_return).abs() < 1e-3,
        "onboard {onboard_return}, trainer {}",
        trainer.mean_return
    );
    assert_eq!(
        onboard["success_rate"].as_f64().unwrap(),
        trainer.success_rate
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

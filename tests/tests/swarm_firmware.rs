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
use host_trainer::nn::Compute;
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
    let mut t = Trainer::new(cfg.clone(), Compute::flex());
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

//! Shared by the firmware integration tests: a short real training run and its export.

use host_trainer::config::{ScenarioName, TrainConfig};
use host_trainer::export::{export, ExportSummary};
use host_trainer::run::checkpoint::PolicyCheckpoint;
use host_trainer::trainer::Trainer;
use std::path::{Path, PathBuf};

/// A fresh directory under the workspace target dir for one test.
pub fn scratch_dir(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../target/test-scratch")
        .join(format!("{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A few episodes of MASAC with the real actor size (18/16 → 128 → 128 → 2) and a small
/// critic, warm-up shortened so that gradient steps do happen: seconds, not hours.
#[allow(dead_code)] // swarm_firmware.rs trains with its own sizes
pub fn short_training(scenario: ScenarioName, seed: u64) -> PolicyCheckpoint {
    let cfg = TrainConfig {
        scenario,
        seed,
        episodes: 3,
        critic_hidden: 16,
        batch_size: 32,
        real_rows: 5,
        buffer_capacity: 1000,
        warmup_calls: 40,
        grad_steps: 1,
        ..TrainConfig::default()
    };
    assert_eq!(cfg.actor_hidden, 128, "the onboard actor type is 128/128");
    let mut t = Trainer::new(cfg.clone()).unwrap();
    for _ in 0..cfg.episodes {
        t.run_episode().unwrap();
    }
    assert!(t.masac.grad_steps > 0, "the run must have trained");
    PolicyCheckpoint {
        config: t.cfg.clone(),
        episode: t.episode,
        actors: t.masac.agents.iter().map(|a| a.actor.clone()).collect(),
        critics: t.masac.agents.iter().map(|a| a.critics.clone()).collect(),
        log_alpha: t.masac.agents.iter().map(|a| a.log_alpha).collect(),
    }
}

/// Exports `ckpt` into `dir` with `episodes` closed-loop episodes of seed `seed`.
pub fn export_to(ckpt: &PolicyCheckpoint, dir: &Path, episodes: u64, seed: u64) -> ExportSummary {
    export(ckpt, dir, episodes, seed, "integration test short run").unwrap()
}

/// The firmware-sim binary of the same build (`cargo test --workspace` builds it for its own
/// package's tests): target/<profile>/firmware-sim, next to the running test's deps/ folder.
#[allow(dead_code)] // not every test file that shares this module runs the binary
pub fn firmware_sim_binary() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let bin = exe
        .parent()
        .and_then(Path::parent)
        .unwrap()
        .join("firmware-sim");
    assert!(
        bin.exists(),
        "{} is missing: run the workspace's tests (cargo test --workspace)",
        bin.display()
    );
    bin
}

//! MAMBPO inside the real trainer loop: model training, rollouts and model-based gradient steps
//! run, and a run resumed from a saved state (networks, buffer, all random streams, the world
//! model and its AMSGrad state) continues exactly like the run that was never interrupted.

mod common;
use common::assert_resume_equals_straight_run;

use host_trainer::config::{Algo, ScenarioName, TrainConfig};
use host_trainer::mambpo::{make_hook, make_hook_with, MambpoSettings};
use host_trainer::trainer::Trainer;

fn tiny() -> TrainConfig {
    TrainConfig {
        scenario: ScenarioName::SimpleTagCoop,
        algo: Algo::Mambpo,
        episodes: 6,
        grad_steps: 2,
        batch_size: 32,
        real_rows: 5,
        warmup_calls: 60,
        actor_hidden: 8,
        critic_hidden: 8,
        model_hidden: 8,
        model_ensemble: 3,
        model_train_every: 50,
        model_train_steps: 2,
        model_batch_size: 16,
        model_rollouts_per_grad_step: 30,
        model_r2_episodes: 2,
        checkpoint_every: 2,
        threads: 2,
        ..TrainConfig::default()
    }
}

fn trainer(cfg: &TrainConfig) -> Trainer {
    let mut t = Trainer::new(cfg.clone()).unwrap();
    t.set_model_hook(make_hook(cfg, t.obs_dim()).unwrap());
    t
}

/// The metrics of an episode that must repeat exactly (wall-clock timings excluded).
fn fingerprint(report: &host_trainer::trainer::EpisodeReport) -> String {
    let mut tags: Vec<String> = report
        .model_metrics
        .iter()
        .filter(|(tag, _)| !tag.starts_with("time/"))
        .map(|(tag, v)| format!("{tag}={v:?}"))
        .collect();
    tags.sort();
    format!(
        "{} {:?} {:?} {} {}",
        report.episode,
        report.ret,
        report.alpha,
        report.grad_steps,
        tags.join(",")
    )
}

#[test]
fn resumed_mambpo_run_continues_exactly() {
    let cfg = tiny();
    let mut straight = trainer(&cfg);
    let reports: Vec<String> = (0..6)
        .map(|_| fingerprint(&straight.run_episode().unwrap()))
        .collect();
    // Learning started (k > 60 from episode 2) on model rows, and the model was trained (k = 100).
    assert!(straight.masac.grad_steps > 0);
    assert!(
        reports.iter().any(|r| r.contains("losses/model_loss")),
        "{reports:?}"
    );
    assert!(reports[2].contains("model/r2_reward") && reports[4].contains("model/r2_obs_mean"));
    assert!(reports
        .iter()
        .any(|r| r.contains("model/rows_generated=") && !r.contains("model/rows_generated=0.0")));

    let mut first = trainer(&cfg);
    for _ in 0..3 {
        first.run_episode().unwrap();
    }
    let saved = first.state(0.0);
    drop(first);
    let mut resumed = Trainer::from_state(cfg.clone(), saved.clone()).unwrap();
    resumed.set_model_hook(make_hook(&cfg, resumed.obs_dim()).unwrap());
    resumed.load_model_state(&saved.model_state).unwrap();
    let rest: Vec<String> = (0..3)
        .map(|_| fingerprint(&resumed.run_episode().unwrap()))
        .collect();
    assert_eq!(rest, reports[3..].to_vec());
    let (a, b) = (straight.state(0.0), resumed.state(0.0));
    assert_eq!(a.agents, b.agents);
    assert_eq!(a.model_state, b.model_state);
    assert_eq!(a.model_rng, b.model_rng);
    // A corrupt model state is refused with an error, not a panic.
    let mut broken = trainer(&cfg);
    assert!(broken.load_model_state(&saved.model_state[..10]).is_err());
}

/// [`tiny`] as the binary's flags.
const TINY_FLAGS: [&str; 18] = [
    "--scenario=simple_tag_coop",
    "--algo=mambpo",
    "--grad-steps=2",
    "--seed=9",
    "--set=batch_size=32",
    "--set=real_rows=5",
    "--set=warmup_calls=60",
    "--set=actor_hidden=8",
    "--set=critic_hidden=8",
    "--set=model_hidden=8",
    "--set=model_ensemble=3",
    "--set=model_train_every=50",
    "--set=model_train_steps=2",
    "--set=model_batch_size=16",
    "--set=model_rollouts_per_grad_step=30",
    "--set=model_r2_episodes=2",
    "--set=checkpoint_every=2",
    "--set=threads=2",
];

fn bin() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_host-trainer"))
}

/// A MAMBPO run killed with SIGKILL in the middle (after its second checkpoint, past a model
/// fit and its rollouts) and resumed through disk ends with the same metrics and the same
/// checkpoint bytes as a run that was never interrupted.
#[cfg(unix)]
#[test]
fn mambpo_killed_and_resumed_through_disk_equals_an_uninterrupted_run() {
    let dir = std::env::temp_dir().join(format!("host-trainer-mambpo-kill-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let run = dir.join("run");
    let mut child = bin()
        .args(["train", "--episodes", "100000", "--out"])
        .arg(&run)
        .args(TINY_FLAGS)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(120);
    while !run.join("checkpoints/ep_000004.ckpt").exists()
        || std::fs::read_to_string(run.join("metrics.jsonl")).map_or(0, |t| t.lines().count()) < 5
    {
        assert!(
            std::time::Instant::now() < deadline,
            "training made no progress"
        );
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    child.kill().unwrap(); // SIGKILL: no checkpoint on the way out
    child.wait().unwrap();
    assert_resume_equals_straight_run(&run, &dir.join("straight"), &TINY_FLAGS, 8, "SIGKILL");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The three exact rollout shortcuts change how much is computed, not what: a whole run with
/// them on gives the checkpoints and returns of the same run with them off.
#[test]
fn rollout_shortcuts_do_not_change_a_run() {
    let cfg = tiny();
    let mut a = trainer(&cfg);
    let mut b = Trainer::new(cfg.clone()).unwrap();
    let reference = MambpoSettings {
        chosen_member_only: false,
        drawn_rows_only: false,
        critic_rows_only: false,
        ..MambpoSettings::from_config(&cfg)
    };
    b.set_model_hook(make_hook_with(cfg.seed, reference, b.obs_dim()).unwrap());
    for _ in 0..cfg.episodes {
        let (ra, rb) = (a.run_episode().unwrap(), b.run_episode().unwrap());
        assert_eq!(ra.ret, rb.ret, "episode {}", ra.episode);
        assert_eq!(ra.alpha, rb.alpha, "episode {}", ra.episode);
    }
    assert_eq!(a.masac.agents, b.masac.agents, "networks after the run");
    assert!(a.masac.grad_steps > 0);
}

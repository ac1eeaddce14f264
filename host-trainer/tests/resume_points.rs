//! Resume points by wall time: between the checkpoints, `resume.state` is rewritten every
//! `resume_every_minutes`, so a run killed with SIGKILL loses at most about that much work, and
//! the resumed run still ends with the bits of a run that was never interrupted.

mod common;
use common::assert_resume_equals_straight_run;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// A MAMBPO run small enough to take tens of milliseconds per episode, with model fits every
/// two episodes (so the resume points fall between and after fits) and checkpoints far apart.
const FLAGS: [&str; 18] = [
    "--scenario=simple_tag_coop",
    "--algo=mambpo",
    "--grad-steps=2",
    "--seed=5",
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
    "--set=checkpoint_every=50",
    "--set=threads=1",
];

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_host-trainer"))
}

fn lines(run: &Path) -> usize {
    std::fs::read_to_string(run.join("metrics.jsonl")).map_or(0, |t| t.lines().count())
}

/// A moment that differs from run to run of the test: the kill may land anywhere in an
/// episode, in a model fit, or in the middle of writing a resume point.
fn random_below(n: u64) -> u64 {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .subsec_nanos() as u64;
    (nanos ^ (u64::from(std::process::id()) << 7)) % n
}

#[cfg(unix)]
#[test]
fn a_run_killed_at_a_random_moment_loses_little_and_resumes_to_the_same_bits() {
    let dir =
        std::env::temp_dir().join(format!("host-trainer-resume-points-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let run = dir.join("killed");
    // A resume point at every episode end: 60 ns of wall time is always past. (A longer
    // interval races the warm-up episodes, which take microseconds on a fast machine: four
    // of them can end inside one interval, so the bound below would not hold.)
    let mut child = bin()
        .args(["train", "--episodes", "100000", "--out"])
        .arg(&run)
        .args(FLAGS)
        .arg("--set=resume_every_minutes=1e-9")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let kill_after = 4 + random_below(6) as usize;
    let deadline = Instant::now() + Duration::from_secs(120);
    while lines(&run) < kill_after {
        assert!(Instant::now() < deadline, "training made no progress");
        std::thread::sleep(Duration::from_millis(2));
    }
    std::thread::sleep(Duration::from_millis(random_below(40)));
    child.kill().unwrap(); // SIGKILL: nothing is written on the way out
    child.wait().unwrap();

    let logged = lines(&run) as u64;
    let state = host_trainer::run::checkpoint::load_state(&run.join("resume.state")).unwrap();
    // The only checkpoint is episode 0's, so everything past it came from the time-based
    // points: at most the episode being written and the one in progress are lost.
    assert!(
        state.episode > 0 && logged - state.episode <= 2,
        "resume point at episode {} with {logged} episodes logged",
        state.episode
    );
    assert!(!run.join("checkpoints/ep_000050.ckpt").exists());

    // The uninterrupted run keeps the default interval (10 minutes: no point in between), so
    // the setting is shown not to change the results.
    let metrics = assert_resume_equals_straight_run(
        &run,
        &dir.join("straight"),
        &FLAGS,
        14,
        &format!("killed at {logged} episodes"),
    );
    assert_eq!(metrics.len(), 14, "metrics lines");
    let config = std::fs::read_to_string(run.join("config.toml")).unwrap();
    assert!(config.contains("resume_every_minutes = 1e-9"), "{config}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The interval is checked like every setting: a bad value is refused before anything runs.
#[test]
fn a_bad_interval_is_refused() {
    for bad in ["-1", "nan", "\"soon\""] {
        let dir = std::env::temp_dir().join(format!(
            "host-trainer-resume-bad-{}-{}",
            std::process::id(),
            bad.len()
        ));
        let o = bin()
            .args(["train", "--episodes", "2", "--out"])
            .arg(&dir)
            .arg(format!("--set=resume_every_minutes={bad}"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{bad}: {err}");
        assert!(err.contains("resume_every_minutes"), "{bad}: {err}");
        assert!(!dir.join("metrics.jsonl").exists());
    }
}

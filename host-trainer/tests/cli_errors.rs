//! The binary's handling of bad input: clear message, exit status 2, no partial results; and a
//! tiny end-to-end train → eval → export → resume.

use std::path::Path;
use std::process::{Command, Output};

mod common;
use common::{metrics_without_times, scratch};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_host-trainer"))
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

const TINY: [&str; 10] = [
    "--set",
    "actor_hidden=8",
    "--set",
    "critic_hidden=8",
    "--set",
    "batch_size=16",
    "--set",
    "warmup_calls=30",
    "--set",
    "real_rows=4",
];

fn train(out: &Path, extra: &[&str]) -> Output {
    bin()
        .args(["train", "--out"])
        .arg(out)
        .args(TINY)
        .args(extra)
        .output()
        .unwrap()
}

#[test]
fn bad_flags_and_configs_exit_2() {
    let dir = scratch("flags");
    let o = train(
        &dir.join("a"),
        &["--scenario", "simple_push", "--episodes", "1"],
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("unknown scenario"), "{}", stderr(&o));
    let o = train(
        &dir.join("b"),
        &["--set", "real_rows=99", "--episodes", "1"],
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("real_rows"), "{}", stderr(&o));
    let o = train(&dir.join("c"), &["--set", "gama=0.9"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("unknown config field"),
        "{}",
        stderr(&o)
    );
    let cfg = dir.join("bad.toml");
    std::fs::write(&cfg, "gamma = \"high\"\n").unwrap();
    let o = bin()
        .args(["train", "--out"])
        .arg(dir.join("d"))
        .arg("--config")
        .arg(&cfg)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("bad.toml"), "{}", stderr(&o));
    // Nothing was created for the rejected runs.
    for r in ["a", "b", "c", "d"] {
        assert!(!dir.join(r).join("metrics.jsonl").exists());
    }
    // Resuming something that is not a run.
    let o = bin()
        .args(["train", "--resume", "--out"])
        .arg(dir.join("nope"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    // Unwritable output: a regular file where the run directory should be.
    let file = dir.join("file");
    std::fs::write(&file, b"x").unwrap();
    let o = train(&file.join("run"), &["--episodes", "1"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    // A MAMBPO bench measures one thread count; a thread list is refused, not ignored.
    let o = bin()
        .args(["bench", "--algo", "mambpo", "--threads-list", "1,2"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--threads"), "{}", stderr(&o));
    // The options that only chose burn's kernels or its CUDA device are gone (burn is the
    // tests' oracle, feature burn-oracle): refused on train and on bench, nothing written.
    for (sub, args) in [("e", ["--kernels", "burn"]), ("f", ["--device", "cuda"])] {
        let o = train(&dir.join(sub), &[args[0], args[1], "--episodes", "1"]);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(
            stderr(&o).contains(&format!("unexpected argument '{}'", args[0])),
            "{}",
            stderr(&o)
        );
        assert!(!dir.join(sub).join("metrics.jsonl").exists());
    }
    let o = bin().args(["bench", "--kernels", "burn"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("unexpected argument '--kernels'"),
        "{}",
        stderr(&o)
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn train_eval_export_resume_end_to_end() {
    let dir = scratch("e2e");
    let run = dir.join("run");
    let o = train(
        &run,
        &[
            "--scenario",
            "simple_tag_coop",
            "--episodes",
            "3",
            "--set",
            "checkpoint_every=2",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    for f in [
        "config.toml",
        "metrics.jsonl",
        "resume.state",
        "curve.svg",
        "checkpoints/ep_000002.ckpt",
        "checkpoints/ep_000003.ckpt",
    ] {
        assert!(run.join(f).exists(), "{f} missing");
    }
    assert_eq!(
        std::fs::read_to_string(run.join("metrics.jsonl"))
            .unwrap()
            .lines()
            .count(),
        3
    );
    // Starting again into the same directory is refused; --resume extends it.
    assert_eq!(train(&run, &["--episodes", "3"]).status.code(), Some(2));
    let o = bin()
        .args(["train", "--resume", "--episodes", "4", "--out"])
        .arg(&run)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        std::fs::read_to_string(run.join("metrics.jsonl"))
            .unwrap()
            .lines()
            .count(),
        4
    );

    let o = bin()
        .arg("eval")
        .arg(&run)
        .args(["--checkpoint", "4", "--episodes", "5"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let report: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(run.join("eval/ep_000004_seed_1000000.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(report["episodes"], 5);
    let o = bin()
        .arg("eval")
        .arg(&run)
        .args(["--checkpoint", "7"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("available"), "{}", stderr(&o));

    let out = dir.join("export");
    let o = bin()
        .arg("export")
        .arg(&run)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    for i in 0..3 {
        let bytes = std::fs::read(out.join(format!("robot_{i}.blob"))).unwrap();
        let meta = policy_core::blob::inspect(&bytes).unwrap();
        assert_eq!(meta.agent_index as usize, i);
        assert_eq!(meta.episodes_trained, 4);
    }
    let traj =
        firmware_sim::trajectory::TrajectoryFile::read(&out.join("trajectories.json")).unwrap();
    assert_eq!(traj.episodes.len(), 3);

    // A damaged checkpoint is reported, not panicked on.
    let ck = run.join("checkpoints/ep_000004.ckpt");
    let mut bytes = std::fs::read(&ck).unwrap();
    bytes.truncate(bytes.len() / 2);
    std::fs::write(&ck, bytes).unwrap();
    let o = bin()
        .arg("eval")
        .arg(&run)
        .args(["--checkpoint", "4"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("truncated"), "{}", stderr(&o));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn ctrl_c_checkpoints_and_resume_matches_an_uninterrupted_run() {
    stop_signal_checkpoints_and_resume_matches_an_uninterrupted_run("-INT");
}

/// What a scheduler sends on preemption or `scancel` (Slurm: SIGTERM, then SIGKILL after its
/// KillWait): the same clean stop as Ctrl-C, so a preempted job loses nothing.
#[test]
fn sigterm_checkpoints_like_ctrl_c() {
    stop_signal_checkpoints_and_resume_matches_an_uninterrupted_run("-TERM");
}

fn stop_signal_checkpoints_and_resume_matches_an_uninterrupted_run(signal: &str) {
    let dir = scratch(&format!("signal{signal}"));
    let run = dir.join("run");
    let child = bin()
        .args(["train", "--episodes", "100000", "--out"])
        .arg(&run)
        .args(TINY)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let metrics = run.join("metrics.jsonl");
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    while std::fs::read_to_string(&metrics).map_or(0, |t| t.lines().count()) < 3 {
        assert!(
            std::time::Instant::now() < deadline,
            "training made no progress"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let status = Command::new("kill")
        .args([signal, &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let done = std::fs::read_to_string(&metrics).unwrap().lines().count() as u64;
    let ckpt = run.join(format!("checkpoints/ep_{done:06}.ckpt"));
    assert!(
        ckpt.exists(),
        "no checkpoint at the interrupted episode {done}"
    );

    let total = (done + 2).to_string();
    let o = bin()
        .args(["train", "--resume", "--episodes", &total, "--out"])
        .arg(&run)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let straight = dir.join("straight");
    let o = train(&straight, &["--episodes", &total]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        metrics_without_times(&run),
        metrics_without_times(&straight)
    );
    assert_eq!(
        std::fs::read(run.join(format!("checkpoints/ep_{total:0>6}.ckpt"))).unwrap(),
        std::fs::read(straight.join(format!("checkpoints/ep_{total:0>6}.ckpt"))).unwrap(),
        "final weights differ"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Output into a pipe whose reader is gone ends the process by SIGPIPE, as for other Unix
/// tools, not by a panic.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
#[test]
fn closed_stdout_is_not_a_panic() {
    use std::os::unix::process::ExitStatusExt;
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let out = bin()
        .args(["peak", "--iters", "1000", "--threads-list", "1"])
        .stdout(writer)
        .stderr(std::process::Stdio::piped())
        .output()
        .unwrap();
    assert!(!stderr(&out).contains("panicked"), "{}", stderr(&out));
    assert_eq!(out.status.signal(), Some(13), "{:?}", out.status);
}

/// The resolved `config.toml` of `train` with exactly `args` (and `--out`): the run is stopped
/// as soon as it has written it.
fn resolved_config(dir: &Path, name: &str, args: &[&str]) -> toml::Table {
    let run = dir.join(name);
    let mut child = bin()
        .args(["train", "--out"])
        .arg(&run)
        .args(args)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let path = run.join("config.toml");
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    let text = loop {
        if let Ok(t) = std::fs::read_to_string(&path) {
            if let Ok(table) = toml::from_str::<toml::Table>(&t) {
                break table;
            }
        }
        assert!(
            std::time::Instant::now() < deadline,
            "{name}: no config.toml"
        );
        std::thread::sleep(std::time::Duration::from_millis(10));
    };
    let _ = child.kill();
    let _ = child.wait();
    text
}

/// Each algorithm's documented defaults are what a bare command gets: `train --algo mambpo`
/// trains with G = 10 (the paper's MAMBPO), `--algo masac` and no flag at all with G = 1;
/// a config file or `--set` that names the algorithm gets its defaults too, and an explicit G
/// wins over them.
#[test]
fn each_algorithm_gets_its_documented_defaults() {
    let dir = scratch("defaults");
    let g = |t: &toml::Table| {
        (
            t["algo"].as_str().unwrap().to_string(),
            t["grad_steps"].as_integer().unwrap(),
        )
    };
    assert_eq!(
        g(&resolved_config(&dir, "mambpo", &["--algo", "mambpo"])),
        ("mambpo".into(), 10)
    );
    assert_eq!(
        g(&resolved_config(&dir, "masac", &["--algo", "masac"])),
        ("masac".into(), 1)
    );
    assert_eq!(g(&resolved_config(&dir, "bare", &[])), ("masac".into(), 1));
    assert_eq!(
        g(&resolved_config(&dir, "set", &["--set", "algo=\"mambpo\""])),
        ("mambpo".into(), 10)
    );
    assert_eq!(
        g(&resolved_config(
            &dir,
            "explicit",
            &["--algo", "mambpo", "--grad-steps", "3"]
        )),
        ("mambpo".into(), 3)
    );
    let file = dir.join("mambpo.toml");
    std::fs::write(&file, "algo = \"mambpo\"\nseed = 4\n").unwrap();
    let from_file = resolved_config(&dir, "file", &["--config", file.to_str().unwrap()]);
    assert_eq!(g(&from_file), ("mambpo".into(), 10));
    assert_eq!(from_file["seed"].as_integer(), Some(4));
    // The defaults the command prints are the same.
    let printed = bin()
        .args(["default-config", "--algo", "mambpo"])
        .output()
        .unwrap();
    let printed: toml::Table = toml::from_str(&String::from_utf8_lossy(&printed.stdout)).unwrap();
    assert_eq!(g(&printed), ("mambpo".into(), 10));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Nothing to train is bad input: `--episodes 0`, and a resume whose target is not past the
/// episodes already trained. Both say so and exit 2, and the run already on disk is untouched.
#[test]
fn nothing_to_train_exits_2() {
    let dir = scratch("nothing");
    let o = train(&dir.join("zero"), &["--episodes", "0"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("episodes must be at least 1"),
        "{}",
        stderr(&o)
    );
    assert!(!dir.join("zero").join("metrics.jsonl").exists());

    let run = dir.join("run");
    let o = train(&run, &["--episodes", "2"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let before = std::fs::read(run.join("metrics.jsonl")).unwrap();
    for target in ["2", "1"] {
        let o = bin()
            .args(["train", "--resume", "--episodes", target, "--out"])
            .arg(&run)
            .output()
            .unwrap();
        assert_eq!(
            o.status.code(),
            Some(2),
            "--episodes {target}: {}",
            stderr(&o)
        );
        assert!(
            stderr(&o).contains("has trained 2 episodes already"),
            "{}",
            stderr(&o)
        );
    }
    assert_eq!(std::fs::read(run.join("metrics.jsonl")).unwrap(), before);
    std::fs::remove_dir_all(&dir).unwrap();
}

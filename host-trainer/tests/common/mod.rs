//! Helpers shared by the host-trainer integration tests (`mod common;` in each test file).

use std::path::{Path, PathBuf};

/// A fresh, empty scratch directory for one test, unique to this process.
#[allow(dead_code)] // not every test file that shares this module needs one
pub fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("host-trainer-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A run's metrics lines without the wall-clock tags (`charts/wall_time`,
/// `charts/steps_per_sec`, `time/*`), the only fields that differ between two runs of the same
/// configuration.
#[allow(dead_code)] // not every test file that shares this module compares metrics
pub fn metrics_without_times(run: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(run.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
            v.as_object_mut().unwrap().retain(|k, _| {
                !k.starts_with("time/") && k != "charts/wall_time" && k != "charts/steps_per_sec"
            });
            v
        })
        .collect()
}

/// Resumes the interrupted run `run` to `total` episodes, trains the same configuration
/// (`flags`) straight to `total` in `straight`, and asserts the two end alike: the same
/// metrics without their timings, and the same final checkpoint bytes (written after the
/// resume whenever the interruption came, since a checkpoint records the episode target).
/// `context` names the interruption in failure messages. Returns the resumed run's metrics.
#[allow(dead_code)] // not every test file that shares this module interrupts runs
pub fn assert_resume_equals_straight_run(
    run: &Path,
    straight: &Path,
    flags: &[&str],
    total: u64,
    context: &str,
) -> Vec<serde_json::Value> {
    let bin = || std::process::Command::new(env!("CARGO_BIN_EXE_host-trainer"));
    let o = bin()
        .args([
            "train",
            "--resume",
            "--episodes",
            &total.to_string(),
            "--out",
        ])
        .arg(run)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = bin()
        .args(["train", "--episodes", &total.to_string(), "--out"])
        .arg(straight)
        .args(flags)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (a, b) = (metrics_without_times(run), metrics_without_times(straight));
    assert_eq!(a.len(), b.len(), "metrics lines ({context})");
    assert_eq!(a, b, "metrics differ ({context})");
    let last = format!("checkpoints/ep_{total:06}.ckpt");
    assert_eq!(
        std::fs::read(run.join(&last)).unwrap(),
        std::fs::read(straight.join(&last)).unwrap(),
        "final checkpoint differs ({context})"
    );
    a
}

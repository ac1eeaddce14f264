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

//! Helpers shared by the host-trainer integration tests (`mod common;` in each test file).

use std::path::PathBuf;

/// A fresh, empty scratch directory for one test, unique to this process.
pub fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("host-trainer-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

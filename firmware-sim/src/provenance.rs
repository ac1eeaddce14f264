//! Where a result came from: the command line, the commit and the machine, recorded beside every
//! benchmark and experiment output so that a number can be traced and reproduced.

/// The provenance of one result file.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Provenance {
    /// The command line exactly as the process received it.
    pub command: String,
    /// `git rev-parse HEAD` of the working directory, or "unknown" outside a checkout.
    pub commit: String,
    /// The commit checked out when this binary was built ([`build_commit`]); differs from
    /// `commit` when a pinned binary runs from another checkout. Files written before this
    /// field existed read as "unknown".
    #[serde(default = "unknown")]
    pub build_commit: String,
    /// Whether tracked files differed from that commit.
    pub dirty_tree: bool,
    /// CPU model and the number of logical cores available to the process.
    pub machine: String,
}

impl Provenance {
    /// Reads the provenance of the running process.
    pub fn capture() -> Self {
        Provenance {
            command: std::env::args().collect::<Vec<_>>().join(" "),
            commit: git_commit(),
            build_commit: build_commit().into(),
            dirty_tree: !command_output("git", &["status", "--porcelain", "--untracked-files=no"])
                .unwrap_or_default()
                .is_empty(),
            machine: machine_description(),
        }
    }
}

/// `git rev-parse HEAD`, or "unknown" where git or the checkout is missing.
pub fn git_commit() -> String {
    command_output("git", &["rev-parse", "HEAD"]).unwrap_or_else(|| "unknown".into())
}

/// The commit checked out when this binary was built, or "unknown" where git or the checkout
/// was missing then. Uncommitted changes at build time are not visible here.
pub fn build_commit() -> &'static str {
    env!("FIRMWARE_SIM_BUILD_COMMIT")
}

fn unknown() -> String {
    "unknown".into()
}

/// CPU model name and available logical cores, e.g. "Intel(R) Xeon(R) Processor, 2 logical cores".
pub fn machine_description() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|s| s.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let cores = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(0);
    format!("{cpu}, {cores} logical cores available")
}

/// The trimmed standard output of a command that succeeded.
fn command_output(cmd: &str, args: &[&str]) -> Option<String> {
    std::process::Command::new(cmd)
        .args(args)
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn build_commit_is_the_checkout_the_binary_was_built_in() {
        let built = build_commit();
        assert!(
            built == "unknown"
                || (built.len() == 40 && built.bytes().all(|b| b.is_ascii_hexdigit())),
            "not a commit id: {built}"
        );
        // Cargo builds the tests again whenever HEAD moves (the build script watches it), so
        // inside a checkout the binary's commit is the checkout's.
        let head = git_commit();
        if head != "unknown" {
            assert_eq!(built, head);
        }
    }

    #[test]
    fn files_from_before_build_commit_still_read() {
        let old =
            r#"{"command":"firmware-sim bench","commit":"abc","dirty_tree":false,"machine":"m"}"#;
        let p: Provenance = serde_json::from_str(old).unwrap();
        assert_eq!(p.build_commit, "unknown");
        assert_eq!(p.commit, "abc");
    }
}

//! Progress output: a bar with rate and ETA for `train`, `eval` and `sweep` when stderr is a
//! terminal, and plain lines (no bar, no terminal escapes) when it is not.
//!
//! The terminal is a pseudo-terminal from util-linux's `script`; where it is missing the
//! terminal half says SKIPPED.

use std::path::Path;
use std::process::{Command, Output};

const EXE: &str = env!("CARGO_BIN_EXE_host-trainer");

const TINY: [&str; 6] = [
    "--set=actor_hidden=8",
    "--set=critic_hidden=8",
    "--set=batch_size=16",
    "--set=warmup_calls=30",
    "--set=real_rows=4",
    "--set=checkpoint_every=2",
];

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// Runs `host-trainer ARGS` with a pseudo-terminal as its stdout and stderr; `None` if
/// `script` is not available.
fn in_terminal(args: &[String]) -> Option<Output> {
    let line = std::iter::once(EXE.to_string())
        .chain(args.iter().cloned())
        .map(|a| format!("'{a}'"))
        .collect::<Vec<_>>()
        .join(" ");
    Command::new("script")
        .args(["-qefc", &line, "/dev/null"])
        .output()
        .ok()
        .filter(|o| o.status.success() || o.status.code().is_some())
}

fn train_args(out: &Path, episodes: u32) -> Vec<String> {
    let mut args = vec![
        "train".to_string(),
        "--episodes".into(),
        episodes.to_string(),
        "--out".into(),
        out.display().to_string(),
    ];
    args.extend(TINY.iter().map(|s| s.to_string()));
    args
}

fn has_bar(out: &str) -> bool {
    out.contains("ETA") && out.contains("/s") && out.contains('[')
}

#[test]
fn bars_on_a_terminal_plain_lines_elsewhere() {
    let dir = std::env::temp_dir().join(format!("host-trainer-progress-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();

    // Not a terminal: train prints its plain lines, eval its result; no bar, no escapes.
    let plain = dir.join("plain");
    let o = Command::new(EXE)
        .args(train_args(&plain, 4))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let out = text(&o);
    assert!(out.contains("episode 4/4"), "{out}");
    assert!(!has_bar(&out) && !out.contains('\u{1b}'), "{out}");
    let o = Command::new(EXE)
        .arg("eval")
        .arg(&plain)
        .args(["--episodes", "3"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let out = text(&o);
    assert!(out.contains("over 3 deterministic episodes"), "{out}");
    assert!(!has_bar(&out) && !out.contains('\u{1b}'), "{out}");

    // A terminal: each command draws a bar with its rate and ETA.
    let Some(o) = in_terminal(&train_args(&dir.join("tty"), 4)) else {
        println!("SKIPPED the terminal half: util-linux `script` is not available");
        return;
    };
    let out = text(&o);
    assert!(has_bar(&out), "train on a terminal: {out}");
    assert!(out.contains("4/4 ep"), "{out}");
    assert!(
        !out.contains("episode 4/4"),
        "plain lines under a bar: {out}"
    );

    let eval: Vec<String> = vec![
        "eval".into(),
        plain.display().to_string(),
        "--episodes".into(),
        "3".into(),
    ];
    let out = text(&in_terminal(&eval).unwrap());
    assert!(
        has_bar(&out) && out.contains("3/3 ep"),
        "eval on a terminal: {out}"
    );

    let manifest = dir.join("sweep.toml");
    std::fs::write(
        &manifest,
        format!(
            "name = \"progress\"\nruns_dir = \"{}\"\n\n[[group]]\nalgorithm = \"masac\"\ngrad_steps = 1\n\
             scenarios = [\"spread\"]\nseeds = [1]\nepisodes = 4\neval_checkpoints = []\n\
             [group.overrides]\n{}\n",
            dir.join("runs").display(),
            TINY.iter()
                .map(|s| s.trim_start_matches("--set="))
                .collect::<Vec<_>>()
                .join("\n")
        ),
    )
    .unwrap();
    let sweep: Vec<String> = vec![
        "sweep".into(),
        manifest.display().to_string(),
        "--jobs".into(),
        "1".into(),
    ];
    let o = in_terminal(&sweep).unwrap();
    let out = text(&o);
    assert!(
        has_bar(&out) && out.contains("4/4 ep"),
        "sweep on a terminal: {out}"
    );
    assert!(
        out.contains("finish"),
        "the sweep's lines above the bar: {out}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

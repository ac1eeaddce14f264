//! A finished run continued to a larger episode count (`train --resume --episodes N`, what a
//! sweep does when a manifest's `episodes` grows, e.g. Table 1's MAMBPO seed 1 from 1250 to 2500
//! episodes) trains exactly like a run started for N episodes.

use std::process::Command;

mod common;
use common::{metrics_without_times, scratch};

const FLAGS: &[&str] = &[
    "--scenario",
    "simple_tag_coop",
    "--algo",
    "mambpo",
    "--seed",
    "5",
    "--grad-steps",
    "2",
    "--threads",
    "1",
    "--set",
    "warmup_calls=60",
    "--set",
    "batch_size=32",
    "--set",
    "real_rows=3",
    "--set",
    "checkpoint_every=2",
    "--set",
    "model_train_every=50",
    "--set",
    "model_train_steps=5",
    "--set",
    "model_batch_size=64",
    "--set",
    "model_rollouts_per_grad_step=200",
    "--set",
    "model_r2_episodes=4",
];

fn train(args: &[&str], out: &std::path::Path) {
    let o = Command::new(env!("CARGO_BIN_EXE_host-trainer"))
        .arg("train")
        .args(args)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn a_finished_mambpo_run_continues_like_a_longer_run() {
    let root = scratch("extend");
    let (extended, straight) = (root.join("extended"), root.join("straight"));
    let mut short = FLAGS.to_vec();
    short.extend(["--episodes", "6"]);
    train(&short, &extended);
    train(&["--resume", "--episodes", "12"], &extended);
    let mut long = FLAGS.to_vec();
    long.extend(["--episodes", "12"]);
    train(&long, &straight);

    // A checkpoint records its run's episode target, so those written before the extension
    // differ in that field; every one written after it is the same file.
    for k in [8, 10, 12] {
        let name = format!("checkpoints/ep_{k:06}.ckpt");
        assert_eq!(
            std::fs::read(extended.join(&name)).unwrap(),
            std::fs::read(straight.join(&name)).unwrap(),
            "{name}"
        );
    }
    let (a, b) = (
        metrics_without_times(&extended),
        metrics_without_times(&straight),
    );
    assert_eq!(a.len(), b.len());
    for (line, (x, y)) in a.iter().zip(&b).enumerate() {
        let (x, y) = (x.as_object().unwrap(), y.as_object().unwrap());
        assert_eq!(
            x.keys().collect::<Vec<_>>(),
            y.keys().collect::<Vec<_>>(),
            "line {line}"
        );
        for (k, v) in x {
            // The logged model loss is the episode's share of a run-long running sum
            // (`(S + m) − S`), and the continued process starts that sum again from zero:
            // it may differ in the last bits, never more. Every other value is exact.
            if k == "losses/model_loss" {
                let (p, q) = (v.as_f64().unwrap(), y[k].as_f64().unwrap());
                assert!(
                    (p - q).abs() <= 1e-12 * q.abs().max(1.0),
                    "line {line}: {p} {q}"
                );
            } else {
                assert_eq!(v, &y[k], "line {line}, {k}");
            }
        }
    }
    let _ = std::fs::remove_dir_all(&root);
}

//! `host-trainer import-authors`: a folder of the authors' driver
//! (`experiments/authors-reference/authors_train.py`) becomes a run directory that `eval`
//! reads, with every weight where PyTorch's layout puts it.

use host_trainer::lab::experiments::authors::import;
use host_trainer::run::checkpoint::load_policy;
use serde_json::json;
use std::path::Path;

mod common;
use common::scratch;

/// A PyTorch-layout tensor whose value at flat index `k` is `base + k`.
fn tensor(shape: &[usize], base: f32) -> serde_json::Value {
    let n: usize = shape.iter().product();
    json!({"shape": shape, "values": (0..n).map(|k| base + k as f32 * 1e-3).collect::<Vec<_>>()})
}

fn write_authors_run(dir: &Path, episodes: &[u64], hidden: usize) {
    std::fs::create_dir_all(dir.join("actors")).unwrap();
    for &e in episodes {
        let agents: Vec<_> = (0..3)
            .map(|i| {
                let b = i as f32;
                json!({
                    "tensors": {
                        "net.0.weight": tensor(&[hidden, 18], b),
                        "net.0.bias": tensor(&[hidden], b + 0.5),
                        "net.2.weight": tensor(&[hidden, hidden], b - 0.5),
                        "net.2.bias": tensor(&[hidden], b),
                        "mu_lay.weight": tensor(&[2, hidden], b),
                        "mu_lay.bias": tensor(&[2], b),
                        "sigma_lay.weight": tensor(&[2, hidden], -b),
                        "sigma_lay.bias": tensor(&[2], -1.0),
                    },
                    "log_alpha": -1.5 - b,
                    "alpha": (-1.5f32 - b).exp(),
                })
            })
            .collect();
        let doc = json!({"format": "authors-actors/1", "scenario": "simple_spread",
            "config": "default_masac", "seed": 2, "grad_steps": null, "episode": e,
            "agents": agents});
        std::fs::write(dir.join(format!("actors/ep_{e:06}.json")), doc.to_string()).unwrap();
    }
    let lines: String = (0..3)
        .map(|e| {
            json!({"episode": e, "env_steps": 25 * (e + 1), "return": -200.0 + e as f64,
                "alpha": [1.0, 0.9, 0.8], "wall_s": 1.0})
            .to_string()
                + "\n"
        })
        .collect();
    std::fs::write(dir.join("metrics.jsonl"), lines).unwrap();
}

#[test]
fn an_authors_run_becomes_a_run_directory() {
    let dir = scratch("import-authors");
    let src = dir.join("authors");
    let out = dir.join("run");
    write_authors_run(&src, &[0, 250], 4);
    let done = import(&src, &out).unwrap();
    assert_eq!(done.checkpoints, vec![0, 250]);
    assert_eq!(done.episodes, 3);
    assert_eq!(done.config.actor_hidden, 4);
    assert_eq!(done.config.grad_steps, 1);
    assert_eq!(done.config.seed, 2);

    let ckpt = load_policy(&out.join("checkpoints/ep_000250.ckpt")).unwrap();
    assert_eq!(ckpt.episode, 250);
    assert_eq!(ckpt.log_alpha, vec![-1.5, -2.5, -3.5]);
    // net.0.weight[o][i] = base + (o·18 + i)·1e-3 lands at W[i][o] = flat index i·4 + o.
    let a1 = &ckpt.actors[1];
    for (i, o) in [(0usize, 0usize), (5, 2), (17, 3)] {
        let want = 1.0 + (o * 18 + i) as f32 * 1e-3;
        assert_eq!(a1.params[i * 4 + o], want, "W[{i}][{o}]");
    }
    // The first bias follows the 18×4 weight.
    assert_eq!(a1.params[18 * 4], 1.5);

    let metrics = std::fs::read_to_string(out.join("metrics.jsonl")).unwrap();
    let first: serde_json::Value = serde_json::from_str(metrics.lines().next().unwrap()).unwrap();
    assert_eq!(first["charts/episodic_return"], -200.0);
    assert_eq!(first["charts/alpha_2"], 0.8);

    // `eval` reads it like any run.
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_host-trainer"))
        .args(["eval"])
        .arg(&out)
        .args(["--checkpoint", "250", "--episodes", "3"])
        .output()
        .unwrap();
    assert!(
        status.status.success(),
        "{}",
        String::from_utf8_lossy(&status.stderr)
    );
    assert!(out.join("eval/ep_000250_seed_1000000.json").exists());
}

#[test]
fn a_broken_authors_run_is_a_named_error() {
    let dir = scratch("import-authors-bad");
    let e = import(&dir.join("absent"), &dir.join("run")).unwrap_err();
    assert!(e.contains("absent"), "{e}");

    let src = dir.join("authors");
    write_authors_run(&src, &[0], 4);
    let path = src.join("actors/ep_000000.json");
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::write(&path, text.replace("\"net.2.bias\"", "\"net.3.bias\"")).unwrap();
    let e = import(&src, &dir.join("run")).unwrap_err();
    assert!(e.contains("no tensor net.2.bias"), "{e}");
}

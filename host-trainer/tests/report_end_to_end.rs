//! The whole chain with the real binary: `sweep` trains and evaluates two tiny runs, a second
//! `sweep` finds nothing to do, and the report reads what the trainer wrote (so a change in the
//! trainer's file layout breaks this test, not a user's sweep).

use std::process::Command;

use host_trainer::config::Algo;
use host_trainer::lab::experiments::manifest::Manifest;
use host_trainer::lab::experiments::{report, rundir, sweep};

mod common;
use common::scratch;

#[test]
fn sweep_then_report_on_real_runs() {
    let root = scratch("e2e");
    let runs_dir = root.join("runs");
    let manifest_path = root.join("tiny.toml");
    // Two episodes with 16-row batches: learning starts at call 31, the model trains at call 25
    // with 24 stored rows (> 16); evaluation and model R² over 2 episodes keep it to seconds.
    let common = "seeds = [0]\nepisodes = 2\neval_checkpoints = [2]\neval_episodes = 2\n\
                  fresh_eval_episodes = 3\n[group.overrides]\nthreads = 1\nwarmup_calls = 30\ncheckpoint_every = 2\n\
                  batch_size = 16\nreal_rows = 2\n";
    std::fs::write(
        &manifest_path,
        format!(
            "name = \"tiny\"\nruns_dir = \"{}\"\n\
             [[group]]\nalgorithm = \"masac\"\ngrad_steps = 1\nscenarios = [\"spread\"]\n{common}\n\
             [[group]]\nalgorithm = \"mambpo\"\ngrad_steps = 1\nscenarios = [\"spread\"]\n{common}\
             model_ensemble = 2\nmodel_train_every = 25\nmodel_train_steps = 2\n\
             model_rollouts_per_grad_step = 16\nmodel_batch_size = 16\nmodel_r2_episodes = 2\n",
            runs_dir.display()
        ),
    )
    .unwrap();
    let exe = env!("CARGO_BIN_EXE_host-trainer");
    let status = Command::new(exe)
        .args(["sweep", manifest_path.to_str().unwrap(), "--jobs", "2"])
        .status()
        .unwrap();
    assert!(status.success());

    let runs = Manifest::load(&manifest_path).unwrap().runs().unwrap();
    let planned = sweep::plan(&runs).unwrap();
    assert!(planned.iter().all(|p| p.is_done()), "{planned:?}");
    let out = Command::new(exe)
        .args(["sweep", manifest_path.to_str().unwrap(), "--dry-run"])
        .output()
        .unwrap();
    let listing = String::from_utf8(out.stdout).unwrap();
    assert_eq!(listing.matches("complete, skipped").count(), 2, "{listing}");

    let data: Vec<_> = rundir::expand_run_dirs(std::slice::from_ref(&runs_dir))
        .unwrap()
        .iter()
        .map(|d| rundir::load(d).unwrap())
        .collect();
    assert_eq!(data.len(), 2);
    for d in &data {
        assert_eq!(d.returns.len(), 2, "{}", d.name);
        assert!(d.returns.iter().all(|r| r.is_finite() && *r < 0.0));
        assert_eq!(d.checkpoints, [0, 2]);
        let eval = d.evals.get(&2).unwrap();
        assert_eq!(eval.episodes, 2);
        assert!(
            eval.failures.is_some(),
            "navigation has a failure breakdown"
        );
        // The fresh evaluation is `eval` with the run's own fresh seed: the same command by
        // hand writes the same bytes, and its seed is neither the paper's nor another run's.
        assert_eq!(d.fresh_evals.get(&2).unwrap().episodes, 3);
        let seed = host_trainer::eval::fresh_eval_seed(d.seed, 2);
        assert_ne!(seed, host_trainer::eval::PAPER_EVAL_SEED);
        let written = rundir::fresh_eval_path(&d.dir, 2, seed);
        let by_hand = root.join(format!("{}-fresh-by-hand.json", d.name));
        let status = Command::new(exe)
            .arg("eval")
            .arg(&d.dir)
            .args([
                "--checkpoint",
                "2",
                "--episodes",
                "3",
                "--seed",
                &seed.to_string(),
            ])
            .arg("--out")
            .arg(&by_hand)
            .status()
            .unwrap();
        assert!(status.success());
        let sweep_bytes = std::fs::read(&written).unwrap();
        assert_eq!(sweep_bytes, std::fs::read(&by_hand).unwrap());
        // `eval --fresh` finds that seed and that file itself.
        std::fs::remove_file(&written).unwrap();
        let status = Command::new(exe)
            .arg("eval")
            .arg(&d.dir)
            .args(["--checkpoint", "2", "--episodes", "3", "--fresh"])
            .status()
            .unwrap();
        assert!(status.success());
        assert_eq!(std::fs::read(&written).unwrap(), sweep_bytes);
    }
    let mambpo = data.iter().find(|d| d.algo == Algo::Mambpo).unwrap();
    assert!(
        mambpo.model_quality.contains_key(&0),
        "model R² logged at checkpoint 0"
    );
    assert!(mambpo.model_quality[&0].bias.is_some());
    // The last checkpoint has no learner call after it: the finished run measured it itself,
    // in a line of its own that adds no episode to the learning curve.
    assert!(
        mambpo.model_quality.contains_key(&2),
        "model R² of the final checkpoint: {:?}",
        mambpo.model_quality.keys()
    );
    assert!(mambpo.returns_gap_at.is_none());
    // That line is there once, with "episode": 2.
    let metrics = mambpo.dir.join("metrics.jsonl");
    let final_line = |text: &str| -> Vec<String> {
        text.lines()
            .filter(|l| {
                let v: serde_json::Value = serde_json::from_str(l).unwrap();
                v["episode"] == 2
            })
            .map(str::to_owned)
            .collect()
    };
    let before = std::fs::read_to_string(&metrics).unwrap();
    assert_eq!(final_line(&before).len(), 1, "{before}");
    // Resuming the finished run has nothing to train: exit 2, and the log stays as it is.
    let status = Command::new(exe)
        .args(["train", "--resume", "--out"])
        .arg(&mambpo.dir)
        .status()
        .unwrap();
    assert_eq!(status.code(), Some(2));
    assert_eq!(std::fs::read_to_string(&metrics).unwrap(), before);

    let report_dir = root.join("report");
    let status = Command::new(exe)
        .args(["report", runs_dir.to_str().unwrap(), "--out"])
        .arg(&report_dir)
        .status()
        .unwrap();
    assert!(status.success());
    let r = report::build(data).unwrap();
    for e in r.table1.iter().filter(|e| e.episodes == 2) {
        let fresh = e
            .fresh
            .as_ref()
            .expect("a fresh cell at the evaluated checkpoint");
        assert_eq!((fresh.runs, fresh.episodes), (1, 3));
    }
    assert_eq!(r.efficiency.len(), 1);
    assert_eq!(r.efficiency[0].result.reference_episodes, 2);
    let summary = std::fs::read_to_string(report_dir.join("SUMMARY.md")).unwrap();
    // The tiny settings differ from the paper's, so they label the groups and no paper value
    // is put next to them.
    let variant = "batch_size=16, checkpoint_every=2, real_rows=2, warmup_calls=30";
    assert_eq!(r.groups[1].key.variant, variant);
    assert!(
        summary.contains(&format!("| spread | MASAC (1 step) [{variant}] | 2 | ")),
        "{summary}"
    );
    assert!(report_dir.join("fig5_spread.svg").is_file());

    // Bad input exits 2 with the problem named.
    let out = Command::new(exe)
        .args(["report", root.join("nothing").to_str().unwrap(), "--out"])
        .arg(&report_dir)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("nothing"));
    let _ = std::fs::remove_dir_all(&root);
}

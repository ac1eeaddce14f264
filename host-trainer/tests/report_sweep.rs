//! Manifest expansion, the skip/resume decision and the process pool.

use std::path::Path;
use std::sync::atomic::AtomicBool;

use host_trainer::lab::experiments::manifest::{command_line, Algorithm, Manifest, ManifestError};
use host_trainer::lab::experiments::rundir;
use host_trainer::lab::experiments::sweep::{self, RunOutcome, RunState};

mod common;
use common::scratch;

fn manifest_text(runs_dir: &Path) -> String {
    format!(
        r#"
name = "tiny"
runs_dir = "{}"

[[group]]
algorithm = "mambpo"
grad_steps = 10
scenarios = ["spread", "tag"]
seeds = [0, 1]
episodes = 4
[group.overrides]
warmup_calls = 30
model_ensemble = 2

[[group]]
algorithm = "masac"
grad_steps = 1
scenarios = ["tag"]
seeds = [3]
episodes = 4
"#,
        runs_dir.display()
    )
}

#[test]
fn groups_expand_in_order_with_their_own_directories() {
    let m = Manifest::parse(&manifest_text(Path::new("out/runs"))).unwrap();
    let runs = m.runs().unwrap();
    let names: Vec<&str> = runs.iter().map(|r| r.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "spread-mambpo-g10-s0",
            "spread-mambpo-g10-s1",
            "tag-mambpo-g10-s0",
            "tag-mambpo-g10-s1",
            "tag-masac-g1-s3"
        ]
    );
    assert_eq!(runs[4].algorithm, Algorithm::Masac);
    assert_eq!(runs[0].dir, Path::new("out/runs/spread-mambpo-g10-s0"));
    assert_eq!(
        command_line("host-trainer", &runs[0].train_args(false)),
        "host-trainer train --algo mambpo --grad-steps 10 --scenario spread --seed 0 \
         --episodes 4 --out out/runs/spread-mambpo-g10-s0 --set model_ensemble=2 \
         --set warmup_calls=30"
    );
    assert!(runs[4].train_args(true).ends_with(&["--resume".to_owned()]));
}

#[test]
fn bad_manifests_name_the_problem() {
    let err = |text: &str| Manifest::parse(text).and_then(|m| m.runs()).unwrap_err();
    let base = "name = \"x\"\nruns_dir = \"r\"\n[[group]]\nalgorithm = \"masac\"\ngrad_steps = 1\nseeds = [0]\nepisodes = 5\n";
    let e = err(&format!("{base}scenarios = [\"push\"]\n"));
    assert!(e.to_string().contains("push"), "{e}");
    let e = err(&base
        .replace("algorithm = \"masac\"", "algorithm = \"ppo\"")
        .replace("seeds", "scenarios = [\"tag\"]\nseeds"));
    assert!(matches!(e, ManifestError::Parse { .. }), "{e}");
    let e = err(&format!("{base}scenarios = [\"tag\"]\nepsiodes = 3\n"));
    assert!(e.to_string().contains("epsiodes"), "{e}");
    let e = err(&base
        .replace("episodes = 5", "episodes = 0")
        .replace("seeds", "scenarios = [\"tag\"]\nseeds"));
    assert!(e.to_string().contains("episodes"), "{e}");
    let e = err(&format!("{base}scenarios = [\"tag\", \"tag\"]\n"));
    assert!(
        matches!(e, ManifestError::Duplicate(ref n) if n == "tag-masac-g1-s0"),
        "{e}"
    );
    let e = err("name = \"x\"\nruns_dir = \"r\"\n");
    assert!(matches!(e, ManifestError::Empty));
    let missing = Manifest::load(Path::new("/nonexistent/manifest.toml")).unwrap_err();
    assert!(missing.to_string().contains("/nonexistent/manifest.toml"));
}

#[test]
fn run_state_fresh_resume_complete() {
    let root = scratch("sweep-state");
    let m = Manifest::parse(&manifest_text(&root)).unwrap();
    let runs = m.runs().unwrap();
    let run = &runs[0];
    assert_eq!(sweep::run_state(run).unwrap(), RunState::Fresh);

    // A directory with a config and two logged episodes but no checkpoint: start again.
    std::fs::create_dir_all(run.dir.join(rundir::CHECKPOINT_DIR)).unwrap();
    std::fs::write(run.dir.join(rundir::CONFIG_FILE), "episodes = 4\n").unwrap();
    let line = |e: u32| format!("{{\"episode\":{e},\"charts/episodic_return\":-1.5}}\n");
    std::fs::write(run.dir.join(rundir::METRICS_FILE), line(0) + &line(1)).unwrap();
    assert_eq!(sweep::run_state(run).unwrap(), RunState::Fresh);

    // A policy checkpoint after 2 episodes, but no resume state: still from the start.
    std::fs::write(
        run.dir.join(rundir::CHECKPOINT_DIR).join("ep_000002.ckpt"),
        b"x",
    )
    .unwrap();
    assert_eq!(sweep::run_state(run).unwrap(), RunState::Fresh);
    // With the resume state: resume from it.
    std::fs::write(run.dir.join(rundir::RESUME_STATE), b"x").unwrap();
    assert_eq!(
        sweep::run_state(run).unwrap(),
        RunState::Resume {
            checkpoint_episodes: 2
        }
    );

    // All 4 episodes logged: skip.
    std::fs::write(
        run.dir.join(rundir::METRICS_FILE),
        line(0) + &line(1) + &line(2) + &line(3),
    )
    .unwrap();
    assert_eq!(sweep::run_state(run).unwrap(), RunState::Complete);

    let planned = sweep::plan(&runs).unwrap();
    assert!(
        planned[0].is_done(),
        "4-episode runs have no Table 1 checkpoint to evaluate"
    );
    assert!(planned[0].commands().is_empty());
    assert_eq!(planned[1].state, RunState::Fresh);
    let one = sweep::select_index(planned.clone(), 4).unwrap();
    assert_eq!(one[0].spec.name, "tag-masac-g1-s3");
    assert!(sweep::select_index(planned, 5).is_err());
    let _ = std::fs::remove_dir_all(&root);
}

#[cfg(unix)]
#[test]
fn pool_runs_every_incomplete_run_once_and_reports_failures() {
    let root = scratch("sweep-pool");
    let m = Manifest::parse(&manifest_text(&root)).unwrap();
    let runs = m.runs().unwrap();
    let planned = sweep::plan(&runs).unwrap();
    // `echo` stands in for the trainer: each run's log then holds exactly its own arguments.
    let report = sweep::execute(
        Path::new("echo"),
        &planned,
        2,
        &|_| {},
        &AtomicBool::new(false),
    )
    .unwrap();
    assert_eq!(report.outcomes.len(), 5);
    // `echo` exits 0 but trains nothing: each run is reported as interrupted, not as done.
    assert!(report
        .outcomes
        .iter()
        .all(|(_, o)| matches!(o, RunOutcome::Incomplete)));
    assert_eq!(report.failures().len(), 5);
    for run in &runs {
        let log = std::fs::read_to_string(run.dir.join("sweep.log")).unwrap();
        assert_eq!(log.trim_end(), run.train_args(false).join(" "));
    }
    let report = sweep::execute(
        Path::new("false"),
        &planned[..2],
        3,
        &|_| {},
        &AtomicBool::new(false),
    )
    .unwrap();
    assert_eq!(
        report.failures(),
        ["spread-mambpo-g10-s0", "spread-mambpo-g10-s1"]
    );
    let report = sweep::execute(
        Path::new("/nonexistent/trainer"),
        &planned[..1],
        1,
        &|_| {},
        &AtomicBool::new(false),
    )
    .unwrap();
    assert!(matches!(report.outcomes[0].1, RunOutcome::NotStarted(_)));
    assert!(sweep::execute(
        Path::new("echo"),
        &planned,
        0,
        &|_| {},
        &AtomicBool::new(false)
    )
    .is_err());
    // After Ctrl-C (stop set) nothing new is started.
    let stopped = sweep::execute(
        Path::new("echo"),
        &planned,
        2,
        &|_| {},
        &AtomicBool::new(true),
    );
    assert!(stopped.unwrap().outcomes.is_empty());
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn evaluations_follow_training_and_are_skipped_once_written() {
    let root = scratch("sweep-evals");
    let text = format!(
        "name = \"e\"\nruns_dir = \"{}\"\n[[group]]\nalgorithm = \"masac\"\ngrad_steps = 1\n\
         scenarios = [\"spread\"]\nseeds = [0]\nepisodes = 6\neval_checkpoints = [2, 6]\n\
         eval_episodes = 5\n[group.overrides]\ncheckpoint_every = 2\n",
        root.display()
    );
    let runs = Manifest::parse(&text).unwrap().runs().unwrap();
    let run = &runs[0];
    assert_eq!(run.eval_checkpoints, [2, 6]);
    let dir = run.dir.display().to_string();
    let planned = sweep::plan(&runs).unwrap();
    let cmds = planned[0].commands();
    assert_eq!(cmds.len(), 3, "train, then two evaluations");
    assert_eq!(cmds[0][0], "train");
    assert_eq!(
        cmds[2],
        ["eval", &dir, "--checkpoint", "6", "--episodes", "5"]
    );

    // Trained, one evaluation present: only the other one is left.
    std::fs::create_dir_all(run.dir.join(rundir::EVAL_DIR)).unwrap();
    let line = |e: u32| format!("{{\"episode\":{e},\"charts/episodic_return\":-1.5}}\n");
    let metrics: String = (0..6).map(line).collect();
    std::fs::write(run.dir.join(rundir::METRICS_FILE), metrics).unwrap();
    std::fs::write(
        run.dir
            .join(rundir::EVAL_DIR)
            .join("ep_000002_seed_1000000.json"),
        "{}",
    )
    .unwrap();
    let planned = sweep::plan(&runs).unwrap();
    assert_eq!(planned[0].state, RunState::Complete);
    assert_eq!(
        planned[0].commands(),
        [["eval", &dir, "--checkpoint", "6", "--episodes", "5"]]
    );
    std::fs::write(
        run.dir.join(rundir::EVAL_DIR).join("ep_000006_seed_7.json"),
        "{}",
    )
    .unwrap();
    assert!(sweep::plan(&runs).unwrap()[0].is_done());

    // The default evaluation checkpoints are Table 1's, as far as the run goes.
    let full =
        "name = \"f\"\nruns_dir = \"r\"\n[[group]]\nalgorithm = \"mambpo\"\ngrad_steps = 10\n\
                scenarios = [\"tag\"]\nseeds = [0]\nepisodes = 5002\n";
    let runs = Manifest::parse(full).unwrap().runs().unwrap();
    assert_eq!(runs[0].eval_checkpoints, [1250, 2500, 5000]);
    assert_eq!(runs[0].eval_episodes, 250);
    let short = full.replace("5002", "2000");
    assert_eq!(
        Manifest::parse(&short).unwrap().runs().unwrap()[0].eval_checkpoints,
        [1250]
    );
    // A checkpoint the run never writes is rejected up front.
    let bad = full.replace(
        "episodes = 5002",
        "episodes = 5002\neval_checkpoints = [1000, 1300]",
    );
    let e = Manifest::parse(&bad)
        .unwrap()
        .runs()
        .unwrap_err()
        .to_string();
    assert!(e.contains("1300"), "{e}");
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn fresh_evaluations_get_a_seed_per_run_and_checkpoint_and_a_directory_of_their_own() {
    let root = scratch("sweep-fresh");
    let text = format!(
        "name = \"f\"\nruns_dir = \"{}\"\n[[group]]\nalgorithm = \"masac\"\ngrad_steps = 1\n\
         scenarios = [\"spread\"]\nseeds = [3, 4]\nepisodes = 6\neval_checkpoints = [2, 6]\n\
         fresh_eval_episodes = 1000\n[group.overrides]\ncheckpoint_every = 2\n",
        root.display()
    );
    let runs = Manifest::parse(&text).unwrap().runs().unwrap();
    let planned = sweep::plan(&runs).unwrap();
    let cmds = planned[0].commands();
    assert_eq!(
        cmds.len(),
        5,
        "train, two evaluations, two fresh ones: {cmds:?}"
    );
    let dir = runs[0].dir.display().to_string();
    let seed = host_trainer::eval::fresh_eval_seed(3, 6);
    let out = runs[0]
        .dir
        .join("eval")
        .join("fresh")
        .join(format!("ep_000006_seed_{seed}.json"));
    assert_eq!(
        cmds[4],
        [
            "eval",
            &dir,
            "--checkpoint",
            "6",
            "--episodes",
            "1000",
            "--seed",
            &seed.to_string(),
            "--out",
            &out.display().to_string()
        ]
    );
    // Seeds differ between runs and checkpoints, and none is the paper's fixed set.
    let seeds: std::collections::BTreeSet<u64> = [(3, 2), (3, 6), (4, 2), (4, 6), (2, 3)]
        .iter()
        .map(|&(s, k)| host_trainer::eval::fresh_eval_seed(s, k))
        .collect();
    assert_eq!(seeds.len(), 5);
    assert!(!seeds.contains(&host_trainer::eval::PAPER_EVAL_SEED));
    // A fixed evaluation does not count as a fresh one, nor the reverse.
    std::fs::create_dir_all(rundir::fresh_eval_dir(&runs[0].dir)).unwrap();
    std::fs::write(out, "{}").unwrap();
    let p = &sweep::plan(&runs).unwrap()[0];
    assert_eq!(p.pending_evals, [2, 6]);
    assert_eq!(p.pending_fresh_evals, [2]);
    assert!(sweep::describe(p).contains("2 evaluation(s), 1 on fresh episodes"));
    // Zero fresh episodes is a mistake, not "none".
    let zero = text.replace("fresh_eval_episodes = 1000", "fresh_eval_episodes = 0");
    let e = Manifest::parse(&zero)
        .unwrap()
        .runs()
        .unwrap_err()
        .to_string();
    assert!(e.contains("fresh_eval_episodes"), "{e}");
    let _ = std::fs::remove_dir_all(&root);
}

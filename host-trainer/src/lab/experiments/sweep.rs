//! Running a manifest: decide per run whether it is done, resumable or new, then run the
//! remaining ones as independent child processes, a fixed number at a time.
//!
//! Each run is a separate `host-trainer train` process writing only to its own directory, so runs
//! cannot disturb each other and any one of them can be rerun alone (or on a cluster, one per job)
//! with the identical command. After training, each of the run's evaluation checkpoints that has
//! no evaluation file yet is evaluated with `host-trainer eval`. A child's stdout and stderr are
//! appended to `<run dir>/sweep.log`.

use std::fs::OpenOptions;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;

use thiserror::Error;

use super::manifest::{command_line, RunSpec};
use super::rundir::{self, RunDirError};

/// What a run directory says about a run of the manifest.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RunState {
    /// The run has trained all its episodes; nothing to do.
    Complete,
    /// The run stopped part-way; it continues from its newest checkpoint with `--resume`.
    Resume {
        /// Episodes covered by the newest checkpoint.
        checkpoint_episodes: u32,
    },
    /// Nothing usable yet (no directory, or no checkpoint); train from the start.
    Fresh,
}

/// A run together with what the sweep will do about it.
#[derive(Debug, Clone)]
pub struct PlannedRun {
    /// The run.
    pub spec: RunSpec,
    /// Its training state on disk when the plan was made.
    pub state: RunState,
    /// Evaluation checkpoints that have no evaluation file yet.
    pub pending_evals: Vec<u64>,
    /// Evaluation checkpoints that have no fresh evaluation file yet (empty when the run has
    /// no fresh evaluations).
    pub pending_fresh_evals: Vec<u64>,
}

impl PlannedRun {
    /// The commands still to run, in order (training first, then each pending evaluation);
    /// empty when the run is complete and evaluated.
    pub fn commands(&self) -> Vec<Vec<String>> {
        let mut out = Vec::new();
        match self.state {
            RunState::Complete => {}
            RunState::Resume { .. } => out.push(self.spec.train_args(true)),
            RunState::Fresh => out.push(self.spec.train_args(false)),
        }
        out.extend(self.pending_evals.iter().map(|&k| self.spec.eval_args(k)));
        out.extend(
            self.pending_fresh_evals
                .iter()
                .filter_map(|&k| self.spec.fresh_eval_args(k)),
        );
        out
    }

    /// True when nothing is left to do.
    pub fn is_done(&self) -> bool {
        self.state == RunState::Complete
            && self.pending_evals.is_empty()
            && self.pending_fresh_evals.is_empty()
    }
}

/// Why a sweep could not be planned or run.
#[derive(Debug, Error)]
pub enum SweepError {
    /// A run directory exists but cannot be interpreted.
    #[error("run {run}: {source}")]
    RunDir {
        /// Run name.
        run: String,
        /// What is wrong with the directory.
        source: RunDirError,
    },
    /// `--jobs 0`.
    #[error("--jobs must be at least 1")]
    ZeroJobs,
    /// A run index (for one-run-per-job schedulers) is past the end of the manifest.
    #[error("run index {index} is out of range: the manifest has {runs} runs (0..{runs})")]
    IndexOutOfRange {
        /// The requested index.
        index: usize,
        /// Number of runs in the manifest.
        runs: usize,
    },
}

/// Looks at each run's directory and decides what to do with it.
pub fn plan(runs: &[RunSpec]) -> Result<Vec<PlannedRun>, SweepError> {
    runs.iter()
        .map(|spec| {
            let state = run_state(spec).map_err(|source| SweepError::RunDir {
                run: spec.name.clone(),
                source,
            })?;
            let pending_evals = spec
                .eval_checkpoints
                .iter()
                .copied()
                .filter(|&k| !rundir::has_eval(&spec.dir, k))
                .collect();
            let pending_fresh_evals = if spec.fresh_eval_episodes == 0 {
                Vec::new()
            } else {
                spec.eval_checkpoints
                    .iter()
                    .copied()
                    .filter(|&k| !rundir::has_fresh_eval(&spec.dir, k))
                    .collect()
            };
            Ok(PlannedRun {
                spec: spec.clone(),
                state,
                pending_evals,
                pending_fresh_evals,
            })
        })
        .collect()
}

/// The state of one run on disk.
///
/// Complete when its metrics hold a return for each of its `episodes`; resumable when it has a
/// policy checkpoint and the trainer's `resume.state`; fresh otherwise (a directory with logged
/// episodes but nothing to resume from is trained again from the start, which the trainer's
/// metrics writer handles by rewriting the log).
pub fn run_state(spec: &RunSpec) -> Result<RunState, RunDirError> {
    if !spec.dir.exists() {
        return Ok(RunState::Fresh);
    }
    let progress = rundir::progress(&spec.dir)?;
    if progress.episodes_logged >= spec.episodes {
        return Ok(RunState::Complete);
    }
    Ok(match progress.newest_checkpoint {
        Some(checkpoint_episodes) if progress.resumable => RunState::Resume {
            checkpoint_episodes,
        },
        _ => RunState::Fresh,
    })
}

/// How one child process ended.
#[derive(Debug)]
pub enum RunOutcome {
    /// It exited; the status says whether successfully.
    Exited(ExitStatus),
    /// It could not be started (or its log could not be opened).
    NotStarted(String),
    /// Training exited successfully but the run is not complete (the trainer was interrupted,
    /// e.g. by Ctrl-C, and wrote a checkpoint); its evaluations were not run.
    Incomplete,
}

/// The result of [`execute`]: one entry per run that was started, in manifest order.
#[derive(Debug)]
pub struct SweepReport {
    /// Run name and how its process ended.
    pub outcomes: Vec<(String, RunOutcome)>,
}

impl SweepReport {
    /// Names of runs whose process failed or did not start.
    pub fn failures(&self) -> Vec<&str> {
        self.outcomes
            .iter()
            .filter(|(_, o)| !matches!(o, RunOutcome::Exited(s) if s.success()))
            .map(|(n, _)| n.as_str())
            .collect()
    }
}

/// Runs every incomplete run of `planned` as `program <args>`, at most `jobs` at a time.
///
/// `progress` receives one line per start and per finish (it may be called from several
/// threads). A failing run does not stop the others; the report lists it. Once `stop` is set
/// (Ctrl-C), no further command is started; running children are waited for (they receive the
/// terminal's Ctrl-C themselves and write a checkpoint).
pub fn execute(
    program: &Path,
    planned: &[PlannedRun],
    jobs: usize,
    progress: &(dyn Fn(&str) + Sync),
    stop: &AtomicBool,
) -> Result<SweepReport, SweepError> {
    if jobs == 0 {
        return Err(SweepError::ZeroJobs);
    }
    let todo: Vec<(usize, &PlannedRun, Vec<Vec<String>>)> = planned
        .iter()
        .enumerate()
        .filter(|(_, p)| !p.is_done())
        .map(|(i, p)| (i, p, p.commands()))
        .collect();
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<(usize, String, RunOutcome)>> = Mutex::new(Vec::new());
    let program_name = program.display().to_string();
    std::thread::scope(|scope| {
        for _ in 0..jobs.min(todo.len()) {
            scope.spawn(|| loop {
                let k = next.fetch_add(1, Ordering::SeqCst);
                let Some((index, run, commands)) = todo.get(k) else {
                    break;
                };
                if stop.load(Ordering::SeqCst) {
                    break;
                }
                let mut outcome = RunOutcome::NotStarted("no commands".into());
                for args in commands {
                    if stop.load(Ordering::SeqCst) {
                        outcome = RunOutcome::Incomplete;
                        break;
                    }
                    progress(&format!(
                        "start  {} ({}): {}",
                        run.spec.name,
                        describe(run),
                        command_line(&program_name, args)
                    ));
                    outcome = run_child(program, &run.spec.dir, args);
                    // Evaluating a run whose training failed would only add a second error.
                    if !matches!(outcome, RunOutcome::Exited(s) if s.success()) {
                        break;
                    }
                    let trained = args.first().map(String::as_str) == Some("train");
                    if trained && !matches!(run_state(&run.spec), Ok(RunState::Complete)) {
                        outcome = RunOutcome::Incomplete;
                        break;
                    }
                }
                progress(&format!(
                    "finish {}: {}",
                    run.spec.name,
                    describe_outcome(&outcome)
                ));
                results
                    .lock()
                    .unwrap_or_else(|poisoned| poisoned.into_inner())
                    .push((*index, run.spec.name.clone(), outcome));
            });
        }
    });
    let mut results = results
        .into_inner()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    results.sort_by_key(|(i, _, _)| *i);
    Ok(SweepReport {
        outcomes: results.into_iter().map(|(_, n, o)| (n, o)).collect(),
    })
}

/// Selects the single run at `index` (for schedulers that start one job per run); works on
/// the manifest's runs before planning (so one job reads no other run's directory) as on
/// planned runs.
pub fn select_index<T>(runs: Vec<T>, index: usize) -> Result<Vec<T>, SweepError> {
    let count = runs.len();
    runs.into_iter()
        .nth(index)
        .map(|p| vec![p])
        .ok_or(SweepError::IndexOutOfRange { index, runs: count })
}

fn run_child(program: &Path, dir: &PathBuf, args: &[String]) -> RunOutcome {
    if let Err(e) = std::fs::create_dir_all(dir) {
        return RunOutcome::NotStarted(format!("cannot create {}: {e}", dir.display()));
    }
    let log_path = dir.join("sweep.log");
    let log = match OpenOptions::new().create(true).append(true).open(&log_path) {
        Ok(f) => f,
        Err(e) => {
            return RunOutcome::NotStarted(format!("cannot open {}: {e}", log_path.display()))
        }
    };
    let log_err = match log.try_clone() {
        Ok(f) => f,
        Err(e) => return RunOutcome::NotStarted(format!("cannot share log handle: {e}")),
    };
    match Command::new(program)
        .args(args)
        .stdin(Stdio::null())
        .stdout(log)
        .stderr(log_err)
        .status()
    {
        Ok(status) => RunOutcome::Exited(status),
        Err(e) => RunOutcome::NotStarted(format!("cannot start {}: {e}", program.display())),
    }
}

/// A short description of what the sweep does with a run, for progress lines and dry runs.
pub fn describe(run: &PlannedRun) -> String {
    let train = match run.state {
        RunState::Complete => "trained".to_owned(),
        RunState::Resume {
            checkpoint_episodes,
        } => format!("resume from checkpoint at episode {checkpoint_episodes}"),
        RunState::Fresh => "new".to_owned(),
    };
    if run.is_done() {
        return "complete, skipped".to_owned();
    }
    let mut todo = Vec::new();
    if !run.pending_evals.is_empty() {
        todo.push(format!("{} evaluation(s)", run.pending_evals.len()));
    }
    if !run.pending_fresh_evals.is_empty() {
        todo.push(format!(
            "{} on fresh episodes",
            run.pending_fresh_evals.len()
        ));
    }
    if todo.is_empty() {
        train
    } else {
        format!("{train}; {} to do", todo.join(", "))
    }
}

fn describe_outcome(outcome: &RunOutcome) -> String {
    match outcome {
        RunOutcome::Exited(s) if s.success() => "ok".to_owned(),
        RunOutcome::Exited(s) => format!("FAILED ({s}); see its sweep.log"),
        RunOutcome::NotStarted(e) => format!("NOT STARTED: {e}"),
        RunOutcome::Incomplete => {
            "INTERRUPTED: training stopped early; rerun the sweep to resume".to_owned()
        }
    }
}

//! The `sweep` and `report` subcommands: argument structs and their drivers, so that `main.rs`
//! only dispatches. Errors are typed and carry the exit status the binary should use.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

use thiserror::Error;

use super::cost;
use super::manifest::{command_line, Manifest, ManifestError};
use super::report::{self, Provenance, ReportError};
use super::rundir::{self, RunDirError};
use super::sweep::{self, describe, PlannedRun, SweepError, SweepReport};
use crate::run::progress::Progress;

/// Arguments of `host-trainer sweep`.
#[derive(clap::Args, Debug)]
pub struct SweepArgs {
    /// The manifest (TOML): `runs_dir` and `[[group]]` entries.
    pub manifest: PathBuf,
    /// Runs at a time (default: the number of cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Print what would be done (skip / resume / new, with each command) and run nothing.
    #[arg(long)]
    pub dry_run: bool,
    /// Print one shell command line per incomplete run (training and evaluations joined with
    /// `&&`) and nothing else, for a cluster scheduler.
    #[arg(long, conflicts_with = "dry_run")]
    pub print_commands: bool,
    /// Only the run at this 0-based position in the manifest (one run per scheduler job, e.g.
    /// `--index $SLURM_ARRAY_TASK_ID`).
    #[arg(long)]
    pub index: Option<usize>,
    /// The trainer binary to start (default: this executable).
    #[arg(long)]
    pub trainer: Option<PathBuf>,
    /// Print what the manifest costs from these `host-trainer bench --json` files (with
    /// `--jobs` runs at a time) and run nothing.
    #[arg(long, num_args = 1.., value_name = "BENCH_JSON")]
    pub estimate: Vec<PathBuf>,
}

/// Arguments of `host-trainer report`.
#[derive(clap::Args, Debug)]
pub struct ReportArgs {
    /// Run directories, or directories that contain run directories.
    #[arg(required = true)]
    pub runs: Vec<PathBuf>,
    /// Output directory for SUMMARY.md, report.json and the SVG figures.
    #[arg(long)]
    pub out: PathBuf,
}

/// A failed subcommand, with the exit status it maps to.
#[derive(Debug, Error)]
pub enum CliError {
    /// Bad manifest, bad flags or unreadable/malformed run directories (exit status 2).
    #[error("{0}")]
    Input(String),
    /// Some runs of the sweep failed, or output could not be written (exit status 1).
    #[error("{0}")]
    Failed(String),
}

impl CliError {
    /// The process exit status for this error.
    pub fn exit_status(&self) -> u8 {
        match self {
            CliError::Input(_) => 2,
            CliError::Failed(_) => 1,
        }
    }
}

impl From<ManifestError> for CliError {
    fn from(e: ManifestError) -> Self {
        CliError::Input(e.to_string())
    }
}

impl From<SweepError> for CliError {
    fn from(e: SweepError) -> Self {
        CliError::Input(e.to_string())
    }
}

impl From<RunDirError> for CliError {
    fn from(e: RunDirError) -> Self {
        CliError::Input(e.to_string())
    }
}

impl From<ReportError> for CliError {
    fn from(e: ReportError) -> Self {
        match e {
            ReportError::Write { .. } => CliError::Failed(e.to_string()),
            other => CliError::Input(other.to_string()),
        }
    }
}

/// Runs `host-trainer sweep`.
pub fn sweep(args: &SweepArgs) -> Result<(), CliError> {
    let manifest = Manifest::load(&args.manifest)?;
    let runs = manifest.runs()?;
    if !args.estimate.is_empty() {
        let jobs = args.jobs.unwrap_or_else(default_jobs);
        return print_listing(&estimate_text(&manifest.name, &runs, &args.estimate, jobs)?);
    }
    // One scheduler job plans only its own run: the other runs' directories, being written
    // by other jobs (or damaged), are none of its business.
    let runs = match args.index {
        Some(i) => sweep::select_index(runs, i)?,
        None => runs,
    };
    let planned = sweep::plan(&runs)?;
    let program = match &args.trainer {
        Some(p) => p.clone(),
        None => std::env::current_exe()
            .map_err(|e| CliError::Input(format!("cannot locate this executable: {e}")))?,
    };
    let program_name = display_program(&program, args.trainer.is_some());
    if args.print_commands {
        let mut text = String::new();
        for p in planned.iter().filter(|p| !p.is_done()) {
            let chain: Vec<String> = p
                .commands()
                .iter()
                .map(|a| command_line(&program_name, a))
                .collect();
            text += &chain.join(" && ");
            text.push('\n');
        }
        return print_listing(&text);
    }
    if args.dry_run {
        let mut text = String::new();
        for (i, p) in planned.iter().enumerate() {
            let index = args.index.unwrap_or(i);
            text += &format!("[{index}] {} ({})\n", p.spec.name, describe(p));
            for a in p.commands() {
                text += &format!("    {}\n", command_line(&program_name, &a));
            }
        }
        return print_listing(&text);
    }
    let jobs = args.jobs.unwrap_or_else(default_jobs);
    let skipped = planned.iter().filter(|p| p.is_done()).count();
    eprintln!(
        "sweep {}: {} runs, {skipped} already complete, {jobs} at a time",
        manifest.name,
        planned.len()
    );
    static STOP: AtomicBool = AtomicBool::new(false);
    // The trainers get the terminal's Ctrl-C (or the scheduler's SIGTERM, sent to every process
    // of the job) themselves and write a checkpoint; the sweep only
    // stops starting new work and waits for them, so the report below is complete.
    ctrlc::set_handler(|| {
        STOP.store(true, Ordering::SeqCst);
        eprintln!("stop signal: starting nothing new, waiting for running trainers to checkpoint");
    })
    .map_err(|e| CliError::Failed(format!("installing the Ctrl-C handler: {e}")))?;
    let report = execute_with_progress(&program, &planned, jobs, &STOP)?;
    let failed = report.failures();
    if failed.is_empty() {
        eprintln!(
            "sweep {}: all {} started runs succeeded",
            manifest.name,
            report.outcomes.len()
        );
        Ok(())
    } else {
        Err(CliError::Failed(format!(
            "{} of {} runs did not finish (failed or interrupted): {}",
            failed.len(),
            report.outcomes.len(),
            failed.join(", ")
        )))
    }
}

fn default_jobs() -> usize {
    std::thread::available_parallelism().map_or(1, usize::from)
}

/// The cost table of a manifest.
fn estimate_text(
    name: &str,
    runs: &[super::manifest::RunSpec],
    bench_files: &[PathBuf],
    jobs: usize,
) -> Result<String, CliError> {
    let figures = bench_files
        .iter()
        .map(|p| cost::read_bench(p))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| CliError::Input(e.to_string()))?;
    let est = cost::estimate(runs, &figures);
    let mut s = format!("cost of {name}: {} runs\n", runs.len());
    for r in &est.runs {
        match (&r.figure, r.hours) {
            (Some(f), Some(h)) => {
                s += &format!(
                    "  {:<24} {:>9} env steps x {:>8.1} ms = {:>7.1} h  ({}, {}{})\n",
                    r.run,
                    r.env_steps,
                    f.ms_per_env_step,
                    h,
                    f.device,
                    f.source.display(),
                    if r.other_scenario {
                        ", measured on the other scenario"
                    } else {
                        ""
                    }
                )
            }
            _ => {
                s += &format!(
                    "  {:<24} {:>9} env steps: no matching benchmark\n",
                    r.run, r.env_steps
                )
            }
        }
    }
    s += &format!(
        "total {:.1} core-hours; with {jobs} at a time about {:.1} h ({:.1} days) wall clock{}\n",
        est.total_hours,
        est.wall_hours(jobs),
        est.wall_hours(jobs) / 24.0,
        if est.unpriced > 0 {
            format!(", not counting {} unpriced runs", est.unpriced)
        } else {
            String::new()
        }
    );
    Ok(s)
}

/// Writes a listing to stdout; a reader that stops early (`| head`) is not an error.
fn print_listing(text: &str) -> Result<(), CliError> {
    use std::io::Write;
    match std::io::stdout().lock().write_all(text.as_bytes()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => {
            Err(CliError::Failed(format!("cannot write to stdout: {e}")))
        }
        _ => Ok(()),
    }
}

/// The program as printed in commands: `host-trainer` when it is this executable (the name a
/// user or scheduler has on its PATH), the given path otherwise.
fn display_program(program: &Path, explicit: bool) -> String {
    if explicit {
        program.display().to_string()
    } else {
        "host-trainer".to_owned()
    }
}

/// Runs `host-trainer report`; `command` and `commit` are recorded in the summary.
pub fn report(args: &ReportArgs, command: String, commit: Option<String>) -> Result<(), CliError> {
    let dirs = rundir::expand_run_dirs(&args.runs)?;
    let runs = dirs
        .iter()
        .map(|d| rundir::load(d))
        .collect::<Result<Vec<_>, _>>()?;
    let built = report::build(runs)?;
    let prov = Provenance {
        command,
        commit,
        run_dirs: dirs,
    };
    for path in report::write(&built, &args.out, &prov)? {
        println!("wrote {}", path.display());
    }
    for note in &built.notes {
        eprintln!("note: {note}");
    }
    Ok(())
}

/// [`sweep::execute`] with the sweep's progress: on a terminal, a bar over the training
/// episodes of every run still to train (rate and ETA), refreshed from the runs' metrics files
/// while the start and finish lines scroll above it; elsewhere those lines only.
fn execute_with_progress(
    program: &Path,
    planned: &[PlannedRun],
    jobs: usize,
    stop: &AtomicBool,
) -> Result<SweepReport, SweepError> {
    let training: Vec<&PlannedRun> = planned
        .iter()
        .filter(|p| p.state != sweep::RunState::Complete)
        .collect();
    let total: u64 = training.iter().map(|p| u64::from(p.spec.episodes)).sum();
    let mut counters: Vec<EpisodeCounter> = training
        .iter()
        .map(|p| EpisodeCounter::new(p.spec.dir.join(rundir::METRICS_FILE), p.spec.episodes))
        .collect();
    let mut episodes_done = || counters.iter_mut().map(EpisodeCounter::count).sum::<u64>();
    let progress = Progress::new(total, episodes_done(), "ep");
    let finished = AtomicBool::new(false);
    let report = std::thread::scope(|scope| {
        if progress.is_bar() {
            scope.spawn(|| {
                let mut ticks = 0u32;
                while !finished.load(Ordering::SeqCst) {
                    if ticks.is_multiple_of(20) {
                        let done = episodes_done();
                        progress.set(done, || format!("{} runs", training.len()));
                    }
                    ticks += 1;
                    std::thread::sleep(std::time::Duration::from_millis(100));
                }
            });
        }
        let report = sweep::execute(program, planned, jobs, &|line| progress.line(line), stop);
        finished.store(true, Ordering::SeqCst);
        report
    });
    progress.finish();
    report
}

/// Episodes a run has logged, counted from its `metrics.jsonl` incrementally: only the bytes
/// appended since the last count are read (a file that shrank, as a resumed run's does, is
/// counted again), so polling a long run costs almost nothing.
struct EpisodeCounter {
    path: PathBuf,
    cap: u64,
    offset: u64,
    lines: u64,
}

impl EpisodeCounter {
    fn new(path: PathBuf, episodes: u32) -> Self {
        EpisodeCounter {
            path,
            cap: u64::from(episodes),
            offset: 0,
            lines: 0,
        }
    }

    /// Lines logged so far (at most the run's episodes); 0 while the file does not exist.
    fn count(&mut self) -> u64 {
        use std::io::{Read, Seek, SeekFrom};
        let Ok(mut file) = std::fs::File::open(&self.path) else {
            return 0;
        };
        let len = file.metadata().map_or(0, |m| m.len());
        if len < self.offset {
            (self.offset, self.lines) = (0, 0);
        }
        if file.seek(SeekFrom::Start(self.offset)).is_ok() {
            let mut tail = Vec::new();
            if file.read_to_end(&mut tail).is_ok() {
                // Count only complete lines; a partly written last line is counted next time.
                let complete = tail.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
                self.lines += tail[..complete].iter().filter(|&&b| b == b'\n').count() as u64;
                self.offset += complete as u64;
            }
        }
        self.lines.min(self.cap)
    }
}

//! A training run on disk: run directory, checkpoints on the SPEC §4 schedule, metrics,
//! progress, Ctrl-C and resume.
//!
//! Run directory layout:
//! ```text
//! RUN/config.toml            resolved configuration (written first)
//! RUN/metrics.jsonl          one line per episode (see `metrics`); a MAMBPO run that ends on a
//!                            checkpoint adds one line with that checkpoint's R² only
//! RUN/checkpoints/ep_NNNNNN.ckpt   weights after NNNNNN episodes (every `checkpoint_every`,
//!                            plus the final or interrupted episode count)
//! RUN/resume.state           full state at the newest resume point (for --resume): every
//!                            checkpoint, and the first episode end after each
//!                            `resume_every_minutes` of wall time in between; only the
//!                            newest is kept
//! RUN/curve.svg              learning curve, written at the end (or by `host-trainer plot`)
//! ```

pub mod checkpoint;
pub mod metrics;
pub mod plot;
pub mod progress;

use crate::config::TrainConfig;
use crate::trainer::{ModelHook, TrainError, Trainer};
use checkpoint::{policy_file_name, PolicyCheckpoint};
use metrics::{episode_line, read_returns, MetricsWriter};
use plot::learning_curve_svg;
use progress::Progress;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Why a run could not start or continue.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// Bad input: the run directory, its files or the configuration (exit status 2).
    #[error("{0}")]
    Input(String),
    /// Training stopped (divergence, model failure) or writing failed mid-run.
    #[error("{0}")]
    Runtime(String),
}

/// How a run ended.
#[derive(Debug, Clone, PartialEq)]
pub enum RunEnd {
    /// All configured episodes are done.
    Finished {
        /// Episodes completed.
        episodes: u64,
    },
    /// Stopped by the stop flag (Ctrl-C) after a checkpoint.
    Interrupted {
        /// Episodes completed (and checkpointed).
        episodes: u64,
    },
}

/// Options of [`train_run`].
pub struct RunOptions<'a> {
    /// Run directory.
    pub out: PathBuf,
    /// Continue from `out/resume.state` instead of starting fresh.
    pub resume: bool,
    /// Set (e.g. by Ctrl-C) to stop after the current episode with a checkpoint.
    pub stop: &'a AtomicBool,
    /// Draw a progress bar with rate and ETA (else a plain line every `log_every` episodes).
    pub progress_bar: bool,
    /// Episodes between plain progress lines.
    pub log_every: u64,
    /// Builds the model hook for `algo = mambpo` from the config and per-agent obs dim.
    pub model_hook: Option<&'a ModelHookFactory>,
}

/// Builds a model hook from the configuration and the per-agent observation dimension.
pub type ModelHookFactory = dyn Fn(&TrainConfig, usize) -> Result<Box<dyn ModelHook>, String>;

/// Path of the resume state in a run directory.
pub fn resume_path(run: &Path) -> PathBuf {
    run.join("resume.state")
}

/// Path of the checkpoint directory.
pub fn checkpoint_dir(run: &Path) -> PathBuf {
    run.join("checkpoints")
}

/// Reads a run's saved configuration.
pub fn load_run_config(run: &Path) -> Result<TrainConfig, RunError> {
    let path = run.join("config.toml");
    TrainConfig::from_file(&path)
        .map_err(|e| RunError::Input(format!("{e} (is {} a run directory?)", run.display())))
}

fn write_policy_checkpoint(run: &Path, t: &Trainer) -> Result<(), RunError> {
    let ckpt = PolicyCheckpoint {
        config: t.cfg.clone(),
        episode: t.episode,
        actors: t.masac.agents.iter().map(|a| a.actor.clone()).collect(),
        critics: t.masac.agents.iter().map(|a| a.critics.clone()).collect(),
        log_alpha: t.masac.agents.iter().map(|a| a.log_alpha).collect(),
    };
    let path = checkpoint_dir(run).join(policy_file_name(t.episode));
    checkpoint::save_policy(&path, &ckpt).map_err(|e| RunError::Runtime(e.to_string()))
}

fn write_checkpoints(run: &Path, t: &Trainer, wall: f64) -> Result<(), RunError> {
    write_policy_checkpoint(run, t)?;
    write_resume_point(run, t, wall)
}

/// Replaces `resume.state` with the trainer's state now (atomically, so a kill during the
/// write leaves the previous resume point intact). The metrics lines up to this episode are
/// already flushed, so a resumed run keeps them and rewrites only what came after.
fn write_resume_point(run: &Path, t: &Trainer, wall: f64) -> Result<(), RunError> {
    checkpoint::save_state(&resume_path(run), &t.state(wall))
        .map_err(|e| RunError::Runtime(e.to_string()))
}

/// The last checkpoint's measurements (MAMBPO's R², when the run ends on a checkpoint) as a
/// metrics line of their own, `episode` = the episodes trained: the line the next episode would
/// carry them in. A resumed run drops this line with the rest of the lines from `episode` on and
/// measures again (same value: the measurement's streams depend on seed and episode only).
fn write_final_checkpoint_metrics(
    trainer: &Trainer,
    metrics: &mut MetricsWriter,
    episode: u64,
) -> Result<(), RunError> {
    let measured = trainer
        .final_checkpoint_metrics()
        .map_err(|e| RunError::Runtime(format!("checkpoint {episode}: {e}")))?;
    if measured.is_empty() {
        return Ok(());
    }
    let mut line = serde_json::Map::new();
    line.insert("episode".into(), episode.into());
    for (tag, v) in measured {
        line.insert(tag, v.into());
    }
    metrics
        .write(&serde_json::Value::Object(line))
        .map_err(|err| RunError::Runtime(format!("metrics.jsonl: {err}")))
}

/// Writes `RUN/curve.svg` from `RUN/metrics.jsonl`.
pub fn write_plot(run: &Path) -> Result<PathBuf, RunError> {
    let metrics = run.join("metrics.jsonl");
    let returns = read_returns(&metrics)
        .map_err(|e| RunError::Input(format!("{}: {e}", metrics.display())))?;
    let title = format!("{} — training return", run.display());
    let out = run.join("curve.svg");
    checkpoint::write_atomic(&out, learning_curve_svg(&title, &returns).as_bytes())
        .map_err(|e| RunError::Input(format!("{}: {e}", out.display())))?;
    Ok(out)
}

/// Runs (or resumes) training as configured, writing everything under `opts.out`.
pub fn train_run(cfg: TrainConfig, opts: &RunOptions<'_>) -> Result<RunEnd, RunError> {
    cfg.validate().map_err(|e| RunError::Input(e.to_string()))?;
    check_memory(&cfg)?;
    let run = opts.out.as_path();
    let mut trainer = if opts.resume {
        let state = checkpoint::load_state(&resume_path(run))
            .map_err(|e| RunError::Input(e.to_string()))?;
        if state.episode >= cfg.episodes {
            return Err(RunError::Input(format!(
                "{} has trained {} episodes already, so --episodes {} leaves nothing to do; give \
                 a larger --episodes to continue it",
                run.display(),
                state.episode,
                cfg.episodes
            )));
        }
        let mut t = Trainer::from_state(cfg.clone(), state.clone())
            .map_err(|e| RunError::Input(format!("{}: {e}", resume_path(run).display())))?;
        if let Some(make) = opts.model_hook {
            t.set_model_hook(make(&t.cfg, t.obs_dim()).map_err(RunError::Input)?);
            t.load_model_state(&state.model_state)
                .map_err(|e| RunError::Input(e.to_string()))?;
        }
        t
    } else {
        if resume_path(run).exists() || run.join("metrics.jsonl").exists() {
            return Err(RunError::Input(format!(
                "{} already holds a run; pass --resume to continue it or choose another --out",
                run.display()
            )));
        }
        let mut t = Trainer::new(cfg.clone()).map_err(|e| RunError::Input(e.to_string()))?;
        if let Some(make) = opts.model_hook {
            t.set_model_hook(make(&t.cfg, t.obs_dim()).map_err(RunError::Input)?);
        }
        t
    };
    std::fs::create_dir_all(checkpoint_dir(run)).map_err(|e| {
        RunError::Input(format!(
            "cannot create {}: {e}",
            checkpoint_dir(run).display()
        ))
    })?;
    checkpoint::write_atomic(&run.join("config.toml"), trainer.cfg.to_toml().as_bytes()).map_err(
        |e| {
            RunError::Input(format!(
                "cannot write {}: {e}",
                run.join("config.toml").display()
            ))
        },
    )?;
    let mut metrics = MetricsWriter::open(&run.join("metrics.jsonl"), trainer.episode)
        .map_err(|e| RunError::Input(format!("{}: {e}", run.join("metrics.jsonl").display())))?;

    let total = trainer.cfg.episodes;
    let progress = Progress::with_bar(opts.progress_bar, total, trainer.episode, "ep");
    // A resumed session starts exactly at its checkpoint, which is already on disk.
    let start_episode = trainer.episode;
    let started = Instant::now();
    let wall_before = trainer.wall_time_before_s;
    let wall = |t0: &Instant| wall_before + t0.elapsed().as_secs_f64();
    let mut recent: std::collections::VecDeque<f64> = Default::default();
    // Resume points by wall time, between the checkpoints: the state is the same whenever it
    // is saved (an episode boundary), so they change what a kill loses, not the results.
    let resume_every = (trainer.cfg.resume_every_minutes > 0.0)
        .then(|| Duration::from_secs_f64(trainer.cfg.resume_every_minutes * 60.0));
    let mut last_resume_point = Instant::now();
    let end = loop {
        let e = trainer.episode;
        let at_checkpoint = e % trainer.cfg.checkpoint_every == 0;
        if at_checkpoint && !(opts.resume && e == start_episode) {
            write_checkpoints(run, &trainer, wall(&started))?;
            last_resume_point = Instant::now();
        } else if !at_checkpoint
            && e < total
            && resume_every.is_some_and(|every| last_resume_point.elapsed() >= every)
        {
            write_resume_point(run, &trainer, wall(&started))?;
            last_resume_point = Instant::now();
        }
        if e >= total {
            if e % trainer.cfg.checkpoint_every != 0 {
                write_checkpoints(run, &trainer, wall(&started))?;
            }
            write_final_checkpoint_metrics(&trainer, &mut metrics, e)?;
            break RunEnd::Finished { episodes: e };
        }
        if opts.stop.load(Ordering::SeqCst) {
            write_checkpoints(run, &trainer, wall(&started))?;
            break RunEnd::Interrupted { episodes: e };
        }
        let t0 = Instant::now();
        let report = trainer.run_episode().map_err(|err| match err {
            TrainError::Divergence(d) => RunError::Runtime(format!(
                "training stopped: {d}; the last good checkpoint is kept in {}",
                checkpoint_dir(run).display()
            )),
            other => RunError::Runtime(format!("training stopped in episode {e}: {other}")),
        })?;
        let sps = trainer.episode_len() as f64 / t0.elapsed().as_secs_f64();
        metrics
            .write(&episode_line(&report, sps, wall(&started)))
            .map_err(|err| RunError::Runtime(format!("metrics.jsonl: {err}")))?;
        recent.push_back(report.ret);
        if recent.len() > 100 {
            recent.pop_front();
        }
        let mean_ret = recent.iter().sum::<f64>() / recent.len() as f64;
        let msg = format!(
            "{sps:6.0} steps/s  return(100) {mean_ret:8.2}  alpha {}",
            alpha_summary(&report.alpha)
        );
        if progress.is_bar() {
            progress.set(trainer.episode, || msg);
        } else if trainer.episode % opts.log_every == 0 || trainer.episode == total {
            println!("episode {}/{total}  {msg}", trainer.episode);
        }
    };
    progress.finish();
    write_plot(run)?;
    Ok(end)
}

/// Every agent's α for a small team, the range of them for a swarm.
fn alpha_summary(alpha: &[f32]) -> String {
    if alpha.len() <= 4 {
        let each: Vec<String> = alpha.iter().map(|a| format!("{a:.3}")).collect();
        return each.join(" ");
    }
    let lo = alpha.iter().copied().fold(f32::INFINITY, f32::min);
    let hi = alpha.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    format!("{lo:.3}..{hi:.3} ({} agents)", alpha.len())
}

/// Refuses a run that cannot fit in this machine's available memory before anything is
/// allocated or written, instead of letting the kernel kill it (a large swarm's replay buffer
/// under the full observation reaches tens of GiB).
fn check_memory(cfg: &TrainConfig) -> Result<(), RunError> {
    let est = crate::trainer::memory_estimate(cfg).map_err(|e| RunError::Input(e.to_string()))?;
    let Some(available) = available_memory() else {
        return Ok(());
    };
    if est.peak() <= available {
        return Ok(());
    }
    let gib = |b: u64| b as f64 / (1u64 << 30) as f64;
    Err(RunError::Input(format!(
        "this run needs about {:.1} GiB at its peak (replay buffer {:.1} GiB at buffer_capacity \
         = {}, counted three times for a resume point's copy; networks {:.1} GiB; batches {:.1} \
         GiB; world model {:.1} GiB), more than the {:.1} GiB this machine has available; lower \
         buffer_capacity or critic_hidden, or give the swarm the k_nearest observation",
        gib(est.peak()),
        gib(est.replay_buffer),
        cfg.buffer_capacity,
        gib(est.networks),
        gib(est.batches),
        gib(est.model),
        gib(available)
    )))
}

/// `MemAvailable` of `/proc/meminfo` in bytes; `None` where there is no such file.
fn available_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

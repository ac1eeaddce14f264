//! Reading a run directory written by `host-trainer train` and `host-trainer eval`.
//!
//! Layout read here (file names in one place, see the constants):
//! * `config.toml`: the resolved [`TrainConfig`] (scenario, algorithm, G, seed, episodes);
//! * `metrics.jsonl`: one JSON object per training episode with its `episode` index and
//!   namespaced tags as keys: `charts/episodic_return`, and for MAMBPO `model/r2_reward`,
//!   `model/r2_obs_mean` where the model was measured (`null` or absent elsewhere);
//! * `checkpoints/ep_NNNNNN.ckpt`: the policy after NNNNNN episodes; `resume.state` the full
//!   state to continue from the newest one;
//! * `eval/`: the deterministic evaluations, one JSON file per checkpoint.
//!
//! A resumed run rewrites the episodes after its checkpoint; should an episode still appear
//! twice, the later line wins, which is the value of the run that continued.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde_json::Value;
use thiserror::Error;

use crate::config::TrainConfig;

use super::aggregate::{EvalCounts, FailureCounts, SampleSummary};
use super::rundata::{variant_of, ModelQuality, RewardBias, RunData};

/// The resolved configuration of a run.
pub const CONFIG_FILE: &str = "config.toml";
/// The metrics log.
pub const METRICS_FILE: &str = "metrics.jsonl";
/// The checkpoint directory.
pub const CHECKPOINT_DIR: &str = "checkpoints";
/// The evaluation directory.
pub const EVAL_DIR: &str = "eval";

/// The fresh evaluations' directory, inside [`EVAL_DIR`] (SPEC §8: a seed per run and checkpoint).
pub const FRESH_EVAL_DIR: &str = "fresh";
/// The trainer's full resumable state (replay buffer, RNGs, optimisers) at the newest checkpoint.
pub const RESUME_STATE: &str = "resume.state";

/// Tag of the training-episode return.
pub const TAG_RETURN: &str = "charts/episodic_return";
pub use crate::mambpo::quality::{TAG_R2_OBS_MEAN, TAG_R2_REWARD};
/// Table 3 inputs logged with the R² (see `model_report`): pairs, and mean and sample std of
/// the true and the sampled per-step rewards.
pub const TAG_BIAS_SAMPLES: &str = "model/r2_samples";
/// Mean true per-step reward.
pub const TAG_REWARD_TRUE_MEAN: &str = "model/reward_true_mean";
/// Sample std of the true per-step reward.
pub const TAG_REWARD_TRUE_STD: &str = "model/reward_true_std";
/// Mean sampled per-step reward.
pub const TAG_REWARD_PRED_MEAN: &str = "model/reward_pred_mean";
/// Sample std of the sampled per-step reward.
pub const TAG_REWARD_PRED_STD: &str = "model/reward_pred_std";

/// Why a run directory could not be read.
#[derive(Debug, Error)]
pub enum RunDirError {
    /// A file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A file is malformed.
    #[error("{path}: {message}")]
    Malformed {
        /// The file.
        path: PathBuf,
        /// What is wrong (line number included for JSONL).
        message: String,
    },
    /// The directory is not a run directory.
    #[error("{0} is not a run directory (no {CONFIG_FILE})")]
    NotARun(PathBuf),
}

/// How far a run has got, for the sweep's skip/resume decision.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Progress {
    /// Episodes with a logged return.
    pub episodes_logged: u32,
    /// Training episodes of the newest checkpoint, if any.
    pub newest_checkpoint: Option<u32>,
    /// Whether the resumable state `resume.state` exists (without it `--resume` cannot work).
    pub resumable: bool,
}

/// Reads how far a run has got.
pub fn progress(dir: &Path) -> Result<Progress, RunDirError> {
    let returns = if dir.join(METRICS_FILE).exists() {
        read_metrics(&dir.join(METRICS_FILE))?.returns.len()
    } else {
        0
    };
    Ok(Progress {
        episodes_logged: u32::try_from(returns).unwrap_or(u32::MAX),
        newest_checkpoint: checkpoints(dir)?
            .last()
            .map(|&e| u32::try_from(e).unwrap_or(u32::MAX)),
        resumable: dir.join(RESUME_STATE).is_file(),
    })
}

/// True when `dir` looks like a run directory.
pub fn is_run_dir(dir: &Path) -> bool {
    dir.join(CONFIG_FILE).is_file()
}

/// Expands the given paths into run directories: a run directory stands for itself, any other
/// directory for the run directories directly inside it (sorted by name).
pub fn expand_run_dirs(paths: &[PathBuf]) -> Result<Vec<PathBuf>, RunDirError> {
    let mut out = Vec::new();
    for p in paths {
        if is_run_dir(p) {
            out.push(p.clone());
            continue;
        }
        let entries = std::fs::read_dir(p).map_err(|source| RunDirError::Io {
            path: p.clone(),
            source,
        })?;
        let mut found: Vec<PathBuf> = entries
            .filter_map(Result::ok)
            .map(|e| e.path())
            .filter(|d| is_run_dir(d))
            .collect();
        if found.is_empty() {
            return Err(RunDirError::NotARun(p.clone()));
        }
        found.sort();
        out.extend(found);
    }
    Ok(out)
}

/// Reads everything the report needs from one run directory.
pub fn load(dir: &Path) -> Result<RunData, RunDirError> {
    let config_path = dir.join(CONFIG_FILE);
    if !config_path.is_file() {
        return Err(RunDirError::NotARun(dir.to_owned()));
    }
    let config = TrainConfig::from_file(&config_path).map_err(|e| RunDirError::Malformed {
        path: config_path.clone(),
        message: e.to_string(),
    })?;
    let metrics_path = dir.join(METRICS_FILE);
    let metrics = if metrics_path.exists() {
        read_metrics(&metrics_path)?
    } else {
        Metrics::default()
    };
    let evals = read_evals(&dir.join(EVAL_DIR))?;
    let fresh_evals = read_evals(&fresh_eval_dir(dir))?;
    let model_quality = metrics.model_quality;
    Ok(RunData {
        name: dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| dir.display().to_string()),
        dir: dir.to_owned(),
        scenario: config.scenario,
        algo: config.algo,
        grad_steps: config.grad_steps,
        seed: config.seed,
        episodes_planned: config.episodes,
        variant: variant_of(&config),
        returns: metrics.returns,
        returns_gap_at: metrics.returns_gap_at,
        evals,
        fresh_evals,
        model_quality,
        checkpoints: checkpoints(dir)?,
    })
}

/// What the metrics log contributes.
#[derive(Debug, Default)]
struct Metrics {
    returns: Vec<f64>,
    returns_gap_at: Option<u64>,
    model_quality: BTreeMap<u64, ModelQuality>,
}

fn read_metrics(path: &Path) -> Result<Metrics, RunDirError> {
    let text = std::fs::read_to_string(path).map_err(|source| RunDirError::Io {
        path: path.to_owned(),
        source,
    })?;
    let malformed = |line: usize, message: String| RunDirError::Malformed {
        path: path.to_owned(),
        message: format!("line {line}: {message}"),
    };
    let mut returns: BTreeMap<u64, f64> = BTreeMap::new();
    let mut model_quality: BTreeMap<u64, ModelQuality> = BTreeMap::new();
    let mut per_dim: Vec<(u64, Vec<f64>)> = Vec::new();
    let lines: Vec<&str> = text.lines().collect();
    for (i, line) in lines.iter().enumerate() {
        let lineno = i + 1;
        if line.trim().is_empty() {
            continue;
        }
        let v: Value = match serde_json::from_str(line) {
            Ok(v) => v,
            // A run killed mid-write leaves a torn last line; everything before it is valid.
            Err(_) if lineno == lines.len() && !text.ends_with('\n') => break,
            Err(e) => return Err(malformed(lineno, format!("not JSON: {e}"))),
        };
        let Some(episode) = v.get("episode").and_then(Value::as_u64) else {
            return Err(malformed(lineno, "no integer \"episode\" field".into()));
        };
        // `null` means "not measured in this episode"; any other non-number is corruption.
        let number = |tag: &str| -> Result<Option<f64>, RunDirError> {
            match v.get(tag) {
                None | Some(Value::Null) => Ok(None),
                Some(x) => x
                    .as_f64()
                    .map(Some)
                    .ok_or_else(|| malformed(lineno, format!("{tag} is not a number"))),
            }
        };
        if let Some(r) = number(TAG_RETURN)? {
            returns.insert(episode, r);
        }
        // A measurement is marked by its sample count; its reward R² is null (NaN) where the
        // true reward was constant (e.g. an early tag checkpoint with no catch).
        let measured = number(TAG_BIAS_SAMPLES)?.is_some()
            || (number(TAG_R2_REWARD)?.is_some() && number(TAG_R2_OBS_MEAN)?.is_some());
        if measured {
            let r2_reward = number(TAG_R2_REWARD)?.unwrap_or(f64::NAN);
            let r2_obs_mean = number(TAG_R2_OBS_MEAN)?.unwrap_or(f64::NAN);
            per_dim.retain(|(e, _)| *e != episode);
            per_dim.push((episode, crate::mambpo::quality::per_dim_obs_r2(&v)));
            let bias = match (
                number(TAG_BIAS_SAMPLES)?,
                number(TAG_REWARD_TRUE_MEAN)?,
                number(TAG_REWARD_TRUE_STD)?,
                number(TAG_REWARD_PRED_MEAN)?,
                number(TAG_REWARD_PRED_STD)?,
            ) {
                (Some(n), Some(tm), Some(ts), Some(pm), Some(ps)) if n >= 1.0 => Some(RewardBias {
                    real: SampleSummary {
                        n: n as u64,
                        mean: tm,
                        std: ts,
                    },
                    predicted: SampleSummary {
                        n: n as u64,
                        mean: pm,
                        std: ps,
                    },
                }),
                _ => None,
            };
            model_quality.insert(
                episode,
                ModelQuality {
                    r2_reward,
                    r2_obs_mean,
                    bias,
                },
            );
        }
    }
    for (episode, mean) in crate::mambpo::quality::run_wide_obs_means(&per_dim) {
        if let Some(q) = model_quality.get_mut(&episode) {
            q.r2_obs_mean = mean;
        }
    }
    // The curve is the unbroken run of episodes from 0; a hole ends it rather than shifting
    // later episodes onto earlier x positions.
    let mut curve = Vec::with_capacity(returns.len());
    let mut gap = None;
    for (expected, (&episode, &value)) in returns.iter().enumerate() {
        if episode != expected as u64 {
            gap = Some(expected as u64);
            break;
        }
        curve.push(value);
    }
    Ok(Metrics {
        returns: curve,
        returns_gap_at: gap,
        model_quality,
    })
}

/// Training episodes of every policy checkpoint present, ascending.
pub fn checkpoints(dir: &Path) -> Result<Vec<u64>, RunDirError> {
    Ok(crate::run::checkpoint::list_policy_checkpoints(
        &dir.join(CHECKPOINT_DIR),
    ))
}

/// The evaluation files directly in `edir`, by checkpoint.
fn read_evals(edir: &Path) -> Result<BTreeMap<u64, EvalCounts>, RunDirError> {
    let mut out = BTreeMap::new();
    if !edir.exists() {
        return Ok(out);
    }
    let entries = std::fs::read_dir(edir).map_err(|source| RunDirError::Io {
        path: edir.to_owned(),
        source,
    })?;
    let mut files: Vec<PathBuf> = entries
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| {
            let name = p
                .is_file()
                .then(|| p.file_name())
                .flatten()
                .map(|n| n.to_string_lossy().into_owned());
            name.is_some_and(|n| !n.starts_with('.') && n.ends_with(".json"))
        })
        .collect();
    // With several evaluation seeds for one checkpoint, the first file by name is used, so the
    // choice does not depend on directory order.
    files.sort();
    for path in files {
        let (episodes, counts) = read_eval(&path)?;
        out.entry(episodes).or_insert(counts);
    }
    Ok(out)
}

/// Whether `dir` has an evaluation of the checkpoint after `episodes` episodes.
pub fn has_eval(dir: &Path, episodes: u64) -> bool {
    has_eval_in(&dir.join(EVAL_DIR), episodes)
}

/// Whether `dir` has a fresh evaluation of the checkpoint after `episodes` episodes.
pub fn has_fresh_eval(dir: &Path, episodes: u64) -> bool {
    has_eval_in(&fresh_eval_dir(dir), episodes)
}

/// The directory of a run's fresh evaluations.
pub fn fresh_eval_dir(dir: &Path) -> PathBuf {
    dir.join(EVAL_DIR).join(FRESH_EVAL_DIR)
}

/// Where the fresh evaluation of checkpoint `episodes` with seed `seed` is written.
pub fn fresh_eval_path(dir: &Path, episodes: u64, seed: u64) -> PathBuf {
    fresh_eval_dir(dir).join(format!("{}seed_{seed}.json", eval_file_prefix(episodes)))
}

fn has_eval_in(edir: &Path, episodes: u64) -> bool {
    let prefix = eval_file_prefix(episodes);
    std::fs::read_dir(edir)
        .into_iter()
        .flatten()
        .filter_map(Result::ok)
        .any(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            name.starts_with(&prefix) && name.ends_with(".json")
        })
}

/// Start of the file name `host-trainer eval` gives the evaluation of checkpoint `episodes`
/// (`ep_NNNNNN_seed_S.json`).
pub fn eval_file_prefix(episodes: u64) -> String {
    format!("ep_{episodes:06}_")
}

/// Reads one evaluation file written by `host-trainer eval` (the JSON form of
/// `eval::EvalReport`): its checkpoint (training episodes) and outcome counts.
///
/// The file stores the success rate and the failure causes as fractions; they are turned back
/// into counts (`rate · episodes` and `fraction · failed` are whole numbers up to rounding), and
/// counts that do not add up are rejected.
pub fn read_eval(path: &Path) -> Result<(u64, EvalCounts), RunDirError> {
    let text = std::fs::read_to_string(path).map_err(|source| RunDirError::Io {
        path: path.to_owned(),
        source,
    })?;
    let malformed = |message: String| RunDirError::Malformed {
        path: path.to_owned(),
        message,
    };
    let v: Value = serde_json::from_str(&text).map_err(|e| malformed(format!("not JSON: {e}")))?;
    let int = |v: &Value, key: &str| -> Result<u64, RunDirError> {
        v.get(key)
            .and_then(Value::as_u64)
            .ok_or_else(|| malformed(format!("no integer {key:?}")))
    };
    let fraction = |v: &Value, key: &str| -> Result<f64, RunDirError> {
        v.get(key)
            .and_then(Value::as_f64)
            .filter(|f| (0.0..=1.0).contains(f))
            .ok_or_else(|| malformed(format!("{key:?} is not a fraction in [0, 1]")))
    };
    let small = |x: u64, what: &str| -> Result<u32, RunDirError> {
        u32::try_from(x).map_err(|_| malformed(format!("{what} {x} is too large")))
    };
    let episodes = small(int(&v, "episodes")?, "episodes")?;
    if episodes == 0 {
        return Err(malformed("zero evaluation episodes".into()));
    }
    let successes = (fraction(&v, "success_rate")? * f64::from(episodes)).round() as u32;
    let failures = match v.get("nav_failures") {
        None | Some(Value::Null) => None,
        Some(nav) => {
            let failed = small(int(nav, "failed")?, "failed")?;
            let count = |key: &str| -> Result<u32, RunDirError> {
                Ok((fraction(nav, key)? * f64::from(failed)).round() as u32)
            };
            let f = FailureCounts {
                collision_only: count("collision_only")?,
                uncovered_only: count("not_covered_only")?,
                both: count("both")?,
            };
            if f.total() != failed || successes + failed != episodes {
                return Err(malformed(format!(
                    "{successes} successes and {failed} failures ({} + {} + {}) do not make {episodes} episodes",
                    f.collision_only, f.uncovered_only, f.both
                )));
            }
            Some(f)
        }
    };
    Ok((
        int(&v, "checkpoint_episode")?,
        EvalCounts {
            episodes,
            successes,
            failures,
        },
    ))
}

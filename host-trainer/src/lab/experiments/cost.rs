//! What a manifest costs: per-run env steps × measured milliseconds per env step, from the JSON
//! files `host-trainer bench --json` writes, divided over the parallel jobs. Files of
//! `experiments/pytorch-reference/bench.py --json` are read too: that is how a GPU figure (its
//! `--device cuda`) prices a manifest, since the trainer itself has no GPU backend.
//!
//! A run of `E` episodes takes `25·E` env steps. The figure used for a run is the benchmark of
//! the same algorithm, G and scenario; failing that, the same algorithm and G on the other
//! scenario (said so in the row). Warm-up steps (the first 2500, no learning) are counted at the
//! learning rate too, which overstates a 5002-episode run by at most 2 %.

use std::path::{Path, PathBuf};

use serde_json::Value;
use thiserror::Error;

use crate::config::{Algo, ScenarioName};

use super::manifest::{Algorithm, RunSpec};

/// Env steps per episode (SPEC §4).
pub const STEPS_PER_EPISODE: u64 = 25;

/// One measured speed.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchFigure {
    /// Algorithm measured.
    pub algo: Algo,
    /// G measured.
    pub grad_steps: u32,
    /// Scenario measured.
    pub scenario: ScenarioName,
    /// Median wall milliseconds per env step after warm-up.
    pub ms_per_env_step: f64,
    /// Worker threads of the measurement.
    pub threads: usize,
    /// Where it ran: `cpu` for `host-trainer bench`, the `--device` of a PyTorch file.
    pub device: String,
    /// The file it came from.
    pub source: PathBuf,
}

/// Why a benchmark file cannot be used.
#[derive(Debug, Error)]
pub enum CostError {
    /// Unreadable file.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// Not a `host-trainer bench --json` file.
    #[error("{path}: {message}")]
    Malformed {
        /// The file.
        path: PathBuf,
        /// What is missing.
        message: String,
    },
}

/// Reads a `host-trainer bench --json` file (or a `bench.py --json` one, see below).
///
/// MASAC files hold one result per thread count: the 1-thread one is used (the manifests run one
/// thread per run). MAMBPO files hold one result per combination of the model shortcuts: the
/// one with every shortcut on is used, i.e. what training runs.
pub fn read_bench(path: &Path) -> Result<BenchFigure, CostError> {
    let text = std::fs::read_to_string(path).map_err(|source| CostError::Io {
        path: path.to_owned(),
        source,
    })?;
    let bad = |message: &str| malformed(path, message);
    let v: Value = serde_json::from_str(&text).map_err(|e| bad(&format!("not JSON: {e}")))?;
    if v.get("args").is_some() && v.get("median").is_some() {
        return read_pytorch_bench(&v, path);
    }
    let config = v.get("config").ok_or_else(|| bad("no \"config\""))?;
    let (algo, scenario, grad_steps) = setting(config, "config", path)?;
    let results = v
        .get("results")
        .and_then(Value::as_array)
        .filter(|r| !r.is_empty())
        .ok_or_else(|| bad("no \"results\""))?;
    // A shortcut a result does not name (files from before it existed) counts as on.
    let on = |obj: &Value, key: &str| obj.get(key).and_then(Value::as_bool).unwrap_or(true);
    let chosen = match algo {
        Algo::Mambpo => results.iter().find(|r| {
            on(r, "chosen_member_only") && on(r, "drawn_rows_only") && on(r, "critic_rows_only")
        }),
        Algo::Masac => results
            .iter()
            .find(|r| r.get("threads").and_then(Value::as_u64) == Some(1))
            .or_else(|| results.first()),
    }
    .ok_or_else(|| bad("no result for the benchmarked configuration"))?;
    let ms = positive_ms(chosen.get("ms_per_env_step"), "ms_per_env_step", path)?;
    let threads = chosen
        .get("threads")
        .and_then(Value::as_u64)
        .or_else(|| config.get("threads").and_then(Value::as_u64))
        .unwrap_or(1) as usize;
    Ok(BenchFigure {
        algo,
        grad_steps,
        scenario,
        ms_per_env_step: ms,
        threads,
        device: "cpu".to_owned(),
        source: path.to_owned(),
    })
}

/// A `bench.py --json` file: `args` (algo, scenario, grad_steps, threads, device) and
/// `median.wall_ms`, the median ms per env step of the reference work.
fn read_pytorch_bench(v: &Value, path: &Path) -> Result<BenchFigure, CostError> {
    let args = &v["args"];
    let (algo, scenario, grad_steps) = setting(args, "args", path)?;
    let ms = positive_ms(v["median"].get("wall_ms"), "median.wall_ms", path)?;
    Ok(BenchFigure {
        algo,
        grad_steps,
        scenario,
        ms_per_env_step: ms,
        threads: args.get("threads").and_then(Value::as_u64).unwrap_or(1) as usize,
        device: args
            .get("device")
            .and_then(Value::as_str)
            .unwrap_or("cpu")
            .to_owned(),
        source: path.to_owned(),
    })
}

fn malformed(path: &Path, message: &str) -> CostError {
    CostError::Malformed {
        path: path.to_owned(),
        message: message.to_owned(),
    }
}

/// The measured setting, `algo`, `scenario` and `grad_steps` of the object `section` names.
fn setting(
    obj: &Value,
    section: &str,
    path: &Path,
) -> Result<(Algo, ScenarioName, u32), CostError> {
    let text = |key: &str| obj.get(key).and_then(Value::as_str);
    let algo = text("algo")
        .and_then(|a| Algo::parse(a).ok())
        .ok_or_else(|| malformed(path, &format!("{section}.algo is not masac or mambpo")))?;
    let scenario = text("scenario")
        .and_then(|s| ScenarioName::parse(s).ok())
        .ok_or_else(|| malformed(path, &format!("{section}.scenario is not a known scenario")))?;
    let grad_steps = obj
        .get("grad_steps")
        .and_then(Value::as_u64)
        .and_then(|g| u32::try_from(g).ok())
        .ok_or_else(|| malformed(path, &format!("{section}.grad_steps is not an integer")))?;
    Ok((algo, scenario, grad_steps))
}

/// A finite, positive milliseconds figure, or an error naming the field.
fn positive_ms(v: Option<&Value>, field: &str, path: &Path) -> Result<f64, CostError> {
    v.and_then(Value::as_f64)
        .filter(|m| m.is_finite() && *m > 0.0)
        .ok_or_else(|| malformed(path, &format!("{field} is not a positive number")))
}

/// The cost of one run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunCost {
    /// Run name.
    pub run: String,
    /// Env steps it trains.
    pub env_steps: u64,
    /// The figure used, if any matched.
    pub figure: Option<BenchFigure>,
    /// True when the figure was measured on the other scenario.
    pub other_scenario: bool,
    /// Core-hours (`env_steps × ms / 3.6e6`), if a figure matched.
    pub hours: Option<f64>,
}

/// The cost of a manifest.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimate {
    /// Per run, in manifest order.
    pub runs: Vec<RunCost>,
    /// Sum of the runs' hours (those with a figure).
    pub total_hours: f64,
    /// Runs without any matching figure.
    pub unpriced: usize,
}

impl Estimate {
    /// Wall-clock hours with `jobs` runs at a time, assuming they do not slow each other down
    /// and the work divides evenly (a lower bound: the longest run alone may take longer).
    pub fn wall_hours(&self, jobs: usize) -> f64 {
        let longest = self.runs.iter().filter_map(|r| r.hours).fold(0.0, f64::max);
        (self.total_hours / jobs.max(1) as f64).max(longest)
    }
}

/// Prices every run of a manifest with the best-matching figure.
pub fn estimate(runs: &[RunSpec], figures: &[BenchFigure]) -> Estimate {
    let mut out = Vec::with_capacity(runs.len());
    for r in runs {
        let algo = match r.algorithm {
            Algorithm::Masac => Algo::Masac,
            Algorithm::Mambpo => Algo::Mambpo,
        };
        let scenario = ScenarioName::parse(&r.scenario).ok();
        let same = |f: &&BenchFigure| f.algo == algo && f.grad_steps == r.grad_steps;
        let exact = figures
            .iter()
            .filter(same)
            .find(|f| Some(f.scenario) == scenario);
        let (figure, other_scenario) = match exact {
            Some(f) => (Some(f.clone()), false),
            None => (figures.iter().find(same).cloned(), true),
        };
        let env_steps = u64::from(r.episodes) * STEPS_PER_EPISODE;
        let hours = figure
            .as_ref()
            .map(|f| env_steps as f64 * f.ms_per_env_step / 3.6e6);
        out.push(RunCost {
            run: r.name.clone(),
            env_steps,
            other_scenario: other_scenario && figure.is_some(),
            figure,
            hours,
        });
    }
    Estimate {
        total_hours: out.iter().filter_map(|r| r.hours).sum(),
        unpriced: out.iter().filter(|r| r.hours.is_none()).count(),
        runs: out,
    }
}

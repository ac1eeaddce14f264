//! Sweep manifests: a TOML list of run groups, expanded into one plain training command per run.
//!
//! A manifest names where run directories go and lists groups; each group is one algorithm
//! setting crossed with its scenarios and seeds:
//!
//! ```toml
//! name = "paper-1seed-1250"
//! runs_dir = "results/paper-1seed-1250/runs"
//!
//! [[group]]
//! algorithm = "mambpo"      # "masac" or "mambpo"
//! grad_steps = 10           # G, gradient steps per env step
//! scenarios = ["spread", "tag"]
//! seeds = [0]
//! episodes = 1250
//! eval_checkpoints = [1250]  # optional; default: Table 1's 1250/2500/5000 up to `episodes`
//! eval_episodes = 250        # optional; default 250
//! fresh_eval_episodes = 1000 # optional; default none: also evaluate each checkpoint on this
//!                            # many fresh episodes (a seed of its own per run and checkpoint)
//! [group.overrides]         # optional config fields, passed on as `--set field=value`
//! threads = 1
//! ```
//!
//! Every run gets the directory `runs_dir/<scenario>-<algorithm>-g<G>-s<seed>`, one training
//! command and one `host-trainer eval` command per evaluation checkpoint; the command lines
//! depend on nothing but the manifest, so the same list can be run by `host-trainer sweep` or
//! handed to a cluster scheduler one run per job.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use serde::Deserialize;
use thiserror::Error;

use super::paper;
use crate::config::TrainConfig;

/// Scenario names the trainer accepts (SPEC §2, §3).
pub const SCENARIOS: [&str; 2] = ["spread", "tag"];

/// The two training algorithms.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Algorithm {
    /// Model-free multi-agent soft actor-critic.
    Masac,
    /// MASAC trained on world-model rollouts (MAMBPO).
    Mambpo,
}

impl Algorithm {
    /// The name used on the command line and in run directory names.
    pub fn as_str(self) -> &'static str {
        match self {
            Algorithm::Masac => "masac",
            Algorithm::Mambpo => "mambpo",
        }
    }
}

/// Why a manifest cannot be used.
#[derive(Debug, Error)]
pub enum ManifestError {
    /// The file could not be read.
    #[error("cannot read manifest {path}: {source}")]
    Read {
        /// The manifest path.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is not a valid manifest (syntax, unknown key, wrong type).
    #[error("manifest {path} is not valid: {message}")]
    Parse {
        /// The manifest path.
        path: PathBuf,
        /// What the TOML parser said.
        message: String,
    },
    /// A value is out of range or inconsistent.
    #[error("manifest group {group}: {message}")]
    Invalid {
        /// Index of the offending `[[group]]`, from 0.
        group: usize,
        /// What is wrong.
        message: String,
    },
    /// The manifest lists no runs.
    #[error("manifest has no runs")]
    Empty,
    /// Two groups produce the same run directory.
    #[error("run {0} appears twice in the manifest")]
    Duplicate(String),
}

/// A parsed manifest file, before expansion.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// A label for the sweep (used in reports).
    pub name: String,
    /// Directory under which each run gets its own directory (relative to the working directory).
    pub runs_dir: PathBuf,
    /// The run groups.
    #[serde(rename = "group", default)]
    pub groups: Vec<RunGroup>,
}

/// One algorithm setting crossed with scenarios and seeds.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunGroup {
    /// Which algorithm to train.
    pub algorithm: Algorithm,
    /// Gradient steps per env step, G.
    pub grad_steps: u32,
    /// Scenarios, each from [`SCENARIOS`].
    pub scenarios: Vec<String>,
    /// Seeds; each seed is its own run.
    pub seeds: Vec<u64>,
    /// Training episodes per run.
    pub episodes: u32,
    /// Checkpoints (training episodes) to evaluate with `host-trainer eval` after training.
    /// Default: those of Table 1 (1250, 2500, 5000) that the run reaches.
    #[serde(default)]
    pub eval_checkpoints: Option<Vec<u64>>,
    /// Deterministic episodes per evaluation. Default 250 (SPEC §8).
    #[serde(default)]
    pub eval_episodes: Option<u32>,
    /// Episodes of a second evaluation of every evaluation checkpoint on fresh episodes (seed
    /// `eval::fresh_eval_seed(seed, checkpoint)`), written to `<run dir>/eval/fresh/`. Default:
    /// none.
    #[serde(default)]
    pub fresh_eval_episodes: Option<u32>,
    /// Extra configuration keys, passed to the trainer as `--set key=value`.
    #[serde(default)]
    pub overrides: BTreeMap<String, toml::Value>,
}

/// Deterministic evaluation episodes per checkpoint (SPEC §8).
pub const DEFAULT_EVAL_EPISODES: u32 = 250;

/// One fully specified training run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSpec {
    /// Directory name, unique within the manifest: `<scenario>-<algorithm>-g<G>-s<seed>`.
    pub name: String,
    /// The run's own directory.
    pub dir: PathBuf,
    /// Algorithm.
    pub algorithm: Algorithm,
    /// Gradient steps per env step.
    pub grad_steps: u32,
    /// Scenario name.
    pub scenario: String,
    /// Seed of all the run's random streams.
    pub seed: u64,
    /// Training episodes.
    pub episodes: u32,
    /// Configuration overrides as `key=value` strings, in key order.
    pub overrides: Vec<String>,
    /// Checkpoints to evaluate after training, ascending.
    pub eval_checkpoints: Vec<u64>,
    /// Episodes per evaluation.
    pub eval_episodes: u32,
    /// Episodes per fresh evaluation; 0 for none.
    pub fresh_eval_episodes: u32,
}

impl Manifest {
    /// Reads and parses a manifest file.
    pub fn load(path: &Path) -> Result<Manifest, ManifestError> {
        let text = std::fs::read_to_string(path).map_err(|source| ManifestError::Read {
            path: path.to_owned(),
            source,
        })?;
        Manifest::parse(&text).map_err(|e| match e {
            ManifestError::Parse { message, .. } => ManifestError::Parse {
                path: path.to_owned(),
                message,
            },
            other => other,
        })
    }

    /// Parses manifest text (the path in errors is left empty).
    pub fn parse(text: &str) -> Result<Manifest, ManifestError> {
        toml::from_str(text).map_err(|e| ManifestError::Parse {
            path: PathBuf::new(),
            message: e.to_string(),
        })
    }

    /// Expands the groups into runs, in manifest order (group, then scenario, then seed), after
    /// checking every value.
    pub fn runs(&self) -> Result<Vec<RunSpec>, ManifestError> {
        let mut runs = Vec::new();
        let mut seen = BTreeSet::new();
        for (gi, g) in self.groups.iter().enumerate() {
            let invalid = |message: String| ManifestError::Invalid { group: gi, message };
            if g.grad_steps == 0 {
                return Err(invalid("grad_steps must be at least 1".into()));
            }
            if g.episodes == 0 {
                return Err(invalid("episodes must be at least 1".into()));
            }
            if g.scenarios.is_empty() {
                return Err(invalid("scenarios is empty".into()));
            }
            if g.seeds.is_empty() {
                return Err(invalid("seeds is empty".into()));
            }
            let overrides = g
                .overrides
                .iter()
                .map(|(k, v)| override_arg(k, v).map_err(invalid))
                .collect::<Result<Vec<_>, _>>()?;
            let eval_checkpoints = eval_checkpoints(g).map_err(invalid)?;
            let eval_episodes = g.eval_episodes.unwrap_or(DEFAULT_EVAL_EPISODES);
            if eval_episodes == 0 {
                return Err(invalid("eval_episodes must be at least 1".into()));
            }
            if g.fresh_eval_episodes == Some(0) {
                return Err(invalid(
                    "fresh_eval_episodes must be at least 1 (leave it out for none)".into(),
                ));
            }
            for scenario in &g.scenarios {
                if !SCENARIOS.contains(&scenario.as_str()) {
                    return Err(invalid(format!(
                        "unknown scenario {scenario:?} (expected one of {SCENARIOS:?})"
                    )));
                }
                for &seed in &g.seeds {
                    let name = format!(
                        "{scenario}-{}-g{}-s{seed}",
                        g.algorithm.as_str(),
                        g.grad_steps
                    );
                    if !seen.insert(name.clone()) {
                        return Err(ManifestError::Duplicate(name));
                    }
                    runs.push(RunSpec {
                        dir: self.runs_dir.join(&name),
                        name,
                        algorithm: g.algorithm,
                        grad_steps: g.grad_steps,
                        scenario: scenario.clone(),
                        seed,
                        episodes: g.episodes,
                        overrides: overrides.clone(),
                        eval_checkpoints: eval_checkpoints.clone(),
                        eval_episodes,
                        fresh_eval_episodes: g.fresh_eval_episodes.unwrap_or(0),
                    });
                }
            }
        }
        if runs.is_empty() {
            return Err(ManifestError::Empty);
        }
        Ok(runs)
    }
}

/// The group's evaluation checkpoints, checked against its length and checkpoint spacing.
fn eval_checkpoints(g: &RunGroup) -> Result<Vec<u64>, String> {
    let every = match g.overrides.get("checkpoint_every") {
        Some(toml::Value::Integer(i)) if *i > 0 => *i as u64,
        Some(other) => {
            return Err(format!(
                "checkpoint_every must be a positive integer, got {other}"
            ))
        }
        None => TrainConfig::default().checkpoint_every,
    };
    let episodes = u64::from(g.episodes);
    let mut list = match &g.eval_checkpoints {
        Some(list) => {
            for &k in list {
                if k > episodes || k % every != 0 {
                    return Err(format!(
                        "eval checkpoint {k} is not a checkpoint of a {episodes}-episode run \
                         (checkpoints every {every} episodes)"
                    ));
                }
            }
            list.clone()
        }
        None => paper::TABLE1_EPISODES
            .iter()
            .map(|&e| u64::from(e))
            .filter(|&e| e <= episodes && e % every == 0)
            .collect(),
    };
    list.sort_unstable();
    list.dedup();
    Ok(list)
}

/// Renders one override as `key=value`, with the value in TOML syntax (strings quoted).
fn override_arg(key: &str, value: &toml::Value) -> Result<String, String> {
    if key.is_empty() || key.contains(char::is_whitespace) || key.contains('=') {
        return Err(format!(
            "override key {key:?} must be non-empty, without spaces or '='"
        ));
    }
    match value {
        toml::Value::Table(_) | toml::Value::Array(_) | toml::Value::Datetime(_) => Err(format!(
            "override {key:?} must be a number, boolean or string"
        )),
        toml::Value::Float(f) if !f.is_finite() => Err(format!("override {key:?} must be finite")),
        v => Ok(format!("{key}={v}")),
    }
}

impl RunSpec {
    /// The trainer's arguments for this run (without the program name).
    ///
    /// `resume` adds `--resume`, which continues from the newest checkpoint in the run directory.
    pub fn train_args(&self, resume: bool) -> Vec<String> {
        let mut args = vec![
            "train".to_owned(),
            "--algo".to_owned(),
            self.algorithm.as_str().to_owned(),
            "--grad-steps".to_owned(),
            self.grad_steps.to_string(),
            "--scenario".to_owned(),
            self.scenario.clone(),
            "--seed".to_owned(),
            self.seed.to_string(),
            "--episodes".to_owned(),
            self.episodes.to_string(),
            "--out".to_owned(),
            self.dir.display().to_string(),
        ];
        for o in &self.overrides {
            args.push("--set".to_owned());
            args.push(o.clone());
        }
        if resume {
            args.push("--resume".to_owned());
        }
        args
    }
}

impl RunSpec {
    /// The evaluation command's arguments for checkpoint `episodes` (written by the trainer to
    /// `<run dir>/eval/ep_NNNNNN_seed_S.json`).
    pub fn eval_args(&self, episodes: u64) -> Vec<String> {
        vec![
            "eval".to_owned(),
            self.dir.display().to_string(),
            "--checkpoint".to_owned(),
            episodes.to_string(),
            "--episodes".to_owned(),
            self.eval_episodes.to_string(),
        ]
    }

    /// The fresh evaluation's arguments for checkpoint `episodes`, `None` when the run has no
    /// fresh evaluations. The seed and output path are spelled out, so that any trainer build
    /// that has `eval --seed --out` runs it.
    pub fn fresh_eval_args(&self, episodes: u64) -> Option<Vec<String>> {
        if self.fresh_eval_episodes == 0 {
            return None;
        }
        let seed = crate::eval::fresh_eval_seed(self.seed, episodes);
        let out = super::rundir::fresh_eval_path(&self.dir, episodes, seed);
        Some(vec![
            "eval".to_owned(),
            self.dir.display().to_string(),
            "--checkpoint".to_owned(),
            episodes.to_string(),
            "--episodes".to_owned(),
            self.fresh_eval_episodes.to_string(),
            "--seed".to_owned(),
            seed.to_string(),
            "--out".to_owned(),
            out.display().to_string(),
        ])
    }
}

/// Quotes a word for a POSIX shell when it contains anything but safe characters.
pub fn shell_quote(word: &str) -> String {
    let safe = |c: char| c.is_ascii_alphanumeric() || "-_./=:,+@%".contains(c);
    if !word.is_empty() && word.chars().all(safe) {
        word.to_owned()
    } else {
        format!("'{}'", word.replace('\'', r"'\''"))
    }
}

/// A command line as one shell-ready string.
pub fn command_line(program: &str, args: &[String]) -> String {
    std::iter::once(program)
        .chain(args.iter().map(String::as_str))
        .map(shell_quote)
        .collect::<Vec<_>>()
        .join(" ")
}

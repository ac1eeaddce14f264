//! What the report needs from one run, independent of how the run directory stores it.
//!
//! `rundir` fills these structures from disk; the report and its tests only see them, so the
//! aggregation can be tested on data built by hand.

use std::collections::BTreeMap;
use std::path::PathBuf;

use crate::config::{Algo, ScenarioName, TrainConfig};

use super::aggregate::{EvalCounts, SampleSummary};

/// One training run as the report sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct RunData {
    /// Directory name (used to refer to the run in the report).
    pub name: String,
    /// The run directory.
    pub dir: PathBuf,
    /// Scenario.
    pub scenario: ScenarioName,
    /// Algorithm.
    pub algo: Algo,
    /// Gradient steps per env step, G.
    pub grad_steps: u32,
    /// Seed.
    pub seed: u64,
    /// Episodes the run was configured to train.
    pub episodes_planned: u64,
    /// The configuration fields that differ from the defaults, other than the ones that define
    /// the group or do not change results (see [`variant_of`]); empty for the paper's setting.
    pub variant: String,
    /// Training-episode return per episode, from the first episode on, without gaps.
    pub returns: Vec<f64>,
    /// When the logged returns stop early because an episode is missing, the first missing
    /// episode index (later episodes, if any, are ignored rather than shifted).
    pub returns_gap_at: Option<u64>,
    /// Deterministic evaluations, keyed by the checkpoint's training episodes.
    pub evals: BTreeMap<u64, EvalCounts>,
    /// Evaluations on fresh episodes (a seed per run and checkpoint), keyed the same way.
    pub fresh_evals: BTreeMap<u64, EvalCounts>,
    /// World-model quality per checkpoint (MAMBPO runs), keyed by training episodes.
    pub model_quality: BTreeMap<u64, ModelQuality>,
    /// Checkpoints present, in training episodes.
    pub checkpoints: Vec<u64>,
}

/// The model metrics of one checkpoint (SPEC §8, Fig. 5 and Table 3).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelQuality {
    /// R² of the sampled reward.
    pub r2_reward: f64,
    /// Mean R² over the observation dimensions that are not constant.
    pub r2_obs_mean: f64,
    /// Table 3 statistics, when the model report computed them.
    pub bias: Option<RewardBias>,
}

/// Per-step true and model-sampled rewards of one run at one checkpoint (Table 3).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RewardBias {
    /// The true per-step team rewards of the sampled transitions.
    pub real: SampleSummary,
    /// The model's sampled rewards for the same transitions.
    pub predicted: SampleSummary,
}

impl RunData {
    /// The group this run belongs to in the figures.
    pub fn key(&self) -> GroupKey {
        GroupKey {
            scenario: self.scenario,
            algo: self.algo,
            grad_steps: self.grad_steps,
            variant: self.variant.clone(),
        }
    }
}

/// Fields that never make two runs different experiments: they name the group, the seed, the
/// length, or only change speed (threads; results are bit-identical for any thread count).
const NOT_A_VARIANT: [&str; 6] = [
    "scenario",
    "algo",
    "grad_steps",
    "seed",
    "episodes",
    "threads",
];

/// `field=value` for every configuration field that differs from `TrainConfig::default()`,
/// except those in `NOT_A_VARIANT`, sorted and joined with ", ". Runs are grouped by it, so runs of
/// different settings are never averaged together.
pub fn variant_of(config: &TrainConfig) -> String {
    let table =
        |c: &TrainConfig| toml::from_str::<toml::Table>(&c.identity_toml()).unwrap_or_default();
    let (this, default) = (table(config), table(&TrainConfig::default()));
    // Runs of different swarms never share a group: a swarm is named by its size, task and a
    // hash of its whole description.
    let swarm = match &config.scenario {
        ScenarioName::Swarm(spec) => {
            let text = toml::to_string(spec).unwrap_or_default();
            let hash = text.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
                (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
            });
            vec![format!(
                "swarm={}x{:?}#{:08x}",
                spec.robots.count,
                spec.task,
                hash >> 32
            )]
        }
        _ => Vec::new(),
    };
    swarm
        .into_iter()
        .chain(
            this.iter()
                .filter(|(k, v)| {
                    !NOT_A_VARIANT.contains(&k.as_str()) && default.get(*k) != Some(*v)
                })
                .map(|(k, v)| match v {
                    // The config's reals are f32; print them as such, not as their f64 widening.
                    toml::Value::Float(f) => format!("{k}={}", *f as f32),
                    v => format!("{k}={v}"),
                }),
        )
        .collect::<Vec<_>>()
        .join(", ")
}

/// Runs that differ only in their seed (and length).
#[derive(Debug, Clone, PartialEq)]
pub struct GroupKey {
    /// Scenario.
    pub scenario: ScenarioName,
    /// Algorithm.
    pub algo: Algo,
    /// G.
    pub grad_steps: u32,
    /// Non-default settings ([`variant_of`]); empty for the paper's configuration.
    pub variant: String,
}

impl GroupKey {
    /// Sort position: scenario (navigation first), then MAMBPO before MASAC, then G.
    fn rank(&self) -> (u8, u8, u32) {
        let scenario = match self.scenario {
            ScenarioName::SimpleSpread => 0,
            ScenarioName::SimpleTagCoop => 1,
            ScenarioName::Swarm(_) => 2,
        };
        let algo = match self.algo {
            Algo::Mambpo => 0,
            Algo::Masac => 1,
        };
        (scenario, algo, self.grad_steps)
    }

    /// Label as in the paper's legend, e.g. "MAMBPO (10 steps)".
    pub fn label(&self) -> String {
        let algo = match self.algo {
            Algo::Masac => "MASAC",
            Algo::Mambpo => "MAMBPO",
        };
        let steps = if self.grad_steps == 1 {
            "step"
        } else {
            "steps"
        };
        if self.variant.is_empty() {
            format!("{algo} ({} {steps})", self.grad_steps)
        } else {
            format!("{algo} ({} {steps}) [{}]", self.grad_steps, self.variant)
        }
    }

    /// True for the baseline of the sample-efficiency ratio: MASAC with G = 1.
    pub fn is_baseline(&self) -> bool {
        self.algo == Algo::Masac && self.grad_steps == 1
    }

    /// The variant without the world-model fields, which MASAC does not use: a MAMBPO group is
    /// compared with the MASAC group whose setting is otherwise the same.
    pub fn shared_variant(&self) -> String {
        self.variant
            .split(", ")
            .filter(|f| !f.is_empty() && !f.starts_with("model_"))
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// True for the paper's own configuration (the published numbers apply).
    pub fn is_paper_setting(&self) -> bool {
        self.variant.is_empty()
    }
}

// A scenario's numbers are validated (no NaN), so equality is an equivalence.
impl Eq for GroupKey {}

impl Ord for GroupKey {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.rank()
            .cmp(&other.rank())
            .then_with(|| self.variant.cmp(&other.variant))
    }
}

impl PartialOrd for GroupKey {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

/// Short human name of a scenario for titles.
pub fn scenario_title(s: ScenarioName) -> &'static str {
    match s {
        ScenarioName::SimpleSpread => "Cooperative navigation (simple_spread)",
        ScenarioName::SimpleTagCoop => "Cooperative predator-prey (simple_tag_coop)",
        ScenarioName::Swarm(_) => "Configured swarm",
    }
}

/// File-name stem of a scenario: `spread` or `tag`.
pub fn scenario_stem(s: ScenarioName) -> &'static str {
    match s {
        ScenarioName::SimpleSpread => "spread",
        ScenarioName::SimpleTagCoop => "tag",
        ScenarioName::Swarm(_) => "swarm",
    }
}

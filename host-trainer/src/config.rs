//! The run configuration: every hyperparameter of SPEC §4–§7 and §9 as one documented field.
//!
//! Defaults are the values of the code that produced the paper's numbers (SPEC §9, "code value").
//! A run reads an optional TOML or JSON file (missing fields take their defaults, unknown fields
//! are an error so that a typo cannot silently fall back to a default), then command-line flags
//! override single fields, then [`TrainConfig::validate`] rejects inconsistent combinations. The
//! resolved configuration is saved as `config.toml` in the run directory.

use firmware_sim::world::swarm::ScenarioSpec;
use firmware_sim::world::PreyPolicy;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Which world to train in: one of the paper's two scenarios, or the user's own swarm.
///
/// In a config file a preset is its name (`scenario = "simple_spread"`) and a swarm is a table
/// in the world's scenario format (`[scenario]` with `task = "navigation"`, `[scenario.robots]
/// count = 6`, … : see `firmware_sim::world::swarm` and TRAINER.md), whose left-out keys take
/// their task family's preset values. Inside checkpoints (postcard) the two presets keep the
/// encoding they always had (variant 0 and 1), so checkpoints of preset runs are unchanged;
/// a swarm is variant 2 carrying its description as TOML text.
// One per configuration and copied rarely: a few hundred bytes in place keep it `Copy`.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ScenarioName {
    /// Cooperative navigation: 3 agents cover 3 landmarks without colliding (SPEC §2).
    SimpleSpread,
    /// Cooperative predator–prey: 3 predators catch a scripted prey (SPEC §3).
    SimpleTagCoop,
    /// The user's own swarm: any N, counts, sizes, rewards and observation layout.
    Swarm(ScenarioSpec),
}

impl ScenarioName {
    /// Parses the command-line spelling of a preset (`simple_spread` or `spread`,
    /// `simple_tag_coop` or `tag`).
    pub fn parse(s: &str) -> Result<Self, ConfigError> {
        match s {
            "simple_spread" | "spread" => Ok(Self::SimpleSpread),
            "simple_tag_coop" | "tag" => Ok(Self::SimpleTagCoop),
            other => Err(ConfigError::Invalid(format!(
                "unknown scenario {other:?}: expected simple_spread, simple_tag_coop or the path \
                 of a swarm description (.toml)"
            ))),
        }
    }

    /// `--scenario` on the command line: a preset name, or the path of a swarm description
    /// (a `.toml` or `.json` file in the world's scenario format).
    pub fn from_arg(arg: &str) -> Result<Self, ConfigError> {
        let path = Path::new(arg);
        let is_file = path.extension().is_some_and(|e| e == "toml" || e == "json");
        if !is_file {
            return Self::parse(arg);
        }
        let table = TrainConfig::read_fields(path)?;
        let spec: ScenarioSpec =
            toml::Value::Table(table)
                .try_into()
                .map_err(|e: toml::de::Error| ConfigError::Parse {
                    path: arg.to_string(),
                    message: e.to_string(),
                })?;
        Ok(Self::Swarm(spec))
    }

    /// The canonical name (`swarm` for a configured swarm).
    pub fn as_str(&self) -> &'static str {
        match self {
            Self::SimpleSpread => "simple_spread",
            Self::SimpleTagCoop => "simple_tag_coop",
            Self::Swarm(_) => "swarm",
        }
    }

    /// Whether this is one of the paper's two scenarios.
    pub fn is_preset(&self) -> bool {
        !matches!(self, Self::Swarm(_))
    }
}

impl Serialize for ScenarioName {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match (self, s.is_human_readable()) {
            (Self::Swarm(spec), true) => spec.serialize(s),
            (Self::Swarm(spec), false) => {
                let text = toml::to_string(spec).map_err(serde::ser::Error::custom)?;
                s.serialize_newtype_variant("ScenarioName", 2, "swarm", &text)
            }
            (preset, true) => s.serialize_str(preset.as_str()),
            (Self::SimpleSpread, false) => {
                s.serialize_unit_variant("ScenarioName", 0, "simple_spread")
            }
            (Self::SimpleTagCoop, false) => {
                s.serialize_unit_variant("ScenarioName", 1, "simple_tag_coop")
            }
        }
    }
}

impl<'de> Deserialize<'de> for ScenarioName {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::{self, value::MapAccessDeserializer, EnumAccess, VariantAccess};
        struct Visit;
        impl<'de> de::Visitor<'de> for Visit {
            type Value = ScenarioName;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("\"simple_spread\", \"simple_tag_coop\" or a swarm table")
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<ScenarioName, E> {
                match v {
                    "simple_spread" => Ok(ScenarioName::SimpleSpread),
                    "simple_tag_coop" => Ok(ScenarioName::SimpleTagCoop),
                    other => Err(E::invalid_value(de::Unexpected::Str(other), &self)),
                }
            }
            fn visit_map<A: de::MapAccess<'de>>(self, map: A) -> Result<ScenarioName, A::Error> {
                ScenarioSpec::deserialize(MapAccessDeserializer::new(map)).map(ScenarioName::Swarm)
            }
            fn visit_enum<A: EnumAccess<'de>>(self, data: A) -> Result<ScenarioName, A::Error> {
                let (index, variant): (u32, _) = data.variant()?;
                match index {
                    0 => variant.unit_variant().map(|()| ScenarioName::SimpleSpread),
                    1 => variant.unit_variant().map(|()| ScenarioName::SimpleTagCoop),
                    2 => {
                        let text: String = variant.newtype_variant()?;
                        toml::from_str(&text)
                            .map(ScenarioName::Swarm)
                            .map_err(de::Error::custom)
                    }
                    other => Err(de::Error::invalid_value(
                        de::Unexpected::Unsigned(other.into()),
                        &"scenario variant 0, 1 or 2",
                    )),
                }
            }
        }
        if d.is_human_readable() {
            d.deserialize_any(Visit)
        } else {
            const VARIANTS: &[&str] = &["simple_spread", "simple_tag_coop", "swarm"];
            d.deserialize_enum("ScenarioName", VARIANTS, Visit)
        }
    }
}

/// Which learning algorithm drives the schedule of SPEC §7.
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum Algo {
    /// Model-free MASAC: the actor-critic batches come from the real buffer only.
    Masac,
    /// MAMBPO: a learned world model fills the model buffer (SPEC §6); see `crate::mambpo`.
    Mambpo,
}

impl Algo {
    /// Parses the command-line spelling.
    pub fn parse(s: &str) -> Result<Self, ConfigError> {
        match s {
            "masac" => Ok(Self::Masac),
            "mambpo" => Ok(Self::Mambpo),
            other => Err(ConfigError::Invalid(format!(
                "unknown algorithm {other:?}: expected masac or mambpo"
            ))),
        }
    }
}

/// Behaviour of the scripted prey in `simple_tag_coop` (SPEC §3, §10.2).
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum PreyPolicyName {
    /// The code that ran: a uniform random force in the unit disk each step (default).
    Random,
    /// The intended fleeing heuristic of `simple_tag_coop_v2.py`.
    Flee,
}

/// Every knob of a training run. Field docs give the default and its source.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// The world: `simple_spread`, `simple_tag_coop` or a `[scenario]` table describing the
    /// user's swarm ([`ScenarioName`]). Default `simple_spread`.
    pub scenario: ScenarioName,
    /// Algorithm. Default `masac`.
    pub algo: Algo,
    /// Run seed; every random stream is derived from it. Default 0.
    pub seed: u64,
    /// Training episodes. Default 5002: the original stops once env steps exceed 125,025 (§4).
    pub episodes: u64,
    /// Gradient steps per env step once learning has started (G). Default: 1 for MASAC, 10 for
    /// MAMBPO (the paper's configurations; `--grad-steps 10` with MASAC is its second
    /// baseline). See [`TrainConfig::defaults_for`].
    pub grad_steps: u32,
    /// Discount γ. Default 0.95.
    #[serde(serialize_with = "shortest_f32")]
    pub gamma: f32,
    /// Soft target-update rate τ, applied after every gradient step. Default 0.01.
    #[serde(serialize_with = "shortest_f32")]
    pub tau: f32,
    /// Actor Adam learning rate. Default 0.003.
    #[serde(serialize_with = "shortest_f32")]
    pub lr_actor: f32,
    /// Critic Adam learning rate (each of the twin critics has its own Adam). Default 0.003.
    #[serde(serialize_with = "shortest_f32")]
    pub lr_critic: f32,
    /// log α Adam learning rate. Default 0.003 (= lr_actor in the code).
    #[serde(serialize_with = "shortest_f32")]
    pub lr_alpha: f32,
    /// Actor coupled L2 weight decay (added to the gradient after clipping). Default 1e-4.
    #[serde(serialize_with = "shortest_f32")]
    pub actor_weight_decay: f32,
    /// Global L2 gradient-norm clip over all actor parameters. Default 0.5.
    #[serde(serialize_with = "shortest_f32")]
    pub actor_grad_clip: f32,
    /// Initial log α of every agent. Default 0 (α = 1, what the code ran); the paper's "0.1" is
    /// `ln 0.1 = -2.302585` (§10.1).
    #[serde(serialize_with = "shortest_f32")]
    pub log_alpha_init: f32,
    /// Target entropy H̄ of the α auto-tuning. Default −2 (= −action dimension).
    #[serde(serialize_with = "shortest_f32")]
    pub target_entropy: f32,
    /// Rows per actor-critic batch. Default 256.
    pub batch_size: usize,
    /// Rows of each batch drawn from the real buffer B_env; the rest come from the AC buffer
    /// (B_env itself for MASAC, B_model for MAMBPO). Default 25 = ⌊256·0.1⌋.
    pub real_rows: usize,
    /// Capacity of the FIFO real buffer B_env. Default 100,000.
    pub buffer_capacity: usize,
    /// Learner calls without learning: updates start at call k > warmup_calls. Default 2500
    /// (100 episodes).
    pub warmup_calls: u64,
    /// Width of both hidden layers of each actor. Default 128.
    pub actor_hidden: usize,
    /// Width of both hidden layers of each critic. Default 256.
    pub critic_hidden: usize,
    /// Lower log-std clamp of the actor head. Default −20.
    #[serde(serialize_with = "shortest_f32")]
    pub log_std_min: f32,
    /// Upper log-std clamp of the actor head. Default 2.
    #[serde(serialize_with = "shortest_f32")]
    pub log_std_max: f32,
    /// Also store the 25th transition of each episode (the code drops it; §10.10). Default false.
    pub store_final_transition: bool,
    /// Prey behaviour in `simple_tag_coop`. Default `random` (what ran).
    pub prey_policy: PreyPolicyName,
    /// Episodes between checkpoints (checkpoint j holds the weights after j·this episodes).
    /// Default 250.
    pub checkpoint_every: u64,
    /// Worker threads for the per-agent updates and the world model (1 = serial; values above
    /// the machine's cores use the cores). Results are bit-identical for any value. Default 2
    /// (the two cores of the reference machine).
    pub threads: usize,
    /// Width of the world-model hidden layers (MAMBPO). Default 200.
    pub model_hidden: usize,
    /// Ensemble members (MAMBPO); all are trained and used. Default 10.
    pub model_ensemble: usize,
    /// World-model Adam (amsgrad) learning rate. Default 0.01.
    #[serde(serialize_with = "shortest_f32")]
    pub model_lr: f32,
    /// World-model coupled L2 weight decay. Default 0.001.
    #[serde(serialize_with = "shortest_f32")]
    pub model_weight_decay: f32,
    /// Learner calls between world-model trainings. Default 250.
    pub model_train_every: u64,
    /// Adam steps per world-model training. Default 500.
    pub model_train_steps: u32,
    /// Rows per world-model batch. Default 512.
    pub model_batch_size: usize,
    /// Model rollouts per gradient step; M = this · G rows per env step. Default 2000.
    pub model_rollouts_per_grad_step: usize,
    /// Retired ([`AlwaysOn`]): MAMBPO always evaluates only the ensemble member chosen for each
    /// rollout row (exact shortcut 1 of `crate::mambpo`).
    pub model_chosen_member_only: AlwaysOn,
    /// Retired ([`AlwaysOn`]): MAMBPO always generates only the B_model rows that the env step's
    /// G gradient steps will draw (exact shortcut 2 of `crate::mambpo`).
    pub model_drawn_rows_only: AlwaysOn,
    /// Deterministic evaluation episodes of the one-step R² measured at every checkpoint
    /// (MAMBPO, SPEC §8; 0 turns the measurement off). Default 250.
    pub model_r2_episodes: u64,
    /// Minutes of training between resume points: besides the checkpoints, `resume.state` is
    /// rewritten at the first episode end after this much wall time, so a killed run loses at
    /// most about this much work (0 turns it off: resume points at checkpoints only). Default 10.
    ///
    /// It decides when the run can be continued from, never what the run computes, so it is
    /// an operational setting: it lives in `config.toml` and `--set` like every field, but not
    /// in the checkpoints' copy of the configuration nor in the run id (see
    /// [`TrainConfig::OPERATIONAL_FIELDS`]); a run resumed with another value gives the same bits.
    #[serde(skip, default = "default_resume_every_minutes")]
    pub resume_every_minutes: f64,
}

/// An f32 setting in a config file is the shortest decimal that reads back as the same f32
/// (`gamma = 0.95`, not its f64 widening `0.949999988079071`), as a user would write it; binary
/// formats (the configuration inside checkpoints) keep its four bytes.
fn shortest_f32<S: serde::Serializer>(v: &f32, s: S) -> Result<S::Ok, S::Error> {
    if s.is_human_readable() {
        s.serialize_f64(v.to_string().parse::<f64>().unwrap_or(f64::from(*v)))
    } else {
        s.serialize_f32(*v)
    }
}

/// A retired switch: always on, no longer a setting.
///
/// `model_chosen_member_only` and `model_drawn_rows_only` once turned MAMBPO's exact rollout
/// shortcuts off, to compare them with the reference path. The shortcuts give the same rows and
/// batches as that path (tested), so training now always takes them, and the reference paths are
/// reached only from tests and `bench --algo mambpo`, through
/// [`crate::mambpo::MambpoSettings`]. The two fields stay, fixed at `true`, because checkpoint
/// format 1 and the run id ([`TrainConfig::identity_toml`]) hold them: checkpoints and exported
/// blobs keep their bytes, and old `config.toml` files (which list them as `true`) still read.
/// `false` is refused, naming the reason; the TOML that users see ([`TrainConfig::to_toml`],
/// `default-config`) leaves them out ([`TrainConfig::RETIRED_FIELDS`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct AlwaysOn;

impl Serialize for AlwaysOn {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bool(true)
    }
}

impl<'de> Deserialize<'de> for AlwaysOn {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        if bool::deserialize(d)? {
            Ok(AlwaysOn)
        } else {
            Err(serde::de::Error::custom(RETIRED_MESSAGE))
        }
    }
}

/// Why a retired switch cannot be turned off.
pub const RETIRED_MESSAGE: &str = "this switch is retired and always on: MAMBPO's exact rollout \
     shortcuts give the reference path's rows and batches (tested), and that path now runs only \
     in the tests and in `bench --algo mambpo`";

fn default_resume_every_minutes() -> f64 {
    10.0
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            scenario: ScenarioName::SimpleSpread,
            algo: Algo::Masac,
            seed: 0,
            episodes: 5002,
            grad_steps: 1,
            gamma: 0.95,
            tau: 0.01,
            lr_actor: 0.003,
            lr_critic: 0.003,
            lr_alpha: 0.003,
            actor_weight_decay: 1e-4,
            actor_grad_clip: 0.5,
            log_alpha_init: 0.0,
            target_entropy: -2.0,
            batch_size: 256,
            real_rows: 25,
            buffer_capacity: 100_000,
            warmup_calls: 2500,
            actor_hidden: 128,
            critic_hidden: 256,
            log_std_min: -20.0,
            log_std_max: 2.0,
            store_final_transition: false,
            prey_policy: PreyPolicyName::Random,
            checkpoint_every: 250,
            threads: 2,
            model_hidden: 200,
            model_ensemble: 10,
            model_lr: 0.01,
            model_weight_decay: 0.001,
            model_train_every: 250,
            model_train_steps: 500,
            model_batch_size: 512,
            model_rollouts_per_grad_step: 2000,
            model_chosen_member_only: AlwaysOn,
            model_drawn_rows_only: AlwaysOn,
            model_r2_episodes: 250,
            resume_every_minutes: default_resume_every_minutes(),
        }
    }
}

/// Why a configuration was rejected.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("config file {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is not valid TOML/JSON of this schema.
    #[error("config file {path}: {message}")]
    Parse {
        /// The file.
        path: String,
        /// The parser's message (names the offending field).
        message: String,
    },
    /// A value or combination of values is not usable.
    #[error("invalid configuration: {0}")]
    Invalid(String),
}

impl TrainConfig {
    /// The defaults of `algo`: [`TrainConfig::default`] with `algo` and that algorithm's own
    /// defaults, the paper's configuration of it (MAMBPO: G = 10 gradient steps per env step;
    /// MASAC: G = 1). What a bare `train --algo A` runs.
    pub fn defaults_for(algo: Algo) -> Self {
        let grad_steps = match algo {
            Algo::Masac => 1,
            Algo::Mambpo => 10,
        };
        Self {
            algo,
            grad_steps,
            ..Self::default()
        }
    }

    /// Reads a TOML (`.toml`) or JSON (any other extension) file; absent fields take the
    /// defaults of the algorithm the file names ([`TrainConfig::defaults_for`]; MASAC when it
    /// names none).
    pub fn from_file(path: &Path) -> Result<Self, ConfigError> {
        let table = Self::read_fields(path)?;
        let algo = Self::algo_of(&table).map_err(|message| ConfigError::Parse {
            path: path.display().to_string(),
            message,
        })?;
        Self::defaults_for(algo.unwrap_or(Algo::Masac))
            .with_fields(table)
            .map_err(|e| ConfigError::Parse {
                path: path.display().to_string(),
                message: e.to_string(),
            })
    }

    /// The fields a TOML (`.toml`) or JSON (any other extension) file sets, as TOML values.
    pub fn read_fields(path: &Path) -> Result<toml::Table, ConfigError> {
        let parse_err = |message: String| ConfigError::Parse {
            path: path.display().to_string(),
            message,
        };
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            path: path.display().to_string(),
            source,
        })?;
        if path.extension().is_some_and(|e| e == "toml") {
            toml::from_str(&text).map_err(|e| parse_err(e.to_string()))
        } else {
            let json: serde_json::Value =
                serde_json::from_str(&text).map_err(|e| parse_err(e.to_string()))?;
            toml::Table::try_from(json).map_err(|e| parse_err(e.to_string()))
        }
    }

    /// The algorithm a set of fields names, if any.
    pub fn algo_of(fields: &toml::Table) -> Result<Option<Algo>, String> {
        fields
            .get("algo")
            .map(|v| {
                v.clone()
                    .try_into::<Algo>()
                    .map_err(|e| format!("algo: {e}"))
            })
            .transpose()
    }

    /// Fields that change how a run is operated but never its results; they are kept out of
    /// the serialised configuration inside checkpoints (whose format therefore does not
    /// depend on them) and out of [`TrainConfig::identity_toml`].
    pub const OPERATIONAL_FIELDS: [&'static str; 1] = ["resume_every_minutes"];

    /// Fields kept only for the checkpoint format and the run id, always `true` ([`AlwaysOn`]):
    /// left out of [`TrainConfig::to_toml`], accepted as `true` in config files, refused as
    /// `false`.
    pub const RETIRED_FIELDS: [&'static str; 2] =
        ["model_chosen_member_only", "model_drawn_rows_only"];

    /// This configuration with the fields of `table` replaced (TOML values, checked by the
    /// same deserialiser as a config file; an unknown field is an error).
    pub fn with_fields(&self, fields: toml::Table) -> Result<Self, toml::de::Error> {
        let mut table: toml::Table =
            toml::from_str(&self.to_toml()).expect("a config's own TOML parses");
        table.extend(fields);
        let resume_every = table.remove("resume_every_minutes");
        let mut cfg: Self = toml::Value::Table(table).try_into()?;
        if let Some(v) = resume_every {
            cfg.resume_every_minutes = match v {
                toml::Value::Float(f) => f,
                toml::Value::Integer(i) => i as f64,
                other => {
                    return Err(serde::de::Error::custom(format!(
                        "resume_every_minutes: expected a number of minutes, found {}",
                        other.type_str()
                    )))
                }
            };
        }
        Ok(cfg)
    }

    /// The configuration as TOML text (what is saved beside the results): every setting, the
    /// operational ones last, without the [`TrainConfig::RETIRED_FIELDS`].
    pub fn to_toml(&self) -> String {
        let text: String = self
            .identity_toml()
            .split_inclusive('\n')
            .filter(|line| {
                !Self::RETIRED_FIELDS
                    .iter()
                    .any(|f| line.strip_prefix(f).is_some_and(|r| r.starts_with(" = ")))
            })
            .collect();
        let operational = format!("resume_every_minutes = {:?}\n", self.resume_every_minutes);
        // After the plain keys and before the first table (a swarm's `[scenario]`), where a
        // top-level key still belongs to the top level.
        let tables = text
            .match_indices('\n')
            .map(|(i, _)| i + 1)
            .find(|&i| text[i..].starts_with('['))
            .unwrap_or(text.len());
        let (keys, rest) = text.split_at(tables);
        if rest.is_empty() {
            format!("{keys}{operational}")
        } else {
            format!("{}\n{operational}\n{rest}", keys.trim_end())
        }
    }

    /// The fields that decide what a run computes, as TOML text: [`TrainConfig::to_toml`]
    /// without the [`TrainConfig::OPERATIONAL_FIELDS`], and with the
    /// [`TrainConfig::RETIRED_FIELDS`] (`true`) where format 1 had them. The run id of exported
    /// blobs hashes it.
    pub fn identity_toml(&self) -> String {
        toml::to_string(self).expect("a flat struct of numbers and enums always serialises")
    }

    /// The world this configuration trains in: a preset's description (with `prey_policy`),
    /// or the swarm's own.
    pub fn world_spec(&self) -> ScenarioSpec {
        match self.scenario {
            ScenarioName::SimpleSpread => ScenarioSpec::simple_spread(),
            ScenarioName::SimpleTagCoop => {
                let mut spec = ScenarioSpec::simple_tag_coop();
                spec.prey.policy = match self.prey_policy {
                    PreyPolicyName::Random => PreyPolicy::RandomForce,
                    PreyPolicyName::Flee => PreyPolicy::Flee,
                };
                spec
            }
            ScenarioName::Swarm(spec) => spec,
        }
    }

    /// Learning robots N.
    pub fn n_agents(&self) -> usize {
        self.world_spec().robots.count
    }

    /// Steps per episode (the presets: 25).
    pub fn episode_len(&self) -> usize {
        self.world_spec().episode_len
    }

    /// Rejects values that cannot run or that contradict each other.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let mut problems = Vec::new();
        let mut finite_pos = |name: &str, v: f32| {
            if !(v.is_finite() && v > 0.0) {
                problems.push(format!("{name} must be a positive finite number, got {v}"));
            }
        };
        finite_pos("lr_actor", self.lr_actor);
        finite_pos("lr_critic", self.lr_critic);
        finite_pos("lr_alpha", self.lr_alpha);
        finite_pos("tau", self.tau);
        finite_pos("actor_grad_clip", self.actor_grad_clip);
        finite_pos("model_lr", self.model_lr);
        if !(0.0..=1.0).contains(&self.gamma) {
            problems.push(format!("gamma must be in [0, 1], got {}", self.gamma));
        }
        if self.tau > 1.0 {
            problems.push(format!("tau must be in (0, 1], got {}", self.tau));
        }
        for (name, v) in [
            ("actor_weight_decay", self.actor_weight_decay),
            ("model_weight_decay", self.model_weight_decay),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                problems.push(format!("{name} must be finite and >= 0, got {v}"));
            }
        }
        for (name, v) in [
            ("log_alpha_init", self.log_alpha_init),
            ("target_entropy", self.target_entropy),
            ("log_std_min", self.log_std_min),
            ("log_std_max", self.log_std_max),
        ] {
            if !v.is_finite() {
                problems.push(format!("{name} must be finite, got {v}"));
            }
        }
        if self.log_std_min >= self.log_std_max {
            problems.push(format!(
                "log_std_min ({}) must be below log_std_max ({})",
                self.log_std_min, self.log_std_max
            ));
        }
        if self.batch_size == 0 {
            problems.push("batch_size must be at least 1".into());
        }
        if self.real_rows > self.batch_size {
            problems.push(format!(
                "real_rows ({}) cannot exceed batch_size ({})",
                self.real_rows, self.batch_size
            ));
        }
        if self.buffer_capacity < self.batch_size {
            problems.push(format!(
                "buffer_capacity ({}) must hold at least one batch ({})",
                self.buffer_capacity, self.batch_size
            ));
        }
        for (name, v) in [
            ("actor_hidden", self.actor_hidden),
            ("critic_hidden", self.critic_hidden),
            ("threads", self.threads),
            ("model_hidden", self.model_hidden),
            ("model_ensemble", self.model_ensemble),
            ("model_batch_size", self.model_batch_size),
        ] {
            if v == 0 {
                problems.push(format!("{name} must be at least 1"));
            }
        }
        if self.episodes == 0 {
            problems
                .push("episodes must be at least 1 (a run of 0 episodes trains nothing)".into());
        }
        if self.grad_steps == 0 {
            problems.push("grad_steps must be at least 1".into());
        }
        if self.checkpoint_every == 0 {
            problems.push("checkpoint_every must be at least 1".into());
        }
        if self.model_train_every == 0 {
            problems.push("model_train_every must be at least 1".into());
        }
        if !(self.resume_every_minutes.is_finite() && self.resume_every_minutes >= 0.0) {
            problems.push(format!(
                "resume_every_minutes must be a finite number of minutes >= 0, got {}",
                self.resume_every_minutes
            ));
        }
        match self.scenario {
            ScenarioName::SimpleSpread if self.prey_policy == PreyPolicyName::Flee => {
                problems.push("prey_policy = flee only applies to simple_tag_coop".into())
            }
            ScenarioName::Swarm(_) if self.prey_policy != PreyPolicyName::Random => problems.push(
                "prey_policy applies to the presets; a swarm sets scenario.prey.policy".into(),
            ),
            _ => {}
        }
        // Every actor the trainer accepts must run onboard: the firmware's runtime-sized actor
        // takes widths up to policy-core's maxima, so a larger one is refused here, not after
        // hours of training at export.
        use policy_core::runtime::{MAX_HIDDEN, MAX_OBS};
        if self.actor_hidden > MAX_HIDDEN {
            problems.push(format!(
                "actor_hidden = {} is wider than the onboard runtime runs (at most {MAX_HIDDEN}, \
                 policy_core::runtime::MAX_HIDDEN)",
                self.actor_hidden
            ));
        }
        match firmware_sim::world::swarm::SwarmWorld::new(self.world_spec()) {
            Err(e) => problems.push(format!("scenario: {e}")),
            Ok(world) if world.obs_dim() > MAX_OBS => problems.push(format!(
                "scenario: each robot observes {} values, more than the onboard runtime takes \
                 (at most {MAX_OBS}, policy_core::runtime::MAX_OBS); the k_nearest observation \
                 keeps it fixed as the swarm grows",
                world.obs_dim()
            )),
            Ok(_) => {}
        }
        if problems.is_empty() {
            Ok(())
        } else {
            Err(ConfigError::Invalid(problems.join("; ")))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_spec_values_and_valid() {
        let c = TrainConfig::default();
        c.validate().unwrap();
        assert_eq!(
            (c.gamma, c.tau, c.batch_size, c.real_rows),
            (0.95, 0.01, 256, 25)
        );
        assert_eq!(c.real_rows, (256.0f64 * 0.1).floor() as usize);
        assert_eq!((c.buffer_capacity, c.warmup_calls), (100_000, 2500));
        assert_eq!((c.log_alpha_init, c.target_entropy), (0.0, -2.0));
    }

    #[test]
    fn toml_round_trip_and_partial_files() {
        let c = TrainConfig::default();
        let back = TrainConfig::default()
            .with_fields(toml::from_str(&c.to_toml()).unwrap())
            .unwrap();
        assert_eq!(back, c);
        let partial: TrainConfig =
            toml::from_str("scenario = \"simple_tag_coop\"\ngrad_steps = 10\n").unwrap();
        assert_eq!(partial.scenario, ScenarioName::SimpleTagCoop);
        assert_eq!(partial.grad_steps, 10);
        assert_eq!(partial.gamma, 0.95);
    }

    #[test]
    fn settings_print_as_a_user_writes_them_and_read_back_exactly() {
        let text = TrainConfig::default().to_toml();
        for line in [
            "gamma = 0.95\n",
            "lr_actor = 0.003\n",
            "actor_weight_decay = 0.0001\n",
        ] {
            assert!(text.contains(line), "{line:?} in\n{text}");
        }
        // Values without a short decimal still read back as the same f32.
        let odd = TrainConfig {
            tau: 0.1f32.next_up(),
            gamma: f32::MIN_POSITIVE,
            ..TrainConfig::default()
        };
        let back = TrainConfig::default()
            .with_fields(toml::from_str(&odd.to_toml()).unwrap())
            .unwrap();
        assert_eq!(
            (back.tau.to_bits(), back.gamma.to_bits()),
            (odd.tau.to_bits(), odd.gamma.to_bits())
        );
        // The binary form inside checkpoints keeps four bytes per f32.
        let a = postcard::to_allocvec(&TrainConfig::default()).unwrap();
        let b = postcard::to_allocvec(&odd).unwrap();
        assert_eq!(a.len(), b.len());
        let back: TrainConfig = postcard::from_bytes(&b).unwrap();
        assert_eq!(back, odd);
    }

    /// The retired shortcut switches: format 1's bytes (`true` is postcard's `01`, at the
    /// place the fields always had) and identity lines stay, users' TOML no longer shows them,
    /// old files that list them read, and turning one off is refused with the reason.
    #[test]
    fn retired_switches_keep_their_bytes_and_cannot_be_turned_off() {
        assert_eq!(postcard::to_allocvec(&AlwaysOn).unwrap(), [1u8]);
        assert_eq!(postcard::to_allocvec(&true).unwrap(), [1u8]);
        let c = TrainConfig::default();
        let identity = c.identity_toml();
        assert!(
            identity.contains(
                "model_rollouts_per_grad_step = 2000\nmodel_chosen_member_only = true\n\
                 model_drawn_rows_only = true\n"
            ),
            "{identity}"
        );
        let user = c.to_toml();
        for f in TrainConfig::RETIRED_FIELDS {
            assert!(!user.contains(f), "{f} in\n{user}");
        }
        // An old run's config.toml (the retired lines as `true`) reads as today's.
        let old: TrainConfig = toml::from_str(&identity).unwrap();
        assert_eq!(old, c);
        let back = c.with_fields(toml::from_str(&identity).unwrap()).unwrap();
        assert_eq!(back, c);
        for f in TrainConfig::RETIRED_FIELDS {
            let err = toml::from_str::<TrainConfig>(&format!("{f} = false\n")).unwrap_err();
            assert!(err.to_string().contains("retired"), "{err}");
            assert!(c
                .with_fields(toml::from_str(&format!("{f} = false")).unwrap())
                .is_err());
        }
    }

    #[test]
    fn unknown_field_and_bad_values_are_rejected() {
        assert!(toml::from_str::<TrainConfig>("gama = 0.9\n").is_err());
        let c = TrainConfig {
            real_rows: 300,
            ..TrainConfig::default()
        };
        let msg = c.validate().unwrap_err().to_string();
        assert!(msg.contains("real_rows"), "{msg}");
        let c = TrainConfig {
            lr_actor: f32::NAN,
            ..TrainConfig::default()
        };
        assert!(c.validate().unwrap_err().to_string().contains("lr_actor"));
        assert!(ScenarioName::parse("simple_push").is_err());
    }
}

//! Runs of the authors' own code as run directories of this trainer.
//!
//! `experiments/authors-reference/authors_train.py` trains the authors' PyTorch MASAC/MAMBPO and
//! writes `metrics.jsonl` (one line per episode: `episode`, `env_steps`, `return`, `alpha`) and
//! `actors/ep_NNNNNN.json` (each agent's actor state dict, every 250 episodes). [`import`] turns
//! that into a run directory, so that `eval`, `export`, `firmware-sim run` and `report` treat
//! the authors' runs exactly like the trainer's own:
//! - `config.toml`: the trainer's defaults with the run's scenario, algorithm, G and seed;
//! - `metrics.jsonl`: `episode`, `env_steps`, `charts/episodic_return` and `charts/alpha_i`;
//! - `checkpoints/ep_NNNNNN.ckpt`: the actors and log α. The authors' driver records no
//!   critics, so the checkpoints carry empty critic networks (nothing that reads a policy
//!   checkpoint uses them).

use crate::config::{Algo, ScenarioName, TrainConfig};
use crate::lab::conformance::push_torch_linear;
/// The authors' runs are of the paper's team of three.
const N_AGENTS: usize = 3;
use crate::nn::Net;
use crate::run::checkpoint::{policy_file_name, save_policy, PolicyCheckpoint};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::Path;

#[derive(Deserialize)]
struct Tensor {
    shape: Vec<usize>,
    values: Vec<f32>,
}

#[derive(Deserialize)]
struct AgentActor {
    tensors: BTreeMap<String, Tensor>,
    log_alpha: Option<f32>,
    alpha: f32,
}

#[derive(Deserialize)]
struct ActorsFile {
    format: String,
    scenario: String,
    config: String,
    seed: u64,
    grad_steps: Option<u32>,
    episode: u64,
    agents: Vec<AgentActor>,
}

#[derive(Deserialize)]
struct MetricsLine {
    episode: u64,
    env_steps: u64,
    #[serde(rename = "return")]
    ret: f64,
    alpha: Vec<f64>,
}

/// What [`import`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct Imported {
    /// The run's configuration.
    pub config: TrainConfig,
    /// Episodes of the checkpoints written.
    pub checkpoints: Vec<u64>,
    /// Metrics lines written.
    pub episodes: usize,
}

/// The trainer's actor from one agent's PyTorch state dict (`net.0`, `net.2`, `mu_lay`,
/// `sigma_lay`).
fn actor(agent: &AgentActor, obs_dim: usize, what: &str) -> Result<Net, String> {
    let get = |name: &str| {
        agent
            .tensors
            .get(name)
            .ok_or_else(|| format!("{what}: no tensor {name}"))
    };
    let hidden = get("net.0.weight")?.shape.first().copied().unwrap_or(0);
    let shapes = Net::actor_shapes(obs_dim, hidden);
    let mut params = Vec::new();
    for (layer, &(fan_in, fan_out)) in ["net.0", "net.2", "mu_lay", "sigma_lay"]
        .iter()
        .zip(&shapes)
    {
        let w = get(&format!("{layer}.weight"))?;
        let b = get(&format!("{layer}.bias"))?;
        if w.shape != [fan_out, fan_in] || b.shape != [fan_out] {
            return Err(format!(
                "{what}: {layer} has shapes {:?} and {:?}, expected [{fan_out}, {fan_in}] and [{fan_out}]",
                w.shape, b.shape
            ));
        }
        if w.values.len() != fan_in * fan_out || b.values.len() != fan_out {
            return Err(format!("{what}: {layer} holds the wrong number of values"));
        }
        push_torch_linear(&mut params, &w.values, &b.values, fan_in);
    }
    let net = Net { shapes, params };
    if !net.is_finite() {
        return Err(format!("{what}: non-finite weights"));
    }
    Ok(net)
}

/// Imports the authors' run in `src` into the run directory `out` (see the module docs).
pub fn import(src: &Path, out: &Path) -> Result<Imported, String> {
    let actors_dir = src.join("actors");
    let mut files: Vec<_> = std::fs::read_dir(&actors_dir)
        .map_err(|e| format!("{}: {e}", actors_dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(format!("{}: no actors/ep_*.json", src.display()));
    }
    let mut config: Option<TrainConfig> = None;
    let mut checkpoints = Vec::new();
    let ckpt_dir = out.join("checkpoints");
    std::fs::create_dir_all(&ckpt_dir).map_err(|e| format!("{}: {e}", ckpt_dir.display()))?;
    for path in &files {
        let what = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| format!("{what}: {e}"))?;
        let doc: ActorsFile =
            serde_json::from_str(&text).map_err(|e| format!("{what}: not an actors file: {e}"))?;
        if doc.format != "authors-actors/1" {
            return Err(format!("{what}: format {:?}", doc.format));
        }
        if doc.agents.len() != N_AGENTS {
            return Err(format!("{what}: {} agents", doc.agents.len()));
        }
        let scenario = ScenarioName::parse(&doc.scenario).map_err(|e| format!("{what}: {e}"))?;
        let algo = match doc.config.as_str() {
            "default_masac" => Algo::Masac,
            "default_mambpo" => Algo::Mambpo,
            other => return Err(format!("{what}: unknown config {other:?}")),
        };
        let obs_dim = match scenario {
            ScenarioName::SimpleSpread => 18,
            ScenarioName::SimpleTagCoop => 16,
            ScenarioName::Swarm(_) => return Err(format!("{what}: not a paper scenario")),
        };
        let actors = doc
            .agents
            .iter()
            .enumerate()
            .map(|(i, a)| actor(a, obs_dim, &format!("{what} agent {i}")))
            .collect::<Result<Vec<_>, _>>()?;
        let cfg = TrainConfig {
            scenario,
            algo,
            seed: doc.seed,
            grad_steps: doc
                .grad_steps
                .unwrap_or(if algo == Algo::Mambpo { 10 } else { 1 }),
            actor_hidden: actors[0].shapes[0].1,
            ..TrainConfig::default()
        };
        if config.as_ref().is_some_and(|c| *c != cfg) {
            return Err(format!("{what}: another run than the files before it"));
        }
        config = Some(cfg.clone());
        let empty = Net {
            shapes: Vec::new(),
            params: Vec::new(),
        };
        let ckpt = PolicyCheckpoint {
            config: cfg,
            episode: doc.episode,
            actors,
            critics: (0..N_AGENTS)
                .map(|_| [empty.clone(), empty.clone()])
                .collect(),
            log_alpha: doc
                .agents
                .iter()
                .map(|a| a.log_alpha.unwrap_or(a.alpha.ln()))
                .collect(),
        };
        save_policy(&ckpt_dir.join(policy_file_name(doc.episode)), &ckpt)
            .map_err(|e| e.to_string())?;
        checkpoints.push(doc.episode);
    }
    let mut config = config.expect("at least one file");
    config.episodes = *checkpoints.iter().max().expect("at least one file");

    let metrics_src = src.join("metrics.jsonl");
    let text = std::fs::read_to_string(&metrics_src)
        .map_err(|e| format!("{}: {e}", metrics_src.display()))?;
    let mut lines = String::new();
    let mut episodes = 0;
    for (n, line) in text.lines().enumerate() {
        let m: MetricsLine = serde_json::from_str(line)
            .map_err(|e| format!("{} line {}: {e}", metrics_src.display(), n + 1))?;
        if m.episode != n as u64 {
            return Err(format!(
                "{} line {}: episode {}",
                metrics_src.display(),
                n + 1,
                m.episode
            ));
        }
        let mut obj = serde_json::Map::new();
        obj.insert("episode".into(), m.episode.into());
        obj.insert("env_steps".into(), m.env_steps.into());
        obj.insert(
            crate::lab::experiments::rundir::TAG_RETURN.into(),
            m.ret.into(),
        );
        for (i, a) in m.alpha.iter().enumerate() {
            obj.insert(format!("charts/alpha_{i}"), (*a).into());
        }
        lines.push_str(&serde_json::Value::Object(obj).to_string());
        lines.push('\n');
        episodes += 1;
    }
    write_atomic(
        &out.join(crate::lab::experiments::rundir::METRICS_FILE),
        lines.as_bytes(),
    )?;
    write_atomic(&out.join("config.toml"), config.to_toml().as_bytes())?;
    Ok(Imported {
        config,
        checkpoints,
        episodes,
    })
}

fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), String> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes)
        .and_then(|()| std::fs::rename(&tmp, path))
        .map_err(|e| format!("{}: {e}", path.display()))
}

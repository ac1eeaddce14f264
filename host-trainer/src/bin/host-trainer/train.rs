//! `host-trainer train`: the configuration from defaults, file, flags and `--set`, then the run.

use anyhow::{anyhow, Context, Result};
use host_trainer::config::{Algo, ScenarioName, TrainConfig};
use host_trainer::run::{self, RunEnd, RunOptions};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};

use crate::failure::{input, Failure};

#[derive(clap::Args, Default)]
pub(crate) struct Overrides {
    /// World: simple_spread, simple_tag_coop, or the path of a swarm description (.toml or
    /// .json in the scenario format; see TRAINER.md).
    #[arg(long)]
    pub(crate) scenario: Option<String>,
    /// Algorithm: masac or mambpo.
    #[arg(long)]
    pub(crate) algo: Option<String>,
    /// Run seed.
    #[arg(long)]
    pub(crate) seed: Option<u64>,
    /// Training episodes.
    #[arg(long)]
    pub(crate) episodes: Option<u64>,
    /// Gradient steps per env step (G).
    #[arg(long = "grad-steps")]
    pub(crate) grad_steps: Option<u32>,
    /// Worker threads for the per-agent updates.
    #[arg(long)]
    pub(crate) threads: Option<usize>,
    /// Any config field, as TOML: `--set warmup_calls=100 --set log_alpha_init=-2.302585`; a
    /// dotted key sets one key of the scenario: `--set scenario.robots.count=6` (a preset
    /// becomes the swarm it describes, with that key changed).
    #[arg(long = "set", value_name = "FIELD=VALUE")]
    pub(crate) set: Vec<String>,
}

/// Applies `--set FIELD=VALUE` through the TOML representation, so every field is reachable and
/// type-checked by the same deserialiser as config files.
pub(crate) fn apply_set(cfg: TrainConfig, assignments: &[String]) -> Result<TrainConfig> {
    if assignments.is_empty() {
        return Ok(cfg);
    }
    let known: toml::Table = toml::from_str(&cfg.to_toml()).context("config as TOML")?;
    let mut fields = toml::Table::new();
    for a in assignments {
        let (key, value) = a
            .split_once('=')
            .ok_or_else(|| anyhow!("--set {a:?}: expected FIELD=VALUE"))?;
        let mut path = key.trim().split('.');
        let top = path.next().unwrap_or_default();
        let inner: Vec<&str> = path.collect();
        if TrainConfig::RETIRED_FIELDS.contains(&top) {
            return Err(anyhow!(
                "--set {a:?}: {}",
                host_trainer::config::RETIRED_MESSAGE
            ));
        }
        if !known.contains_key(top) {
            return Err(anyhow!("--set {a:?}: unknown config field {top:?}"));
        }
        let parsed: toml::Table = toml::from_str(&format!("v = {}", value.trim()))
            .or_else(|_| toml::from_str(&format!("v = {:?}", value.trim())))
            .with_context(|| format!("--set {a:?}: value is not valid TOML"))?;
        let value = parsed["v"].clone();
        let Some((leaf, tables)) = inner.split_last() else {
            fields.insert(top.to_string(), value);
            continue;
        };
        // A dotted key changes one key inside a table field (the scenario), keeping the rest:
        // the table as set so far, else as configured; a preset name becomes its description.
        let mut whole = fields.get(top).unwrap_or(&known[top]).clone();
        if let (toml::Value::String(name), "scenario") = (&whole, top) {
            let preset = TrainConfig {
                scenario: ScenarioName::parse(name)?,
                ..cfg.clone()
            };
            whole = toml::Value::try_from(preset.world_spec()).context("scenario as TOML")?;
            // The preset's prey policy now lives in the description.
            fields.insert("prey_policy".into(), toml::Value::String("random".into()));
        }
        let mut table = whole
            .as_table_mut()
            .ok_or_else(|| anyhow!("--set {a:?}: {top} is not a table"))?;
        for (depth, part) in tables.iter().enumerate() {
            table = table
                .entry(part.to_string())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()))
                .as_table_mut()
                .ok_or_else(|| {
                    anyhow!(
                        "--set {a:?}: {top}.{} is not a table",
                        tables[..=depth].join(".")
                    )
                })?;
        }
        table.insert(leaf.to_string(), value);
        fields.insert(top.to_string(), whole);
    }
    cfg.with_fields(fields).map_err(|e| anyhow!("--set: {e}"))
}

/// The configuration a new run starts from, before the flags: the defaults of its algorithm
/// ([`TrainConfig::defaults_for`]) with the config file's fields. The algorithm is found first
/// (`--algo`, then `--set algo=...`, then the file; MASAC when none names one), so that a bare
/// `train --algo mambpo` gets MAMBPO's documented defaults.
pub(crate) fn new_run_base(config: Option<&std::path::Path>, o: &Overrides) -> Result<TrainConfig> {
    let fields = match config {
        Some(p) => TrainConfig::read_fields(p)?,
        None => toml::Table::new(),
    };
    let from_set = o.set.iter().rev().find_map(|a| {
        let (k, v) = a.split_once('=')?;
        (k.trim() == "algo").then(|| v.trim().trim_matches('"').to_string())
    });
    let algo = match (o.algo.clone(), from_set) {
        (Some(a), _) | (None, Some(a)) => Algo::parse(&a)?,
        (None, None) => TrainConfig::algo_of(&fields)
            .map_err(|e| {
                anyhow!(
                    "{}: {e}",
                    config.map_or(String::new(), |p| p.display().to_string())
                )
            })?
            .unwrap_or(Algo::Masac),
    };
    TrainConfig::defaults_for(algo)
        .with_fields(fields)
        .with_context(|| match config {
            Some(p) => format!("config file {}", p.display()),
            None => "configuration".into(),
        })
}

pub(crate) fn resolve(base: TrainConfig, o: &Overrides) -> Result<TrainConfig> {
    let mut cfg = base;
    if let Some(s) = &o.scenario {
        cfg.scenario = ScenarioName::from_arg(s)?;
    }
    if let Some(a) = &o.algo {
        cfg.algo = Algo::parse(a)?;
    }
    if let Some(v) = o.seed {
        cfg.seed = v;
    }
    if let Some(v) = o.episodes {
        cfg.episodes = v;
    }
    if let Some(v) = o.grad_steps {
        cfg.grad_steps = v;
    }
    if let Some(v) = o.threads {
        cfg.threads = v;
    }
    let cfg = apply_set(cfg, &o.set)?;
    cfg.validate()?;
    Ok(cfg)
}

pub(crate) fn train(
    out: PathBuf,
    config: Option<PathBuf>,
    resume: bool,
    o: &Overrides,
) -> Result<(), Failure> {
    let base = if resume {
        run::load_run_config(&out)?
    } else {
        new_run_base(config.as_deref(), o).map_err(input)?
    };
    let cfg = resolve(base, o).map_err(input)?;
    let mambpo_hook = &host_trainer::mambpo::make_hook;
    let model_hook: Option<&run::ModelHookFactory> = match cfg.algo {
        Algo::Mambpo => Some(mambpo_hook),
        Algo::Masac => None,
    };
    static STOP: AtomicBool = AtomicBool::new(false);
    ctrlc::set_handler(|| {
        // Ctrl-C, or SIGTERM/SIGHUP from a scheduler's preemption or a closed session.
        if STOP.swap(true, Ordering::SeqCst) {
            eprintln!("second stop signal: exiting without a checkpoint");
            std::process::exit(130);
        }
        eprintln!(
            "stop signal (Ctrl-C or SIGTERM): finishing this episode and writing a checkpoint ..."
        );
    })
    .map_err(|e| Failure {
        status: 1,
        error: anyhow!("installing the Ctrl-C handler: {e}"),
    })?;
    let opts = RunOptions {
        out: out.clone(),
        resume,
        stop: &STOP,
        progress_bar: std::io::stderr().is_terminal(),
        log_every: 50,
        model_hook,
    };
    match run::train_run(cfg, &opts)? {
        RunEnd::Finished { episodes } => {
            println!("finished {episodes} episodes; results in {}", out.display())
        }
        RunEnd::Interrupted { episodes } => println!(
            "interrupted after {episodes} episodes; checkpoint written; continue with \
             `host-trainer train --out {} --resume`",
            out.display()
        ),
    }
    Ok(())
}

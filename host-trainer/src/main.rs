//! `host-trainer`: train, evaluate, export and benchmark MASAC policies (CLI only; the logic is
//! in the library).
//!
//! Exit status: 0 success, 1 training failure (divergence), 2 bad input (flags, config, files).

use anyhow::{anyhow, Context, Result};
use clap::{Parser, Subcommand};
use host_trainer::config::{Algo, ScenarioName, TrainConfig};
use host_trainer::run::{self, RunEnd, RunError, RunOptions};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};

#[derive(Parser)]
#[command(name = "host-trainer", version, about = "MASAC/MAMBPO trainer for the MAMBPO particle-world tasks")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(clap::Args, Default)]
struct Overrides {
    /// Task: simple_spread or simple_tag_coop.
    #[arg(long)]
    scenario: Option<String>,
    /// Algorithm: masac (mambpo once its hook is built in).
    #[arg(long)]
    algo: Option<String>,
    /// Run seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Training episodes.
    #[arg(long)]
    episodes: Option<u64>,
    /// Gradient steps per env step (G).
    #[arg(long = "grad-steps")]
    grad_steps: Option<u32>,
    /// Worker threads for the per-agent updates.
    #[arg(long)]
    threads: Option<usize>,
    /// Any config field, as TOML: `--set warmup_calls=100 --set log_alpha_init=-2.302585`.
    #[arg(long = "set", value_name = "FIELD=VALUE")]
    set: Vec<String>,
}

#[derive(Subcommand)]
enum Command {
    /// Train (or resume) a run.
    Train {
        /// Run directory.
        #[arg(long)]
        out: PathBuf,
        /// Config file (TOML or JSON); flags override it.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Continue the run in --out from its last checkpoint (its config.toml is the base).
        #[arg(long)]
        resume: bool,
        #[command(flatten)]
        overrides: Overrides,
    },
    /// Writes RUN/curve.svg from RUN/metrics.jsonl.
    Plot {
        /// Run directory.
        run: PathBuf,
    },
    /// Prints the default configuration (every field, documented in config.rs) as TOML.
    DefaultConfig,
}

/// An error with its exit status.
struct Failure {
    status: u8,
    error: anyhow::Error,
}

fn input(error: anyhow::Error) -> Failure {
    Failure { status: 2, error }
}

impl From<RunError> for Failure {
    fn from(e: RunError) -> Self {
        match e {
            RunError::Input(m) => Failure {
                status: 2,
                error: anyhow!(m),
            },
            RunError::Runtime(m) => Failure {
                status: 1,
                error: anyhow!(m),
            },
        }
    }
}

/// Applies `--set FIELD=VALUE` through the TOML representation, so every field is reachable and
/// type-checked by the same deserialiser as config files.
fn apply_set(cfg: TrainConfig, assignments: &[String]) -> Result<TrainConfig> {
    if assignments.is_empty() {
        return Ok(cfg);
    }
    let mut table: toml::Table = toml::from_str(&cfg.to_toml()).context("config as TOML")?;
    for a in assignments {
        let (key, value) = a
            .split_once('=')
            .ok_or_else(|| anyhow!("--set {a:?}: expected FIELD=VALUE"))?;
        let key = key.trim();
        if !table.contains_key(key) {
            return Err(anyhow!("--set {a:?}: unknown config field {key:?}"));
        }
        let parsed: toml::Table = toml::from_str(&format!("v = {}", value.trim()))
            .or_else(|_| toml::from_str(&format!("v = {:?}", value.trim())))
            .with_context(|| format!("--set {a:?}: value is not valid TOML"))?;
        table.insert(key.to_string(), parsed["v"].clone());
    }
    toml::Value::Table(table)
        .try_into()
        .map_err(|e| anyhow!("--set: {e}"))
}

fn resolve(base: TrainConfig, o: &Overrides) -> Result<TrainConfig> {
    let mut cfg = base;
    if let Some(s) = &o.scenario {
        cfg.scenario = ScenarioName::parse(s)?;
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

fn train(out: PathBuf, config: Option<PathBuf>, resume: bool, o: &Overrides) -> Result<(), Failure> {
    let base = if resume {
        run::load_run_config(&out)?
    } else {
        match &config {
            Some(p) => TrainConfig::from_file(p).map_err(|e| input(e.into()))?,
            None => TrainConfig::default(),
        }
    };
    let cfg = resolve(base, o).map_err(input)?;
    if cfg.algo == Algo::Mambpo {
        return Err(input(anyhow!(
            "algo mambpo: the world-model hook is not wired into this binary yet"
        )));
    }
    static STOP: AtomicBool = AtomicBool::new(false);
    ctrlc::set_handler(|| {
        if STOP.swap(true, Ordering::SeqCst) {
            eprintln!("second Ctrl-C: exiting without a checkpoint");
            std::process::exit(130);
        }
        eprintln!("Ctrl-C: finishing this episode and writing a checkpoint ...");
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
        model_hook: None,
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

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Train {
            out,
            config,
            resume,
            overrides,
        } => train(out, config, resume, &overrides),
        Command::Plot { run } => run::write_plot(&run)
            .map(|p| println!("wrote {}", p.display()))
            .map_err(Failure::from),
        Command::DefaultConfig => {
            print!("{}", TrainConfig::default().to_toml());
            Ok(())
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            eprintln!("error: {:#}", f.error);
            ExitCode::from(f.status)
        }
    }
}

//! `firmware-sim`: command-line front end. Each subcommand parses its arguments and calls the
//! library; all logic lives in `firmware_sim`.
//!
//! Exit status: 0 on success, 2 for usage and input errors (bad flags, unreadable or malformed
//! files), 1 for anything else.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use clap::{Parser, Subcommand};
use firmware_sim::bench::{self, BenchConfig};
use firmware_sim::replay;
use firmware_sim::world::Scenario;

#[derive(Parser)]
#[command(
    name = "firmware-sim",
    version,
    about = "The MPE particle world and the simulated robot firmware"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Replay a JSON trace (initial state + per-step actions) and print states, observations,
    /// rewards and benchmark info after every step as one JSON document.
    Replay {
        /// The trace file.
        trace: PathBuf,
    },
    /// Measure environment steps per second (full 3-agent step with observations and rewards)
    /// against a naive baseline measured in the same run.
    Bench {
        /// Env steps per timed run.
        #[arg(long, default_value_t = 2_000_000)]
        steps: u64,
        /// Timed runs per variant (the median is reported).
        #[arg(long, default_value_t = 5)]
        runs: usize,
        /// Only this scenario (default: both).
        #[arg(long)]
        scenario: Option<Scenario>,
        /// Seed of the env and action streams.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Also write the results as JSON to this file (atomically).
        #[arg(long)]
        json: Option<PathBuf>,
    },
}

/// An error to report with exit status 2 (the user's input is at fault).
#[derive(Debug)]
struct InputError(anyhow::Error);

impl std::fmt::Display for InputError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:#}", self.0)
    }
}

impl std::error::Error for InputError {}

fn input_error(e: impl Into<anyhow::Error>) -> anyhow::Error {
    anyhow::Error::new(InputError(e.into()))
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Replay { trace } => run_replay(&trace),
        Command::Bench {
            steps,
            runs,
            scenario,
            seed,
            json,
        } => run_bench(steps, runs, scenario, seed, json.as_deref()),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            if e.downcast_ref::<InputError>().is_some() {
                ExitCode::from(2)
            } else {
                ExitCode::from(1)
            }
        }
    }
}

fn run_replay(trace: &Path) -> anyhow::Result<()> {
    let text = std::fs::read_to_string(trace)
        .with_context(|| format!("cannot read trace file {}", trace.display()))
        .map_err(input_error)?;
    let output = replay::replay_str(&text)
        .with_context(|| format!("invalid trace {}", trace.display()))
        .map_err(input_error)?;
    println!("{}", serde_json::to_string(&output)?);
    Ok(())
}

fn run_bench(
    steps: u64,
    runs: usize,
    scenario: Option<Scenario>,
    seed: u64,
    json: Option<&Path>,
) -> anyhow::Result<()> {
    if steps == 0 || runs == 0 {
        return Err(input_error(anyhow::anyhow!(
            "--steps and --runs must be at least 1"
        )));
    }
    let scenarios = match scenario {
        Some(s) => vec![s],
        None => Scenario::ALL.to_vec(),
    };
    let cfg = BenchConfig { steps, runs, seed };
    let results = bench::run(&cfg, &scenarios);
    println!("env steps: {steps} per run, {runs} runs per variant, medians; one thread");
    for r in &results {
        println!(
            "{:<16} Env {:>12.0} env-steps/s = {:>12.0} agent-steps/s | naive baseline {:>10.0} env-steps/s | speedup {:.1}x",
            r.scenario.name(),
            r.env_steps_per_s,
            r.agent_steps_per_s,
            r.naive_env_steps_per_s,
            r.speedup_vs_naive
        );
    }
    if let Some(path) = json {
        let doc =
            serde_json::json!({ "steps": steps, "runs": runs, "seed": seed, "results": results });
        let mut bytes = serde_json::to_vec_pretty(&doc)?;
        bytes.push(b'\n');
        firmware_sim::atomic_file::write_atomic(path, &bytes)
            .with_context(|| format!("cannot write {}", path.display()))
            .map_err(input_error)?;
    }
    Ok(())
}

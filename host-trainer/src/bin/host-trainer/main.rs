//! `host-trainer`: train, evaluate, export and benchmark MASAC and MAMBPO policies.
//!
//! The command line only: this file declares the commands and dispatches them, one module per
//! command does its part (parse, call the library, print), and the logic is in the library.
//! `sweep`, `report` and `import-authors` are driven by the library's `experiments` module.
//!
//! Exit status: 0 success, 1 training failure (divergence), 2 bad input (flags, config, files).

use anyhow::anyhow;
use clap::{Parser, Subcommand};
use host_trainer::config::{Algo, TrainConfig};
use host_trainer::run;
use std::path::PathBuf;
use std::process::ExitCode;

mod bench;
mod conformance;
mod evaluate;
mod export;
mod failure;
mod quickstart;
mod train;

use bench::{bench, peak};
use conformance::conformance;
use export::export;
use failure::{experiment_failure, input, Failure};
use quickstart::quickstart;
use train::{train, Overrides};

#[derive(Parser)]
#[command(
    name = "host-trainer",
    version,
    about = "MASAC/MAMBPO trainer for the MAMBPO particle-world tasks"
)]
struct Cli {
    /// Keep IEEE subnormal floats instead of flushing them to zero (slower on long runs; for
    /// comparison and for bit-compatibility with builds before the flush was introduced).
    #[arg(long, global = true)]
    keep_subnormals: bool,
    #[command(subcommand)]
    command: Command,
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
    /// Deterministic evaluation of a checkpoint (success metric of SPEC §8), printed and written
    /// as JSON (default RUN/eval/ep_K_seed_S.json).
    Eval {
        /// Run directory.
        run: PathBuf,
        /// Checkpoint: episodes trained (e.g. 1250), or `last`.
        #[arg(long, default_value = "last")]
        checkpoint: String,
        /// Evaluation episodes [default: 250, the paper's; 1000 with --fresh].
        #[arg(long)]
        episodes: Option<u64>,
        /// Evaluation seed (episode e uses episode_rng(seed, e)) [default: 1000000, the paper's
        /// fixed set].
        #[arg(long, conflicts_with = "fresh")]
        seed: Option<u64>,
        /// Fresh episodes: the seed of this run and checkpoint (SPEC §8), written by default to
        /// RUN/eval/fresh/ep_K_seed_S.json, where `report` finds them.
        #[arg(long)]
        fresh: bool,
        /// JSON output path.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Exports a checkpoint: robot_<i>.blob per robot and trajectories.json for
    /// `firmware-sim validate`.
    Export {
        /// Run directory.
        run: PathBuf,
        /// Checkpoint: episodes trained, or `last`.
        #[arg(long, default_value = "last")]
        checkpoint: String,
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
        /// Closed-loop evaluation episodes recorded in the trajectory file.
        #[arg(long, default_value_t = 3)]
        episodes: u64,
        /// Seed of those episodes.
        #[arg(long, default_value_t = host_trainer::eval::PAPER_EVAL_SEED)]
        seed: u64,
    },
    /// A short end-to-end demo: train a few hundred episodes, evaluate, export blobs.
    Quickstart {
        /// Task: simple_spread or simple_tag_coop.
        #[arg(long, default_value = "simple_spread")]
        scenario: String,
        /// Run directory (the export goes to RUN/export).
        #[arg(long, default_value = "runs/quickstart")]
        out: PathBuf,
        /// Training episodes (the first 100 are the warm-up of SPEC §7).
        #[arg(long, default_value_t = 200)]
        episodes: u64,
        /// Run seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
    /// Writes RUN/curve.svg from RUN/metrics.jsonl.
    Plot {
        /// Run directory.
        run: PathBuf,
    },
    /// Milliseconds per env step after warm-up, by phase, vs the FLOP floor.
    Bench {
        /// Episodes measured per repeat (25 env steps each).
        #[arg(long, default_value_t = 4)]
        measure_episodes: u64,
        /// Repeats per thread count (median reported).
        #[arg(long, default_value_t = 3)]
        repeats: usize,
        /// MASAC only: thread counts to measure, the first is the baseline [default: 1,2]. A
        /// MAMBPO bench measures one thread count, `--threads` (or the config's `threads`).
        #[arg(long, value_delimiter = ',')]
        threads_list: Option<Vec<usize>>,
        /// MAMBPO only: env steps measured per repeat and shortcut combination.
        #[arg(long, default_value_t = 5)]
        mambpo_env_steps: usize,
        /// MAMBPO only: model Adam steps measured (then amortised as 500 per 250 calls).
        #[arg(long, default_value_t = 20)]
        mambpo_train_steps: u32,
        /// MAMBPO only: measure the default path (both shortcuts on) alone, without the
        /// reference and single-shortcut combinations (quick A/B of builds).
        #[arg(long)]
        default_path_only: bool,
        /// JSON report path (written atomically).
        #[arg(long)]
        json: Option<PathBuf>,
        /// Config file (TOML or JSON); flags override it.
        #[arg(long)]
        config: Option<PathBuf>,
        #[command(flatten)]
        overrides: Overrides,
    },
    /// Measures this machine's f32 FMA peak (AVX2 and AVX-512, 1 and N threads): the rate
    /// that FLOP floors should be divided by.
    Peak {
        /// FMA loop iterations per thread (12 chains each).
        #[arg(long, default_value_t = 200_000_000)]
        iters: u64,
        /// Thread counts to measure.
        #[arg(long, value_delimiter = ',', default_value = "1,2")]
        threads_list: Vec<usize>,
        /// JSON report path (written atomically).
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Runs a manifest of training runs as child processes (skips complete runs, resumes
    /// interrupted ones); see experiments/README.md.
    Sweep(host_trainer::lab::experiments::cli::SweepArgs),
    /// The paper's figures and tables (Fig. 3, ratio, Table 1, Fig. 5, Table 3, SUMMARY.md)
    /// from run directories.
    Report(host_trainer::lab::experiments::cli::ReportArgs),
    /// MAMBPO world-model report of a run: RUN/model_report.svg (R² over the learning curve,
    /// Fig. 5), RUN/model_report.md and .json (R² per checkpoint, reward-bias table, Table 3).
    ModelReport {
        /// Run directory.
        run: PathBuf,
    },
    /// Replays learner calls recorded from the authors' own code (vector files of
    /// experiments/conformance/authors_vectors.py) through this trainer and prints the error of
    /// every tensor; exit 1 if any is above the tolerance (docs/CONFORMANCE.md).
    Conformance {
        /// Vector files.
        #[arg(required = true)]
        files: Vec<PathBuf>,
        /// Print only the summary line of each file, not every tensor.
        #[arg(long)]
        summary: bool,
    },
    /// Imports a run of the authors' own code (the output folder of
    /// experiments/authors-reference/authors_train.py) as a run directory: config.toml,
    /// metrics.jsonl and a policy checkpoint per recorded actor set, for eval, export and report.
    ImportAuthors {
        /// The authors' run folder (metrics.jsonl, actors/ep_*.json).
        src: PathBuf,
        /// Run directory to write.
        #[arg(long)]
        out: PathBuf,
    },
    /// Prints the default configuration (every field, documented in config.rs) as TOML.
    DefaultConfig {
        /// The defaults of this algorithm (masac or mambpo).
        #[arg(long, default_value = "masac")]
        algo: String,
    },
}

fn main() -> ExitCode {
    host_trainer::kernels::signals::restore_default_sigpipe();
    let cli = Cli::parse();
    // Before any computation: subnormals flushed to zero on this thread, and from it on every
    // thread the trainer starts (see `host_trainer::kernels::fpenv` for why).
    if !cli.keep_subnormals {
        host_trainer::kernels::fpenv::flush_subnormals();
    }
    // Freed tensor buffers stay in the heap instead of going back to the kernel
    // (`host_trainer::kernels::heap`); a refusal only costs speed.
    host_trainer::kernels::heap::keep_freed_memory();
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
        Command::Peak {
            iters,
            threads_list,
            json,
        } => peak(iters, &threads_list, json),
        Command::Bench {
            measure_episodes,
            repeats,
            threads_list,
            mambpo_env_steps,
            mambpo_train_steps,
            default_path_only,
            json,
            config,
            overrides,
        } => bench(
            measure_episodes,
            (mambpo_env_steps, mambpo_train_steps, default_path_only),
            repeats,
            threads_list.as_deref(),
            json,
            config,
            &overrides,
        ),
        Command::Sweep(args) => {
            host_trainer::lab::experiments::cli::sweep(&args).map_err(experiment_failure)
        }
        Command::Report(args) => {
            // The program by its name, not by where this copy of it lies.
            let command = std::iter::once("host-trainer".to_string())
                .chain(std::env::args().skip(1))
                .collect::<Vec<_>>()
                .join(" ");
            let commit = Some(firmware_sim::provenance::build_commit().to_string())
                .filter(|c| c != "unknown");
            host_trainer::lab::experiments::cli::report(&args, command, commit)
                .map_err(experiment_failure)
        }
        Command::Eval {
            run,
            checkpoint,
            episodes,
            seed,
            fresh,
            out,
        } => evaluate::eval_command(&run, &checkpoint, episodes, seed, fresh, out),
        Command::Export {
            run,
            checkpoint,
            out,
            episodes,
            seed,
        } => export(&run, &checkpoint, &out, episodes, seed),
        Command::Quickstart {
            scenario,
            out,
            episodes,
            seed,
        } => quickstart(&scenario, &out, episodes, seed),
        Command::ModelReport { run } => host_trainer::lab::model_report::write_model_report(&run)
            .map(|paths| paths.iter().for_each(|p| println!("wrote {}", p.display())))
            .map_err(|e| input(anyhow!(e))),
        Command::Conformance { files, summary } => conformance(&files, summary),
        Command::ImportAuthors { src, out } => {
            host_trainer::lab::experiments::authors::import(&src, &out)
                .map(|done| {
                    println!(
                        "wrote {}: {} episodes of metrics, checkpoints {:?}",
                        out.display(),
                        done.episodes,
                        done.checkpoints
                    )
                })
                .map_err(|e| input(anyhow!(e)))
        }
        Command::DefaultConfig { algo } => Algo::parse(&algo)
            .map(|a| print!("{}", TrainConfig::defaults_for(a).to_toml()))
            .map_err(|e| input(anyhow!(e))),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            eprintln!("error: {:#}", f.error);
            ExitCode::from(f.status)
        }
    }
}

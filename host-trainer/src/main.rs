//! `host-trainer`: train, evaluate, export and benchmark MASAC policies (CLI only; the logic is
//! in the library).
//!
//! Exit status: 0 success, 1 training failure (divergence), 2 bad input (flags, config, files).

use anyhow::{anyhow, Context, Result};
use clap::{Parser, Subcommand};
use host_trainer::config::{Algo, ScenarioName, TrainConfig};
use host_trainer::nets::Kernels;
use host_trainer::run::{self, RunEnd, RunError, RunOptions};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};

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

#[derive(clap::Args, Default)]
struct Overrides {
    /// Task: simple_spread or simple_tag_coop.
    #[arg(long)]
    scenario: Option<String>,
    /// Algorithm: masac or mambpo.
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
        /// Compute device: flex (pure-Rust CPU) or cuda (needs the `cuda` build feature).
        #[arg(long, default_value = "flex")]
        device: String,
        /// Network kernels on the CPU: fused (hand-fused host kernels) or burn (burn's
        /// operations and autodiff, the reference). Same functions, equal to rounding.
        #[arg(long, default_value = "fused")]
        kernels: String,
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
        /// Evaluation episodes.
        #[arg(long, default_value_t = 250)]
        episodes: u64,
        /// Evaluation seed (episode e uses episode_rng(seed, e)).
        #[arg(long, default_value_t = 1_000_000)]
        seed: u64,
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
        #[arg(long, default_value_t = 1_000_000)]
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
        /// reference and single-shortcut combinations (quick A/B of builds or kernels).
        #[arg(long)]
        default_path_only: bool,
        /// Network kernels: fused or burn (see `train --kernels`).
        #[arg(long, default_value = "fused")]
        kernels: String,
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
    Sweep(host_trainer::experiments::cli::SweepArgs),
    /// The paper's figures and tables (Fig. 3, ratio, Table 1, Fig. 5, Table 3, SUMMARY.md)
    /// from run directories.
    Report(host_trainer::experiments::cli::ReportArgs),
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

/// `host-trainer conformance`: every file checked; status 1 if any tensor is off, 2 if a file
/// cannot be read or does not fit the trainer.
fn conformance(files: &[PathBuf], summary: bool) -> Result<(), Failure> {
    use host_trainer::conformance::{check_file, ATOL, RTOL};
    let mut failed = Vec::new();
    for f in files {
        let report = check_file(f)
            .with_context(|| format!("conformance vectors {}", f.display()))
            .map_err(input)?;
        if !summary {
            println!("{}: {}", f.display(), report.provenance);
            print!("{}", report.table());
        }
        let verdict = if report.passes() { "PASS" } else { "FAIL" };
        println!(
            "{verdict} {}: {} tensors, worst relative error {:.3e} (tolerance {ATOL:e} + {RTOL:e} * max|x|){}",
            f.display(),
            report.rows.len(),
            report.worst_rel(),
            if report.faults.is_empty() {
                String::new()
            } else {
                format!(", {} faults", report.faults.len())
            }
        );
        if !report.passes() {
            failed.push(f.display().to_string());
        }
    }
    if failed.is_empty() {
        Ok(())
    } else {
        Err(Failure {
            status: 1,
            error: anyhow!(
                "the trainer differs from the authors' code on {}",
                failed.join(", ")
            ),
        })
    }
}

/// Applies `--set FIELD=VALUE` through the TOML representation, so every field is reachable and
/// type-checked by the same deserialiser as config files.
fn apply_set(cfg: TrainConfig, assignments: &[String]) -> Result<TrainConfig> {
    if assignments.is_empty() {
        return Ok(cfg);
    }
    let known: toml::Table = toml::from_str(&cfg.to_toml()).context("config as TOML")?;
    let mut fields = toml::Table::new();
    for a in assignments {
        let (key, value) = a
            .split_once('=')
            .ok_or_else(|| anyhow!("--set {a:?}: expected FIELD=VALUE"))?;
        let key = key.trim();
        if !known.contains_key(key) {
            return Err(anyhow!("--set {a:?}: unknown config field {key:?}"));
        }
        let parsed: toml::Table = toml::from_str(&format!("v = {}", value.trim()))
            .or_else(|_| toml::from_str(&format!("v = {:?}", value.trim())))
            .with_context(|| format!("--set {a:?}: value is not valid TOML"))?;
        fields.insert(key.to_string(), parsed["v"].clone());
    }
    cfg.with_fields(fields).map_err(|e| anyhow!("--set: {e}"))
}

/// The configuration a new run starts from, before the flags: the defaults of its algorithm
/// ([`TrainConfig::defaults_for`]) with the config file's fields. The algorithm is found first
/// (`--algo`, then `--set algo=...`, then the file; MASAC when none names one), so that a bare
/// `train --algo mambpo` gets MAMBPO's documented defaults.
fn new_run_base(config: Option<&std::path::Path>, o: &Overrides) -> Result<TrainConfig> {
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

fn train(
    out: PathBuf,
    config: Option<PathBuf>,
    resume: bool,
    (device, kernels): (&str, &str),
    o: &Overrides,
) -> Result<(), Failure> {
    let kernels = Kernels::from_name(kernels).map_err(|e| input(anyhow!(e)))?;
    let compute = host_trainer::nets::Compute::from_name(device)
        .map_err(|e| input(anyhow!(e)))?
        .with_kernels(kernels);
    let base = if resume {
        run::load_run_config(&out)?
    } else {
        new_run_base(config.as_deref(), o).map_err(input)?
    };
    let cfg = resolve(base, o).map_err(input)?;
    init_pool(cfg.threads == 1);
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
        compute,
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

fn find_checkpoint(run: &std::path::Path, which: &str) -> Result<(u64, PathBuf), Failure> {
    let dir = run::checkpoint_dir(run);
    let available = host_trainer::checkpoint::list_policy_checkpoints(&dir);
    let episode = if which == "last" {
        *available.last().ok_or_else(|| {
            input(anyhow!(
                "{}: no checkpoints (is {} a run directory?)",
                dir.display(),
                run.display()
            ))
        })?
    } else {
        which.parse::<u64>().map_err(|_| {
            input(anyhow!(
                "--checkpoint {which:?}: expected an episode count or `last`"
            ))
        })?
    };
    if !available.contains(&episode) {
        return Err(input(anyhow!(
            "no checkpoint after {episode} episodes in {}; available: {:?}",
            dir.display(),
            available
        )));
    }
    Ok((
        episode,
        dir.join(host_trainer::checkpoint::policy_file_name(episode)),
    ))
}

fn load_checkpoint(
    run: &std::path::Path,
    which: &str,
) -> Result<host_trainer::checkpoint::PolicyCheckpoint, Failure> {
    let (_, path) = find_checkpoint(run, which)?;
    host_trainer::checkpoint::load_policy(&path).map_err(|e| input(e.into()))
}

fn eval(
    run: &std::path::Path,
    which: &str,
    episodes: u64,
    seed: u64,
    out: Option<PathBuf>,
) -> Result<host_trainer::eval::EvalReport, Failure> {
    if episodes == 0 {
        return Err(input(anyhow!("--episodes must be at least 1")));
    }
    let ckpt = load_checkpoint(run, which)?;
    let progress = host_trainer::progress::Progress::new(episodes, 0, "ep");
    let report = host_trainer::eval::evaluate_with_progress(
        &host_trainer::nets::Compute::flex(),
        &ckpt,
        episodes,
        seed,
        |n| progress.set(n, String::new),
    );
    progress.finish();
    let out = out.unwrap_or_else(|| {
        run.join("eval")
            .join(format!("ep_{:06}_seed_{seed}.json", ckpt.episode))
    });
    let label = if report.nav_failures.is_some() {
        "success"
    } else {
        "catch rate"
    };
    println!(
        "{} checkpoint {} episodes: {label} {:.1}% over {} deterministic episodes (seed {seed}), mean return {:.2}",
        report.scenario,
        report.checkpoint_episode,
        100.0 * report.success_rate,
        report.episodes,
        report.mean_return
    );
    if let Some(n) = &report.nav_failures {
        println!(
            "  failures {}: collision only {:.1}%, not covered only {:.1}%, both {:.1}%",
            n.failed,
            100.0 * n.collision_only,
            100.0 * n.not_covered_only,
            100.0 * n.both
        );
    }
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("creating {}", dir.display()))
            .map_err(input)?;
    }
    host_trainer::checkpoint::write_atomic(
        &out,
        serde_json::to_string_pretty(&report).unwrap().as_bytes(),
    )
    .with_context(|| format!("writing {}", out.display()))
    .map_err(input)?;
    println!("wrote {}", out.display());
    Ok(report)
}

fn export(
    run: &std::path::Path,
    which: &str,
    out: &std::path::Path,
    episodes: u64,
    seed: u64,
) -> Result<(), Failure> {
    let ckpt = load_checkpoint(run, which)?;
    let provenance = format!(
        "host-trainer export {} --checkpoint {} (commit {})",
        run.display(),
        ckpt.episode,
        firmware_sim::provenance::git_commit()
    );
    let summary = host_trainer::export::export(
        &host_trainer::nets::Compute::flex(),
        &ckpt,
        out,
        episodes,
        seed,
        &provenance,
    )
    .map_err(|e| match e {
        host_trainer::export::ExportError::Write { .. } => input(e.into()),
        other => Failure {
            status: 1,
            error: other.into(),
        },
    })?;
    for b in &summary.blobs {
        println!("wrote {}", b.display());
    }
    println!(
        "wrote {} ({} closed-loop episodes, seed {seed})",
        summary.trajectories.display(),
        summary.episodes
    );
    println!(
        "wrote {} (the swarm manifest: run id, checkpoint and each robot's blob CRC)",
        summary.manifest.display()
    );
    Ok(())
}

fn quickstart(
    scenario: &str,
    out: &std::path::Path,
    episodes: u64,
    seed: u64,
) -> Result<(), Failure> {
    let overrides = Overrides {
        scenario: Some(scenario.to_string()),
        seed: Some(seed),
        episodes: Some(episodes),
        ..Overrides::default()
    };
    train(
        out.to_path_buf(),
        None,
        false,
        ("flex", "fused"),
        &overrides,
    )?;
    eval(out, "last", 50, 1_000_000, None)?;
    let export_dir = out.join("export");
    export(out, "last", &export_dir, 3, 1_000_000)?;
    validate_in_firmware(&export_dir)
}

/// The last step of the quickstart: boot one firmware instance per robot from the exported
/// blobs (checks + golden self-test) and compare their actions and closed-loop episodes with
/// the trainer's, exactly as `firmware-sim validate` does. Writes `DIR/validation.json`.
fn validate_in_firmware(export_dir: &std::path::Path) -> Result<(), Failure> {
    use firmware_sim::firmware::Swarm;
    use firmware_sim::validate::{
        validate, TrajectoryFile, DEFAULT_ACTION_TOLERANCE, DEFAULT_POSITION_TOLERANCE,
    };
    let runtime = |error: anyhow::Error| Failure { status: 1, error };
    let file = TrajectoryFile::read(&export_dir.join("trajectories.json"))
        .map_err(|e| runtime(e.into()))?;
    let swarm = Swarm::load_dir(export_dir, file.scenario, None)
        .with_context(|| format!("firmware refused the blobs in {}", export_dir.display()))
        .map_err(runtime)?;
    let report = validate(
        &swarm,
        &file,
        DEFAULT_ACTION_TOLERANCE,
        DEFAULT_POSITION_TOLERANCE,
    )
    .map_err(|e| runtime(e.into()))?;
    let path = export_dir.join("validation.json");
    let json = serde_json::to_vec_pretty(&report).map_err(|e| runtime(e.into()))?;
    firmware_sim::atomic_file::write_atomic(&path, &json)
        .with_context(|| format!("cannot write {}", path.display()))
        .map_err(runtime)?;
    for r in &report.robots {
        println!(
            "firmware robot {}: deterministic max abs {:.2e}, sampled max abs {:.2e}: {}",
            r.agent,
            r.deterministic.max_abs,
            r.sampled.max_abs,
            if r.pass { "pass" } else { "FAIL" }
        );
    }
    println!(
        "firmware closed loop: max position divergence {:.2e} over {} episodes; wrote {}",
        report.max_position_divergence,
        report.episodes.len(),
        path.display()
    );
    if report.pass {
        println!("quickstart: the firmware reproduces the trainer (tolerance {DEFAULT_ACTION_TOLERANCE:e} on actions)");
        Ok(())
    } else {
        Err(runtime(anyhow!(
            "firmware validation failed: see {}",
            path.display()
        )))
    }
}

/// `bench --algo mambpo`: every shortcut combination, the reference (all off) first (or the
/// default path alone).
fn bench_mambpo(
    cfg: &TrainConfig,
    (env_steps, train_steps, default_path_only): (usize, u32, bool),
    repeats: usize,
    (kernels, json): (Kernels, Option<PathBuf>),
) -> Result<(), Failure> {
    if env_steps == 0 || train_steps == 0 || repeats == 0 {
        return Err(input(anyhow!(
            "--mambpo-env-steps, --mambpo-train-steps and --repeats must be positive"
        )));
    }
    let cores = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    println!(
        "bench mambpo: {} G={} M={} E={} threads={} kernels={} ({} env steps x {} repeats per combination, {} model steps; floor at {} cores x {} GFLOP/s)",
        cfg.scenario.as_str(), cfg.grad_steps, cfg.model_rollouts_per_grad_step * cfg.grad_steps as usize,
        cfg.model_ensemble, cfg.threads, kernels.as_str(), env_steps, repeats, train_steps, cores, host_trainer::bench::CORE_PEAK_GFLOPS
    );
    // (chosen member only, drawn rows only, critic rows only); the third needs the second.
    let all = [
        (false, false, false),
        (true, false, false),
        (false, true, false),
        (true, true, false),
        (true, true, true),
    ];
    let combos: &[(bool, bool, bool)] = if default_path_only { &all[4..] } else { &all };
    let results = host_trainer::mambpo_bench::bench_mambpo(
        cfg,
        combos,
        env_steps,
        repeats,
        train_steps,
        cores,
        kernels,
    )
    .map_err(|e| Failure {
        status: 1,
        error: anyhow!("bench: {e}"),
    })?;
    for r in &results {
        // The reference (all shortcuts off) is measured first unless only the default ran.
        let vs_reference = if default_path_only {
            String::new()
        } else {
            format!(
                "; speed-up vs reference {:.2}x",
                results[0].ms_per_env_step / r.ms_per_env_step
            )
        };
        let measured: String = r
            .measured_floors
            .iter()
            .map(|f| {
                format!(
                    "; {}-bit FMA peak measured {:.1} GFLOP/s on {} thread(s): {:.2}x its floor",
                    f.bits, f.peak_gflops, f.threads, f.ratio_to_floor
                )
            })
            .collect();
        println!(
            "chosen-member-only {} drawn-rows-only {} critic-rows-only {}: {:.1} ms/env step = gradient steps {:.1} + rollouts {:.1} ({:.0} rows) + model training {:.1}; GFLOP {:.2}+{:.2}+{:.2}; {:.1} GFLOP/s; floor {:.1} ms ({:.2}x){measured}{vs_reference}; CPU {:.1} ms/env step ({:.2} cores obtained)",
            r.chosen_member_only, r.drawn_rows_only, r.critic_rows_only, r.ms_per_env_step, r.ms_gradient_steps, r.ms_rollouts, r.rows_generated,
            r.ms_model_training, r.gflop_gradient_steps, r.gflop_rollouts, r.gflop_model_training, r.achieved_gflops,
            r.floor_ms_per_env_step, r.ratio_to_floor, r.cpu_ms_per_env_step, r.cores_used
        );
    }
    if let Some(path) = json {
        write_bench_json(
            &path,
            serde_json::json!({ "cores": cores, "kernels": kernels, "config": cfg, "results": results }),
        )?;
    }
    Ok(())
}

fn bench(
    episodes: u64,
    mambpo: (usize, u32, bool),
    repeats: usize,
    threads_list: Option<&[usize]>,
    (kernels, json): (&str, Option<PathBuf>),
    config: Option<PathBuf>,
    o: &Overrides,
) -> Result<(), Failure> {
    let kernels = Kernels::from_name(kernels).map_err(|e| input(anyhow!(e)))?;
    let base = new_run_base(config.as_deref(), o).map_err(input)?;
    let cfg = resolve(base, o).map_err(input)?;
    if cfg.algo == Algo::Mambpo {
        if threads_list.is_some() {
            return Err(input(anyhow!(
                "--threads-list applies to the MASAC bench; a MAMBPO bench measures one thread \
                 count: pass --threads N (one run per thread count)"
            )));
        }
        return bench_mambpo(&cfg, mambpo, repeats, (kernels, json));
    }
    let threads_list = threads_list.unwrap_or(&[1, 2]);
    if threads_list.is_empty() || threads_list.contains(&0) || repeats == 0 || episodes == 0 {
        return Err(input(anyhow!(
            "--threads-list, --repeats and --measure-episodes must be positive"
        )));
    }
    println!(
        "bench: {} G={} batch={} kernels={} ({} episodes x {} repeats per thread count)",
        cfg.scenario.as_str(),
        cfg.grad_steps,
        cfg.batch_size,
        kernels.as_str(),
        episodes,
        repeats
    );
    println!(
        "load average before: {}",
        std::fs::read_to_string("/proc/loadavg")
            .unwrap_or_default()
            .trim()
    );
    let mut results = Vec::new();
    for &threads in threads_list {
        let r =
            host_trainer::bench::bench(&cfg, threads, episodes, repeats, kernels).map_err(|e| {
                Failure {
                    status: 1,
                    error: anyhow!("bench: {e}"),
                }
            })?;
        println!(
            "threads {}: {:.2} ms/env step (repeats {:?}) = sampling {:.2} + critic {:.2} + actor {:.2} + alpha {:.2} + env/other {:.2}; {:.3} GFLOP/grad step, {:.1} GFLOP/s achieved; floor {:.2} ms ({:.2}x)",
            r.threads, r.ms_per_env_step, r.repeats_ms, r.ms_sampling, r.ms_critic, r.ms_actor, r.ms_alpha,
            r.ms_other, r.gflop_per_grad_step, r.achieved_gflops, r.floor_ms_per_env_step,
            r.ms_per_env_step / r.floor_ms_per_env_step
        );
        println!(
            "  CPU time {:.2} ms/env step over {:.2} cores actually obtained",
            r.cpu_ms_per_env_step, r.cores_used
        );
        results.push(r);
    }
    if results.len() > 1 {
        for r in &results[1..] {
            println!(
                "speed-up of {} threads over {} thread(s), same run: {:.2}x",
                r.threads,
                results[0].threads,
                results[0].ms_per_env_step / r.ms_per_env_step
            );
        }
    }
    if let Some(path) = json {
        write_bench_json(
            &path,
            serde_json::json!({ "kernels": kernels, "config": cfg, "results": results }),
        )?;
    }
    Ok(())
}

fn peak(iters: u64, threads_list: &[usize], json: Option<PathBuf>) -> Result<(), Failure> {
    if iters == 0 || threads_list.is_empty() || threads_list.contains(&0) {
        return Err(input(anyhow!(
            "--iters and --threads-list must be positive"
        )));
    }
    let widths = host_trainer::peak::available_widths();
    if widths.is_empty() {
        return Err(input(anyhow!(
            "this CPU has neither AVX2+FMA nor AVX-512F; no FMA loop to measure"
        )));
    }
    let mut rates = Vec::new();
    for &bits in &widths {
        for &threads in threads_list {
            let r = host_trainer::peak::measure(bits, threads, iters)
                .expect("width was detected and threads > 0");
            println!(
                "{bits}-bit FMA, {threads} thread(s): {:.1} GFLOP/s ({:.1} per thread)",
                r.gflops,
                r.gflops / threads as f64
            );
            rates.push(r);
        }
    }
    if let Some(path) = json {
        write_bench_json(&path, serde_json::json!({ "peak": rates, "iters": iters }))?;
    }
    Ok(())
}

/// Writes a bench result file: `fields` (config and results) plus where it came from (command,
/// commit, machine, the load at the end: the machine may be shared) and the FLOP peak used.
fn write_bench_json(path: &std::path::Path, fields: serde_json::Value) -> Result<(), Failure> {
    let provenance = firmware_sim::provenance::Provenance::capture();
    let mut doc = serde_json::json!({
        "command": provenance.command,
        "commit": provenance.commit,
        "dirty_tree": provenance.dirty_tree,
        "machine": provenance.machine,
        "loadavg_at_end": std::fs::read_to_string("/proc/loadavg").unwrap_or_default().trim(),
        "note": "other processes share this machine; compare thread counts only within this file",
        "core_peak_gflops": host_trainer::bench::CORE_PEAK_GFLOPS,
        "flush_subnormals": host_trainer::fpenv::flushes_subnormals(),
        "heap_keeps_freed_memory": host_trainer::heap::keeps_freed_memory(),
        "rayon_threads": rayon::current_num_threads(),
    });
    if let (Some(doc), serde_json::Value::Object(fields)) = (doc.as_object_mut(), fields) {
        doc.extend(fields);
    }
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("creating {}", dir.display()))
            .map_err(input)?;
    }
    let text = serde_json::to_string_pretty(&doc).map_err(|e| input(e.into()))?;
    host_trainer::checkpoint::write_atomic(path, text.as_bytes())
        .with_context(|| format!("writing {}", path.display()))
        .map_err(input)?;
    println!("wrote {}", path.display());
    Ok(())
}

/// Maps a sweep/report error to its exit status (2 bad input, 1 failed runs or writes).
fn experiment_failure(e: host_trainer::experiments::cli::CliError) -> Failure {
    Failure {
        status: e.exit_status(),
        error: anyhow!(e),
    }
}

/// Builds the thread pool that burn's matrix kernels use, with this thread's floating-point
/// setting on every worker. `single` keeps the kernels on the calling thread: a trainer with
/// `threads = 1` then uses exactly one core. Measured (results/bench/README.md): one-thread
/// MASAC 23.3 ms per env step with a one-thread pool against 26.7 ms with the default pool of
/// one worker per core; with `threads = 2` the default pool is faster. Results are identical
/// either way (the kernels split work by output tiles). `RAYON_NUM_THREADS`, if set, wins.
fn init_pool(single: bool) {
    let fp = host_trainer::fpenv::current();
    let mut builder =
        rayon::ThreadPoolBuilder::new().start_handler(move |_| host_trainer::fpenv::apply(fp));
    if single && std::env::var_os("RAYON_NUM_THREADS").is_none() {
        builder = builder.num_threads(1);
    }
    // Fails only if the pool already exists; it is built once, before any computation.
    let _ = builder.build_global();
}

fn main() -> ExitCode {
    // A closed stdout (`host-trainer eval RUN | head -1`) ends the process quietly, as it does
    // other Unix tools, instead of a panic at the next print. Results are files written
    // atomically, so each is either complete or absent.
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: restores the default disposition of one signal, before any other thread exists.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = Cli::parse();
    // Before any computation: subnormals flushed to zero on this thread, and from it on every
    // thread the trainer starts (see `host_trainer::fpenv` for why).
    if !cli.keep_subnormals {
        host_trainer::fpenv::flush_subnormals();
    }
    // Freed tensor buffers stay in the heap instead of going back to the kernel
    // (`host_trainer::heap`); a refusal only costs speed.
    host_trainer::heap::keep_freed_memory();
    // `train` builds the pool once its configuration (and so its thread count) is known.
    if !matches!(cli.command, Command::Train { .. }) {
        init_pool(false);
    }
    let result = match cli.command {
        Command::Train {
            out,
            config,
            resume,
            device,
            kernels,
            overrides,
        } => train(out, config, resume, (&device, &kernels), &overrides),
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
            kernels,
            json,
            config,
            overrides,
        } => bench(
            measure_episodes,
            (mambpo_env_steps, mambpo_train_steps, default_path_only),
            repeats,
            threads_list.as_deref(),
            (&kernels, json),
            config,
            &overrides,
        ),
        Command::Sweep(args) => {
            host_trainer::experiments::cli::sweep(&args).map_err(experiment_failure)
        }
        Command::Report(args) => {
            let command = std::env::args().collect::<Vec<_>>().join(" ");
            let commit = Some(firmware_sim::provenance::git_commit()).filter(|c| c != "unknown");
            host_trainer::experiments::cli::report(&args, command, commit)
                .map_err(experiment_failure)
        }
        Command::Eval {
            run,
            checkpoint,
            episodes,
            seed,
            out,
        } => eval(&run, &checkpoint, episodes, seed, out).map(|_| ()),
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
        Command::ModelReport { run } => host_trainer::model_report::write_model_report(&run)
            .map(|paths| paths.iter().for_each(|p| println!("wrote {}", p.display())))
            .map_err(|e| input(anyhow!(e))),
        Command::Conformance { files, summary } => conformance(&files, summary),
        Command::ImportAuthors { src, out } => {
            host_trainer::experiments::authors::import(&src, &out)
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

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
    /// Run the swarm: one firmware instance per robot (N of them, the export's world), each
    /// booted from its own blob (checked against the world's team size and scenario
    /// fingerprint, self-tested) and acting on its own observation only; prints (and with --out
    /// writes) the evaluation summary as JSON.
    Run(RunArgs),
    /// Validate the onboard actors against the trainer's actions and closed-loop episodes in a
    /// trajectory file from `host-trainer export`. Exit status 1 if a check fails.
    Validate(ValidateArgs),
    /// Report blob size, RAM of one robot instance and time per action (median of several runs
    /// against an env step measured in the same run).
    Footprint(FootprintArgs),
}

/// Arguments of `firmware-sim run`.
#[derive(clap::Args)]
struct RunArgs {
    /// Export directory with robot_0.blob … robot_<N−1>.blob and (normally) swarm.json, whose
    /// scenario spec is the world the N robots run in (without one: the preset of the blobs'
    /// scenario).
    #[arg(long)]
    blobs: PathBuf,
    /// Insist on a paper scenario: simple_spread or simple_tag_coop (the export's world must be
    /// it). Default: the export's own world.
    #[arg(long)]
    scenario: Option<Scenario>,
    /// Evaluation episodes (indices 0..N).
    #[arg(long, default_value_t = 250)]
    episodes: u64,
    /// Seed of the episodes' env streams (world::episode_rng(seed, episode)).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Sample actions with a per-robot seeded generator instead of tanh(mean).
    #[arg(long)]
    stochastic: bool,
    /// Run blobs that do not form one swarm (other runs or checkpoints, blobs that are not the
    /// ones `swarm.json` lists), reporting each difference, instead of refusing them. Blobs
    /// trained for another world (team size, scenario fingerprint) are refused regardless.
    #[arg(long)]
    allow_mixed_swarm: bool,
    /// Write one SVG picture per episode into this directory.
    #[arg(long)]
    render: Option<PathBuf>,
    /// With --render: how many episodes (the first ones) to draw.
    #[arg(long, default_value_t = 10)]
    render_episodes: u64,
    /// Also write the summary JSON to this file (atomically).
    #[arg(long)]
    out: Option<PathBuf>,
}

/// Arguments of `firmware-sim validate`.
#[derive(clap::Args)]
struct ValidateArgs {
    /// Export directory with robot_0.blob … robot_<N−1>.blob (and swarm.json).
    #[arg(long)]
    blobs: PathBuf,
    /// The trajectory file (trajectories.json from host-trainer export).
    #[arg(long)]
    trajectories: PathBuf,
    /// Tolerance on each action component (absolute).
    #[arg(long, default_value_t = firmware_sim::validate::DEFAULT_ACTION_TOLERANCE)]
    tolerance: f64,
    /// Tolerance on the closed-loop position divergence (world units).
    #[arg(long, default_value_t = firmware_sim::validate::DEFAULT_POSITION_TOLERANCE)]
    position_tolerance: f64,
    /// Run blobs that do not form one swarm (other runs or checkpoints, blobs that are not the
    /// ones `swarm.json` lists), reporting each difference, instead of refusing them. Blobs
    /// trained for another world (team size, scenario fingerprint) are refused regardless.
    #[arg(long)]
    allow_mixed_swarm: bool,
    /// Also write the report JSON to this file (atomically).
    #[arg(long)]
    out: Option<PathBuf>,
}

/// Arguments of `firmware-sim footprint`.
#[derive(clap::Args)]
struct FootprintArgs {
    /// Export directory with robot_0.blob … robot_<N−1>.blob (robot 0 is measured) and
    /// (normally) swarm.json.
    #[arg(long)]
    blobs: PathBuf,
    /// Insist on a paper scenario: simple_spread or simple_tag_coop. Default: the export's own
    /// world.
    #[arg(long)]
    scenario: Option<Scenario>,
    /// Actions per timed run.
    #[arg(long, default_value_t = 20_000)]
    actions: usize,
    /// Timed runs (medians are reported).
    #[arg(long, default_value_t = 7)]
    runs: usize,
    /// Semihosting output of the bare-metal image, for its stack and instruction figures.
    #[arg(long)]
    mcu_log: Option<PathBuf>,
    /// Also write the report JSON to this file (atomically).
    #[arg(long)]
    out: Option<PathBuf>,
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
        Command::Run(args) => run_swarm(&args),
        Command::Validate(args) => run_validate(&args),
        Command::Footprint(args) => run_footprint(&args),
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
        let doc = serde_json::json!({
            "provenance": firmware_sim::provenance::Provenance::capture(),
            "steps": steps, "runs": runs, "seed": seed, "results": results
        });
        let mut bytes = serde_json::to_vec_pretty(&doc)?;
        bytes.push(b'\n');
        firmware_sim::atomic_file::write_atomic(path, &bytes)
            .with_context(|| format!("cannot write {}", path.display()))
            .map_err(input_error)?;
    }
    Ok(())
}

/// Pretty JSON with a final newline, printed and, with `out`, written atomically.
fn emit_json(doc: &impl serde::Serialize, out: Option<&Path>) -> anyhow::Result<()> {
    let mut bytes = serde_json::to_vec_pretty(doc)?;
    bytes.push(b'\n');
    print!("{}", String::from_utf8_lossy(&bytes));
    if let Some(path) = out {
        firmware_sim::atomic_file::write_atomic(path, &bytes)
            .with_context(|| format!("cannot write {}", path.display()))
            .map_err(input_error)?;
    }
    Ok(())
}

/// The world of an export directory, checked against `--scenario` when one was given.
fn export_world(
    dir: &Path,
    scenario: Option<Scenario>,
) -> anyhow::Result<(
    firmware_sim::firmware::WorldIdentity,
    Option<firmware_sim::manifest::SwarmManifest>,
)> {
    let context = || format!("cannot start the swarm from {}", dir.display());
    if let Some(wanted) = scenario {
        // Without a spec in the manifest the world is the one named: each blob is then checked
        // against that preset (and a blob of the other scenario names itself).
        let path = dir.join(firmware_sim::manifest::MANIFEST_FILE);
        let manifest = firmware_sim::manifest::SwarmManifest::read_if_present(&path)
            .with_context(context)
            .map_err(input_error)?;
        if manifest.as_ref().is_none_or(|m| m.spec.is_none()) {
            let world = firmware_sim::firmware::WorldIdentity::preset(wanted);
            return Ok((world, manifest));
        }
    }
    let (world, manifest) = firmware_sim::firmware::export_world(dir)
        .with_context(context)
        .map_err(input_error)?;
    if let Some(wanted) = scenario {
        if world.preset != Some(wanted) {
            return Err(input_error(anyhow::anyhow!(
                "cannot start the swarm from {}: --scenario is {wanted}, but its world is {} \
                 ({} robots, scenario fingerprint {:016x})",
                dir.display(),
                world
                    .preset
                    .map_or("a configured swarm".to_string(), |p| p.to_string()),
                world.n_robots,
                world.fingerprint
            )));
        }
    }
    Ok((world, manifest))
}

/// Boots the swarm of an export directory in its world, refusing blobs that are not one swarm
/// unless `allow_mixed`, and says what the swarm check could and could not check.
fn load_swarm(
    dir: &std::path::Path,
    scenario: Option<Scenario>,
    noise_seed: Option<u64>,
    allow_mixed: bool,
) -> anyhow::Result<firmware_sim::firmware::Swarm> {
    use firmware_sim::firmware::{FirmwareError, Mixing, Swarm};
    let mixing = if allow_mixed {
        Mixing::Allow
    } else {
        Mixing::Refuse
    };
    let (world, manifest) = export_world(dir, scenario)?;
    firmware_sim::firmware::check_robot_count(dir, world.n_robots)
        .with_context(|| format!("cannot start the swarm from {}", dir.display()))
        .map_err(input_error)?;
    let (swarm, check) = Swarm::load_checked(dir, &world, manifest, noise_seed, mixing)
        .map_err(|e| match e {
            FirmwareError::MixedSwarm { .. } => {
                anyhow::anyhow!("{e}\n(pass --allow-mixed-swarm to run them together anyway)")
            }
            other => other.into(),
        })
        .with_context(|| format!("cannot start the swarm from {}", dir.display()))
        .map_err(input_error)?;
    if !check.manifest {
        eprintln!(
            "note: no {} beside the blobs: checked only that their headers agree (run, \
             checkpoint, scenario, algorithm, seed, team size, world), not that they are the \
             exported blobs",
            firmware_sim::manifest::MANIFEST_FILE
        );
    }
    for difference in &check.differences {
        eprintln!("warning: mixed swarm: {difference}");
    }
    Ok(swarm)
}

fn run_swarm(args: &RunArgs) -> anyhow::Result<()> {
    use firmware_sim::firmware::{preset_outcome, summarize, summarize_swarm};
    use firmware_sim::world::{Env, EnvConfig};
    if args.episodes == 0 {
        return Err(input_error(anyhow::anyhow!(
            "--episodes must be at least 1"
        )));
    }
    let noise_seed = args.stochastic.then_some(args.seed);
    let mut swarm = load_swarm(
        &args.blobs,
        args.scenario,
        noise_seed,
        args.allow_mixed_swarm,
    )?;
    let world = *swarm.world();
    eprintln!(
        "world: {} robots, scenario fingerprint {:016x}{}",
        world.n_robots,
        world.fingerprint,
        world
            .preset
            .map_or(String::new(), |p| format!(" ({p} preset)"))
    );
    for robot in swarm.robots() {
        eprintln!(
            "robot {}: booted, self-test passed on {} golden pairs (max abs error {:e})",
            robot.agent(),
            robot.self_test().pairs,
            robot.self_test().max_abs_error
        );
    }
    if let Some(dir) = &args.render {
        if world.preset.is_none() {
            return Err(input_error(anyhow::anyhow!(
                "--render draws the paper scenarios only; this world is a configured swarm"
            )));
        }
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create render directory {}", dir.display()))
            .map_err(input_error)?;
    }
    let mut sw = swarm.new_world().context("building the swarm's world")?;
    let mut trackers = Vec::with_capacity(args.episodes as usize);
    for episode in 0..args.episodes {
        match (&args.render, world.preset) {
            (Some(dir), Some(scenario)) if episode < args.render_episodes => {
                // Pictures are drawn from the 3-robot Env, whose numbers are the swarm world's
                // for a preset bit for bit.
                let mut env = Env::new(EnvConfig {
                    scenario,
                    prey: world.spec.prey.policy,
                });
                let trace = swarm.trace_episode(&mut env, args.seed, episode);
                let path = firmware_sim::render::write_episode_svg(dir, &trace, args.seed, episode)
                    .with_context(|| format!("cannot write a picture into {}", dir.display()))
                    .map_err(input_error)?;
                eprintln!("wrote {}", path.display());
                let o = trace.outcome;
                let mut t = firmware_sim::world::swarm::SwarmTracker {
                    steps: o.steps,
                    ret: o.ret,
                    ..Default::default()
                };
                t.goal = o.covered || o.caught;
                t.violation = o.collision;
                trackers.push(t);
            }
            _ => trackers.push(
                swarm
                    .run_world_episode(&mut sw, args.seed, episode, |_, _| {})
                    .context("running an episode")?,
            ),
        }
    }
    match world.preset {
        Some(scenario) => {
            let outcomes: Vec<_> = trackers
                .iter()
                .map(|t| preset_outcome(scenario, t))
                .collect();
            let summary = summarize(scenario, args.seed, args.stochastic, &outcomes);
            emit_json(&summary, args.out.as_deref())
        }
        None => {
            let summary = summarize_swarm(&world, args.seed, args.stochastic, &trackers);
            emit_json(&summary, args.out.as_deref())
        }
    }
}

fn run_validate(args: &ValidateArgs) -> anyhow::Result<()> {
    use firmware_sim::validate::{validate, TrajectoryFile};
    for (name, v) in [
        ("--tolerance", args.tolerance),
        ("--position-tolerance", args.position_tolerance),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(input_error(anyhow::anyhow!(
                "{name} must be a finite non-negative number, got {v}"
            )));
        }
    }
    let file = TrajectoryFile::read(&args.trajectories).map_err(input_error)?;
    let swarm = load_swarm(&args.blobs, None, None, args.allow_mixed_swarm)?;
    let report =
        validate(&swarm, &file, args.tolerance, args.position_tolerance).map_err(input_error)?;
    emit_json(&report, args.out.as_deref())?;
    for r in &report.robots {
        eprintln!(
            "robot {}: deterministic max abs {:.3e} rmse {:.3e} cos {:.9}; sampled max abs {:.3e} rmse {:.3e} cos {:.9}; {}",
            r.agent,
            r.deterministic.max_abs,
            r.deterministic.rmse,
            r.deterministic.cosine,
            r.sampled.max_abs,
            r.sampled.rmse,
            r.sampled.cosine,
            if r.pass { "pass" } else { "FAIL" }
        );
    }
    eprintln!(
        "closed loop: {} episodes, largest position divergence {:.3e} (tolerance {:e})",
        report.episodes.len(),
        report.max_position_divergence,
        report.position_tolerance
    );
    if !report.unchecked_robots.is_empty() {
        eprintln!(
            "robots without records in the trajectory file (unchecked): {:?}",
            report.unchecked_robots
        );
    }
    if report.pass {
        eprintln!(
            "validation passed (action tolerance {:e})",
            report.action_tolerance
        );
        Ok(())
    } else {
        Err(anyhow::anyhow!(
            "validation failed: a robot is unchecked, or onboard actions or paths differ from \
             the trainer's beyond the tolerances"
        ))
    }
}

fn run_footprint(args: &FootprintArgs) -> anyhow::Result<()> {
    use firmware_sim::firmware::read_blobs;
    use firmware_sim::footprint::{memory, time_actions, FootprintReport, McuFigures};
    if args.actions == 0 || args.runs == 0 {
        return Err(input_error(anyhow::anyhow!(
            "--actions and --runs must be at least 1"
        )));
    }
    let (world, _) = export_world(&args.blobs, args.scenario)?;
    firmware_sim::firmware::check_robot_count(&args.blobs, world.n_robots)
        .with_context(|| format!("cannot measure the swarm in {}", args.blobs.display()))
        .map_err(input_error)?;
    let blobs = read_blobs(&args.blobs, world.n_robots).map_err(input_error)?;
    // Every robot is booted, so a blob of another world is refused here too; robot 0 is
    // measured.
    let swarm =
        firmware_sim::firmware::Swarm::boot_in(&blobs, &world, None).map_err(input_error)?;
    let robot = swarm.robots()[0].clone();
    let mcu = match &args.mcu_log {
        Some(path) => Some(McuFigures::parse(
            &std::fs::read_to_string(path)
                .with_context(|| format!("cannot read MCU log {}", path.display()))
                .map_err(input_error)?,
        )),
        None => None,
    };
    let report = FootprintReport {
        memory: memory(&robot, blobs[0].len()),
        timing: time_actions(&robot, &blobs[0], args.actions, args.runs),
        mcu,
    };
    emit_json(&report, args.out.as_deref())
}

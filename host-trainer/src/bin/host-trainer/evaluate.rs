//! `host-trainer eval`: a checkpoint on deterministic episodes (SPEC §8).

use anyhow::{anyhow, Context, Result};
use host_trainer::run::{self};
use std::path::PathBuf;

use crate::failure::{input, Failure};

pub(crate) fn find_checkpoint(
    run: &std::path::Path,
    which: &str,
) -> Result<(u64, PathBuf), Failure> {
    let dir = run::checkpoint_dir(run);
    let available = host_trainer::run::checkpoint::list_policy_checkpoints(&dir);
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
        dir.join(host_trainer::run::checkpoint::policy_file_name(episode)),
    ))
}

pub(crate) fn load_checkpoint(
    run: &std::path::Path,
    which: &str,
) -> Result<host_trainer::run::checkpoint::PolicyCheckpoint, Failure> {
    let (_, path) = find_checkpoint(run, which)?;
    host_trainer::run::checkpoint::load_policy(&path).map_err(|e| input(e.into()))
}

/// `host-trainer eval`: the paper's fixed set unless `--seed` or `--fresh` says otherwise.
pub(crate) fn eval_command(
    run: &std::path::Path,
    which: &str,
    episodes: Option<u64>,
    seed: Option<u64>,
    fresh: bool,
    out: Option<PathBuf>,
) -> Result<(), Failure> {
    use host_trainer::eval::{
        fresh_eval_seed, FRESH_EVAL_EPISODES, PAPER_EVAL_EPISODES, PAPER_EVAL_SEED,
    };
    if !fresh {
        let (episodes, seed) = (
            episodes.unwrap_or(PAPER_EVAL_EPISODES),
            seed.unwrap_or(PAPER_EVAL_SEED),
        );
        return eval(run, which, episodes, seed, out).map(|_| ());
    }
    let (episode, _) = find_checkpoint(run, which)?;
    let ckpt = load_checkpoint(run, &episode.to_string())?;
    let seed = fresh_eval_seed(ckpt.config.seed, episode);
    let out = out.unwrap_or_else(|| {
        host_trainer::lab::experiments::rundir::fresh_eval_path(run, episode, seed)
    });
    let episodes = episodes.unwrap_or(FRESH_EVAL_EPISODES);
    eval(run, &episode.to_string(), episodes, seed, Some(out)).map(|_| ())
}

pub(crate) fn eval(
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
    let progress = host_trainer::run::progress::Progress::new(episodes, 0, "ep");
    let report = host_trainer::eval::evaluate_with_progress(&ckpt, episodes, seed, |n| {
        progress.set(n, String::new)
    })
    .map_err(|e| input(anyhow!("{}: {e}", run.display())))?;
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
    host_trainer::run::checkpoint::write_atomic(
        &out,
        serde_json::to_string_pretty(&report).unwrap().as_bytes(),
    )
    .with_context(|| format!("writing {}", out.display()))
    .map_err(input)?;
    println!("wrote {}", out.display());
    Ok(report)
}

//! The uniform random policy on a run's evaluation protocol: the baseline that "learning" is
//! measured against. Every robot acts uniformly in [−1, 1]² (the warm-up's behaviour), on the
//! same episodes as `host-trainer eval` (the run's world, its resets from `episode_rng(seed, e)`),
//! with the actions drawn from a generator of their own, so the world's draws are the
//! evaluation's.
//!
//! `cargo run --release -p host-trainer --example random_policy_baseline -- RUN [EPISODES] [SEED]`
//! (defaults: 250 episodes on the paper's fixed set, seed 1000000).

use anyhow::Context;
use firmware_sim::world::episode_rng;
use firmware_sim::world::swarm::SwarmTracker;
use host_trainer::config::TrainConfig;
use host_trainer::trainer::build_world;
use rand_core::{RngCore, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use std::path::PathBuf;

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let usage = "usage: random_policy_baseline RUN [EPISODES] [SEED]";
    let run = PathBuf::from(args.next().context(usage)?);
    let episodes: u64 = match args.next() {
        Some(s) => s.parse().with_context(|| format!("EPISODES {s:?}"))?,
        None => 250,
    };
    let seed: u64 = match args.next() {
        Some(s) => s.parse().with_context(|| format!("SEED {s:?}"))?,
        None => 1_000_000,
    };
    let cfg = TrainConfig::from_file(&run.join("config.toml"))
        .with_context(|| format!("reading {}", run.join("config.toml").display()))?;
    let mut world = build_world(&cfg).context("building the run's world")?;
    let n = world.n_robots();
    // The action stream: fixed, and apart from every stream of the world and the trainer.
    let mut policy = Xoshiro256PlusPlus::seed_from_u64(seed ^ 0x5241_4e44_4f4d);
    let mut actions = vec![[0.0f64; 2]; n];
    let (mut returns, mut successes) = (Vec::new(), 0u64);
    for e in 0..episodes {
        let mut rng = episode_rng(seed, e);
        world.reset(&mut rng);
        let mut tracker = SwarmTracker::default();
        for _ in 0..world.episode_len() {
            for a in actions.iter_mut() {
                for x in a.iter_mut() {
                    // 53 random bits onto [−1, 1).
                    *x = (policy.next_u64() >> 11) as f64 / (1u64 << 52) as f64 - 1.0;
                }
            }
            let info = world
                .step(&actions, &mut rng)
                .context("stepping the world")?;
            tracker.record(&info);
        }
        returns.push(tracker.ret);
        successes += tracker.success() as u64;
    }
    let count = returns.len().max(1) as f64;
    let mean = returns.iter().sum::<f64>() / count;
    let var = returns.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / (count - 1.0).max(1.0);
    println!(
        "uniform random policy, {n} robots: success {:.1}% over {episodes} episodes (seed {seed}), mean return {mean:.2} (episode std {:.2}, standard error {:.2})",
        100.0 * successes as f64 / count,
        var.sqrt(),
        (var / count).sqrt()
    );
    Ok(())
}

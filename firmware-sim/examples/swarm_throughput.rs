//! Throughput of the swarm world on navigation at N = 3, 6 and 12 robots (N landmarks), with the
//! full and the k-nearest (3 robots, 3 landmarks) observation: agent-steps per second of the
//! whole hot path (reset every 25 steps, step with random actions, every robot's observation),
//! the median of several runs. The paper's `Env` at N = 3 is timed in the same process as the
//! baseline, so the cost of the generalisation is read on one machine.
//!
//! `cargo run --release -p firmware-sim --example swarm_throughput -- [STEPS_PER_RUN] [RUNS]`

use std::time::Instant;

use anyhow::Context;
use firmware_sim::bench::median;
use firmware_sim::world::swarm::{ObservationMode, ScenarioSpec, SwarmWorld};
use firmware_sim::world::{episode_rng, Env, EnvConfig, ObsBuf, Scenario, MAX_OBS_DIM, N_AGENTS};
use rand_core::RngCore;

fn action(rng: &mut dyn RngCore) -> [f64; 2] {
    let mut u = || (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0;
    [u(), u()]
}

/// Agent-steps per second of one run of `steps` world steps.
fn time_swarm(spec: ScenarioSpec, steps: usize, seed: u64) -> f64 {
    let mut world = SwarmWorld::new(spec).expect("valid spec");
    let n = world.n_robots();
    let mut obs = vec![0.0; world.joint_obs_dim()];
    let mut actions = vec![[0.0; 2]; n];
    let mut rng = episode_rng(seed, 0);
    let mut act_rng = episode_rng(seed, 1);
    let mut checksum = 0.0;
    let start = Instant::now();
    for t in 0..steps {
        if t % world.episode_len() == 0 {
            world.reset(&mut rng);
        }
        for a in actions.iter_mut() {
            *a = action(&mut act_rng);
        }
        checksum += world
            .step(&actions, &mut rng)
            .expect("N actions")
            .team_reward;
        world.observe_all(&mut obs).expect("joint buffer");
        checksum += obs[0];
    }
    let secs = start.elapsed().as_secs_f64();
    std::hint::black_box(checksum);
    (steps * n) as f64 / secs
}

fn time_env(steps: usize, seed: u64) -> f64 {
    let mut env = Env::new(EnvConfig::new(Scenario::SimpleSpread));
    let mut obs: [ObsBuf; N_AGENTS] = [[0.0; MAX_OBS_DIM]; N_AGENTS];
    let mut rng = episode_rng(seed, 0);
    let mut act_rng = episode_rng(seed, 1);
    let mut checksum = 0.0;
    let start = Instant::now();
    for t in 0..steps {
        if t % 25 == 0 {
            env.reset(&mut rng);
        }
        let actions = [
            action(&mut act_rng),
            action(&mut act_rng),
            action(&mut act_rng),
        ];
        checksum += env.step(&actions, &mut rng).team_reward;
        env.observe_all(&mut obs);
        checksum += obs[0][0];
    }
    let secs = start.elapsed().as_secs_f64();
    std::hint::black_box(checksum);
    (steps * N_AGENTS) as f64 / secs
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let steps: usize = match args.first() {
        Some(s) => s.parse().context("STEPS_PER_RUN must be an integer")?,
        None => 200_000,
    };
    let runs: usize = match args.get(1) {
        Some(s) => s.parse().context("RUNS must be an integer")?,
        None => 5,
    };
    anyhow::ensure!(
        steps > 0 && runs > 0,
        "STEPS_PER_RUN and RUNS must be positive"
    );
    println!("world                         N  obs_dim  agent-steps/s (median of {runs} runs of {steps} steps)");
    let env = median(
        &(0..runs)
            .map(|r| time_env(steps, r as u64))
            .collect::<Vec<_>>(),
    );
    println!("Env simple_spread             3  {:>7}  {env:>12.0}", 18);
    for n in [3, 6, 12] {
        for (name, observation) in [
            ("full", ObservationMode::Full),
            (
                "k_nearest(3,3)",
                ObservationMode::KNearest {
                    robots: 3,
                    landmarks: 3,
                    obstacles: 0,
                },
            ),
        ] {
            let mut spec = ScenarioSpec::simple_spread();
            spec.robots.count = n;
            spec.landmarks.count = n;
            spec.observation = observation;
            let dim = SwarmWorld::new(spec)?.obs_dim();
            let rate = median(
                &(0..runs)
                    .map(|r| time_swarm(spec, steps, r as u64))
                    .collect::<Vec<_>>(),
            );
            println!("SwarmWorld {name:<16} {n:>3}  {dim:>7}  {rate:>12.0}");
        }
    }
    Ok(())
}

//! `host-trainer bench`: milliseconds per env step of MASAC after warm-up, split by phase, with
//! achieved GFLOP/s against the machine's FLOP floor.
//!
//! FLOPs are counted from the layer sizes: a forward pass costs `2·in·out` per row per layer, a
//! backward pass about twice its forward. Per agent and gradient step, with `B` rows, actor
//! forward `Fa` and critic forward `Fc` per row:
//! - critic phase: 3 target-actor forwards + 2 target-critic forwards + 2 critic updates
//!   (forward + backward) = `B(3Fa + 2Fc + 6Fc)`;
//! - actor phase: actor forward + backward, two critic forwards and the input-gradient
//!   backward (no weight gradients, about one forward) of the critic that is each row's
//!   minimum, one per row = `B(3Fa + 3Fc)`;
//! - α phase: one actor forward = `B·Fa`.
//!
//! Each configuration is measured `repeats` times on a fresh trainer (same seed) and the median
//! is reported; the serial (1-thread) run is the baseline measured in the same invocation.

use crate::config::TrainConfig;
use crate::masac::PhaseTimes;
use crate::nn::forward_flops_per_row;
use crate::trainer::{TrainError, Trainer};
use serde::Serialize;
use std::time::Instant;

/// Reference FLOP rate of one core of the reference machine (FMA loop), GFLOP/s.
pub const CORE_PEAK_GFLOPS: f64 = 44.6;

/// One measured configuration.
#[derive(Serialize, Debug, Clone)]
pub struct BenchResult {
    /// Worker threads.
    pub threads: usize,
    /// Gradient steps per env step.
    pub grad_steps: u32,
    /// Median wall ms per env step (everything: env, behaviour actions, learning).
    pub ms_per_env_step: f64,
    /// Median ms per env step in each phase.
    pub ms_sampling: f64,
    /// Critic targets and updates.
    pub ms_critic: f64,
    /// Actor updates.
    pub ms_actor: f64,
    /// α updates.
    pub ms_alpha: f64,
    /// Everything else (env step, behaviour actions, buffer push).
    pub ms_other: f64,
    /// FLOPs per gradient step (all agents).
    pub gflop_per_grad_step: f64,
    /// Achieved GFLOP/s over the learning phases.
    pub achieved_gflops: f64,
    /// The FLOP floor: ms per env step at `threads × 44.6` GFLOP/s (the reference machine's
    /// figure, kept so reports of different machines compare; `measured_peaks` is this one's).
    pub floor_ms_per_env_step: f64,
    /// This machine's FMA peak on the bench's threads, one per vector width it has, measured
    /// right after each repeat (median), with the achieved rate as a fraction of it.
    pub measured_peaks: Vec<MeasuredPeak>,
    /// Every repeat's ms per env step.
    pub repeats_ms: Vec<f64>,
    /// Median process CPU time (user + system, all threads) per env step, ms. On a shared
    /// machine this is what the work costs when it is not waiting for a core.
    pub cpu_ms_per_env_step: f64,
    /// Median CPU time / wall time: the cores the run actually got.
    pub cores_used: f64,
}

/// An FMA peak measured beside the bench ([`crate::kernels::peak`]).
#[derive(Serialize, Debug, Clone)]
pub struct MeasuredPeak {
    /// Vector width, bits (256: AVX2 + FMA, 512: AVX-512).
    pub bits: u32,
    /// Threads the FMA loop ran on: the bench's threads, at most the cores.
    pub threads: usize,
    /// Median over repeats, GFLOP/s over those threads.
    pub peak_gflops: f64,
    /// `achieved_gflops / peak_gflops`.
    pub fraction_achieved: f64,
}

/// User + system CPU time of this process in seconds (Linux `/proc/self/stat`, USER_HZ = 100),
/// including threads that have exited; `None` elsewhere.
pub fn process_cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the parenthesised command name: state is field 3, utime 14, stime 15.
    let rest = &stat[stat.rfind(')')? + 2..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let utime: f64 = fields.get(11)?.parse().ok()?;
    let stime: f64 = fields.get(12)?.parse().ok()?;
    Some((utime + stime) / 100.0)
}

/// FLOPs of one gradient step of all N agents. Per agent and batch row: N target-actor
/// forwards for the critic target, the actor's forward and backward (3 forwards' worth) and the
/// α step's forward, so (N + 4) actor forwards; two target-critic forwards, two critic
/// regressions (3 each) and the actor loss through both critics (3 in all), so 11 critic
/// forwards.
pub fn flops_per_grad_step(t: &Trainer) -> f64 {
    let a = &t.masac.agents[0];
    let fa = forward_flops_per_row(&a.actor);
    let fc = forward_flops_per_row(&a.critics[0]);
    let b = t.cfg.batch_size as f64;
    let n = t.n_agents() as f64;
    n * b * ((n + 4.0) * fa + 11.0 * fc)
}

use firmware_sim::bench::median;

/// Measures `episodes` training episodes after a short warm-up (`warmup_calls` learner calls,
/// enough for one batch), `repeats` times, with `threads` workers.
pub fn bench(
    base: &TrainConfig,
    threads: usize,
    episodes: u64,
    repeats: usize,
) -> Result<BenchResult, TrainError> {
    let cfg = TrainConfig {
        threads,
        // The buffer only needs one batch of rows; the cost of a step does not depend on content.
        warmup_calls: base.batch_size as u64 + 50,
        ..base.clone()
    };
    let warm_episodes = cfg.warmup_calls.div_ceil(25) + 1;
    let mut runs: Vec<(f64, PhaseTimes)> = Vec::new();
    let mut cpu: Vec<f64> = Vec::new();
    let mut flops = 0.0;
    let peak_threads = threads.clamp(1, crate::kernels::parallel::cores());
    let widths = crate::kernels::peak::available_widths();
    let mut peaks: Vec<Vec<f64>> = vec![Vec::new(); widths.len()];
    for _ in 0..repeats {
        let mut t = Trainer::new(cfg.clone())?;
        for _ in 0..warm_episodes {
            t.run_episode()?;
        }
        t.masac.times = PhaseTimes::default();
        let cpu0 = process_cpu_seconds().unwrap_or(f64::NAN);
        let start = Instant::now();
        for _ in 0..episodes {
            t.run_episode()?;
        }
        runs.push((start.elapsed().as_secs_f64(), t.masac.times));
        cpu.push(process_cpu_seconds().unwrap_or(f64::NAN) - cpu0);
        // Right after the repeat, so the peak sees the machine the repeat saw.
        for (bits, rates) in widths.iter().zip(&mut peaks) {
            if let Some(p) = crate::kernels::peak::measure(*bits, peak_threads, 40_000_000) {
                rates.push(p.gflops);
            }
        }
        flops = flops_per_grad_step(&t);
    }
    let steps = (episodes * 25) as f64;
    let per = |f: &dyn Fn(&(f64, PhaseTimes)) -> f64| {
        let v: Vec<f64> = runs.iter().map(|r| f(r) * 1e3 / steps).collect();
        median(&v)
    };
    let cores: Vec<f64> = cpu.iter().zip(&runs).map(|(c, r)| c / r.0).collect();
    let cores_used = median(&cores);
    let cpu_ms_per_env_step = median(&cpu) * 1e3 / steps;
    let mut repeats_ms: Vec<f64> = runs.iter().map(|r| r.0 * 1e3 / steps).collect();
    let ms_total = median(&repeats_ms);
    let ms_sampling = per(&|r| r.1.sampling.as_secs_f64());
    let ms_critic = per(&|r| r.1.critic.as_secs_f64());
    let ms_actor = per(&|r| r.1.actor.as_secs_f64());
    let ms_alpha = per(&|r| r.1.alpha.as_secs_f64());
    let learn_ms = ms_critic + ms_actor + ms_alpha;
    let g = cfg.grad_steps as f64;
    repeats_ms
        .iter_mut()
        .for_each(|x| *x = (*x * 1000.0).round() / 1000.0);
    let achieved_gflops = flops * g / 1e9 / (learn_ms / 1e3);
    let measured_peaks = widths
        .iter()
        .zip(&peaks)
        .filter(|(_, rates)| !rates.is_empty())
        .map(|(&bits, rates)| {
            let peak_gflops = median(rates);
            MeasuredPeak {
                bits,
                threads: peak_threads,
                peak_gflops,
                fraction_achieved: achieved_gflops / peak_gflops,
            }
        })
        .collect();
    Ok(BenchResult {
        threads,
        grad_steps: cfg.grad_steps,
        ms_per_env_step: ms_total,
        ms_sampling,
        ms_critic,
        ms_actor,
        ms_alpha,
        ms_other: ms_total - ms_sampling - learn_ms,
        gflop_per_grad_step: flops / 1e9,
        achieved_gflops,
        floor_ms_per_env_step: flops * g / 1e9 / (threads as f64 * CORE_PEAK_GFLOPS) * 1e3,
        measured_peaks,
        repeats_ms,
        cpu_ms_per_env_step,
        cores_used,
    })
}

//! `host-trainer bench --algo mambpo`: milliseconds per env step of MAMBPO after warm-up, split
//! into gradient steps, rollouts and amortised model training, with achieved GFLOP/s and the
//! FLOP floor, for each combination of the three exact rollout shortcuts.
//!
//! One measured env step is what a learner call does once learning runs: regenerate B_model
//! (`generate_rollouts`) and take G gradient steps drawing 231 rows of every batch from it and 25
//! from B_env. Model training (500 Adam steps on 512 rows every 250 calls) is measured on
//! `model_train_steps_measured` steps and amortised as `ms/step × 500 / 250`.
//!
//! FLOPs (matrix products only, `2·in·out` per row and layer; backward ≈ 2 × forward):
//! - gradient steps: [`crate::lab::bench::flops_per_grad_step`] × G;
//! - rollouts: the model forwards actually evaluated (E per row without shortcut 1, 1 with it;
//!   none for the rows shortcut 3 leaves without the model) plus the 3 actor forwards per
//!   generated row;
//! - model training: `3 · 512 · E · F_model` per Adam step, × 500 / 250 per env step.
//!
//! The floor is total FLOPs at `cores × 44.6` GFLOP/s ([`crate::lab::bench::CORE_PEAK_GFLOPS`]), the
//! figure the issues give. Stricter floors divide by the FMA peak of each vector width this CPU
//! has (256-bit AVX2, 512-bit AVX-512) on the bench's thread count, measured ([`crate::kernels::peak`])
//! right after every repeat: this machine's speed drifts from minute to minute, so each repeat is
//! compared with peaks taken under the same conditions.
//! B_env content does not change the cost, so the trainer is filled by warm-up episodes only.

use crate::buffer::TransitionSource;
use crate::config::TrainConfig;
use crate::lab::bench::{flops_per_grad_step, process_cpu_seconds, CORE_PEAK_GFLOPS};
use crate::mambpo::{KeyedRollout, Mambpo, MambpoSettings};
use crate::rng::{stream_rng, Stream};
use crate::trainer::Trainer;
use rand_core::RngCore;
use serde::Serialize;
use std::time::Instant;

/// One measured shortcut combination.
#[derive(Serialize, Debug, Clone)]
pub struct MambpoBenchResult {
    /// Shortcut 1 on.
    pub chosen_member_only: bool,
    /// Shortcut 2 on.
    pub drawn_rows_only: bool,
    /// Shortcut 3 on.
    pub critic_rows_only: bool,
    /// Median ms per env step, all three parts.
    pub ms_per_env_step: f64,
    /// Median ms per env step in the G gradient steps.
    pub ms_gradient_steps: f64,
    /// Median ms per env step generating rollouts.
    pub ms_rollouts: f64,
    /// Model training, amortised per env step.
    pub ms_model_training: f64,
    /// B_model rows generated per env step (median).
    pub rows_generated: f64,
    /// GFLOP per env step: gradient steps, rollouts, amortised model training.
    pub gflop_gradient_steps: f64,
    /// Rollout GFLOP per env step.
    pub gflop_rollouts: f64,
    /// Amortised model-training GFLOP per env step.
    pub gflop_model_training: f64,
    /// Achieved GFLOP/s over the whole env step.
    pub achieved_gflops: f64,
    /// ms per env step at the FLOP floor (`cores × 44.6` GFLOP/s).
    pub floor_ms_per_env_step: f64,
    /// `ms_per_env_step / floor_ms_per_env_step`.
    pub ratio_to_floor: f64,
    /// Every repeat's ms per env step.
    pub repeats_ms: Vec<f64>,
    /// The floors at the FMA peaks measured right after each repeat, one per vector width this
    /// CPU has (none without AVX2).
    pub measured_floors: Vec<MeasuredFloor>,
    /// Median process CPU ms (user + system, all threads) per env step, same split as the wall
    /// time; on a shared machine `cpu / cores` bounds what an unloaded run would take.
    pub cpu_ms_per_env_step: f64,
    /// Cores actually obtained: CPU time / wall time (median). A caller of
    /// [`crate::kernels::parallel`] yields its core while it waits for the helpers, and a helper
    /// spins while its finished result waits for the caller; both count as CPU time.
    pub cores_used: f64,
}

/// The floor at one measured FMA peak.
#[derive(Serialize, Debug, Clone)]
pub struct MeasuredFloor {
    /// Vector width in bits (256 or 512).
    pub bits: u32,
    /// Threads the peak ran on: the threads the trainer actually uses (`threads`, at most the
    /// machine's cores).
    pub threads: usize,
    /// Median FMA peak, GFLOP/s over those threads, measured right after each repeat.
    pub peak_gflops: f64,
    /// Median over repeats of the repeat's ms per env step over its own floor at that peak.
    pub ratio_to_floor: f64,
}

/// Per-env-step figures of one repeat.
struct Repeat {
    grad_ms: f64,
    rollout_ms: f64,
    train_ms: f64,
    rows: f64,
    rollout_flops: f64,
    train_flops: f64,
    cpu_ms: f64,
    /// `(bits, GFLOP/s)` of the FMA peaks measured right after the repeat.
    peaks: Vec<(u32, f64)>,
}

use firmware_sim::bench::median;

/// Measures `env_steps` env steps, `repeats` times, for each `(chosen_member_only,
/// drawn_rows_only, critic_rows_only)` combination, on a trainer built from `base` (whose `algo`
/// is ignored), and model training on `train_steps` Adam steps per repeat. `cores` sets the
/// floor.
pub fn bench_mambpo(
    base: &TrainConfig,
    combos: &[(bool, bool, bool)],
    env_steps: usize,
    repeats: usize,
    train_steps: u32,
    cores: usize,
) -> Result<Vec<MambpoBenchResult>, String> {
    let cfg = TrainConfig {
        warmup_calls: u64::MAX,
        ..base.clone()
    };
    // Fill B_env past one batch (and past the model's training threshold).
    let mut t = Trainer::new(cfg.clone()).map_err(|e| e.to_string())?;
    while t.buffer.len() <= cfg.batch_size.max(cfg.model_batch_size) {
        t.run_episode().map_err(|e| e.to_string())?;
    }
    let g = cfg.grad_steps;
    let grad_flops = flops_per_grad_step(&t) * g as f64;
    // 0.1–0.2 s of FMAs per width and measurement at this machine's rates, on the threads the
    // trainer really uses.
    let peak_threads = cfg.threads.clamp(1, crate::kernels::parallel::cores());
    let peaks_after_repeat = || -> Vec<(u32, f64)> {
        crate::kernels::peak::available_widths()
            .into_iter()
            .filter_map(|bits| crate::kernels::peak::measure(bits, peak_threads, 40_000_000))
            .map(|r| (r.bits, r.gflops))
            .collect()
    };
    let mut out = Vec::new();
    for &(chosen, drawn, critic_only) in combos {
        let settings = MambpoSettings {
            chosen_member_only: chosen,
            drawn_rows_only: drawn,
            critic_rows_only: critic_only,
            train_steps,
            ..MambpoSettings::from_config(&cfg)
        };
        let mut runs = Vec::new();
        for rep in 0..repeats {
            let mut init = stream_rng(cfg.seed, Stream::Init);
            let mut hook =
                Mambpo::new(settings.clone(), t.obs_dim(), &mut init).map_err(|e| e.to_string())?;
            let mut model_rng = stream_rng(cfg.seed + rep as u64, Stream::Model);
            let mut replay = stream_rng(cfg.seed + rep as u64, Stream::Replay);
            let mut learner = stream_rng(cfg.seed + rep as u64, Stream::Learner);
            let cpu0 = process_cpu_seconds().unwrap_or(f64::NAN);
            let t0 = Instant::now();
            hook.train_model(&t.buffer, &mut model_rng)
                .map_err(|e| e.to_string())?;
            let train_ms_per_step = t0.elapsed().as_secs_f64() * 1e3 / train_steps.max(1) as f64;
            let cpu1 = process_cpu_seconds().unwrap_or(f64::NAN);
            let train_cpu_ms_per_step = (cpu1 - cpu0) * 1e3 / train_steps.max(1) as f64;
            let train_profile = hook.take_profile();
            let (mut ms_roll, mut ms_grad) = (0.0, 0.0);
            for _ in 0..env_steps {
                let key = model_rng.next_u64();
                let t1 = Instant::now();
                hook.generate_rollouts(&t.masac, &t.buffer, &KeyedRollout(key), &replay, g)
                    .map_err(|e| e.to_string())?;
                let t2 = Instant::now();
                for _ in 0..g {
                    t.masac
                        .gradient_step(hook.model_buffer(), &t.buffer, &mut replay, &mut learner)
                        .map_err(|e| e.to_string())?;
                }
                ms_roll += (t2 - t1).as_secs_f64() * 1e3;
                ms_grad += t2.elapsed().as_secs_f64() * 1e3;
            }
            let step_cpu_ms = (process_cpu_seconds().unwrap_or(f64::NAN) - cpu1) * 1e3;
            let profile = hook.take_profile();
            // Amortisation: `model_train_steps` (500) Adam steps every `model_train_every` (250) calls.
            let per_call = cfg.model_train_steps as f64 / cfg.model_train_every as f64;
            runs.push(Repeat {
                grad_ms: ms_grad / env_steps as f64,
                rollout_ms: ms_roll / env_steps as f64,
                train_ms: train_ms_per_step * per_call,
                rows: profile.rows_generated as f64 / env_steps as f64,
                rollout_flops: profile.rollout_flops / env_steps as f64,
                train_flops: train_profile.model_train_flops / train_steps.max(1) as f64 * per_call,
                cpu_ms: step_cpu_ms / env_steps as f64 + train_cpu_ms_per_step * per_call,
                peaks: peaks_after_repeat(),
            });
        }
        let col = |f: fn(&Repeat) -> f64| median(&runs.iter().map(f).collect::<Vec<_>>());
        let (ms_grad, ms_roll, ms_train) = (
            col(|r| r.grad_ms),
            col(|r| r.rollout_ms),
            col(|r| r.train_ms),
        );
        let repeats_ms: Vec<f64> = runs
            .iter()
            .map(|r| r.grad_ms + r.rollout_ms + r.train_ms)
            .collect();
        let total_ms = median(&repeats_ms);
        let (roll_flops, train_flops) = (col(|r| r.rollout_flops), col(|r| r.train_flops));
        let total_flops = grad_flops + roll_flops + train_flops;
        let floor_ms = total_flops / (cores as f64 * CORE_PEAK_GFLOPS * 1e9) * 1e3;
        let measured_floors = crate::kernels::peak::available_widths()
            .into_iter()
            .filter_map(|bits| {
                // (peak, ratio of the repeat to its floor at that peak) per repeat.
                let (peaks, ratios): (Vec<f64>, Vec<f64>) = runs
                    .iter()
                    .filter_map(|r| {
                        let (_, p) = r.peaks.iter().find(|(b, _)| *b == bits)?;
                        let ms = r.grad_ms + r.rollout_ms + r.train_ms;
                        let flops = grad_flops + r.rollout_flops + r.train_flops;
                        Some((*p, ms / (flops / (p * 1e9) * 1e3)))
                    })
                    .unzip();
                (!peaks.is_empty()).then(|| MeasuredFloor {
                    bits,
                    threads: peak_threads,
                    peak_gflops: median(&peaks),
                    ratio_to_floor: median(&ratios),
                })
            })
            .collect();
        out.push(MambpoBenchResult {
            measured_floors,
            chosen_member_only: chosen,
            drawn_rows_only: drawn,
            critic_rows_only: critic_only,
            ms_per_env_step: total_ms,
            ms_gradient_steps: ms_grad,
            ms_rollouts: ms_roll,
            ms_model_training: ms_train,
            rows_generated: col(|r| r.rows),
            gflop_gradient_steps: grad_flops / 1e9,
            gflop_rollouts: roll_flops / 1e9,
            gflop_model_training: train_flops / 1e9,
            achieved_gflops: total_flops / 1e9 / (total_ms / 1e3),
            floor_ms_per_env_step: floor_ms,
            ratio_to_floor: total_ms / floor_ms,
            cpu_ms_per_env_step: col(|r| r.cpu_ms),
            cores_used: median(
                &runs
                    .iter()
                    .map(|r| r.cpu_ms / (r.grad_ms + r.rollout_ms + r.train_ms))
                    .collect::<Vec<_>>(),
            ),
            repeats_ms,
        });
    }
    Ok(out)
}

//! Deterministic evaluation of a policy checkpoint with the success metric of SPEC §8.
//!
//! Episode `e` of an evaluation with seed `S` is reset and stepped with
//! `firmware_sim::world::episode_rng(S, e)` (the same generator the firmware runner uses), every
//! agent acts with `tanh(μ)`, and success is read from the world's benchmark flags:
//! navigation = covered ∧ ¬collision, predator–prey = caught. Navigation failures are broken down
//! into collision-only, not-covered-only and both, as fractions of the failed episodes.
//!
//! Two episode sets (SPEC §8): the paper's fixed set, [`PAPER_EVAL_EPISODES`] episodes of seed
//! [`PAPER_EVAL_SEED`] shared by every run and checkpoint, and fresh sets of
//! [`FRESH_EVAL_EPISODES`] episodes whose seed [`fresh_eval_seed`] differs per run and
//! checkpoint, so that the luck of the one fixed set does not repeat through a whole table.

use crate::masac::ACT_DIM;
use crate::nn::{actor_deterministic, LogStdClamp, Net};
use crate::run::checkpoint::PolicyCheckpoint;
use crate::trainer::{build_world, TrainError};
use firmware_sim::world::episode_rng;
use firmware_sim::world::swarm::{SwarmTracker, SwarmWorld, TaskFamily};
use serde::Serialize;

/// Seed of the paper's fixed evaluation episodes.
pub const PAPER_EVAL_SEED: u64 = 1_000_000;

/// Episodes of the paper's fixed evaluation set.
pub const PAPER_EVAL_EPISODES: u64 = 250;

/// Episodes of a fresh evaluation set.
pub const FRESH_EVAL_EPISODES: u64 = 1000;

/// Domain tag that keeps fresh seeds apart from seeds chosen by hand.
const FRESH_SEED_TAG: u64 = 0xF4E5_4E5E_ED00_0000;

/// The seed of the fresh evaluation episodes of the checkpoint after `checkpoint` episodes of
/// the run seeded `run_seed`: a draw of the world's episode generator, so different runs and
/// checkpoints get unrelated episode sets (and, with overwhelming probability, not the paper's).
pub fn fresh_eval_seed(run_seed: u64, checkpoint: u64) -> u64 {
    use rand_core::RngCore;
    episode_rng(run_seed ^ FRESH_SEED_TAG, checkpoint).next_u64()
}

/// Navigation failure breakdown, fractions of the failed episodes (all 0 when none failed).
#[derive(Serialize, Debug, Clone, PartialEq)]
pub struct NavBreakdown {
    /// Failed episodes.
    pub failed: u64,
    /// Covered but collided.
    pub collision_only: f64,
    /// No collision but never covered.
    pub not_covered_only: f64,
    /// Never covered and collided.
    pub both: f64,
}

/// The result of an evaluation.
#[derive(Serialize, Debug, Clone, PartialEq)]
pub struct EvalReport {
    /// Scenario name.
    pub scenario: String,
    /// Episodes the checkpoint was trained for.
    pub checkpoint_episode: u64,
    /// Evaluation seed passed to `episode_rng`.
    pub seed: u64,
    /// Evaluation episodes.
    pub episodes: u64,
    /// Fraction of successful episodes (navigation success or catch rate).
    pub success_rate: f64,
    /// Mean episode return (sum of 25 team rewards).
    pub mean_return: f64,
    /// Navigation only.
    pub nav_failures: Option<NavBreakdown>,
}

/// Why a navigation episode failed (paper Sec. IV-C), from its success flags.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NavFailure {
    /// Every landmark was covered at some step, but robots collided.
    CollisionOnly,
    /// No collision, but the landmarks were never all covered.
    NotCoveredOnly,
    /// Never covered, and a collision.
    Both,
}

/// The failure of a navigation episode, `None` for a success.
pub fn nav_failure(episode: &SwarmTracker) -> Option<NavFailure> {
    match (episode.goal, episode.violation) {
        (true, false) => None,
        (true, true) => Some(NavFailure::CollisionOnly),
        (false, false) => Some(NavFailure::NotCoveredOnly),
        (false, true) => Some(NavFailure::Both),
    }
}

/// Drives one deterministic episode of `world` with one actor per robot, calling
/// `on_step(t, obs, actions, world)` before each step.
pub fn deterministic_episode(
    actors: &[Net],
    clamp: LogStdClamp,
    world: &mut SwarmWorld,
    seed: u64,
    episode: u64,
    mut on_step: impl FnMut(usize, &[Vec<f32>], &[[f32; ACT_DIM]], &SwarmWorld),
) -> SwarmTracker {
    let (n, d) = (world.n_robots(), world.obs_dim());
    let mut rng = episode_rng(seed, episode);
    world.reset(&mut rng);
    let mut tracker = SwarmTracker::default();
    let mut obs = vec![0.0f64; n * d];
    let mut obs32 = vec![vec![0.0f32; d]; n];
    let mut act = vec![[0.0f32; ACT_DIM]; n];
    let mut actions = vec![[0.0f64; ACT_DIM]; n];
    for t in 0..world.episode_len() {
        world
            .observe_all(&mut obs)
            .expect("the buffer is sized from the world");
        for i in 0..n {
            for (dst, &src) in obs32[i].iter_mut().zip(&obs[i * d..(i + 1) * d]) {
                *dst = src as f32;
            }
            actor_deterministic(&actors[i], clamp, &obs32[i], 1, &mut act[i]);
        }
        on_step(t, &obs32, &act, world);
        for (f, a) in actions.iter_mut().zip(&act) {
            *f = [a[0] as f64, a[1] as f64];
        }
        let info = world
            .step(&actions, &mut rng)
            .expect("one action per robot");
        tracker.record(&info);
    }
    tracker
}

/// Evaluates `ckpt` for `episodes` deterministic episodes seeded `seed`.
pub fn evaluate(
    ckpt: &PolicyCheckpoint,
    episodes: u64,
    seed: u64,
) -> Result<EvalReport, TrainError> {
    evaluate_with_progress(ckpt, episodes, seed, |_| {})
}

/// [`evaluate`], calling `done(n)` after each of the `n` episodes finished so far.
pub fn evaluate_with_progress(
    ckpt: &PolicyCheckpoint,
    episodes: u64,
    seed: u64,
    mut done: impl FnMut(u64),
) -> Result<EvalReport, TrainError> {
    let cfg = &ckpt.config;
    let mut world = build_world(cfg)?;
    if ckpt.actors.len() != world.n_robots() {
        return Err(TrainError::Mismatch(format!(
            "the checkpoint holds {} actors but its world has {} robots",
            ckpt.actors.len(),
            world.n_robots()
        )));
    }
    let clamp = LogStdClamp {
        min: cfg.log_std_min,
        max: cfg.log_std_max,
    };
    let (mut successes, mut ret_sum) = (0u64, 0.0f64);
    let (mut col, mut cov, mut both) = (0u64, 0u64, 0u64);
    for e in 0..episodes {
        let out = deterministic_episode(&ckpt.actors, clamp, &mut world, seed, e, |_, _, _, _| {});
        successes += out.success() as u64;
        ret_sum += out.ret;
        match nav_failure(&out) {
            Some(NavFailure::CollisionOnly) => col += 1,
            Some(NavFailure::NotCoveredOnly) => cov += 1,
            Some(NavFailure::Both) => both += 1,
            None => {}
        }
        done(e + 1);
    }
    let n = episodes.max(1) as f64;
    let nav = (world.spec().task == TaskFamily::Navigation).then(|| {
        let failed = col + cov + both;
        let frac = |c: u64| {
            if failed == 0 {
                0.0
            } else {
                c as f64 / failed as f64
            }
        };
        NavBreakdown {
            failed,
            collision_only: frac(col),
            not_covered_only: frac(cov),
            both: frac(both),
        }
    });
    Ok(EvalReport {
        scenario: cfg.scenario.as_str().into(),
        checkpoint_episode: ckpt.episode,
        seed,
        episodes,
        success_rate: successes as f64 / n,
        mean_return: ret_sum / n,
        nav_failures: nav,
    })
}

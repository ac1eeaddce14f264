//! World-model quality (SPEC §8): the one-step R² measured at each checkpoint and logged in the
//! run's metrics (the report over a whole run is `crate::lab::model_report`).
//!
//! **Measurement.** For one checkpoint: run `n` deterministic evaluation episodes (actions
//! tanh(μ)), take one uniformly random step t ∈ {0..23} of each, give the model the joint
//! `(o_t, a_t)`, pick one member uniformly and *sample* `(ô_{t+1}, r̂_{t+1})` from its Gaussian.
//! Pool the `n` pairs and compute `R² = 1 − Σ(pred−true)² / Σ(true−mean(true))²` for the reward
//! and for every observation dimension; the obs summary is the mean over dimensions whose R² is
//! finite and above −99 (constant dimensions give NaN or a huge negative value).
//!
//! **Logging.** The trainer hook measures at the first learner call of every checkpoint episode
//! (before that call's model training, so the model is the one of the checkpoint) and logs, in
//! that episode's metrics line: `model/r2_reward`, `model/r2_obs_mean`, `model/r2_obs_<d>` per
//! dimension, and the Table 3 inputs `model/reward_true_mean`, `model/reward_true_std`,
//! `model/reward_pred_mean`, `model/reward_pred_std`, `model/r2_samples`. The run's last
//! checkpoint has no next learner call: the run measures it when it finishes and writes the
//! values in a line of their own with `"episode"` = that checkpoint.

use crate::mambpo::model::{ModelError, WorldModel};
use crate::masac::{Masac, ACT_DIM};
use crate::nn::actor_deterministic;
use crate::rng::{index, standard_normal, Rng};
use firmware_sim::world::episode_rng;
use firmware_sim::world::swarm::{ScenarioSpec, SwarmWorld};
use serde::Serialize;
use serde_json::Value;

/// Metrics tag of the reward R².
pub const TAG_R2_REWARD: &str = "model/r2_reward";
/// Metrics tag of the mean observation R².
pub const TAG_R2_OBS_MEAN: &str = "model/r2_obs_mean";
/// Threshold below which a dimension's R² counts as "constant dimension" and is dropped.
pub const R2_DROP_BELOW: f64 = -99.0;

/// `1 − Σ(pred−true)² / Σ(true−mean(true))²`; NaN when `truth` is constant (0/0 or x/0).
pub fn r_squared(pred: &[f64], truth: &[f64]) -> f64 {
    let n = truth.len() as f64;
    let mean = truth.iter().sum::<f64>() / n;
    let ss_res: f64 = pred.iter().zip(truth).map(|(p, t)| (p - t).powi(2)).sum();
    let ss_tot: f64 = truth.iter().map(|t| (t - mean).powi(2)).sum();
    if ss_tot == 0.0 {
        return f64::NAN;
    }
    1.0 - ss_res / ss_tot
}

/// Prefix of the per-dimension observation R² tags, `model/r2_obs_<d>`.
pub const TAG_R2_OBS_DIM_PREFIX: &str = "model/r2_obs_";

/// SPEC §8 drops an observation dimension only if its R² is NaN or ≤ −99 at *every* checkpoint
/// (the constant comm dims of navigation); the logged per-checkpoint mean can only drop what is
/// uninformative at that checkpoint. Given the per-dimension values of every checkpoint of a run
/// (`model/r2_obs_<d>`), this returns each checkpoint's mean over the dimensions informative at
/// some checkpoint (skipping a kept dimension only where its own R² is NaN). Checkpoints without
/// per-dimension values are left out, so callers keep the logged mean for them.
pub fn run_wide_obs_means(per_dim: &[(u64, Vec<f64>)]) -> std::collections::BTreeMap<u64, f64> {
    let informative = |r: f64| r.is_finite() && r > R2_DROP_BELOW;
    let n_dims = per_dim.iter().map(|(_, v)| v.len()).max().unwrap_or(0);
    let kept: Vec<usize> = (0..n_dims)
        .filter(|&d| {
            per_dim
                .iter()
                .any(|(_, v)| v.get(d).is_some_and(|&r| informative(r)))
        })
        .collect();
    per_dim
        .iter()
        .filter(|(_, dims)| !dims.is_empty())
        .map(|(episode, dims)| {
            let values: Vec<f64> = kept
                .iter()
                .filter_map(|&d| dims.get(d).copied())
                .filter(|r| !r.is_nan())
                .collect();
            let mean = if values.is_empty() {
                f64::NAN
            } else {
                values.iter().sum::<f64>() / values.len() as f64
            };
            (*episode, mean)
        })
        .collect()
}

/// The per-dimension observation R² of one metrics line, in dimension order (null → NaN).
pub fn per_dim_obs_r2(line: &Value) -> Vec<f64> {
    let mut dims: Vec<(usize, f64)> = line
        .as_object()
        .into_iter()
        .flatten()
        .filter_map(|(k, x)| {
            let d = k
                .strip_prefix(TAG_R2_OBS_DIM_PREFIX)?
                .parse::<usize>()
                .ok()?;
            Some((d, x.as_f64().unwrap_or(f64::NAN)))
        })
        .collect();
    dims.sort_by_key(|&(d, _)| d);
    dims.into_iter().map(|(_, r)| r).collect()
}

/// Mean of the R² values that are finite and above [`R2_DROP_BELOW`]; NaN if none is.
pub fn mean_informative_r2(per_dim: &[f64]) -> f64 {
    let kept: Vec<f64> = per_dim
        .iter()
        .copied()
        .filter(|r| r.is_finite() && *r > R2_DROP_BELOW)
        .collect();
    if kept.is_empty() {
        f64::NAN
    } else {
        kept.iter().sum::<f64>() / kept.len() as f64
    }
}

/// Pooled one-step predictions of one checkpoint: true and sampled values, row-major.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct OneStepSamples {
    /// Joint observation dimension D_o.
    pub obs_dim: usize,
    /// True `o_{t+1}`, `n × D_o`.
    pub obs_true: Vec<f64>,
    /// Sampled `ô_{t+1}`, `n × D_o`.
    pub obs_pred: Vec<f64>,
    /// True `R_{t+1}`.
    pub reward_true: Vec<f64>,
    /// Sampled `r̂_{t+1}`.
    pub reward_pred: Vec<f64>,
}

/// Mean and sample standard deviation (divisor n − 1; 0 for one value).
pub fn mean_std(xs: &[f64]) -> (f64, f64) {
    let n = xs.len() as f64;
    let mean = xs.iter().sum::<f64>() / n;
    if xs.len() < 2 {
        return (mean, 0.0);
    }
    let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, var.sqrt())
}

/// The model quality of one checkpoint.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModelQualityReport {
    /// Pairs pooled.
    pub samples: usize,
    /// Reward R².
    pub r2_reward: f64,
    /// R² of every observation dimension.
    pub r2_obs: Vec<f64>,
    /// Mean over the informative dimensions.
    pub r2_obs_mean: f64,
    /// Mean and std of the true per-step reward.
    pub reward_true: (f64, f64),
    /// Mean and std of the sampled per-step reward.
    pub reward_pred: (f64, f64),
}

impl OneStepSamples {
    /// R² and reward statistics of the pooled pairs.
    pub fn quality(&self) -> ModelQualityReport {
        let n = self.reward_true.len();
        let d = self.obs_dim;
        let r2_obs: Vec<f64> = (0..d)
            .map(|k| {
                let col = |v: &[f64]| (0..n).map(|i| v[i * d + k]).collect::<Vec<f64>>();
                r_squared(&col(&self.obs_pred), &col(&self.obs_true))
            })
            .collect();
        ModelQualityReport {
            samples: n,
            r2_reward: r_squared(&self.reward_pred, &self.reward_true),
            r2_obs_mean: mean_informative_r2(&r2_obs),
            r2_obs,
            reward_true: mean_std(&self.reward_true),
            reward_pred: mean_std(&self.reward_pred),
        }
    }
}

impl ModelQualityReport {
    /// The metrics tags of this report (see the module docs).
    pub fn metrics(&self) -> Vec<(String, f64)> {
        let mut out = vec![
            (TAG_R2_REWARD.to_string(), self.r2_reward),
            (TAG_R2_OBS_MEAN.to_string(), self.r2_obs_mean),
            ("model/reward_true_mean".to_string(), self.reward_true.0),
            ("model/reward_true_std".to_string(), self.reward_true.1),
            ("model/reward_pred_mean".to_string(), self.reward_pred.0),
            ("model/reward_pred_std".to_string(), self.reward_pred.1),
            ("model/r2_samples".to_string(), self.samples as f64),
        ];
        for (k, r) in self.r2_obs.iter().enumerate() {
            out.push((format!("model/r2_obs_{k}"), *r));
        }
        out
    }
}

/// Runs `episodes` deterministic evaluation episodes (env streams `episode_rng(eval_seed, i)`)
/// and pools one random step of each with the model's sampled one-step prediction (module docs).
/// `rng` chooses the step, the member and the Gaussian noise.
pub fn one_step_samples(
    model: &WorldModel,
    masac: &Masac,
    world: ScenarioSpec,
    episodes: u64,
    eval_seed: u64,
    rng: &mut Rng,
) -> Result<OneStepSamples, ModelError> {
    let world_error = |e: firmware_sim::world::swarm::SwarmError| ModelError::Config(e.to_string());
    let mut env = SwarmWorld::new(world).map_err(world_error)?;
    let (n, od) = (env.n_robots(), env.obs_dim());
    let o_dim = od * n;
    let a_dim = ACT_DIM * n;
    let mut out = OneStepSamples {
        obs_dim: o_dim,
        ..OneStepSamples::default()
    };
    let mut obs = vec![0.0f64; o_dim];
    let mut actions = vec![[0.0f64; ACT_DIM]; n];
    let mut x = vec![0.0f32; o_dim + a_dim];
    for e in 0..episodes {
        let mut env_rng = episode_rng(eval_seed, e);
        env.reset(&mut env_rng);
        // t ∈ {0..23}: the transition (o_t, a_t) → (o_{t+1}, R_{t+1}) the buffer would hold.
        let chosen = index(rng, env.episode_len() - 1);
        for t in 0..=chosen {
            env.observe_all(&mut obs).map_err(world_error)?;
            for i in 0..n {
                let o: Vec<f32> = obs[i * od..(i + 1) * od]
                    .iter()
                    .map(|&v| v as f32)
                    .collect();
                let mut a = [0.0f32; ACT_DIM];
                actor_deterministic(&masac.agents[i].actor, masac.clamp(), &o, 1, &mut a);
                x[i * od..(i + 1) * od].copy_from_slice(&o);
                x[o_dim + i * ACT_DIM..o_dim + (i + 1) * ACT_DIM].copy_from_slice(&a);
                actions[i] = [a[0] as f64, a[1] as f64];
            }
            let info = env.step(&actions, &mut env_rng).map_err(world_error)?;
            if t == chosen {
                env.observe_all(&mut obs).map_err(world_error)?;
                out.obs_true.extend(obs.iter().map(|&v| v as f32 as f64));
                out.reward_true.push(info.team_reward as f32 as f64);
                let member = index(rng, model.members());
                let p = model.predict_member(member, &x, 1)?;
                for k in 0..=o_dim {
                    let s = p.mean[k] + (0.5 * p.log_var[k]).exp() * standard_normal(rng);
                    if k < o_dim {
                        out.obs_pred.push(s as f64);
                    } else {
                        out.reward_pred.push(s as f64);
                    }
                }
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn r_squared_by_hand() {
        // truth mean 2; SS_tot = 1 + 0 + 1 = 2; SS_res = 0.25 + 0 + 0.25 = 0.5 → 0.75.
        let r2 = r_squared(&[1.5, 2.0, 2.5], &[1.0, 2.0, 3.0]);
        assert!((r2 - 0.75).abs() < 1e-12);
        assert_eq!(r_squared(&[1.0, 2.0, 3.0], &[1.0, 2.0, 3.0]), 1.0);
        // Predicting the mean gives 0; a constant truth gives NaN.
        assert!(r_squared(&[2.0, 2.0, 2.0], &[1.0, 2.0, 3.0]).abs() < 1e-12);
        assert!(r_squared(&[0.1, 0.0], &[0.0, 0.0]).is_nan());
    }

    #[test]
    fn constant_dimensions_are_dropped_from_the_mean() {
        assert!((mean_informative_r2(&[0.5, f64::NAN, -1e6, 0.7]) - 0.6).abs() < 1e-12);
        assert!(mean_informative_r2(&[f64::NAN, -500.0]).is_nan());
        // −99 itself is dropped ("≤ −99"), −98 kept.
        assert!((mean_informative_r2(&[-99.0, -98.0]) + 98.0).abs() < 1e-12);
    }

    #[test]
    fn quality_of_hand_built_samples() {
        // Two obs dims: the first predicted exactly, the second constant in truth.
        let s = OneStepSamples {
            obs_dim: 2,
            obs_true: vec![1.0, 5.0, 2.0, 5.0, 3.0, 5.0],
            obs_pred: vec![1.0, 4.0, 2.0, 6.0, 3.0, 5.0],
            reward_true: vec![0.0, 10.0, 20.0],
            reward_pred: vec![0.0, 10.0, 10.0],
        };
        let q = s.quality();
        assert_eq!(q.samples, 3);
        assert_eq!(q.r2_obs[0], 1.0);
        assert!(q.r2_obs[1].is_nan());
        assert_eq!(q.r2_obs_mean, 1.0);
        // reward: mean 10, SS_tot = 200, SS_res = 100 → 0.5.
        assert!((q.r2_reward - 0.5).abs() < 1e-12);
        assert_eq!(q.reward_true, (10.0, 10.0));
        let tags: Vec<String> = q.metrics().into_iter().map(|t| t.0).collect();
        assert!(
            tags.contains(&TAG_R2_REWARD.to_string())
                && tags.contains(&"model/r2_obs_1".to_string())
        );
    }
}

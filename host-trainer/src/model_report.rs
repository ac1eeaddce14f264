//! World-model quality (SPEC §8): one-step R² at each checkpoint, the reward-bias table (Table 3)
//! and the Fig. 5 plot of R² against episodes over the learning curve.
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
//!
//! **Report.** `host-trainer model-report RUN` reads `RUN/metrics.jsonl` and writes
//! `RUN/model_report.svg` (Fig. 5), `RUN/model_report.md` and `RUN/model_report.json`.

use crate::chart::{Chart, Series};
use crate::masac::{Masac, ACT_DIM, N_AGENTS};
use crate::model::{ModelError, WorldModel};
use crate::nets::{actor_deterministic, Compute};
use crate::plot::{trailing_mean, WINDOW};
use crate::rng::{index, standard_normal, Rng};
use firmware_sim::world::{episode_rng, Env, EnvConfig, ObsBuf, EPISODE_LEN, MAX_OBS_DIM};
use serde::Serialize;
use serde_json::Value;
use std::path::{Path, PathBuf};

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
    cx: &Compute,
    env_config: EnvConfig,
    episodes: u64,
    eval_seed: u64,
    rng: &mut Rng,
) -> Result<OneStepSamples, ModelError> {
    let mut env = Env::new(env_config);
    let od = env.obs_dim();
    let o_dim = od * N_AGENTS;
    let a_dim = ACT_DIM * N_AGENTS;
    let mut out = OneStepSamples {
        obs_dim: o_dim,
        ..OneStepSamples::default()
    };
    let mut obs: [ObsBuf; N_AGENTS] = [[0.0; MAX_OBS_DIM]; N_AGENTS];
    let mut x = vec![0.0f32; o_dim + a_dim];
    for e in 0..episodes {
        let mut env_rng = episode_rng(eval_seed, e);
        env.reset(&mut env_rng);
        // t ∈ {0..23}: the transition (o_t, a_t) → (o_{t+1}, R_{t+1}) the buffer would hold.
        let chosen = index(rng, EPISODE_LEN - 1);
        for t in 0..=chosen {
            env.observe_all(&mut obs);
            let mut actions = [[0.0f64; ACT_DIM]; N_AGENTS];
            for i in 0..N_AGENTS {
                let o: Vec<f32> = obs[i][..od].iter().map(|&v| v as f32).collect();
                let mut a = [0.0f32; ACT_DIM];
                actor_deterministic(cx, &masac.agents[i].actor, masac.clamp(), &o, 1, &mut a);
                x[i * od..(i + 1) * od].copy_from_slice(&o);
                x[o_dim + i * ACT_DIM..o_dim + (i + 1) * ACT_DIM].copy_from_slice(&a);
                actions[i] = [a[0] as f64, a[1] as f64];
            }
            let info = env.step(&actions, &mut env_rng);
            if t == chosen {
                env.observe_all(&mut obs);
                for o in obs.iter() {
                    out.obs_true
                        .extend(o[..od].iter().map(|&v| v as f32 as f64));
                }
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

/// Why `model-report` failed.
#[derive(Debug, thiserror::Error)]
pub enum ModelReportError {
    /// The metrics file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// A metrics line is not what the trainer writes.
    #[error("{path} line {line}: {message}")]
    Malformed {
        /// The file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// The run has no model measurements (not a MAMBPO run, or no checkpoint reached).
    #[error("{0}: no model R² measurements in the metrics (is this a MAMBPO run?)")]
    NoMeasurements(PathBuf),
}

/// One checkpoint's row of the report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CheckpointQuality {
    /// Training episodes at the checkpoint.
    pub episode: u64,
    /// Reward R².
    pub r2_reward: f64,
    /// Mean informative obs R².
    pub r2_obs_mean: f64,
    /// The Table 3 row, when the statistics were logged.
    pub bias: Option<BiasRow>,
}

/// Table 3: true and predicted mean per-step reward with ±2 standard errors, relative bias.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BiasRow {
    /// Pairs.
    pub n: u64,
    /// Mean true per-step reward.
    pub true_mean: f64,
    /// 2·std/√n of the true rewards.
    pub true_2se: f64,
    /// Mean sampled per-step reward.
    pub pred_mean: f64,
    /// 2·std/√n of the sampled rewards.
    pub pred_2se: f64,
    /// (pred − true) / true.
    pub relative_bias: f64,
}

impl BiasRow {
    /// The row from means, standard deviations and the sample count.
    pub fn new(n: u64, true_ms: (f64, f64), pred_ms: (f64, f64)) -> Self {
        let se = |s: f64| 2.0 * s / (n as f64).sqrt();
        Self {
            n,
            true_mean: true_ms.0,
            true_2se: se(true_ms.1),
            pred_mean: pred_ms.0,
            pred_2se: se(pred_ms.1),
            relative_bias: (pred_ms.0 - true_ms.0) / true_ms.0,
        }
    }
}

/// What `model-report` computed from a run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModelReport {
    /// The run directory.
    pub run: String,
    /// Training-episode returns (for the learning curve).
    #[serde(skip)]
    pub returns: Vec<f64>,
    /// Per checkpoint.
    pub checkpoints: Vec<CheckpointQuality>,
}

/// Reads `metrics.jsonl` of a run into a [`ModelReport`].
pub fn read_model_report(run: &Path) -> Result<ModelReport, ModelReportError> {
    let path = run.join("metrics.jsonl");
    let text = std::fs::read_to_string(&path).map_err(|source| ModelReportError::Io {
        path: path.clone(),
        source,
    })?;
    let mut returns = std::collections::BTreeMap::new();
    let mut checkpoints = Vec::new();
    // Per checkpoint episode, the per-dimension observation R² (`model/r2_obs_<d>`).
    let mut per_dim: Vec<(u64, Vec<f64>)> = Vec::new();
    let lines: Vec<&str> = text.lines().collect();
    for (i, line) in lines.iter().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let malformed = |message: String| ModelReportError::Malformed {
            path: path.clone(),
            line: i + 1,
            message,
        };
        let v: Value = match serde_json::from_str(line) {
            Ok(v) => v,
            // A killed run can leave a torn last line.
            Err(_) if i + 1 == lines.len() && !text.ends_with('\n') => break,
            Err(e) => return Err(malformed(format!("not JSON: {e}"))),
        };
        let episode = v
            .get("episode")
            .and_then(Value::as_u64)
            .ok_or_else(|| malformed("no integer \"episode\"".into()))?;
        let num = |tag: &str| v.get(tag).and_then(Value::as_f64);
        if let Some(r) = num("charts/episodic_return") {
            returns.insert(episode, r);
        }
        // A measurement is marked by its sample count; an R² that is NaN (constant truth, e.g. a
        // tag checkpoint where no step caught the prey) is written as null and read back as NaN.
        let measured = num("model/r2_samples").is_some()
            || (num(TAG_R2_REWARD).is_some() && num(TAG_R2_OBS_MEAN).is_some());
        if measured {
            let r2_reward = num(TAG_R2_REWARD).unwrap_or(f64::NAN);
            let r2_obs_mean = num(TAG_R2_OBS_MEAN).unwrap_or(f64::NAN);
            let bias = match (
                num("model/r2_samples"),
                num("model/reward_true_mean"),
                num("model/reward_true_std"),
                num("model/reward_pred_mean"),
                num("model/reward_pred_std"),
            ) {
                (Some(n), Some(tm), Some(ts), Some(pm), Some(ps)) if n >= 1.0 => {
                    Some(BiasRow::new(n as u64, (tm, ts), (pm, ps)))
                }
                _ => None,
            };
            per_dim.retain(|(e, _)| *e != episode);
            per_dim.push((episode, per_dim_obs_r2(&v)));
            checkpoints.retain(|c: &CheckpointQuality| c.episode != episode);
            checkpoints.push(CheckpointQuality {
                episode,
                r2_reward,
                r2_obs_mean,
                bias,
            });
        }
    }
    if checkpoints.is_empty() {
        return Err(ModelReportError::NoMeasurements(run.to_owned()));
    }
    checkpoints.sort_by_key(|c| c.episode);
    let run_wide = run_wide_obs_means(&per_dim);
    for c in &mut checkpoints {
        if let Some(&m) = run_wide.get(&c.episode) {
            c.r2_obs_mean = m;
        }
    }
    // The curve is the unbroken run of episodes from 0.
    let returns = returns
        .iter()
        .enumerate()
        .take_while(|(i, (&e, _))| e == *i as u64)
        .map(|(_, (_, &r))| r)
        .collect();
    Ok(ModelReport {
        run: run.display().to_string(),
        returns,
        checkpoints,
    })
}

impl ModelReport {
    /// Fig. 5: the smoothed learning curve (left axis) with reward and mean-obs R² (right axis).
    pub fn figure(&self) -> Chart {
        let smooth = trailing_mean(&self.returns, WINDOW);
        let pts = |f: fn(&CheckpointQuality) -> f64| -> Vec<(f64, f64)> {
            self.checkpoints
                .iter()
                .filter(|c| f(c).is_finite())
                .map(|c| (c.episode as f64, f(c)))
                .collect()
        };
        Chart {
            title: "World-model one-step R² over the learning curve (Fig. 5)".into(),
            x_label: "training episodes".into(),
            y_label: format!("training return (trailing mean of {WINDOW})"),
            y2_label: Some("R²".into()),
            y2_range: Some((0.0, 1.0)),
            series: vec![
                Series {
                    label: "return".into(),
                    color: "#1f77b4",
                    points: smooth
                        .iter()
                        .enumerate()
                        .map(|(i, &y)| (i as f64, y))
                        .collect(),
                    band: None,
                    right_axis: false,
                    dashed: false,
                },
                Series {
                    label: "R² reward".into(),
                    color: "#d62728",
                    points: pts(|c| c.r2_reward),
                    band: None,
                    right_axis: true,
                    dashed: true,
                },
                Series {
                    label: "R² observation (mean)".into(),
                    color: "#2ca02c",
                    points: pts(|c| c.r2_obs_mean),
                    band: None,
                    right_axis: true,
                    dashed: true,
                },
            ],
            notes: vec![format!("run: {}", self.run)],
        }
    }

    /// The R² table per checkpoint and Table 3 (bias) at the last checkpoint, as Markdown.
    pub fn markdown(&self) -> String {
        let mut s = format!("# World-model report: {}\n\n", self.run);
        s.push_str("| episodes | R² reward | R² obs (mean) |\n|---:|---:|---:|\n");
        for c in &self.checkpoints {
            s.push_str(&format!(
                "| {} | {} | {} |\n",
                c.episode,
                fmt_r2(c.r2_reward),
                fmt_r2(c.r2_obs_mean)
            ));
        }
        if let Some((c, b)) = self
            .checkpoints
            .iter()
            .rev()
            .find_map(|c| c.bias.as_ref().map(|b| (c, b)))
        {
            s.push_str(&format!(
                "\n## Reward bias at episode {} (Table 3; per-step team reward, ±2 SE, n = {})\n\n",
                c.episode, b.n
            ));
            s.push_str("| mean true R | mean predicted R̂ | relative bias |\n|---:|---:|---:|\n");
            s.push_str(&format!(
                "| {:.4} ± {:.4} | {:.4} ± {:.4} | {} |\n",
                b.true_mean,
                b.true_2se,
                b.pred_mean,
                b.pred_2se,
                if b.relative_bias.is_finite() {
                    format!("{:+.2} %", 100.0 * b.relative_bias)
                } else {
                    "n/a (true mean 0)".to_string()
                }
            ));
        }
        s
    }
}

/// An R² for the table; NaN (constant truth) as "n/a".
fn fmt_r2(r: f64) -> String {
    if r.is_nan() {
        "n/a (constant truth)".into()
    } else {
        format!("{r:.4}")
    }
}

/// Writes `model_report.svg`, `.md` and `.json` into the run directory (atomically); returns
/// their paths.
pub fn write_model_report(run: &Path) -> Result<Vec<PathBuf>, ModelReportError> {
    let report = read_model_report(run)?;
    let json = serde_json::to_string_pretty(&report).expect("plain numbers and strings serialise");
    let files = [
        ("model_report.svg", report.figure().to_svg()),
        ("model_report.md", report.markdown()),
        ("model_report.json", json),
    ];
    let mut out = Vec::new();
    for (name, text) in files {
        let path = run.join(name);
        crate::checkpoint::write_atomic(&path, text.as_bytes()).map_err(|source| {
            ModelReportError::Io {
                path: path.clone(),
                source,
            }
        })?;
        out.push(path);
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

    #[test]
    fn bias_row_by_hand() {
        // n = 100: 2·SE = 2·std/10.
        let b = BiasRow::new(100, (5.0, 10.0), (5.5, 20.0));
        assert!((b.true_2se - 2.0).abs() < 1e-12);
        assert!((b.pred_2se - 4.0).abs() < 1e-12);
        assert!((b.relative_bias - 0.1).abs() < 1e-12);
    }

    #[test]
    fn dimensions_are_dropped_only_if_uninformative_at_every_checkpoint() {
        // Dim 0 is informative at both checkpoints, dim 1 only at the second (R² −150 at the
        // first), dim 2 is constant (null) at both: SPEC §8 keeps dims 0 and 1 everywhere.
        let dir = std::env::temp_dir().join(format!("model_report_drop_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let lines = [
            r#"{"episode":0,"model/r2_reward":0.5,"model/r2_obs_mean":0.8,"model/r2_samples":4,"model/r2_obs_0":0.8,"model/r2_obs_1":-150.0,"model/r2_obs_2":null}"#,
            r#"{"episode":250,"model/r2_reward":0.6,"model/r2_obs_mean":0.7,"model/r2_samples":4,"model/r2_obs_0":0.9,"model/r2_obs_1":0.5,"model/r2_obs_2":null}"#,
        ];
        std::fs::write(dir.join("metrics.jsonl"), lines.join("\n") + "\n").unwrap();
        let r = read_model_report(&dir).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        // (0.8 + (−150)) / 2 and (0.9 + 0.5) / 2, by hand.
        assert!((r.checkpoints[0].r2_obs_mean - (-74.6)).abs() < 1e-12);
        assert!((r.checkpoints[1].r2_obs_mean - 0.7).abs() < 1e-12);
    }

    #[test]
    fn report_from_a_metrics_file() {
        let dir = std::env::temp_dir().join(format!("model_report_test_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let lines = [
            r#"{"episode":0,"charts/episodic_return":1.0,"model/r2_reward":0.1,"model/r2_obs_mean":0.2}"#,
            r#"{"episode":1,"charts/episodic_return":3.0}"#,
            r#"{"episode":2,"charts/episodic_return":5.0,"model/r2_reward":0.5,"model/r2_obs_mean":0.8,"model/r2_samples":4,"model/reward_true_mean":2.0,"model/reward_true_std":1.0,"model/reward_pred_mean":3.0,"model/reward_pred_std":2.0}"#,
        ];
        let nan_line =
            r#"{"episode":3,"model/r2_reward":null,"model/r2_obs_mean":0.4,"model/r2_samples":4}"#;
        std::fs::write(
            dir.join("metrics.jsonl"),
            lines.join("\n") + "\n" + nan_line + "\n",
        )
        .unwrap();
        let r = read_model_report(&dir).unwrap();
        assert_eq!(r.returns, vec![1.0, 3.0, 5.0]);
        assert_eq!(r.checkpoints.len(), 3);
        assert!(r.checkpoints[2].r2_reward.is_nan() && r.checkpoints[2].r2_obs_mean == 0.4);
        assert_eq!(r.checkpoints[0].bias, None);
        let b = r.checkpoints[1].bias.clone().unwrap();
        assert_eq!(
            (b.n, b.true_2se, b.pred_2se, b.relative_bias),
            (4, 1.0, 2.0, 0.5)
        );
        let md = r.markdown();
        assert!(
            md.contains("| 2 | 0.5000 | 0.8000 |") && md.contains("+50.00 %"),
            "{md}"
        );
        let written = write_model_report(&dir).unwrap();
        assert_eq!(written.len(), 3);
        assert!(std::fs::read_to_string(&written[0])
            .unwrap()
            .starts_with("<svg"));
        // A corrupt line in the middle is an error naming the line.
        std::fs::write(
            dir.join("metrics.jsonl"),
            "{\"episode\":0}\nnot json\n{\"episode\":1}\n",
        )
        .unwrap();
        let e = read_model_report(&dir).unwrap_err().to_string();
        assert!(e.contains("line 2"), "{e}");
        // No measurements: a clear error.
        std::fs::write(dir.join("metrics.jsonl"), "{\"episode\":0}\n").unwrap();
        assert!(matches!(
            read_model_report(&dir),
            Err(ModelReportError::NoMeasurements(_))
        ));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

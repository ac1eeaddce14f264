//! The world model's quality over a run (SPEC §8): the reward-bias table (Table 3) and the
//! Fig. 5 plot of R² against episodes over the learning curve, from the values that
//! [`crate::mambpo::quality`] logged at each checkpoint.
//!
//! **Report.** `host-trainer model-report RUN` reads `RUN/metrics.jsonl` and writes
//! `RUN/model_report.svg` (Fig. 5), `RUN/model_report.md` and `RUN/model_report.json`.

use crate::chart::{Chart, Series};
use crate::mambpo::quality::{per_dim_obs_r2, run_wide_obs_means, TAG_R2_OBS_MEAN, TAG_R2_REWARD};
use crate::run::plot::{trailing_mean, WINDOW};
use serde::Serialize;
use serde_json::Value;
use std::path::{Path, PathBuf};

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
        crate::run::checkpoint::write_atomic(&path, text.as_bytes()).map_err(|source| {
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
        let figure = std::fs::read_to_string(&written[0]).unwrap();
        assert_eq!(
            firmware_sim::svg::element_names(&figure).unwrap()[0],
            "svg",
            "{figure}"
        );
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

//! Per-episode metrics as JSON lines with namespaced tags (CleanRL/TensorBoard style).
//!
//! One object per training episode: `episode`, `env_steps`, `grad_steps`, and tags
//! `charts/episodic_return`, `charts/success`, `charts/alpha_i`, `charts/entropy_i`,
//! `losses/qf1_loss_i`, `losses/qf2_loss_i`, `losses/actor_loss_i`, `losses/alpha_loss_i`,
//! `losses/q_target_i` (mean critic target y) (episode means over its gradient steps; `null` before learning starts),
//! `charts/steps_per_sec` (env steps per second over the episode) and `charts/wall_time`
//! (seconds since the run started, summed over resumed sessions), plus any model-hook tags.

use crate::trainer::EpisodeReport;
use serde_json::{Map, Value};
use std::io::{BufRead, Write};
use std::path::Path;

/// The JSON object of one episode.
pub fn episode_line(report: &EpisodeReport, steps_per_sec: f64, wall_time: f64) -> Value {
    let mut m = Map::new();
    m.insert("episode".into(), report.episode.into());
    // Every learner call is one env step (the 25th step of an episode's call is never stored,
    // but it is taken).
    m.insert("env_steps".into(), report.k.into());
    m.insert("grad_steps".into(), report.grad_steps.into());
    m.insert("charts/episodic_return".into(), report.ret.into());
    m.insert("charts/success".into(), report.outcome.success().into());
    for (i, st) in report.stats.iter().enumerate() {
        m.insert(format!("charts/alpha_{i}"), (report.alpha[i] as f64).into());
        let mean = |sum: f64| -> Value {
            if st.count == 0 {
                Value::Null
            } else {
                (sum / st.count as f64).into()
            }
        };
        m.insert(format!("charts/entropy_{i}"), mean(st.entropy));
        m.insert(format!("losses/qf1_loss_{i}"), mean(st.qf1_loss));
        m.insert(format!("losses/qf2_loss_{i}"), mean(st.qf2_loss));
        m.insert(format!("losses/actor_loss_{i}"), mean(st.actor_loss));
        m.insert(format!("losses/alpha_loss_{i}"), mean(st.alpha_loss));
        m.insert(format!("losses/q_target_{i}"), mean(st.q1_mean));
    }
    for (tag, v) in &report.model_metrics {
        m.insert(tag.clone(), (*v).into());
    }
    m.insert("charts/steps_per_sec".into(), steps_per_sec.into());
    m.insert("charts/wall_time".into(), wall_time.into());
    Value::Object(m)
}

/// Appends lines to `metrics.jsonl`, flushing each so a killed run loses at most one line.
pub struct MetricsWriter {
    file: std::fs::File,
}

impl MetricsWriter {
    /// Opens `path` for appending after dropping every line with `episode >= keep_below` (a
    /// resumed run rewrites the episodes after its checkpoint). The rewrite is atomic.
    pub fn open(path: &Path, keep_below: u64) -> std::io::Result<Self> {
        if path.exists() {
            let kept: Vec<String> = std::io::BufReader::new(std::fs::File::open(path)?)
                .lines()
                .map_while(Result::ok)
                .filter(|l| {
                    serde_json::from_str::<Value>(l)
                        .ok()
                        .and_then(|v| v.get("episode").and_then(Value::as_u64))
                        .is_some_and(|e| e < keep_below)
                })
                .collect();
            let mut text = kept.join("\n");
            if !text.is_empty() {
                text.push('\n');
            }
            crate::run::checkpoint::write_atomic(path, text.as_bytes())?;
        }
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)?;
        Ok(Self { file })
    }

    /// Writes one line.
    pub fn write(&mut self, line: &Value) -> std::io::Result<()> {
        writeln!(self.file, "{line}")?;
        self.file.flush()
    }
}

/// The episodic returns in `metrics.jsonl`, in episode order.
pub fn read_returns(path: &Path) -> std::io::Result<Vec<f64>> {
    let mut rows: Vec<(u64, f64)> = std::io::BufReader::new(std::fs::File::open(path)?)
        .lines()
        .map_while(Result::ok)
        .filter_map(|l| {
            let v: Value = serde_json::from_str(&l).ok()?;
            Some((
                v.get("episode")?.as_u64()?,
                v.get("charts/episodic_return")?.as_f64()?,
            ))
        })
        .collect();
    rows.sort_by_key(|r| r.0);
    Ok(rows.into_iter().map(|r| r.1).collect())
}

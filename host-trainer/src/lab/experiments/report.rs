//! From runs to the paper's outputs: Fig. 3 (learning curves), the sample-efficiency ratio,
//! Table 1 (success rates with the navigation failure breakdown), Fig. 5 (model R²) and Table 3
//! (model reward bias), plus a Markdown summary that puts each number next to the paper's.
//!
//! [`build`] does all the arithmetic on [`RunData`] and keeps every caveat (shorter runs, missing
//! checkpoints, a single seed) as an explicit note; [`write()`] renders the SVG figures, the
//! summary and a JSON dump. Nothing is padded or extrapolated: curves are averaged over the
//! episodes every run of a group has, and a checkpoint that a run lacks is listed as missing.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde_json::json;
use thiserror::Error;

use crate::config::{Algo, ScenarioName};
use crate::run::checkpoint::write_atomic;

use super::aggregate::{
    self, bootstrap_curve_band, mean, mean_with_sem, pool_samples, sample_efficiency,
    sample_efficiency_ci, standard_error, success_cell, trailing_moving_average, AggregateError,
    CountsError, EfficiencyInterval, EvalCounts, RatioInterval, SampleEfficiency, SampleSummary,
    SeedBand, SuccessCell, BOOTSTRAP_SEED, CURVE_BOOTSTRAP_RESAMPLES, PAPER_FINAL_EPISODES,
    PAPER_WINDOW,
};
use super::paper;
use super::rundata::{scenario_stem, scenario_title, GroupKey, RunData};
use crate::chart::{Chart, Series};

/// Why a report could not be produced.
#[derive(Debug, Error)]
pub enum ReportError {
    /// No runs were given.
    #[error("no runs to report on")]
    NoRuns,
    /// A run has no training returns at all.
    #[error("run {0} has no logged episode returns")]
    NoReturns(String),
    /// Two runs of one group have the same seed (the same run given twice?).
    #[error("runs {0} and {1} are the same group and seed")]
    DuplicateSeed(String, String),
    /// The aggregation failed (non-finite data).
    #[error("group {group}: {source}")]
    Aggregate {
        /// Group label.
        group: String,
        /// The arithmetic error.
        source: AggregateError,
    },
    /// Evaluation counts are inconsistent.
    #[error("group {group}, checkpoint {episodes}: {source}")]
    Counts {
        /// Group label.
        group: String,
        /// Checkpoint.
        episodes: u64,
        /// The counting error.
        source: CountsError,
    },
    /// An output file could not be written.
    #[error("cannot write {path}: {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}

/// One run as listed in the report.
#[derive(Debug, Clone, PartialEq)]
pub struct RunEntry {
    /// Run name.
    pub name: String,
    /// Seed.
    pub seed: u64,
    /// Episodes with a logged return.
    pub episodes_logged: usize,
    /// Episodes the run was configured for.
    pub episodes_planned: u64,
}

/// The learning curves of one group (runs that differ only in the seed).
#[derive(Debug, Clone, PartialEq)]
pub struct GroupCurves {
    /// The group.
    pub key: GroupKey,
    /// Its runs, by seed.
    pub runs: Vec<RunEntry>,
    /// Mean ± SEM over runs of the 201-episode trailing moving average.
    pub smoothed: SeedBand,
    /// Fig. 3's band: the 95 % percentile-bootstrap interval of that mean at every episode of
    /// it, resampling whole runs; `None` with one run.
    pub band95: Option<Vec<(f64, f64)>>,
    /// Each run's smoothed curve, by seed (what the bootstraps resample).
    pub per_run: Vec<Vec<f64>>,
}

/// The sample-efficiency comparison of one scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct EfficiencyRow {
    /// Scenario.
    pub scenario: ScenarioName,
    /// The candidate group (MAMBPO) compared against MASAC G=1.
    pub candidate: GroupKey,
    /// The result.
    pub result: SampleEfficiency,
    /// 95 % bootstrap intervals of its ratios over both groups' runs; `None` when neither group
    /// has two runs.
    pub ci95: Option<EfficiencyInterval>,
}

/// One Table 1 cell with its provenance.
#[derive(Debug, Clone, PartialEq)]
pub struct Table1Entry {
    /// Group.
    pub key: GroupKey,
    /// Checkpoint, in training episodes.
    pub episodes: u64,
    /// The combined cell over the runs that have this evaluation, if any do.
    pub cell: Option<SuccessCell>,
    /// The runs in the cell, in the order of its `per_run` rates.
    pub run_names: Vec<String>,
    /// Runs of the group without an evaluation at this checkpoint, with the reason.
    pub missing: Vec<String>,
    /// The same checkpoint on fresh episodes (a seed per run and checkpoint), over the runs
    /// that have such an evaluation.
    pub fresh: Option<SuccessCell>,
    /// The runs in `fresh`, in the order of its `per_run` rates.
    pub fresh_run_names: Vec<String>,
}

/// Mean model quality over the runs of a group at one checkpoint (Fig. 5).
#[derive(Debug, Clone, PartialEq)]
pub struct ModelPoint {
    /// Checkpoint, in training episodes.
    pub episodes: u64,
    /// Runs averaged (those that have this checkpoint's metrics).
    pub runs: usize,
    /// Mean reward R².
    pub r2_reward: f64,
    /// SEM of the reward R² over runs.
    pub r2_reward_sem: Option<f64>,
    /// Mean of the per-run mean-observation R².
    pub r2_obs_mean: f64,
    /// SEM of the mean-observation R² over runs.
    pub r2_obs_mean_sem: Option<f64>,
}

/// Table 3 for one group.
#[derive(Debug, Clone, PartialEq)]
pub struct BiasEntry {
    /// Group.
    pub key: GroupKey,
    /// Checkpoint used (5000, or the latest that every run with bias data shares).
    pub episodes: u64,
    /// Runs pooled.
    pub runs: usize,
    /// Pooled true per-step rewards.
    pub real: SampleSummary,
    /// Pooled sampled rewards.
    pub predicted: SampleSummary,
}

impl BiasEntry {
    /// (predicted − real) / real, in percent.
    pub fn bias_percent(&self) -> f64 {
        (self.predicted.mean - self.real.mean) / self.real.mean * 100.0
    }
}

/// Everything the report found.
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    /// Learning curves by group, sorted by scenario, algorithm, G.
    pub groups: Vec<GroupCurves>,
    /// Sample-efficiency rows.
    pub efficiency: Vec<EfficiencyRow>,
    /// Table 1.
    pub table1: Vec<Table1Entry>,
    /// Fig. 5 data, by MAMBPO group.
    pub model_curves: Vec<(GroupKey, Vec<ModelPoint>)>,
    /// Table 3.
    pub bias: Vec<BiasEntry>,
    /// Caveats found while building (shorter runs, gaps, missing groups).
    pub notes: Vec<String>,
}

impl Report {
    /// Scenarios present, in order.
    pub fn scenarios(&self) -> Vec<ScenarioName> {
        let mut s: Vec<ScenarioName> = self.groups.iter().map(|g| g.key.scenario).collect();
        s.dedup();
        s
    }

    fn group(&self, key: &GroupKey) -> Option<&GroupCurves> {
        self.groups.iter().find(|g| &g.key == key)
    }
}

/// Computes every figure and table from the runs.
pub fn build(runs: Vec<RunData>) -> Result<Report, ReportError> {
    if runs.is_empty() {
        return Err(ReportError::NoRuns);
    }
    let mut by_group: BTreeMap<GroupKey, Vec<RunData>> = BTreeMap::new();
    for r in runs {
        if r.returns.is_empty() {
            return Err(ReportError::NoReturns(r.name));
        }
        by_group.entry(r.key()).or_default().push(r);
    }
    let mut notes = Vec::new();
    let mut groups = Vec::new();
    let mut table1 = Vec::new();
    let mut model_curves = Vec::new();
    let mut bias = Vec::new();
    for (key, runs) in &mut by_group {
        runs.sort_by_key(|r| r.seed);
        for w in runs.windows(2) {
            if w[0].seed == w[1].seed {
                return Err(ReportError::DuplicateSeed(
                    w[0].name.clone(),
                    w[1].name.clone(),
                ));
            }
        }
        let label = format!("{} {}", scenario_stem(key.scenario), key.label());
        for r in runs.iter() {
            if (r.returns.len() as u64) < r.episodes_planned {
                notes.push(format!(
                    "{} ({label}): {} of {} planned episodes logged (unfinished run)",
                    r.name,
                    r.returns.len(),
                    r.episodes_planned
                ));
            }
            if let Some(gap) = r.returns_gap_at {
                notes.push(format!(
                    "{}: episode {gap} is missing from the metrics; its curve stops there",
                    r.name
                ));
            }
        }
        let smoothed: Vec<Vec<f64>> = runs
            .iter()
            .map(|r| trailing_moving_average(&r.returns, PAPER_WINDOW))
            .collect::<Result<_, _>>()
            .map_err(|source| ReportError::Aggregate {
                group: label.clone(),
                source,
            })?;
        let band = mean_with_sem(&smoothed).map_err(|source| ReportError::Aggregate {
            group: label.clone(),
            source,
        })?;
        if band.truncated() {
            notes.push(format!(
                "{label}: runs have different lengths {:?}; the mean curve covers the {} episodes all of them have",
                band.run_lengths,
                band.common_length()
            ));
        }
        if band.runs < 2 {
            notes.push(format!(
                "{label}: {} run, so there is no band over runs",
                band.runs
            ));
        }
        let band95 =
            bootstrap_curve_band(&smoothed, 0.95, CURVE_BOOTSTRAP_RESAMPLES, BOOTSTRAP_SEED);
        groups.push(GroupCurves {
            key: key.clone(),
            runs: runs
                .iter()
                .map(|r| RunEntry {
                    name: r.name.clone(),
                    seed: r.seed,
                    episodes_logged: r.returns.len(),
                    episodes_planned: r.episodes_planned,
                })
                .collect(),
            smoothed: band,
            band95,
            per_run: smoothed,
        });
        // Table 1's checkpoints, plus any other checkpoint some run was evaluated at.
        let mut checkpoints: Vec<u64> = paper::TABLE1_EPISODES
            .iter()
            .map(|&e| u64::from(e))
            .collect();
        checkpoints.extend(runs.iter().flat_map(|r| r.evals.keys().copied()));
        checkpoints.extend(runs.iter().flat_map(|r| r.fresh_evals.keys().copied()));
        checkpoints.sort_unstable();
        checkpoints.dedup();
        for episodes in checkpoints {
            table1.push(table1_entry(key.clone(), runs, episodes)?);
        }
        if key.algo == Algo::Mambpo {
            model_curves.push((key.clone(), model_points(runs)));
            if let Some(b) = bias_entry(key.clone(), runs, &mut notes) {
                bias.push(b);
            }
        }
    }
    let efficiency = efficiency_rows(&groups, &mut notes)?;
    Ok(Report {
        groups,
        efficiency,
        table1,
        model_curves,
        bias,
        notes,
    })
}

fn efficiency_rows(
    groups: &[GroupCurves],
    notes: &mut Vec<String>,
) -> Result<Vec<EfficiencyRow>, ReportError> {
    let mut rows = Vec::new();
    for baseline in groups.iter().filter(|g| g.key.is_baseline()) {
        let candidates = groups.iter().filter(|g| {
            g.key.scenario == baseline.key.scenario
                && g.key.algo == Algo::Mambpo
                && g.key.shared_variant() == baseline.key.variant
        });
        for cand in candidates {
            let result = sample_efficiency(
                &cand.smoothed.mean,
                &baseline.smoothed.mean,
                PAPER_FINAL_EPISODES,
                PAPER_WINDOW,
            )
            .map_err(|source| ReportError::Aggregate {
                group: cand.key.label(),
                source,
            })?;
            let ci95 = sample_efficiency_ci(
                &cand.per_run,
                &baseline.per_run,
                PAPER_FINAL_EPISODES,
                PAPER_WINDOW,
                0.95,
                CURVE_BOOTSTRAP_RESAMPLES,
                BOOTSTRAP_SEED,
            );
            if !result.at_paper_length {
                notes.push(format!(
                    "{}: MASAC (1 step)'s value is read after {} episodes (last common episode), not after the paper's {PAPER_FINAL_EPISODES}",
                    scenario_stem(baseline.key.scenario),
                    result.reference_episodes
                ));
            }
            rows.push(EfficiencyRow {
                scenario: baseline.key.scenario,
                candidate: cand.key.clone(),
                result,
                ci95,
            });
        }
    }
    for g in groups {
        let has_baseline = groups.iter().any(|b| {
            b.key.is_baseline()
                && b.key.scenario == g.key.scenario
                && b.key.variant == g.key.shared_variant()
        });
        if g.key.algo == Algo::Mambpo && !has_baseline {
            notes.push(format!(
                "{} {}: no MASAC (1 step) runs with the same setting, so no sample-efficiency ratio",
                scenario_stem(g.key.scenario),
                g.key.label()
            ));
        }
    }
    Ok(rows)
}

fn table1_entry(
    key: GroupKey,
    runs: &[RunData],
    episodes: u64,
) -> Result<Table1Entry, ReportError> {
    let mut counts = Vec::new();
    let mut run_names = Vec::new();
    let mut missing = Vec::new();
    for r in runs {
        match r.evals.get(&episodes) {
            Some(c) => {
                counts.push(*c);
                run_names.push(r.name.clone());
            }
            None if r.episodes_planned < episodes => missing.push(format!(
                "{} (planned for {} episodes)",
                r.name, r.episodes_planned
            )),
            None if !r.checkpoints.contains(&episodes) => {
                missing.push(format!("{} (no checkpoint at {episodes})", r.name))
            }
            None => missing.push(format!("{} (checkpoint not evaluated)", r.name)),
        }
    }
    let combine = |counts: &[EvalCounts]| -> Result<Option<SuccessCell>, ReportError> {
        if counts.is_empty() {
            return Ok(None);
        }
        success_cell(counts)
            .map(Some)
            .map_err(|source| ReportError::Counts {
                group: key.label(),
                episodes,
                source,
            })
    };
    let cell = combine(&counts)?;
    let (fresh_counts, fresh_run_names): (Vec<EvalCounts>, Vec<String>) = runs
        .iter()
        .filter_map(|r| r.fresh_evals.get(&episodes).map(|c| (*c, r.name.clone())))
        .unzip();
    let fresh = combine(&fresh_counts)?;
    Ok(Table1Entry {
        key,
        episodes,
        cell,
        run_names,
        missing,
        fresh,
        fresh_run_names,
    })
}

/// Fig. 5: at every checkpoint that some run has model metrics for, the mean over those runs.
fn model_points(runs: &[RunData]) -> Vec<ModelPoint> {
    let mut by_episode: BTreeMap<u64, Vec<(f64, f64)>> = BTreeMap::new();
    for r in runs {
        for (&e, q) in &r.model_quality {
            by_episode
                .entry(e)
                .or_default()
                .push((q.r2_reward, q.r2_obs_mean));
        }
    }
    by_episode
        .into_iter()
        .map(|(episodes, v)| {
            let rew: Vec<f64> = v.iter().map(|p| p.0).collect();
            let obs: Vec<f64> = v.iter().map(|p| p.1).collect();
            ModelPoint {
                episodes,
                runs: v.len(),
                r2_reward: mean(&rew).unwrap_or(f64::NAN),
                r2_reward_sem: standard_error(&rew),
                r2_obs_mean: mean(&obs).unwrap_or(f64::NAN),
                r2_obs_mean_sem: standard_error(&obs),
            }
        })
        .collect()
}

/// Table 3 at 5000 episodes, or at the latest checkpoint for which every run with bias data has it.
fn bias_entry(key: GroupKey, runs: &[RunData], notes: &mut Vec<String>) -> Option<BiasEntry> {
    let with_bias: Vec<&RunData> = runs
        .iter()
        .filter(|r| r.model_quality.values().any(|q| q.bias.is_some()))
        .collect();
    if with_bias.is_empty() {
        return None;
    }
    let target = u64::from(paper::TABLE1_EPISODES[2]);
    let common = |e: u64| {
        with_bias
            .iter()
            .all(|r| r.model_quality.get(&e).is_some_and(|q| q.bias.is_some()))
    };
    let episodes = if common(target) {
        target
    } else {
        let latest = with_bias[0]
            .model_quality
            .iter()
            .rev()
            .map(|(e, _)| *e)
            .find(|e| common(*e))?;
        notes.push(format!(
            "{} {}: Table 3 uses checkpoint {latest}, not {target} (not every run has it)",
            scenario_stem(key.scenario),
            key.label()
        ));
        latest
    };
    let pick = |f: fn(&super::rundata::RewardBias) -> SampleSummary| {
        let parts: Vec<SampleSummary> = with_bias
            .iter()
            .filter_map(|r| r.model_quality.get(&episodes)?.bias.as_ref().map(f))
            .collect();
        pool_samples(&parts)
    };
    Some(BiasEntry {
        key,
        episodes,
        runs: with_bias.len(),
        real: pick(|b| b.real)?,
        predicted: pick(|b| b.predicted)?,
    })
}

/// Fig. 3 for one scenario: the smoothed mean of every group, with its 95 % bootstrap band.
pub fn fig3_chart(report: &Report, scenario: ScenarioName) -> Chart {
    let mut series = Vec::new();
    let mut notes = vec![format!(
        "Trailing moving average over {PAPER_WINDOW} episodes, mean over runs; band = 95 % percentile bootstrap of that mean over runs ({CURVE_BOOTSTRAP_RESAMPLES} resamples of whole runs)."
    )];
    for g in report.groups.iter().filter(|g| g.key.scenario == scenario) {
        series.push(curve_series(g, color(&g.key), false));
        notes.push(format!(
            "{}: {} run(s), {} common episodes",
            g.key.label(),
            g.smoothed.runs,
            g.smoothed.common_length()
        ));
    }
    Chart {
        title: format!("Fig. 3 — {}", scenario_title(scenario)),
        x_label: "training episodes".into(),
        y_label: "episode return (moving average)".into(),
        y2_label: None,
        y2_range: None,
        series,
        notes,
    }
}

/// Fig. 5 for one scenario: MAMBPO's learning curve with the model's R² overlaid on a second axis.
pub fn fig5_chart(report: &Report, scenario: ScenarioName) -> Option<Chart> {
    let (key, points) = report
        .model_curves
        .iter()
        .find(|(k, p)| k.scenario == scenario && !p.is_empty())?;
    let mut series = Vec::new();
    if let Some(g) = report.group(key) {
        series.push(curve_series(g, "#1f77b4", false));
    }
    let xy = |f: fn(&ModelPoint) -> f64| points.iter().map(|p| (p.episodes as f64, f(p))).collect();
    series.push(Series {
        label: "model R² of the reward".into(),
        color: "#d62728",
        points: xy(|p| p.r2_reward),
        band: None,
        right_axis: true,
        dashed: true,
    });
    series.push(Series {
        label: "model R², mean over observation dims".into(),
        color: "#2ca02c",
        points: xy(|p| p.r2_obs_mean),
        band: None,
        right_axis: true,
        dashed: true,
    });
    let runs = points.iter().map(|p| p.runs).max().unwrap_or(0);
    Some(Chart {
        title: format!("Fig. 5 — {} — {}", scenario_title(scenario), key.label()),
        x_label: "training episodes".into(),
        y_label: "episode return (moving average)".into(),
        y2_label: Some("R² (one-step, sampled)".into()),
        // The paper's range: the untrained checkpoint 0 (reward R² about −18 in navigation)
        // would otherwise squeeze the range that matters into a sliver; it is marked on the
        // edge instead.
        y2_range: Some((0.0, 1.0)),
        series,
        notes: vec![format!(
            "R² at each checkpoint from 250 deterministic episodes per run, mean over up to {runs} run(s)."
        )],
    })
}

fn curve_series(g: &GroupCurves, color: &'static str, right_axis: bool) -> Series {
    // A few hundred points draw the same picture as 5000 and keep the SVG small.
    let n = g.smoothed.mean.len();
    let stride = n.div_ceil(1000).max(1);
    let mut idx: Vec<usize> = (0..n).step_by(stride).collect();
    if idx.last() != Some(&(n - 1)) {
        idx.push(n - 1);
    }
    Series {
        label: format!("{} (n={})", g.key.label(), g.smoothed.runs),
        color,
        points: idx
            .iter()
            .map(|&i| ((i + 1) as f64, g.smoothed.mean[i]))
            .collect(),
        band: g
            .band95
            .as_ref()
            .map(|b| idx.iter().map(|&i| b[i]).collect()),
        right_axis,
        dashed: false,
    }
}

fn color(key: &GroupKey) -> &'static str {
    match (key.algo, key.grad_steps) {
        (Algo::Mambpo, _) => "#1f77b4",
        (Algo::Masac, 1) => "#ff7f0e",
        (Algo::Masac, _) => "#7f7f7f",
    }
}

/// Where the report came from, printed at the top of the summary.
#[derive(Debug, Clone, Default)]
pub struct Provenance {
    /// The command that produced the report.
    pub command: String,
    /// The commit the reporting binary was built from, if known.
    pub commit: Option<String>,
    /// The run directories read.
    pub run_dirs: Vec<PathBuf>,
}

/// Renders the Markdown summary.
pub fn summary_markdown(report: &Report, prov: &Provenance) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# MAMBPO reproduction: summary\n");
    let _ = writeln!(s, "Produced by `{}`", prov.command);
    let _ = writeln!(
        s,
        "by the binary of commit `{}`, from {} run directories.\n",
        prov.commit.as_deref().unwrap_or("unknown"),
        prov.run_dirs.len()
    );
    let _ = writeln!(
        s,
        "Curves: trailing moving average over {PAPER_WINDOW} episodes, mean over runs; ± is one \
         standard error over runs (sample std with n−1, divided by √n); Fig. 3's band is the 95 % \
         percentile-bootstrap interval of the mean over runs. Paper values are from the \
         paper's text (5 runs × 5000 episodes). Where fewer runs or episodes exist here, the \
         numbers are not comparable one-to-one; the notes say so.\n"
    );

    let _ = writeln!(s, "## Runs\n");
    let _ = writeln!(s, "| scenario | group | runs (seed: episodes logged / planned) | common episodes | final smoothed return |");
    let _ = writeln!(s, "|---|---|---|---|---|");
    for g in &report.groups {
        let runs: Vec<String> = g
            .runs
            .iter()
            .map(|r| format!("{}: {}/{}", r.seed, r.episodes_logged, r.episodes_planned))
            .collect();
        let last = g.smoothed.common_length() - 1;
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} |",
            scenario_stem(g.key.scenario),
            g.key.label(),
            runs.join(", "),
            g.smoothed.common_length(),
            pm(
                g.smoothed.mean[last],
                g.smoothed.sem.as_ref().map(|v| v[last]),
                2
            )
        );
    }

    let _ = writeln!(s, "\n## Fig. 3 and the sample-efficiency ratio\n");
    for sc in report.scenarios() {
        let _ = writeln!(
            s,
            "![Fig. 3 {}](fig3_{}.svg)\n",
            scenario_stem(sc),
            scenario_stem(sc)
        );
    }
    let _ = writeln!(
        s,
        "Ratio = MASAC (1 step)'s episodes / the episodes after which MAMBPO's mean curve first \
         reaches MASAC's final value. 95 % CI: percentile bootstrap over both groups' runs ({} \
         resamples; a resample in which MAMBPO never reaches the target counts as ratio 0, and \
         their share is given).\n",
        CURVE_BOOTSTRAP_RESAMPLES
    );
    let _ = writeln!(s, "| scenario | MASAC (1 step) value read at | target return | MAMBPO reaches it after | ratio | 95 % CI | paper | paper in CI |");
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|");
    for row in &report.efficiency {
        let r = &row.result;
        let reached = match r.crossing_episodes {
            Some(c) => format!("{c} episodes"),
            None => format!("not reached in {} episodes", r.candidate_episodes),
        };
        let ratio = r
            .ratio
            .map(|x| format!("{x:.2}x"))
            .unwrap_or_else(|| "—".into());
        let ci = row.ci95.map(|c| c.ratio);
        let _ = writeln!(
            s,
            "| {} | {} episodes{} | {:.2} | {} | {} | {} | {}, {} | {} |",
            scenario_stem(row.scenario),
            r.reference_episodes,
            if r.at_paper_length {
                ""
            } else {
                " (last common, not 5000)"
            },
            r.target_value,
            reached,
            ratio,
            ratio_ci_text(ci),
            opt_text(paper::crossing_episodes(row.scenario), |c| format!(
                "{c} episodes"
            )),
            opt_text(paper::efficiency_ratio(row.scenario), |r| format!(
                "{r:.1}x"
            )),
            opt_text(paper::efficiency_ratio(row.scenario), |r| yes_no(
                ratio_inside(r, ci)
            )
            .to_string())
        );
    }
    if report.efficiency.is_empty() {
        let _ = writeln!(
            s,
            "| — | no scenario has both MAMBPO and MASAC (1 step) runs | | | | | | |"
        );
    }
    // The paper's own measurement where MASAC (1 step) has its 5000 episodes and MAMBPO fewer.
    for row in &report.efficiency {
        if let Some(f) = &row.result.at_baseline_final {
            let reached = match (f.crossing_episodes, f.ratio) {
                (Some(c), Some(x)) => {
                    format!("reaches it after **{c}** episodes, ratio **{x:.2}x**")
                }
                _ => "does not reach it".to_string(),
            };
            let ci = row.ci95.and_then(|c| c.at_baseline_final);
            let _ = writeln!(
                s,
                "\n{}: MASAC (1 step)'s {PAPER_FINAL_EPISODES}-episode value is {:.2}; MAMBPO's curve, {} episodes long, {reached}; 95 % CI {}{}.",
                scenario_stem(row.scenario),
                f.target_value,
                row.result.candidate_episodes,
                ratio_ci_text(ci),
                match (paper::crossing_episodes(row.scenario), paper::efficiency_ratio(row.scenario)) {
                    (Some(c), Some(r)) => format!(" (paper: after {c} episodes, {r:.1}x)"),
                    _ => String::new(),
                }
            );
        }
    }

    let _ = writeln!(
        s,
        "\n## Table 1: success (navigation) / catch (predator-prey) rate\n"
    );
    let _ = writeln!(
        s,
        "The paper's protocol: 250 deterministic episodes per run and checkpoint, the same episodes \
         for every run; mean over runs ± SEM; `n` = runs evaluated; 95 % CI = percentile \
         bootstrap of the mean over runs ({} resamples, from two runs on); \"paper in CI\" says \
         whether the paper's value lies inside it. \"Fresh\": the same checkpoint on fresh \
         episodes, a set of its own per run and checkpoint, so that the luck of the one fixed set \
         does not repeat down a column.\n",
        aggregate::BOOTSTRAP_RESAMPLES
    );
    let _ = writeln!(
        s,
        "| scenario | group | episodes | measured | 95 % CI | paper | paper in CI | fresh episodes | fresh 95 % CI | paper in fresh CI | runs missing |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|");
    for e in &report.table1 {
        let paper = paper_table1(&e.key, e.episodes);
        let paper_value = paper
            .map(|p| format!("{p:.1}%"))
            .unwrap_or_else(|| "—".into());
        let measured = match &e.cell {
            Some(c) => format!("{} (n={})", pm_percent(c.rate, c.sem), c.runs),
            None => "not available".into(),
        };
        let ci = e.cell.as_ref().and_then(|c| c.ci95);
        let ci_text = percent_ci_text(ci);
        let fresh = match &e.fresh {
            Some(c) => format!(
                "{} (n={}, {} ep/run)",
                pm_percent(c.rate, c.sem),
                c.runs,
                c.episodes / c.runs as u32
            ),
            None => "—".into(),
        };
        let fresh_ci = e.fresh.as_ref().and_then(|c| c.ci95);
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            scenario_stem(e.key.scenario),
            e.key.label(),
            e.episodes,
            measured,
            ci_text,
            paper_value,
            yes_no(paper_inside(paper, ci)),
            fresh,
            percent_ci_text(fresh_ci),
            yes_no(paper_inside(paper, fresh_ci)),
            if e.missing.is_empty() {
                "none".to_owned()
            } else {
                e.missing.join("; ")
            }
        );
    }
    let _ = writeln!(
        s,
        "\nPer run (success or catch rate of each run at each checkpoint):\n"
    );
    let _ = writeln!(s, "| scenario | group | episodes | runs |");
    let _ = writeln!(s, "|---|---|---|---|");
    for e in &report.table1 {
        let per_run = |cell: &Option<SuccessCell>, names: &[String]| -> Option<String> {
            let c = cell.as_ref()?;
            let runs: Vec<String> = names
                .iter()
                .zip(&c.per_run)
                .map(|(name, r)| format!("{name} {:.1}%", 100.0 * r))
                .collect();
            Some(runs.join(", "))
        };
        if let Some(runs) = per_run(&e.cell, &e.run_names) {
            let _ = writeln!(
                s,
                "| {} | {} | {} | {runs} |",
                scenario_stem(e.key.scenario),
                e.key.label(),
                e.episodes
            );
        }
        if let Some(runs) = per_run(&e.fresh, &e.fresh_run_names) {
            let _ = writeln!(
                s,
                "| {} | {} | {} (fresh) | {runs} |",
                scenario_stem(e.key.scenario),
                e.key.label(),
                e.episodes
            );
        }
    }
    let _ = writeln!(s, "\nNavigation failures by cause, as a fraction of the failed episodes (pooled over runs):\n");
    let _ = writeln!(s, "| group | episodes | failed episodes | collision only | not covered only | both | paper (5000 episodes) |");
    let _ = writeln!(s, "|---|---|---|---|---|---|---|");
    for e in report
        .table1
        .iter()
        .filter(|e| e.key.scenario == ScenarioName::SimpleSpread)
    {
        let Some(c) = &e.cell else { continue };
        let failed = c.episodes as f64 * (1.0 - c.rate);
        let cols = match c.failure_fractions {
            Some(f) => format!(
                "{:.1}% | {:.1}% | {:.1}%",
                f[0] * 100.0,
                f[1] * 100.0,
                f[2] * 100.0
            ),
            None => "— | — | —".into(),
        };
        let p = paper::NAV_FAILURE_PERCENT_5000;
        let paper_col = if e.episodes == 5000 && e.key.algo == Algo::Mambpo {
            format!("{:.0}% / {:.0}% / {:.0}%", p[0], p[1], p[2])
        } else {
            "—".into()
        };
        let _ = writeln!(
            s,
            "| {} | {} | {:.0} | {cols} | {paper_col} |",
            e.key.label(),
            e.episodes,
            failed
        );
    }

    let _ = writeln!(s, "\n## Fig. 5: world-model quality\n");
    let mut any_model = false;
    for (key, points) in &report.model_curves {
        if points.is_empty() {
            continue;
        }
        any_model = true;
        let stem = scenario_stem(key.scenario);
        let _ = writeln!(s, "![Fig. 5 {stem}](fig5_{stem}.svg)\n");
        let _ = writeln!(s, "{} — {}:\n", scenario_title(key.scenario), key.label());
        let _ = writeln!(
            s,
            "| checkpoint (episodes) | runs | R² reward | R² obs (mean over dims) |"
        );
        let _ = writeln!(s, "|---|---|---|---|");
        for p in points {
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} |",
                p.episodes,
                p.runs,
                r2_cell(p.r2_reward, p.r2_reward_sem),
                r2_cell(p.r2_obs_mean, p.r2_obs_mean_sem)
            );
        }
        let _ = writeln!(s);
    }
    if !any_model {
        let _ = writeln!(s, "No model metrics found in the MAMBPO runs.\n");
    }
    let _ = writeln!(
        s,
        "Paper: the model stops improving after about 2500 episodes in both tasks; the prey \
         velocity is hardest to predict in predator-prey (final R² ≈ {:.2}). The paper gives no \
         other R² numbers.\n",
        paper::TAG_PREY_VELOCITY_R2
    );

    let _ = writeln!(s, "## Table 3: model reward bias\n");
    let _ = writeln!(
        s,
        "Per-step team reward, ± 2 standard errors of the pooled samples.\n"
    );
    let _ = writeln!(s, "| scenario | group | checkpoint | samples | real | predicted | bias | paper real | paper predicted | paper bias |");
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|");
    for b in &report.bias {
        let paper_cells =
            paper::table3(b.key.scenario).map_or("— | — | —".to_string(), |p| {
                format!(
                    "{:.2} (± {:.2}) | {:.2} (± {:.2}) | {:+.2}%",
                    p.real, p.real_2se, p.predicted, p.predicted_2se, p.bias_percent
                )
            });
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {:.2} (± {:.2}) | {:.2} (± {:.2}) | {:+.2}% | {paper_cells} |",
            scenario_stem(b.key.scenario),
            b.key.label(),
            b.episodes,
            b.real.n,
            b.real.mean,
            b.real.two_standard_errors(),
            b.predicted.mean,
            b.predicted.two_standard_errors(),
            b.bias_percent(),
        );
    }
    if report.bias.is_empty() {
        let _ = writeln!(s, "| — | no bias data in the MAMBPO runs | | | | | | | | |");
    }

    let _ = writeln!(s, "\n## Notes\n");
    if report.notes.is_empty() {
        let _ = writeln!(s, "None: every group has all its runs at full length.");
    }
    for n in &report.notes {
        let _ = writeln!(s, "- {n}");
    }
    s
}

fn paper_table1(key: &GroupKey, episodes: u64) -> Option<f64> {
    if !key.is_paper_setting() {
        return None;
    }
    let col = paper::TABLE1_EPISODES
        .iter()
        .position(|&e| u64::from(e) == episodes)?;
    match (key.algo, key.grad_steps) {
        (Algo::Masac, 1) => Some(paper::table1_percent(key.scenario, false)?[col]),
        (Algo::Mambpo, 10) => Some(paper::table1_percent(key.scenario, true)?[col]),
        _ => None,
    }
}

fn pm(v: f64, sem: Option<f64>, digits: usize) -> String {
    match sem {
        Some(e) => format!("{v:.digits$} ± {e:.digits$}"),
        None => format!("{v:.digits$}"),
    }
}

/// An R² cell: NaN means the true values were constant over the sampled steps (for example no
/// reward at all in the untrained episode-0 policy's steps), where R² is undefined.
fn r2_cell(v: f64, sem: Option<f64>) -> String {
    if v.is_nan() {
        "undefined (true values constant)".to_owned()
    } else {
        pm(v, sem, 3)
    }
}

fn pm_percent(v: f64, sem: Option<f64>) -> String {
    match sem {
        Some(e) => format!("{:.1}% ± {:.1}", v * 100.0, e * 100.0),
        None => format!("{:.1}%", v * 100.0),
    }
}

/// A paper value as text, "—" where the paper has none (a configured swarm).
fn opt_text<T>(v: Option<T>, show: impl FnOnce(T) -> String) -> String {
    v.map_or_else(|| "—".to_string(), show)
}

fn yes_no(inside: Option<bool>) -> &'static str {
    match inside {
        Some(true) => "yes",
        Some(false) => "no",
        None => "—",
    }
}

fn percent_ci_text(ci: Option<(f64, f64)>) -> String {
    ci.map(|(lo, hi)| format!("{:.1}–{:.1}%", 100.0 * lo, 100.0 * hi))
        .unwrap_or_else(|| "—".into())
}

fn ratio_ci_text(ci: Option<RatioInterval>) -> String {
    match ci {
        None => "—".into(),
        Some(c) if c.unreached > 0.0 => format!(
            "{:.2}–{:.2}x ({:.0}% of resamples never reach it)",
            c.ci.0,
            c.ci.1,
            100.0 * c.unreached
        ),
        Some(c) => format!("{:.2}–{:.2}x", c.ci.0, c.ci.1),
    }
}

/// Whether the paper's ratio lies inside a bootstrap interval of the ratio.
fn ratio_inside(paper_ratio: f64, ci: Option<RatioInterval>) -> Option<bool> {
    let (lo, hi) = ci?.ci;
    Some((lo..=hi).contains(&paper_ratio))
}

/// Whether the paper's value (in percent) lies inside a 95 % interval of rates (0..1); `None`
/// when either is missing.
fn paper_inside(paper_percent: Option<f64>, ci95: Option<(f64, f64)>) -> Option<bool> {
    let (p, (lo, hi)) = (paper_percent?, ci95?);
    Some((lo..=hi).contains(&(p / 100.0)))
}

/// The report as JSON (every number of the summary, for scripts).
pub fn report_json(report: &Report) -> serde_json::Value {
    json!({
        "window": PAPER_WINDOW,
        "sem": "sample standard deviation over runs (n-1) / sqrt(n)",
        "groups": report.groups.iter().map(|g| json!({
            "scenario": g.key.scenario.as_str(),
            "algo": format!("{:?}", g.key.algo).to_lowercase(),
            "grad_steps": g.key.grad_steps,
            "variant": g.key.variant,
            "runs": g.runs.iter().map(|r| json!({
                "name": r.name, "seed": r.seed,
                "episodes_logged": r.episodes_logged, "episodes_planned": r.episodes_planned,
            })).collect::<Vec<_>>(),
            "common_episodes": g.smoothed.common_length(),
            "smoothed_mean": g.smoothed.mean,
            "smoothed_sem": g.smoothed.sem,
            "smoothed_ci95": g.band95.as_ref().map(|b| b.iter().map(|&(lo, hi)| [lo, hi]).collect::<Vec<_>>()),
        })).collect::<Vec<_>>(),
        "efficiency": report.efficiency.iter().map(|e| json!({
            "scenario": e.scenario.as_str(),
            "candidate": e.candidate.label(),
            "reference_episodes": e.result.reference_episodes,
            "at_paper_length": e.result.at_paper_length,
            "target_value": e.result.target_value,
            "crossing_episodes": e.result.crossing_episodes,
            "ratio": e.result.ratio,
            "at_baseline_final": e.result.at_baseline_final.as_ref().map(|f| json!({
                "target_value": f.target_value,
                "crossing_episodes": f.crossing_episodes,
                "ratio": f.ratio,
            })),
            "ratio_ci95": e.ci95.map(|c| ratio_json(c.ratio)),
            "at_baseline_final_ratio_ci95": e.ci95.and_then(|c| c.at_baseline_final).map(ratio_json),
            "paper_crossing_episodes": paper::crossing_episodes(e.scenario),
            "paper_ratio": paper::efficiency_ratio(e.scenario),
        })).collect::<Vec<_>>(),
        "table1": report.table1.iter().map(|e| json!({
            "scenario": e.key.scenario.as_str(),
            "group": e.key.label(),
            "episodes": e.episodes,
            "runs": e.cell.as_ref().map(|c| c.runs),
            "rate": e.cell.as_ref().map(|c| c.rate),
            "sem": e.cell.as_ref().and_then(|c| c.sem),
            "ci95": e.cell.as_ref().and_then(|c| c.ci95).map(|(lo, hi)| [lo, hi]),
            "paper_inside_ci": paper_inside(
                paper_table1(&e.key, e.episodes),
                e.cell.as_ref().and_then(|c| c.ci95)
            ),
            "per_run": e.cell.as_ref().map(|c| e.run_names.iter().zip(&c.per_run)
                .map(|(name, rate)| json!({"run": name, "rate": rate}))
                .collect::<Vec<_>>()),
            "failure_fractions": e.cell.as_ref().and_then(|c| c.failure_fractions),
            "fresh": e.fresh.as_ref().map(|c| json!({
                "runs": c.runs,
                "episodes": c.episodes,
                "rate": c.rate,
                "sem": c.sem,
                "ci95": c.ci95.map(|(lo, hi)| [lo, hi]),
                "paper_inside_ci": paper_inside(paper_table1(&e.key, e.episodes), c.ci95),
                "per_run": e.fresh_run_names.iter().zip(&c.per_run)
                    .map(|(name, rate)| json!({"run": name, "rate": rate}))
                    .collect::<Vec<_>>(),
            })),
            "missing": e.missing,
            "paper_percent": paper_table1(&e.key, e.episodes),
            "variant": e.key.variant,
        })).collect::<Vec<_>>(),
        "model": report.model_curves.iter().map(|(k, pts)| json!({
            "scenario": k.scenario.as_str(),
            "group": k.label(),
            "points": pts.iter().map(|p| json!({
                "episodes": p.episodes, "runs": p.runs,
                "r2_reward": p.r2_reward, "r2_obs_mean": p.r2_obs_mean,
            })).collect::<Vec<_>>(),
        })).collect::<Vec<_>>(),
        "bias": report.bias.iter().map(|b| json!({
            "scenario": b.key.scenario.as_str(),
            "episodes": b.episodes,
            "samples": b.real.n,
            "real_mean": b.real.mean, "real_2se": b.real.two_standard_errors(),
            "predicted_mean": b.predicted.mean, "predicted_2se": b.predicted.two_standard_errors(),
            "bias_percent": b.bias_percent(),
        })).collect::<Vec<_>>(),
        "notes": report.notes,
    })
}

fn ratio_json(c: RatioInterval) -> serde_json::Value {
    json!({"lo": c.ci.0, "hi": c.ci.1, "unreached": c.unreached})
}

/// Writes `SUMMARY.md`, `report.json` and the SVG figures into `out_dir` (each file atomically)
/// and returns the paths written.
pub fn write(
    report: &Report,
    out_dir: &Path,
    prov: &Provenance,
) -> Result<Vec<PathBuf>, ReportError> {
    std::fs::create_dir_all(out_dir).map_err(|source| ReportError::Write {
        path: out_dir.to_owned(),
        source,
    })?;
    let mut files: Vec<(PathBuf, String)> = Vec::new();
    for sc in report.scenarios() {
        let stem = scenario_stem(sc);
        files.push((
            out_dir.join(format!("fig3_{stem}.svg")),
            fig3_chart(report, sc).to_svg(),
        ));
        if let Some(chart) = fig5_chart(report, sc) {
            files.push((out_dir.join(format!("fig5_{stem}.svg")), chart.to_svg()));
        }
    }
    files.push((out_dir.join("SUMMARY.md"), summary_markdown(report, prov)));
    let json_text = serde_json::to_string_pretty(&report_json(report))
        .unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"));
    files.push((out_dir.join("report.json"), json_text));
    let mut written = Vec::new();
    for (path, text) in files {
        write_atomic(&path, text.as_bytes()).map_err(|source| ReportError::Write {
            path: path.clone(),
            source,
        })?;
        written.push(path);
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::r2_cell;

    #[test]
    fn undefined_r2_is_said_in_words() {
        assert_eq!(r2_cell(f64::NAN, None), "undefined (true values constant)");
        assert_eq!(r2_cell(0.76149, None), "0.761");
        assert_eq!(r2_cell(-0.5, Some(0.25)), "-0.500 ± 0.250");
    }
}

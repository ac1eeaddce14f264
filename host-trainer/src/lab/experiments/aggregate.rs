//! The arithmetic behind the paper's figures and tables, as pure functions.
//!
//! Everything here works on plain slices so that it can be checked against numbers worked out by
//! hand; reading run directories and drawing are elsewhere (`rundir`, `report`, `svg`).
//!
//! Conventions (SPEC §8):
//! * A learning curve is one value per training episode, index `i` = the `(i+1)`-th episode.
//! * The moving average is *trailing* over the 201 episodes `[i−200, i]`, with fewer at the start.
//! * The band is the standard error of the mean over runs, `s / √n`, where `s` is the **sample**
//!   standard deviation (divisor `n − 1`). With a single run there is no band (`None`), because a
//!   spread cannot be estimated from one sample; it is never reported as zero.
//! * Curves of different lengths are averaged only over the episodes that every run has; nothing
//!   is padded or extrapolated. Callers report the per-run lengths next to the result.

use thiserror::Error;

/// The moving-average window of SPEC §8: episodes `[i−200, i]`.
pub const PAPER_WINDOW: usize = 201;

/// The episode count at which the paper reads MASAC G=1's final return.
pub const PAPER_FINAL_EPISODES: usize = 5000;

/// Why an aggregate cannot be computed from the given data.
#[derive(Debug, Error, PartialEq)]
pub enum AggregateError {
    /// A moving average needs a window of at least one episode.
    #[error("moving-average window must be at least 1 episode")]
    ZeroWindow,
    /// There is nothing to average.
    #[error("no runs to aggregate")]
    NoRuns,
    /// At least one run has no episodes, so the common length is zero.
    #[error("run {run} has an empty learning curve")]
    EmptyCurve {
        /// Index of the empty run in the input.
        run: usize,
    },
    /// A value is NaN or infinite; averaging it would silently poison the result.
    #[error("run {run} has a non-finite value at episode index {index}")]
    NonFinite {
        /// Index of the run in the input.
        run: usize,
        /// Episode index of the bad value.
        index: usize,
    },
}

/// Trailing moving average: `out[i]` is the mean of `values[max(0, i+1−window) ..= i]`.
///
/// The first `window − 1` outputs average over fewer values (all that exist so far), as the
/// paper's filter does; they are not dropped and not padded.
pub fn trailing_moving_average(values: &[f64], window: usize) -> Result<Vec<f64>, AggregateError> {
    if window == 0 {
        return Err(AggregateError::ZeroWindow);
    }
    check_finite(0, values)?;
    Ok(crate::run::plot::trailing_mean(values, window))
}

/// Arithmetic mean; `None` for an empty slice.
pub fn mean(xs: &[f64]) -> Option<f64> {
    if xs.is_empty() {
        None
    } else {
        Some(xs.iter().sum::<f64>() / xs.len() as f64)
    }
}

/// Sample standard deviation (divisor `n − 1`); `None` for fewer than two values.
pub fn sample_std(xs: &[f64]) -> Option<f64> {
    if xs.len() < 2 {
        return None;
    }
    let m = mean(xs)?;
    let ss: f64 = xs.iter().map(|x| (x - m) * (x - m)).sum();
    Some((ss / (xs.len() - 1) as f64).sqrt())
}

/// Standard error of the mean, `sample_std / √n`; `None` for fewer than two values.
pub fn standard_error(xs: &[f64]) -> Option<f64> {
    sample_std(xs).map(|s| s / (xs.len() as f64).sqrt())
}

/// The mean over runs of several curves, with the standard-error band.
#[derive(Debug, Clone, PartialEq)]
pub struct SeedBand {
    /// Per-episode mean over runs, over the common length.
    pub mean: Vec<f64>,
    /// Per-episode standard error over runs; `None` when there is only one run.
    pub sem: Option<Vec<f64>>,
    /// Number of runs averaged.
    pub runs: usize,
    /// Length of each input curve, in input order (so truncation is visible to the reader).
    pub run_lengths: Vec<usize>,
}

impl SeedBand {
    /// Number of episodes every run has, i.e. the length of `mean`.
    pub fn common_length(&self) -> usize {
        self.mean.len()
    }

    /// True when some run was longer than the common length and its tail was left out.
    pub fn truncated(&self) -> bool {
        self.run_lengths.iter().any(|&l| l != self.mean.len())
    }
}

/// Mean and standard error over runs, episode by episode, over the episodes all runs have.
pub fn mean_with_sem(curves: &[Vec<f64>]) -> Result<SeedBand, AggregateError> {
    if curves.is_empty() {
        return Err(AggregateError::NoRuns);
    }
    for (run, c) in curves.iter().enumerate() {
        if c.is_empty() {
            return Err(AggregateError::EmptyCurve { run });
        }
        check_finite(run, c)?;
    }
    let common = curves.iter().map(Vec::len).min().unwrap_or(0);
    let mut means = Vec::with_capacity(common);
    let mut sems = Vec::with_capacity(common);
    let mut column = Vec::with_capacity(curves.len());
    for i in 0..common {
        column.clear();
        column.extend(curves.iter().map(|c| c[i]));
        means.push(mean(&column).unwrap_or(f64::NAN));
        if let Some(se) = standard_error(&column) {
            sems.push(se);
        }
    }
    Ok(SeedBand {
        mean: means,
        sem: if curves.len() >= 2 { Some(sems) } else { None },
        runs: curves.len(),
        run_lengths: curves.iter().map(Vec::len).collect(),
    })
}

/// Index of the first value `>= threshold`, or `None` if the curve never reaches it.
///
/// "Reaches" means greater or equal because higher returns are better in both tasks (navigation
/// returns are negative, so −120 reaches −121).
pub fn first_crossing(curve: &[f64], threshold: f64) -> Option<usize> {
    curve.iter().position(|&v| v >= threshold)
}

/// The sample-efficiency comparison of Fig. 3's captions.
#[derive(Debug, Clone, PartialEq)]
pub struct SampleEfficiency {
    /// Episodes after which the baseline's value is read: 5000, or fewer when a curve is shorter.
    pub reference_episodes: usize,
    /// True when `reference_episodes` is the paper's 5000 (not a shorter, last-common value).
    pub at_paper_length: bool,
    /// The baseline's (MASAC G=1) averaged curve after `reference_episodes` episodes.
    pub target_value: f64,
    /// Episodes after which the candidate's (MAMBPO) curve first reaches `target_value`
    /// (a count: index + 1), or `None` if it never does within its length.
    pub crossing_episodes: Option<usize>,
    /// `reference_episodes / crossing_episodes`: how many times fewer episodes the candidate
    /// needs (paper: 5000/2980 ≈ 1.7 navigation, 5000/1340 ≈ 3.7 predator-prey).
    pub ratio: Option<f64>,
    /// Number of episodes of the candidate curve (searched from episode `full_window` on).
    pub candidate_episodes: usize,
    /// The paper's own comparison when the baseline has its full `paper_final` episodes but the
    /// candidate is shorter (so the fields above use the last common episode): where the
    /// candidate reaches the baseline's `paper_final`-episode value, if within its length.
    /// `None` when the fields above already are that comparison, or the baseline is short.
    pub at_baseline_final: Option<FinalTarget>,
}

/// Where a shorter candidate reaches the baseline's value after the paper's episode count.
#[derive(Debug, Clone, PartialEq)]
pub struct FinalTarget {
    /// The baseline's averaged curve after `paper_final` episodes.
    pub target_value: f64,
    /// Episodes after which the candidate first reaches it, or `None` within its length.
    pub crossing_episodes: Option<usize>,
    /// `paper_final / crossing_episodes` (the paper's ratio: 5000/1340 on predator-prey).
    pub ratio: Option<f64>,
}

/// Where the candidate's averaged curve first reaches the baseline's final value.
///
/// The baseline value is read after `min(paper_final, len(baseline), len(candidate))` episodes:
/// the paper's 5000 when both curves are that long, otherwise the last episode they share (so a
/// shorter candidate is never compared against a value it had no chance to reach). The
/// candidate curve is searched from episode `full_window` on: before that its trailing mean
/// covers fewer than `full_window` episodes, and a handful of lucky warm-up episodes would count
/// as "reaching" a learnt policy's return (pass 1 to search the whole curve).
///
/// When the baseline is `paper_final` episodes long and the candidate shorter, the candidate is
/// also searched for the baseline's `paper_final`-episode value ([`FinalTarget`]): the paper's
/// own measurement, which a short candidate can meet or not.
pub fn sample_efficiency(
    candidate: &[f64],
    baseline: &[f64],
    paper_final: usize,
    full_window: usize,
) -> Result<SampleEfficiency, AggregateError> {
    if candidate.is_empty() {
        return Err(AggregateError::EmptyCurve { run: 0 });
    }
    if baseline.is_empty() {
        return Err(AggregateError::EmptyCurve { run: 1 });
    }
    check_finite(0, candidate)?;
    check_finite(1, baseline)?;
    let reference_episodes = paper_final.min(baseline.len()).min(candidate.len());
    let target_value = baseline[reference_episodes - 1];
    let skip = full_window.saturating_sub(1).min(candidate.len());
    let crossing = |target: f64| first_crossing(&candidate[skip..], target).map(|i| skip + i + 1);
    let crossing_episodes = crossing(target_value);
    let at_baseline_final = (reference_episodes < paper_final && baseline.len() >= paper_final)
        .then(|| {
            let target_value = baseline[paper_final - 1];
            let crossing_episodes = crossing(target_value);
            FinalTarget {
                target_value,
                crossing_episodes,
                ratio: crossing_episodes.map(|c| paper_final as f64 / c as f64),
            }
        });
    Ok(SampleEfficiency {
        reference_episodes,
        at_paper_length: reference_episodes == paper_final,
        target_value,
        crossing_episodes,
        ratio: crossing_episodes.map(|c| reference_episodes as f64 / c as f64),
        candidate_episodes: candidate.len(),
        at_baseline_final,
    })
}

/// The outcome counts of one run's deterministic evaluation at one checkpoint.
///
/// For navigation an episode fails by a collision, by not covering all landmarks, or both
/// (SPEC §2); for predator-prey only `successes` is meaningful and the breakdown is `None`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EvalCounts {
    /// Number of evaluation episodes.
    pub episodes: u32,
    /// Successful episodes (navigation: covered and no collision; tag: prey caught).
    pub successes: u32,
    /// Navigation failure breakdown; `None` for predator-prey.
    pub failures: Option<FailureCounts>,
}

/// Navigation failures by cause; the three counts partition the failed episodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FailureCounts {
    /// Covered all landmarks at some step, but collided.
    pub collision_only: u32,
    /// No collision, but never covered all landmarks at once.
    pub uncovered_only: u32,
    /// Collided and never covered.
    pub both: u32,
}

impl FailureCounts {
    /// Total failed episodes.
    pub fn total(&self) -> u32 {
        self.collision_only + self.uncovered_only + self.both
    }
}

/// Resamples of [`bootstrap_mean_ci`] in the report: enough that the interval's bounds move by
/// well under a tenth of a percentage point between generator seeds.
pub const BOOTSTRAP_RESAMPLES: usize = 20_000;
/// The report's generator seed for every bootstrap (a report is deterministic).
pub const BOOTSTRAP_SEED: u64 = 20_211_129;

/// The percentile-bootstrap confidence interval of the mean of `values` at `level` (0.95 for a
/// 95 % interval): `resamples` draws of `values.len()` values with replacement from a generator
/// seeded `seed`, and the `(1 − level)/2` and `(1 + level)/2` quantiles of their means (the
/// order statistics at those fractions, interpolated linearly). `None` for fewer than two
/// values, where there is no spread to resample, or for a non-finite value.
pub fn bootstrap_mean_ci(
    values: &[f64],
    level: f64,
    resamples: usize,
    seed: u64,
) -> Option<(f64, f64)> {
    if values.len() < 2 || resamples == 0 || values.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let n = values.len();
    let mut means: Vec<f64> = resampled_runs(n, resamples, seed)
        .iter()
        .map(|pick| pick.iter().map(|&r| values[r]).sum::<f64>() / n as f64)
        .collect();
    Some(percentile_interval(&mut means, level))
}

/// Resamples over fewer runs than this are not drawn: there is no spread between runs.
const MIN_BOOTSTRAP_RUNS: usize = 2;

/// Resamples for the curve-valued bootstraps (Fig. 3's band, the sample-efficiency ratio):
/// each one averages whole curves, so fewer draws than [`BOOTSTRAP_RESAMPLES`] keep a report
/// of 5000-episode curves within about a second.
pub const CURVE_BOOTSTRAP_RESAMPLES: usize = 2_000;

/// `resamples` draws of `n` run indices with replacement from a generator seeded `seed`.
///
/// Curve-valued statistics resample whole runs, the same draw for every episode, so that a
/// resample is a set of runs (an episode-by-episode resampling would mix runs within a curve).
fn resampled_runs(n: usize, resamples: usize, seed: u64) -> Vec<Vec<usize>> {
    use crate::rng::Draws;
    use rand_core::SeedableRng;
    let mut rng = crate::rng::Rng::seed_from_u64(seed);
    (0..resamples)
        .map(|_| (0..n).map(|_| rng.index(n)).collect())
        .collect()
}

/// The `(1 − level)/2` and `(1 + level)/2` quantiles of `values` (sorted in place): the order
/// statistics at those fractions, interpolated linearly. `values` must not be empty.
fn percentile_interval(values: &mut [f64], level: f64) -> (f64, f64) {
    values.sort_by(f64::total_cmp);
    let quantile = |q: f64| {
        let at = q * (values.len() - 1) as f64;
        let (lo, frac) = (at.floor() as usize, at - at.floor());
        let hi = (lo + 1).min(values.len() - 1);
        values[lo] + frac * (values[hi] - values[lo])
    };
    (quantile((1.0 - level) / 2.0), quantile((1.0 + level) / 2.0))
}

/// The mean over the runs `pick` of `curves`, over the first `len` episodes.
fn mean_curve(curves: &[Vec<f64>], pick: &[usize], len: usize, out: &mut Vec<f64>) {
    out.clear();
    out.resize(len, 0.0);
    for &r in pick {
        for (o, v) in out.iter_mut().zip(&curves[r][..len]) {
            *o += v;
        }
    }
    let n = pick.len() as f64;
    for o in out.iter_mut() {
        *o /= n;
    }
}

/// Fig. 3's band: at every episode that all runs have, the percentile-bootstrap interval at
/// `level` of the mean over runs, resampling whole runs (the same draw of runs for every episode). `None` for fewer
/// than two runs, an empty curve or a non-finite value.
pub fn bootstrap_curve_band(
    curves: &[Vec<f64>],
    level: f64,
    resamples: usize,
    seed: u64,
) -> Option<Vec<(f64, f64)>> {
    let len = curves.iter().map(Vec::len).min()?;
    if curves.len() < MIN_BOOTSTRAP_RUNS
        || len == 0
        || resamples == 0
        || curves.iter().flatten().any(|v| !v.is_finite())
    {
        return None;
    }
    let picks = resampled_runs(curves.len(), resamples, seed);
    let n = curves.len() as f64;
    let mut column = vec![0.0; resamples];
    let band = (0..len)
        .map(|i| {
            for (c, pick) in column.iter_mut().zip(&picks) {
                *c = pick.iter().map(|&r| curves[r][i]).sum::<f64>() / n;
            }
            percentile_interval(&mut column, level)
        })
        .collect();
    Some(band)
}

/// A bootstrap interval of a sample-efficiency ratio.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RatioInterval {
    /// The percentile interval. Resamples in which the candidate never reaches the target count
    /// as ratio 0, below every reached ratio, so a lower edge of 0 says "may never reach it".
    pub ci: (f64, f64),
    /// Fraction of the resamples in which the candidate never reaches the target.
    pub unreached: f64,
}

/// Intervals of the ratios of [`sample_efficiency`], over resamples of both groups' runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EfficiencyInterval {
    /// Of [`SampleEfficiency::ratio`].
    pub ratio: RatioInterval,
    /// Of [`FinalTarget::ratio`], when the point estimate has that comparison.
    pub at_baseline_final: Option<RatioInterval>,
}

/// The percentile-bootstrap interval at `level` of the sample-efficiency ratios: each resample
/// draws the candidate's runs and, independently, the baseline's runs with replacement, averages
/// each group's (smoothed) curves over the group's common length, and applies
/// [`sample_efficiency`] to the two means. `None` unless at least one group has two runs or more
/// (with one run each there is no spread to resample), or when a curve is unusable.
pub fn sample_efficiency_ci(
    candidates: &[Vec<f64>],
    baselines: &[Vec<f64>],
    paper_final: usize,
    full_window: usize,
    level: f64,
    resamples: usize,
    seed: u64,
) -> Option<EfficiencyInterval> {
    let cand_len = candidates.iter().map(Vec::len).min()?;
    let base_len = baselines.iter().map(Vec::len).min()?;
    if candidates.len().max(baselines.len()) < MIN_BOOTSTRAP_RUNS || resamples == 0 {
        return None;
    }
    // One generator per group, so adding runs to one group does not reshuffle the other's.
    let cand_picks = resampled_runs(candidates.len(), resamples, seed);
    let base_picks = resampled_runs(baselines.len(), resamples, seed ^ 0xBA5E_11FE);
    let (mut cand, mut base) = (Vec::new(), Vec::new());
    let mut ratios = Vec::with_capacity(resamples);
    let mut final_ratios = Vec::with_capacity(resamples);
    for (cp, bp) in cand_picks.iter().zip(&base_picks) {
        mean_curve(candidates, cp, cand_len, &mut cand);
        mean_curve(baselines, bp, base_len, &mut base);
        let e = sample_efficiency(&cand, &base, paper_final, full_window).ok()?;
        ratios.push(e.ratio);
        if let Some(f) = e.at_baseline_final {
            final_ratios.push(f.ratio);
        }
    }
    let interval = |ratios: &[Option<f64>]| {
        let unreached = ratios.iter().filter(|r| r.is_none()).count();
        let mut values: Vec<f64> = ratios.iter().map(|r| r.unwrap_or(0.0)).collect();
        RatioInterval {
            ci: percentile_interval(&mut values, level),
            unreached: unreached as f64 / ratios.len() as f64,
        }
    };
    Some(EfficiencyInterval {
        ratio: interval(&ratios),
        // Whether this comparison exists depends only on the lengths, the same in every resample.
        at_baseline_final: (final_ratios.len() == resamples).then(|| interval(&final_ratios)),
    })
}

/// One cell of Table 1: the success rate over runs at one checkpoint.
#[derive(Debug, Clone, PartialEq)]
pub struct SuccessCell {
    /// Runs that have an evaluation at this checkpoint.
    pub runs: usize,
    /// Mean over runs of each run's success fraction (0..1).
    pub rate: f64,
    /// Each run's success fraction, in the order of the input.
    pub per_run: Vec<f64>,
    /// 95 % percentile-bootstrap interval of the mean over runs ([`bootstrap_mean_ci`] with
    /// [`BOOTSTRAP_RESAMPLES`] and [`BOOTSTRAP_SEED`]); `None` with one run.
    pub ci95: Option<(f64, f64)>,
    /// Standard error over runs of the success fraction; `None` with one run.
    pub sem: Option<f64>,
    /// Total evaluation episodes pooled.
    pub episodes: u32,
    /// Failure causes as fractions of all pooled failed episodes, in the order
    /// (collision only, not covered only, both); `None` for tag or when nothing failed.
    pub failure_fractions: Option<[f64; 3]>,
}

/// Why evaluation counts cannot be combined.
#[derive(Debug, Error, PartialEq)]
pub enum CountsError {
    /// A run reported zero evaluation episodes.
    #[error("run {run} has zero evaluation episodes")]
    NoEpisodes {
        /// Index of the run in the input.
        run: usize,
    },
    /// The counts of a run do not add up.
    #[error("run {run}: {successes} successes + {failures} failures != {episodes} episodes")]
    Inconsistent {
        /// Index of the run in the input.
        run: usize,
        /// Reported successes.
        successes: u32,
        /// Reported failures (sum of the breakdown).
        failures: u32,
        /// Reported episodes.
        episodes: u32,
    },
    /// Nothing to combine.
    #[error("no runs evaluated at this checkpoint")]
    NoRuns,
}

/// Combines the evaluations of several runs at one checkpoint into a Table 1 cell.
///
/// The rate is the mean of per-run rates (with equal episode counts this equals the pooled rate);
/// the failure breakdown pools the failed episodes of all runs, as the paper's single percentages
/// do.
pub fn success_cell(per_run: &[EvalCounts]) -> Result<SuccessCell, CountsError> {
    if per_run.is_empty() {
        return Err(CountsError::NoRuns);
    }
    let mut rates = Vec::with_capacity(per_run.len());
    let mut pooled = FailureCounts::default();
    let mut any_breakdown = false;
    let mut episodes = 0u32;
    for (run, c) in per_run.iter().enumerate() {
        if c.episodes == 0 {
            return Err(CountsError::NoEpisodes { run });
        }
        if let Some(f) = c.failures {
            if c.successes + f.total() != c.episodes {
                return Err(CountsError::Inconsistent {
                    run,
                    successes: c.successes,
                    failures: f.total(),
                    episodes: c.episodes,
                });
            }
            pooled.collision_only += f.collision_only;
            pooled.uncovered_only += f.uncovered_only;
            pooled.both += f.both;
            any_breakdown = true;
        } else if c.successes > c.episodes {
            return Err(CountsError::Inconsistent {
                run,
                successes: c.successes,
                failures: 0,
                episodes: c.episodes,
            });
        }
        episodes += c.episodes;
        rates.push(f64::from(c.successes) / f64::from(c.episodes));
    }
    let failed = pooled.total();
    let failure_fractions = (any_breakdown && failed > 0).then(|| {
        let f = f64::from(failed);
        [
            f64::from(pooled.collision_only) / f,
            f64::from(pooled.uncovered_only) / f,
            f64::from(pooled.both) / f,
        ]
    });
    Ok(SuccessCell {
        runs: per_run.len(),
        rate: mean(&rates).unwrap_or(f64::NAN),
        ci95: bootstrap_mean_ci(&rates, 0.95, BOOTSTRAP_RESAMPLES, BOOTSTRAP_SEED),
        sem: standard_error(&rates),
        episodes,
        failure_fractions,
        per_run: rates,
    })
}

fn check_finite(run: usize, values: &[f64]) -> Result<(), AggregateError> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(AggregateError::NonFinite { run, index }),
        None => Ok(()),
    }
}

/// Summary statistics of one sample: size, mean and sample standard deviation (`n − 1`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleSummary {
    /// Number of values.
    pub n: u64,
    /// Mean.
    pub mean: f64,
    /// Sample standard deviation (divisor `n − 1`); 0 for a single value.
    pub std: f64,
}

impl SampleSummary {
    /// `2 · std / √n`, the "± 2 × standard error" of Table 3.
    pub fn two_standard_errors(&self) -> f64 {
        2.0 * self.std / (self.n as f64).sqrt()
    }
}

/// The summary of the union of several samples, from their summaries alone.
///
/// With `N = Σ nᵢ` and `m = Σ nᵢ mᵢ / N`, the pooled sample variance is
/// `(Σ (nᵢ − 1) sᵢ² + Σ nᵢ (mᵢ − m)²) / (N − 1)`, exactly what the concatenated values give.
pub fn pool_samples(parts: &[SampleSummary]) -> Option<SampleSummary> {
    let n: u64 = parts.iter().map(|p| p.n).sum();
    if n == 0 {
        return None;
    }
    let nf = n as f64;
    let m = parts.iter().map(|p| p.n as f64 * p.mean).sum::<f64>() / nf;
    let within: f64 = parts
        .iter()
        .map(|p| p.n.saturating_sub(1) as f64 * p.std * p.std)
        .sum();
    let between: f64 = parts
        .iter()
        .map(|p| p.n as f64 * (p.mean - m) * (p.mean - m))
        .sum();
    let std = if n > 1 {
        ((within + between) / (nf - 1.0)).sqrt()
    } else {
        0.0
    };
    Some(SampleSummary { n, mean: m, std })
}

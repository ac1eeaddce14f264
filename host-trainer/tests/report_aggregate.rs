//! The aggregation arithmetic against values worked out by hand (in the comments).

use host_trainer::lab::experiments::aggregate::{
    bootstrap_curve_band, bootstrap_mean_ci, mean, mean_with_sem, pool_samples, sample_efficiency,
    sample_efficiency_ci, sample_std, standard_error, success_cell, trailing_moving_average,
    AggregateError, CountsError, EvalCounts, FailureCounts, SampleSummary, PAPER_WINDOW,
};

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-9
}

fn assert_all_close(got: &[f64], want: &[f64]) {
    assert_eq!(got.len(), want.len(), "lengths differ: {got:?} vs {want:?}");
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(close(*g, *w), "index {i}: got {g}, want {w}");
    }
}

#[test]
fn moving_average_uses_fewer_values_at_the_start() {
    // Window 3 over 1..5: [1], [1,2], [1,2,3], [2,3,4], [3,4,5].
    let out = trailing_moving_average(&[1.0, 2.0, 3.0, 4.0, 5.0], 3).unwrap();
    assert_all_close(&out, &[1.0, 1.5, 2.0, 3.0, 4.0]);
}

#[test]
fn moving_average_over_201_episodes_of_a_ramp() {
    // values[i] = i. While i < 201 the window is [0, i] with mean i/2; afterwards it is
    // [i-200, i] with mean i-100.
    let ramp: Vec<f64> = (0..400).map(f64::from).collect();
    let out = trailing_moving_average(&ramp, PAPER_WINDOW).unwrap();
    assert_eq!(PAPER_WINDOW, 201);
    assert!(close(out[0], 0.0));
    assert!(close(out[100], 50.0));
    assert!(close(out[200], 100.0));
    assert!(close(out[201], 101.0));
    assert!(close(out[399], 299.0));
}

#[test]
fn moving_average_rejects_zero_window_and_nan() {
    assert_eq!(
        trailing_moving_average(&[1.0], 0),
        Err(AggregateError::ZeroWindow)
    );
    assert_eq!(
        trailing_moving_average(&[1.0, f64::NAN], 3),
        Err(AggregateError::NonFinite { run: 0, index: 1 })
    );
}

#[test]
fn standard_error_uses_the_sample_std() {
    // [2, 4, 9]: mean 5, squared deviations 9 + 1 + 16 = 26. Sample variance 26/2 = 13, so the
    // SEM is sqrt(13)/sqrt(3) = 2.0817; the population version would be sqrt(26/3)/sqrt(3).
    let xs = [2.0, 4.0, 9.0];
    assert!(close(sample_std(&xs).unwrap(), 13f64.sqrt()));
    assert!(close(standard_error(&xs).unwrap(), (13.0f64 / 3.0).sqrt()));
    assert!(!close(
        standard_error(&xs).unwrap(),
        (26.0f64 / 3.0).sqrt() / 3f64.sqrt()
    ));
    assert_eq!(standard_error(&[1.0]), None);
}

#[test]
fn mean_over_seeds_with_band_over_the_common_length() {
    // Episode 0: [1, 3] → mean 2, SEM sqrt(2)/sqrt(2) = 1. Episode 1: [2, 6] → 4, sample std
    // sqrt(8), SEM 2. The third run value (7) exists only in the first curve and is left out.
    let band = mean_with_sem(&[vec![1.0, 2.0, 7.0], vec![3.0, 6.0]]).unwrap();
    assert_all_close(&band.mean, &[2.0, 4.0]);
    assert_all_close(band.sem.as_ref().unwrap(), &[1.0, 2.0]);
    assert_eq!(band.run_lengths, vec![3, 2]);
    assert!(band.truncated());
    assert_eq!(band.common_length(), 2);

    let single = mean_with_sem(&[vec![5.0, 6.0]]).unwrap();
    assert_eq!(single.sem, None, "one run has no standard error");
    assert!(!single.truncated());
    assert_eq!(mean_with_sem(&[]), Err(AggregateError::NoRuns));
    assert_eq!(
        mean_with_sem(&[vec![1.0], vec![]]),
        Err(AggregateError::EmptyCurve { run: 1 })
    );
}

#[test]
fn crossing_and_ratio() {
    let candidate = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0];
    let baseline = [0.0, 0.5, 1.0, 1.5, 2.5, 3.0];
    // Both curves have 6 episodes (< 5000), so the baseline is read after 6: value 3.0. The
    // candidate first reaches 3.0 at index 3 = after 4 episodes; ratio 6/4.
    let r = sample_efficiency(&candidate, &baseline, 5000, 1).unwrap();
    assert_eq!(r.reference_episodes, 6);
    assert!(!r.at_paper_length);
    assert!(close(r.target_value, 3.0));
    assert_eq!(r.crossing_episodes, Some(4));
    assert!(close(r.ratio.unwrap(), 1.5));
    // With the "paper length" at 5: baseline after 5 episodes = 2.5; candidate reaches 2.5 at
    // index 3 (value 3.0) → 4 episodes; ratio 5/4.
    let r = sample_efficiency(&candidate, &baseline, 5, 1).unwrap();
    assert!(r.at_paper_length);
    assert_eq!(r.crossing_episodes, Some(4));
    assert!(close(r.ratio.unwrap(), 1.25));
}

#[test]
fn crossing_with_negative_returns_and_never_reached() {
    // Navigation-like returns: baseline final −120; −121 does not reach it, −119 does.
    let r = sample_efficiency(
        &[-190.0, -150.0, -121.0, -119.0],
        &[-190.0, -180.0, -170.0, -120.0],
        5000,
        1,
    )
    .unwrap();
    assert_eq!(r.crossing_episodes, Some(4));
    assert!(close(r.ratio.unwrap(), 1.0));
    let r = sample_efficiency(&[-190.0, -150.0], &[-100.0, -100.0], 5000, 1).unwrap();
    assert_eq!(r.crossing_episodes, None);
    assert_eq!(r.ratio, None);
}

#[test]
fn shorter_candidate_reads_the_baseline_at_the_last_common_episode() {
    // Baseline 4 episodes [1,2,3,4], candidate 2 episodes [1.5, 2.5]: the baseline is read
    // after 2 episodes (value 2), which the candidate reaches at index 1 → ratio 2/2.
    let r = sample_efficiency(&[1.5, 2.5], &[1.0, 2.0, 3.0, 4.0], 5000, 1).unwrap();
    assert_eq!(r.reference_episodes, 2);
    assert!(close(r.target_value, 2.0));
    assert_eq!(r.crossing_episodes, Some(2));
}

#[test]
fn shorter_candidate_is_also_searched_for_the_baselines_final_value() {
    // Paper length 4: baseline [1,2,3,4] is complete, candidate [1.5, 2.5, 4.5] is not. Main
    // comparison at the last common episode 3: target 3.0, reached after 3 episodes (4.5 ≥ 3).
    // The paper's own: baseline after 4 episodes = 4.0, first reached by 4.5 after 3 episodes;
    // ratio 4/3.
    let r = sample_efficiency(&[1.5, 2.5, 4.5], &[1.0, 2.0, 3.0, 4.0], 4, 1).unwrap();
    assert_eq!(r.reference_episodes, 3);
    let f = r
        .at_baseline_final
        .expect("baseline is complete, candidate short");
    assert!(close(f.target_value, 4.0));
    assert_eq!(f.crossing_episodes, Some(3));
    assert!(close(f.ratio.unwrap(), 4.0 / 3.0));
    // A candidate that stays below the final value: not reached, no ratio.
    let r = sample_efficiency(&[1.5, 2.5, 3.5], &[1.0, 2.0, 3.0, 4.0], 4, 1).unwrap();
    let f = r.at_baseline_final.unwrap();
    assert_eq!((f.crossing_episodes, f.ratio), (None, None));
    // Not computed when the baseline itself is short, or both are complete.
    let r = sample_efficiency(&[1.5, 2.5], &[1.0, 2.0, 3.0], 4, 1).unwrap();
    assert!(r.at_baseline_final.is_none());
    let r = sample_efficiency(&[1.0, 2.0, 3.0, 4.0], &[1.0, 2.0, 3.0, 4.0], 4, 1).unwrap();
    assert!(r.at_paper_length && r.at_baseline_final.is_none());
}

#[test]
fn crossings_before_the_first_full_window_do_not_count() {
    // Window 3: the candidate's first two values are means over 1 and 2 episodes. Value 9.0 at
    // index 0 (one lucky warm-up episode) must not count; the first full-window value that
    // reaches the baseline's 4.0 is index 4 (value 4.5) → after 5 episodes; ratio 6/5.
    let candidate = [9.0, 5.0, 1.0, 2.0, 4.5, 6.0];
    let baseline = [0.0, 1.0, 2.0, 3.0, 3.5, 4.0];
    let r = sample_efficiency(&candidate, &baseline, 5000, 3).unwrap();
    assert!(close(r.target_value, 4.0));
    assert_eq!(r.crossing_episodes, Some(5));
    assert!(close(r.ratio.unwrap(), 1.2));
    // Whole-curve search (window 1) takes the lucky first episode.
    let r = sample_efficiency(&candidate, &baseline, 5000, 1).unwrap();
    assert_eq!(r.crossing_episodes, Some(1));
    // A candidate shorter than the window has no full-window value at all.
    let r = sample_efficiency(&[9.0, 9.0], &[0.0, 1.0], 5000, 3).unwrap();
    assert_eq!(r.crossing_episodes, None);
}

#[test]
fn success_cell_with_failure_breakdown() {
    let a = EvalCounts {
        episodes: 250,
        successes: 10,
        failures: Some(FailureCounts {
            collision_only: 100,
            uncovered_only: 90,
            both: 50,
        }),
    };
    let b = EvalCounts {
        episodes: 250,
        successes: 30,
        failures: Some(FailureCounts {
            collision_only: 120,
            uncovered_only: 60,
            both: 40,
        }),
    };
    // Rates 0.04 and 0.12: mean 0.08, deviations ±0.04, sample variance 0.0032, SEM
    // sqrt(0.0032)/sqrt(2) = 0.04. Failures pooled: 220 + 150 + 90 = 460.
    let c = success_cell(&[a, b]).unwrap();
    assert_eq!(c.runs, 2);
    assert_eq!(c.episodes, 500);
    assert!(close(c.rate, 0.08));
    assert!(close(c.sem.unwrap(), 0.04));
    let f = c.failure_fractions.unwrap();
    assert_all_close(&f, &[220.0 / 460.0, 150.0 / 460.0, 90.0 / 460.0]);
}

#[test]
fn success_cell_for_tag_and_bad_counts() {
    let tag = EvalCounts {
        episodes: 250,
        successes: 180,
        failures: None,
    };
    let c = success_cell(&[tag]).unwrap();
    assert!(close(c.rate, 0.72));
    assert_eq!(c.sem, None);
    assert_eq!(c.failure_fractions, None);

    let wrong = EvalCounts {
        episodes: 250,
        successes: 10,
        failures: Some(FailureCounts {
            collision_only: 1,
            uncovered_only: 1,
            both: 1,
        }),
    };
    assert!(matches!(
        success_cell(&[wrong]),
        Err(CountsError::Inconsistent { run: 0, .. })
    ));
    let empty = EvalCounts {
        episodes: 0,
        successes: 0,
        failures: None,
    };
    assert_eq!(
        success_cell(&[tag, empty]),
        Err(CountsError::NoEpisodes { run: 1 })
    );
    assert_eq!(success_cell(&[]), Err(CountsError::NoRuns));
}

#[test]
fn pooled_summary_equals_the_summary_of_the_union() {
    let a = [1.0, 2.0, 3.0];
    let b = [5.0, 7.0];
    let summary = |xs: &[f64]| SampleSummary {
        n: xs.len() as u64,
        mean: xs.iter().sum::<f64>() / xs.len() as f64,
        std: sample_std(xs).unwrap(),
    };
    // The union [1,2,3,5,7]: mean 3.6, squared deviations 6.76+2.56+0.36+1.96+11.56 = 23.2,
    // sample variance 5.8.
    let pooled = pool_samples(&[summary(&a), summary(&b)]).unwrap();
    assert_eq!(pooled.n, 5);
    assert!(close(pooled.mean, 3.6));
    assert!(close(pooled.std, 5.8f64.sqrt()));
    assert!(close(
        pooled.two_standard_errors(),
        2.0 * 5.8f64.sqrt() / 5f64.sqrt()
    ));
    assert_eq!(pool_samples(&[]), None);
}

#[test]
fn bootstrap_interval_matches_the_exact_resampling_distribution() {
    // Five runs, one success rate of 1: a resample's mean is K/5 with K ~ Binomial(5, 1/5).
    // P(K = 0) = 0.328 > 2.5 %, so the lower bound is 0; P(K <= 2) = 0.942 and
    // P(K <= 3) = 0.993 straddle 97.5 %, so the upper bound is 3/5.
    let (lo, hi) = bootstrap_mean_ci(&[0.0, 0.0, 0.0, 0.0, 1.0], 0.95, 20_000, 7).unwrap();
    assert_eq!((lo, hi), (0.0, 0.6));
    // Identical values have no spread; the interval holds the mean and lies in the range.
    assert_eq!(
        bootstrap_mean_ci(&[0.3; 4], 0.95, 1000, 1),
        Some((0.3, 0.3))
    );
    let xs = [0.02, 0.11, 0.05, 0.19, 0.08];
    let (lo, hi) = bootstrap_mean_ci(&xs, 0.95, 20_000, 3).unwrap();
    let m = mean(&xs).unwrap();
    assert!(
        0.02 <= lo && lo < m && m < hi && hi <= 0.19,
        "{lo} {m} {hi}"
    );
    // Deterministic for a seed; nothing to resample from one value or a NaN.
    assert_eq!(
        bootstrap_mean_ci(&xs, 0.95, 500, 9),
        bootstrap_mean_ci(&xs, 0.95, 500, 9)
    );
    assert_eq!(bootstrap_mean_ci(&[0.5], 0.95, 500, 9), None);
    assert_eq!(bootstrap_mean_ci(&[0.5, f64::NAN], 0.95, 500, 9), None);
}

#[test]
fn curve_band_is_the_exact_resampling_interval_at_every_episode() {
    // Two runs: a resample is {a, a}, {a, b} or {b, b} with probabilities 1/4, 1/2, 1/4, so
    // the 2.5 % and 97.5 % quantiles of its mean are the lower and the upper run. Three runs:
    // P(all three draws are the lowest run) = 1/27 > 2.5 %, so again the band spans the runs.
    // The curves cross, so the lower edge switches runs half-way.
    let a: Vec<f64> = (0..40).map(|i| -50.0 + i as f64).collect();
    let b: Vec<f64> = (0..40).map(|i| -10.0 - i as f64).collect();
    let c: Vec<f64> = (0..40).map(|_| -30.0).collect();
    for curves in [
        vec![a.clone(), b.clone()],
        vec![a.clone(), b.clone(), c.clone()],
    ] {
        let band = bootstrap_curve_band(&curves, 0.95, 2000, 11).unwrap();
        assert_eq!(band.len(), 40);
        for (i, &(lo, hi)) in band.iter().enumerate() {
            let column: Vec<f64> = curves.iter().map(|r| r[i]).collect();
            let min = column.iter().copied().fold(f64::INFINITY, f64::min);
            let max = column.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            assert!(close(lo, min) && close(hi, max), "episode {i}: {lo} {hi}");
        }
    }
    // Whole runs are resampled, not episodes one by one: runs that differ by a constant offset
    // give a band of the same width at every episode.
    let base: Vec<f64> = (0..300).map(|i| (i as f64 * 0.07).sin() * 20.0).collect();
    let offsets = [0.0, 3.0, 4.5, 9.0, 10.0];
    let shifted: Vec<Vec<f64>> = offsets
        .iter()
        .map(|o| base.iter().map(|v| v + o).collect())
        .collect();
    let band = bootstrap_curve_band(&shifted, 0.95, 2000, 5).unwrap();
    let width0 = band[0].1 - band[0].0;
    assert!(width0 > 1.0, "{width0}");
    for &(lo, hi) in &band {
        assert!(((hi - lo) - width0).abs() < 1e-9, "{} vs {width0}", hi - lo);
    }
    // Longer runs are cut to the common length; one run, NaN or no resamples give no band.
    let longer = vec![a.clone(), b[..30].to_vec()];
    assert_eq!(
        bootstrap_curve_band(&longer, 0.95, 100, 1).unwrap().len(),
        30
    );
    assert_eq!(
        bootstrap_curve_band(std::slice::from_ref(&a), 0.95, 100, 1),
        None
    );
    let mut with_nan = b.clone();
    with_nan[7] = f64::NAN;
    assert_eq!(
        bootstrap_curve_band(&[a.clone(), with_nan], 0.95, 100, 1),
        None
    );
    assert_eq!(bootstrap_curve_band(&[a, b], 0.95, 0, 1), None);
}

#[test]
fn efficiency_interval_from_the_exact_resampling_distribution() {
    // The baseline's two runs are flat at -10 and -20; a resampled mean is -10, -15 or -20 with
    // probabilities 1/4, 1/2, 1/4. The candidate ramps as -40 + i/2, so it reaches -20 at index
    // 40 (41 episodes), -15 at index 50 and -10 at index 60 (61 episodes). Read at episode 100:
    // ratios 100/41 (1/4), 100/51 (1/2), 100/61 (1/4), so the 95 % interval is 100/61..100/41.
    let candidate: Vec<f64> = (0..100).map(|i| -40.0 + 0.5 * i as f64).collect();
    let baselines = vec![vec![-10.0; 100], vec![-20.0; 100]];
    let ci = sample_efficiency_ci(
        std::slice::from_ref(&candidate),
        &baselines,
        100,
        1,
        0.95,
        2000,
        3,
    )
    .unwrap();
    assert!(close(ci.ratio.ci.0, 100.0 / 61.0), "{:?}", ci.ratio);
    assert!(close(ci.ratio.ci.1, 100.0 / 41.0), "{:?}", ci.ratio);
    assert_eq!(ci.ratio.unreached, 0.0);
    assert_eq!(
        ci.at_baseline_final, None,
        "both curves have the paper's length"
    );
    // A run flat at +100 is never reached, nor is the mixed mean +40: 3/4 of the resamples
    // count as ratio 0 and the upper edge is 100/41. (Binomial(2000, 3/4): sd 0.01.)
    let baselines = vec![vec![100.0; 100], vec![-20.0; 100]];
    let ci = sample_efficiency_ci(
        std::slice::from_ref(&candidate),
        &baselines,
        100,
        1,
        0.95,
        2000,
        3,
    )
    .unwrap();
    assert!((ci.ratio.unreached - 0.75).abs() < 0.05, "{:?}", ci.ratio);
    assert_eq!(ci.ratio.ci.0, 0.0);
    assert!(close(ci.ratio.ci.1, 100.0 / 41.0), "{:?}", ci.ratio);
    // A shorter candidate: the paper-length comparison gets its own interval. The candidate has
    // 80 episodes, the baseline 100: the main ratio reads the baseline at 80 (flat, same values)
    // and the final one at 100, giving 80/.. and 100/.. of the same crossings.
    let baselines = vec![vec![-10.0; 100], vec![-20.0; 100]];
    let ci = sample_efficiency_ci(
        &[candidate[..80].to_vec()],
        &baselines,
        100,
        1,
        0.95,
        2000,
        3,
    )
    .unwrap();
    assert!(close(ci.ratio.ci.0, 80.0 / 61.0) && close(ci.ratio.ci.1, 80.0 / 41.0));
    let f = ci.at_baseline_final.unwrap();
    assert!(
        close(f.ci.0, 100.0 / 61.0) && close(f.ci.1, 100.0 / 41.0),
        "{f:?}"
    );
    // One run on each side: nothing to resample.
    assert_eq!(
        sample_efficiency_ci(
            std::slice::from_ref(&candidate),
            &[vec![-10.0; 100]],
            100,
            1,
            0.95,
            2000,
            3
        ),
        None
    );
}

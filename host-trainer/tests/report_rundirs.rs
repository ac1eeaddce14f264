//! The report end to end on small hand-made run directories; every expected number is worked
//! out by hand in the comments.

use std::path::{Path, PathBuf};

use host_trainer::config::{Algo, ScenarioName};
use host_trainer::lab::experiments::report::{self, Provenance};
use host_trainer::lab::experiments::rundir;

mod common;
use common::scratch;

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-9
}

struct HandRun<'a> {
    name: &'a str,
    scenario: &'a str,
    algo: &'a str,
    grad_steps: u32,
    seed: u64,
    planned: u64,
    returns: Vec<f64>,
    checkpoints: Vec<u64>,
    /// (checkpoint episodes, episodes, successes, Some([collision only, uncovered only, both]))
    evals: Vec<(u64, u32, u32, Option<[u32; 3]>)>,
    /// (checkpoint episodes, r2 reward, r2 obs mean)
    model: Vec<(u64, f64, f64)>,
}

fn write_run(root: &Path, r: &HandRun) -> PathBuf {
    let dir = root.join(r.name);
    std::fs::create_dir_all(dir.join(rundir::CHECKPOINT_DIR)).unwrap();
    std::fs::write(
        dir.join(rundir::CONFIG_FILE),
        format!(
            "scenario = \"{}\"\nalgo = \"{}\"\ngrad_steps = {}\nseed = {}\nepisodes = {}\n",
            r.scenario, r.algo, r.grad_steps, r.seed, r.planned
        ),
    )
    .unwrap();
    let mut metrics = String::new();
    for (e, v) in r.returns.iter().enumerate() {
        let model = match r.model.iter().find(|m| m.0 == e as u64) {
            Some((_, rew, obs)) => {
                format!(",\"model/r2_reward\":{rew},\"model/r2_obs_mean\":{obs}")
            }
            None => ",\"model/r2_reward\":null".to_owned(),
        };
        metrics += &format!(
            "{{\"episode\":{e},\"env_steps\":{},\"charts/episodic_return\":{v},\"charts/alpha_0\":0.5{model}}}\n",
            (e + 1) * 25
        );
    }
    std::fs::write(dir.join(rundir::METRICS_FILE), metrics).unwrap();
    for c in &r.checkpoints {
        std::fs::write(
            dir.join(rundir::CHECKPOINT_DIR)
                .join(format!("ep_{c:06}.ckpt")),
            b"",
        )
        .unwrap();
    }
    std::fs::create_dir_all(dir.join(rundir::EVAL_DIR)).unwrap();
    for (c, episodes, successes, failures) in &r.evals {
        // The JSON form of `eval::EvalReport`: a rate and fractions of the failed episodes.
        let nav = match failures {
            Some([a, b, both]) => {
                let failed = a + b + both;
                let frac = |k: u32| f64::from(k) / f64::from(failed);
                format!(
                    "{{\"failed\":{failed},\"collision_only\":{},\"not_covered_only\":{},\"both\":{}}}",
                    frac(*a),
                    frac(*b),
                    frac(*both)
                )
            }
            None => "null".to_owned(),
        };
        std::fs::write(
            dir.join(rundir::EVAL_DIR).join(format!("ep_{c:06}_seed_1000000.json")),
            format!(
                "{{\"scenario\":\"{}\",\"checkpoint_episode\":{c},\"seed\":1000000,\"episodes\":{episodes},\"success_rate\":{},\"mean_return\":-1.0,\"nav_failures\":{nav}}}",
                r.scenario,
                f64::from(*successes) / f64::from(*episodes)
            ),
        )
        .unwrap();
    }
    dir
}

/// MAMBPO's return steps from −200 to −100 at episode 300.
fn step_returns(len: usize) -> Vec<f64> {
    (0..len)
        .map(|i| if i < 300 { -200.0 } else { -100.0 })
        .collect()
}

fn navigation_runs(root: &Path) {
    let every_250 = |upto: u64| (1..=upto / 250).map(|j| j * 250).collect::<Vec<_>>();
    write_run(
        root,
        &HandRun {
            name: "spread-masac-g1-s0",
            scenario: "simple_spread",
            algo: "masac",
            grad_steps: 1,
            seed: 0,
            planned: 1250,
            returns: vec![-150.0; 1250],
            checkpoints: every_250(1250),
            evals: vec![(1250, 250, 5, Some([100, 100, 45]))],
            model: vec![],
        },
    );
    write_run(
        root,
        &HandRun {
            name: "spread-masac-g1-s1",
            scenario: "simple_spread",
            algo: "masac",
            grad_steps: 1,
            seed: 1,
            planned: 1250,
            returns: vec![-140.0; 1250],
            checkpoints: every_250(1250),
            evals: vec![(1250, 250, 15, Some([120, 80, 35]))],
            model: vec![],
        },
    );
    write_run(
        root,
        &HandRun {
            name: "spread-mambpo-g10-s0",
            scenario: "simple_spread",
            algo: "mambpo",
            grad_steps: 10,
            seed: 0,
            planned: 1250,
            returns: step_returns(1250),
            checkpoints: every_250(1250),
            evals: vec![(1250, 250, 50, Some([100, 60, 40]))],
            model: vec![(250, 0.5, 0.2), (500, 0.9, 0.6)],
        },
    );
    // Interrupted after 1000 of 1250 episodes: no checkpoint or evaluation at 1250.
    write_run(
        root,
        &HandRun {
            name: "spread-mambpo-g10-s1",
            scenario: "simple_spread",
            algo: "mambpo",
            grad_steps: 10,
            seed: 1,
            planned: 1250,
            returns: step_returns(1000),
            checkpoints: every_250(1000),
            evals: vec![],
            model: vec![(250, 0.7, 0.4)],
        },
    );
}

#[test]
fn navigation_report_by_hand() {
    let root = scratch("report-nav");
    navigation_runs(&root);
    // Fresh evaluations of the two MASAC runs at 1250: 30 and 50 successes in 1000 episodes.
    for (run, successes, seed) in [
        ("spread-masac-g1-s0", 30, 17),
        ("spread-masac-g1-s1", 50, 18),
    ] {
        let dir = rundir::fresh_eval_dir(&root.join(run));
        std::fs::create_dir_all(&dir).unwrap();
        let failed = 1000 - successes;
        std::fs::write(
            dir.join(format!("ep_001250_seed_{seed}.json")),
            format!(
                "{{\"scenario\":\"simple_spread\",\"checkpoint_episode\":1250,\"seed\":{seed},\"episodes\":1000,\"success_rate\":{},\"mean_return\":-1.0,\"nav_failures\":{{\"failed\":{failed},\"collision_only\":1.0,\"not_covered_only\":0.0,\"both\":0.0}}}}",
                f64::from(successes) / 1000.0
            ),
        )
        .unwrap();
    }
    let dirs = rundir::expand_run_dirs(std::slice::from_ref(&root)).unwrap();
    assert_eq!(dirs.len(), 4);
    let runs: Vec<_> = dirs.iter().map(|d| rundir::load(d).unwrap()).collect();
    let r = report::build(runs).unwrap();

    // Groups sorted MAMBPO first; MAMBPO's mean covers the 1000 episodes both runs have.
    assert_eq!(r.groups.len(), 2);
    let mambpo = &r.groups[0];
    assert_eq!((mambpo.key.algo, mambpo.key.grad_steps), (Algo::Mambpo, 10));
    assert_eq!(mambpo.smoothed.run_lengths, vec![1250, 1000]);
    assert_eq!(mambpo.smoothed.common_length(), 1000);
    // Both runs are identical over their common part, so the band is zero.
    assert!(mambpo
        .smoothed
        .sem
        .as_ref()
        .unwrap()
        .iter()
        .all(|s| *s == 0.0));
    // MASAC: constant −150 and −140 → mean −145; sample std sqrt(50), SEM sqrt(50)/sqrt(2) = 5.
    let masac = &r.groups[1];
    assert!(close(masac.smoothed.mean[1249], -145.0));
    assert!(close(masac.smoothed.sem.as_ref().unwrap()[1249], 5.0));

    // Threshold: MASAC is read after min(5000, 1250, 1000) = 1000 episodes: −145. For i ≥ 300
    // the MAMBPO average over [i−200, i] is −200 + 100·(i−299)/201, which reaches −145 once
    // i − 299 ≥ 110.55, i.e. i = 410 → after 411 episodes; ratio 1000/411.
    assert_eq!(r.efficiency.len(), 1);
    let e = &r.efficiency[0].result;
    assert_eq!(e.reference_episodes, 1000);
    assert!(!e.at_paper_length);
    assert!(close(e.target_value, -145.0));
    assert_eq!(e.crossing_episodes, Some(411));
    assert!(close(e.ratio.unwrap(), 1000.0 / 411.0));
    // Its interval: MAMBPO's two runs are equal over the common part, so only MASAC's resample
    // matters: −150, −145 or −140 with probabilities 1/4, 1/2, 1/4. MAMBPO reaches −150 once
    // i − 299 ≥ 100.5 (401 episodes) and −140 once i − 299 ≥ 120.6 (421 episodes), so the 95 %
    // interval is 1000/421 .. 1000/401.
    let ci = r.efficiency[0].ci95.unwrap();
    assert!(close(ci.ratio.ci.0, 1000.0 / 421.0), "{ci:?}");
    assert!(close(ci.ratio.ci.1, 1000.0 / 401.0), "{ci:?}");
    assert_eq!(ci.ratio.unreached, 0.0);
    // Fig. 3's band for MASAC's two flat runs is the two runs themselves (a resample is one of
    // them twice with probability 1/2 in all, each at least 1/4 > 2.5 %); MAMBPO's equal runs
    // give a band of zero width.
    let band = masac.band95.as_ref().unwrap();
    assert_eq!(band.len(), 1250);
    assert!(band
        .iter()
        .all(|&(lo, hi)| close(lo, -150.0) && close(hi, -140.0)));
    let band = mambpo.band95.as_ref().unwrap();
    assert!(band
        .iter()
        .zip(&mambpo.smoothed.mean)
        .all(|(&(lo, hi), m)| close(lo, *m) && close(hi, *m)));

    // Table 1 at 1250: MASAC rates 0.02 and 0.06 → 0.04 ± 0.02; failures pooled
    // (220, 180, 80) of 480. MAMBPO: only seed 0 → 0.2 without SEM, seed 1 listed missing.
    let cell = |algo: Algo, episodes: u64| {
        r.table1
            .iter()
            .find(|t| t.key.algo == algo && t.episodes == episodes)
            .unwrap()
    };
    let m = cell(Algo::Masac, 1250).cell.clone().unwrap();
    assert!(close(m.rate, 0.04));
    assert!(close(m.sem.unwrap(), 0.02));
    let f = m.failure_fractions.unwrap();
    assert!(close(f[0], 220.0 / 480.0) && close(f[1], 180.0 / 480.0) && close(f[2], 80.0 / 480.0));
    let mb = cell(Algo::Mambpo, 1250);
    let c = mb.cell.clone().unwrap();
    assert_eq!(c.runs, 1);
    assert!(close(c.rate, 0.2));
    assert_eq!(c.sem, None);
    assert_eq!(mb.missing.len(), 1);
    assert!(
        mb.missing[0].contains("spread-mambpo-g10-s1"),
        "{:?}",
        mb.missing
    );
    // Nothing was trained to 2500 or 5000 episodes: those cells are empty, never extrapolated.
    assert!(cell(Algo::Masac, 2500).cell.is_none());
    assert_eq!(cell(Algo::Mambpo, 5000).missing.len(), 2);

    // Fig. 5: at 250 both runs (0.5, 0.7 → 0.6 ± 0.1), at 500 only seed 0.
    let (_, points) = &r.model_curves[0];
    assert_eq!(points.len(), 2);
    assert_eq!(points[0].runs, 2);
    assert!(close(points[0].r2_reward, 0.6));
    assert!(close(points[0].r2_reward_sem.unwrap(), 0.1));
    assert!(close(points[0].r2_obs_mean, 0.3));
    assert_eq!((points[1].episodes, points[1].runs), (500, 1));

    // Caveats are spelled out.
    let notes = r.notes.join("\n");
    assert!(notes.contains("spread-mambpo-g10-s1"), "{notes}");
    assert!(notes.contains("1000 episodes (last common"), "{notes}");

    // Files: figures, summary with the paper's values next to ours, JSON.
    let out = root.join("report");
    let written = report::write(&r, &out, &Provenance::default()).unwrap();
    let names: Vec<String> = written
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        names,
        [
            "fig3_spread.svg",
            "fig5_spread.svg",
            "SUMMARY.md",
            "report.json"
        ]
    );
    let md = std::fs::read_to_string(out.join("SUMMARY.md")).unwrap();
    assert!(
        md.contains("| 411 episodes | 2.43x | 2.38–2.49x | 2980 episodes, 1.7x | no |"),
        "{md}"
    );
    // Rates 2 % and 6 %: a resample's mean is 2, 4 or 6 % with probabilities 1/4, 1/2, 1/4,
    // so the 95 % interval is 2–6 %, and the paper's 0.3 % is outside it.
    // The fresh sets (30 and 50 of 1000): 4.0 % ± 1.0, interval 3–5 % by the same argument.
    assert!(
        md.contains(
            "4.0% ± 2.0 (n=2) | 2.0–6.0% | 0.3% | no | 4.0% ± 1.0 (n=2, 1000 ep/run) | 3.0–5.0% | no |"
        ),
        "{md}"
    );
    assert!(
        md.contains("| spread | MASAC (1 step) | 1250 (fresh) | spread-masac-g1-s0 3.0%, spread-masac-g1-s1 5.0% |"),
        "{md}"
    );
    let svg = std::fs::read_to_string(out.join("fig3_spread.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("MAMBPO (10 steps) (n=2)"));
    // MASAC's band is drawn (one shaded path from −140 down to −150), not only described.
    assert_eq!(svg.matches("fill-opacity=\"0.2\"").count(), 2, "{svg}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(json["efficiency"][0]["crossing_episodes"], 411);
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn predator_prey_catch_rate_has_no_breakdown() {
    let root = scratch("report-tag");
    for (seed, successes) in [(0u64, 180u32), (1, 200), (2, 220)] {
        write_run(
            &root,
            &HandRun {
                name: &format!("tag-masac-g1-s{seed}"),
                scenario: "simple_tag_coop",
                algo: "masac",
                grad_steps: 1,
                seed,
                planned: 250,
                returns: vec![10.0 * seed as f64; 250],
                checkpoints: vec![250],
                evals: vec![(1250, 250, successes, None)],
                model: vec![],
            },
        );
    }
    let runs: Vec<_> = rundir::expand_run_dirs(std::slice::from_ref(&root))
        .unwrap()
        .iter()
        .map(|d| rundir::load(d).unwrap())
        .collect();
    let r = report::build(runs).unwrap();
    assert_eq!(r.groups[0].key.scenario, ScenarioName::SimpleTagCoop);
    // Rates 0.72, 0.80, 0.88: mean 0.80, sample std 0.08, SEM 0.08/sqrt(3).
    let t = r.table1.iter().find(|t| t.episodes == 1250).unwrap();
    let c = t.cell.clone().unwrap();
    assert!(close(c.rate, 0.8));
    assert!(close(c.sem.unwrap(), 0.08 / 3f64.sqrt()));
    assert_eq!(c.failure_fractions, None);
    // The per-seed table, and the bootstrap interval: the mean of three draws from the three
    // rates is at its lowest (0.72) with probability 1/27 = 3.7 % and at its highest (0.88)
    // with 1/27 too, both above 2.5 %, so the 95 % interval is (0.72, 0.88); the paper's 43.5 %
    // is outside it.
    assert_eq!(t.run_names.len(), 3);
    for (name, rate) in t.run_names.iter().zip(&c.per_run) {
        let seed: f64 = name.trim_start_matches("tag-masac-g1-s").parse().unwrap();
        assert!(close(*rate, 0.72 + 0.08 * seed), "{name} {rate}");
    }
    let (lo, hi) = c.ci95.unwrap();
    assert!(close(lo, 0.72) && close(hi, 0.88), "{lo} {hi}");
    let json = report::report_json(&r);
    let row = json["table1"]
        .as_array()
        .unwrap()
        .iter()
        .find(|e| e["episodes"] == 1250)
        .unwrap();
    assert_eq!(row["paper_inside_ci"], serde_json::Value::Bool(false));
    assert_eq!(row["per_run"].as_array().unwrap().len(), 3);
    // Returns 0, 10, 20 → mean 10, SEM = 10/sqrt(3); no MAMBPO, so no ratio.
    assert!(close(r.groups[0].smoothed.mean[249], 10.0));
    assert!(close(
        r.groups[0].smoothed.sem.as_ref().unwrap()[249],
        10.0 / 3f64.sqrt()
    ));
    assert!(r.efficiency.is_empty());
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn broken_run_directories_give_clear_errors() {
    let root = scratch("report-bad");
    assert!(
        rundir::expand_run_dirs(std::slice::from_ref(&root)).is_err(),
        "no run inside"
    );
    let dir = write_run(
        &root,
        &HandRun {
            name: "spread-masac-g1-s0",
            scenario: "simple_spread",
            algo: "masac",
            grad_steps: 1,
            seed: 0,
            planned: 10,
            returns: vec![-1.0; 3],
            checkpoints: vec![],
            evals: vec![],
            model: vec![],
        },
    );
    // A hole at episode 1: the curve stops after episode 0 and the gap is recorded.
    std::fs::write(
        dir.join(rundir::METRICS_FILE),
        "{\"episode\":0,\"charts/episodic_return\":-1}\n{\"episode\":2,\"charts/episodic_return\":-1}\n",
    )
    .unwrap();
    let run = rundir::load(&dir).unwrap();
    assert_eq!(run.returns.len(), 1);
    assert_eq!(run.returns_gap_at, Some(1));
    // A torn final line (killed mid-write) is ignored; a corrupt line elsewhere is an error.
    std::fs::write(
        dir.join(rundir::METRICS_FILE),
        "{\"episode\":0,\"charts/episodic_return\":-1}\n{\"episode\":1,\"charts/epi",
    )
    .unwrap();
    assert_eq!(rundir::load(&dir).unwrap().returns.len(), 1);
    std::fs::write(dir.join(rundir::METRICS_FILE), "garbage\n{}\n").unwrap();
    let e = rundir::load(&dir).unwrap_err().to_string();
    assert!(e.contains("line 1"), "{e}");
    std::fs::write(
        dir.join(rundir::CONFIG_FILE),
        "scenario = \"simple_push\"\n",
    )
    .unwrap();
    let e = rundir::load(&dir).unwrap_err().to_string();
    assert!(e.contains("config.toml"), "{e}");
    assert!(report::build(vec![]).is_err());
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn table3_pools_the_reward_samples_of_all_runs() {
    let root = scratch("report-bias");
    // (seed, n, true mean, true std, predicted mean, predicted std). Run 0 stands for the true
    // rewards [1, 2, 3] (mean 2, sample std 1), run 1 for [5, 7] (mean 6, sample std sqrt 2);
    // the predictions are the same samples shifted by +0.5.
    let stats = [
        (0u64, 3, 2.0, 1.0, 2.5, 1.0),
        (1, 2, 6.0, 2f64.sqrt(), 6.5, 2f64.sqrt()),
    ];
    for (seed, n, tm, ts, pm, ps) in stats {
        let dir = write_run(
            &root,
            &HandRun {
                name: &format!("tag-mambpo-g10-s{seed}"),
                scenario: "simple_tag_coop",
                algo: "mambpo",
                grad_steps: 10,
                seed,
                planned: 300,
                returns: vec![5.0; 300],
                checkpoints: vec![250],
                evals: vec![],
                model: vec![],
            },
        );
        let line = format!(
            "{{\"episode\":250,\"model/r2_reward\":0.5,\"model/r2_obs_mean\":0.8,\
             \"model/r2_samples\":{n},\"model/reward_true_mean\":{tm},\"model/reward_true_std\":{ts},\
             \"model/reward_pred_mean\":{pm},\"model/reward_pred_std\":{ps}}}\n"
        );
        let mut metrics = std::fs::read_to_string(dir.join(rundir::METRICS_FILE)).unwrap();
        metrics += &line;
        std::fs::write(dir.join(rundir::METRICS_FILE), metrics).unwrap();
    }
    let runs: Vec<_> = rundir::expand_run_dirs(std::slice::from_ref(&root))
        .unwrap()
        .iter()
        .map(|d| rundir::load(d).unwrap())
        .collect();
    let r = report::build(runs).unwrap();
    assert_eq!(r.bias.len(), 1);
    let b = &r.bias[0];
    // Only checkpoint 250 has the statistics, so it is used instead of 5000 (and noted).
    assert_eq!((b.episodes, b.runs), (250, 2));
    // Union of the true rewards [1,2,3,5,7]: mean 3.6, sample variance 23.2/4 = 5.8. The
    // predictions [1.5,2.5,3.5,5.5,7.5]: mean 4.1, same variance. Bias (4.1−3.6)/3.6.
    assert_eq!(b.real.n, 5);
    assert!(close(b.real.mean, 3.6));
    assert!(close(b.real.std, 5.8f64.sqrt()));
    assert!(close(b.predicted.mean, 4.1));
    assert!(close(b.predicted.std, 5.8f64.sqrt()));
    assert!(close(b.bias_percent(), 0.5 / 3.6 * 100.0));
    assert!(
        r.notes
            .iter()
            .any(|n| n.contains("Table 3 uses checkpoint 250")),
        "{:?}",
        r.notes
    );
    // The learning curve ignores the model-only line: 300 returns, all 5.
    assert_eq!(r.groups[0].smoothed.common_length(), 300);
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn different_settings_are_different_groups() {
    let root = scratch("report-variant");
    for (name, extra) in [
        ("a", ""),
        ("b", "log_alpha_init = -2.302585\nthreads = 1\n"),
    ] {
        let dir = write_run(
            &root,
            &HandRun {
                name,
                scenario: "simple_spread",
                algo: "masac",
                grad_steps: 1,
                seed: 0,
                planned: 3,
                returns: vec![-1.0; 3],
                checkpoints: vec![],
                evals: vec![],
                model: vec![],
            },
        );
        let config = std::fs::read_to_string(dir.join(rundir::CONFIG_FILE)).unwrap();
        std::fs::write(dir.join(rundir::CONFIG_FILE), config + extra).unwrap();
    }
    let runs: Vec<_> = rundir::expand_run_dirs(std::slice::from_ref(&root))
        .unwrap()
        .iter()
        .map(|d| rundir::load(d).unwrap())
        .collect();
    // Same seed, but run b starts at α = 0.1: two groups, not one group with a duplicate seed.
    // `threads` does not change results and is not part of the setting.
    assert_eq!(runs[0].variant, "");
    assert_eq!(runs[1].variant, "log_alpha_init=-2.302585");
    let r = report::build(runs).unwrap();
    assert_eq!(r.groups.len(), 2);
    assert_eq!(
        r.groups[1].key.label(),
        "MASAC (1 step) [log_alpha_init=-2.302585]"
    );
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn model_checkpoints_with_constant_reward_are_kept_and_dims_dropped_run_wide() {
    let root = scratch("report-r2-nan");
    let dir = write_run(
        &root,
        &HandRun {
            name: "tag-mambpo-g10-s0",
            scenario: "simple_tag_coop",
            algo: "mambpo",
            grad_steps: 10,
            seed: 0,
            planned: 300,
            returns: vec![0.0; 300],
            checkpoints: vec![250],
            evals: vec![],
            model: vec![],
        },
    );
    // Checkpoint 0: no catch, so the reward R² is null; dim 1 is poor (−150) here but good at
    // 250, so SPEC §8 keeps it at both; dim 2 is constant (null) everywhere and is dropped.
    let lines = "{\"episode\":0,\"model/r2_reward\":null,\"model/r2_obs_mean\":0.8,\"model/r2_samples\":4,\
                 \"model/r2_obs_0\":0.8,\"model/r2_obs_1\":-150.0,\"model/r2_obs_2\":null}\n\
                 {\"episode\":250,\"model/r2_reward\":0.5,\"model/r2_obs_mean\":0.7,\"model/r2_samples\":4,\
                 \"model/r2_obs_0\":0.9,\"model/r2_obs_1\":0.5,\"model/r2_obs_2\":null}\n";
    let mut metrics = std::fs::read_to_string(dir.join(rundir::METRICS_FILE)).unwrap();
    metrics += lines;
    std::fs::write(dir.join(rundir::METRICS_FILE), metrics).unwrap();
    let run = rundir::load(&dir).unwrap();
    let q0 = &run.model_quality[&0];
    assert!(q0.r2_reward.is_nan());
    // By hand: (0.8 + (−150)) / 2 = −74.6 and (0.9 + 0.5) / 2 = 0.7.
    assert!(close(q0.r2_obs_mean, -74.6));
    assert!(close(run.model_quality[&250].r2_obs_mean, 0.7));
    let _ = std::fs::remove_dir_all(&root);
}

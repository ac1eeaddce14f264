//! The trainer's episode loop against the authors' own loop: the records of
//! `experiments/conformance/authors_loop.py` (committed in `tests/loop/`), compared episode by
//! episode with what `Trainer::run_episode` does, and the stored transitions checked for the
//! alignment of observation, action, reward and next observation.

use host_trainer::buffer::{Batch, TransitionSource};
use host_trainer::config::{Algo, ScenarioName, TrainConfig};
use host_trainer::trainer::Trainer;
use serde::Deserialize;
use std::path::Path;

#[derive(Deserialize)]
struct Episode {
    rows: usize,
    calls: u64,
    grad_steps: u64,
    fits: u64,
}

#[derive(Deserialize)]
struct LoopRecord {
    format: String,
    scenario: String,
    config: String,
    episodes: u64,
    grad_steps_per_call: u32,
    per_episode: Vec<Episode>,
    first_grad_step_k: u64,
    warmup_rows: usize,
    warmup_mean: Vec<f64>,
    warmup_std: Vec<f64>,
}

fn record(name: &str) -> LoopRecord {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/loop")
        .join(name);
    let r: LoopRecord = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    assert_eq!(r.format, "mambpo-loop/1");
    r
}

/// The team reward of simple_spread from agent 0's part of a joint next observation
/// (`[v, p, L_l − p (3), p_j − p (2), comm]`): −3·Σ_l min_j |L_l − p_j| − the colliding ordered
/// pairs of agents (each agent collides with itself), radius 0.15 each.
fn spread_reward(next_obs: &[f32]) -> f64 {
    let o: Vec<f64> = next_obs[..18].iter().map(|&x| x as f64).collect();
    let agents = [[0.0, 0.0], [o[10], o[11]], [o[12], o[13]]];
    let dist = |a: [f64; 2], b: [f64; 2]| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
    let cover: f64 = (0..3)
        .map(|l| {
            let lm = [o[4 + 2 * l], o[5 + 2 * l]];
            agents
                .iter()
                .map(|&p| dist(lm, p))
                .fold(f64::INFINITY, f64::min)
        })
        .sum();
    let collisions = agents
        .iter()
        .flat_map(|&a| agents.iter().map(move |&b| dist(a, b) < 0.3))
        .filter(|&c| c)
        .count();
    -3.0 * cover - collisions as f64
}

/// Runs the trainer's loop for the record's episodes with the authors' schedule and compares.
fn compare_with(name: &str) {
    let rec = record(name);
    let scenario = ScenarioName::parse(&rec.scenario).unwrap();
    let algo = if rec.config == "default_mambpo" {
        Algo::Mambpo
    } else {
        Algo::Masac
    };
    // The schedule (what is stored, when the model is fitted, how many gradient steps) does
    // not depend on the critics' or the model's size, and the warm-up's rows depend on the
    // actors only: small critics and a small ensemble keep MAMBPO's 101 episodes within
    // seconds. The actors keep the authors' width.
    let small = algo == Algo::Mambpo;
    let cfg = TrainConfig {
        scenario,
        algo,
        seed: 11,
        grad_steps: rec.grad_steps_per_call,
        threads: 1,
        model_r2_episodes: 0,
        critic_hidden: if small { 16 } else { 256 },
        model_hidden: if small { 8 } else { 200 },
        model_ensemble: if small { 3 } else { 10 },
        model_train_steps: if small { 2 } else { 500 },
        model_rollouts_per_grad_step: if small { 30 } else { 2000 },
        ..TrainConfig::default()
    };
    let mut t = Trainer::new(cfg.clone()).unwrap();
    if algo == Algo::Mambpo {
        let hook = host_trainer::mambpo::make_hook(&cfg, t.obs_dim()).unwrap();
        t.set_model_hook(hook);
    }
    let dims = t.buffer.dims();
    let mut batch = Batch::new(dims, 1);
    let mut first_step_k = None;
    let mut warm: Vec<Vec<f64>> = Vec::new();
    let (mut steps_before, mut k_before) = (0u64, 0u64);
    for (e, theirs) in rec
        .per_episode
        .iter()
        .enumerate()
        .take(rec.episodes as usize)
    {
        let rows_before = t.buffer.len();
        let report = t.run_episode().unwrap();
        let rows = t.buffer.len() - rows_before;
        let steps = report.grad_steps - steps_before;
        let calls = report.k - k_before;
        let fits = u64::from(
            report
                .model_metrics
                .iter()
                .any(|(k, _)| k == "losses/model_loss"),
        );
        assert_eq!(
            (rows, calls, steps, fits),
            (theirs.rows, theirs.calls, theirs.grad_steps, theirs.fits),
            "{name}: episode {e}: (rows, learner calls, gradient steps, model fits), ours then \
             theirs"
        );
        if first_step_k.is_none() && steps > 0 {
            // The first update is at the episode's call k_before + (calls − updates).
            first_step_k = Some(k_before + calls - steps / u64::from(cfg.grad_steps));
        }
        // Every stored row of this episode: done = 0, actions in [−1, 1], the next observation
        // is the next row's observation, and in navigation the reward is that of the next
        // observation.
        let mut prev_next: Option<Vec<f32>> = None;
        for r in rows_before..t.buffer.len() {
            t.buffer.copy_row(r, &mut batch, 0);
            assert_eq!(batch.done[0], 0.0, "{name}: episode {e} row {r}: done");
            assert!(batch.act.iter().all(|a| a.abs() <= 1.0), "{name}: action");
            if let Some(p) = &prev_next {
                assert_eq!(
                    p, &batch.obs,
                    "{name}: episode {e} row {r}: o is not the last o'"
                );
            }
            prev_next = Some(batch.next_obs.clone());
            if scenario == ScenarioName::SimpleSpread {
                let want = spread_reward(&batch.next_obs);
                assert!(
                    (batch.rew[0] as f64 - want).abs() < 1e-4,
                    "{name}: episode {e} row {r}: stored reward {} but the next observation's is {want}",
                    batch.rew[0]
                );
            }
            if report.k <= cfg.warmup_calls {
                let mut row = vec![batch.rew[0] as f64];
                row.extend(batch.obs.iter().map(|&x| x as f64));
                warm.push(row);
            }
        }
        steps_before = report.grad_steps;
        k_before = report.k;
    }
    assert_eq!(
        first_step_k,
        Some(rec.first_grad_step_k),
        "{name}: first update"
    );
    assert_eq!(
        first_step_k,
        Some(cfg.warmup_calls + 1),
        "{name}: first update"
    );

    // What the warm-up stores, before any learning: the same distribution as the authors'
    // loop, only statistically (other seeds, other initial weights, and an untrained actor
    // drifts in a direction of its own). The bounds come from the authors' own loop on seeds
    // 1, 2 and 3 (`docs/CONFORMANCE.md`): between those, the reward's mean moved by at most
    // 0.09 of its standard deviation, an observation column's mean by at most 0.74 and a
    // standard deviation by at most 38 % (predator-prey; 0.65 and 15 % in navigation). So:
    // the reward's mean within 0.25 σ, an observation column's within 1 σ, every standard
    // deviation within 50 %, the constant columns constant. These catch a wrong action scale,
    // reward or observation layout, not small differences; the counts and the alignment
    // above are exact.
    assert_eq!(warm.len(), rec.warmup_rows, "{name}: warm-up rows");
    let cols = warm[0].len();
    assert_eq!(cols, rec.warmup_mean.len());
    for c in 0..cols {
        let n = warm.len() as f64;
        let mean = warm.iter().map(|r| r[c]).sum::<f64>() / n;
        let std = (warm.iter().map(|r| (r[c] - mean).powi(2)).sum::<f64>() / n).sqrt();
        let (m, s) = (rec.warmup_mean[c], rec.warmup_std[c]);
        let mean_bound = if c == 0 { 0.25 } else { 1.0 };
        assert!(
            (mean - m).abs() <= mean_bound * s + 1e-6,
            "{name}: column {c} (0 = reward): mean {mean:.4} against the authors' {m:.4} (std {s:.4})"
        );
        if s > 1e-9 {
            assert!(
                (std / s - 1.0).abs() <= 0.5,
                "{name}: column {c}: std {std:.4} against the authors' {s:.4}"
            );
        } else {
            assert!(
                std <= 1e-9,
                "{name}: column {c} is constant in the authors' loop"
            );
        }
    }
}

#[test]
fn masac_navigation_loop_matches_the_authors() {
    compare_with("masac_spread.json");
}

#[test]
fn masac_predator_prey_loop_matches_the_authors() {
    compare_with("masac_tag.json");
}
#[test]
fn mambpo_loop_matches_the_authors() {
    compare_with("mambpo_spread.json");
}

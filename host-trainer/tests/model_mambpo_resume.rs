//! MAMBPO inside the real trainer loop: model training, rollouts and model-based gradient steps
//! run, and a run resumed from a saved state (networks, buffer, all random streams, the world
//! model and its AMSGrad state) continues exactly like the run that was never interrupted.

use host_trainer::config::{Algo, ScenarioName, TrainConfig};
use host_trainer::mambpo::make_hook;
use host_trainer::nets::Compute;
use host_trainer::trainer::Trainer;

fn tiny() -> TrainConfig {
    TrainConfig {
        scenario: ScenarioName::SimpleTagCoop,
        algo: Algo::Mambpo,
        episodes: 6,
        grad_steps: 2,
        batch_size: 32,
        real_rows: 5,
        warmup_calls: 60,
        actor_hidden: 8,
        critic_hidden: 8,
        model_hidden: 8,
        model_ensemble: 3,
        model_train_every: 50,
        model_train_steps: 2,
        model_batch_size: 16,
        model_rollouts_per_grad_step: 30,
        model_r2_episodes: 2,
        checkpoint_every: 2,
        threads: 2,
        ..TrainConfig::default()
    }
}

fn trainer(cfg: &TrainConfig) -> Trainer {
    let mut t = Trainer::new(cfg.clone(), Compute::flex());
    t.set_model_hook(make_hook(cfg, t.obs_dim(), &t.cx).unwrap());
    t
}

/// The metrics of an episode that must repeat exactly (wall-clock timings excluded).
fn fingerprint(report: &host_trainer::trainer::EpisodeReport) -> String {
    let mut tags: Vec<String> = report
        .model_metrics
        .iter()
        .filter(|(tag, _)| !tag.starts_with("time/"))
        .map(|(tag, v)| format!("{tag}={v:?}"))
        .collect();
    tags.sort();
    format!(
        "{} {:?} {:?} {} {}",
        report.episode,
        report.ret,
        report.alpha,
        report.grad_steps,
        tags.join(",")
    )
}

#[test]
fn resumed_mambpo_run_continues_exactly() {
    let cfg = tiny();
    let mut straight = trainer(&cfg);
    let reports: Vec<String> = (0..6)
        .map(|_| fingerprint(&straight.run_episode().unwrap()))
        .collect();
    // Learning started (k > 60 from episode 2) on model rows, and the model was trained (k = 100).
    assert!(straight.masac.grad_steps > 0);
    assert!(
        reports.iter().any(|r| r.contains("losses/model_loss")),
        "{reports:?}"
    );
    assert!(reports[2].contains("model/r2_reward") && reports[4].contains("model/r2_obs_mean"));
    assert!(reports
        .iter()
        .any(|r| r.contains("model/rows_generated=") && !r.contains("model/rows_generated=0.0")));

    let mut first = trainer(&cfg);
    for _ in 0..3 {
        first.run_episode().unwrap();
    }
    let saved = first.state(0.0);
    drop(first);
    let mut resumed = Trainer::from_state(cfg.clone(), Compute::flex(), saved.clone()).unwrap();
    resumed.set_model_hook(make_hook(&cfg, resumed.obs_dim(), &resumed.cx).unwrap());
    resumed.load_model_state(&saved.model_state).unwrap();
    let rest: Vec<String> = (0..3)
        .map(|_| fingerprint(&resumed.run_episode().unwrap()))
        .collect();
    assert_eq!(rest, reports[3..].to_vec());
    let (a, b) = (straight.state(0.0), resumed.state(0.0));
    assert_eq!(a.agents, b.agents);
    assert_eq!(a.model_state, b.model_state);
    assert_eq!(a.model_rng, b.model_rng);
    // A corrupt model state is refused with an error, not a panic.
    let mut broken = trainer(&cfg);
    assert!(broken.load_model_state(&saved.model_state[..10]).is_err());
}

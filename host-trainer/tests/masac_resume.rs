//! Checkpoint–resume equality and thread-count independence on a short MASAC run.

use host_trainer::config::{ScenarioName, TrainConfig};
use host_trainer::run::checkpoint::{decode_state, encode_state};
use host_trainer::trainer::{TrainState, Trainer};
use std::path::Path;

fn tiny(scenario: ScenarioName, threads: usize) -> TrainConfig {
    TrainConfig {
        scenario,
        seed: 42,
        episodes: 6,
        actor_hidden: 16,
        critic_hidden: 16,
        batch_size: 32,
        real_rows: 5,
        buffer_capacity: 100, // small, so FIFO eviction happens within the run
        warmup_calls: 40,
        grad_steps: 2,
        threads,
        ..TrainConfig::default()
    }
}

fn without_wall_time(mut s: TrainState) -> TrainState {
    s.wall_time_s = 0.0;
    s
}

fn run(cfg: &TrainConfig, episodes: u64) -> (Trainer, Vec<f64>) {
    let mut t = Trainer::new(cfg.clone()).unwrap();
    let returns = (0..episodes)
        .map(|_| t.run_episode().unwrap().ret)
        .collect();
    (t, returns)
}

#[test]
fn resumed_run_equals_uninterrupted_run() {
    for scenario in [ScenarioName::SimpleSpread, ScenarioName::SimpleTagCoop] {
        let cfg = tiny(scenario, 2);
        let (straight, straight_returns) = run(&cfg, 6);
        assert!(
            straight.masac.grad_steps > 0,
            "the test must cover learning"
        );

        let (first, mut returns) = run(&cfg, 3);
        let bytes = encode_state(&first.state(1.0));
        drop(first);
        let state = decode_state(Path::new("memory"), &bytes).unwrap();
        let mut resumed = Trainer::from_state(cfg.clone(), state).unwrap();
        for _ in 0..3 {
            returns.push(resumed.run_episode().unwrap().ret);
        }
        assert_eq!(
            returns, straight_returns,
            "{scenario:?}: episode returns differ"
        );
        assert_eq!(
            without_wall_time(resumed.state(0.0)),
            without_wall_time(straight.state(0.0)),
            "{scenario:?}: final state differs"
        );
    }
}

#[test]
fn thread_count_does_not_change_results() {
    let (serial, r1) = run(&tiny(ScenarioName::SimpleSpread, 1), 4);
    let (parallel, r3) = run(&tiny(ScenarioName::SimpleSpread, 3), 4);
    assert_eq!(r1, r3);
    let mut a = serial.state(0.0);
    let mut b = parallel.state(0.0);
    a.config.threads = 0;
    b.config.threads = 0;
    assert_eq!(a, b);
}

#[test]
fn resume_rejects_a_changed_config() {
    let cfg = tiny(ScenarioName::SimpleSpread, 1);
    let (t, _) = run(&cfg, 1);
    let state = t.state(0.0);
    let changed = TrainConfig {
        gamma: 0.9,
        ..cfg.clone()
    };
    let err = Trainer::from_state(changed, state.clone()).err().unwrap();
    assert!(err.to_string().contains("differs"), "{err}");
    // More episodes and another thread count are fine.
    let longer = TrainConfig {
        episodes: 100,
        threads: 2,
        ..cfg
    };
    assert!(Trainer::from_state(longer, state).is_ok());
}

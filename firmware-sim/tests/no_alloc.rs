//! The hot path (reset, step with the scripted prey of either policy, step with a given prey
//! force, observations, info, episode bookkeeping) performs no heap allocation. A counting global
//! allocator counts per thread, so allocations by the test harness's other threads are not
//! attributed to the code under test.

#[path = "common/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::allocations;

use firmware_sim::world::{
    episode_rng, Env, EnvConfig, EpisodeTracker, ObsBuf, PreyPolicy, Scenario, MAX_OBS_DIM,
    N_AGENTS,
};

#[test]
fn env_hot_path_does_not_allocate() {
    // Control: the counter does see allocations.
    let start = allocations();
    std::hint::black_box(Vec::<u8>::with_capacity(8));
    assert!(allocations() > start);

    let configs = [
        EnvConfig::new(Scenario::SimpleSpread),
        EnvConfig::new(Scenario::SimpleTagCoop),
        EnvConfig {
            scenario: Scenario::SimpleTagCoop,
            prey: PreyPolicy::Flee,
        },
    ];
    for cfg in configs {
        let mut env = Env::new(cfg);
        let mut rng = episode_rng(1, 2);
        let mut obs: [ObsBuf; N_AGENTS] = [[0.0; MAX_OBS_DIM]; N_AGENTS];
        let before = allocations();
        let mut checksum = 0.0;
        for episode in 0..20 {
            env.reset(&mut rng);
            let mut tracker = EpisodeTracker::new(cfg.scenario);
            for t in 0..25 {
                let a = (episode * 25 + t) as f64 * 0.01;
                let actions = [[a.sin(), a.cos()], [-a.cos(), a.sin()], [0.3, -0.7]];
                let info = if t % 2 == 0 {
                    env.step(&actions, &mut rng)
                } else {
                    env.step_with_prey_force(&actions, [0.1, -0.2])
                };
                env.observe_all(&mut obs);
                tracker.record(&info);
                checksum += obs[2][3] + env.info().team_reward;
            }
            checksum += tracker.outcome().ret;
        }
        let after = allocations();
        assert!(checksum.is_finite());
        assert_eq!(after - before, 0, "{cfg:?}: {} allocations", after - before);
    }
}

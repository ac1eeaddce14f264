//! The hot path (reset, step with the scripted prey of either policy, step with a given prey
//! force, observations, info, episode bookkeeping) performs no heap allocation. A counting global
//! allocator sees every allocation of this test binary; the test runs single-threaded on its
//! own so no other test's allocations are counted.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use firmware_sim::world::{
    episode_rng, Env, EnvConfig, EpisodeTracker, ObsBuf, PreyPolicy, Scenario, MAX_OBS_DIM,
    N_AGENTS,
};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn env_hot_path_does_not_allocate() {
    // Control: the counter does see allocations.
    let start = ALLOCATIONS.load(Ordering::SeqCst);
    std::hint::black_box(Vec::<u8>::with_capacity(8));
    assert!(ALLOCATIONS.load(Ordering::SeqCst) > start);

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
        let before = ALLOCATIONS.load(Ordering::SeqCst);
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
        let after = ALLOCATIONS.load(Ordering::SeqCst);
        assert!(checksum.is_finite());
        assert_eq!(after - before, 0, "{cfg:?}: {} allocations", after - before);
    }
}

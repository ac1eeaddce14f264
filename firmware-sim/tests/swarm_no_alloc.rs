//! The swarm world's hot path (reset, step with either prey policy, step with given prey forces,
//! observe, observe_all, episode bookkeeping) performs no heap allocation at N = 3, 6 and 12,
//! for both observation layouts and for the sweep-coverage task. Counted per thread.

#[path = "common/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::allocations;

use firmware_sim::world::episode_rng;
use firmware_sim::world::swarm::{
    CoverageParams, ObservationMode, ScenarioSpec, SwarmTracker, SwarmWorld, SweepCoverage,
};
use firmware_sim::world::PreyPolicy;

fn worlds() -> Vec<SwarmWorld> {
    let mut out = Vec::new();
    for n in [3, 6, 12] {
        for k_nearest in [false, true] {
            let observation = if k_nearest {
                ObservationMode::KNearest {
                    robots: 3,
                    landmarks: 3,
                    obstacles: 1,
                }
            } else {
                ObservationMode::Full
            };
            let mut nav = ScenarioSpec::simple_spread();
            nav.robots.count = n;
            nav.landmarks.count = n;
            nav.observation = observation;
            out.push(SwarmWorld::new(nav).unwrap());
            for policy in [PreyPolicy::RandomForce, PreyPolicy::Flee] {
                let mut tag = ScenarioSpec::simple_tag_coop();
                tag.robots.count = n;
                tag.prey.count = 2;
                tag.prey.policy = policy;
                tag.observation = observation;
                out.push(SwarmWorld::new(tag).unwrap());
            }
            nav.landmarks.count = 2 * n;
            let task = SweepCoverage::new(&nav, CoverageParams::default()).unwrap();
            out.push(SwarmWorld::with_task(nav, Box::new(task)).unwrap());
        }
    }
    out
}

#[test]
fn swarm_hot_path_does_not_allocate() {
    // Control: the counter does see allocations.
    let start = allocations();
    std::hint::black_box(Vec::<u8>::with_capacity(8));
    assert!(allocations() > start);

    for mut world in worlds() {
        let n = world.n_robots();
        let prey = world.spec().prey.count;
        let mut obs = vec![0.0; world.joint_obs_dim()];
        let mut one = vec![0.0; world.obs_dim()];
        let mut actions = vec![[0.0; 2]; n];
        let prey_forces = vec![[0.1, -0.2]; prey];
        let mut rng = episode_rng(1, 2);
        let before = allocations();
        let mut checksum = 0.0;
        for episode in 0..10 {
            world.reset(&mut rng);
            let mut tracker = SwarmTracker::default();
            for t in 0..25 {
                for (i, a) in actions.iter_mut().enumerate() {
                    let x = (episode * 25 + t + i) as f64 * 0.1;
                    *a = [x.sin(), x.cos()];
                }
                let info = if t % 2 == 0 {
                    world.step(&actions, &mut rng).unwrap()
                } else {
                    world.step_with_prey_forces(&actions, &prey_forces).unwrap()
                };
                world.observe_all(&mut obs).unwrap();
                world.observe(n - 1, &mut one).unwrap();
                tracker.record(&info);
                checksum += obs[obs.len() - 1] + one[3] + world.last_info().team_reward;
            }
            checksum += tracker.ret;
        }
        let after = allocations();
        assert!(checksum.is_finite());
        assert_eq!(
            after - before,
            0,
            "{} with {:?}: {} allocations",
            world.task_name(),
            world.spec().observation,
            after - before
        );
    }
}

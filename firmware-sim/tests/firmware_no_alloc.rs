//! The onboard control step allocates nothing: a robot's `control_step` (deterministic and
//! stochastic), the swarm's decentralised `act`, and whole firmware-driven episodes. A counting
//! global allocator counts per thread, so the harness's other threads do not disturb the count.

#[path = "common/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::allocations;

use firmware_sim::firmware::{robot_rng, Robot, Swarm};
use firmware_sim::testkit::{random_team, team_blobs};
use firmware_sim::world::{episode_rng, Env, EnvConfig, Scenario, MAX_OBS_DIM};

#[test]
fn control_steps_and_firmware_episodes_do_not_allocate() {
    // Control: the counter does see allocations.
    let start = allocations();
    std::hint::black_box(Vec::<u8>::with_capacity(8));
    assert!(allocations() > start);

    for scenario in Scenario::ALL {
        // Booting allocates (the boxed weights); everything after it must not.
        let blobs = team_blobs(&random_team(scenario, 4), 1);
        let mut deterministic = Swarm::boot(&blobs, scenario, None).unwrap();
        let mut stochastic = Swarm::boot(&blobs, scenario, Some(3)).unwrap();
        let mut robot = Robot::boot(&blobs[1], 1, scenario)
            .unwrap()
            .with_noise(robot_rng(3, 1));
        let mut env = Env::new(EnvConfig::new(scenario));
        let mut rng = episode_rng(0, 0);
        env.reset(&mut rng);
        let mut obs = [0.0; MAX_OBS_DIM];
        env.observe(1, &mut obs);

        let before = allocations();
        let mut checksum = 0.0;
        for _ in 0..100 {
            checksum += robot.control_step(&obs)[0];
            checksum += deterministic.act(&env)[2][1];
            checksum += stochastic.act(&env)[0][0];
        }
        for episode in 0..5 {
            let outcome = deterministic.run_episode(&mut env, 9, episode, |_, _| {});
            checksum += outcome.ret;
            let outcome = stochastic.run_episode(&mut env, 9, episode, |_, _| {});
            checksum += outcome.ret;
        }
        let during = allocations() - before;
        std::hint::black_box(checksum);
        assert_eq!(
            during, 0,
            "{scenario}: {during} allocations in the control path"
        );
    }
}

/// The same for a six-robot k-nearest swarm in the swarm world, with 40-wide runtime actors:
/// `act_world` and whole `run_world_episode`s allocate nothing after boot.
#[test]
fn n_robot_swarm_steps_in_the_swarm_world_do_not_allocate() {
    use firmware_sim::firmware::WorldIdentity;
    use firmware_sim::testkit::{random_swarm_team, swarm_blobs};
    use firmware_sim::world::swarm::{ObservationMode, ScenarioSpec};
    let mut spec = ScenarioSpec::simple_spread();
    spec.robots.count = 6;
    spec.landmarks.count = 6;
    spec.observation = ObservationMode::KNearest {
        robots: 3,
        landmarks: 3,
        obstacles: 0,
    };
    let world = WorldIdentity::of(&spec).unwrap();
    let blobs = swarm_blobs(&random_swarm_team(&world, (40, 24), 9), 1);
    for noise in [None, Some(5)] {
        let mut swarm = Swarm::boot_in(&blobs, &world, noise).unwrap();
        let mut sw = swarm.new_world().unwrap();
        sw.reset(&mut episode_rng(1, 1));
        let before = allocations();
        let mut checksum = 0.0;
        for _ in 0..50 {
            checksum += swarm.act_world(&sw).unwrap()[5][1];
        }
        for episode in 0..3 {
            checksum += swarm
                .run_world_episode(&mut sw, 2, episode, |_, _| {})
                .unwrap()
                .ret;
        }
        let during = allocations() - before;
        std::hint::black_box(checksum);
        assert_eq!(
            during, 0,
            "{during} allocations in the N-robot control path"
        );
    }
}

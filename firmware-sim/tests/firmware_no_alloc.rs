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

//! Sweep coverage (a task that is not in the paper, written against the `Task` trait): its reward,
//! flags, observation extra and success worked out by hand on hand-placed states.

use firmware_sim::world::swarm::{
    CoverageParams, ObservationMode, ScenarioSpec, SpecError, SwarmError, SwarmTracker, SwarmWorld,
    SweepCoverage, Task,
};
use rand_core::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

const TOL: f64 = 1e-12;

/// Two robots of radius 0.15, four landmarks, collisions counted below 0.5 (so that a
/// "collision" can be staged at 0.4 where the contact force, ~e^−100, moves nothing).
fn world() -> SwarmWorld {
    let mut s = ScenarioSpec::simple_spread();
    s.robots.count = 2;
    s.landmarks.count = 4;
    s.success.collision_dist = Some(0.5);
    s.observation = ObservationMode::KNearest {
        robots: 1,
        landmarks: 2,
        obstacles: 0,
    };
    let task = SweepCoverage::new(&s, CoverageParams::default()).unwrap();
    SwarmWorld::with_task(s, Box::new(task)).unwrap()
}

const LANDMARKS: [[f64; 2]; 4] = [[0.05, 0.0], [2.0, 0.08], [0.0, 3.0], [2.0, -0.5]];
const STILL: [[f64; 2]; 2] = [[0.0; 2]; 2];

fn unvisited_fraction(w: &SwarmWorld) -> f64 {
    let mut obs = vec![0.0; w.obs_dim()];
    w.observe(0, &mut obs).unwrap();
    // The extra is the last number: after 4 + 3·(2 + 1) world numbers.
    assert_eq!(w.obs_dim(), 4 + 9 + 1);
    obs[w.obs_dim() - 1]
}

#[test]
fn a_sweep_with_a_collision_by_hand() {
    let mut w = world();
    assert_eq!(w.task_name(), "sweep_coverage");
    w.set_state(&[[0.0, 0.0], [2.0, 0.0]], &STILL, &LANDMARKS, &[])
        .unwrap();
    assert_eq!(unvisited_fraction(&w), 1.0);
    let mut tracker = SwarmTracker::default();

    // Step 1, nobody moves. Robot 0 is 0.05 from L0, robot 1 is 0.08 from L1: both visited
    // (+20). Unvisited: L2 is 3 from robot 0 (√13 from robot 1), L3 is 0.5 from robot 1; the
    // nearest is 0.5. The robots are 2 apart: no pair. R = 20 − 0.5 = 19.5.
    let i = w.step_with_prey_forces(&STILL, &[]).unwrap();
    assert!((i.team_reward - 19.5).abs() < TOL, "{}", i.team_reward);
    assert_eq!((i.occupied, i.goal, i.violation), (2, false, false));
    assert_eq!(w.collisions(), &[0, 0]);
    assert_eq!(unvisited_fraction(&w), 0.5);
    tracker.record(&i);

    // Step 2: robot 0 at (2, −0.46) is 0.04 from L3 (visited, +10); robot 1 at (2.4, −0.46) is
    // 0.4 from robot 0, below 0.5: one pair (−1). Only L2 is left: from robot 0
    // √(2² + 3.46²) = √15.9716, from robot 1 √(2.4² + 3.46²) = √17.7316, so R = 10 − √15.9716 − 1.
    w.set_state(&[[2.0, -0.46], [2.4, -0.46]], &STILL, &LANDMARKS, &[])
        .unwrap();
    let i = w.step_with_prey_forces(&STILL, &[]).unwrap();
    let want = 10.0 - 15.9716f64.sqrt() - 1.0;
    assert!(
        (i.team_reward - want).abs() < TOL,
        "{} vs {want}",
        i.team_reward
    );
    assert_eq!((i.occupied, i.goal, i.violation), (3, false, true));
    assert_eq!(w.collisions(), &[1, 1]);
    assert_eq!(unvisited_fraction(&w), 0.25);
    tracker.record(&i);

    // Step 3: robot 1 at (0, 2.95), 0.05 from L2: the last landmark (+10), no distance term
    // left, no pair. R = 10; the goal holds.
    w.set_state(&[[2.0, -0.46], [0.0, 2.95]], &STILL, &LANDMARKS, &[])
        .unwrap();
    let i = w.step_with_prey_forces(&STILL, &[]).unwrap();
    assert!((i.team_reward - 10.0).abs() < TOL);
    assert_eq!((i.occupied, i.goal, i.violation), (4, true, false));
    assert_eq!(unvisited_fraction(&w), 0.0);
    tracker.record(&i);

    // Step 4: nothing new to visit and nothing to approach: R = 0, still the goal.
    let i = w.step_with_prey_forces(&STILL, &[]).unwrap();
    assert!(i.team_reward.abs() < TOL);
    assert!(i.goal);
    tracker.record(&i);

    // Everything swept, but with a collision on the way: no success.
    assert!((tracker.ret - (19.5 + want + 10.0)).abs() < 1e-9);
    assert!(tracker.goal && tracker.violation && !tracker.success());

    // A reset clears the sweep.
    w.reset(&mut Xoshiro256PlusPlus::seed_from_u64(1));
    assert_eq!(unvisited_fraction(&w), 1.0);
}

#[test]
fn a_clean_sweep_succeeds() {
    let mut w = world();
    let mut tracker = SwarmTracker::default();
    // Step 1 as above (L0, L1 visited); then robot 1 to within 0.05 of L3 and robot 0 to within
    // 0.05 of L2, far apart: all visited, no collision.
    w.set_state(&[[0.0, 0.0], [2.0, 0.0]], &STILL, &LANDMARKS, &[])
        .unwrap();
    tracker.record(&w.step_with_prey_forces(&STILL, &[]).unwrap());
    w.set_state(&[[0.0, 2.95], [2.0, -0.45]], &STILL, &LANDMARKS, &[])
        .unwrap();
    let i = w.step_with_prey_forces(&STILL, &[]).unwrap();
    assert!((i.team_reward - 20.0).abs() < TOL);
    tracker.record(&i);
    assert!(tracker.success());
}

#[test]
fn the_task_drives_the_reset_from_the_callers_rng() {
    // Same seed, same layout; the task's reset is the paper's uniform layout.
    let (mut a, mut b) = (world(), world());
    a.reset(&mut Xoshiro256PlusPlus::seed_from_u64(5));
    b.reset(&mut Xoshiro256PlusPlus::seed_from_u64(5));
    assert_eq!(a.state(), b.state());
    assert!(a
        .landmark_positions()
        .iter()
        .chain(a.agent_positions())
        .all(|p| p[0].abs() < 1.0 && p[1].abs() < 1.0));
    // The task can also be driven without a world (a user's own loop).
    let s = *a.spec();
    let mut task = SweepCoverage::new(&s, CoverageParams::default()).unwrap();
    assert_eq!(task.visited(), &[false; 4]);
    let mut state = a.state().clone();
    task.reset(&mut state, &mut Xoshiro256PlusPlus::seed_from_u64(5));
    assert_eq!(&state, a.state());
}

#[test]
fn a_task_built_for_another_spec_is_refused() {
    let mut s = ScenarioSpec::simple_spread();
    s.landmarks.count = 4;
    let task = SweepCoverage::new(&s, CoverageParams::default()).unwrap();
    s.landmarks.count = 5;
    assert_eq!(
        SwarmWorld::with_task(s, Box::new(task)).unwrap_err(),
        SwarmError::Spec(SpecError::TaskMismatch {
            task: "sweep_coverage".into(),
            field: "landmarks.count",
            expected: 4,
            got: 5,
        })
    );
    let bad = CoverageParams {
        visit_dist: -1.0,
        ..CoverageParams::default()
    };
    assert_eq!(
        SweepCoverage::new(&s, bad).unwrap_err(),
        SpecError::NotPositive {
            field: "coverage.visit_dist",
            value: -1.0
        }
    );
    // The task's settings are configuration too.
    let p: CoverageParams = toml::from_str("visit_reward = 5.0").unwrap();
    assert_eq!(p.visit_reward, 5.0);
    assert_eq!(p.visit_dist, CoverageParams::default().visit_dist);
    assert!(toml::from_str::<CoverageParams>("visit_radius = 1.0").is_err());
}

//! Observation layouts against computations written here. `k_nearest`: sort every other
//! entity by centre distance (ties by index), keep k, pad with `[0, 0, 0]` (random states, exact
//! ties, fewer entities than k, k = 0, the size's independence of N); `full` at N = 6.

use firmware_sim::world::swarm::{ObservationMode, ScenarioSpec, SwarmWorld, TaskFamily};
use rand_core::{RngCore, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

fn spec(n: usize, landmarks: usize, obstacles: usize, prey: usize, k: [usize; 3]) -> ScenarioSpec {
    let mut s = ScenarioSpec::simple_spread();
    s.robots.count = n;
    s.landmarks.count = landmarks;
    s.obstacles.count = obstacles;
    s.prey.count = prey;
    s.observation = ObservationMode::KNearest {
        robots: k[0],
        landmarks: k[1],
        obstacles: k[2],
    };
    s
}

/// Slots of the k nearest `points` to `me` (excluding index `skip`), brute force.
fn brute_slots(points: &[[f64; 2]], me: [f64; 2], skip: Option<usize>, k: usize) -> Vec<f64> {
    let mut others: Vec<(f64, usize)> = points
        .iter()
        .enumerate()
        .filter(|&(j, _)| Some(j) != skip)
        .map(|(j, p)| (((p[0] - me[0]).powi(2) + (p[1] - me[1]).powi(2)).sqrt(), j))
        .collect();
    others.sort_by(|a, b| a.0.partial_cmp(&b.0).unwrap().then(a.1.cmp(&b.1)));
    let mut out = Vec::new();
    for s in 0..k {
        match others.get(s) {
            Some(&(_, j)) => out.extend([points[j][0] - me[0], points[j][1] - me[1], 1.0]),
            None => out.extend([0.0, 0.0, 0.0]),
        }
    }
    out
}

/// The whole expected observation of robot i (navigation has no extras in this mode).
#[allow(clippy::too_many_arguments)]
fn brute_obs(
    i: usize,
    n: usize,
    p: &[[f64; 2]],
    v: &[[f64; 2]],
    landmarks: &[[f64; 2]],
    obstacles: &[[f64; 2]],
    k: [usize; 3],
) -> Vec<f64> {
    let mut out = vec![v[i][0], v[i][1], p[i][0], p[i][1]];
    out.extend(brute_slots(landmarks, p[i], None, k[1]));
    out.extend(brute_slots(obstacles, p[i], None, k[2]));
    out.extend(brute_slots(&p[..n], p[i], Some(i), k[0]));
    for q in n..p.len() {
        out.extend([p[q][0] - p[i][0], p[q][1] - p[i][1], v[q][0], v[q][1]]);
    }
    out
}

fn points(rng: &mut Xoshiro256PlusPlus, count: usize, half: f64) -> Vec<[f64; 2]> {
    let mut u = || (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0;
    (0..count).map(|_| [half * u(), half * u()]).collect()
}

fn check(world: &SwarmWorld, n: usize, k: [usize; 3], what: &str) {
    let st = world.state();
    let mut obs = vec![f64::NAN; world.obs_dim() + 3];
    for i in 0..n {
        world.observe(i, &mut obs).unwrap();
        let want = brute_obs(
            i,
            n,
            st.positions(),
            st.velocities(),
            st.landmarks(),
            st.obstacles(),
            k,
        );
        assert_eq!(want.len(), world.obs_dim(), "{what}: size");
        assert_eq!(&obs[..want.len()], &want[..], "{what}: robot {i}");
        assert!(obs[want.len()..].iter().all(|&x| x == 0.0), "{what}: tail");
    }
}

#[test]
fn random_states_match_brute_force() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(21);
    // (robots, landmarks, obstacles, prey, [k robots, k landmarks, k obstacles])
    let cases = [
        (6, 6, 0, 0, [3, 3, 0]),
        (12, 4, 3, 2, [4, 6, 2]), // more landmark slots than landmarks
        (2, 1, 0, 0, [5, 3, 0]),  // one other robot for five slots
        (1, 3, 2, 1, [2, 0, 1]),  // nobody to see; no landmark slots
        (8, 8, 1, 0, [0, 8, 1]),  // all landmarks, no robots
    ];
    for (n, l, o, prey, k) in cases {
        let mut world = SwarmWorld::new(spec(n, l, o, prey, k)).unwrap();
        for trial in 0..200 {
            let p = points(&mut rng, n + prey, 1.0);
            let v = points(&mut rng, n + prey, 0.5);
            world
                .set_state(&p, &v, &points(&mut rng, l, 1.0), &points(&mut rng, o, 1.0))
                .unwrap();
            check(&world, n, k, &format!("n {n} trial {trial}"));
            // Also after real steps (positions produced by the physics, not by this test).
            let actions = points(&mut rng, n, 1.0);
            world
                .step_with_prey_forces(&actions, &vec![[0.1, 0.0]; prey])
                .unwrap();
            check(&world, n, k, &format!("n {n} trial {trial} stepped"));
        }
    }
}

#[test]
fn equal_distances_keep_index_order() {
    // Robot 0 at the origin; robots 1–4 at exactly distance 1 (on the axes), robot 5 at distance
    // 0.5; landmarks 0–2 at exactly distance 2, landmark 3 at 3. k = 3 must pick robot 5 then
    // robots 1, 2 (lowest indices among the tie), and landmarks 0, 1, 2 in index order.
    let n = 6;
    let k = [3, 3, 0];
    let mut world = SwarmWorld::new(spec(n, 4, 0, 0, k)).unwrap();
    let p = [
        [0.0, 0.0],
        [0.0, 1.0],
        [-1.0, 0.0],
        [1.0, 0.0],
        [0.0, -1.0],
        [0.5, 0.0],
    ];
    let landmarks = [[2.0, 0.0], [0.0, -2.0], [-2.0, 0.0], [0.0, 3.0]];
    world
        .set_state(&p, &[[0.0; 2]; 6], &landmarks, &[])
        .unwrap();
    let mut obs = vec![0.0; world.obs_dim()];
    world.observe(0, &mut obs).unwrap();
    #[rustfmt::skip]
    let want = [
        0.0, 0.0, 0.0, 0.0,
        2.0, 0.0, 1.0,   0.0, -2.0, 1.0,   -2.0, 0.0, 1.0,
        0.5, 0.0, 1.0,   0.0, 1.0, 1.0,   -1.0, 0.0, 1.0,
    ];
    assert_eq!(obs, want);
    check(&world, n, k, "ties");
}

#[test]
fn fewer_than_k_are_padded() {
    // Two robots, one landmark, k = 4 and 3: one valid slot each, the rest [0, 0, 0].
    let k = [4, 3, 0];
    let mut world = SwarmWorld::new(spec(2, 1, 0, 0, k)).unwrap();
    world
        .set_state(
            &[[0.25, 0.5], [1.0, -0.5]],
            &[[0.1, 0.2], [0.0; 2]],
            &[[-0.75, 0.5]],
            &[],
        )
        .unwrap();
    let mut obs = vec![f64::NAN; world.obs_dim()];
    world.observe(0, &mut obs).unwrap();
    #[rustfmt::skip]
    let want = [
        0.1, 0.2, 0.25, 0.5,
        -1.0, 0.0, 1.0,   0.0, 0.0, 0.0,   0.0, 0.0, 0.0,
        0.75, -1.0, 1.0,  0.0, 0.0, 0.0,   0.0, 0.0, 0.0,   0.0, 0.0, 0.0,
    ];
    assert_eq!(obs, want);
}

#[test]
fn size_does_not_depend_on_n() {
    // 4 + 3·(k_landmarks + k_obstacles + k_robots) + 4·prey, whatever N is.
    for task in [TaskFamily::Navigation, TaskFamily::Pursuit] {
        let mut dims = Vec::new();
        for n in [1, 3, 6, 12, 50] {
            let mut s = ScenarioSpec::preset(task);
            s.robots.count = n;
            s.observation = ObservationMode::KNearest {
                robots: 3,
                landmarks: 3,
                obstacles: 2,
            };
            dims.push(SwarmWorld::new(s).unwrap().obs_dim());
        }
        let prey = ScenarioSpec::preset(task).prey.count;
        assert!(
            dims.iter().all(|&d| d == 4 + 3 * 8 + 4 * prey),
            "{task:?}: {dims:?}"
        );
    }
}

#[test]
fn full_layout_grows_with_the_swarm_like_the_papers() {
    // SPEC.md §2/§3's layout for any counts: [v_i, p_i, L − p_i…, O − p_i…, p_j − p_i for the
    // other agents in world order (robots, then prey), v of every prey], then navigation's
    // silent communication channels (2 zeros per other robot).
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(5);
    for (family, n, l, o, prey) in [
        (TaskFamily::Navigation, 6, 4, 2, 1),
        (TaskFamily::Pursuit, 6, 0, 3, 2),
        (TaskFamily::Navigation, 1, 1, 0, 0),
    ] {
        let mut s = ScenarioSpec::preset(family);
        s.robots.count = n;
        s.landmarks.count = l;
        s.obstacles.count = o;
        s.prey.count = prey;
        let mut world = SwarmWorld::new(s).unwrap();
        let (p, v) = (
            points(&mut rng, n + prey, 1.0),
            points(&mut rng, n + prey, 1.0),
        );
        let (lm, ob) = (points(&mut rng, l, 1.0), points(&mut rng, o, 1.0));
        world.set_state(&p, &v, &lm, &ob).unwrap();
        for i in 0..n {
            let mut want = vec![v[i][0], v[i][1], p[i][0], p[i][1]];
            for f in lm.iter().chain(&ob) {
                want.extend([f[0] - p[i][0], f[1] - p[i][1]]);
            }
            for (j, q) in p.iter().enumerate() {
                if j != i {
                    want.extend([q[0] - p[i][0], q[1] - p[i][1]]);
                }
            }
            for q in &v[n..] {
                want.extend(q);
            }
            if family == TaskFamily::Navigation {
                want.extend(vec![0.0; 2 * (n - 1)]);
            }
            let mut obs = vec![f64::NAN; world.obs_dim()];
            world.observe(i, &mut obs).unwrap();
            assert_eq!(obs, want, "{family:?} n {n} robot {i}");
        }
    }
}

//! Seeded stand-in policies for tests and examples, independent of the trainer.
//!
//! A [`ReferencePolicy`] is a set of random actor weights (PyTorch's default Linear init,
//! U(±1/√fan_in), from a seeded generator) together with a plain f64 forward pass written
//! without any of `policy-core`'s code. Tests use it two ways: as the "trainer" whose actions the
//! firmware must reproduce, and to make well-formed blobs (with golden pairs from the f64 pass)
//! before a trained run exists.

use policy_core::blob::{self, Algorithm, BlobMeta, GoldenRef, LayerSizes};
use rand_core::{RngCore, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::firmware::{blob_scenario, WorldIdentity};
use crate::world::Scenario;

/// Hidden width of the SPEC §5 actor.
pub const HIDDEN: usize = 128;
/// Action size.
pub const ACT: usize = 2;

/// Random actor weights in the blob's flat order with an independent f64 forward pass.
#[derive(Clone, Debug, PartialEq)]
pub struct ReferencePolicy {
    /// Task (the paper scenario, or a configured swarm's task family's).
    pub scenario: Scenario,
    /// W1, b1, W2, b2, W_mean, b_mean, W_logstd, b_logstd; weights `[out][in]` row-major.
    pub flat: Vec<f32>,
    /// Layer sizes `(obs, h1, h2)` (the action is 2).
    pub sizes: (usize, usize, usize),
    /// The world its blobs claim (team size, fingerprint, scenario id, action scale).
    pub world: WorldIdentity,
}

/// A uniform f32 in [lo, hi) from the top 24 bits of a draw.
fn uniform(rng: &mut Xoshiro256PlusPlus, lo: f32, hi: f32) -> f32 {
    let unit = (rng.next_u32() >> 8) as f32 / (1u32 << 24) as f32;
    lo + (hi - lo) * unit
}

impl ReferencePolicy {
    /// Weights drawn like PyTorch's default Linear init from a generator seeded with `seed`.
    pub fn random(scenario: Scenario, seed: u64) -> Self {
        ReferencePolicy::random_in(&WorldIdentity::preset(scenario), (HIDDEN, HIDDEN), seed)
    }

    /// Random weights of hidden widths `hidden` for a robot of `world` (any N, any observation
    /// length), drawn as [`ReferencePolicy::random`] does.
    pub fn random_in(world: &WorldIdentity, hidden: (usize, usize), seed: u64) -> Self {
        let obs = world.obs_dim;
        let (h1, h2) = hidden;
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let mut flat = Vec::new();
        for (fan_in, fan_out) in [(obs, h1), (h1, h2), (h2, ACT), (h2, ACT)] {
            let bound = 1.0 / (fan_in as f32).sqrt();
            for _ in 0..fan_in * fan_out + fan_out {
                flat.push(uniform(&mut rng, -bound, bound));
            }
        }
        let scenario = world.preset.unwrap_or(match world.spec.task {
            crate::world::swarm::TaskFamily::Navigation => Scenario::SimpleSpread,
            crate::world::swarm::TaskFamily::Pursuit => Scenario::SimpleTagCoop,
        });
        ReferencePolicy {
            scenario,
            flat,
            sizes: (obs, h1, h2),
            world: *world,
        }
    }

    /// Observation size.
    pub fn obs_dim(&self) -> usize {
        self.sizes.0
    }

    /// The heads (μ, clamped log σ) in f64, computed plainly layer by layer.
    pub fn heads_f64(&self, obs: &[f32]) -> ([f64; ACT], [f64; ACT]) {
        let n = self.obs_dim();
        assert_eq!(obs.len(), n, "observation length");
        let mut rest: &[f32] = &self.flat;
        let mut take = |len: usize| {
            let (head, tail) = rest.split_at(len);
            rest = tail;
            head
        };
        let dense = |w: &[f32], b: &[f32], x: &[f64], relu: bool| -> Vec<f64> {
            let out = b.len();
            (0..out)
                .map(|j| {
                    let s: f64 = b[j] as f64
                        + (0..x.len())
                            .map(|i| w[j * x.len() + i] as f64 * x[i])
                            .sum::<f64>();
                    if relu {
                        s.max(0.0)
                    } else {
                        s
                    }
                })
                .collect()
        };
        let x: Vec<f64> = obs.iter().map(|&v| v as f64).collect();
        let (_, n1, n2) = self.sizes;
        let (w1, b1) = (take(n1 * n), take(n1));
        let h1 = dense(w1, b1, &x, true);
        let (w2, b2) = (take(n2 * n1), take(n2));
        let h2 = dense(w2, b2, &h1, true);
        let (wm, bm) = (take(ACT * n2), take(ACT));
        let mean = dense(wm, bm, &h2, false);
        let (ws, bs) = (take(ACT * n2), take(ACT));
        let log_std = dense(ws, bs, &h2, false);
        (
            [mean[0], mean[1]],
            [log_std[0].clamp(-20.0, 2.0), log_std[1].clamp(-20.0, 2.0)],
        )
    }

    /// Deterministic action tanh(μ) in f64.
    pub fn act_f64(&self, obs: &[f32]) -> [f64; ACT] {
        self.heads_f64(obs).0.map(f64::tanh)
    }

    /// Sampled action tanh(μ + σ·ε) in f64.
    pub fn act_with_eps_f64(&self, obs: &[f32], eps: &[f32; ACT]) -> [f64; ACT] {
        let (mean, log_std) = self.heads_f64(obs);
        [0, 1].map(|d| (mean[d] + log_std[d].exp() * eps[d] as f64).tanh())
    }

    /// Blob metadata for robot `agent` with the SPEC head constants.
    pub fn meta(&self, agent: u8) -> BlobMeta {
        let scenario = blob_scenario(&self.world.spec);
        BlobMeta {
            scenario,
            agent_index: agent,
            algorithm: Algorithm::Mambpo,
            sizes: LayerSizes {
                obs: self.obs_dim() as u16,
                h1: self.sizes.1 as u16,
                h2: self.sizes.2 as u16,
                act: ACT as u16,
            },
            log_std_min: -20.0,
            log_std_max: 2.0,
            action_scale: self.world.spec.robots.accel as f32,
            seed: 0,
            episodes_trained: 0,
            run_id: *b"testkit-random\0\0",
            n_robots: self.world.n_robots as u16,
            fingerprint: self.world.fingerprint,
        }
    }

    /// Observations for golden pairs and checks: seeded, roughly the range the worlds produce.
    pub fn sample_observations(&self, count: usize, seed: u64) -> Vec<Vec<f32>> {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        (0..count)
            .map(|_| {
                (0..self.obs_dim())
                    .map(|_| uniform(&mut rng, -1.5, 1.5))
                    .collect()
            })
            .collect()
    }

    /// A blob for robot `agent` with `golden` golden pairs whose actions come from the f64
    /// forward pass (rounded to f32), as a trainer would export them.
    pub fn blob(&self, agent: u8, golden: usize) -> Vec<u8> {
        let obs = self.sample_observations(golden, 0x601D + u64::from(agent));
        let actions: Vec<[f32; ACT]> = obs
            .iter()
            .map(|o| self.act_f64(o).map(|a| a as f32))
            .collect();
        let pairs: Vec<GoldenRef<'_>> = obs
            .iter()
            .zip(&actions)
            .map(|(o, a)| GoldenRef { obs: o, action: a })
            .collect();
        // The weights, sizes and golden pairs are well-formed by construction.
        blob::encode(&self.meta(agent), &self.flat, &pairs).expect("testkit blob encodes")
    }
}

/// A team of three independent random policies (seeds `seed`, `seed+1`, `seed+2`).
pub fn random_team(scenario: Scenario, seed: u64) -> [ReferencePolicy; 3] {
    [0, 1, 2].map(|k| ReferencePolicy::random(scenario, seed + k))
}

/// The team's blobs, robot i's at index i, each with `golden` golden pairs.
pub fn team_blobs(team: &[ReferencePolicy; 3], golden: usize) -> [Vec<u8>; 3] {
    [0u8, 1, 2].map(|k| team[k as usize].blob(k, golden))
}

/// A trajectory file as a trainer would write it, with `team` as the trainer: closed-loop
/// episodes `0..episodes` of `seed` driven by the f64 reference actions (rounded to f32, as the
/// trainer's networks output them), and every visited observation as an open-loop record with a
/// seeded ε.
pub fn reference_trajectories(
    team: &[ReferencePolicy; 3],
    seed: u64,
    episodes: u64,
) -> crate::trajectory::TrajectoryFile {
    use crate::trajectory::{
        ActionRecord, ClosedLoopEpisode, RobotTrajectory, TrajectoryFile, TRAJECTORY_FORMAT_VERSION,
    };
    use crate::world::{episode_rng, Env, EnvConfig, MAX_OBS_DIM};
    let scenario = team[0].scenario;
    let mut env = Env::new(EnvConfig::new(scenario));
    let mut noise = Xoshiro256PlusPlus::seed_from_u64(seed ^ 0xE95);
    let mut robots: Vec<RobotTrajectory> = (0..3)
        .map(|agent| RobotTrajectory {
            agent,
            records: Vec::new(),
        })
        .collect();
    let mut closed = Vec::new();
    for episode in 0..episodes {
        let mut rng = episode_rng(seed, episode);
        env.reset(&mut rng);
        let mut positions = vec![env.agent_positions().to_vec()];
        let mut actions = Vec::new();
        for _ in 0..crate::world::EPISODE_LEN {
            let mut act = [[0.0f32; 2]; 3];
            for (i, robot) in robots.iter_mut().enumerate() {
                let mut obs = [0.0; MAX_OBS_DIM];
                env.observe(i, &mut obs);
                let obs: Vec<f32> = obs[..scenario.obs_dim()]
                    .iter()
                    .map(|&v| v as f32)
                    .collect();
                act[i] = team[i].act_f64(&obs).map(|a| a as f32);
                // A crude but seeded normal: sum of uniforms minus its mean (only its
                // reproducibility matters here).
                let eps = [0, 1]
                    .map(|_| (0..12).map(|_| uniform(&mut noise, 0.0, 1.0)).sum::<f32>() - 6.0);
                let sampled = team[i].act_with_eps_f64(&obs, &eps).map(|a| a as f32);
                robot.records.push(ActionRecord {
                    obs,
                    det_action: act[i],
                    eps,
                    sampled_action: sampled,
                });
            }
            let act64 = act.map(|a| a.map(f64::from));
            env.step(&act64, &mut rng);
            actions.push(act.to_vec());
            positions.push(env.agent_positions().to_vec());
        }
        closed.push(ClosedLoopEpisode {
            seed,
            episode,
            positions,
            actions,
        });
    }
    TrajectoryFile {
        format_version: TRAJECTORY_FORMAT_VERSION,
        scenario,
        spec: None,
        provenance: "testkit reference policies".into(),
        robots,
        episodes: closed,
    }
}

/// A team of `world.n_robots` independent random policies of hidden widths `hidden` (seeds
/// `seed`, `seed+1`, …) for a configured swarm.
pub fn random_swarm_team(
    world: &WorldIdentity,
    hidden: (usize, usize),
    seed: u64,
) -> Vec<ReferencePolicy> {
    (0..world.n_robots as u64)
        .map(|k| ReferencePolicy::random_in(world, hidden, seed + k))
        .collect()
}

/// A team's blobs, robot i's at index i, each with `golden` golden pairs.
pub fn swarm_blobs(team: &[ReferencePolicy], golden: usize) -> Vec<Vec<u8>> {
    team.iter()
        .enumerate()
        .map(|(k, p)| p.blob(k as u8, golden))
        .collect()
}

/// [`reference_trajectories`] for any world: closed-loop episodes in a `SwarmWorld` of the
/// team's world driven by the f64 reference actions, in a version-2 file carrying the spec.
pub fn swarm_trajectories(
    team: &[ReferencePolicy],
    seed: u64,
    episodes: u64,
) -> crate::trajectory::TrajectoryFile {
    use crate::trajectory::{
        ActionRecord, ClosedLoopEpisode, RobotTrajectory, TrajectoryFile,
        TRAJECTORY_FORMAT_VERSION_SPEC,
    };
    use crate::world::episode_rng;
    use crate::world::swarm::SwarmWorld;
    let world = team[0].world;
    let mut sw = SwarmWorld::new(world.spec).expect("the team's world is valid");
    let (n, dim) = (sw.n_robots(), sw.obs_dim());
    let mut noise = Xoshiro256PlusPlus::seed_from_u64(seed ^ 0xE95);
    let mut robots: Vec<RobotTrajectory> = (0..n)
        .map(|agent| RobotTrajectory {
            agent,
            records: Vec::new(),
        })
        .collect();
    let mut closed = Vec::new();
    let mut all = vec![0.0; n * dim];
    for episode in 0..episodes {
        let mut rng = episode_rng(seed, episode);
        sw.reset(&mut rng);
        let mut positions = vec![sw.agent_positions().to_vec()];
        let mut actions = Vec::new();
        for _ in 0..sw.episode_len() {
            sw.observe_all(&mut all)
                .expect("buffer of the joint length");
            let mut act = vec![[0.0f32; 2]; n];
            for (i, robot) in robots.iter_mut().enumerate() {
                let obs: Vec<f32> = all[i * dim..(i + 1) * dim]
                    .iter()
                    .map(|&v| v as f32)
                    .collect();
                act[i] = team[i].act_f64(&obs).map(|a| a as f32);
                let eps = [0, 1]
                    .map(|_| (0..12).map(|_| uniform(&mut noise, 0.0, 1.0)).sum::<f32>() - 6.0);
                let sampled = team[i].act_with_eps_f64(&obs, &eps).map(|a| a as f32);
                robot.records.push(ActionRecord {
                    obs,
                    det_action: act[i],
                    eps,
                    sampled_action: sampled,
                });
            }
            let act64: Vec<[f64; 2]> = act.iter().map(|a| a.map(f64::from)).collect();
            sw.step(&act64, &mut rng).expect("one action per robot");
            actions.push(act);
            positions.push(sw.agent_positions().to_vec());
        }
        closed.push(ClosedLoopEpisode {
            seed,
            episode,
            positions,
            actions,
        });
    }
    TrajectoryFile {
        format_version: TRAJECTORY_FORMAT_VERSION_SPEC,
        scenario: team[0].scenario,
        spec: Some(world.spec),
        provenance: "testkit reference policies (swarm)".into(),
        robots,
        episodes: closed,
    }
}

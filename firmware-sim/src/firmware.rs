//! One robot's firmware, and a swarm of them driving the particle world.
//!
//! This is Centralized Learning for Decentralized Execution made concrete. After training each
//! robot is an independent [`Robot`]: it owns the weights decoded from *its own* blob bytes, knows
//! its agent index and scenario, optionally owns a seeded generator for stochastic actions, and
//! maps *its own* observation to an action. Nothing in a robot can see another robot.
//!
//! Layers, top to bottom:
//! * [`Swarm`]: loads `robot_<i>.blob` for every robot from a directory and runs evaluation
//!   episodes; each step it writes robot *i*'s observation into one buffer and hands only that
//!   buffer to robot *i*;
//! * [`Robot::boot`]: validates the blob (structure and CRC in `policy-core`, then scenario, agent
//!   index and layer sizes here) and runs the boot self-test on the blob's golden pairs;
//! * [`Robot::control_step`]: observation → action, no allocation;
//! * [`OnboardActor`]: the one place that dispatches between the spread (18-dim) and tag
//!   (16-dim) actor types.

use std::path::{Path, PathBuf};

use policy_core::blob::{self, SelfTestReport, SELF_TEST_TOLERANCE};
use policy_core::{BlobError, BlobMeta, Policy, SelfTestError, SpreadActor, TagActor};
use rand_core::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::manifest::{check_swarm, ManifestError, SwarmDifference, SwarmManifest, MANIFEST_FILE};
use crate::world::{
    episode_rng, Env, EnvConfig, EpisodeOutcome, EpisodeTracker, ObsBuf, Scenario, StepInfo, Vec2,
    ACT_DIM, EPISODE_LEN, N_AGENTS,
};

/// Why a robot refused to start (or a swarm could not be assembled). Every variant names the
/// robot it is about.
#[derive(Debug, thiserror::Error)]
pub enum FirmwareError {
    /// The blob file could not be read.
    #[error("robot {robot}: cannot read blob {path}: {cause}")]
    Io {
        /// Robot (agent) index.
        robot: usize,
        /// The blob file.
        path: PathBuf,
        /// The I/O error.
        cause: std::io::Error,
    },
    /// `policy-core` rejected the bytes (truncated, corrupted, bad header, wrong layer sizes…).
    #[error("robot {robot}: invalid blob: {cause}")]
    Blob {
        /// Robot (agent) index.
        robot: usize,
        /// What `policy-core` found.
        cause: BlobError,
    },
    /// The blob belongs to the other task.
    #[error("robot {robot}: blob is for scenario {found}, but the swarm runs {expected}")]
    WrongScenario {
        /// Robot (agent) index.
        robot: usize,
        /// The swarm's scenario.
        expected: Scenario,
        /// The blob's scenario.
        found: Scenario,
    },
    /// The blob belongs to another robot of the team.
    #[error("robot {robot}: blob was exported for agent {found}, not for this robot")]
    WrongAgent {
        /// Robot (agent) index the blob was loaded for.
        robot: usize,
        /// Agent index recorded in the blob.
        found: u8,
    },
    /// The boot self-test did not reproduce the trainer's golden actions.
    #[error("robot {robot}: boot self-test failed, refusing to start: {cause}")]
    SelfTest {
        /// Robot (agent) index.
        robot: usize,
        /// Which pair failed and by how much.
        cause: SelfTestError,
    },
    /// The blob carries no golden pairs, so the boot self-test cannot check anything.
    #[error("robot {robot}: blob has no golden pairs; the boot self-test cannot run")]
    NoGoldenPairs {
        /// Robot (agent) index.
        robot: usize,
    },
    /// A file in the blob directory claims a robot the scenario does not have.
    #[error("{path}: the swarm has robots 0..{N_AGENTS} only")]
    ExtraRobot {
        /// The unexpected blob file.
        path: PathBuf,
    },
    /// The blob directory itself cannot be listed.
    #[error("the blobs do not form one swarm: {}", .differences.iter().map(ToString::to_string).collect::<Vec<_>>().join("; "))]
    MixedSwarm {
        /// Every difference found.
        differences: Vec<SwarmDifference>,
    },
    /// The manifest beside the blobs could not be read.
    #[error("swarm manifest: {0}")]
    Manifest(#[from] ManifestError),
    /// The blob directory could not be listed.
    #[error("cannot list blob directory {path}: {cause}")]
    Directory {
        /// The directory.
        path: PathBuf,
        /// The I/O error.
        cause: std::io::Error,
    },
}

/// The policy-core scenario id a world scenario is stored under.
fn blob_scenario(scenario: Scenario) -> blob::Scenario {
    match scenario {
        Scenario::SimpleSpread => blob::Scenario::SimpleSpread,
        Scenario::SimpleTagCoop => blob::Scenario::SimpleTagCoop,
    }
}

/// The world scenario of a blob's scenario id.
fn world_scenario(scenario: blob::Scenario) -> Scenario {
    match scenario {
        blob::Scenario::SimpleSpread => Scenario::SimpleSpread,
        blob::Scenario::SimpleTagCoop => Scenario::SimpleTagCoop,
    }
}

/// The decoded weights of one robot: the only place where the two scenarios' actor types differ.
/// Boxed because one actor is ~77 KB; the box is made once at boot, never in the control step.
#[derive(Clone, Debug)]
pub enum OnboardActor {
    /// simple_spread: 18 → 128 → 128 → 2.
    Spread(Box<SpreadActor>),
    /// simple_tag_coop: 16 → 128 → 128 → 2.
    Tag(Box<TagActor>),
}

/// A decoded blob before the firmware has judged its self-test.
struct Decoded {
    actor: OnboardActor,
    meta: BlobMeta,
    self_test: Result<SelfTestReport, SelfTestError>,
}

/// Runs `$body` with `$actor` bound to the concrete actor and `$obs_dim` to its input size, so
/// every operation is written once for both scenarios.
macro_rules! with_actor {
    ($self:expr, |$actor:ident, $obs_dim:ident| $body:expr) => {
        match $self {
            OnboardActor::Spread($actor) => {
                #[allow(dead_code)]
                const $obs_dim: usize = 18;
                $body
            }
            OnboardActor::Tag($actor) => {
                #[allow(dead_code)]
                const $obs_dim: usize = 16;
                $body
            }
        }
    };
}

/// First `N` entries of an observation as the f32 the network takes (`N` ≤ 18 by construction).
fn obs_f32<const N: usize>(obs: &ObsBuf) -> [f32; N] {
    core::array::from_fn(|k| obs[k] as f32)
}

impl OnboardActor {
    /// Decodes `bytes` into the actor type of `scenario` and returns it with the blob's
    /// metadata and self-test result.
    fn decode(bytes: &[u8], scenario: Scenario) -> Result<Decoded, BlobError> {
        fn load<const OBS: usize>(
            bytes: &[u8],
            actor: &mut policy_core::Actor<OBS, 128, 128, 2>,
        ) -> Result<(BlobMeta, Result<SelfTestReport, SelfTestError>), BlobError> {
            let info = blob::decode_into(bytes, actor)?;
            let test = blob::self_test(actor, &info.golden, SELF_TEST_TOLERANCE);
            Ok((info.meta, test))
        }
        let mut actor = match scenario {
            Scenario::SimpleSpread => OnboardActor::Spread(SpreadActor::boxed_zeroed()),
            Scenario::SimpleTagCoop => OnboardActor::Tag(TagActor::boxed_zeroed()),
        };
        let (meta, self_test) = with_actor!(&mut actor, |a, OBS| load(bytes, a)?);
        Ok(Decoded {
            actor,
            meta,
            self_test,
        })
    }

    /// Deterministic action tanh(μ(o)) from the first `obs_dim` entries of `obs`.
    pub fn act(&self, obs: &ObsBuf) -> [f32; ACT_DIM] {
        with_actor!(self, |a, OBS| a.act(&obs_f32::<OBS>(obs)))
    }

    /// Deterministic action for an f32 observation of exactly the scenario's length (validate).
    pub fn act_f32(&self, obs: &[f32]) -> Option<[f32; ACT_DIM]> {
        with_actor!(self, |a, OBS| Some(a.act(obs.try_into().ok()?)))
    }

    /// Sampled action tanh(μ + σ·ε) for an f32 observation and a given ε (validate).
    pub fn act_with_eps_f32(&self, obs: &[f32], eps: &[f32; ACT_DIM]) -> Option<[f32; ACT_DIM]> {
        with_actor!(self, |a, OBS| Some(
            a.act_with_eps(obs.try_into().ok()?, eps).action
        ))
    }

    /// Sampled action with ε drawn from `rng`.
    pub fn sample(&self, obs: &ObsBuf, rng: &mut Xoshiro256PlusPlus) -> [f32; ACT_DIM] {
        with_actor!(self, |a, OBS| a.sample(&obs_f32::<OBS>(obs), rng).action)
    }

    /// Bytes this actor occupies in RAM (the boxed weights).
    pub fn weights_ram_bytes(&self) -> usize {
        match self {
            OnboardActor::Spread(_) => core::mem::size_of::<SpreadActor>(),
            OnboardActor::Tag(_) => core::mem::size_of::<TagActor>(),
        }
    }

    /// The flat weights in blob order (for round-trip checks).
    pub fn flat_weights(&self) -> Vec<f32> {
        with_actor!(self, |a, OBS| {
            let mut out = vec![0.0; policy_core::Actor::<OBS, 128, 128, 2>::PARAM_COUNT];
            // The vector has exactly the actor's parameter count, so this cannot fail.
            let _ = a.write_flat(&mut out);
            out
        })
    }
}

/// The generator of robot `agent`'s exploration noise in a run seeded `seed`: one base stream
/// per seed, long-jumped once per robot so the robots' streams never overlap, and domain-separated
/// from the env's [`episode_rng`] streams.
pub fn robot_rng(seed: u64, agent: usize) -> Xoshiro256PlusPlus {
    const EXPLORATION_DOMAIN: u64 = 0x0B0A_7D5E_ED00_0000;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed ^ EXPLORATION_DOMAIN);
    for _ in 0..=agent {
        rng.long_jump();
    }
    rng
}

/// One robot: its own actor, index, scenario and (for stochastic actions) its own generator.
#[derive(Clone, Debug)]
pub struct Robot {
    agent: usize,
    scenario: Scenario,
    actor: OnboardActor,
    meta: BlobMeta,
    self_test: SelfTestReport,
    noise: Option<Xoshiro256PlusPlus>,
}

impl Robot {
    /// Boots robot `agent` of a `scenario` swarm from its blob bytes: decodes and checks the blob
    /// (scenario, agent index, layer sizes), then runs the self-test on its golden pairs and
    /// refuses to start if any golden action is off by more than
    /// [`policy_core::blob::SELF_TEST_TOLERANCE`] or if there are none. Deterministic actions;
    /// see [`Robot::with_noise`].
    pub fn boot(bytes: &[u8], agent: usize, scenario: Scenario) -> Result<Self, FirmwareError> {
        let meta = blob::inspect(bytes).map_err(|cause| FirmwareError::Blob {
            robot: agent,
            cause,
        })?;
        let found = world_scenario(meta.scenario);
        if found != scenario {
            return Err(FirmwareError::WrongScenario {
                robot: agent,
                expected: scenario,
                found,
            });
        }
        if usize::from(meta.agent_index) != agent {
            return Err(FirmwareError::WrongAgent {
                robot: agent,
                found: meta.agent_index,
            });
        }
        let Decoded {
            actor,
            meta,
            self_test,
        } = OnboardActor::decode(bytes, scenario).map_err(|cause| FirmwareError::Blob {
            robot: agent,
            cause,
        })?;
        debug_assert_eq!(blob_scenario(scenario), meta.scenario);
        let self_test = self_test.map_err(|cause| FirmwareError::SelfTest {
            robot: agent,
            cause,
        })?;
        if self_test.pairs == 0 {
            return Err(FirmwareError::NoGoldenPairs { robot: agent });
        }
        Ok(Robot {
            agent,
            scenario,
            actor,
            meta,
            self_test,
            noise: None,
        })
    }

    /// Switches to stochastic actions drawn with this robot's own generator.
    pub fn with_noise(mut self, rng: Xoshiro256PlusPlus) -> Self {
        self.noise = Some(rng);
        self
    }

    /// The control step: this robot's observation (the first `obs_dim` entries of `obs`) to its
    /// action in (−1, 1)², which the world scales to a force. Allocates nothing.
    pub fn control_step(&mut self, obs: &ObsBuf) -> [f64; ACT_DIM] {
        let a = match &mut self.noise {
            None => self.actor.act(obs),
            Some(rng) => self.actor.sample(obs, rng),
        };
        a.map(f64::from)
    }

    /// Whether the robot samples its actions (see [`Robot::with_noise`]).
    pub fn is_stochastic(&self) -> bool {
        self.noise.is_some()
    }

    /// Robot (agent) index.
    pub fn agent(&self) -> usize {
        self.agent
    }

    /// The scenario the robot was trained for.
    pub fn scenario(&self) -> Scenario {
        self.scenario
    }

    /// The blob's metadata.
    pub fn meta(&self) -> &BlobMeta {
        &self.meta
    }

    /// What the boot self-test measured.
    pub fn self_test(&self) -> SelfTestReport {
        self.self_test
    }

    /// The decoded actor.
    pub fn actor(&self) -> &OnboardActor {
        &self.actor
    }
}

/// The blob file of robot `agent` in a directory written by `host-trainer export`.
pub fn blob_path(dir: &Path, agent: usize) -> PathBuf {
    dir.join(format!("robot_{agent}.blob"))
}

/// Reads `robot_0.blob`, `robot_1.blob`, `robot_2.blob` from `dir`; a `robot_<k>.blob` for a
/// robot the team does not have is an error too, so a wrongly assembled directory is noticed.
pub fn read_blob_dir(dir: &Path) -> Result<[Vec<u8>; N_AGENTS], FirmwareError> {
    let entries = std::fs::read_dir(dir).map_err(|cause| FirmwareError::Directory {
        path: dir.to_owned(),
        cause,
    })?;
    for entry in entries.flatten() {
        let name = entry.file_name();
        let name = name.to_string_lossy();
        let index = name
            .strip_prefix("robot_")
            .and_then(|rest| rest.strip_suffix(".blob"))
            .and_then(|k| k.parse::<usize>().ok());
        if matches!(index, Some(k) if k >= N_AGENTS) {
            return Err(FirmwareError::ExtraRobot { path: entry.path() });
        }
    }
    let mut blobs: [Vec<u8>; N_AGENTS] = Default::default();
    for (agent, slot) in blobs.iter_mut().enumerate() {
        let path = blob_path(dir, agent);
        *slot = std::fs::read(&path).map_err(|cause| FirmwareError::Io {
            robot: agent,
            path,
            cause,
        })?;
    }
    Ok(blobs)
}

/// What to do with blobs that do not form one swarm.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mixing {
    /// Refuse to start ([`FirmwareError::MixedSwarm`]): the default everywhere.
    Refuse,
    /// Start anyway and report the differences (experiments with mixed teams).
    Allow,
}

/// What the swarm check of a blob directory found.
#[derive(Clone, Debug, PartialEq)]
pub struct SwarmCheck {
    /// Whether a `swarm.json` was there to check against (else robot 0's header was the
    /// reference and the blobs' CRCs were not checked).
    pub manifest: bool,
    /// Every difference found (empty: one swarm).
    pub differences: Vec<SwarmDifference>,
}

/// Everything recorded about one episode, for pictures and closed-loop checks.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeTrace {
    /// The scenario.
    pub scenario: Scenario,
    /// `positions[t]`: every world agent's position at time t (t = 0 reset, 1..=25 post-step).
    pub positions: Vec<Vec<Vec2>>,
    /// Landmark (spread) or obstacle (tag) positions; they never move.
    pub landmarks: Vec<Vec2>,
    /// `infos[t]`: benchmark info after step t+1.
    pub infos: Vec<StepInfo>,
    /// The outcome flags.
    pub outcome: EpisodeOutcome,
}

/// One action per robot, in agent order, in (−1, 1)².
pub type Actions = [[f64; ACT_DIM]; N_AGENTS];

/// The three robots of a team.
#[derive(Clone, Debug)]
pub struct Swarm {
    scenario: Scenario,
    robots: [Robot; N_AGENTS],
}

impl Swarm {
    /// Boots one robot per blob; `blobs[i]` must be robot i's blob. With `noise_seed`, every
    /// robot acts stochastically with its own generator [`robot_rng`].
    pub fn boot(
        blobs: &[Vec<u8>; N_AGENTS],
        scenario: Scenario,
        noise_seed: Option<u64>,
    ) -> Result<Self, FirmwareError> {
        let mut robots = Vec::with_capacity(N_AGENTS);
        for (agent, bytes) in blobs.iter().enumerate() {
            let robot = Robot::boot(bytes, agent, scenario)?;
            robots.push(match noise_seed {
                Some(seed) => robot.with_noise(robot_rng(seed, agent)),
                None => robot,
            });
        }
        let robots = robots
            .try_into()
            .unwrap_or_else(|_| unreachable!("one robot per blob"));
        Ok(Swarm { scenario, robots })
    }

    /// Reads the blobs of `dir` ([`read_blob_dir`]), boots them, and refuses them unless they
    /// form one swarm ([`crate::manifest::check_swarm`], against `swarm.json` when present).
    pub fn load_dir(
        dir: &Path,
        scenario: Scenario,
        noise_seed: Option<u64>,
    ) -> Result<Self, FirmwareError> {
        Swarm::load_dir_checked(dir, scenario, noise_seed, Mixing::Refuse).map(|(swarm, _)| swarm)
    }

    /// [`Swarm::load_dir`], with the choice of what to do with a mixed swarm; returns what the
    /// swarm check found (under [`Mixing::Allow`] the differences are not an error).
    pub fn load_dir_checked(
        dir: &Path,
        scenario: Scenario,
        noise_seed: Option<u64>,
        mixing: Mixing,
    ) -> Result<(Self, SwarmCheck), FirmwareError> {
        let blobs = read_blob_dir(dir)?;
        let manifest = SwarmManifest::read_if_present(&dir.join(MANIFEST_FILE))?;
        let swarm = Swarm::boot(&blobs, scenario, noise_seed)?;
        let metas: Vec<BlobMeta> = swarm.robots.iter().map(|r| *r.meta()).collect();
        let check = SwarmCheck {
            manifest: manifest.is_some(),
            differences: check_swarm(&metas, &blobs, manifest.as_ref()),
        };
        match mixing {
            Mixing::Refuse if !check.differences.is_empty() => Err(FirmwareError::MixedSwarm {
                differences: check.differences,
            }),
            _ => Ok((swarm, check)),
        }
    }

    /// The scenario.
    pub fn scenario(&self) -> Scenario {
        self.scenario
    }

    /// The robots, in agent order.
    pub fn robots(&self) -> &[Robot; N_AGENTS] {
        &self.robots
    }

    /// One decentralised control step: robot i sees only its own observation, written into a
    /// buffer of its own. Allocates nothing.
    pub fn act(&mut self, env: &Env) -> Actions {
        let mut actions = [[0.0; ACT_DIM]; N_AGENTS];
        for (robot, action) in self.robots.iter_mut().zip(&mut actions) {
            let mut own_obs: ObsBuf = [0.0; crate::world::MAX_OBS_DIM];
            env.observe(robot.agent, &mut own_obs);
            *action = robot.control_step(&own_obs);
        }
        actions
    }

    /// Runs evaluation episode `episode` of a run seeded `seed`: the env is reset and the prey
    /// driven by [`episode_rng`]`(seed, episode)`, exactly as the trainer's evaluation does.
    /// `record` sees the reset state (with `None`), then after every step the new state with
    /// the actions taken and the step's info; pass `|_, _| {}` to record nothing.
    pub fn run_episode(
        &mut self,
        env: &mut Env,
        seed: u64,
        episode: u64,
        mut record: impl FnMut(&Env, Option<(&Actions, &StepInfo)>),
    ) -> EpisodeOutcome {
        let mut rng = episode_rng(seed, episode);
        env.reset(&mut rng);
        record(env, None);
        let mut tracker = EpisodeTracker::new(self.scenario);
        for _ in 0..EPISODE_LEN {
            let actions = self.act(env);
            let info = env.step(&actions, &mut rng);
            tracker.record(&info);
            record(env, Some((&actions, &info)));
        }
        tracker.outcome()
    }

    /// Like [`Swarm::run_episode`] but keeps the whole trajectory (allocates; for rendering).
    pub fn trace_episode(&mut self, env: &mut Env, seed: u64, episode: u64) -> EpisodeTrace {
        let mut positions = Vec::with_capacity(EPISODE_LEN + 1);
        let mut infos = Vec::with_capacity(EPISODE_LEN);
        let outcome = self.run_episode(env, seed, episode, |env, info| {
            positions.push(env.agent_positions().to_vec());
            infos.extend(info.map(|(_, i)| *i));
        });
        EpisodeTrace {
            scenario: self.scenario,
            positions,
            landmarks: env.landmark_positions().to_vec(),
            infos,
            outcome,
        }
    }
}

/// What `firmware-sim run` reports; the same quantities as the trainer's evaluation (SPEC §8).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RunSummary {
    /// The scenario.
    pub scenario: Scenario,
    /// Episodes run (episode indices 0..episodes).
    pub episodes: u64,
    /// Seed of [`episode_rng`].
    pub seed: u64,
    /// Whether actions were sampled (`--stochastic`) rather than tanh(μ).
    pub stochastic: bool,
    /// Mean episode return (sum of the 25 team rewards).
    pub mean_return: f64,
    /// Fraction of successful episodes (spread: covered and no collision; tag: caught).
    pub success_rate: f64,
    /// Navigation only: the failure breakdown, each a fraction of the failed episodes.
    pub nav_failures: Option<NavFailureBreakdown>,
}

/// Navigation failure categories as fractions of the failed episodes (paper Sec. IV-C).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NavFailureBreakdown {
    /// Failed episodes.
    pub failed: u64,
    /// Landmarks covered at some step, but a collision.
    pub collision_only: f64,
    /// No collision, never all covered.
    pub not_covered_only: f64,
    /// Never covered and a collision.
    pub both: f64,
}

/// Summarises episode outcomes.
pub fn summarize(
    scenario: Scenario,
    seed: u64,
    stochastic: bool,
    outcomes: &[EpisodeOutcome],
) -> RunSummary {
    use crate::world::NavFailure;
    let n = outcomes.len().max(1) as f64;
    let mean_return = outcomes.iter().map(|o| o.ret).sum::<f64>() / n;
    let successes = outcomes.iter().filter(|o| o.success()).count();
    let nav_failures = (scenario == Scenario::SimpleSpread).then(|| {
        let count = |kind| {
            outcomes
                .iter()
                .filter(|o| o.nav_failure() == Some(kind))
                .count() as f64
        };
        let failed = outcomes.len() - successes;
        let denom = failed.max(1) as f64;
        NavFailureBreakdown {
            failed: failed as u64,
            collision_only: count(NavFailure::CollisionOnly) / denom,
            not_covered_only: count(NavFailure::NotCoveredOnly) / denom,
            both: count(NavFailure::Both) / denom,
        }
    });
    RunSummary {
        scenario,
        episodes: outcomes.len() as u64,
        seed,
        stochastic,
        mean_return,
        success_rate: successes as f64 / n,
        nav_failures,
    }
}

/// Runs `episodes` evaluation episodes (indices 0..episodes) and summarises them.
pub fn run_swarm(
    swarm: &mut Swarm,
    seed: u64,
    episodes: u64,
    stochastic: bool,
) -> (RunSummary, Vec<EpisodeOutcome>) {
    let mut env = Env::new(EnvConfig::new(swarm.scenario()));
    let outcomes: Vec<EpisodeOutcome> = (0..episodes)
        .map(|e| swarm.run_episode(&mut env, seed, e, |_, _| {}))
        .collect();
    (
        summarize(swarm.scenario(), seed, stochastic, &outcomes),
        outcomes,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testkit::{random_team, team_blobs, ReferencePolicy};
    use crate::world::MAX_OBS_DIM;
    use policy_core::blob::{GoldenRef, LayerSizes};
    use rand_core::RngCore;

    /// The f32 rounding of a 128-term sum differs from f64 by ~1e-6 (policy-core's tolerance).
    const ACTION_TOL: f64 = 1e-5;

    fn spread_team() -> ([ReferencePolicy; 3], [Vec<u8>; 3]) {
        let team = random_team(Scenario::SimpleSpread, 11);
        let blobs = team_blobs(&team, 4);
        (team, blobs)
    }

    fn random_state(env: &mut Env, seed: u64) {
        let mut rng = episode_rng(seed, 99);
        env.reset(&mut rng);
        // Give every agent a velocity too, so velocity entries of the observation matter.
        let n = env.scenario().n_world_agents();
        let vel: Vec<Vec2> = (0..n)
            .map(|_| {
                let mut v = [0.0; 2];
                for c in &mut v {
                    *c = (rng.next_u32() as f64 / u32::MAX as f64) * 2.0 - 1.0;
                }
                v
            })
            .collect();
        let pos = env.agent_positions().to_vec();
        let lm = env.landmark_positions().to_vec();
        env.set_state(&pos, &vel, &lm).unwrap();
    }

    #[test]
    fn weights_round_trip_blob_to_firmware_with_zero_difference() {
        let (team, blobs) = spread_team();
        let swarm = Swarm::boot(&blobs, Scenario::SimpleSpread, None).unwrap();
        for (robot, policy) in swarm.robots().iter().zip(&team) {
            let back: Vec<u32> = robot
                .actor()
                .flat_weights()
                .iter()
                .map(|w| w.to_bits())
                .collect();
            let orig: Vec<u32> = policy.flat.iter().map(|w| w.to_bits()).collect();
            assert_eq!(back, orig, "robot {}", robot.agent());
            assert_eq!(robot.self_test().pairs, 4);
        }
    }

    #[test]
    fn onboard_actions_match_an_independent_f64_forward_pass() {
        for scenario in Scenario::ALL {
            let team = random_team(scenario, 5);
            let mut swarm = Swarm::boot(&team_blobs(&team, 2), scenario, None).unwrap();
            let mut env = Env::new(EnvConfig::new(scenario));
            for s in 0..20 {
                random_state(&mut env, s);
                let actions = swarm.act(&env);
                for i in 0..N_AGENTS {
                    let mut obs = [0.0; MAX_OBS_DIM];
                    env.observe(i, &mut obs);
                    let obs32: Vec<f32> = obs[..scenario.obs_dim()]
                        .iter()
                        .map(|&v| v as f32)
                        .collect();
                    let want = team[i].act_f64(&obs32);
                    for d in 0..ACT_DIM {
                        assert!(
                            (actions[i][d] - want[d]).abs() < ACTION_TOL,
                            "{scenario} robot {i}: {} vs {}",
                            actions[i][d],
                            want[d]
                        );
                    }
                }
            }
        }
    }

    /// A robot's action depends on its own observation only: changing another robot's state in
    /// a way its observation does not show (that robot's velocity) leaves it bit-identical.
    #[test]
    fn a_robots_action_depends_on_its_own_observation_only() {
        for scenario in Scenario::ALL {
            let team = random_team(scenario, 21);
            let mut swarm = Swarm::boot(&team_blobs(&team, 1), scenario, None).unwrap();
            let mut env = Env::new(EnvConfig::new(scenario));
            for s in 0..10 {
                random_state(&mut env, s);
                let before = swarm.act(&env);
                let mut obs_before = [[0.0; MAX_OBS_DIM]; N_AGENTS];
                env.observe_all(&mut obs_before);
                for j in 0..N_AGENTS {
                    let pos = env.agent_positions().to_vec();
                    let mut vel = env.agent_velocities().to_vec();
                    vel[j] = [vel[j][0] + 0.37, vel[j][1] - 0.21];
                    let lm = env.landmark_positions().to_vec();
                    let mut changed = env.clone();
                    changed.set_state(&pos, &vel, &lm).unwrap();
                    let after = swarm.act(&changed);
                    let mut obs_after = [[0.0; MAX_OBS_DIM]; N_AGENTS];
                    changed.observe_all(&mut obs_after);
                    for i in (0..N_AGENTS).filter(|&i| i != j) {
                        assert_eq!(obs_before[i], obs_after[i], "precondition");
                        assert_eq!(
                            before[i].map(f64::to_bits),
                            after[i].map(f64::to_bits),
                            "{scenario}: robot {i} reacted to robot {j}'s hidden state"
                        );
                    }
                    // Robot j itself sees its own velocity, so the check above is not vacuous.
                    assert_ne!(before[j], after[j], "{scenario}: robot {j}");
                }
            }
        }
    }

    #[test]
    fn a_failing_self_test_refuses_to_start_and_says_which_robot_and_by_how_much() {
        let policy = ReferencePolicy::random(Scenario::SimpleSpread, 3);
        let obs = policy.sample_observations(2, 1);
        let good = policy.act_f64(&obs[0]).map(|a| a as f32);
        let bad = [good[0] + 1e-3, good[1]];
        let second = policy.act_f64(&obs[1]).map(|a| a as f32);
        let golden = [
            GoldenRef {
                obs: &obs[1],
                action: &second,
            },
            GoldenRef {
                obs: &obs[0],
                action: &bad,
            },
        ];
        let bytes = blob::encode(&policy.meta(1), &policy.flat, &golden).unwrap();
        let err = Robot::boot(&bytes, 1, Scenario::SimpleSpread).unwrap_err();
        match &err {
            FirmwareError::SelfTest { robot, cause } => {
                assert_eq!(*robot, 1);
                assert_eq!(cause.pair, 1);
                assert!((cause.max_abs_error - 1e-3).abs() < 1e-5, "{cause}");
            }
            other => panic!("wrong error {other}"),
        }
        let text = err.to_string();
        assert!(
            text.starts_with("robot 1:") && text.contains("self-test"),
            "{text}"
        );

        let none = blob::encode(&policy.meta(1), &policy.flat, &[]).unwrap();
        assert!(matches!(
            Robot::boot(&none, 1, Scenario::SimpleSpread),
            Err(FirmwareError::NoGoldenPairs { robot: 1 })
        ));
    }

    #[test]
    fn every_bad_blob_is_a_clear_error_naming_the_robot() {
        let (team, blobs) = spread_team();
        let good = &blobs[2];
        let boot = |bytes: &[u8]| Robot::boot(bytes, 2, Scenario::SimpleSpread).unwrap_err();

        let truncated = boot(&good[..good.len() - 100]);
        assert!(matches!(
            truncated,
            FirmwareError::Blob {
                robot: 2,
                cause: BlobError::Truncated { .. }
            }
        ));
        let empty = boot(&[]);
        assert!(matches!(empty, FirmwareError::Blob { robot: 2, .. }));

        let mut corrupted = good.clone();
        corrupted[1000] ^= 0x40;
        assert!(matches!(
            boot(&corrupted),
            FirmwareError::Blob {
                robot: 2,
                cause: BlobError::CrcMismatch { .. }
            }
        ));

        let tag_blob = ReferencePolicy::random(Scenario::SimpleTagCoop, 1).blob(2, 1);
        assert!(matches!(
            boot(&tag_blob),
            FirmwareError::WrongScenario {
                robot: 2,
                found: Scenario::SimpleTagCoop,
                ..
            }
        ));

        assert!(matches!(
            boot(&blobs[0]),
            FirmwareError::WrongAgent { robot: 2, found: 0 }
        ));

        // A well-formed blob with a narrower first layer than the onboard actor type.
        let mut meta = team[2].meta(2);
        meta.sizes = LayerSizes {
            obs: 18,
            h1: 64,
            h2: 128,
            act: 2,
        };
        let narrow = vec![0.01f32; meta.sizes.param_count()];
        let narrow = blob::encode(&meta, &narrow, &[]).unwrap();
        let err = boot(&narrow);
        assert!(
            matches!(
                err,
                FirmwareError::Blob {
                    robot: 2,
                    cause: BlobError::SizeMismatch { field: "h1", .. }
                }
            ),
            "{err}"
        );
        for e in [
            truncated,
            boot(&corrupted),
            boot(&tag_blob),
            boot(&blobs[0]),
            err,
        ] {
            assert!(e.to_string().starts_with("robot 2:"), "{e}");
        }
    }

    #[test]
    fn blob_directory_problems_name_the_robot_or_file() {
        let (_, blobs) = spread_team();
        let dir = std::env::temp_dir().join(format!("fw_dir_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(blob_path(&dir, 0), &blobs[0]).unwrap();
        std::fs::write(blob_path(&dir, 2), &blobs[2]).unwrap();
        let err = Swarm::load_dir(&dir, Scenario::SimpleSpread, None).unwrap_err();
        assert!(matches!(err, FirmwareError::Io { robot: 1, .. }), "{err}");
        assert!(err.to_string().contains("robot_1.blob"));

        std::fs::write(blob_path(&dir, 1), &blobs[1]).unwrap();
        assert!(Swarm::load_dir(&dir, Scenario::SimpleSpread, None).is_ok());

        std::fs::write(blob_path(&dir, 3), &blobs[1]).unwrap();
        let err = Swarm::load_dir(&dir, Scenario::SimpleSpread, None).unwrap_err();
        assert!(matches!(err, FirmwareError::ExtraRobot { .. }), "{err}");

        // Two copies of robot 1's blob: the copy in robot 2's slot is another agent's.
        std::fs::remove_file(blob_path(&dir, 3)).unwrap();
        std::fs::write(blob_path(&dir, 2), &blobs[1]).unwrap();
        let err = Swarm::load_dir(&dir, Scenario::SimpleSpread, None).unwrap_err();
        assert!(
            matches!(err, FirmwareError::WrongAgent { robot: 2, found: 1 }),
            "{err}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn runs_are_reproducible_and_stochastic_robots_have_their_own_streams() {
        let (_, blobs) = spread_team();
        let run = |noise| {
            let mut swarm = Swarm::boot(&blobs, Scenario::SimpleSpread, noise).unwrap();
            run_swarm(&mut swarm, 3, 4, noise.is_some()).1
        };
        assert_eq!(run(None), run(None));
        assert_eq!(run(Some(9)), run(Some(9)));
        assert_ne!(run(None), run(Some(9)));
        let mut a = robot_rng(9, 0);
        let mut b = robot_rng(9, 1);
        assert_ne!(a.next_u64(), b.next_u64());
    }

    #[test]
    fn summary_counts_failures_as_fractions_of_failed_episodes() {
        let o = |covered, collision, ret| EpisodeOutcome {
            scenario: Scenario::SimpleSpread,
            steps: EPISODE_LEN,
            ret,
            covered,
            collision,
            caught: false,
        };
        let outcomes = [
            o(true, false, -100.0), // success
            o(true, true, -110.0),  // collision only
            o(false, false, -120.0),
            o(false, false, -130.0), // not covered only (2)
            o(false, true, -140.0),  // both
        ];
        let s = summarize(Scenario::SimpleSpread, 1, false, &outcomes);
        assert_eq!(s.episodes, 5);
        assert!((s.mean_return - (-120.0)).abs() < 1e-12);
        assert!((s.success_rate - 0.2).abs() < 1e-12);
        let f = s.nav_failures.unwrap();
        assert_eq!(f.failed, 4);
        assert!((f.collision_only - 0.25).abs() < 1e-12);
        assert!((f.not_covered_only - 0.5).abs() < 1e-12);
        assert!((f.both - 0.25).abs() < 1e-12);
        let tag = summarize(Scenario::SimpleTagCoop, 1, false, &[]);
        assert!(tag.nav_failures.is_none());
    }
}

//! One robot's firmware, and a swarm of them driving the particle world.
//!
//! This is Centralized Learning for Decentralized Execution made concrete. After training each
//! robot is an independent [`Robot`]: it owns *its own* blob bytes and runs them in place as a
//! `policy-core` [`RuntimeActor`] (any layer sizes up to [`MAX_LAYER_WIDTH`]), knows its agent
//! index and the world it was trained for, optionally owns a seeded generator for stochastic
//! actions, and maps *its own* observation to an action. Nothing in a robot can see another robot.
//!
//! Layers, top to bottom:
//! * [`Swarm`]: N robots for one world ([`WorldIdentity`]: team size, scenario fingerprint,
//!   observation length). [`Swarm::load_export`] reads an export directory (`robot_<i>.blob` and
//!   `swarm.json`, whose scenario spec says which world; without one, the preset of the blobs'
//!   scenario). Each step it writes robot *i*'s observation into one buffer and hands only that
//!   buffer to robot *i*, in a [`SwarmWorld`] (any N) or, for the paper's presets, the 3-robot
//!   [`Env`] (the same numbers bit for bit);
//! * [`Robot::boot_in`]: validates the blob (structure and CRC in `policy-core`, then scenario,
//!   agent index, team size, world fingerprint, observation and action lengths here) and runs the
//!   boot self-test on the blob's golden pairs;
//! * [`Robot::control_step`]: observation → action, no allocation;
//! * [`OnboardActor`]: the robot's runtime-sized actor.

use std::path::{Path, PathBuf};

use policy_core::blob::{self, SelfTestReport, SELF_TEST_TOLERANCE};
use policy_core::runtime::{MAX_HIDDEN, MAX_OBS};
use policy_core::{BlobError, BlobMeta, RuntimeActor, SelfTestError, SumOrder};
use rand_core::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::manifest::{check_swarm, ManifestError, SwarmDifference, SwarmManifest, MANIFEST_FILE};
use crate::world::swarm::{ScenarioSpec, SwarmError, SwarmInfo, SwarmTracker, SwarmWorld};
use crate::world::{
    episode_rng, Env, EpisodeOutcome, EpisodeTracker, ObsBuf, Scenario, StepInfo, Vec2, ACT_DIM,
    EPISODE_LEN, N_AGENTS,
};

/// The widest layer (h1, h2) the onboard actor runs; a wider blob is refused at boot with
/// [`BlobError::LayerTooLarge`]. 256 keeps the stack per action near 3 KiB (see
/// `policy_core::runtime`), within a Cortex-M4's budget, and an 18-256-256-2 blob at 280 KiB of
/// flash; the observation may be up to [`MAX_OBS_LEN`] numbers.
pub const MAX_LAYER_WIDTH: usize = MAX_HIDDEN;
/// The longest observation the onboard actor takes.
pub const MAX_OBS_LEN: usize = MAX_OBS;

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
    /// `policy-core` rejected the bytes (truncated, corrupted, bad header, layers too wide…).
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
    /// The blob was trained in a team of another size.
    #[error(
        "robot {robot}: blob was trained in a team of {blob} robots (n_robots), but the world \
         has {world}"
    )]
    WrongTeamSize {
        /// Robot (agent) index.
        robot: usize,
        /// The blob's `n_robots`.
        blob: u16,
        /// The world's N.
        world: usize,
    },
    /// The blob was trained in another world (its scenario fingerprint differs).
    #[error(
        "robot {robot}: blob was trained in world {blob:#018x} (scenario fingerprint), but the \
         swarm runs world {world:#018x}"
    )]
    WrongWorld {
        /// Robot (agent) index.
        robot: usize,
        /// The blob's fingerprint.
        blob: u64,
        /// The world's `ScenarioSpec::fingerprint`.
        world: u64,
    },
    /// The blob's input layer does not take the world's observation.
    #[error("robot {robot}: blob takes observations of {blob} numbers, the world gives {world}")]
    WrongObservation {
        /// Robot (agent) index.
        robot: usize,
        /// The blob's `obs` layer size.
        blob: usize,
        /// The world's observation length.
        world: usize,
    },
    /// The blob's action is not the world's 2-D force direction.
    #[error("robot {robot}: blob has {blob} action outputs, the world takes {ACT_DIM}")]
    WrongActionSize {
        /// Robot (agent) index.
        robot: usize,
        /// The blob's `act` layer size.
        blob: usize,
    },
    /// There are not as many blobs as the world has robots.
    #[error(
        "the world has {world} robots, but there are {blobs} blobs{}",
        .missing.as_ref().map_or(String::new(), |p| format!(
            " (robot {blobs}: cannot read blob {}: there is no such file)", p.display()
        ))
    )]
    WrongRobotCount {
        /// Blobs given (or `robot_<i>.blob` files found).
        blobs: usize,
        /// The world's N.
        world: usize,
        /// With fewer files than robots, the first missing one.
        missing: Option<PathBuf>,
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
    /// A file in the blob directory claims a robot the world does not have.
    #[error("{path}: the swarm has robots 0..{n_robots} only")]
    ExtraRobot {
        /// The unexpected blob file.
        path: PathBuf,
        /// The world's N.
        n_robots: usize,
    },
    /// The blobs are not one co-trained swarm.
    #[error("the blobs do not form one swarm: {}", .differences.iter().map(ToString::to_string).collect::<Vec<_>>().join("; "))]
    MixedSwarm {
        /// Every difference found.
        differences: Vec<SwarmDifference>,
    },
    /// The manifest beside the blobs could not be read.
    #[error("swarm manifest: {0}")]
    Manifest(#[from] ManifestError),
    /// The world's scenario spec is not a world (or not one the built-in task can run).
    #[error("the swarm's world: {0}")]
    World(#[from] SwarmError),
    /// The blob directory could not be listed.
    #[error("cannot list blob directory {path}: {cause}")]
    Directory {
        /// The directory.
        path: PathBuf,
        /// The I/O error.
        cause: std::io::Error,
    },
}

/// The world scenario of a blob's scenario id (`None` for a configured swarm).
fn world_scenario(scenario: blob::Scenario) -> Option<Scenario> {
    match scenario {
        blob::Scenario::SimpleSpread => Some(Scenario::SimpleSpread),
        blob::Scenario::SimpleTagCoop => Some(Scenario::SimpleTagCoop),
        blob::Scenario::Swarm => None,
    }
}

/// The preset spec of a paper scenario.
pub fn preset_spec(scenario: Scenario) -> ScenarioSpec {
    match scenario {
        Scenario::SimpleSpread => ScenarioSpec::simple_spread(),
        Scenario::SimpleTagCoop => ScenarioSpec::simple_tag_coop(),
    }
}

/// The paper scenario a spec runs, if it is one: the spread preset exactly, or the tag preset
/// with either prey policy (the blob format's scenarios 0 and 1: 3 robots, the full 18- or
/// 16-number observation, action scale 5 or 3).
pub fn preset_of(spec: &ScenarioSpec) -> Option<Scenario> {
    if *spec == ScenarioSpec::simple_spread() {
        return Some(Scenario::SimpleSpread);
    }
    let mut tag = ScenarioSpec::simple_tag_coop();
    tag.prey.policy = spec.prey.policy;
    (*spec == tag).then_some(Scenario::SimpleTagCoop)
}

/// The scenario id a blob trained in `spec` is stored under: 0 or 1 for the paper's presets
/// ([`preset_of`]), 2 ([`blob::Scenario::Swarm`]) for any other world.
pub fn blob_scenario(spec: &ScenarioSpec) -> blob::Scenario {
    match preset_of(spec) {
        Some(Scenario::SimpleSpread) => blob::Scenario::SimpleSpread,
        Some(Scenario::SimpleTagCoop) => blob::Scenario::SimpleTagCoop,
        None => blob::Scenario::Swarm,
    }
}

/// What every robot's blob must agree with: the world the swarm runs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WorldIdentity {
    /// The world's spec.
    pub spec: ScenarioSpec,
    /// N.
    pub n_robots: usize,
    /// `spec.fingerprint()`.
    pub fingerprint: u64,
    /// One robot's observation length.
    pub obs_dim: usize,
    /// The paper scenario, when the world is one ([`preset_of`]).
    pub preset: Option<Scenario>,
}

impl WorldIdentity {
    /// The identity of the world `spec` describes (built once to learn its observation length).
    pub fn of(spec: &ScenarioSpec) -> Result<Self, SwarmError> {
        let world = SwarmWorld::new(*spec)?;
        Ok(WorldIdentity {
            spec: *spec,
            n_robots: world.n_robots(),
            fingerprint: spec.fingerprint(),
            obs_dim: world.obs_dim(),
            preset: preset_of(spec),
        })
    }

    /// A paper scenario's world (the exact preset; tag with the random-force prey).
    pub fn preset(scenario: Scenario) -> Self {
        let spec = preset_spec(scenario);
        WorldIdentity {
            spec,
            n_robots: N_AGENTS,
            fingerprint: spec.fingerprint(),
            obs_dim: scenario.obs_dim(),
            preset: Some(scenario),
        }
    }
}

/// The decoded actor of one robot: its blob bytes, run in place with run-time layer sizes, in
/// the owned actor's summation order (what firmware-sim has always computed, bit for bit).
#[derive(Clone, Debug)]
pub struct OnboardActor(RuntimeActor<Box<[u8]>>);

impl OnboardActor {
    /// Validates `bytes` and builds the actor (layers up to [`MAX_LAYER_WIDTH`]).
    pub fn new(bytes: &[u8]) -> Result<Self, BlobError> {
        RuntimeActor::new(Box::from(bytes), SumOrder::Owned).map(OnboardActor)
    }

    /// The runtime actor itself.
    pub fn runtime(&self) -> &RuntimeActor<Box<[u8]>> {
        &self.0
    }

    /// Observation length.
    pub fn obs_dim(&self) -> usize {
        self.0.obs_dim()
    }

    /// Deterministic action tanh(μ(o)) from the first `obs_dim` entries of `obs` (NaN if `obs`
    /// is shorter; [`Robot::boot_in`] checked the length against the world).
    pub fn act(&self, obs: &[f64]) -> [f32; ACT_DIM] {
        let mut buf = [0.0f32; MAX_OBS];
        let n = self.obs_dim();
        let Some(obs) = obs.get(..n) else {
            return [f32::NAN; ACT_DIM];
        };
        buf[..n]
            .iter_mut()
            .zip(obs)
            .for_each(|(b, &o)| *b = o as f32);
        let mut out = [f32::NAN; ACT_DIM];
        let _ = self.0.act(&buf[..n], &mut out);
        out
    }

    /// Deterministic action for an f32 observation of exactly the actor's length (validate).
    pub fn act_f32(&self, obs: &[f32]) -> Option<[f32; ACT_DIM]> {
        let mut out = [0.0; ACT_DIM];
        self.0.act(obs, &mut out).ok()?;
        Some(out)
    }

    /// Sampled action tanh(μ + σ·ε) for an f32 observation and a given ε (validate).
    pub fn act_with_eps_f32(&self, obs: &[f32], eps: &[f32; ACT_DIM]) -> Option<[f32; ACT_DIM]> {
        let mut out = [0.0; ACT_DIM];
        self.0.act_with_eps(obs, eps, &mut out).ok()?;
        Some(out)
    }

    /// Sampled action with ε drawn from `rng`.
    pub fn sample(&self, obs: &[f64], rng: &mut Xoshiro256PlusPlus) -> [f32; ACT_DIM] {
        let mut buf = [0.0f32; MAX_OBS];
        let n = self.obs_dim();
        let Some(obs) = obs.get(..n) else {
            return [f32::NAN; ACT_DIM];
        };
        buf[..n]
            .iter_mut()
            .zip(obs)
            .for_each(|(b, &o)| *b = o as f32);
        let mut out = [f32::NAN; ACT_DIM];
        let _ = self.0.sample(&buf[..n], rng, &mut out);
        out
    }

    /// Bytes this actor occupies in RAM: its blob, which holds the weights it reads.
    pub fn weights_ram_bytes(&self) -> usize {
        self.0.blob().len()
    }

    /// The flat weights in blob order (for round-trip checks).
    pub fn flat_weights(&self) -> Vec<f32> {
        let mut out = vec![0.0; self.0.sizes().param_count()];
        // The vector has exactly the actor's parameter count, so this cannot fail.
        let _ = self.0.write_flat(&mut out);
        out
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

/// One robot: its own actor, index, world and (for stochastic actions) its own generator.
#[derive(Clone, Debug)]
pub struct Robot {
    agent: usize,
    world: WorldIdentity,
    preset: Option<Scenario>,
    actor: OnboardActor,
    meta: BlobMeta,
    self_test: SelfTestReport,
    noise: Option<Xoshiro256PlusPlus>,
}

impl Robot {
    /// Boots robot `agent` of a paper-scenario swarm ([`Robot::boot_in`] with the preset world).
    pub fn boot(bytes: &[u8], agent: usize, scenario: Scenario) -> Result<Self, FirmwareError> {
        Robot::boot_in(bytes, agent, &WorldIdentity::preset(scenario))
    }

    /// Boots robot `agent` of a swarm in `world` from its blob bytes: decodes and checks the blob
    /// (scenario, agent index, team size, world fingerprint, observation and action lengths,
    /// layer widths), then runs the self-test on its golden pairs and refuses to start if any
    /// golden action is off by more than [`policy_core::blob::SELF_TEST_TOLERANCE`] or if there
    /// are none. Deterministic actions; see [`Robot::with_noise`].
    pub fn boot_in(
        bytes: &[u8],
        agent: usize,
        world: &WorldIdentity,
    ) -> Result<Self, FirmwareError> {
        let robot = agent;
        let meta = blob::inspect(bytes).map_err(|cause| FirmwareError::Blob { robot, cause })?;
        if let (Some(expected), Some(found)) = (world.preset, world_scenario(meta.scenario)) {
            if found != expected {
                return Err(FirmwareError::WrongScenario {
                    robot,
                    expected,
                    found,
                });
            }
        }
        if usize::from(meta.agent_index) != agent {
            return Err(FirmwareError::WrongAgent {
                robot,
                found: meta.agent_index,
            });
        }
        if usize::from(meta.n_robots) != world.n_robots {
            return Err(FirmwareError::WrongTeamSize {
                robot,
                blob: meta.n_robots,
                world: world.n_robots,
            });
        }
        if meta.fingerprint != world.fingerprint {
            return Err(FirmwareError::WrongWorld {
                robot,
                blob: meta.fingerprint,
                world: world.fingerprint,
            });
        }
        let actor =
            OnboardActor::new(bytes).map_err(|cause| FirmwareError::Blob { robot, cause })?;
        if actor.obs_dim() != world.obs_dim {
            return Err(FirmwareError::WrongObservation {
                robot,
                blob: actor.obs_dim(),
                world: world.obs_dim,
            });
        }
        if actor.runtime().act_dim() != ACT_DIM {
            return Err(FirmwareError::WrongActionSize {
                robot,
                blob: actor.runtime().act_dim(),
            });
        }
        let self_test = actor
            .runtime()
            .self_test(SELF_TEST_TOLERANCE)
            .map_err(|cause| FirmwareError::SelfTest { robot, cause })?;
        if self_test.pairs == 0 {
            return Err(FirmwareError::NoGoldenPairs { robot });
        }
        Ok(Robot {
            agent,
            world: *world,
            preset: world.preset,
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
    pub fn control_step(&mut self, obs: &[f64]) -> [f64; ACT_DIM] {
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

    /// The paper scenario the robot was trained for (for a configured swarm, the task family's
    /// paper scenario: navigation → simple_spread, pursuit → simple_tag_coop; see
    /// [`Robot::preset`]).
    pub fn scenario(&self) -> Scenario {
        self.preset.unwrap_or(match self.meta.scenario {
            blob::Scenario::SimpleTagCoop => Scenario::SimpleTagCoop,
            _ => Scenario::SimpleSpread,
        })
    }

    /// The paper scenario the robot's world is, if it is one.
    pub fn preset(&self) -> Option<Scenario> {
        self.preset
    }

    /// The world the robot was booted for.
    pub fn world(&self) -> &WorldIdentity {
        &self.world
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

/// The robot indices of the `robot_<k>.blob` files in `dir`, ascending.
pub fn blob_indices(dir: &Path) -> Result<Vec<usize>, FirmwareError> {
    let entries = std::fs::read_dir(dir).map_err(|cause| FirmwareError::Directory {
        path: dir.to_owned(),
        cause,
    })?;
    let mut found: Vec<usize> = entries
        .flatten()
        .filter_map(|entry| {
            let name = entry.file_name();
            let name = name.to_string_lossy();
            name.strip_prefix("robot_")
                .and_then(|rest| rest.strip_suffix(".blob"))
                .and_then(|k| k.parse::<usize>().ok())
        })
        .collect();
    found.sort_unstable();
    Ok(found)
}

/// Reads `robot_0.blob` … `robot_<n−1>.blob` from `dir`; a `robot_<k>.blob` for a robot the
/// team does not have (k ≥ n) is an error too, so a wrongly assembled directory is noticed.
pub fn read_blobs(dir: &Path, n_robots: usize) -> Result<Vec<Vec<u8>>, FirmwareError> {
    if let Some(&k) = blob_indices(dir)?.iter().find(|&&k| k >= n_robots) {
        return Err(FirmwareError::ExtraRobot {
            path: blob_path(dir, k),
            n_robots,
        });
    }
    (0..n_robots)
        .map(|agent| {
            let path = blob_path(dir, agent);
            std::fs::read(&path).map_err(|cause| FirmwareError::Io {
                robot: agent,
                path,
                cause,
            })
        })
        .collect()
}

/// Refuses a directory whose `robot_<k>.blob` files are `0..k` for some k ≠ N: a whole swarm of
/// another size (a gap in the numbering is left to [`read_blobs`], which names the missing
/// robot).
pub fn check_robot_count(dir: &Path, n_robots: usize) -> Result<(), FirmwareError> {
    let found = blob_indices(dir)?;
    let contiguous = found.iter().enumerate().all(|(i, &k)| i == k);
    if contiguous && found.len() != n_robots {
        return Err(FirmwareError::WrongRobotCount {
            blobs: found.len(),
            world: n_robots,
            missing: (found.len() < n_robots).then(|| blob_path(dir, found.len())),
        });
    }
    Ok(())
}

/// [`read_blobs`] for a paper scenario's three robots.
pub fn read_blob_dir(dir: &Path) -> Result<[Vec<u8>; N_AGENTS], FirmwareError> {
    let blobs = read_blobs(dir, N_AGENTS)?;
    Ok(blobs
        .try_into()
        .unwrap_or_else(|_| unreachable!("read_blobs returns one blob per robot")))
}

/// The world of an export directory: the scenario spec in its `swarm.json` when there is one,
/// else the preset of robot 0's blob scenario (exports from before the spec was recorded, and
/// the testdata). A configured-swarm blob without a manifest spec has no world to run in.
pub fn export_world(dir: &Path) -> Result<(WorldIdentity, Option<SwarmManifest>), FirmwareError> {
    let manifest = SwarmManifest::read_if_present(&dir.join(MANIFEST_FILE))?;
    if let Some(spec) = manifest.as_ref().and_then(|m| m.spec) {
        return Ok((WorldIdentity::of(&spec)?, manifest));
    }
    let path = blob_path(dir, 0);
    let bytes = std::fs::read(&path).map_err(|cause| FirmwareError::Io {
        robot: 0,
        path,
        cause,
    })?;
    let meta = blob::inspect(&bytes).map_err(|cause| FirmwareError::Blob { robot: 0, cause })?;
    match world_scenario(meta.scenario) {
        Some(scenario) => Ok((WorldIdentity::preset(scenario), manifest)),
        None => Err(FirmwareError::Manifest(ManifestError::Invalid {
            path: dir.join(MANIFEST_FILE),
            problem: "the blobs are for a configured swarm (scenario 2), but there is no \
                      manifest with its scenario spec beside them"
                .into(),
        })),
    }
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

/// One action per robot, in agent order, in (−1, 1)² (the paper scenarios' three robots).
pub type Actions = [[f64; ACT_DIM]; N_AGENTS];

/// N robots of one world.
#[derive(Clone, Debug)]
pub struct Swarm {
    world: WorldIdentity,
    robots: Vec<Robot>,
    /// One robot's observation at a time: every robot sees only its own (reused, so a step
    /// allocates nothing).
    own_obs: Vec<f64>,
    /// The actions of the current step, robot order.
    actions: Vec<[f64; ACT_DIM]>,
}

impl Swarm {
    /// Boots a paper-scenario swarm: [`Swarm::boot_in`] with the preset world.
    pub fn boot(
        blobs: &[Vec<u8>],
        scenario: Scenario,
        noise_seed: Option<u64>,
    ) -> Result<Self, FirmwareError> {
        Swarm::boot_in(blobs, &WorldIdentity::preset(scenario), noise_seed)
    }

    /// Boots one robot per blob in `world`; `blobs[i]` must be robot i's blob and there must be
    /// exactly N. With `noise_seed`, every robot acts stochastically with its own generator
    /// [`robot_rng`].
    pub fn boot_in(
        blobs: &[Vec<u8>],
        world: &WorldIdentity,
        noise_seed: Option<u64>,
    ) -> Result<Self, FirmwareError> {
        if blobs.len() != world.n_robots {
            return Err(FirmwareError::WrongRobotCount {
                blobs: blobs.len(),
                world: world.n_robots,
                missing: None,
            });
        }
        let mut robots = Vec::with_capacity(blobs.len());
        for (agent, bytes) in blobs.iter().enumerate() {
            let robot = Robot::boot_in(bytes, agent, world)?;
            robots.push(match noise_seed {
                Some(seed) => robot.with_noise(robot_rng(seed, agent)),
                None => robot,
            });
        }
        Ok(Swarm {
            world: *world,
            own_obs: vec![0.0; world.obs_dim.max(crate::world::MAX_OBS_DIM)],
            actions: vec![[0.0; ACT_DIM]; robots.len()],
            robots,
        })
    }

    /// Reads the blobs of `dir` ([`read_blob_dir`]), boots them in the preset world of
    /// `scenario`, and refuses them unless they form one swarm
    /// ([`crate::manifest::check_swarm`], against `swarm.json` when present).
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
        let manifest = SwarmManifest::read_if_present(&dir.join(MANIFEST_FILE))?;
        Swarm::load_checked(
            dir,
            &WorldIdentity::preset(scenario),
            manifest,
            noise_seed,
            mixing,
        )
    }

    /// Loads an export directory in its own world ([`export_world`]: the manifest's scenario
    /// spec, or the preset of the blobs' scenario): exactly N blobs ([`check_robot_count`]),
    /// each for this world,
    /// forming one swarm (or, under [`Mixing::Allow`], reporting how they do not).
    pub fn load_export(
        dir: &Path,
        noise_seed: Option<u64>,
        mixing: Mixing,
    ) -> Result<(Self, SwarmCheck), FirmwareError> {
        let (world, manifest) = export_world(dir)?;
        check_robot_count(dir, world.n_robots)?;
        Swarm::load_checked(dir, &world, manifest, noise_seed, mixing)
    }

    /// Loads the blobs of `dir` in `world` and runs the swarm check.
    pub fn load_checked(
        dir: &Path,
        world: &WorldIdentity,
        manifest: Option<SwarmManifest>,
        noise_seed: Option<u64>,
        mixing: Mixing,
    ) -> Result<(Self, SwarmCheck), FirmwareError> {
        let blobs = read_blobs(dir, world.n_robots)?;
        let swarm = Swarm::boot_in(&blobs, world, noise_seed)?;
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

    /// The paper scenario of the world (for a configured swarm, its task family's; see
    /// [`Swarm::world`] and [`WorldIdentity::preset`]).
    pub fn scenario(&self) -> Scenario {
        self.world.preset.unwrap_or(match self.world.spec.task {
            crate::world::swarm::TaskFamily::Navigation => Scenario::SimpleSpread,
            crate::world::swarm::TaskFamily::Pursuit => Scenario::SimpleTagCoop,
        })
    }

    /// The world the robots were booted for.
    pub fn world(&self) -> &WorldIdentity {
        &self.world
    }

    /// A fresh [`SwarmWorld`] of the swarm's world.
    pub fn new_world(&self) -> Result<SwarmWorld, SwarmError> {
        SwarmWorld::new(self.world.spec)
    }

    /// The robots, in agent order.
    pub fn robots(&self) -> &[Robot] {
        &self.robots
    }

    /// One decentralised control step in the 3-robot [`Env`] of a paper scenario: robot i sees
    /// only its own observation, written into a buffer of its own. Allocates nothing.
    pub fn act(&mut self, env: &Env) -> Actions {
        let mut actions = [[0.0; ACT_DIM]; N_AGENTS];
        for (robot, action) in self.robots.iter_mut().zip(&mut actions) {
            let mut own_obs: ObsBuf = [0.0; crate::world::MAX_OBS_DIM];
            env.observe(robot.agent, &mut own_obs);
            *action = robot.control_step(&own_obs);
        }
        actions
    }

    /// One decentralised control step in a [`SwarmWorld`] of any N: robot i's observation is
    /// written into the swarm's one observation buffer and only that buffer is handed to robot
    /// i. Returns the N actions (robot order). Allocates nothing.
    pub fn act_world(&mut self, world: &SwarmWorld) -> Result<&[[f64; ACT_DIM]], SwarmError> {
        let n = world.obs_dim();
        for (robot, action) in self.robots.iter_mut().zip(self.actions.iter_mut()) {
            let own = &mut self.own_obs[..n];
            world.observe(robot.agent, own)?;
            *action = robot.control_step(own);
        }
        Ok(&self.actions)
    }

    /// Runs evaluation episode `episode` of a run seeded `seed` in the 3-robot [`Env`]: the env
    /// is reset and the prey driven by [`episode_rng`]`(seed, episode)`, exactly as the
    /// trainer's evaluation does. `record` sees the reset state (with `None`), then after every
    /// step the new state with the actions taken and the step's info; pass `|_, _| {}` to record
    /// nothing.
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
        let mut tracker = EpisodeTracker::new(env.scenario());
        for _ in 0..EPISODE_LEN {
            let actions = self.act(env);
            let info = env.step(&actions, &mut rng);
            tracker.record(&info);
            record(env, Some((&actions, &info)));
        }
        tracker.outcome()
    }

    /// [`Swarm::run_episode`] in a [`SwarmWorld`] of any N, for `world.episode_len()` steps,
    /// with the same [`episode_rng`] stream (for a preset world the same numbers bit for bit).
    pub fn run_world_episode(
        &mut self,
        world: &mut SwarmWorld,
        seed: u64,
        episode: u64,
        mut record: impl FnMut(&SwarmWorld, Option<(&[[f64; ACT_DIM]], &SwarmInfo)>),
    ) -> Result<SwarmTracker, SwarmError> {
        let mut rng = episode_rng(seed, episode);
        world.reset(&mut rng);
        record(world, None);
        let mut tracker = SwarmTracker::default();
        for _ in 0..world.episode_len() {
            self.act_world(world)?;
            let info = world.step(&self.actions, &mut rng)?;
            tracker.record(&info);
            record(world, Some((&self.actions, &info)));
        }
        Ok(tracker)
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
            scenario: env.scenario(),
            positions,
            landmarks: env.landmark_positions().to_vec(),
            infos,
            outcome,
        }
    }
}

/// A paper scenario's episode flags from the swarm world's tracker: navigation's goal is
/// "covered" and its violation "collision", pursuit's goal "caught" (the same flags
/// [`EpisodeTracker`] computes from [`Env`]'s infos).
pub fn preset_outcome(scenario: Scenario, tracker: &SwarmTracker) -> EpisodeOutcome {
    let nav = scenario == Scenario::SimpleSpread;
    EpisodeOutcome {
        scenario,
        steps: tracker.steps,
        ret: tracker.ret,
        covered: nav && tracker.goal,
        collision: nav && tracker.violation,
        caught: !nav && tracker.goal,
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

/// What `firmware-sim run` reports for a configured swarm (a world that is not a paper
/// scenario): the world, and return and success over the episodes.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SwarmRunSummary {
    /// The task family.
    pub task: crate::world::swarm::TaskFamily,
    /// N.
    pub n_robots: usize,
    /// The world's scenario fingerprint, as 16 lowercase hex digits.
    pub fingerprint: String,
    /// Episodes run (episode indices 0..episodes).
    pub episodes: u64,
    /// Seed of [`episode_rng`].
    pub seed: u64,
    /// Whether actions were sampled rather than tanh(μ).
    pub stochastic: bool,
    /// Mean episode return (sum of the team rewards).
    pub mean_return: f64,
    /// Fraction of episodes with the task's goal at some step and a violation at none.
    pub success_rate: f64,
}

/// Summarises a configured swarm's episodes.
pub fn summarize_swarm(
    world: &WorldIdentity,
    seed: u64,
    stochastic: bool,
    trackers: &[SwarmTracker],
) -> SwarmRunSummary {
    let n = trackers.len().max(1) as f64;
    SwarmRunSummary {
        task: world.spec.task,
        n_robots: world.n_robots,
        fingerprint: format!("{:016x}", world.fingerprint),
        episodes: trackers.len() as u64,
        seed,
        stochastic,
        mean_return: trackers.iter().map(|t| t.ret).sum::<f64>() / n,
        success_rate: trackers.iter().filter(|t| t.success()).count() as f64 / n,
    }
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

/// Runs `episodes` evaluation episodes (indices 0..episodes) in a [`SwarmWorld`] of the swarm's
/// world and summarises them as the paper scenario's (for a configured swarm, its task
/// family's) outcomes; see [`summarize_swarm`] for a configured swarm's own summary.
pub fn run_swarm(
    swarm: &mut Swarm,
    seed: u64,
    episodes: u64,
    stochastic: bool,
) -> (RunSummary, Vec<EpisodeOutcome>) {
    let scenario = swarm.scenario();
    let trackers = run_world(swarm, seed, episodes).unwrap_or_default();
    let outcomes: Vec<EpisodeOutcome> = trackers
        .iter()
        .map(|t| preset_outcome(scenario, t))
        .collect();
    (summarize(scenario, seed, stochastic, &outcomes), outcomes)
}

/// Runs `episodes` evaluation episodes (indices 0..episodes) in a [`SwarmWorld`] of the swarm's
/// world and returns each episode's tracker.
pub fn run_world(
    swarm: &mut Swarm,
    seed: u64,
    episodes: u64,
) -> Result<Vec<SwarmTracker>, SwarmError> {
    let mut world = swarm.new_world()?;
    (0..episodes)
        .map(|e| swarm.run_world_episode(&mut world, seed, e, |_, _| {}))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testkit::{random_team, team_blobs, ReferencePolicy};
    use crate::world::{EnvConfig, MAX_OBS_DIM};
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

        // A well-formed blob with a first layer wider than the onboard actor's maximum. (This
        // used to be a 64-wide layer refused as narrower than the actor type; the runtime-sized
        // actor now runs every width up to MAX_LAYER_WIDTH, issue #21.)
        let mut meta = team[2].meta(2);
        meta.sizes = LayerSizes {
            obs: 18,
            h1: (MAX_LAYER_WIDTH + 1) as u16,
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
                    cause: BlobError::LayerTooLarge { field: "h1", .. }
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

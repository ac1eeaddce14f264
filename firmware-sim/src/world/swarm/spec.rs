//! [`ScenarioSpec`]: a swarm scenario described by configuration, and its validation.
//!
//! Fields left out of a TOML (or JSON) description take the default of the task family's preset
//! (`task = "navigation"` → [`ScenarioSpec::simple_spread`], `task = "pursuit"` →
//! [`ScenarioSpec::simple_tag_coop`]), so a file only says how the user's swarm differs from the
//! paper's. Unknown keys are refused, so a typo cannot silently fall back to a default.

use serde::{Deserialize, Serialize};

use crate::world::PreyPolicy;

/// The most entities of one kind (robots, prey, landmarks, obstacles) a spec may ask for. The
/// world's buffers are sized once from the spec, so an absurd count must be refused up front
/// instead of aborting on allocation.
pub const MAX_ENTITIES: usize = 4096;

/// The largest episode length a spec may ask for (the world never truncates; this bounds what a
/// caller's per-episode buffers must hold).
pub const MAX_EPISODE_LEN: usize = 1_000_000;

/// Which built-in task family the world runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TaskFamily {
    /// Cooperative navigation (the paper's `simple_spread`): robots cover landmarks without
    /// colliding; every robot receives the team reward.
    Navigation,
    /// Cooperative pursuit (the paper's `simple_tag_coop`): robots chase scripted prey among
    /// obstacles; every robot receives the catch reward per robot–prey contact.
    Pursuit,
}

/// How each robot's observation is laid out.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(tag = "mode", rename_all = "snake_case", deny_unknown_fields)]
pub enum ObservationMode {
    /// The paper's layout, whose length grows with the swarm:
    /// `[v_i, p_i, L_l − p_i for every landmark then every obstacle, p_j − p_i for every other
    /// robot (ascending) then every prey, v of every prey]`, followed by the task's extras
    /// (navigation: the other robots' silent communication channels, 2 zeros each, as in the
    /// fork's `simple_spread`). Default.
    #[default]
    Full,
    /// A fixed-size layout: `[v_i, p_i]`, then `landmarks` slots for the nearest landmarks,
    /// `obstacles` slots for the nearest obstacles and `robots` slots for the nearest other
    /// robots, each slot `[dx, dy, valid]` (relative position, 1.0) sorted by centre distance,
    /// ties to the lower index, with `[0, 0, 0]` slots when fewer exist; then `[p − p_i, v]` of
    /// every prey (their number is part of the spec, not of N); then the task's extras (none for
    /// navigation and pursuit).
    KNearest {
        /// Nearest other robots observed.
        robots: usize,
        /// Nearest landmarks observed.
        landmarks: usize,
        /// Nearest obstacles observed (default 0).
        #[serde(default)]
        obstacles: usize,
    },
}

/// The learning robots.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSpec {
    /// N, the number of learning robots (both presets: 3).
    pub count: usize,
    /// Radius (navigation 0.15, pursuit 0.075).
    pub size: f64,
    /// Force per unit action, the fork's `accel` (navigation 5.0, the fork's default
    /// sensitivity; pursuit 3.0).
    pub accel: f64,
    /// Speed limit; `inf` (TOML `inf`) means none (navigation `inf`, pursuit 1.0).
    pub max_speed: f64,
    /// Half-width of the square `[−a, a]²` the reset draws positions from (both presets 1.0).
    pub arena: f64,
}

/// The scripted prey.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PreySpec {
    /// How many (navigation 0, pursuit 1).
    pub count: usize,
    /// Radius (both presets 0.05).
    pub size: f64,
    /// Factor on the scripted force (both presets 1.0: the fork uses the prey's scripted output
    /// as its force as it stands, its `accel = 4` is never applied).
    pub accel: f64,
    /// Speed limit; `inf` means none (both presets 1.3).
    pub max_speed: f64,
    /// Half-width of the reset square (both presets 1.0).
    pub arena: f64,
    /// The prey's policy (both presets `random_force`, what ran for the paper).
    pub policy: PreyPolicy,
}

/// Landmarks (non-colliding targets) or obstacles (colliding, immovable).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FixtureSpec {
    /// How many (landmarks: navigation 3, pursuit 0; obstacles: navigation 0, pursuit 2).
    pub count: usize,
    /// Radius (landmarks 0.05; obstacles 0.2).
    pub size: f64,
    /// Half-width of the reset square (landmarks 1.0; obstacles 0.9).
    pub arena: f64,
}

/// Reward terms and their weights.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RewardSpec {
    /// Navigation: weight of `Σ_l min_j |p_j − L_l|` in each robot's reward (1.0).
    pub distance_weight: f64,
    /// Navigation: penalty per robot within the collision distance of robot i, itself included as
    /// in the fork, so a colliding pair costs the team `2·penalty` and every step `N·penalty`
    /// (1.0).
    pub collision_penalty: f64,
    /// Pursuit: reward per robot–prey contact, paid to every robot (10.0).
    pub catch_reward: f64,
}

/// Thresholds of the success flags.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SuccessSpec {
    /// Navigation: a landmark is occupied when its nearest robot's centre is closer than this
    /// (0.1).
    pub occupied_dist: f64,
    /// Pursuit: a robot touches a prey when their centres are closer than this; `auto` (the
    /// default, TOML: leave it out) is the sum of the two radii, as the fork's `is_collision`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub catch_dist: Option<f64>,
    /// Navigation: two robots collide when their centres are closer than this; `auto` (the
    /// default) is twice the robot radius.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub collision_dist: Option<f64>,
}

/// A swarm scenario: everything that selects a world. The TOML form is described in
/// [the `swarm` module docs](super#describing-your-own-swarm-in-toml).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "SpecFile")]
pub struct ScenarioSpec {
    /// The task family (required in a file: it picks the defaults of every other field).
    pub task: TaskFamily,
    /// Steps per episode; the caller truncates, the world never ends an episode (25).
    pub episode_len: usize,
    /// The learning robots.
    pub robots: RobotSpec,
    /// The scripted prey.
    pub prey: PreySpec,
    /// Navigation targets.
    pub landmarks: FixtureSpec,
    /// Colliding immovable obstacles.
    pub obstacles: FixtureSpec,
    /// Reward weights.
    pub reward: RewardSpec,
    /// Success thresholds.
    pub success: SuccessSpec,
    /// Observation layout (`full`).
    pub observation: ObservationMode,
}

/// Why a spec was refused; `field` is the dotted path of the key in the file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SpecError {
    /// A count that must be at least one is zero.
    #[error("{field} must be at least 1 ({why})")]
    Zero {
        /// The key.
        field: &'static str,
        /// Why it is needed.
        why: &'static str,
    },
    /// A count is larger than [`MAX_ENTITIES`] (or the episode length than [`MAX_EPISODE_LEN`]).
    #[error("{field} = {value} is larger than the limit {limit}")]
    TooLarge {
        /// The key.
        field: &'static str,
        /// What was given.
        value: usize,
        /// The limit.
        limit: usize,
    },
    /// A number is NaN (or infinite where only `max_speed` may be).
    #[error("{field} is not a finite number: {value}")]
    NotFinite {
        /// The key.
        field: &'static str,
        /// What was given.
        value: f64,
    },
    /// A number that must be positive is zero or negative.
    #[error("{field} must be positive, got {value}")]
    NotPositive {
        /// The key.
        field: &'static str,
        /// What was given.
        value: f64,
    },
    /// A task built for one spec is given a world of another: the counts disagree.
    #[error("{field} is {got} in the spec, but the task {task} was built for {expected}")]
    TaskMismatch {
        /// The task's name.
        task: String,
        /// The key.
        field: &'static str,
        /// What the task was built for.
        expected: usize,
        /// What the spec says.
        got: usize,
    },
}

impl ScenarioSpec {
    /// The paper's `simple_spread` (SPEC.md §2), bit for bit: 3 robots of radius 0.15, accel 5,
    /// no speed limit, 3 landmarks, all reset in `[−1, 1]²`, 25 steps, reward weights 1, occupied
    /// below 0.1, the full observation (18 numbers).
    pub fn simple_spread() -> Self {
        ScenarioSpec {
            task: TaskFamily::Navigation,
            episode_len: crate::world::EPISODE_LEN,
            robots: RobotSpec {
                count: crate::world::N_AGENTS,
                size: crate::world::spread::AGENT_SIZE,
                accel: crate::world::spread::SENSITIVITY,
                max_speed: f64::INFINITY,
                arena: 1.0,
            },
            prey: PreySpec {
                count: 0,
                ..Self::tag_prey()
            },
            landmarks: FixtureSpec {
                count: crate::world::spread::N_LANDMARKS,
                size: crate::world::spread::LANDMARK_SIZE,
                arena: 1.0,
            },
            obstacles: FixtureSpec {
                count: 0,
                ..Self::tag_obstacles()
            },
            reward: Self::paper_reward(),
            success: SuccessSpec {
                occupied_dist: crate::world::spread::OCCUPIED_DIST,
                catch_dist: None,
                collision_dist: None,
            },
            observation: ObservationMode::Full,
        }
    }

    /// The paper's `simple_tag_coop` (SPEC.md §3), bit for bit: 3 robots (predators) of radius
    /// 0.075, accel 3, speed limit 1; 1 prey of radius 0.05, speed limit 1.3, the `random_force`
    /// policy; 2 obstacles of radius 0.2 reset in `[−0.9, 0.9]²`; catch reward 10; the full
    /// observation (16 numbers).
    pub fn simple_tag_coop() -> Self {
        use crate::world::tag;
        ScenarioSpec {
            task: TaskFamily::Pursuit,
            episode_len: crate::world::EPISODE_LEN,
            robots: RobotSpec {
                count: tag::N_PREDATORS,
                size: tag::PREDATOR_SIZE,
                accel: tag::PREDATOR_ACCEL,
                max_speed: tag::PREDATOR_MAX_SPEED,
                arena: 1.0,
            },
            prey: Self::tag_prey(),
            landmarks: FixtureSpec {
                count: 0,
                ..Self::simple_spread().landmarks
            },
            obstacles: Self::tag_obstacles(),
            reward: Self::paper_reward(),
            success: SuccessSpec {
                occupied_dist: crate::world::spread::OCCUPIED_DIST,
                catch_dist: None,
                collision_dist: None,
            },
            observation: ObservationMode::Full,
        }
    }

    /// The preset of a task family: the defaults of every field a file leaves out.
    pub fn preset(task: TaskFamily) -> Self {
        match task {
            TaskFamily::Navigation => Self::simple_spread(),
            TaskFamily::Pursuit => Self::simple_tag_coop(),
        }
    }

    fn tag_prey() -> PreySpec {
        use crate::world::tag;
        PreySpec {
            count: 1,
            size: tag::PREY_SIZE,
            accel: 1.0,
            max_speed: tag::PREY_MAX_SPEED,
            arena: 1.0,
            policy: PreyPolicy::RandomForce,
        }
    }

    fn tag_obstacles() -> FixtureSpec {
        FixtureSpec {
            count: crate::world::tag::N_OBSTACLES,
            size: crate::world::tag::OBSTACLE_SIZE,
            arena: 0.9,
        }
    }

    fn paper_reward() -> RewardSpec {
        RewardSpec {
            distance_weight: 1.0,
            collision_penalty: 1.0,
            catch_reward: crate::world::tag::TOUCH_REWARD,
        }
    }

    /// Checks every field, and that the family's built-in task can run ([`Self::validate_world`]
    /// then [`Self::validate_family`]); the first bad field is named in the error.
    pub fn validate(&self) -> Result<(), SpecError> {
        self.validate_world()?;
        self.validate_family()
    }

    /// What the family's built-in task needs beyond a valid world: navigation a landmark to
    /// cover, pursuit a prey to catch. A user's [`Task`](super::Task) with other needs checks
    /// them in [`Task::check_spec`](super::Task::check_spec) instead.
    pub fn validate_family(&self) -> Result<(), SpecError> {
        match self.task {
            TaskFamily::Navigation => count(
                "landmarks.count",
                self.landmarks.count,
                1,
                "navigation needs a landmark to cover",
            ),
            TaskFamily::Pursuit => count("prey.count", self.prey.count, 1, "pursuit needs a prey"),
        }
    }

    /// Every field a world needs, whatever task runs on it: counts within [`MAX_ENTITIES`],
    /// sizes, arenas and thresholds positive and finite, speed limits positive (`inf`: none),
    /// weights finite. A `k_nearest` count larger than what exists is fine (padding).
    pub fn validate_world(&self) -> Result<(), SpecError> {
        count(
            "robots.count",
            self.robots.count,
            1,
            "a swarm needs a learning robot",
        )?;
        count("prey.count", self.prey.count, 0, "")?;
        count("landmarks.count", self.landmarks.count, 0, "")?;
        count("obstacles.count", self.obstacles.count, 0, "")?;
        if self.episode_len == 0 {
            return Err(SpecError::Zero {
                field: "episode_len",
                why: "an episode has at least one step",
            });
        }
        if self.episode_len > MAX_EPISODE_LEN {
            return Err(SpecError::TooLarge {
                field: "episode_len",
                value: self.episode_len,
                limit: MAX_EPISODE_LEN,
            });
        }
        positive("robots.size", self.robots.size)?;
        finite("robots.accel", self.robots.accel)?;
        speed("robots.max_speed", self.robots.max_speed)?;
        positive("robots.arena", self.robots.arena)?;
        positive("prey.size", self.prey.size)?;
        finite("prey.accel", self.prey.accel)?;
        speed("prey.max_speed", self.prey.max_speed)?;
        positive("prey.arena", self.prey.arena)?;
        positive("landmarks.size", self.landmarks.size)?;
        positive("landmarks.arena", self.landmarks.arena)?;
        positive("obstacles.size", self.obstacles.size)?;
        positive("obstacles.arena", self.obstacles.arena)?;
        finite("reward.distance_weight", self.reward.distance_weight)?;
        finite("reward.collision_penalty", self.reward.collision_penalty)?;
        finite("reward.catch_reward", self.reward.catch_reward)?;
        positive("success.occupied_dist", self.success.occupied_dist)?;
        if let Some(d) = self.success.catch_dist {
            positive("success.catch_dist", d)?;
        }
        if let Some(d) = self.success.collision_dist {
            positive("success.collision_dist", d)?;
        }
        if let ObservationMode::KNearest {
            robots,
            landmarks,
            obstacles,
        } = self.observation
        {
            count("observation.robots", robots, 0, "")?;
            count("observation.landmarks", landmarks, 0, "")?;
            count("observation.obstacles", obstacles, 0, "")?;
        }
        Ok(())
    }

    /// Centre distance below which two robots collide.
    pub fn collision_dist(&self) -> f64 {
        // The sum of the two radii, written as the fork's `is_collision` adds them.
        self.success
            .collision_dist
            .unwrap_or(self.robots.size + self.robots.size)
    }

    /// Centre distance below which a robot touches a prey.
    pub fn catch_dist(&self) -> f64 {
        self.success
            .catch_dist
            .unwrap_or(self.robots.size + self.prey.size)
    }

    /// A stable 64-bit fingerprint of the world this spec describes: FNV-1a-64 of
    /// [`Self::canonical_bytes`]. Blobs (format version 2) carry it, so firmware can refuse a
    /// policy trained in another world before anything runs. The paper's presets hash to
    /// `policy_core::blob::SIMPLE_SPREAD_FINGERPRINT` / `SIMPLE_TAG_COOP_FINGERPRINT`.
    pub fn fingerprint(&self) -> u64 {
        fnv1a64(&self.canonical_bytes())
    }

    /// The canonical little-endian encoding [`Self::fingerprint`] hashes (`firmware-sim/WORLD.md`,
    /// "Scenario fingerprint"): a tag, then every field in declaration order; counts as u64,
    /// reals as the f64's IEEE-754 bits, enums as a u8 id. `auto` distances are resolved to the
    /// distance the world uses, so two specs that run the same world hash the same.
    pub fn canonical_bytes(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(256);
        out.extend_from_slice(FINGERPRINT_TAG);
        let n = |out: &mut Vec<u8>, v: usize| out.extend_from_slice(&(v as u64).to_le_bytes());
        let x = |out: &mut Vec<u8>, v: f64| out.extend_from_slice(&v.to_bits().to_le_bytes());
        out.push(match self.task {
            TaskFamily::Navigation => 0,
            TaskFamily::Pursuit => 1,
        });
        n(&mut out, self.episode_len);
        let r = &self.robots;
        n(&mut out, r.count);
        [r.size, r.accel, r.max_speed, r.arena]
            .into_iter()
            .for_each(|v| x(&mut out, v));
        let p = &self.prey;
        n(&mut out, p.count);
        [p.size, p.accel, p.max_speed, p.arena]
            .into_iter()
            .for_each(|v| x(&mut out, v));
        out.push(match p.policy {
            PreyPolicy::RandomForce => 0,
            PreyPolicy::Flee => 1,
        });
        for f in [&self.landmarks, &self.obstacles] {
            n(&mut out, f.count);
            x(&mut out, f.size);
            x(&mut out, f.arena);
        }
        let w = &self.reward;
        [w.distance_weight, w.collision_penalty, w.catch_reward]
            .into_iter()
            .for_each(|v| x(&mut out, v));
        [
            self.success.occupied_dist,
            self.catch_dist(),
            self.collision_dist(),
        ]
        .into_iter()
        .for_each(|v| x(&mut out, v));
        match self.observation {
            ObservationMode::Full => out.push(0),
            ObservationMode::KNearest {
                robots,
                landmarks,
                obstacles,
            } => {
                out.push(1);
                [robots, landmarks, obstacles]
                    .into_iter()
                    .for_each(|v| n(&mut out, v));
            }
        }
        out
    }

    /// `self` if [`Self::validate_world`] passes. Deserializing calls it (a file cannot produce
    /// an invalid world); the family's own needs are checked when a world runs the built-in task
    /// ([`SwarmWorld::new`](super::SwarmWorld::new)), so a file may describe a world for a user's
    /// task (say, no landmarks and no prey).
    pub fn checked(self) -> Result<Self, SpecError> {
        self.validate_world().map(|()| self)
    }
}

/// The first bytes of every canonical encoding: names the encoding, so that a later encoding
/// (a new field) is a new tag and never collides with this one by accident.
const FINGERPRINT_TAG: &[u8] = b"mambpo-scenario-spec/1";

/// FNV-1a, 64 bit (offset basis 0xcbf29ce484222325, prime 0x100000001b3).
fn fnv1a64(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

fn count(
    field: &'static str,
    value: usize,
    min: usize,
    why: &'static str,
) -> Result<(), SpecError> {
    if value < min {
        return Err(SpecError::Zero { field, why });
    }
    if value > MAX_ENTITIES {
        return Err(SpecError::TooLarge {
            field,
            value,
            limit: MAX_ENTITIES,
        });
    }
    Ok(())
}

fn finite(field: &'static str, value: f64) -> Result<(), SpecError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(SpecError::NotFinite { field, value })
    }
}

fn positive(field: &'static str, value: f64) -> Result<(), SpecError> {
    finite(field, value)?;
    if value > 0.0 {
        Ok(())
    } else {
        Err(SpecError::NotPositive { field, value })
    }
}

/// A speed limit: positive, `+inf` meaning none.
fn speed(field: &'static str, value: f64) -> Result<(), SpecError> {
    if value.is_nan() {
        return Err(SpecError::NotFinite { field, value });
    }
    if value > 0.0 {
        Ok(())
    } else {
        Err(SpecError::NotPositive { field, value })
    }
}

// ---- The file form: every field optional, defaults from the task family's preset. ----

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SpecFile {
    task: TaskFamily,
    episode_len: Option<usize>,
    #[serde(default)]
    robots: RobotFile,
    #[serde(default)]
    prey: PreyFile,
    #[serde(default)]
    landmarks: FixtureFile,
    #[serde(default)]
    obstacles: FixtureFile,
    #[serde(default)]
    reward: RewardFile,
    #[serde(default)]
    success: SuccessFile,
    observation: Option<ObservationMode>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RobotFile {
    count: Option<usize>,
    size: Option<f64>,
    accel: Option<f64>,
    max_speed: Option<f64>,
    arena: Option<f64>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct PreyFile {
    count: Option<usize>,
    size: Option<f64>,
    accel: Option<f64>,
    max_speed: Option<f64>,
    arena: Option<f64>,
    policy: Option<PreyPolicy>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct FixtureFile {
    count: Option<usize>,
    size: Option<f64>,
    arena: Option<f64>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RewardFile {
    distance_weight: Option<f64>,
    collision_penalty: Option<f64>,
    catch_reward: Option<f64>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct SuccessFile {
    occupied_dist: Option<f64>,
    catch_dist: Option<f64>,
    collision_dist: Option<f64>,
}

impl TryFrom<SpecFile> for ScenarioSpec {
    type Error = SpecError;
    fn try_from(f: SpecFile) -> Result<Self, SpecError> {
        let d = ScenarioSpec::preset(f.task);
        let fixture = |g: FixtureFile, d: FixtureSpec| FixtureSpec {
            count: g.count.unwrap_or(d.count),
            size: g.size.unwrap_or(d.size),
            arena: g.arena.unwrap_or(d.arena),
        };
        let spec = ScenarioSpec {
            task: f.task,
            episode_len: f.episode_len.unwrap_or(d.episode_len),
            robots: RobotSpec {
                count: f.robots.count.unwrap_or(d.robots.count),
                size: f.robots.size.unwrap_or(d.robots.size),
                accel: f.robots.accel.unwrap_or(d.robots.accel),
                max_speed: f.robots.max_speed.unwrap_or(d.robots.max_speed),
                arena: f.robots.arena.unwrap_or(d.robots.arena),
            },
            prey: PreySpec {
                count: f.prey.count.unwrap_or(d.prey.count),
                size: f.prey.size.unwrap_or(d.prey.size),
                accel: f.prey.accel.unwrap_or(d.prey.accel),
                max_speed: f.prey.max_speed.unwrap_or(d.prey.max_speed),
                arena: f.prey.arena.unwrap_or(d.prey.arena),
                policy: f.prey.policy.unwrap_or(d.prey.policy),
            },
            landmarks: fixture(f.landmarks, d.landmarks),
            obstacles: fixture(f.obstacles, d.obstacles),
            reward: RewardSpec {
                distance_weight: f.reward.distance_weight.unwrap_or(d.reward.distance_weight),
                collision_penalty: f
                    .reward
                    .collision_penalty
                    .unwrap_or(d.reward.collision_penalty),
                catch_reward: f.reward.catch_reward.unwrap_or(d.reward.catch_reward),
            },
            success: SuccessSpec {
                occupied_dist: f.success.occupied_dist.unwrap_or(d.success.occupied_dist),
                catch_dist: f.success.catch_dist.or(d.success.catch_dist),
                collision_dist: f.success.collision_dist.or(d.success.collision_dist),
            },
            observation: f.observation.unwrap_or(d.observation),
        };
        spec.checked()
    }
}

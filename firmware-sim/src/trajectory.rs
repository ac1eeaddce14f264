//! The trajectory file: what the trainer saw and did, for checking the firmware against it.
//!
//! `host-trainer export` writes one of these next to the robots' blobs. It holds, per robot, a
//! list of observations with the trainer's own actions for them (deterministic `tanh(μ)` and a
//! sampled `tanh(μ + σ·ε)` together with the ε it used), and a few closed-loop episodes that the
//! trainer drove with its deterministic actions. `firmware-sim validate` replays both through
//! the onboard actors (see [`crate::validate`]).
//!
//! The file is JSON. `serde_json` writes `f32`/`f64` in shortest round-trip form, so every
//! number read back is bit-identical to the one written; that is what makes a zero-difference
//! comparison meaningful.
//!
//! Closed-loop episodes are reset and stepped with `firmware_sim::world::episode_rng(seed,
//! episode)` (which also drives the prey in tag), so the firmware can redo them exactly.

use serde::{Deserialize, Serialize};
use std::path::Path;

use crate::world::swarm::ScenarioSpec;
use crate::world::Scenario;

/// Version of the layout below for a paper scenario's preset world (no `spec`).
pub const TRAJECTORY_FORMAT_VERSION: u32 = 1;
/// Version 2: the same layout plus `spec`, the world the episodes ran in (any N); what
/// `host-trainer export` writes.
pub const TRAJECTORY_FORMAT_VERSION_SPEC: u32 = 2;

/// The whole file.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct TrajectoryFile {
    /// Must equal [`TRAJECTORY_FORMAT_VERSION`].
    pub format_version: u32,
    /// Task of every robot and episode in the file (`"simple_spread"` or `"simple_tag_coop"`);
    /// with a `spec`, the paper scenario of its task family (navigation: spread, pursuit: tag).
    pub scenario: Scenario,
    /// Version 2: the world every episode ran in; absent (version 1): the preset of `scenario`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub spec: Option<ScenarioSpec>,
    /// Free text from the exporter (run directory, checkpoint, commit); not interpreted.
    #[serde(default)]
    pub provenance: String,
    /// One entry per robot, any order; each robot index appears once.
    pub robots: Vec<RobotTrajectory>,
    /// Episodes driven by the trainer's deterministic actions (may be empty).
    #[serde(default)]
    pub episodes: Vec<ClosedLoopEpisode>,
}

/// Observations of one robot and the trainer's actions for them.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct RobotTrajectory {
    /// Robot (agent) index in world order, 0..N.
    pub agent: usize,
    /// Open-loop records: each is checked independently.
    pub records: Vec<ActionRecord>,
}

/// One observation and what the trainer's actor did with it.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct ActionRecord {
    /// The observation as the trainer's network received it (f32, the world's length: 18 or
    /// 16 for the presets).
    pub obs: Vec<f32>,
    /// The trainer's deterministic action `tanh(μ)`.
    pub det_action: [f32; 2],
    /// The standard-normal noise the trainer used for `sampled_action`.
    pub eps: [f32; 2],
    /// The trainer's sampled action `tanh(μ + σ·eps)`.
    pub sampled_action: [f32; 2],
}

/// One episode as the trainer drove it with deterministic actions.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct ClosedLoopEpisode {
    /// Seed passed to `world::episode_rng`.
    pub seed: u64,
    /// Episode index passed to `world::episode_rng`.
    pub episode: u64,
    /// `positions[t][k]`: position of world agent `k` (the N robots, then the prey; spread: the
    /// 3 robots; tag: the 3 predators then the prey, see [`Scenario::n_world_agents`]) at time
    /// `t`, where `t = 0` is the reset state and `t = 1..=L` the post-step states (L = the
    /// episode length, 25 for the presets), so L + 1 rows.
    pub positions: Vec<Vec<[f64; 2]>>,
    /// `actions[t][i]`: the trainer's deterministic action of robot `i` at step `t`, L rows of
    /// N actions.
    pub actions: Vec<Vec<[f32; 2]>>,
}

/// Why a trajectory file could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum TrajectoryError {
    /// The file could not be opened, read or written.
    #[error("trajectory file {path}: {cause}")]
    Io {
        /// The file.
        path: String,
        /// The I/O error.
        cause: std::io::Error,
    },
    /// The file is not valid JSON of the expected shape.
    #[error("trajectory file {path}: not a valid trajectory file: {cause}")]
    Parse {
        /// The file.
        path: String,
        /// The parse error.
        cause: serde_json::Error,
    },
    /// The file parsed but its content is inconsistent.
    #[error("trajectory file {path}: {problem}")]
    Invalid {
        /// The file.
        path: String,
        /// What is wrong.
        problem: String,
    },
}

impl TrajectoryFile {
    /// Checks the invariants documented on the types: version, robot indices, observation
    /// lengths, finite numbers, episode shapes.
    pub fn check(&self) -> Result<(), String> {
        match (self.format_version, &self.spec) {
            (TRAJECTORY_FORMAT_VERSION, None) | (TRAJECTORY_FORMAT_VERSION_SPEC, Some(_)) => {}
            (TRAJECTORY_FORMAT_VERSION, Some(_)) => {
                return Err("format_version 1 has no spec (version 2 has)".into())
            }
            (TRAJECTORY_FORMAT_VERSION_SPEC, None) => {
                return Err("format_version 2 needs the spec of its world".into())
            }
            (other, _) => {
                return Err(format!(
                    "format_version {other} is not the supported {TRAJECTORY_FORMAT_VERSION} or \
                     {TRAJECTORY_FORMAT_VERSION_SPEC}"
                ))
            }
        }
        let spec = self.world();
        let family = match spec.task {
            crate::world::swarm::TaskFamily::Navigation => Scenario::SimpleSpread,
            crate::world::swarm::TaskFamily::Pursuit => Scenario::SimpleTagCoop,
        };
        if family != self.scenario {
            return Err(format!(
                "scenario {} is not the spec's task family ({:?} is {family})",
                self.scenario, spec.task
            ));
        }
        let world = crate::world::swarm::SwarmWorld::new(spec)
            .map_err(|e| format!("the file's world: {e}"))?;
        let (n_robots, obs_dim, steps) = (world.n_robots(), world.obs_dim(), world.episode_len());
        let mut seen = vec![false; n_robots];
        for robot in &self.robots {
            let slot = seen
                .get_mut(robot.agent)
                .ok_or_else(|| format!("robot index {} is not in 0..{n_robots}", robot.agent))?;
            if *slot {
                return Err(format!("robot {} appears twice", robot.agent));
            }
            *slot = true;
            for (n, rec) in robot.records.iter().enumerate() {
                if rec.obs.len() != obs_dim {
                    return Err(format!(
                        "robot {} record {n}: observation has {} values, {:?} needs {obs_dim}",
                        robot.agent,
                        rec.obs.len(),
                        self.scenario
                    ));
                }
                let all = rec
                    .obs
                    .iter()
                    .chain(&rec.det_action)
                    .chain(&rec.eps)
                    .chain(&rec.sampled_action);
                if all.clone().any(|x| !x.is_finite()) {
                    return Err(format!(
                        "robot {} record {n}: non-finite value",
                        robot.agent
                    ));
                }
            }
        }
        let movers = n_robots + spec.prey.count;
        for ep in &self.episodes {
            let name = format!("episode (seed {}, episode {})", ep.seed, ep.episode);
            if ep.positions.len() != steps + 1 {
                return Err(format!(
                    "{name}: {} position rows, expected {}",
                    ep.positions.len(),
                    steps + 1
                ));
            }
            if ep.actions.len() != steps {
                return Err(format!(
                    "{name}: {} action rows, expected {steps}",
                    ep.actions.len()
                ));
            }
            if let Some((t, row)) = ep
                .actions
                .iter()
                .enumerate()
                .find(|(_, r)| r.len() != n_robots)
            {
                return Err(format!(
                    "{name}: step {t} has {} actions, expected {n_robots}",
                    row.len()
                ));
            }
            for (t, row) in ep.positions.iter().enumerate() {
                if row.len() != movers {
                    return Err(format!(
                        "{name}: step {t} has {} positions, expected {movers}",
                        row.len()
                    ));
                }
                if row.iter().flatten().any(|x| !x.is_finite()) {
                    return Err(format!("{name}: step {t}: non-finite position"));
                }
            }
        }
        Ok(())
    }

    /// The world the file's episodes ran in: its spec, or the preset of its scenario.
    pub fn world(&self) -> ScenarioSpec {
        self.spec
            .unwrap_or_else(|| crate::firmware::preset_spec(self.scenario))
    }

    /// Reads and checks a trajectory file.
    pub fn read(path: &Path) -> Result<Self, TrajectoryError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|cause| TrajectoryError::Io {
            path: name.clone(),
            cause,
        })?;
        let file: TrajectoryFile =
            serde_json::from_str(&text).map_err(|cause| TrajectoryError::Parse {
                path: name.clone(),
                cause,
            })?;
        file.check().map_err(|problem| TrajectoryError::Invalid {
            path: name,
            problem,
        })?;
        Ok(file)
    }

    /// Checks and writes the file atomically (temporary file in the same directory, then
    /// rename), so a reader never sees half a file.
    pub fn write(&self, path: &Path) -> Result<(), TrajectoryError> {
        let name = path.display().to_string();
        self.check().map_err(|problem| TrajectoryError::Invalid {
            path: name.clone(),
            problem,
        })?;
        let text = serde_json::to_string(self).map_err(|cause| TrajectoryError::Parse {
            path: name.clone(),
            cause,
        })?;
        crate::atomic_file::write_atomic(path, text.as_bytes())
            .map_err(|cause| TrajectoryError::Io { path: name, cause })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::EPISODE_LEN as STEPS_PER_EPISODE;

    fn sample() -> TrajectoryFile {
        // Values chosen to need all 24 mantissa bits, so a lossy text form would show.
        let obs: Vec<f32> = (0..18).map(|k| 0.1f32 + k as f32 / 3.0).collect();
        TrajectoryFile {
            format_version: TRAJECTORY_FORMAT_VERSION,
            scenario: Scenario::SimpleSpread,
            spec: None,
            provenance: "test".into(),
            robots: vec![RobotTrajectory {
                agent: 1,
                records: vec![ActionRecord {
                    obs,
                    det_action: [1.0 / 3.0, -0.7],
                    eps: [0.123_456_79, -1.5],
                    sampled_action: [0.999_999_9, f32::MIN_POSITIVE],
                }],
            }],
            episodes: vec![ClosedLoopEpisode {
                seed: 7,
                episode: 3,
                positions: vec![vec![[0.1, 1.0 / 3.0]; 3]; STEPS_PER_EPISODE + 1],
                // One row of 3 actions per step (a `Vec` since the file holds any N).
                actions: vec![vec![[0.5, -0.25]; 3]; STEPS_PER_EPISODE],
            }],
        }
    }

    #[test]
    fn json_round_trip_is_bit_exact() {
        let dir = std::env::temp_dir().join(format!("traj_rt_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("traj.json");
        let original = sample();
        original.write(&path).unwrap();
        let back = TrajectoryFile::read(&path).unwrap();
        let bits = |f: &TrajectoryFile| -> Vec<u32> {
            f.robots[0].records[0]
                .obs
                .iter()
                .chain(&f.robots[0].records[0].det_action)
                .chain(&f.robots[0].records[0].eps)
                .chain(&f.robots[0].records[0].sampled_action)
                .map(|x| x.to_bits())
                .collect()
        };
        assert_eq!(bits(&original), bits(&back));
        assert_eq!(original, back);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn inconsistent_files_are_rejected_with_a_reason() {
        let mut wrong_len = sample();
        wrong_len.robots[0].records[0].obs.pop();
        assert!(wrong_len.check().unwrap_err().contains("17 values"));

        let mut dup = sample();
        dup.robots.push(dup.robots[0].clone());
        assert!(dup.check().unwrap_err().contains("twice"));

        let mut bad_agent = sample();
        bad_agent.robots[0].agent = 3;
        assert!(bad_agent.check().unwrap_err().contains("not in 0..3"));

        let mut nan = sample();
        nan.robots[0].records[0].eps[0] = f32::NAN;
        assert!(nan.check().unwrap_err().contains("non-finite"));

        let mut short = sample();
        short.episodes[0].positions.pop();
        assert!(short.check().unwrap_err().contains("position rows"));

        let mut tag_rows = sample();
        tag_rows.scenario = Scenario::SimpleTagCoop;
        tag_rows.robots.clear();
        assert!(tag_rows.check().unwrap_err().contains("expected 4"));
    }

    #[test]
    fn version_2_files_carry_a_spec_of_their_scenario_and_n_actions_per_step() {
        let mut v2 = sample();
        v2.format_version = TRAJECTORY_FORMAT_VERSION_SPEC;
        assert!(v2.check().unwrap_err().contains("needs the spec"));
        v2.spec = Some(ScenarioSpec::simple_spread());
        assert_eq!(v2.check(), Ok(()));
        let mut v1_with_spec = v2.clone();
        v1_with_spec.format_version = TRAJECTORY_FORMAT_VERSION;
        assert!(v1_with_spec.check().unwrap_err().contains("has no spec"));
        let mut wrong_family = v2.clone();
        wrong_family.spec = Some(ScenarioSpec::simple_tag_coop());
        assert!(wrong_family.check().unwrap_err().contains("task family"));
        // Six robots: robot 5 exists, and every step needs six actions.
        let mut six = v2.clone();
        let spec = six.spec.as_mut().unwrap();
        spec.robots.count = 6;
        spec.observation = crate::world::swarm::ObservationMode::KNearest {
            robots: 5,
            landmarks: 3,
            obstacles: 0,
        };
        six.robots[0].agent = 5;
        six.robots[0].records[0].obs = vec![0.5; 4 + 3 * (5 + 3)];
        six.episodes[0].positions = vec![vec![[0.1, 0.2]; 6]; STEPS_PER_EPISODE + 1];
        assert!(six
            .check()
            .unwrap_err()
            .contains("has 3 actions, expected 6"));
        six.episodes[0].actions = vec![vec![[0.5, -0.25]; 6]; STEPS_PER_EPISODE];
        assert_eq!(six.check(), Ok(()));
        six.robots[0].agent = 6;
        assert!(six.check().unwrap_err().contains("not in 0..6"));
    }

    #[test]
    fn garbage_is_a_parse_error_not_a_panic() {
        let dir = std::env::temp_dir().join(format!("traj_bad_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("bad.json");
        std::fs::write(&path, b"{\"format_version\": 1, \"scenario\": \"soccer\"}").unwrap();
        assert!(matches!(
            TrajectoryFile::read(&path),
            Err(TrajectoryError::Parse { .. })
        ));
        assert!(matches!(
            TrajectoryFile::read(&dir.join("missing.json")),
            Err(TrajectoryError::Io { .. })
        ));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

//! Onboard versus trainer: proof that what runs on the robots is what the trainer trained.
//!
//! Two checks against a trajectory file written by `host-trainer export`:
//! * **open loop**: every recorded observation goes through the robot's onboard actor; the
//!   deterministic action is compared with the trainer's `tanh(μ)` and the action sampled with the
//!   trainer's own noise ε with the trainer's `tanh(μ + σ·ε)`. Per robot: max abs error, RMSE and
//!   cosine similarity, and pass/fail against an absolute tolerance on the action components;
//! * **closed loop**: each recorded episode is re-run with the firmware driving the robots from the
//!   same reset (and prey stream, [`crate::world::episode_rng`]); the largest position divergence
//!   from the trainer's run over the episode is reported and compared with a tolerance.
//!
//! The file layout lives in [`crate::trajectory`] and is re-exported here, because the trainer's
//! exporter and this validator must agree on exactly one definition.

pub use crate::trajectory::{
    ActionRecord, ClosedLoopEpisode, RobotTrajectory, TrajectoryError, TrajectoryFile,
    TRAJECTORY_FORMAT_VERSION,
};

use crate::firmware::Swarm;
use crate::world::{Scenario, Vec2};

/// Default tolerance on each action component (the starting point; policy-core's
/// self-test uses the same bound).
pub const DEFAULT_ACTION_TOLERANCE: f64 = 1e-5;
/// Default tolerance on closed-loop position divergence (world units; the arena is ~2 wide).
pub const DEFAULT_POSITION_TOLERANCE: f64 = 1e-3;

/// Why validation could not be carried out at all (as opposed to failing).
#[derive(Debug, thiserror::Error)]
pub enum ValidateError {
    /// The trajectory file and the blobs are for different tasks.
    #[error("trajectory file is for {file}, the blobs are for {blobs}")]
    ScenarioMismatch {
        /// The file's scenario.
        file: Scenario,
        /// The swarm's scenario.
        blobs: Scenario,
    },
    /// The trajectory file's episodes ran in another world than the blobs were booted for.
    #[error(
        "trajectory file is for world {file:#018x} (scenario fingerprint), the blobs for world \
         {blobs:#018x}"
    )]
    WorldMismatch {
        /// The file's world fingerprint.
        file: u64,
        /// The swarm's world fingerprint.
        blobs: u64,
    },
    /// The trajectory file's content is inconsistent (see [`TrajectoryFile::check`]).
    #[error("invalid trajectory file: {0}")]
    InvalidFile(String),
    /// The swarm acts stochastically; validation needs deterministic robots.
    #[error("validation needs deterministic robots (boot the swarm without noise)")]
    StochasticSwarm,
}

/// Error statistics of onboard actions against reference actions.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ActionErrorStats {
    /// Action vectors compared.
    pub count: usize,
    /// Largest |onboard − trainer| over all components.
    pub max_abs: f64,
    /// Root mean square of the component differences.
    pub rmse: f64,
    /// Cosine similarity of the concatenated onboard and trainer action vectors (1 = same
    /// direction; 1 by convention when both are all zero).
    pub cosine: f64,
}

impl ActionErrorStats {
    /// Statistics of `onboard` against `reference` (same length).
    pub fn between(onboard: &[[f32; 2]], reference: &[[f32; 2]]) -> Self {
        let mut max_abs = 0.0f64;
        let (mut sq, mut dot, mut n_on, mut n_ref) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for (a, b) in onboard.iter().flatten().zip(reference.iter().flatten()) {
            let (a, b) = (f64::from(*a), f64::from(*b));
            let d = (a - b).abs();
            max_abs = nan_max(max_abs, d);
            sq += d * d;
            dot += a * b;
            n_on += a * a;
            n_ref += b * b;
        }
        let components = 2 * onboard.len().min(reference.len());
        let cosine = if n_on == 0.0 && n_ref == 0.0 {
            1.0
        } else if n_on == 0.0 || n_ref == 0.0 {
            0.0
        } else {
            dot / (n_on.sqrt() * n_ref.sqrt())
        };
        ActionErrorStats {
            count: onboard.len().min(reference.len()),
            max_abs,
            rmse: if components == 0 {
                0.0
            } else {
                (sq / components as f64).sqrt()
            },
            cosine,
        }
    }

    /// Whether every component is within `tolerance` (NaN fails).
    pub fn within(&self, tolerance: f64) -> bool {
        self.max_abs <= tolerance
    }
}

/// Open-loop result of one robot.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RobotParity {
    /// Robot (agent) index.
    pub agent: usize,
    /// Deterministic action `tanh(μ)` against the trainer's.
    pub deterministic: ActionErrorStats,
    /// Action sampled with the trainer's ε against the trainer's sampled action.
    pub sampled: ActionErrorStats,
    /// Both within the action tolerance.
    pub pass: bool,
}

/// Closed-loop result of one episode.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EpisodeParity {
    /// Seed of the episode.
    pub seed: u64,
    /// Episode index.
    pub episode: u64,
    /// Largest distance between a firmware-driven and the trainer-driven agent position over the
    /// episode (reset state included, all world agents, tag's prey too).
    pub max_position_divergence: f64,
    /// Time step (0 = reset) where that largest divergence occurs.
    pub at_step: usize,
    /// Largest |firmware − trainer| action component over the episode.
    pub max_action_diff: f64,
    /// Divergence within the position tolerance.
    pub pass: bool,
}

/// Everything `firmware-sim validate` reports.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ValidationReport {
    /// The task.
    pub scenario: Scenario,
    /// The trajectory file's provenance text.
    pub provenance: String,
    /// Tolerance on action components.
    pub action_tolerance: f64,
    /// Tolerance on closed-loop position divergence.
    pub position_tolerance: f64,
    /// Per robot present in the file, in agent order.
    pub robots: Vec<RobotParity>,
    /// Per recorded episode.
    pub episodes: Vec<EpisodeParity>,
    /// Largest closed-loop position divergence over all episodes (0 if none recorded).
    pub max_position_divergence: f64,
    /// Robots the file has no open-loop records for: nothing vouches for them, so the
    /// validation cannot pass.
    pub unchecked_robots: Vec<usize>,
    /// Every robot was checked and passed, and every episode passed.
    pub pass: bool,
}

/// Runs both checks. `swarm` must be deterministic and booted for the file's scenario.
pub fn validate(
    swarm: &Swarm,
    file: &TrajectoryFile,
    action_tolerance: f64,
    position_tolerance: f64,
) -> Result<ValidationReport, ValidateError> {
    file.check().map_err(ValidateError::InvalidFile)?;
    if file.scenario != swarm.scenario() {
        return Err(ValidateError::ScenarioMismatch {
            file: file.scenario,
            blobs: swarm.scenario(),
        });
    }
    let file_world = file.world().fingerprint();
    if file_world != swarm.world().fingerprint {
        return Err(ValidateError::WorldMismatch {
            file: file_world,
            blobs: swarm.world().fingerprint,
        });
    }
    if swarm.robots().iter().any(|r| r.is_stochastic()) {
        return Err(ValidateError::StochasticSwarm);
    }
    let mut robots: Vec<RobotParity> = file
        .robots
        .iter()
        .map(|traj| open_loop(swarm, traj, action_tolerance))
        .collect();
    robots.sort_by_key(|r| r.agent);

    let mut closed_swarm = swarm.clone();
    let episodes: Vec<EpisodeParity> = file
        .episodes
        .iter()
        .map(|ep| closed_loop(&mut closed_swarm, ep, position_tolerance))
        .collect();
    let max_position_divergence = episodes
        .iter()
        .map(|e| e.max_position_divergence)
        .fold(0.0, nan_max);
    let unchecked_robots: Vec<usize> = (0..swarm.robots().len())
        .filter(|&agent| {
            !robots
                .iter()
                .any(|r| r.agent == agent && r.deterministic.count > 0)
        })
        .collect();
    let pass = unchecked_robots.is_empty()
        && robots.iter().all(|r| r.pass)
        && episodes.iter().all(|e| e.pass);
    Ok(ValidationReport {
        scenario: file.scenario,
        provenance: file.provenance.clone(),
        action_tolerance,
        position_tolerance,
        robots,
        episodes,
        max_position_divergence,
        unchecked_robots,
        pass,
    })
}

/// `max` that lets NaN win, so a NaN error or divergence cannot hide as a pass.
fn nan_max(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() {
        f64::NAN
    } else {
        a.max(b)
    }
}

fn open_loop(swarm: &Swarm, traj: &RobotTrajectory, tolerance: f64) -> RobotParity {
    // TrajectoryFile::check guarantees 0 ≤ agent < N and the world's observation length.
    let actor = swarm.robots()[traj.agent].actor();
    let nan = [f32::NAN; 2];
    let det: Vec<[f32; 2]> = traj
        .records
        .iter()
        .map(|r| actor.act_f32(&r.obs).unwrap_or(nan))
        .collect();
    let sampled: Vec<[f32; 2]> = traj
        .records
        .iter()
        .map(|r| actor.act_with_eps_f32(&r.obs, &r.eps).unwrap_or(nan))
        .collect();
    let det_ref: Vec<[f32; 2]> = traj.records.iter().map(|r| r.det_action).collect();
    let sampled_ref: Vec<[f32; 2]> = traj.records.iter().map(|r| r.sampled_action).collect();
    let deterministic = ActionErrorStats::between(&det, &det_ref);
    let sampled = ActionErrorStats::between(&sampled, &sampled_ref);
    RobotParity {
        agent: traj.agent,
        pass: deterministic.within(tolerance) && sampled.within(tolerance),
        deterministic,
        sampled,
    }
}

fn distance(a: Vec2, b: Vec2) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

fn closed_loop(swarm: &mut Swarm, ep: &ClosedLoopEpisode, tolerance: f64) -> EpisodeParity {
    let mut worst = (0.0f64, 0usize);
    let mut max_action_diff = 0.0f64;
    // The swarm's world was built once when it booted, so it cannot fail here; if it did, the
    // episode would not pass.
    let Ok(mut world) = swarm.new_world() else {
        return EpisodeParity {
            seed: ep.seed,
            episode: ep.episode,
            max_position_divergence: f64::NAN,
            at_step: 0,
            max_action_diff: f64::NAN,
            pass: false,
        };
    };
    let mut t = 0usize;
    // For a preset world the swarm world's numbers are the 3-robot Env's bit for bit.
    let run = swarm.run_world_episode(&mut world, ep.seed, ep.episode, |env, step| {
        if let Some((actions, _)) = step {
            // `actions` were taken at time t−1… written as row t−1 of the trainer's actions.
            for (mine, theirs) in actions.iter().zip(&ep.actions[t - 1]) {
                for (a, b) in mine.iter().zip(theirs) {
                    max_action_diff = nan_max(max_action_diff, (a - f64::from(*b)).abs());
                }
            }
        }
        for (mine, theirs) in env.agent_positions().iter().zip(&ep.positions[t]) {
            let d = distance(*mine, *theirs);
            if d.is_nan() || d > worst.0 {
                worst = (d, t);
            }
        }
        t += 1;
    });
    if run.is_err() {
        worst = (f64::NAN, t);
    }
    debug_assert_eq!(t, ep.positions.len());
    EpisodeParity {
        seed: ep.seed,
        episode: ep.episode,
        max_position_divergence: worst.0,
        at_step: worst.1,
        max_action_diff,
        pass: worst.0 <= tolerance,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testkit::{random_team, reference_trajectories, team_blobs};

    fn setup(scenario: Scenario) -> (Swarm, TrajectoryFile) {
        let team = random_team(scenario, 40);
        let swarm = Swarm::boot(&team_blobs(&team, 2), scenario, None).unwrap();
        (swarm, reference_trajectories(&team, 7, 2))
    }

    #[test]
    fn stats_match_hand_computed_values() {
        let s = ActionErrorStats::between(&[[1.0, 0.0], [0.0, 1.0]], &[[1.0, 0.5], [0.0, 1.0]]);
        assert_eq!(s.count, 2);
        assert_eq!(s.max_abs, 0.5);
        // One of four components differs by 0.5: sqrt(0.25 / 4).
        assert!((s.rmse - 0.25).abs() < 1e-12);
        // dot = 2, |a| = √2, |b| = √2.25.
        assert!((s.cosine - 2.0 / (2f64.sqrt() * 2.25f64.sqrt())).abs() < 1e-12);
        let nan = ActionErrorStats::between(&[[f32::NAN, 0.0]], &[[0.0, 0.0]]);
        assert!(!nan.within(1.0));
    }

    #[test]
    fn onboard_matches_an_independent_trainer_open_and_closed_loop() {
        for scenario in Scenario::ALL {
            let (swarm, file) = setup(scenario);
            let report = validate(&swarm, &file, 1e-5, 1e-4).unwrap();
            assert!(report.pass, "{report:#?}");
            assert_eq!(report.robots.len(), 3);
            for r in &report.robots {
                assert_eq!(r.deterministic.count, 2 * 25);
                assert!(r.deterministic.cosine > 0.999_999);
            }
            assert_eq!(report.episodes.len(), 2);
            for e in &report.episodes {
                // Same reset, so step 0 cannot be where they differ unless nothing differs.
                assert!(e.max_action_diff < 1e-5, "{e:?}");
            }
        }
    }

    #[test]
    fn wrong_actions_and_diverging_paths_fail() {
        let (swarm, mut file) = setup(Scenario::SimpleSpread);
        file.robots[1].records[3].det_action[0] += 1e-3;
        file.robots[2].records[0].sampled_action[1] -= 2e-3;
        file.episodes[1].positions[10][2][0] += 0.05;
        let report = validate(&swarm, &file, 1e-5, 1e-4).unwrap();
        assert!(!report.pass);
        let r = &report.robots;
        assert!(r[0].pass);
        assert!(!r[1].pass && (r[1].deterministic.max_abs - 1e-3).abs() < 1e-5);
        assert!(r[1].sampled.within(1e-5));
        assert!(!r[2].pass && (r[2].sampled.max_abs - 2e-3).abs() < 1e-5);
        assert!(report.episodes[0].pass);
        let e = &report.episodes[1];
        assert!(!e.pass);
        assert_eq!(e.at_step, 10);
        assert!((e.max_position_divergence - 0.05).abs() < 1e-4);
        assert!((report.max_position_divergence - 0.05).abs() < 1e-4);
    }

    #[test]
    fn mismatched_inputs_are_errors() {
        let (swarm, _) = setup(Scenario::SimpleSpread);
        let (_, tag_file) = setup(Scenario::SimpleTagCoop);
        assert!(matches!(
            validate(&swarm, &tag_file, 1e-5, 1e-4),
            Err(ValidateError::ScenarioMismatch { .. })
        ));
        let (_, mut broken) = setup(Scenario::SimpleSpread);
        broken.robots[0].agent = 7;
        assert!(matches!(
            validate(&swarm, &broken, 1e-5, 1e-4),
            Err(ValidateError::InvalidFile(_))
        ));
        let (_, mut partial) = setup(Scenario::SimpleSpread);
        partial.robots.remove(1);
        let report = validate(&swarm, &partial, 1e-5, 1e-4).unwrap();
        assert!(report.robots.iter().all(|r| r.pass));
        assert_eq!(report.unchecked_robots, [1]);
        assert!(!report.pass, "a robot nobody checked cannot pass");
        let empty = TrajectoryFile {
            robots: vec![],
            episodes: vec![],
            ..broken
        };
        let report = validate(&swarm, &empty, 1e-5, 1e-4).unwrap();
        assert_eq!(report.unchecked_robots, [0, 1, 2]);
        assert!(!report.pass);
    }
}

//! Export of a policy checkpoint for the robots: one policy-core blob (format version 2) per
//! robot, the swarm manifest `swarm.json` that ties them together and records the world they
//! were trained in (its scenario spec), and a trajectory file for `firmware-sim validate`.
//!
//! The team size N is the checkpoint's number of actors, and the world is the run's scenario
//! spec ([`TrainConfig::world_spec`](crate::config::TrainConfig::world_spec)); every blob carries N and the spec's fingerprint, so firmware refuses a
//! blob trained in another world. The closed-loop episodes (and so every open-loop record and
//! golden pair) are recorded in `firmware_sim::world::swarm::SwarmWorld`, which for the paper's
//! presets is the 3-robot `Env` bit for bit.
//!
//! Blob weights are in PyTorch `nn.Linear` order `W[out][in]` row-major (W1, b1, W2, b2, W_mean,
//! b_mean, W_logstd, b_logstd); the trainer stores `W[in][out]`, so every weight is transposed
//! here. Golden pairs and every action in the trajectory file come from the trainer's own
//! forward pass (the burn kernels in `nets`), on observations from deterministic evaluation
//! episodes. Everything is computed in memory first; files are then written atomically, blobs
//! last-to-first never partially.

use crate::config::Algo;
use crate::nn::{actor_deterministic, actor_sample, LogStdClamp, Net};
use crate::rng::{fill_normal, stream_rng, Stream};
use crate::run::checkpoint::{write_atomic, PolicyCheckpoint};
use firmware_sim::firmware::blob_scenario;
use firmware_sim::manifest::{SwarmManifest, MANIFEST_FILE};
use firmware_sim::trajectory::{
    ActionRecord, ClosedLoopEpisode, RobotTrajectory, TrajectoryFile,
    TRAJECTORY_FORMAT_VERSION_SPEC,
};
use firmware_sim::world::swarm::{ScenarioSpec, SwarmWorld};
use firmware_sim::world::{episode_rng, Scenario as WorldScenario};
use policy_core::blob::{self, Algorithm, BlobMeta, GoldenRef, LayerSizes, MAX_GOLDEN};
use std::path::{Path, PathBuf};

/// Why an export failed.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// The checkpoint holds something that must not reach a robot.
    #[error("refusing to export: {0}")]
    Refused(String),
    /// Encoding a blob failed.
    #[error("encoding the blob of robot {robot}: {source:?}")]
    Blob {
        /// Robot index.
        robot: usize,
        /// The encoder's error.
        source: policy_core::BlobError,
    },
    /// Writing failed.
    #[error("{path}: {message}")]
    Write {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
}

/// What an export wrote.
#[derive(Debug, Clone)]
pub struct ExportSummary {
    /// Blob files, robot order.
    pub blobs: Vec<PathBuf>,
    /// The trajectory file.
    pub trajectories: PathBuf,
    /// The swarm manifest (`swarm.json`).
    pub manifest: PathBuf,
    /// Closed-loop episodes recorded.
    pub episodes: usize,
}

/// The flat blob weight vector of an actor: transposes each `W[in][out]` to `W[out][in]`.
pub fn blob_weights(actor: &Net) -> Vec<f32> {
    let mut out = Vec::with_capacity(actor.len());
    for l in 0..actor.shapes.len() {
        let (i, o) = actor.shapes[l];
        let (w, b) = actor.layer(l);
        for row in 0..o {
            for col in 0..i {
                out.push(w[col * o + row]);
            }
        }
        out.extend_from_slice(b);
    }
    out
}

/// A 16-byte run identifier: hex of an FNV-1a hash of the settings that decide what the run
/// computes ([`crate::config::TrainConfig::identity_toml`]).
fn run_id(ckpt: &PolicyCheckpoint) -> [u8; 16] {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in ckpt.config.identity_toml().bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    let mut id = [0u8; 16];
    id.copy_from_slice(format!("{h:016x}").as_bytes());
    id
}

/// The paper scenario the trajectory file names: the spec's task family's (the spec itself
/// says which world).
fn family_scenario(spec: &ScenarioSpec) -> WorldScenario {
    match spec.task {
        firmware_sim::world::swarm::TaskFamily::Navigation => WorldScenario::SimpleSpread,
        firmware_sim::world::swarm::TaskFamily::Pursuit => WorldScenario::SimpleTagCoop,
    }
}

/// Exports `ckpt` into `dir`: `robot_<i>.blob` for each of its N actors, `trajectories.json`
/// with `episodes` closed-loop evaluation episodes seeded `seed`, and `swarm.json`.
pub fn export(
    ckpt: &PolicyCheckpoint,
    dir: &Path,
    episodes: u64,
    seed: u64,
    provenance: &str,
) -> Result<ExportSummary, ExportError> {
    let cfg = &ckpt.config;
    let spec = cfg.world_spec();
    let mut world = SwarmWorld::new(spec)
        .map_err(|e| ExportError::Refused(format!("the run's world is invalid: {e}")))?;
    let n = ckpt.actors.len();
    if n != world.n_robots() {
        return Err(ExportError::Refused(format!(
            "the checkpoint has {n} actors, but its world has {} robots",
            world.n_robots()
        )));
    }
    if n > usize::from(u8::MAX) + 1 {
        return Err(ExportError::Refused(format!(
            "{n} robots: a blob's agent index is one byte (at most 256 robots)"
        )));
    }
    let obs_dim = world.obs_dim();
    for (i, a) in ckpt.actors.iter().enumerate() {
        if !a.is_finite() {
            return Err(ExportError::Refused(format!(
                "actor {i} has non-finite weights"
            )));
        }
        if a.shapes.len() != 4 || a.shapes[2].1 != 2 || a.shapes[3].1 != 2 {
            return Err(ExportError::Refused(format!(
                "actor {i} is not an obs→h→h→(2,2) network"
            )));
        }
        if a.shapes[0].0 != obs_dim {
            return Err(ExportError::Refused(format!(
                "actor {i} takes {} observation numbers, its world gives {obs_dim}",
                a.shapes[0].0
            )));
        }
    }
    let clamp = LogStdClamp {
        min: cfg.log_std_min,
        max: cfg.log_std_max,
    };

    // Closed-loop deterministic episodes; every visited observation becomes an open-loop record.
    let mut robots: Vec<RobotTrajectory> = (0..n)
        .map(|agent| RobotTrajectory {
            agent,
            records: Vec::new(),
        })
        .collect();
    let mut closed = Vec::new();
    let mut noise = stream_rng(cfg.seed, Stream::Export);
    let mut joint = vec![0.0f64; world.joint_obs_dim()];
    for e in 0..episodes {
        let mut rng = episode_rng(seed, e);
        world.reset(&mut rng);
        let mut positions = vec![world.agent_positions().to_vec()];
        let mut actions = Vec::with_capacity(world.episode_len());
        for _ in 0..world.episode_len() {
            world
                .observe_all(&mut joint)
                .map_err(|e| ExportError::Refused(format!("observing the world: {e}")))?;
            let mut act = vec![[0.0f32; 2]; n];
            for (i, robot) in robots.iter_mut().enumerate() {
                // What the trainer's actor saw: the f64 observation rounded to f32.
                let obs: Vec<f32> = joint[i * obs_dim..(i + 1) * obs_dim]
                    .iter()
                    .map(|&v| v as f32)
                    .collect();
                actor_deterministic(&ckpt.actors[i], clamp, &obs, 1, &mut act[i]);
                let mut eps = [0.0f32; 2];
                fill_normal(&mut noise, &mut eps);
                let mut sampled = [0.0f32; 2];
                let mut logp = [0.0f32];
                actor_sample(
                    &ckpt.actors[i],
                    clamp,
                    &obs,
                    1,
                    &eps,
                    &mut sampled,
                    &mut logp,
                );
                robot.records.push(ActionRecord {
                    obs,
                    det_action: act[i],
                    eps,
                    sampled_action: sampled,
                });
            }
            let forces: Vec<[f64; 2]> = act.iter().map(|a| [a[0] as f64, a[1] as f64]).collect();
            world
                .step(&forces, &mut rng)
                .map_err(|e| ExportError::Refused(format!("stepping the world: {e}")))?;
            actions.push(act);
            positions.push(world.agent_positions().to_vec());
        }
        closed.push(ClosedLoopEpisode {
            seed,
            episode: e,
            positions,
            actions,
        });
    }
    let file = TrajectoryFile {
        format_version: TRAJECTORY_FORMAT_VERSION_SPEC,
        scenario: family_scenario(&spec),
        spec: Some(spec),
        provenance: provenance.to_string(),
        robots,
        episodes: closed,
    };

    // Blobs, encoded in memory before anything is written.
    let scenario = blob_scenario(&spec);
    let fingerprint = spec.fingerprint();
    let mut encoded = Vec::new();
    for (i, actor) in ckpt.actors.iter().enumerate() {
        let (obs_dim, h1) = actor.shapes[0];
        let h2 = actor.shapes[1].1;
        let sizes = LayerSizes {
            obs: obs_dim as u16,
            h1: h1 as u16,
            h2: h2 as u16,
            act: 2,
        };
        let meta = BlobMeta {
            scenario,
            agent_index: i as u8,
            algorithm: match cfg.algo {
                Algo::Masac => Algorithm::Masac,
                Algo::Mambpo => Algorithm::Mambpo,
            },
            sizes,
            log_std_min: cfg.log_std_min,
            log_std_max: cfg.log_std_max,
            // The world's force per unit action (5.0 spread, 3.0 tag).
            action_scale: spec.robots.accel as f32,
            seed: cfg.seed,
            episodes_trained: ckpt.episode,
            run_id: run_id(ckpt),
            n_robots: n as u16,
            fingerprint,
        };
        // Golden pairs: spread over the recorded observations (or synthetic ones if none).
        let recs = &file.robots[i].records;
        let golden_obs: Vec<Vec<f32>> = if recs.is_empty() {
            (0..MAX_GOLDEN)
                .map(|k| {
                    (0..obs_dim)
                        .map(|d| ((k * 7 + d * 3) % 11) as f32 * 0.1 - 0.5)
                        .collect()
                })
                .collect()
        } else {
            (0..MAX_GOLDEN.min(recs.len()))
                .map(|k| {
                    recs[k * recs.len() / MAX_GOLDEN.min(recs.len())]
                        .obs
                        .clone()
                })
                .collect()
        };
        let golden_act: Vec<[f32; 2]> = golden_obs
            .iter()
            .map(|o| {
                let mut a = [0.0f32; 2];
                actor_deterministic(actor, clamp, o, 1, &mut a);
                a
            })
            .collect();
        let golden: Vec<GoldenRef<'_>> = golden_obs
            .iter()
            .zip(&golden_act)
            .map(|(o, a)| GoldenRef { obs: o, action: a })
            .collect();
        let bytes = blob::encode(&meta, &blob_weights(actor), &golden)
            .map_err(|source| ExportError::Blob { robot: i, source })?;
        encoded.push(bytes);
    }

    std::fs::create_dir_all(dir).map_err(|e| ExportError::Write {
        path: dir.to_path_buf(),
        message: e.to_string(),
    })?;
    let trajectories = dir.join("trajectories.json");
    file.write(&trajectories).map_err(|e| ExportError::Write {
        path: trajectories.clone(),
        message: e.to_string(),
    })?;
    let mut blobs = Vec::new();
    for (i, bytes) in encoded.iter().enumerate() {
        let path = dir.join(format!("robot_{i}.blob"));
        write_atomic(&path, bytes).map_err(|e| ExportError::Write {
            path: path.clone(),
            message: e.to_string(),
        })?;
        blobs.push(path);
    }
    // The manifest last: until it is replaced, a half-finished re-export into the same
    // directory is refused by the swarm check instead of running a mixed swarm.
    let metas = encoded
        .iter()
        .map(|bytes| blob::inspect(bytes))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|source| ExportError::Blob { robot: 0, source })?;
    let manifest = dir.join(MANIFEST_FILE);
    SwarmManifest::describe_world(&metas, &encoded, &spec)
        .write(&manifest)
        .map_err(|e| ExportError::Write {
            path: manifest.clone(),
            message: e.to_string(),
        })?;
    Ok(ExportSummary {
        blobs,
        trajectories,
        manifest,
        episodes: episodes as usize,
    })
}

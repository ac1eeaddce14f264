//! Checkpoint files, written atomically and checked on read.
//!
//! Two kinds, both `MAGIC | kind | version | payload length | FNV-1a-64 of payload | postcard`:
//! - a **policy checkpoint** `checkpoints/ep_NNNNNN.ckpt`: the online actors, critics and α of
//!   every agent after NNNNNN episodes (SPEC §4: checkpoint j = weights after 250·j episodes).
//!   `eval` and `export` read these; they are small (≈2 MB for spread).
//! - the **resume state** `resume.state`: the complete [`TrainState`] (replay buffer, every RNG,
//!   optimiser moments, counters) at the latest checkpoint or Ctrl-C, so `--resume` continues
//!   bit-identically. It is overwritten each time (≈50 MB at full buffer).
//!
//! Truncated, corrupted, foreign or wrong-kind files are rejected with a [`CheckpointError`]
//! naming the file and the problem.

use crate::config::TrainConfig;
use crate::nn::Net;
use crate::trainer::TrainState;
use serde::{de::DeserializeOwned, Deserialize, Serialize};
use std::path::{Path, PathBuf};

const MAGIC: &[u8; 8] = b"MAMBPOck";
const VERSION: u32 = 1;
const HEADER_LEN: usize = 8 + 1 + 4 + 8 + 8;

/// Which of the two file kinds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// Weights only.
    Policy = 1,
    /// Full resumable state.
    Resume = 2,
}

/// The weights after some number of episodes.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct PolicyCheckpoint {
    /// The run's configuration.
    pub config: TrainConfig,
    /// Episodes completed when it was taken.
    pub episode: u64,
    /// Online actor of each agent.
    pub actors: Vec<Net>,
    /// Online twin critics of each agent.
    pub critics: Vec<[Net; 2]>,
    /// log α of each agent.
    pub log_alpha: Vec<f32>,
}

/// Why a checkpoint could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// File system error.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// The content is not a checkpoint of the expected kind, or is damaged.
    #[error("{path}: {problem}")]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        problem: String,
    },
}

fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// Writes `bytes` to `path` atomically: a temporary file in the same directory, synced, then
/// renamed over the target, so a reader never sees a partial file (one definition for the
/// whole workspace).
pub use firmware_sim::atomic_file::write_atomic;

fn encode<T: Serialize>(kind: Kind, value: &T) -> Vec<u8> {
    let payload = postcard::to_allocvec(value).expect("in-memory serialisation cannot fail");
    let mut out = Vec::with_capacity(HEADER_LEN + payload.len());
    out.extend_from_slice(MAGIC);
    out.push(kind as u8);
    out.extend_from_slice(&VERSION.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&fnv1a64(&payload).to_le_bytes());
    out.extend_from_slice(&payload);
    out
}

fn decode<T: DeserializeOwned>(
    path: &Path,
    kind: Kind,
    bytes: &[u8],
) -> Result<T, CheckpointError> {
    let corrupt = |problem: String| CheckpointError::Corrupt {
        path: path.to_path_buf(),
        problem,
    };
    if bytes.len() < HEADER_LEN || &bytes[..8] != MAGIC {
        return Err(corrupt(
            "not a host-trainer checkpoint (bad magic or too short)".into(),
        ));
    }
    if bytes[8] != kind as u8 {
        return Err(corrupt(format!(
            "wrong checkpoint kind {} (expected {:?})",
            bytes[8], kind
        )));
    }
    let version = u32::from_le_bytes(bytes[9..13].try_into().unwrap());
    if version != VERSION {
        return Err(corrupt(format!(
            "format version {version}, this build reads {VERSION}"
        )));
    }
    let len = u64::from_le_bytes(bytes[13..21].try_into().unwrap()) as usize;
    let hash = u64::from_le_bytes(bytes[21..29].try_into().unwrap());
    let payload = &bytes[HEADER_LEN..];
    if payload.len() != len {
        return Err(corrupt(format!(
            "truncated or padded: payload is {} bytes, header says {len}",
            payload.len()
        )));
    }
    if fnv1a64(payload) != hash {
        return Err(corrupt("checksum mismatch (file damaged)".into()));
    }
    postcard::from_bytes(payload).map_err(|e| corrupt(format!("undecodable payload: {e}")))
}

fn read(path: &Path) -> Result<Vec<u8>, CheckpointError> {
    std::fs::read(path).map_err(|source| CheckpointError::Io {
        path: path.to_path_buf(),
        source,
    })
}

fn write(path: &Path, bytes: &[u8]) -> Result<(), CheckpointError> {
    write_atomic(path, bytes).map_err(|source| CheckpointError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Serialised resume state (also used in memory by the resume-equality test).
pub fn encode_state(state: &TrainState) -> Vec<u8> {
    encode(Kind::Resume, state)
}

/// Parses [`encode_state`] output; `path` only names the source in errors.
pub fn decode_state(path: &Path, bytes: &[u8]) -> Result<TrainState, CheckpointError> {
    decode(path, Kind::Resume, bytes)
}

/// Writes the resume state atomically.
pub fn save_state(path: &Path, state: &TrainState) -> Result<(), CheckpointError> {
    write(path, &encode_state(state))
}

/// Reads a resume state.
pub fn load_state(path: &Path) -> Result<TrainState, CheckpointError> {
    decode_state(path, &read(path)?)
}

/// Writes a policy checkpoint atomically.
pub fn save_policy(path: &Path, ckpt: &PolicyCheckpoint) -> Result<(), CheckpointError> {
    write(path, &encode(Kind::Policy, ckpt))
}

/// Reads a policy checkpoint and checks that its networks are finite and consistently shaped.
pub fn load_policy(path: &Path) -> Result<PolicyCheckpoint, CheckpointError> {
    let ckpt: PolicyCheckpoint = decode(path, Kind::Policy, &read(path)?)?;
    let corrupt = |problem: &str| CheckpointError::Corrupt {
        path: path.to_path_buf(),
        problem: problem.to_string(),
    };
    let world = crate::trainer::build_world(&ckpt.config)
        .map_err(|e| corrupt(&format!("its configuration's world: {e}")))?;
    let (n, obs_dim) = (world.n_robots(), world.obs_dim());
    if ckpt.actors.len() != n || ckpt.critics.len() != n || ckpt.log_alpha.len() != n {
        return Err(corrupt(&format!(
            "expected {n} agents (its world's robots), found {} actors, {} critic pairs and {} \
             temperatures",
            ckpt.actors.len(),
            ckpt.critics.len(),
            ckpt.log_alpha.len()
        )));
    }
    for a in &ckpt.actors {
        let expected: usize = a.shapes.iter().map(|&(i, o)| i * o + o).sum();
        if a.shapes.len() != 4 || a.params.len() != expected {
            return Err(corrupt(
                "actor parameter count does not match its layer shapes",
            ));
        }
        if a.shapes != Net::actor_shapes(obs_dim, a.shapes[0].1) {
            return Err(corrupt(&format!(
                "actor layer shapes {:?} do not fit {} (observation {obs_dim}, action 2)",
                a.shapes,
                ckpt.config.scenario.as_str()
            )));
        }
        if !a.is_finite() {
            return Err(corrupt("actor weights are not finite"));
        }
    }
    Ok(ckpt)
}

/// File name of the policy checkpoint after `episode` episodes.
pub fn policy_file_name(episode: u64) -> String {
    format!("ep_{episode:06}.ckpt")
}

/// Episodes of every policy checkpoint in `dir`, ascending.
pub fn list_policy_checkpoints(dir: &Path) -> Vec<u64> {
    let mut eps: Vec<u64> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            name.strip_prefix("ep_")?
                .strip_suffix(".ckpt")?
                .parse()
                .ok()
        })
        .collect();
    eps.sort_unstable();
    eps
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny_policy() -> PolicyCheckpoint {
        let net = |n: usize| Net {
            shapes: Net::actor_shapes(18, 1),
            params: (0..n).map(|i| i as f32 * 0.1).collect(),
        };
        PolicyCheckpoint {
            config: TrainConfig::default(),
            episode: 250,
            actors: vec![net(29), net(29), net(29)],
            critics: (0..3)
                .map(|_| {
                    let c = Net {
                        shapes: vec![(1, 1)],
                        params: vec![0.5, 0.25],
                    };
                    [c.clone(), c]
                })
                .collect(),
            log_alpha: vec![0.0, -0.1, 0.2],
        }
    }

    #[test]
    fn round_trip_and_rejections() {
        let dir = std::env::temp_dir().join(format!("ht-ckpt-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(policy_file_name(250));
        let ckpt = tiny_policy();
        save_policy(&path, &ckpt).unwrap();
        assert_eq!(load_policy(&path).unwrap(), ckpt);
        assert_eq!(list_policy_checkpoints(&dir), vec![250]);

        let bytes = std::fs::read(&path).unwrap();
        // Truncation.
        std::fs::write(&path, &bytes[..bytes.len() - 3]).unwrap();
        assert!(load_policy(&path)
            .unwrap_err()
            .to_string()
            .contains("truncated"));
        // A flipped payload byte.
        let mut bad = bytes.clone();
        let last = bad.len() - 1;
        bad[last] ^= 0x40;
        std::fs::write(&path, &bad).unwrap();
        assert!(load_policy(&path)
            .unwrap_err()
            .to_string()
            .contains("checksum"));
        // Wrong kind: a policy file is not a resume state.
        std::fs::write(&path, &bytes).unwrap();
        assert!(load_state(&path).unwrap_err().to_string().contains("kind"));
        // Not a checkpoint at all.
        std::fs::write(&path, b"hello").unwrap();
        assert!(load_policy(&path)
            .unwrap_err()
            .to_string()
            .contains("magic"));
        // A non-finite actor is refused.
        let mut nan = tiny_policy();
        nan.actors[1].params[3] = f32::NAN;
        save_policy(&path, &nan).unwrap();
        assert!(load_policy(&path)
            .unwrap_err()
            .to_string()
            .contains("not finite"));
        // Actors shaped for another scenario (16-dim tag observations in a spread run).
        let mut wrong = tiny_policy();
        wrong.actors[0] = Net {
            shapes: Net::actor_shapes(16, 1),
            params: vec![0.0; 27],
        };
        save_policy(&path, &wrong).unwrap();
        assert!(load_policy(&path)
            .unwrap_err()
            .to_string()
            .contains("do not fit"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

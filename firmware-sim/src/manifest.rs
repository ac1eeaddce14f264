//! The swarm manifest, and the check that a set of blobs forms one swarm.
//!
//! Co-trained policies only work together: each robot's actor was trained against the other
//! robots' actors of the same run and checkpoint. A robot flashed with a stale or foreign blob
//! still boots (its blob is valid), so the mistake would show only as a swarm that fails in the
//! field. `host-trainer export` therefore writes `swarm.json` beside the blobs: the run id,
//! checkpoint, scenario, algorithm and seed they share, and each robot's blob file, length and
//! CRC-32. Before a swarm boots, [`check_swarm`] compares every blob's header with the manifest
//! (or, where there is none, with robot 0's header) and every blob's CRC with the manifest's,
//! and lists every [`SwarmDifference`].
//!
//! The file format and how a flashing tool checks a fleet are in `policy-core/FORMAT.md`.

use std::fmt;
use std::path::{Path, PathBuf};

use policy_core::blob::{Algorithm, Scenario};
use policy_core::BlobMeta;
use serde::{Deserialize, Serialize};

use crate::world::swarm::ScenarioSpec;

/// File name of the manifest in an export directory.
pub const MANIFEST_FILE: &str = "swarm.json";
/// The manifest format written with a scenario spec ([`SwarmManifest::describe_world`]); this
/// build also reads [`MANIFEST_FORMAT_VERSION_V1`].
pub const MANIFEST_FORMAT_VERSION: u32 = 2;
/// The first manifest format: no scenario spec (the world is the preset of `scenario`).
pub const MANIFEST_FORMAT_VERSION_V1: u32 = 1;

/// What `swarm.json` records.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SwarmManifest {
    /// [`MANIFEST_FORMAT_VERSION`].
    pub format_version: u32,
    /// The run id every blob carries, as text ([`policy_core::blob::RunIdText`]).
    pub run_id: String,
    /// Episodes trained at the exported checkpoint (every blob's `episodes_trained`).
    pub checkpoint_episodes: u64,
    /// `simple_spread` or `simple_tag_coop`.
    pub scenario: String,
    /// `masac` or `mambpo`.
    pub algorithm: String,
    /// The run's training seed.
    pub seed: u64,
    /// One entry per robot, in agent order.
    pub robots: Vec<ManifestRobot>,
    /// Format 2: the world the robots were trained in (absent in format 1: the preset of
    /// `scenario`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub spec: Option<ScenarioSpec>,
    /// Format 2: `spec.fingerprint()` as 16 lowercase hex digits, the value every blob's header
    /// carries. Reading checks that the spec read back still hashes to it (JSON cannot write
    /// `inf`, so a spec that needs one does not survive a JSON round trip and is refused).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fingerprint: Option<String>,
}

/// One robot's blob in the manifest.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ManifestRobot {
    /// Agent index (0-based); the blob's `agent_index`.
    pub agent: usize,
    /// Blob file name, relative to the manifest (`robot_<agent>.blob`).
    pub file: String,
    /// Blob length in bytes.
    pub bytes: u64,
    /// The blob's CRC-32 (its last four bytes), as 8 lowercase hex digits.
    pub crc32: String,
}

/// Why a manifest could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum ManifestError {
    /// The file could not be read or written.
    #[error("{path}: {cause}")]
    Io {
        /// The manifest file.
        path: PathBuf,
        /// The I/O error.
        cause: std::io::Error,
    },
    /// The file is not a manifest of this format.
    #[error(
        "{path}: not a swarm manifest of format {MANIFEST_FORMAT_VERSION_V1} or \
         {MANIFEST_FORMAT_VERSION}: {problem}"
    )]
    Invalid {
        /// The manifest file.
        path: PathBuf,
        /// What is wrong.
        problem: String,
    },
}

/// The fields of a blob header that every robot of one swarm shares.
#[derive(Clone, Debug, PartialEq)]
struct SwarmIdentity {
    run_id: String,
    checkpoint_episodes: u64,
    scenario: &'static str,
    algorithm: &'static str,
    seed: u64,
    n_robots: usize,
    fingerprint: u64,
}

fn scenario_name(s: Scenario) -> &'static str {
    match s {
        Scenario::SimpleSpread => "simple_spread",
        Scenario::SimpleTagCoop => "simple_tag_coop",
        Scenario::Swarm => "swarm",
    }
}

/// The fingerprint a manifest without a spec implies: its named preset's.
fn preset_fingerprint(scenario: &str) -> Option<u64> {
    match scenario {
        "simple_spread" => Scenario::SimpleSpread.preset_fingerprint(),
        "simple_tag_coop" => Scenario::SimpleTagCoop.preset_fingerprint(),
        _ => None,
    }
}

fn algorithm_name(a: Algorithm) -> &'static str {
    match a {
        Algorithm::Masac => "masac",
        Algorithm::Mambpo => "mambpo",
    }
}

impl SwarmIdentity {
    fn of(meta: &BlobMeta) -> Self {
        SwarmIdentity {
            run_id: meta.run_id_text().to_string(),
            checkpoint_episodes: meta.episodes_trained,
            scenario: scenario_name(meta.scenario),
            algorithm: algorithm_name(meta.algorithm),
            seed: meta.seed,
            n_robots: usize::from(meta.n_robots),
            fingerprint: meta.fingerprint,
        }
    }

    /// `(field, value)` pairs in the order differences are reported.
    fn fields(&self) -> [(&'static str, String); 7] {
        [
            ("run id", self.run_id.clone()),
            ("checkpoint", self.checkpoint_episodes.to_string()),
            ("scenario", self.scenario.to_string()),
            ("algorithm", self.algorithm.to_string()),
            ("seed", self.seed.to_string()),
            ("team size", self.n_robots.to_string()),
            ("world fingerprint", format!("{:016x}", self.fingerprint)),
        ]
    }
}

/// The CRC-32 stored in a blob's last four bytes (0 for a blob too short to have one; such a
/// blob never gets this far, `policy-core` rejects it first).
pub fn stored_crc(blob: &[u8]) -> u32 {
    blob.len().checked_sub(4).map_or(0, |at| {
        u32::from_le_bytes(blob[at..].try_into().unwrap_or([0; 4]))
    })
}

impl SwarmManifest {
    /// The format-2 manifest of a swarm trained in `spec` and exported as `robot_<i>.blob`:
    /// [`SwarmManifest::describe`] plus the spec and its fingerprint. What `host-trainer
    /// export` writes.
    pub fn describe_world(metas: &[BlobMeta], blobs: &[Vec<u8>], spec: &ScenarioSpec) -> Self {
        SwarmManifest {
            format_version: MANIFEST_FORMAT_VERSION,
            spec: Some(*spec),
            fingerprint: Some(format!("{:016x}", spec.fingerprint())),
            ..SwarmManifest::describe(metas, blobs)
        }
    }

    /// The format-1 manifest (no spec: the world is the preset of the blobs' scenario) of a
    /// swarm exported as `robot_<i>.blob`: identity from robot 0's header (the exporter writes
    /// every robot from one checkpoint), one entry per blob.
    pub fn describe(metas: &[BlobMeta], blobs: &[Vec<u8>]) -> Self {
        let identity = SwarmIdentity::of(&metas[0]);
        SwarmManifest {
            format_version: MANIFEST_FORMAT_VERSION_V1,
            spec: None,
            fingerprint: None,
            run_id: identity.run_id,
            checkpoint_episodes: identity.checkpoint_episodes,
            scenario: identity.scenario.to_string(),
            algorithm: identity.algorithm.to_string(),
            seed: identity.seed,
            robots: blobs
                .iter()
                .enumerate()
                .map(|(agent, blob)| ManifestRobot {
                    agent,
                    file: format!("robot_{agent}.blob"),
                    bytes: blob.len() as u64,
                    crc32: format!("{:08x}", stored_crc(blob)),
                })
                .collect(),
        }
    }

    /// Reads `path`; `Ok(None)` when there is no such file.
    pub fn read_if_present(path: &Path) -> Result<Option<Self>, ManifestError> {
        let text = match std::fs::read_to_string(path) {
            Ok(text) => text,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(cause) => {
                return Err(ManifestError::Io {
                    path: path.to_owned(),
                    cause,
                })
            }
        };
        let invalid = |problem: String| ManifestError::Invalid {
            path: path.to_owned(),
            problem,
        };
        let manifest: SwarmManifest =
            serde_json::from_str(&text).map_err(|e| invalid(e.to_string()))?;
        match (
            manifest.format_version,
            &manifest.spec,
            &manifest.fingerprint,
        ) {
            (MANIFEST_FORMAT_VERSION_V1, None, None) => {}
            (MANIFEST_FORMAT_VERSION_V1, _, _) => {
                return Err(invalid(
                    "format 1 has no spec or fingerprint fields".to_string(),
                ))
            }
            (MANIFEST_FORMAT_VERSION, Some(spec), Some(fingerprint)) => {
                let computed = format!("{:016x}", spec.fingerprint());
                if !fingerprint.eq_ignore_ascii_case(&computed) {
                    return Err(invalid(format!(
                        "the spec read back hashes to {computed}, but the manifest says \
                         {fingerprint} (a changed spec, or a value JSON cannot hold such as \
                         an infinite max_speed that is not its family's default)"
                    )));
                }
            }
            (MANIFEST_FORMAT_VERSION, _, _) => {
                return Err(invalid(
                    "format 2 needs both spec and fingerprint".to_string(),
                ))
            }
            (other, _, _) => return Err(invalid(format!("format_version is {other}"))),
        }
        Ok(Some(manifest))
    }

    /// Writes the manifest to `path` atomically.
    pub fn write(&self, path: &Path) -> Result<(), ManifestError> {
        let text = serde_json::to_string_pretty(self).expect("a manifest always serialises") + "\n";
        crate::atomic_file::write_atomic(path, text.as_bytes()).map_err(|cause| ManifestError::Io {
            path: path.to_owned(),
            cause,
        })
    }

    fn identity(&self) -> [(&'static str, String); 7] {
        let fingerprint = self
            .spec
            .map(|s| s.fingerprint())
            .or_else(|| preset_fingerprint(&self.scenario));
        [
            ("run id", self.run_id.clone()),
            ("checkpoint", self.checkpoint_episodes.to_string()),
            ("scenario", self.scenario.clone()),
            ("algorithm", self.algorithm.clone()),
            ("seed", self.seed.to_string()),
            // The world's N (format 1: the presets' 3); whether the list has N entries is
            // the separate `Robots` difference.
            (
                "team size",
                self.spec
                    .map_or(usize::from(policy_core::blob::PRESET_N_ROBOTS), |s| {
                        s.robots.count
                    })
                    .to_string(),
            ),
            (
                "world fingerprint",
                fingerprint.map_or_else(|| "unknown".into(), |f| format!("{f:016x}")),
            ),
        ]
    }
}

/// What the header of a robot's blob is compared with.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Reference {
    /// The manifest beside the blobs.
    Manifest,
    /// Robot 0's blob (when there is no manifest).
    Robot0,
}

/// One way in which a set of blobs is not one swarm.
#[derive(Clone, Debug, PartialEq)]
pub enum SwarmDifference {
    /// A header field differs from the reference.
    Field {
        /// The robot whose blob differs.
        robot: usize,
        /// Which field ("run id", "checkpoint", "scenario", "algorithm", "seed", "team size",
        /// "world fingerprint").
        field: &'static str,
        /// The blob's value.
        found: String,
        /// The reference's value.
        expected: String,
        /// What was compared with.
        reference: Reference,
    },
    /// The blob is not the one the manifest lists (another export, or modified since).
    Crc {
        /// The robot.
        robot: usize,
        /// The blob's CRC-32.
        found: u32,
        /// The manifest's entry.
        manifest: String,
    },
    /// The manifest does not list exactly the swarm's robots, each once, under its file name.
    Robots {
        /// What the manifest lists, as `agent:file` entries.
        listed: Vec<String>,
        /// Robots of the swarm.
        expected: usize,
    },
}

impl fmt::Display for SwarmDifference {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SwarmDifference::Field {
                robot,
                field,
                found,
                expected,
                reference,
            } => {
                let whose = match reference {
                    Reference::Manifest => "the manifest's".to_string(),
                    Reference::Robot0 => "robot 0's".to_string(),
                };
                write!(
                    f,
                    "robot {robot}: {field} is {found}, {whose} is {expected}"
                )
            }
            SwarmDifference::Crc {
                robot,
                found,
                manifest,
            } => write!(
                f,
                "robot {robot}: blob CRC-32 is {found:08x}, the manifest lists {manifest} (not \
                 the exported blob)"
            ),
            SwarmDifference::Robots { listed, expected } => write!(
                f,
                "the manifest lists robots [{}], the swarm has robots 0..{expected} as \
                 robot_<i>.blob",
                listed.join(", ")
            ),
        }
    }
}

/// Every way in which `blobs` (robot i's blob at index i, each already validated into
/// `metas[i]`) do not form one swarm, compared with `manifest` when there is one; empty when
/// they do.
pub fn check_swarm(
    metas: &[BlobMeta],
    blobs: &[Vec<u8>],
    manifest: Option<&SwarmManifest>,
) -> Vec<SwarmDifference> {
    let mut differences = Vec::new();
    let (reference, expected) = match manifest {
        Some(m) => (Reference::Manifest, m.identity()),
        None => (Reference::Robot0, SwarmIdentity::of(&metas[0]).fields()),
    };
    for (robot, meta) in metas.iter().enumerate() {
        let found = SwarmIdentity::of(meta).fields();
        for ((field, found), (_, expected)) in found.into_iter().zip(expected.iter()) {
            if &found != expected {
                differences.push(SwarmDifference::Field {
                    robot,
                    field,
                    found,
                    expected: expected.clone(),
                    reference,
                });
            }
        }
    }
    if let Some(m) = manifest {
        let lists_each_robot = m.robots.len() == blobs.len()
            && m.robots
                .iter()
                .enumerate()
                .all(|(i, r)| r.agent == i && r.file == format!("robot_{i}.blob"));
        if !lists_each_robot {
            differences.push(SwarmDifference::Robots {
                listed: m
                    .robots
                    .iter()
                    .map(|r| format!("{}:{}", r.agent, r.file))
                    .collect(),
                expected: blobs.len(),
            });
        }
        for (robot, blob) in blobs.iter().enumerate() {
            let listed = m.robots.iter().find(|r| r.agent == robot);
            let crc = stored_crc(blob);
            if let Some(entry) = listed {
                if !entry.crc32.eq_ignore_ascii_case(&format!("{crc:08x}")) {
                    differences.push(SwarmDifference::Crc {
                        robot,
                        found: crc,
                        manifest: entry.crc32.clone(),
                    });
                }
            }
        }
    }
    differences
}

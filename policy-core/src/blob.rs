//! The policy blob: a versioned, CRC-checked, fixed-width binary file holding one robot's actor
//! (see `policy-core/FORMAT.md` for the byte-by-byte layout).
//!
//! Layers of this module, top to bottom:
//! * metadata types ([`BlobMeta`], [`Scenario`], [`Algorithm`], [`LayerSizes`], golden pairs);
//! * the fixed header (88 bytes in version 2, which adds the team size and the scenario
//!   fingerprint; 76 in version 1, still read), serde structs whose fields are all fixed-width
//!   under postcard (`u8`, byte arrays, `f32`), so the header is postcard-encoded yet has
//!   constant offsets; magic and version are read first, and they pick the header's length;
//! * [`inspect`]: full validation without knowing the actor type (tools, firmware dispatch);
//! * [`decode_into`] (fills an owned [`Actor`] in place) and [`view`] / [`view_aligned`]
//!   (zero-copy [`ActorView`] over the bytes, for blobs kept in flash);
//! * [`self_test`]: the boot check against the trainer's golden pairs;
//! * the encoder ([`encode_into`], and [`encode`] with the `alloc` feature).
//!
//! Decoding never panics and never reads out of bounds: every length is computed with checked
//! arithmetic from the header and compared with the slice before anything is sliced.

use crate::actor::{Actor, Heads, Policy};
use crate::crc::crc32;
use crate::error::{BlobError, SelfTestError};
use serde::{Deserialize, Serialize};

/// The first eight bytes of every blob.
pub const MAGIC: [u8; 8] = *b"MAMBPOpb";
/// The format version this code writes (it also reads [`FORMAT_VERSION_V1`]).
pub const FORMAT_VERSION: u16 = 2;
/// The first format version, still read: no team size or scenario fingerprint in the header
/// (both are implied: 3 robots, the preset's fingerprint).
pub const FORMAT_VERSION_V1: u16 = 1;
/// Length of the version-2 header in bytes (a multiple of 4, so that the weights of a 4-aligned
/// blob are 4-aligned too).
pub const HEADER_LEN: usize = 88;
/// Length of the version-1 header in bytes.
pub const HEADER_LEN_V1: usize = 76;
/// Fingerprint ([`Scenario::preset_fingerprint`]) of firmware-sim's
/// `ScenarioSpec::simple_spread()`, the world every version-1 spread blob was trained in.
/// firmware-sim's tests check that its `ScenarioSpec::fingerprint` gives this value.
pub const SIMPLE_SPREAD_FINGERPRINT: u64 = 0x892f_93cd_cf10_acff;
/// Fingerprint of firmware-sim's `ScenarioSpec::simple_tag_coop()` (random-force prey), the
/// world every version-1 tag blob is run in.
pub const SIMPLE_TAG_COOP_FINGERPRINT: u64 = 0xacb8_53f3_585e_5caa;
/// Team size of both paper scenarios (and of every version-1 blob).
pub const PRESET_N_ROBOTS: u16 = 3;
/// Length of the CRC-32 trailer in bytes.
pub const CRC_LEN: usize = 4;
/// Most golden pairs a blob may carry (bounded so decoding needs no heap).
pub const MAX_GOLDEN: usize = 8;
/// Absolute tolerance on each action component for the boot self-test. The trainer's burn
/// forward pass and this one sum in different orders; f32 rounding differences on 128-term sums
/// are ~1e-6 on the pre-tanh mean and tanh only shrinks them.
pub const SELF_TEST_TOLERANCE: f32 = 1e-5;

/// Which task the policy was trained on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scenario {
    /// simple_spread (id 0): observation 18, action scale 5.0, 3 robots.
    SimpleSpread,
    /// simple_tag_coop (id 1): observation 16, action scale 3.0, 3 robots.
    SimpleTagCoop,
    /// A configured swarm (id 2, version 2 only): any team size, the observation length is the
    /// blob's `obs` layer size and the action scale the header's; which world it is, is said by
    /// the header's scenario fingerprint alone.
    Swarm,
}

impl Scenario {
    /// The id stored in the blob.
    pub const fn id(self) -> u8 {
        match self {
            Self::SimpleSpread => 0,
            Self::SimpleTagCoop => 1,
            Self::Swarm => 2,
        }
    }
    /// Parses a stored id (any version; [`Scenario::Swarm`] is refused in a version-1 header
    /// by the header check).
    pub const fn from_id(id: u8) -> Result<Self, BlobError> {
        match id {
            0 => Ok(Self::SimpleSpread),
            1 => Ok(Self::SimpleTagCoop),
            2 => Ok(Self::Swarm),
            other => Err(BlobError::UnknownScenario(other)),
        }
    }
    /// Per-agent observation size of a paper scenario (SPEC §11); `None` for a configured
    /// swarm, whose observation length is the blob's `obs` layer size.
    pub const fn fixed_obs_dim(self) -> Option<usize> {
        match self {
            Self::SimpleSpread => Some(18),
            Self::SimpleTagCoop => Some(16),
            Self::Swarm => None,
        }
    }
    /// Per-agent observation size (SPEC §11): 18 spread, 16 tag; 0 for [`Scenario::Swarm`]
    /// (its length is the blob's `obs` layer size, see [`Scenario::fixed_obs_dim`]).
    pub const fn obs_dim(self) -> usize {
        match self.fixed_obs_dim() {
            Some(n) => n,
            None => 0,
        }
    }
    /// The env force sensitivity of a paper scenario: force = scale · action (SPEC §11); for a
    /// configured swarm the header's `action_scale` is the only source, and this returns 0.
    pub const fn action_scale(self) -> f32 {
        match self {
            Self::SimpleSpread => 5.0,
            Self::SimpleTagCoop => 3.0,
            Self::Swarm => 0.0,
        }
    }
    /// The scenario fingerprint a version-1 blob of this scenario implies (the preset world);
    /// `None` for [`Scenario::Swarm`], which exists only in version 2.
    pub const fn preset_fingerprint(self) -> Option<u64> {
        match self {
            Self::SimpleSpread => Some(SIMPLE_SPREAD_FINGERPRINT),
            Self::SimpleTagCoop => Some(SIMPLE_TAG_COOP_FINGERPRINT),
            Self::Swarm => None,
        }
    }
}

/// Which training algorithm produced the weights.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Algorithm {
    /// Model-free MASAC (id 0).
    Masac,
    /// Model-based MAMBPO (id 1).
    Mambpo,
}

impl Algorithm {
    /// The id stored in the blob.
    pub const fn id(self) -> u8 {
        match self {
            Self::Masac => 0,
            Self::Mambpo => 1,
        }
    }
    /// Parses a stored id.
    pub const fn from_id(id: u8) -> Result<Self, BlobError> {
        match id {
            0 => Ok(Self::Masac),
            1 => Ok(Self::Mambpo),
            other => Err(BlobError::UnknownAlgorithm(other)),
        }
    }
}

/// Layer sizes `obs → h1 → h2 → (act, act)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LayerSizes {
    /// Observation (input) size.
    pub obs: u16,
    /// First hidden layer width.
    pub h1: u16,
    /// Second hidden layer width.
    pub h2: u16,
    /// Action size (each head's width).
    pub act: u16,
}

impl LayerSizes {
    /// Number of f32 parameters these sizes imply, computed in u64 so it cannot overflow; on a
    /// target where it does not fit in `usize` the result saturates to `usize::MAX` (no blob can
    /// be that large, so encoding then fails with a typed error).
    pub fn param_count(self) -> usize {
        usize::try_from(self.param_count_u64()).unwrap_or(usize::MAX)
    }

    fn param_count_u64(self) -> u64 {
        let (obs, h1, h2, act) = (
            self.obs as u64,
            self.h1 as u64,
            self.h2 as u64,
            self.act as u64,
        );
        h1 * obs + h1 + h2 * h1 + h2 + 2 * (act * h2 + act)
    }
}

/// Everything a blob records besides weights and golden pairs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BlobMeta {
    /// Task.
    pub scenario: Scenario,
    /// Which robot (learning agent) of the team this actor belongs to.
    pub agent_index: u8,
    /// Training algorithm.
    pub algorithm: Algorithm,
    /// Network sizes.
    pub sizes: LayerSizes,
    /// Lower log-std clamp (SPEC: −20).
    pub log_std_min: f32,
    /// Upper log-std clamp (SPEC: 2).
    pub log_std_max: f32,
    /// Force per unit action (5.0 spread, 3.0 tag); the actor itself outputs a ∈ (−1, 1).
    pub action_scale: f32,
    /// Training seed.
    pub seed: u64,
    /// Episodes trained when the weights were exported.
    pub episodes_trained: u64,
    /// Opaque run identifier (e.g. 16 bytes of a hash or ASCII, zero-padded).
    pub run_id: [u8; 16],
    /// N, the size of the team the actor was trained in (3 for both paper scenarios and for
    /// every version-1 blob). `agent_index` < N.
    pub n_robots: u16,
    /// The 64-bit fingerprint of the world (scenario spec) the actor was trained in
    /// (firmware-sim's `ScenarioSpec::fingerprint`); a version-1 blob implies its preset's
    /// ([`Scenario::preset_fingerprint`]).
    pub fingerprint: u64,
}

impl BlobMeta {
    /// The run id as text, the form the swarm manifest and the MCU's boot line show.
    pub fn run_id_text(&self) -> RunIdText<'_> {
        RunIdText(&self.run_id)
    }
}

/// A run id as text: its bytes up to the zero padding when they are printable ASCII (the
/// trainer writes 16 hex digits), otherwise `0x` and the 32 hex digits of all 16 bytes, so
/// that two different ids never print the same.
#[derive(Clone, Copy, Debug)]
pub struct RunIdText<'a>(pub &'a [u8; 16]);

impl core::fmt::Display for RunIdText<'_> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let id = self.0;
        let end = id.iter().position(|&b| b == 0).unwrap_or(id.len());
        let printable = end > 0
            && id[..end].iter().all(|b| (0x21..=0x7e).contains(b))
            && id[end..].iter().all(|&b| b == 0)
            && !id.starts_with(b"0x");
        if printable {
            for &b in &id[..end] {
                write!(f, "{}", b as char)?;
            }
            Ok(())
        } else {
            write!(f, "0x")?;
            id.iter().try_for_each(|b| write!(f, "{b:02x}"))
        }
    }
}

/// One self-test pair: an observation and the trainer's deterministic action tanh(μ) for it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GoldenPair<const OBS: usize, const ACT: usize> {
    /// Observation fed to the actor.
    pub obs: [f32; OBS],
    /// Deterministic action the trainer computed.
    pub action: [f32; ACT],
}

/// A golden pair by reference, for the encoder (sizes known only at run time).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GoldenRef<'a> {
    /// Observation, length `sizes.obs`.
    pub obs: &'a [f32],
    /// Deterministic action, length `sizes.act`.
    pub action: &'a [f32],
}

/// What decoding returns besides the weights: metadata and the golden pairs.
#[derive(Clone, Debug, PartialEq)]
pub struct BlobInfo<const OBS: usize, const ACT: usize> {
    /// Metadata.
    pub meta: BlobMeta,
    /// Golden pairs, in blob order.
    pub golden: heapless::Vec<GoldenPair<OBS, ACT>, MAX_GOLDEN>,
}

/// The version-2 header exactly as stored. Postcard writes `u8` as one byte, byte arrays without
/// a length prefix and `f32` as 4 little-endian bytes, so this struct is always [`HEADER_LEN`]
/// bytes; wider integers are kept as little-endian byte arrays to avoid postcard's varints.
#[derive(Serialize, Deserialize)]
struct RawHeader {
    common: RawCommon,
    n_robots: [u8; 2],
    reserved2: [u8; 2],
    fingerprint: [u8; 8],
    counts: RawCounts,
}

/// The version-1 header ([`HEADER_LEN_V1`] bytes): the same fields without the team size and
/// the scenario fingerprint.
#[derive(Serialize, Deserialize)]
struct RawHeaderV1 {
    common: RawCommon,
    counts: RawCounts,
}

/// Bytes 0..68, the same in both versions.
#[derive(Serialize, Deserialize)]
struct RawCommon {
    magic: [u8; 8],
    version: [u8; 2],
    scenario: u8,
    agent_index: u8,
    algorithm: u8,
    activation: u8,
    head: u8,
    reserved: u8,
    obs: [u8; 2],
    h1: [u8; 2],
    h2: [u8; 2],
    act: [u8; 2],
    log_std_min: f32,
    log_std_max: f32,
    action_scale: f32,
    seed: [u8; 8],
    episodes_trained: [u8; 8],
    run_id: [u8; 16],
}

/// The last 8 bytes of either header: how long the two variable sections are.
#[derive(Serialize, Deserialize)]
struct RawCounts {
    weight_count: [u8; 4],
    golden_count: [u8; 4],
}

/// A header of either version with its integers decoded; what the checks below work on.
struct Header {
    /// The header's length, which its version decides.
    len: usize,
    scenario: u8,
    agent_index: u8,
    algorithm: u8,
    activation: u8,
    head: u8,
    reserved: u8,
    sizes: LayerSizes,
    log_std_min: f32,
    log_std_max: f32,
    action_scale: f32,
    seed: u64,
    episodes_trained: u64,
    run_id: [u8; 16],
    /// `None` in version 1 (implied: 3 robots, the preset's fingerprint, no reserved bytes).
    team: Option<(u16, u16, u64)>,
    weight_count: u32,
    golden_count: u32,
}

/// Activation id 0: ReLU after both hidden layers.
const ACTIVATION_RELU: u8 = 0;
/// Head id 0: tanh-Gaussian (mean, clamped log-std, action = tanh).
const HEAD_TANH_GAUSSIAN: u8 = 0;

impl RawHeader {
    fn from_meta(meta: &BlobMeta, weight_count: u32, golden_count: u32) -> Self {
        Self {
            common: RawCommon {
                magic: MAGIC,
                version: FORMAT_VERSION.to_le_bytes(),
                scenario: meta.scenario.id(),
                agent_index: meta.agent_index,
                algorithm: meta.algorithm.id(),
                activation: ACTIVATION_RELU,
                head: HEAD_TANH_GAUSSIAN,
                reserved: 0,
                obs: meta.sizes.obs.to_le_bytes(),
                h1: meta.sizes.h1.to_le_bytes(),
                h2: meta.sizes.h2.to_le_bytes(),
                act: meta.sizes.act.to_le_bytes(),
                log_std_min: meta.log_std_min,
                log_std_max: meta.log_std_max,
                action_scale: meta.action_scale,
                seed: meta.seed.to_le_bytes(),
                episodes_trained: meta.episodes_trained.to_le_bytes(),
                run_id: meta.run_id,
            },
            n_robots: meta.n_robots.to_le_bytes(),
            reserved2: [0; 2],
            fingerprint: meta.fingerprint.to_le_bytes(),
            counts: RawCounts {
                weight_count: weight_count.to_le_bytes(),
                golden_count: golden_count.to_le_bytes(),
            },
        }
    }
}

impl Header {
    fn new(c: RawCommon, team: Option<(u16, u16, u64)>, counts: RawCounts, len: usize) -> Self {
        Header {
            len,
            scenario: c.scenario,
            agent_index: c.agent_index,
            algorithm: c.algorithm,
            activation: c.activation,
            head: c.head,
            reserved: c.reserved,
            sizes: LayerSizes {
                obs: u16::from_le_bytes(c.obs),
                h1: u16::from_le_bytes(c.h1),
                h2: u16::from_le_bytes(c.h2),
                act: u16::from_le_bytes(c.act),
            },
            log_std_min: c.log_std_min,
            log_std_max: c.log_std_max,
            action_scale: c.action_scale,
            seed: u64::from_le_bytes(c.seed),
            episodes_trained: u64::from_le_bytes(c.episodes_trained),
            run_id: c.run_id,
            team,
            weight_count: u32::from_le_bytes(counts.weight_count),
            golden_count: u32::from_le_bytes(counts.golden_count),
        }
    }

    /// Reads the fixed header of either version: magic, then version, then the header of that
    /// version's length (checked-view style: every length is compared before it is sliced).
    fn read(bytes: &[u8]) -> Result<Self, BlobError> {
        // Magic and version sit at the same offsets in every version.
        const PREFIX: usize = 10;
        let prefix = bytes.get(..PREFIX).ok_or(BlobError::Truncated {
            needed: HEADER_LEN_V1,
            available: bytes.len(),
        })?;
        if prefix[..8] != MAGIC {
            let mut found = [0u8; 8];
            found.copy_from_slice(&prefix[..8]);
            return Err(BlobError::BadMagic { found });
        }
        let version = u16::from_le_bytes([prefix[8], prefix[9]]);
        let len = match version {
            FORMAT_VERSION_V1 => HEADER_LEN_V1,
            FORMAT_VERSION => HEADER_LEN,
            found => {
                return Err(BlobError::UnsupportedVersion {
                    found,
                    supported: FORMAT_VERSION,
                })
            }
        };
        let header_bytes = bytes.get(..len).ok_or(BlobError::Truncated {
            needed: len,
            available: bytes.len(),
        })?;
        // Every field is fixed-width, so postcard cannot fail on `len` bytes; map it anyway.
        let truncated = |_| BlobError::Truncated {
            needed: len,
            available: bytes.len(),
        };
        Ok(if version == FORMAT_VERSION_V1 {
            let raw: RawHeaderV1 = postcard::from_bytes(header_bytes).map_err(truncated)?;
            Header::new(raw.common, None, raw.counts, len)
        } else {
            let raw: RawHeader = postcard::from_bytes(header_bytes).map_err(truncated)?;
            let team = (
                u16::from_le_bytes(raw.n_robots),
                u16::from_le_bytes(raw.reserved2),
                u64::from_le_bytes(raw.fingerprint),
            );
            Header::new(raw.common, Some(team), raw.counts, len)
        })
    }

    /// Checks every field that has a meaning of its own and returns the metadata.
    fn meta(&self) -> Result<BlobMeta, BlobError> {
        let scenario = Scenario::from_id(self.scenario)?;
        // A configured swarm needs the version-2 team fields to say which world it is.
        let preset_fingerprint = scenario.preset_fingerprint();
        if self.team.is_none() && preset_fingerprint.is_none() {
            return Err(BlobError::UnknownScenario(self.scenario));
        }
        let algorithm = Algorithm::from_id(self.algorithm)?;
        if self.activation != ACTIVATION_RELU {
            return Err(BlobError::UnknownActivation(self.activation));
        }
        if self.head != HEAD_TANH_GAUSSIAN {
            return Err(BlobError::UnknownHead(self.head));
        }
        if self.reserved != 0 {
            return Err(BlobError::ReservedNotZero);
        }
        let (n_robots, fingerprint) = match self.team {
            Some((_, reserved2, _)) if reserved2 != 0 => return Err(BlobError::ReservedNotZero),
            Some((n_robots, _, fingerprint)) => (n_robots, fingerprint),
            // Version 1 knew only the paper's two scenarios, both with three robots.
            None => (PRESET_N_ROBOTS, preset_fingerprint.unwrap_or(0)),
        };
        if n_robots == 0 {
            return Err(BlobError::ZeroRobots);
        }
        if u16::from(self.agent_index) >= n_robots {
            return Err(BlobError::AgentOutsideTeam {
                agent_index: self.agent_index,
                n_robots,
            });
        }
        if preset_fingerprint.is_some() && n_robots != PRESET_N_ROBOTS {
            return Err(BlobError::PresetTeamSize {
                scenario: self.scenario,
                n_robots,
            });
        }
        let sizes = self.sizes;
        if sizes.obs == 0 || sizes.h1 == 0 || sizes.h2 == 0 || sizes.act == 0 {
            return Err(BlobError::ZeroLayerSize);
        }
        if let Some(obs_dim) = scenario.fixed_obs_dim() {
            if sizes.obs as usize != obs_dim {
                return Err(BlobError::ScenarioObsMismatch {
                    scenario: self.scenario,
                    obs: sizes.obs,
                });
            }
        }
        let bounds_ok = self.log_std_min.is_finite()
            && self.log_std_max.is_finite()
            && self.log_std_min < self.log_std_max;
        let scale_ok = self.action_scale.is_finite() && self.action_scale > 0.0;
        if !(bounds_ok && scale_ok) {
            return Err(BlobError::BadHeadConstants);
        }
        let declared = self.weight_count;
        let implied = sizes.param_count_u64();
        if implied != declared as u64 {
            return Err(BlobError::WeightCountMismatch {
                declared,
                implied: usize::try_from(implied).unwrap_or(usize::MAX),
            });
        }
        Ok(BlobMeta {
            scenario,
            agent_index: self.agent_index,
            algorithm,
            sizes,
            log_std_min: self.log_std_min,
            log_std_max: self.log_std_max,
            action_scale: self.action_scale,
            seed: self.seed,
            episodes_trained: self.episodes_trained,
            run_id: self.run_id,
            n_robots,
            fingerprint,
        })
    }
}

/// Byte lengths of the variable sections, computed in u32 so that the limit (a blob is at most
/// 4 GiB − 1) and overflow behave the same on 32- and 64-bit targets.
struct SectionLengths {
    weights: usize,
    golden: usize,
    total: usize,
}

fn section_lengths(
    header_len: usize,
    weight_count: u32,
    golden_count: u32,
    obs: u16,
    act: u16,
) -> Result<SectionLengths, BlobError> {
    let weights = weight_count
        .checked_mul(4)
        .ok_or(BlobError::LengthOverflow)?;
    let pair_floats = obs as u32 + act as u32;
    let golden = golden_count
        .checked_mul(pair_floats)
        .and_then(|n| n.checked_mul(4))
        .ok_or(BlobError::LengthOverflow)?;
    // Both header lengths are small constants, so this conversion cannot fail.
    let fixed = u32::try_from(header_len + CRC_LEN).map_err(|_| BlobError::LengthOverflow)?;
    let total = fixed
        .checked_add(weights)
        .and_then(|n| n.checked_add(golden))
        .ok_or(BlobError::LengthOverflow)?;
    let to_usize = |n: u32| usize::try_from(n).map_err(|_| BlobError::LengthOverflow);
    Ok(SectionLengths {
        weights: to_usize(weights)?,
        golden: to_usize(golden)?,
        total: to_usize(total)?,
    })
}

/// A fully validated blob: metadata plus the raw weight and golden sections.
pub(crate) struct Parsed<'a> {
    pub(crate) meta: BlobMeta,
    /// Length of the header (76 in version 1, 88 in version 2): where the weights start.
    pub(crate) header_len: usize,
    pub(crate) weights: &'a [u8],
    pub(crate) golden: &'a [u8],
}

#[inline]
pub(crate) fn read_f32(chunk: &[u8]) -> f32 {
    let mut b = [0u8; 4];
    b.copy_from_slice(chunk);
    f32::from_le_bytes(b)
}

fn le_f32s(bytes: &[u8]) -> impl Iterator<Item = f32> + '_ {
    bytes.chunks_exact(4).map(read_f32)
}

/// Structure, CRC, field and finiteness checks, in that order.
pub(crate) fn parse(bytes: &[u8]) -> Result<Parsed<'_>, BlobError> {
    let header = Header::read(bytes)?;
    let golden_count = header.golden_count;
    if golden_count as usize > MAX_GOLDEN {
        return Err(BlobError::TooManyGoldenPairs {
            count: golden_count,
            max: MAX_GOLDEN,
        });
    }
    let sizes = header.sizes;
    let lengths = section_lengths(
        header.len,
        header.weight_count,
        golden_count,
        sizes.obs,
        sizes.act,
    )?;
    if bytes.len() < lengths.total {
        return Err(BlobError::Truncated {
            needed: lengths.total,
            available: bytes.len(),
        });
    }
    if bytes.len() > lengths.total {
        return Err(BlobError::TrailingBytes {
            expected: lengths.total,
            available: bytes.len(),
        });
    }
    let (covered, crc_bytes) = bytes.split_at(lengths.total - CRC_LEN);
    let mut stored = [0u8; 4];
    stored.copy_from_slice(crc_bytes);
    let stored = u32::from_le_bytes(stored);
    let computed = crc32(covered);
    if stored != computed {
        return Err(BlobError::CrcMismatch { stored, computed });
    }
    let meta = header.meta()?;
    let (weights, golden) = covered[header.len..].split_at(lengths.weights);
    debug_assert_eq!(golden.len(), lengths.golden);
    if let Some(index) = le_f32s(weights).position(|w| !w.is_finite()) {
        return Err(BlobError::NonFiniteWeight { index });
    }
    let pair_bytes = 4 * (sizes.obs as usize + sizes.act as usize);
    for (pair, chunk) in golden.chunks_exact(pair_bytes.max(1)).enumerate() {
        if le_f32s(chunk).any(|v| !v.is_finite()) {
            return Err(BlobError::NonFiniteGolden { pair });
        }
    }
    Ok(Parsed {
        meta,
        header_len: header.len,
        weights,
        golden,
    })
}

/// Validates a blob completely (structure, CRC, fields, finite values) without knowing the actor
/// type, and returns its metadata: use it to pick the `Actor` type before decoding.
pub fn inspect(bytes: &[u8]) -> Result<BlobMeta, BlobError> {
    parse(bytes).map(|p| p.meta)
}

fn check_sizes<const OBS: usize, const H1: usize, const H2: usize, const ACT: usize>(
    sizes: LayerSizes,
) -> Result<(), BlobError> {
    for (field, expected, found) in [
        ("obs", OBS, sizes.obs),
        ("h1", H1, sizes.h1),
        ("h2", H2, sizes.h2),
        ("act", ACT, sizes.act),
    ] {
        if expected != found as usize {
            return Err(BlobError::SizeMismatch {
                field,
                expected,
                found: found as usize,
            });
        }
    }
    Ok(())
}

fn golden_pairs<const OBS: usize, const ACT: usize>(
    golden: &[u8],
) -> heapless::Vec<GoldenPair<OBS, ACT>, MAX_GOLDEN> {
    let mut out = heapless::Vec::new();
    for chunk in golden.chunks_exact(4 * (OBS + ACT)) {
        let mut values = le_f32s(chunk);
        let mut next = || values.next().unwrap_or(f32::NAN);
        let obs = core::array::from_fn(|_| next());
        let action = core::array::from_fn(|_| next());
        // parse() bounded the count by MAX_GOLDEN, so this push cannot fail.
        let _ = out.push(GoldenPair { obs, action });
    }
    out
}

fn parse_typed<const OBS: usize, const H1: usize, const H2: usize, const ACT: usize>(
    bytes: &[u8],
) -> Result<(Parsed<'_>, BlobInfo<OBS, ACT>), BlobError> {
    let parsed = parse(bytes)?;
    check_sizes::<OBS, H1, H2, ACT>(parsed.meta.sizes)?;
    let info = BlobInfo {
        meta: parsed.meta,
        golden: golden_pairs(parsed.golden),
    };
    Ok((parsed, info))
}

/// Validates `bytes` and fills `weights` in place (no 77 KB temporary), setting its log-std
/// bounds from the blob. On error `weights` is left untouched.
pub fn decode_into<const OBS: usize, const H1: usize, const H2: usize, const ACT: usize>(
    bytes: &[u8],
    weights: &mut Actor<OBS, H1, H2, ACT>,
) -> Result<BlobInfo<OBS, ACT>, BlobError> {
    let (parsed, info) = parse_typed::<OBS, H1, H2, ACT>(bytes)?;
    let mut values = le_f32s(parsed.weights);
    // parse_typed checked the count against the type, so `next` never runs dry.
    weights.fill_in_blob_order(|| values.next().unwrap_or(f32::NAN));
    weights.set_log_std_bounds(info.meta.log_std_min, info.meta.log_std_max);
    Ok(info)
}

/// Validates `bytes` and returns an actor that reads its weights in place from them.
///
/// The bytes may start at any address. Where the blob can be placed 4-byte aligned (firmware:
/// [`Aligned`] around an `include_bytes!`), [`view_aligned`] gives the same actions bit for bit
/// with about 10 % fewer instructions on a Cortex-M4, whose FPU cannot load from an address the
/// compiler does not know to be aligned (each weight then passes through an integer register).
pub fn view<const OBS: usize, const H1: usize, const H2: usize, const ACT: usize>(
    bytes: &[u8],
) -> Result<(ActorView<'_, OBS, H1, H2, ACT>, BlobInfo<OBS, ACT>), BlobError> {
    let (parsed, info) = parse_typed::<OBS, H1, H2, ACT>(bytes)?;
    let actor = ActorView::new(Store::Bytes(bytes), parsed.header_len, &info.meta);
    Ok((actor, info))
}

/// A value placed at a 4-byte aligned address; as `Aligned<[u8]>` it holds a blob for
/// [`view_aligned`]. Firmware embeds one without copying or `unsafe`:
///
/// ```
/// use policy_core::blob::Aligned;
/// static BLOB: &Aligned<[u8]> = &Aligned(*b"MAMBPOpb..."); // or *include_bytes!("robot_0.blob")
/// assert_eq!(BLOB.0.as_ptr() as usize % 4, 0);
/// ```
#[repr(C, align(4))]
#[derive(Debug, PartialEq, Eq)]
pub struct Aligned<B: ?Sized>(pub B);

/// [`view`] for a blob at a 4-byte aligned address: the same validation and bit-identical
/// actions, but the compiler knows every weight to be an aligned word, so a Cortex-M4F loads it
/// from flash straight into an FPU register.
pub fn view_aligned<const OBS: usize, const H1: usize, const H2: usize, const ACT: usize>(
    blob: &Aligned<[u8]>,
) -> Result<(ActorView<'_, OBS, H1, H2, ACT>, BlobInfo<OBS, ACT>), BlobError> {
    let (parsed, info) = parse_typed::<OBS, H1, H2, ACT>(&blob.0)?;
    let actor = ActorView::new(Store::Aligned(blob), parsed.header_len, &info.meta);
    Ok((actor, info))
}

/// The validated blob an [`ActorView`] reads, with what is known about its address.
#[derive(Clone, Copy)]
enum Store<'a> {
    Bytes(&'a [u8]),
    Aligned(&'a Aligned<[u8]>),
}

/// Blob bytes addressed in 4-byte words from the start of the blob. The two implementations
/// return the same bytes; through [`Aligned`] the compiler also knows that they are 4-aligned.
trait Words {
    /// The `len` words from word `start` on; `None` if out of range, which a validated blob of
    /// the view's sizes never is. (Not an empty slice: its dangling address would hide the
    /// alignment from the compiler.)
    fn words(&self, start: usize, len: usize) -> Option<&[u8]>;
}

impl Words for [u8] {
    #[inline(always)]
    fn words(&self, start: usize, len: usize) -> Option<&[u8]> {
        let end = start.checked_add(len)?.checked_mul(4)?;
        self.get(start.checked_mul(4)?..end)
    }
}

impl Words for Aligned<[u8]> {
    #[inline(always)]
    fn words(&self, start: usize, len: usize) -> Option<&[u8]> {
        self.0.words(start, len)
    }
}

/// An actor whose weights are the validated blob bytes themselves (e.g. in flash), read in the
/// blob's `[out][in]` order; only activations use RAM. Built by [`view`] or [`view_aligned`].
#[derive(Clone, Copy)]
pub struct ActorView<'a, const OBS: usize, const H1: usize, const H2: usize, const ACT: usize> {
    store: Store<'a>,
    /// Word offset of the weights from the start of the blob (the header length / 4: 19 in
    /// version 1, 22 in version 2).
    base: usize,
    log_std_min: f32,
    log_std_max: f32,
}

/// Prints the sizes, not the ~78 KB of weight bytes.
impl<const OBS: usize, const H1: usize, const H2: usize, const ACT: usize> core::fmt::Debug
    for ActorView<'_, OBS, H1, H2, ACT>
{
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("ActorView")
            .field("sizes", &[OBS, H1, H2, ACT])
            .field("aligned", &matches!(self.store, Store::Aligned(_)))
            .field("log_std_bounds", &(self.log_std_min, self.log_std_max))
            .finish_non_exhaustive()
    }
}

/// Independent accumulators per row: the view's summation order, see [`dense_le`].
const LANES: usize = 8;
/// Chunks of [`LANES`] inputs that a `u32` per lane can mark; wider layers test the inputs.
const MASK_CHUNKS: usize = 32;
/// Chunks of one lane that [`dot_rows`] writes out per loop step (the number of literals in
/// `unroll!`): all of a 128-wide layer.
const UNROLL: usize = 16;

/// Which inputs of a layer are nonzero: bit `c` of `active[k]` stands for input `8c + k`.
type Active = [u32; LANES];

/// Runs `$body` with `$step` = 0, 1, …, [`UNROLL`] − 1, written out: LLVM does not fully unroll
/// a loop body this large by itself.
macro_rules! unroll {
    (|$step:ident| $body:block) => {
        unroll!(@ $step $body 0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15)
    };
    (@ $step:ident $body:block $($n:literal)*) => {
        $({
            let $step: usize = $n;
            $body
        })*
    };
}

/// `out[j] = b[j] + W[j]·x` with W (`OUT × IN`, `[out][in]`) and b read from `src` at word
/// offsets `w` and `b`, in the view's fixed summation order: input `i` goes to accumulator
/// `i % 8` (each summed from +0 in input order), the eight accumulators are added in lane order,
/// then the `IN % 8` tail inputs in order, then the bias. The order fixes the result bit for
/// bit; the schedule is free, so rows are taken eight at a time, lane by lane: each input is
/// loaded once for eight rows, and one lane's eight accumulators stay in registers next to the
/// eight row totals.
///
/// Inputs that `active` marks as zero (about half of a ReLU's outputs) are skipped. That changes
/// no bit: the product of ±0 and a finite weight (`parse` rejects others) is ±0, an accumulator
/// starts at +0 and can never become −0 (in round-to-nearest a sum is −0 only if both terms
/// are), and adding ±0 to anything but −0 leaves it unchanged.
fn dense_le<const IN: usize, const OUT: usize, S: Words + ?Sized>(
    src: &S,
    (w, b): (usize, usize),
    x: &[f32; IN],
    active: &Active,
    out: &mut [f32; OUT],
) {
    let (Some(w), Some(b)) = (src.words(w, OUT * IN), src.words(b, OUT)) else {
        return;
    };
    let (w, b, out) = row_groups::<IN, 8>(w, b, x, active, out);
    let (w, b, out) = row_groups::<IN, 2>(w, b, x, active, out);
    row_groups::<IN, 1>(w, b, x, active, out);
}

/// [`dense_le`] for as many whole groups of `R` rows as there are; returns the rows left over.
#[inline(always)]
fn row_groups<'w, 'o, const IN: usize, const R: usize>(
    w: &'w [u8],
    b: &'w [u8],
    x: &[f32; IN],
    active: &Active,
    out: &'o mut [f32],
) -> (&'w [u8], &'w [u8], &'o mut [f32]) {
    let (w_groups, b_groups) = (w.chunks_exact(4 * IN * R), b.chunks_exact(4 * R));
    let (w_rest, b_rest) = (w_groups.remainder(), b_groups.remainder());
    let mut out_groups = out.chunks_exact_mut(R);
    for ((g, bias), o) in w_groups.zip(b_groups).zip(&mut out_groups) {
        let rows: [&[u8]; R] = core::array::from_fn(|r| &g[4 * IN * r..4 * IN * (r + 1)]);
        let total = dot_rows::<IN, R>(&rows, x, active);
        for ((o, t), bias) in o.iter_mut().zip(total).zip(bias.chunks_exact(4)) {
            *o = read_f32(bias) + t;
        }
    }
    (w_rest, b_rest, out_groups.into_remainder())
}

/// `W[r]·x` for `R` rows of `4·IN` bytes each, in the order [`dense_le`] documents.
#[inline(always)]
fn dot_rows<const IN: usize, const R: usize>(
    rows: &[&[u8]; R],
    x: &[f32; IN],
    active: &Active,
) -> [f32; R] {
    let chunks = IN / LANES;
    let mut total = [0.0f32; R];
    for (lane, &mask) in active.iter().enumerate() {
        let mut acc = [0.0f32; R];
        // Written out so that each weight's offset from its row is a constant: a Cortex-M4 FPU
        // load takes an immediate offset but no register offset, so a rolled loop would spend
        // an extra add per weight.
        let mut first = 0;
        while first < chunks {
            unroll!(|step| {
                let c = first + step;
                let i = c * LANES + lane;
                let nonzero = c < chunks
                    && if chunks <= MASK_CHUNKS {
                        mask & (1 << c) != 0
                    } else {
                        x[i] != 0.0
                    };
                if nonzero {
                    for (a, row) in acc.iter_mut().zip(rows) {
                        *a += read_f32(&row[4 * i..4 * i + 4]) * x[i];
                    }
                }
            });
            first += UNROLL;
        }
        // −0 + a is a for every a, so the sum of the lanes may start from the first lane.
        for (t, a) in total.iter_mut().zip(acc) {
            *t = if lane == 0 { a } else { *t + a };
        }
    }
    for i in chunks * LANES..IN {
        for (t, row) in total.iter_mut().zip(rows) {
            *t += read_f32(&row[4 * i..4 * i + 4]) * x[i];
        }
    }
    total
}

/// Marks the input `i` as nonzero in `active`, where a mask can hold it.
#[inline(always)]
fn mark(active: &mut Active, i: usize) {
    if i / LANES < MASK_CHUNKS {
        active[i % LANES] |= 1 << (i / LANES);
    }
}

/// ReLU in place, returning the [`Active`] mask of the outputs. Equal to `f32::max(v, 0.0)` for
/// every v (NaN → 0; −0 may come out as +0, which no later sum can tell apart), without the
/// `fmaxf` library call a Cortex-M4 makes for `max`.
fn relu_mask<const N: usize>(x: &mut [f32; N]) -> Active {
    let mut active = [0; LANES];
    for (i, v) in x.iter_mut().enumerate() {
        if *v > 0.0 {
            mark(&mut active, i);
        } else {
            *v = 0.0;
        }
    }
    active
}

impl<'a, const OBS: usize, const H1: usize, const H2: usize, const ACT: usize>
    ActorView<'a, OBS, H1, H2, ACT>
{
    /// Word offsets of (weights, biases) of each layer from the start of the weights, in
    /// `FORMAT.md` order.
    const L1: (usize, usize) = (0, H1 * OBS);
    const L2: (usize, usize) = (Self::L1.1 + H1, Self::L1.1 + H1 + H2 * H1);
    const MEAN: (usize, usize) = (Self::L2.1 + H2, Self::L2.1 + H2 + ACT * H2);
    const LOG_STD: (usize, usize) = (Self::MEAN.1 + ACT, Self::MEAN.1 + ACT + ACT * H2);

    fn new(store: Store<'a>, header_len: usize, meta: &BlobMeta) -> Self {
        Self {
            store,
            base: header_len / 4,
            log_std_min: meta.log_std_min,
            log_std_max: meta.log_std_max,
        }
    }

    /// A layer's word offsets from the start of the blob.
    #[inline(always)]
    fn at(base: usize, (w, b): (usize, usize)) -> (usize, usize) {
        (base + w, base + b)
    }

    /// Post-ReLU layer-2 activation and its mask of nonzero values.
    fn hidden<S: Words + ?Sized>(src: &S, base: usize, obs: &[f32; OBS]) -> ([f32; H2], Active) {
        let mut h1 = [0.0f32; H1];
        // Observations are not tested for zeros: in a layer this narrow the tests would split
        // each lane's straight run of loads into branches, which costs more than it skips.
        dense_le(
            src,
            Self::at(base, Self::L1),
            obs,
            &[u32::MAX; LANES],
            &mut h1,
        );
        let active = relu_mask(&mut h1);
        let mut h2 = [0.0f32; H2];
        dense_le(src, Self::at(base, Self::L2), &h1, &active, &mut h2);
        let active = relu_mask(&mut h2);
        (h2, active)
    }

    // Not inlined: the alignment of `src` is known to the compiler only from a parameter's type,
    // not from the reference loaded out of the `Store` enum.
    #[inline(never)]
    fn mean_from<S: Words + ?Sized>(src: &S, base: usize, obs: &[f32; OBS]) -> [f32; ACT] {
        let (h2, active) = Self::hidden(src, base, obs);
        let mut mean = [0.0; ACT];
        dense_le(src, Self::at(base, Self::MEAN), &h2, &active, &mut mean);
        mean
    }

    #[inline(never)]
    fn heads_from<S: Words + ?Sized>(&self, src: &S, obs: &[f32; OBS]) -> Heads<ACT> {
        let base = self.base;
        let (h2, active) = Self::hidden(src, base, obs);
        let mut mean = [0.0; ACT];
        dense_le(src, Self::at(base, Self::MEAN), &h2, &active, &mut mean);
        let mut log_std = [0.0; ACT];
        dense_le(
            src,
            Self::at(base, Self::LOG_STD),
            &h2,
            &active,
            &mut log_std,
        );
        log_std
            .iter_mut()
            .for_each(|v| *v = v.clamp(self.log_std_min, self.log_std_max));
        Heads { mean, log_std }
    }
}

impl<const OBS: usize, const H1: usize, const H2: usize, const ACT: usize> Policy<OBS, ACT>
    for ActorView<'_, OBS, H1, H2, ACT>
{
    fn mean(&self, obs: &[f32; OBS]) -> [f32; ACT] {
        match self.store {
            Store::Bytes(bytes) => Self::mean_from(bytes, self.base, obs),
            Store::Aligned(blob) => Self::mean_from(blob, self.base, obs),
        }
    }

    fn heads(&self, obs: &[f32; OBS]) -> Heads<ACT> {
        match self.store {
            Store::Bytes(bytes) => self.heads_from(bytes, obs),
            Store::Aligned(blob) => self.heads_from(blob, obs),
        }
    }
}

/// Result of a passing self-test.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SelfTestReport {
    /// Golden pairs checked.
    pub pairs: usize,
    /// Largest |onboard − golden| over all pairs and action components.
    pub max_abs_error: f32,
}

/// The boot self-test: runs `policy` deterministically on each golden observation and compares
/// with the golden action. Fails on the first pair whose max abs error exceeds `tolerance`
/// (normally [`SELF_TEST_TOLERANCE`]) or is NaN. Zero pairs pass with `pairs == 0`; firmware that
/// insists on a check should test that.
pub fn self_test<const OBS: usize, const ACT: usize, P: Policy<OBS, ACT>>(
    policy: &P,
    golden: &[GoldenPair<OBS, ACT>],
    tolerance: f32,
) -> Result<SelfTestReport, SelfTestError> {
    let mut worst = 0.0f32;
    for (pair, g) in golden.iter().enumerate() {
        let action = policy.act(&g.obs);
        let mut err = 0.0f32;
        for (a, b) in action.iter().zip(&g.action) {
            let e = libm::fabsf(a - b);
            // NaN must fail, so it is propagated instead of being lost by max().
            err = if e.is_nan() || err.is_nan() {
                f32::NAN
            } else {
                err.max(e)
            };
        }
        if err.is_nan() || err > tolerance {
            return Err(SelfTestError {
                pair,
                max_abs_error: err,
                tolerance,
            });
        }
        worst = worst.max(err);
    }
    Ok(SelfTestReport {
        pairs: golden.len(),
        max_abs_error: worst,
    })
}

/// Exact byte length of a blob with these sizes and this many golden pairs.
pub fn encoded_len(sizes: LayerSizes, golden_count: usize) -> Result<usize, BlobError> {
    let weight_count = u32::try_from(sizes.param_count()).map_err(|_| BlobError::LengthOverflow)?;
    let golden_count = u32::try_from(golden_count).map_err(|_| BlobError::LengthOverflow)?;
    section_lengths(HEADER_LEN, weight_count, golden_count, sizes.obs, sizes.act).map(|l| l.total)
}

/// Encodes a blob into `out` and returns the number of bytes written. `weights_flat` is in the
/// blob order (W1, b1, W2, b2, W_mean, b_mean, W_logstd, b_logstd; `[out][in]` row-major). The
/// metadata, weights and golden pairs are checked by the same rules as decoding, so a blob this
/// function writes always decodes.
pub fn encode_into(
    meta: &BlobMeta,
    weights_flat: &[f32],
    golden: &[GoldenRef<'_>],
    out: &mut [u8],
) -> Result<usize, BlobError> {
    let expected = meta.sizes.param_count();
    if weights_flat.len() != expected {
        return Err(BlobError::WeightsLength {
            expected,
            found: weights_flat.len(),
        });
    }
    if golden.len() > MAX_GOLDEN {
        return Err(BlobError::TooManyGoldenPairs {
            count: u32::try_from(golden.len()).unwrap_or(u32::MAX),
            max: MAX_GOLDEN,
        });
    }
    for (pair, g) in golden.iter().enumerate() {
        if g.obs.len() != meta.sizes.obs as usize || g.action.len() != meta.sizes.act as usize {
            return Err(BlobError::GoldenShape { pair });
        }
        if g.obs.iter().chain(g.action).any(|v| !v.is_finite()) {
            return Err(BlobError::NonFiniteGolden { pair });
        }
    }
    if let Some(index) = weights_flat.iter().position(|w| !w.is_finite()) {
        return Err(BlobError::NonFiniteWeight { index });
    }
    let total = encoded_len(meta.sizes, golden.len())?;
    if out.len() < total {
        return Err(BlobError::BufferTooSmall {
            needed: total,
            available: out.len(),
        });
    }
    // Both counts fit in u32: encoded_len succeeded. The header is written to a buffer of its
    // own and read back through the decoder's checks, so `out` is untouched on error.
    let raw = RawHeader::from_meta(meta, expected as u32, golden.len() as u32);
    let mut header = [0u8; HEADER_LEN];
    let written = postcard::to_slice(&raw, &mut header)
        .map_err(|_| BlobError::BufferTooSmall {
            needed: HEADER_LEN,
            available: HEADER_LEN,
        })?
        .len();
    debug_assert_eq!(written, HEADER_LEN);
    Header::read(&header)?.meta()?;
    out[..HEADER_LEN].copy_from_slice(&header);
    // The f32 runs are written exactly as postcard writes a fixed-length f32 tuple: 4 LE bytes
    // each, no length prefix (the header carries the counts).
    let values = weights_flat
        .iter()
        .chain(golden.iter().flat_map(|g| g.obs.iter().chain(g.action)));
    for (slot, v) in out[HEADER_LEN..total - CRC_LEN]
        .chunks_exact_mut(4)
        .zip(values)
    {
        slot.copy_from_slice(&v.to_le_bytes());
    }
    let crc = crc32(&out[..total - CRC_LEN]);
    out[total - CRC_LEN..total].copy_from_slice(&crc.to_le_bytes());
    Ok(total)
}

/// Encodes a blob into a new `Vec` (see [`encode_into`]).
#[cfg(feature = "alloc")]
pub fn encode(
    meta: &BlobMeta,
    weights_flat: &[f32],
    golden: &[GoldenRef<'_>],
) -> Result<alloc::vec::Vec<u8>, BlobError> {
    let total = encoded_len(meta.sizes, golden.len())?;
    let mut out = alloc::vec![0u8; total];
    encode_into(meta, weights_flat, golden, &mut out)?;
    Ok(out)
}

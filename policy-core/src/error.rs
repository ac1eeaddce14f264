//! Typed errors of blob loading, encoding and the boot self-test. Every way a blob can be wrong
//! has its own variant, so firmware can log exactly why it refused a policy.

use core::fmt;

/// Why a blob could not be decoded (or encoded).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BlobError {
    /// Fewer bytes than the format needs: `needed` bytes, only `available` present.
    Truncated {
        /// Bytes the header says the blob has (or the fixed header length).
        needed: usize,
        /// Bytes actually present.
        available: usize,
    },
    /// More bytes than the header accounts for.
    TrailingBytes {
        /// Bytes the header says the blob has.
        expected: usize,
        /// Bytes actually present.
        available: usize,
    },
    /// The first eight bytes are not the format's magic.
    BadMagic {
        /// The bytes found.
        found: [u8; 8],
    },
    /// A format version this loader does not understand.
    UnsupportedVersion {
        /// Version in the blob.
        found: u16,
        /// Version this code reads and writes.
        supported: u16,
    },
    /// Scenario id other than 0 (simple_spread), 1 (simple_tag_coop) or, from version 2 on,
    /// 2 (a configured swarm).
    UnknownScenario(u8),
    /// Version 2: the team size `n_robots` is zero.
    ZeroRobots,
    /// Version 2: the agent index is not a robot of the team (`agent_index ≥ n_robots`).
    AgentOutsideTeam {
        /// Agent index from the blob.
        agent_index: u8,
        /// Team size from the blob.
        n_robots: u16,
    },
    /// Version 2: a paper scenario (id 0 or 1) with a team size other than 3 (a swarm of
    /// another size is scenario 2).
    PresetTeamSize {
        /// Scenario id from the blob.
        scenario: u8,
        /// Team size from the blob.
        n_robots: u16,
    },
    /// The runtime-sized actor was given a blob with a layer wider than its maxima.
    LayerTooLarge {
        /// Which size: "obs", "h1", "h2" or "act".
        field: &'static str,
        /// Size in the blob.
        size: usize,
        /// The actor's maximum for it.
        max: usize,
    },
    /// Algorithm id other than 0 (masac) or 1 (mambpo).
    UnknownAlgorithm(u8),
    /// Hidden activation id other than 0 (ReLU).
    UnknownActivation(u8),
    /// Head id other than 0 (tanh-Gaussian).
    UnknownHead(u8),
    /// A reserved byte is not zero.
    ReservedNotZero,
    /// The observation size does not belong to the scenario (18 for spread, 16 for tag).
    ScenarioObsMismatch {
        /// Scenario id from the blob.
        scenario: u8,
        /// Observation size from the blob.
        obs: u16,
    },
    /// A layer size of zero.
    ZeroLayerSize,
    /// Log-std bounds not finite with min < max, or action scale not finite and positive.
    BadHeadConstants,
    /// The declared weight count is not the one the layer sizes imply.
    WeightCountMismatch {
        /// `weight_count` field.
        declared: u32,
        /// Parameter count of the declared layer sizes.
        implied: usize,
    },
    /// More golden pairs than [`crate::blob::MAX_GOLDEN`].
    TooManyGoldenPairs {
        /// Declared count.
        count: u32,
        /// Maximum supported.
        max: usize,
    },
    /// A length computed from header fields does not fit in `usize`.
    LengthOverflow,
    /// The stored CRC-32 differs from the CRC-32 of the bytes before it.
    CrcMismatch {
        /// CRC in the blob.
        stored: u32,
        /// CRC computed over the blob.
        computed: u32,
    },
    /// A layer size in the blob differs from the `Actor` type it is loaded into.
    SizeMismatch {
        /// Which size: "obs", "h1", "h2" or "act".
        field: &'static str,
        /// Size of the actor type.
        expected: usize,
        /// Size in the blob.
        found: usize,
    },
    /// Weight number `index` (flat blob order) is NaN or infinite.
    NonFiniteWeight {
        /// Index into the flat weight vector.
        index: usize,
    },
    /// Golden pair number `pair` holds a NaN or infinite value.
    NonFiniteGolden {
        /// Index of the pair.
        pair: usize,
    },
    /// Encoding: the flat weight slice has the wrong length for the metadata's sizes.
    WeightsLength {
        /// Parameters the sizes imply.
        expected: usize,
        /// Values supplied.
        found: usize,
    },
    /// Encoding: a golden pair's observation or action has the wrong length.
    GoldenShape {
        /// Index of the pair.
        pair: usize,
    },
    /// Encoding: the output buffer is too small.
    BufferTooSmall {
        /// Bytes needed.
        needed: usize,
        /// Bytes available.
        available: usize,
    },
}

impl fmt::Display for BlobError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::Truncated { needed, available } => {
                write!(f, "blob truncated: needs {needed} bytes, has {available}")
            }
            Self::TrailingBytes {
                expected,
                available,
            } => write!(
                f,
                "blob has {available} bytes but its header accounts for {expected}"
            ),
            Self::BadMagic { found } => write!(f, "not a policy blob: magic bytes {found:02x?}"),
            Self::UnsupportedVersion { found, supported } => write!(
                f,
                "unsupported blob format version {found} (this loader reads version {supported})"
            ),
            Self::UnknownScenario(id) => write!(f, "unknown scenario id {id}"),
            Self::ZeroRobots => write!(f, "team size n_robots is zero"),
            Self::AgentOutsideTeam {
                agent_index,
                n_robots,
            } => write!(
                f,
                "agent index {agent_index} is not a robot of a team of {n_robots}"
            ),
            Self::PresetTeamSize { scenario, n_robots } => write!(
                f,
                "scenario id {scenario} is a 3-robot paper scenario, but the blob says \
                 n_robots = {n_robots}"
            ),
            Self::LayerTooLarge { field, size, max } => write!(
                f,
                "layer size {field} is {size} in the blob, larger than this firmware's maximum \
                 {max}"
            ),
            Self::UnknownAlgorithm(id) => write!(f, "unknown algorithm id {id}"),
            Self::UnknownActivation(id) => write!(f, "unknown activation id {id}"),
            Self::UnknownHead(id) => write!(f, "unknown head id {id}"),
            Self::ReservedNotZero => write!(f, "reserved header byte is not zero"),
            Self::ScenarioObsMismatch { scenario, obs } => write!(
                f,
                "observation size {obs} does not match scenario id {scenario}"
            ),
            Self::ZeroLayerSize => write!(f, "a layer size is zero"),
            Self::BadHeadConstants => write!(
                f,
                "head constants invalid (need finite log-std bounds with min < max and a finite \
                 positive action scale)"
            ),
            Self::WeightCountMismatch { declared, implied } => write!(
                f,
                "weight count {declared} does not match the {implied} parameters of the layer sizes"
            ),
            Self::TooManyGoldenPairs { count, max } => {
                write!(f, "{count} golden pairs, at most {max} supported")
            }
            Self::LengthOverflow => write!(f, "blob length computed from the header overflows"),
            Self::CrcMismatch { stored, computed } => write!(
                f,
                "CRC-32 mismatch: stored {stored:#010x}, computed {computed:#010x}"
            ),
            Self::SizeMismatch {
                field,
                expected,
                found,
            } => write!(
                f,
                "layer size {field} is {found} in the blob but {expected} in the actor type"
            ),
            Self::NonFiniteWeight { index } => write!(f, "weight {index} is not finite"),
            Self::NonFiniteGolden { pair } => {
                write!(f, "golden pair {pair} contains a non-finite value")
            }
            Self::WeightsLength { expected, found } => write!(
                f,
                "{found} weights supplied, the layer sizes need {expected}"
            ),
            Self::GoldenShape { pair } => write!(
                f,
                "golden pair {pair} has the wrong observation or action length"
            ),
            Self::BufferTooSmall { needed, available } => write!(
                f,
                "output buffer too small: needs {needed} bytes, has {available}"
            ),
        }
    }
}

impl core::error::Error for BlobError {}

/// The boot self-test found a golden pair the loaded actor does not reproduce.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SelfTestError {
    /// Index of the first failing golden pair.
    pub pair: usize,
    /// Largest |onboard − golden| over that pair's action (NaN if the actor produced NaN).
    pub max_abs_error: f32,
    /// The tolerance it exceeded.
    pub tolerance: f32,
}

impl fmt::Display for SelfTestError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "self-test failed on golden pair {}: max abs action error {:e} exceeds tolerance {:e}",
            self.pair, self.max_abs_error, self.tolerance
        )
    }
}

impl core::error::Error for SelfTestError {}

/// A buffer handed to [`crate::runtime::RuntimeActor`] does not have the length its blob's
/// layer sizes need.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ShapeError {
    /// Which buffer ("observation", "mean", "log_std", "eps", "action", "flat weights").
    pub what: &'static str,
    /// The length the blob's sizes need.
    pub expected: usize,
    /// The length given.
    pub found: usize,
}

impl fmt::Display for ShapeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} has {} values, the actor needs {}",
            self.what, self.found, self.expected
        )
    }
}

impl core::error::Error for ShapeError {}

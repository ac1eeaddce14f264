//! Per-episode success bookkeeping (SPEC.md §2, §3, §8) and the evaluation RNG shared by the
//! trainer and the firmware runner, so that evaluation code elsewhere only counts flags.

use rand_core::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

use super::{Scenario, StepInfo};

/// Accumulates the post-step [`StepInfo`]s of one episode. The reset state is never checked.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EpisodeTracker {
    outcome: EpisodeOutcome,
}

/// What happened in one episode.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EpisodeOutcome {
    /// The scenario the flags refer to.
    pub scenario: Scenario,
    /// Steps recorded.
    pub steps: usize,
    /// The return of each learning agent: the sum of the team rewards.
    pub ret: f64,
    /// Spread: some step had all three landmarks occupied.
    pub covered: bool,
    /// Spread: some step had an agent with another agent within 0.3 (collision count > 1).
    pub collision: bool,
    /// Tag: some step had at least one predator touching the prey.
    pub caught: bool,
}

/// Why a navigation episode failed (SPEC.md §8, paper Sec. IV-C).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum NavFailure {
    /// All landmarks were covered at some step, but agents collided.
    CollisionOnly,
    /// No collision, but the landmarks were never all covered.
    NotCoveredOnly,
    /// Both: never covered, and a collision.
    Both,
}

impl EpisodeTracker {
    /// A tracker for a fresh episode.
    pub fn new(scenario: Scenario) -> Self {
        EpisodeTracker {
            outcome: EpisodeOutcome {
                scenario,
                steps: 0,
                ret: 0.0,
                covered: false,
                collision: false,
                caught: false,
            },
        }
    }

    /// Feeds the info of one step.
    pub fn record(&mut self, info: &StepInfo) {
        let o = &mut self.outcome;
        o.steps += 1;
        o.ret += info.team_reward;
        match o.scenario {
            Scenario::SimpleSpread => {
                o.covered |= info.occupied as usize == super::spread::N_LANDMARKS;
                o.collision |= info.collisions.iter().any(|&c| c > 1);
            }
            Scenario::SimpleTagCoop => o.caught |= info.touching_prey > 0,
        }
    }

    /// The flags so far.
    pub fn outcome(&self) -> EpisodeOutcome {
        self.outcome
    }
}

impl EpisodeOutcome {
    /// Paper Table 1 success: navigation `covered ∧ ¬collision`; predator–prey `caught`.
    pub fn success(&self) -> bool {
        match self.scenario {
            Scenario::SimpleSpread => self.covered && !self.collision,
            Scenario::SimpleTagCoop => self.caught,
        }
    }

    /// The navigation failure category; `None` for a success or for predator–prey.
    pub fn nav_failure(&self) -> Option<NavFailure> {
        if self.scenario != Scenario::SimpleSpread {
            return None;
        }
        match (self.covered, self.collision) {
            (true, false) => None,
            (true, true) => Some(NavFailure::CollisionOnly),
            (false, false) => Some(NavFailure::NotCoveredOnly),
            (false, true) => Some(NavFailure::Both),
        }
    }
}

/// SplitMix64 finaliser: a bijective mixer that spreads nearby integers over the whole 64-bit
/// range. The workspace's one copy: the trainer derives its per-stream seeds with it too.
pub fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The env RNG for evaluation episode `episode` of a run seeded `seed`. The trainer's evaluation
/// and the firmware runner both use it, so their episodes start from the same states.
///
/// Each (seed, episode) pair gets its own independently seeded generator, so episode `n` can be
/// replayed without running episodes `0..n` first.
pub fn episode_rng(seed: u64, episode: u64) -> Xoshiro256PlusPlus {
    // Domain-separate the two inputs before combining so (s, e) and (e, s) differ.
    let mixed = splitmix64(splitmix64(seed) ^ splitmix64(episode ^ 0xE915_0DE5_0000_0000));
    Xoshiro256PlusPlus::seed_from_u64(mixed)
}

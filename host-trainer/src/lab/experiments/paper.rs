//! The numbers the paper reports, so that every measured figure can be printed next to its
//! published counterpart. Source: the paper (Willemsen et al., MAMBPO; Fig. 3 captions, Sec. IV-C,
//! Table 1, Table 3). A configured swarm has no published numbers: every function is `None`
//! for it.

use crate::config::ScenarioName;

/// Fig. 3 captions: MAMBPO reaches MASAC (1 step)'s 5000-episode return after this many episodes.
pub fn crossing_episodes(scenario: ScenarioName) -> Option<u32> {
    match scenario {
        ScenarioName::SimpleSpread => Some(2980),
        ScenarioName::SimpleTagCoop => Some(1340),
        ScenarioName::Swarm(_) => None,
    }
}

/// Fig. 3 captions: the sample-efficiency ratio ("about 1.7 / 3.7 times").
pub fn efficiency_ratio(scenario: ScenarioName) -> Option<f64> {
    match scenario {
        ScenarioName::SimpleSpread => Some(1.7),
        ScenarioName::SimpleTagCoop => Some(3.7),
        ScenarioName::Swarm(_) => None,
    }
}

/// Checkpoints of Table 1, in training episodes.
pub const TABLE1_EPISODES: [u32; 3] = [1250, 2500, 5000];

/// Table 1: success (navigation) or catch (predator-prey) rate in percent, for MASAC (1 step) and
/// MAMBPO, at [`TABLE1_EPISODES`].
pub fn table1_percent(scenario: ScenarioName, mambpo: bool) -> Option<[f64; 3]> {
    match (scenario, mambpo) {
        (ScenarioName::SimpleSpread, false) => Some([0.3, 3.8, 25.9]),
        (ScenarioName::SimpleSpread, true) => Some([3.2, 20.1, 37.1]),
        (ScenarioName::SimpleTagCoop, false) => Some([43.5, 55.0, 76.3]),
        (ScenarioName::SimpleTagCoop, true) => Some([72.1, 97.8, 98.8]),
        (ScenarioName::Swarm(_), _) => None,
    }
}

/// Sec. IV-C: of the failed navigation episodes after 5000 episodes, the percentages caused by
/// (collision only, not covering only, both). The text does not name the algorithm; it follows
/// the MAMBPO-vs-MASAC paragraph and is read here as MAMBPO's.
pub const NAV_FAILURE_PERCENT_5000: [f64; 3] = [39.0, 36.0, 25.0];

/// Table 3: per-step team reward after 5000 episodes, real and model-predicted, each with its
/// "± 2 × standard error" half-width, and the relative bias in percent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BiasRow {
    /// Mean true reward.
    pub real: f64,
    /// Its ± 2·SEM.
    pub real_2se: f64,
    /// Mean sampled model reward.
    pub predicted: f64,
    /// Its ± 2·SEM.
    pub predicted_2se: f64,
    /// (predicted − real) / real, in percent.
    pub bias_percent: f64,
}

/// Table 3 of the paper.
pub fn table3(scenario: ScenarioName) -> Option<BiasRow> {
    Some(match scenario {
        ScenarioName::SimpleSpread => BiasRow {
            real: -4.95,
            real_2se: 0.11,
            predicted: -4.94,
            predicted_2se: 0.11,
            bias_percent: -0.13,
        },
        ScenarioName::SimpleTagCoop => BiasRow {
            real: 5.43,
            real_2se: 0.34,
            predicted: 5.51,
            predicted_2se: 0.29,
            bias_percent: 1.39,
        },
        ScenarioName::Swarm(_) => return None,
    })
}

/// Sec. IV-D: the final R² of the prey-velocity observation in predator-prey, "≈ 0.60".
pub const TAG_PREY_VELOCITY_R2: f64 = 0.60;

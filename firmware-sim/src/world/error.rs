//! Typed errors of the world: only state injection can fail; stepping never does.

use thiserror::Error;

/// Why a state could not be loaded into the world.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum WorldError {
    /// A slice has the wrong number of entries for the scenario.
    #[error("{field}: expected {expected} entries for {scenario}, got {got}")]
    WrongCount {
        /// Which part of the state (`agents`, `landmarks`, ...).
        field: &'static str,
        /// The scenario's name.
        scenario: &'static str,
        /// What the scenario needs.
        expected: usize,
        /// What was given.
        got: usize,
    },
    /// A coordinate is NaN or infinite.
    #[error("{field}[{index}] is not finite: {value:?}")]
    NotFinite {
        /// Which part of the state.
        field: &'static str,
        /// Entry index in that part.
        index: usize,
        /// The offending vector.
        value: [f64; 2],
    },
}

//! Errors with their exit status: 0 success, 1 a failed run (divergence, failed writes mid-run,
//! failed runs of a sweep), 2 bad input (flags, config, files).

use anyhow::anyhow;
use host_trainer::run::RunError;

/// An error with its exit status.
pub(crate) struct Failure {
    /// The process's exit status.
    pub(crate) status: u8,
    /// What to print.
    pub(crate) error: anyhow::Error,
}

/// Bad input: exit status 2.
pub(crate) fn input(error: anyhow::Error) -> Failure {
    Failure { status: 2, error }
}

impl From<RunError> for Failure {
    fn from(e: RunError) -> Self {
        match e {
            RunError::Input(m) => Failure {
                status: 2,
                error: anyhow!(m),
            },
            RunError::Runtime(m) => Failure {
                status: 1,
                error: anyhow!(m),
            },
        }
    }
}

/// Maps a sweep/report error to its exit status (2 bad input, 1 failed runs or writes).
pub(crate) fn experiment_failure(e: host_trainer::lab::experiments::cli::CliError) -> Failure {
    Failure {
        status: e.exit_status(),
        error: anyhow!(e),
    }
}

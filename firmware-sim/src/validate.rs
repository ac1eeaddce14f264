//! Onboard versus trainer: the trajectory file type and the parity checks.
//!
//! The file layout lives in [`crate::trajectory`] and is re-exported here, because the trainer's
//! exporter and this validator must agree on exactly one definition.

pub use crate::trajectory::{
    ActionRecord, ClosedLoopEpisode, RobotTrajectory, TrajectoryError, TrajectoryFile,
    TRAJECTORY_FORMAT_VERSION,
};

//! The world model's saved state: what a checkpoint holds to resume training bit for bit.

use super::ModelConfig;
#[cfg(doc)]
use super::WorldModel;
use serde::{Deserialize, Serialize};

/// Serializable snapshot of a [`WorldModel`] (parameters and optimiser state), for checkpoints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelState {
    /// Joint-observation dimension.
    pub obs_dim: usize,
    /// Joint-action dimension.
    pub act_dim: usize,
    /// The configuration.
    pub config: ModelConfig,
    /// Parameters in the layout of [`WorldModel::parameters`].
    pub parameters: Vec<Vec<f32>>,
    /// Completed Adam steps.
    pub optimizer_steps: u64,
    /// Adam first moments, same layout.
    pub first_moment: Vec<Vec<f32>>,
    /// Adam second moments, same layout.
    pub second_moment: Vec<Vec<f32>>,
    /// AMSGrad running maxima of the second moments, same layout.
    pub max_second_moment: Vec<Vec<f32>>,
}

//! The world model's configuration (SPEC §6/§9 defaults) and its errors.

use crate::optim::AdamConfig;
use serde::{Deserialize, Serialize};

/// Errors of the world model.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ModelError {
    /// A buffer handed to the model has the wrong length for its declared shape.
    #[error("{what}: expected {expected} values, got {actual}")]
    Dimension {
        /// Which argument was wrong.
        what: &'static str,
        /// Number of values the shape calls for.
        expected: usize,
        /// Number of values received.
        actual: usize,
    },
    /// The configuration cannot describe a network (zero sizes, non-positive learning rate...).
    #[error("invalid world-model configuration: {0}")]
    Config(String),
    /// A member index outside `0..members`.
    #[error("member {member} out of range (ensemble has {members})")]
    Member {
        /// The requested member.
        member: usize,
        /// The ensemble size.
        members: usize,
    },
    /// Training produced a non-finite loss (diverged or fed NaN data).
    #[error("world-model loss is not finite ({0})")]
    NonFinite(f32),
    /// A saved state does not fit this model (shapes or sizes differ) or is internally corrupt.
    #[error("world-model state does not fit: {0}")]
    State(String),
    /// The tensor backend could not read a tensor back to the host (burn oracle only).
    #[cfg(feature = "burn-oracle")]
    #[error("reading a tensor back from the device failed: {0}")]
    Readback(String),
}

/// Hyper-parameters of the ensemble and its optimiser. Defaults are the code values of SPEC §6/§9.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ModelConfig {
    /// Ensemble size E (10; all members are used for rollouts, no elites).
    pub members: usize,
    /// Width of every hidden layer (200).
    pub hidden: usize,
    /// Number of hidden `Linear + LeakyReLU` layers (4).
    pub hidden_layers: usize,
    /// Adam learning rate (0.01).
    pub learning_rate: f64,
    /// Coupled L2 weight decay on every parameter (0.001).
    pub weight_decay: f64,
    /// Adam β₁ (0.9).
    pub beta1: f64,
    /// Adam β₂ (0.999).
    pub beta2: f64,
    /// Adam ε (1e-8, PyTorch's default).
    pub epsilon: f64,
}

impl Default for ModelConfig {
    fn default() -> Self {
        Self {
            members: 10,
            hidden: 200,
            hidden_layers: 4,
            learning_rate: 0.01,
            weight_decay: 0.001,
            beta1: 0.9,
            beta2: 0.999,
            epsilon: 1e-8,
        }
    }
}

impl ModelConfig {
    /// The ensemble's optimiser: PyTorch's `Adam(amsgrad=True, weight_decay=λ)` with this rate,
    /// betas and ε (the f32 element arithmetic takes λ and ε rounded to f32).
    pub fn optimizer(&self) -> AdamConfig {
        AdamConfig {
            lr: self.learning_rate,
            beta1: self.beta1,
            beta2: self.beta2,
            eps: self.epsilon as f32,
            weight_decay: self.weight_decay as f32,
            clip_norm: None,
            amsgrad: true,
        }
    }

    /// Rejects configurations that cannot describe a network or an optimiser.
    pub fn validate(&self) -> Result<(), ModelError> {
        let bad = |m: &str| Err(ModelError::Config(m.to_string()));
        if self.members == 0 || self.hidden == 0 || self.hidden_layers == 0 {
            return bad("members, hidden and hidden_layers must be positive");
        }
        if !(self.learning_rate.is_finite() && self.learning_rate > 0.0) {
            return bad("learning_rate must be a positive finite number");
        }
        if !(self.weight_decay.is_finite() && self.weight_decay >= 0.0) {
            return bad("weight_decay must be a non-negative finite number");
        }
        if !((0.0..1.0).contains(&self.beta1) && (0.0..1.0).contains(&self.beta2)) {
            return bad("beta1 and beta2 must lie in [0, 1)");
        }
        if !(self.epsilon.is_finite() && self.epsilon > 0.0) {
            return bad("epsilon must be a positive finite number");
        }
        Ok(())
    }
}

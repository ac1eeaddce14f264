//! The multilayer perceptron every actor and critic is: layer shapes, PyTorch's initialisation
//! and the flat parameter vector that soft updates, optimiser steps, checkpoints and export
//! work on.

use crate::rng::unit_f64;
use rand_core::RngCore;
use serde::{Deserialize, Serialize};

/// A fully connected network's parameters, flat.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct Net {
    /// `(in, out)` of each linear layer, in order.
    pub shapes: Vec<(usize, usize)>,
    /// All weights and biases, layer by layer: `W[in][out]` row-major, then `b[out]`.
    pub params: Vec<f32>,
}

impl Net {
    /// PyTorch's default `nn.Linear` initialisation: `W, b ~ U(−1/√fan_in, 1/√fan_in)`, drawn
    /// layer by layer, weight before bias.
    pub fn pytorch_init<R: RngCore + ?Sized>(shapes: &[(usize, usize)], rng: &mut R) -> Self {
        let total = shapes.iter().map(|&(i, o)| i * o + o).sum();
        let mut params = Vec::with_capacity(total);
        for &(fan_in, out) in shapes {
            let bound = 1.0 / (fan_in as f64).sqrt();
            for _ in 0..fan_in * out + out {
                params.push(((2.0 * unit_f64(rng) - 1.0) * bound) as f32);
            }
        }
        Self {
            shapes: shapes.to_vec(),
            params,
        }
    }

    /// Actor layer shapes for an observation of `obs_dim` and hidden width `hidden`.
    pub fn actor_shapes(obs_dim: usize, hidden: usize) -> Vec<(usize, usize)> {
        vec![
            (obs_dim, hidden),
            (hidden, hidden),
            (hidden, 2),
            (hidden, 2),
        ]
    }

    /// Critic layer shapes for an input of `in_dim` and hidden width `hidden`.
    pub fn critic_shapes(in_dim: usize, hidden: usize) -> Vec<(usize, usize)> {
        vec![(in_dim, hidden), (hidden, hidden), (hidden, 1)]
    }

    /// Number of parameters.
    pub fn len(&self) -> usize {
        self.params.len()
    }

    /// Whether the network has no parameters.
    pub fn is_empty(&self) -> bool {
        self.params.is_empty()
    }

    /// `(weight, bias)` of layer `l`; the weight is `[in][out]` row-major.
    pub fn layer(&self, l: usize) -> (&[f32], &[f32]) {
        let off = self.layer_offset(l);
        let (i, o) = self.shapes[l];
        (
            &self.params[off..off + i * o],
            &self.params[off + i * o..off + i * o + o],
        )
    }

    /// Where layer `l`'s weight starts in [`Net::params`] (its bias follows the weight).
    pub fn layer_offset(&self, l: usize) -> usize {
        self.shapes[..l].iter().map(|&(i, o)| i * o + o).sum()
    }

    /// Polyak averaging `θ' ← (1−τ)θ' + τθ` towards `online`.
    pub fn soft_update_from(&mut self, online: &Net, tau: f32) {
        polyak(&mut self.params, &online.params, tau);
    }

    /// Whether every parameter is finite.
    pub fn is_finite(&self) -> bool {
        crate::kernels::simd::all_finite(&self.params)
    }

    /// Whether `other` has the same layer shapes.
    pub fn same_shape(&self, other: &Net) -> bool {
        self.shapes == other.shapes && self.params.len() == other.params.len()
    }
}

/// FLOPs of one forward pass of `net` on one row (2·in·out per layer).
pub fn forward_flops_per_row(net: &Net) -> f64 {
    net.shapes.iter().map(|&(i, o)| 2.0 * (i * o) as f64).sum()
}

crate::wide_fn! {
    /// `target ← (1 − τ)·target + τ·online`, element by element.
    fn polyak(target: &mut [f32], online: &[f32], tau: f32) {
        for (t, &s) in target.iter_mut().zip(online) {
            *t = (1.0 - tau) * *t + tau * s;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{stream_rng, Stream};

    #[test]
    fn pytorch_init_bounds_and_layout() {
        let mut rng = stream_rng(0, Stream::Exploration);
        let net = Net::pytorch_init(&Net::critic_shapes(60, 256), &mut rng);
        assert_eq!(net.len(), 60 * 256 + 256 + 256 * 256 + 256 + 256 + 1);
        let (w0, b0) = net.layer(0);
        let bound0 = 1.0 / 60f32.sqrt();
        assert!(w0.iter().chain(b0).all(|x| x.abs() <= bound0));
        let (w1, _) = net.layer(1);
        let bound1 = 1.0 / 256f32.sqrt();
        assert!(w1.iter().all(|x| x.abs() <= bound1));
        // Uniform on [−b, b]: the max magnitude over 65k draws is within 0.1% of b.
        let max1 = w1.iter().fold(0.0f32, |m, x| m.max(x.abs()));
        assert!(max1 > 0.999 * bound1);
    }

    #[test]
    fn soft_update_is_polyak() {
        let mut target = Net {
            shapes: vec![(1, 1)],
            params: vec![1.0, 2.0],
        };
        let online = Net {
            shapes: vec![(1, 1)],
            params: vec![3.0, -2.0],
        };
        target.soft_update_from(&online, 0.01);
        assert!((target.params[0] - (0.99 * 1.0 + 0.01 * 3.0)).abs() < 1e-7);
        assert!((target.params[1] - (0.99 * 2.0 - 0.01 * 2.0)).abs() < 1e-7);
    }
}

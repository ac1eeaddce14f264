//! The actor's tanh-Gaussian policy (SPEC §5): the clamp of its log-σ head, the sample and its
//! log-probability, and the inputs and outputs of the actor loss.

/// ½·ln(2π).
pub(crate) const HALF_LN_2PI: f32 = 0.918_938_5;

/// Tanh-Gaussian quantities of one sample, on the host (inference paths).
#[inline]
fn squash_log_prob(mu: f32, log_std: f32, eps: f32) -> (f32, f32) {
    let u = mu + log_std.exp() * eps;
    let a = u.tanh();
    let gauss = -0.5 * eps * eps - log_std - HALF_LN_2PI;
    let x = -2.0 * u;
    let softplus = if x > 20.0 { x } else { x.exp().ln_1p() };
    let correction = 2.0 * (std::f32::consts::LN_2 - u - softplus);
    (a, gauss - correction)
}

/// `log π(a|o)` of SPEC §5 for one action dimension pair, given the head outputs and the noise.
/// Host reference of the vectorised `squash_terms`.
pub fn tanh_gaussian_log_prob(mu: [f32; 2], log_std: [f32; 2], u: [f32; 2]) -> f32 {
    (0..2)
        .map(|d| {
            let eps = (u[d] - mu[d]) / log_std[d].exp();
            squash_log_prob(mu[d], log_std[d], eps).1
        })
        .sum()
}

/// Clamp bounds of the actor's log-std head.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LogStdClamp {
    /// Lower bound (−20).
    pub min: f32,
    /// Upper bound (2).
    pub max: f32,
}

crate::wide_fn! {
    /// The tanh-Gaussian sample of each action value and its log-probability term, over
    /// equal-length slices: `u = μ + e^{log σ}·ε`, `act = tanh u` and
    /// `term = −ε²/2 − log σ − ½ ln 2π − 2(ln 2 − u − softplus(−2u))` (a row's log π is the sum
    /// of its two terms). [`crate::kernels::fastmath`]'s functions let the loop vectorise; it agrees with
    /// the scalar [`tanh_gaussian_log_prob`] to rounding (`squash_terms_match_the_scalar_form`).
    pub(crate) fn squash_terms(
        mu: &[f32],
        log_std: &[f32],
        eps: &[f32],
        u: &mut [f32],
        act: &mut [f32],
        terms: &mut [f32],
    ) {
        let n = act.len();
        let (mu, log_std, eps) = (&mu[..n], &log_std[..n], &eps[..n]);
        let (u, terms) = (&mut u[..n], &mut terms[..n]);
        for k in 0..n {
            let uk = mu[k] + crate::kernels::fastmath::exp(log_std[k]) * eps[k];
            u[k] = uk;
            act[k] = crate::kernels::fastmath::tanh(uk);
            let gauss = -0.5 * eps[k] * eps[k] - log_std[k] - HALF_LN_2PI;
            let correction =
                2.0 * (std::f32::consts::LN_2 - uk - crate::kernels::fastmath::softplus(-2.0 * uk));
            terms[k] = gauss - correction;
        }
    }
}

/// Everything the actor loss of one agent needs besides the networks.
pub struct ActorLossInputs<'a> {
    /// The agent's observations, `rows × obs_dim`.
    pub obs: &'a [f32],
    /// Reparameterisation noise, `rows × 2`.
    pub eps: &'a [f32],
    /// Critic input columns before the agent's action: `[o_joint | a_0..a_{i-1}]`.
    pub left: &'a [f32],
    /// Width of `left`.
    pub left_cols: usize,
    /// Critic input columns after the agent's action: `[a_{i+1}..]` (may be empty).
    pub right: &'a [f32],
    /// Width of `right`.
    pub right_cols: usize,
    /// Batch rows.
    pub rows: usize,
    /// The agent's current temperature α.
    pub alpha: f32,
}

/// Outputs of [`crate::nn::actor_loss_grad`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActorLossOut {
    /// `mean(α·log π − min(Q1, Q2))`.
    pub loss: f32,
    /// `mean(log π)` of the resampled actions (−entropy estimate).
    pub mean_logp: f32,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{stream_rng, Stream};

    #[test]
    fn log_prob_matches_t4() {
        // SPEC §12 T4: μ = (0, 0.3), log σ = (0, −1), u = (0.5, −0.2).
        let lp = tanh_gaussian_log_prob([0.0, 0.3], [0.0, -1.0], [0.5, -0.2]);
        assert!((lp as f64 - -1.606_543_921_2).abs() < 1e-5, "{lp}");
        let (a0, _) = squash_log_prob(0.0, 0.0, 0.5);
        assert!((a0 as f64 - 0.462_117_157_3).abs() < 1e-6);
    }

    /// The vectorised sample and log-probability against the same formulas in f64, over means,
    /// log-σ and noise that cover both branches of every fast function. The bound grows with
    /// `|σ·ε|` because `fastmath::exp`'s relative error (below 3e-7) moves `u` by that much
    /// times it; libm's `expf` (the scalar form before) moved it by about a fifth of that.
    #[test]
    fn squash_terms_match_f64() {
        let mut rng = stream_rng(4, Stream::Learner);
        let n = 20_000;
        let mu: Vec<f32> = (0..n)
            .map(|_| 4.0 * crate::rng::uniform_pm1(&mut rng))
            .collect();
        let ls: Vec<f32> = (0..n)
            .map(|_| -10.0 + 12.0 * crate::rng::unit_f64(&mut rng) as f32)
            .collect();
        let mut eps = vec![0.0f32; n];
        crate::rng::fill_normal(&mut rng, &mut eps);
        let (mut u, mut act, mut terms) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        squash_terms(&mu, &ls, &eps, &mut u, &mut act, &mut terms);
        for k in 0..n {
            let (m, l, e) = (f64::from(mu[k]), f64::from(ls[k]), f64::from(eps[k]));
            let su = l.exp() * e;
            let uk = m + su;
            let want_act = uk.tanh();
            let softplus = (-2.0 * uk).max(0.0) + (-(2.0 * uk).abs()).exp().ln_1p();
            let want_term = -0.5 * e * e
                - l
                - 0.5 * (2.0 * std::f64::consts::PI).ln()
                - 2.0 * (std::f64::consts::LN_2 - uk - softplus);
            let du = 4e-7 * su.abs() + 1e-7 * uk.abs();
            let got_act = f64::from(act[k]);
            assert!(
                (got_act - want_act).abs() <= 2e-7 + du,
                "act {got_act} against {want_act}"
            );
            let got_term = f64::from(terms[k]);
            assert!(
                (got_term - want_term).abs() <= 2e-6 * want_term.abs().max(1.0) + 2.0 * du,
                "term {got_term} against {want_term}"
            );
        }
    }
}

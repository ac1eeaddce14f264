//! The decentralised actor of SPEC §5 as a fixed-size, allocation-free MLP with a tanh-Gaussian
//! head.
//!
//! Two weight stores implement the same [`Policy`] trait:
//! * [`Actor`] owns its weights in a layout chosen for speed (hidden layers stored input-major, so
//!   the inner loop is an axpy over contiguous outputs that LLVM vectorises). It is ~77 KB for the
//!   scenario sizes, so it lives in a `static`, a `Box` or a caller-owned buffer and is filled in
//!   place ([`Actor::load_flat`], [`crate::blob::decode_into`]).
//! * [`crate::blob::ActorView`] reads the weights in place from validated blob bytes (flash) in the
//!   blob's own PyTorch order; it needs no RAM for weights at all.
//!
//! Both keep only the two hidden activations on the stack (`4·(H1+H2)` bytes, 1 KiB for 128/128).

use crate::normal::standard_normal;
use rand_core::RngCore;

/// Lower clamp of the log-std head (SPEC §5).
pub const LOG_STD_MIN: f32 = -20.0;
/// Upper clamp of the log-std head (SPEC §5).
pub const LOG_STD_MAX: f32 = 2.0;

/// ½·ln(2π), the Gaussian normaliser per dimension.
const HALF_LN_TWO_PI: f32 = 0.918_938_5;

/// Number of f32 parameters of an `OBS→H1→H2→(ACT, ACT)` actor, in the blob's order:
/// W1 (H1×OBS), b1, W2 (H2×H1), b2, W_mean (ACT×H2), b_mean, W_logstd (ACT×H2), b_logstd.
pub const fn param_count(obs: usize, h1: usize, h2: usize, act: usize) -> usize {
    h1 * obs + h1 + h2 * h1 + h2 + 2 * (act * h2 + act)
}

/// Outputs of the two heads for one observation, before squashing.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Heads<const ACT: usize> {
    /// Gaussian mean μ (pre-tanh).
    pub mean: [f32; ACT],
    /// log σ, already clamped to the actor's log-std bounds.
    pub log_std: [f32; ACT],
}

/// A stochastic action together with what the trainer needs from it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sampled<const ACT: usize> {
    /// a = tanh(u), in (-1, 1); multiply by the scenario's action scale for a force.
    pub action: [f32; ACT],
    /// The pre-squash sample u = μ + σ·ε.
    pub u: [f32; ACT],
    /// log π(a | o) of SPEC §5 (Gaussian density of u plus the tanh change of variables).
    pub log_prob: f32,
}

/// Numerically stable softplus, ln(1 + eˣ), that neither overflows nor loses small values.
fn softplus(x: f32) -> f32 {
    x.max(0.0) + libm::log1pf(libm::expf(-libm::fabsf(x)))
}

/// log(1 − tanh²u) in the stable form of SPEC §5: 2·(ln 2 − u − softplus(−2u)).
fn log_one_minus_tanh_sq(u: f32) -> f32 {
    2.0 * (core::f32::consts::LN_2 - u - softplus(-2.0 * u))
}

/// The tanh-Gaussian log-probability of SPEC §5 for a pre-squash sample `u`:
/// `Σ_d [−(u_d−μ_d)²/(2σ_d²) − log σ_d − ½ log 2π] − Σ_d 2·(log 2 − u_d − softplus(−2u_d))`.
/// `log_std` must already be clamped.
pub fn tanh_gaussian_log_prob<const ACT: usize>(
    mean: &[f32; ACT],
    log_std: &[f32; ACT],
    u: &[f32; ACT],
) -> f32 {
    let mut total = 0.0;
    for d in 0..ACT {
        let sigma = libm::expf(log_std[d]);
        let z = (u[d] - mean[d]) / sigma;
        total += -0.5 * z * z - log_std[d] - HALF_LN_TWO_PI - log_one_minus_tanh_sq(u[d]);
    }
    total
}

/// One dimension of a squashed Gaussian sample: `(u, tanh u, log-density term)` for the mean,
/// clamped log-std and standard-normal draw of that dimension. Shared by every policy (the
/// const-generic ones and [`crate::runtime::RuntimeActor`]) so that they agree bit for bit.
pub(crate) fn squash_dim(mean: f32, log_std: f32, eps: f32) -> (f32, f32, f32) {
    let u = mean + libm::expf(log_std) * eps;
    // (u−μ)/σ is ε by construction; using ε directly avoids a division's rounding.
    let term = -0.5 * eps * eps - log_std - HALF_LN_TWO_PI - log_one_minus_tanh_sq(u);
    (u, libm::tanhf(u), term)
}

/// Squashes a Gaussian sample given its standard-normal draw `eps`; shared by every policy.
fn squash_sample<const ACT: usize>(heads: &Heads<ACT>, eps: &[f32; ACT]) -> Sampled<ACT> {
    let mut u = [0.0; ACT];
    let mut action = [0.0; ACT];
    let mut log_prob = 0.0;
    for d in 0..ACT {
        let (ud, ad, term) = squash_dim(heads.mean[d], heads.log_std[d], eps[d]);
        u[d] = ud;
        action[d] = ad;
        log_prob += term;
    }
    Sampled {
        action,
        u,
        log_prob,
    }
}

/// Anything that maps an observation to the two heads of the SPEC §5 actor. The acting methods
/// are provided on top, so every weight store acts identically.
pub trait Policy<const OBS: usize, const ACT: usize> {
    /// The mean head only: what the deterministic action needs.
    fn mean(&self, obs: &[f32; OBS]) -> [f32; ACT];

    /// Both heads, with the log-std clamped.
    fn heads(&self, obs: &[f32; OBS]) -> Heads<ACT>;

    /// The deterministic action tanh(μ(o)).
    fn act(&self, obs: &[f32; OBS]) -> [f32; ACT] {
        self.mean(obs).map(libm::tanhf)
    }

    /// The stochastic action for a caller-chosen standard-normal draw `eps`, so a sample can be
    /// reproduced and checked exactly: u = μ + σ·ε, a = tanh(u), with its log-probability.
    fn act_with_eps(&self, obs: &[f32; OBS], eps: &[f32; ACT]) -> Sampled<ACT> {
        squash_sample(&self.heads(obs), eps)
    }

    /// The stochastic action with ε ~ N(0, I) drawn from the caller's generator
    /// (`ACT` normals, in dimension order).
    fn sample<R: RngCore + ?Sized>(&self, obs: &[f32; OBS], rng: &mut R) -> Sampled<ACT>
    where
        Self: Sized,
    {
        let eps = core::array::from_fn(|_| standard_normal(rng));
        self.act_with_eps(obs, &eps)
    }
}

/// Owned actor weights, `OBS → H1 → ReLU → H2 → ReLU → (mean ACT, log-std ACT)`.
///
/// Hidden layers are stored transposed (input-major) for speed; [`Actor::load_flat`] and
/// [`Actor::write_flat`] convert from/to the PyTorch `[out][in]` order of the blob. The value is
/// large (77,840 bytes of weights for 18-128-128-2): keep it in a `static`, a `Box`
/// ([`Actor::boxed_zeroed`]) or caller-owned memory, and fill it in place.
#[derive(Clone, Debug, PartialEq)]
pub struct Actor<const OBS: usize, const H1: usize, const H2: usize, const ACT: usize> {
    /// W1ᵀ: `w1_t[i][j]` is the weight from input i to hidden unit j.
    w1_t: [[f32; H1]; OBS],
    b1: [f32; H1],
    /// W2ᵀ: `w2_t[i][j]` is the weight from layer-1 unit i to layer-2 unit j.
    w2_t: [[f32; H2]; H1],
    b2: [f32; H2],
    /// Heads keep the `[out][in]` order: with ACT = 2 a dot product over 128 inputs vectorises
    /// better than an axpy over 2 outputs.
    w_mean: [[f32; H2]; ACT],
    b_mean: [f32; ACT],
    w_log_std: [[f32; H2]; ACT],
    b_log_std: [f32; ACT],
    log_std_min: f32,
    log_std_max: f32,
}

/// The input-major storage and the original order disagree on a flat length.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FlatLengthError {
    /// Parameters the actor type has.
    pub expected: usize,
    /// Parameters supplied.
    pub found: usize,
}

impl core::fmt::Display for FlatLengthError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "flat weight vector has {} values, the actor needs {}",
            self.found, self.expected
        )
    }
}

impl core::error::Error for FlatLengthError {}

impl<const OBS: usize, const H1: usize, const H2: usize, const ACT: usize> Actor<OBS, H1, H2, ACT> {
    /// Number of f32 parameters (see [`param_count`]).
    pub const PARAM_COUNT: usize = param_count(OBS, H1, H2, ACT);

    /// All-zero weights with the SPEC log-std bounds; usable to initialise a `static`.
    pub const ZERO: Self = Self {
        w1_t: [[0.0; H1]; OBS],
        b1: [0.0; H1],
        w2_t: [[0.0; H2]; H1],
        b2: [0.0; H2],
        w_mean: [[0.0; H2]; ACT],
        b_mean: [0.0; ACT],
        w_log_std: [[0.0; H2]; ACT],
        b_log_std: [0.0; ACT],
        log_std_min: LOG_STD_MIN,
        log_std_max: LOG_STD_MAX,
    };

    /// A heap-allocated zero actor (host side); fill it with [`Actor::load_flat`] or
    /// [`crate::blob::decode_into`].
    #[cfg(feature = "alloc")]
    pub fn boxed_zeroed() -> alloc::boxed::Box<Self> {
        alloc::boxed::Box::new(Self::ZERO)
    }

    /// The log-std clamp bounds in use.
    pub fn log_std_bounds(&self) -> (f32, f32) {
        (self.log_std_min, self.log_std_max)
    }

    /// Sets the log-std clamp bounds (the blob records them; SPEC default −20, 2).
    pub fn set_log_std_bounds(&mut self, min: f32, max: f32) {
        self.log_std_min = min;
        self.log_std_max = max;
    }

    /// Overwrites every parameter from `next`, called once per value in the blob's flat order
    /// (W1, b1, W2, b2, W_mean, b_mean, W_logstd, b_logstd; weights `[out][in]` row-major).
    pub(crate) fn fill_in_blob_order(&mut self, mut next: impl FnMut() -> f32) {
        for j in 0..H1 {
            for i in 0..OBS {
                self.w1_t[i][j] = next();
            }
        }
        self.b1.iter_mut().for_each(|b| *b = next());
        for j in 0..H2 {
            for i in 0..H1 {
                self.w2_t[i][j] = next();
            }
        }
        self.b2.iter_mut().for_each(|b| *b = next());
        self.w_mean.iter_mut().flatten().for_each(|w| *w = next());
        self.b_mean.iter_mut().for_each(|b| *b = next());
        self.w_log_std
            .iter_mut()
            .flatten()
            .for_each(|w| *w = next());
        self.b_log_std.iter_mut().for_each(|b| *b = next());
    }

    /// Loads the weights from a flat slice in the blob/PyTorch order (what the trainer exports).
    pub fn load_flat(&mut self, flat: &[f32]) -> Result<(), FlatLengthError> {
        if flat.len() != Self::PARAM_COUNT {
            return Err(FlatLengthError {
                expected: Self::PARAM_COUNT,
                found: flat.len(),
            });
        }
        let mut values = flat.iter();
        // The length check above guarantees `next` never runs dry.
        self.fill_in_blob_order(|| values.next().copied().unwrap_or(0.0));
        Ok(())
    }

    /// Writes the weights to `out` in the blob/PyTorch order; the inverse of [`Actor::load_flat`].
    pub fn write_flat(&self, out: &mut [f32]) -> Result<(), FlatLengthError> {
        if out.len() != Self::PARAM_COUNT {
            return Err(FlatLengthError {
                expected: Self::PARAM_COUNT,
                found: out.len(),
            });
        }
        let mut slots = out.iter_mut();
        let mut put = |v: f32| {
            if let Some(slot) = slots.next() {
                *slot = v;
            }
        };
        for j in 0..H1 {
            for i in 0..OBS {
                put(self.w1_t[i][j]);
            }
        }
        self.b1.iter().for_each(|&b| put(b));
        for j in 0..H2 {
            for i in 0..H1 {
                put(self.w2_t[i][j]);
            }
        }
        self.b2.iter().for_each(|&b| put(b));
        self.w_mean.iter().flatten().for_each(|&w| put(w));
        self.b_mean.iter().for_each(|&b| put(b));
        self.w_log_std.iter().flatten().for_each(|&w| put(w));
        self.b_log_std.iter().for_each(|&b| put(b));
        Ok(())
    }

    /// The two hidden layers; the result is the post-ReLU layer-2 activation.
    fn hidden(&self, obs: &[f32; OBS]) -> [f32; H2] {
        let mut h1 = self.b1;
        axpy_layer(&self.w1_t, obs, &mut h1);
        relu(&mut h1);
        let mut h2 = self.b2;
        axpy_layer(&self.w2_t, &h1, &mut h2);
        relu(&mut h2);
        h2
    }
}

impl<const OBS: usize, const H1: usize, const H2: usize, const ACT: usize> Policy<OBS, ACT>
    for Actor<OBS, H1, H2, ACT>
{
    fn mean(&self, obs: &[f32; OBS]) -> [f32; ACT] {
        let h2 = self.hidden(obs);
        core::array::from_fn(|d| self.b_mean[d] + dot(&self.w_mean[d], &h2))
    }

    fn heads(&self, obs: &[f32; OBS]) -> Heads<ACT> {
        let h2 = self.hidden(obs);
        Heads {
            mean: core::array::from_fn(|d| self.b_mean[d] + dot(&self.w_mean[d], &h2)),
            log_std: core::array::from_fn(|d| {
                (self.b_log_std[d] + dot(&self.w_log_std[d], &h2))
                    .clamp(self.log_std_min, self.log_std_max)
            }),
        }
    }
}

/// `out += Wᵀx` with W stored input-major: each input adds a scaled row to all outputs. The
/// outputs are contiguous and independent, so LLVM vectorises the inner loop.
///
/// Two refinements, both measured by the `bench_actor` example:
/// * after a ReLU about half the inputs are exactly zero, and skipping them halves the work
///   (their indices are gathered first; `[u16; IN]` is 256 bytes for IN = 128);
/// * the remaining inputs are taken four at a time, so each output is loaded and stored once
///   per four rows instead of once per row (the 128 outputs do not fit in registers).
fn axpy_layer<const IN: usize, const OUT: usize>(
    w_t: &[[f32; OUT]; IN],
    x: &[f32; IN],
    out: &mut [f32; OUT],
) {
    let mut active = [0u16; IN];
    let mut n_active = 0;
    for (i, &xi) in x.iter().enumerate() {
        // NaN is not zero, so it still propagates to the output.
        if xi != 0.0 {
            active[n_active] = i as u16;
            n_active += 1;
        }
    }
    let mut quads = active[..n_active].chunks_exact(4);
    for q in &mut quads {
        let (i0, i1, i2, i3) = (q[0] as usize, q[1] as usize, q[2] as usize, q[3] as usize);
        let (x0, x1, x2, x3) = (x[i0], x[i1], x[i2], x[i3]);
        let (r0, r1, r2, r3) = (&w_t[i0], &w_t[i1], &w_t[i2], &w_t[i3]);
        for j in 0..OUT {
            out[j] += x0 * r0[j] + x1 * r1[j] + x2 * r2[j] + x3 * r3[j];
        }
    }
    for &i in quads.remainder() {
        let (xi, row) = (x[i as usize], &w_t[i as usize]);
        for (o, &w) in out.iter_mut().zip(row) {
            *o += xi * w;
        }
    }
}

fn relu<const N: usize>(x: &mut [f32; N]) {
    x.iter_mut().for_each(|v| *v = v.max(0.0));
}

/// Dot product with eight independent accumulators, so the additions need not wait on one
/// another and LLVM can keep them in one vector register.
pub(crate) fn dot(w: &[f32], x: &[f32]) -> f32 {
    let mut acc = [0.0f32; 8];
    let w_chunks = w.chunks_exact(8);
    let x_chunks = x.chunks_exact(8);
    let (w_tail, x_tail) = (w_chunks.remainder(), x_chunks.remainder());
    for (wc, xc) in w_chunks.zip(x_chunks) {
        for k in 0..8 {
            acc[k] += wc[k] * xc[k];
        }
    }
    let mut total = acc.iter().sum::<f32>();
    for (&wi, &xi) in w_tail.iter().zip(x_tail) {
        total += wi * xi;
    }
    total
}

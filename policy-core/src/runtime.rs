//! An actor whose layer sizes are run-time values: whatever `obs → h1 → h2 → act` the blob
//! declares, up to const-generic maxima, read in place from the blob's bytes.
//!
//! The const-generic [`crate::Actor`] and [`crate::blob::ActorView`] need the sizes at compile
//! time, so firmware built for 128-wide layers refuses a blob trained with 64 (or 256). A
//! [`RuntimeActor`] is built from any valid blob whose sizes are within its maxima; the maxima
//! only size its stack buffers (two hidden activations, the list of nonzero inputs and the
//! heads), so a firmware image picks them once for the largest network it must run.
//!
//! Its weights stay in the blob bytes (`B: AsRef<[u8]>`: a `&[u8]` in flash, or an owned
//! buffer on a host), so it needs no heap, no copy and no `unsafe`.
//!
//! It reproduces the const-generic actors bit for bit: [`SumOrder::Owned`] sums every dot product
//! in the order of [`crate::Actor`] (the order firmware-sim has always run), [`SumOrder::View`]
//! in the order of [`crate::blob::ActorView`] (the MCU's); the tests compare both on random blobs
//! of several sizes.
//!
//! # Memory
//! Stack per action: `4·2·MAX_HIDDEN` bytes of activations, `2·(MAX_IN + MAX_HIDDEN)` of
//! nonzero-input indices (the owned order's; reserved in either order) and `4·2·MAX_ACT` of
//! heads: with the defaults (256, 256, 8) about 3.1 KiB, which a Cortex-M4 with 128 KiB of SRAM
//! affords. Weights: none beyond the blob itself (an 18-256-256-2 network is 71,684 weights,
//! 280 KiB of flash; the paper's 18-128-128-2 is 19,460, 76 KiB). Smaller maxima
//! (`RuntimeActor<&[u8], 32, 128, 2>`) shrink the stack for a smaller part.

use rand_core::RngCore;

use crate::actor::squash_dim;
use crate::blob::{parse, read_f32, BlobMeta, LayerSizes, SelfTestReport};
use crate::error::{BlobError, SelfTestError, ShapeError};
use crate::normal::standard_normal;

/// Default largest observation a [`RuntimeActor`] accepts.
pub const MAX_OBS: usize = 256;
/// Default largest hidden width (each of h1 and h2) a [`RuntimeActor`] accepts.
pub const MAX_HIDDEN: usize = 256;
/// Default largest action size a [`RuntimeActor`] accepts.
pub const MAX_ACT: usize = 8;

/// Which const-generic actor's summation order to reproduce.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SumOrder {
    /// [`crate::Actor`]'s: each hidden unit starts from its bias and adds the nonzero inputs
    /// four at a time (`((x0·w0 + x1·w1) + x2·w2) + x3·w3`), the rest one by one; each head is
    /// its bias plus an eight-accumulator dot product.
    Owned,
    /// [`crate::blob::ActorView`]'s: input `i` of a row goes to accumulator `i % 8` (each from
    /// +0, in input order), the eight accumulators are added in lane order, then the `in % 8`
    /// tail inputs, then the bias.
    View,
}

/// A validated blob run as an actor with run-time layer sizes. `MAX_IN`, `MAX_H` and `MAX_A`
/// bound the observation, each hidden width and the action; a blob with a larger layer is
/// refused at construction ([`BlobError::LayerTooLarge`]).
#[derive(Clone)]
pub struct RuntimeActor<
    B,
    const MAX_IN: usize = MAX_OBS,
    const MAX_H: usize = MAX_HIDDEN,
    const MAX_A: usize = MAX_ACT,
> {
    blob: B,
    meta: BlobMeta,
    order: SumOrder,
    /// Byte offset of each weight section in the blob, in `FORMAT.md` order.
    layout: Layout,
}

/// Byte offsets of the sections of a validated blob.
#[derive(Clone, Copy, Debug)]
struct Layout {
    w1: usize,
    b1: usize,
    w2: usize,
    b2: usize,
    w_mean: usize,
    b_mean: usize,
    w_log_std: usize,
    b_log_std: usize,
    golden: usize,
    golden_count: usize,
}

impl Layout {
    fn of(header_len: usize, s: LayerSizes, golden_count: usize) -> Self {
        let (obs, h1, h2, act) = (
            usize::from(s.obs),
            usize::from(s.h1),
            usize::from(s.h2),
            usize::from(s.act),
        );
        // Sizes are bounded by the maxima here and the blob's length was checked, so no sum
        // overflows.
        let w1 = header_len;
        let b1 = w1 + 4 * h1 * obs;
        let w2 = b1 + 4 * h1;
        let b2 = w2 + 4 * h2 * h1;
        let w_mean = b2 + 4 * h2;
        let b_mean = w_mean + 4 * act * h2;
        let w_log_std = b_mean + 4 * act;
        let b_log_std = w_log_std + 4 * act * h2;
        Layout {
            w1,
            b1,
            w2,
            b2,
            w_mean,
            b_mean,
            w_log_std,
            b_log_std,
            golden: b_log_std + 4 * act,
            golden_count,
        }
    }
}

impl<B, const MAX_IN: usize, const MAX_H: usize, const MAX_A: usize> core::fmt::Debug
    for RuntimeActor<B, MAX_IN, MAX_H, MAX_A>
{
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("RuntimeActor")
            .field("sizes", &self.meta.sizes)
            .field("order", &self.order)
            .field("maxima", &[MAX_IN, MAX_H, MAX_A])
            .finish_non_exhaustive()
    }
}

/// One layer as blob bytes: `rows × cols` weights `[out][in]` and `rows` biases.
#[derive(Clone, Copy)]
struct Layer<'a> {
    w: &'a [u8],
    b: &'a [u8],
    cols: usize,
}

impl<'a> Layer<'a> {
    fn row(&self, j: usize) -> &'a [u8] {
        &self.w[4 * j * self.cols..4 * (j + 1) * self.cols]
    }
    fn bias(&self, j: usize) -> f32 {
        read_f32(&self.b[4 * j..4 * j + 4])
    }
}

/// `w·x` of one row, eight accumulators summed with `Iterator::sum`, then the tail: the order of
/// [`crate::actor::dot`].
fn dot_owned(row: &[u8], x: &[f32]) -> f32 {
    let mut acc = [0.0f32; 8];
    let w_chunks = row.chunks_exact(32);
    let x_chunks = x.chunks_exact(8);
    let (w_tail, x_tail) = (w_chunks.remainder(), x_chunks.remainder());
    for (wc, xc) in w_chunks.zip(x_chunks) {
        for k in 0..8 {
            acc[k] += read_f32(&wc[4 * k..4 * k + 4]) * xc[k];
        }
    }
    let mut total = acc.iter().sum::<f32>();
    for (w, &xi) in w_tail.chunks_exact(4).zip(x_tail) {
        total += read_f32(w) * xi;
    }
    total
}

/// `w·x` of one row in the view's order (see [`SumOrder::View`]), without the bias.
fn dot_view(row: &[u8], x: &[f32]) -> f32 {
    let chunks = x.len() / 8;
    let mut acc = [0.0f32; 8];
    for c in 0..chunks {
        for (k, a) in acc.iter_mut().enumerate() {
            let i = 8 * c + k;
            *a += read_f32(&row[4 * i..4 * i + 4]) * x[i];
        }
    }
    let mut total = acc[0];
    for a in &acc[1..] {
        total += *a;
    }
    for i in chunks * 8..x.len() {
        total += read_f32(&row[4 * i..4 * i + 4]) * x[i];
    }
    total
}

/// `out[j] = b[j] + W[j]·x`, summed in `order`, ReLU'd when `relu`. In the owned order the
/// hidden layers skip zero inputs exactly as [`crate::Actor`] does (the skipping is part of its
/// grouping into fours, so it changes bits); `active` is scratch for their indices.
fn dense(
    order: SumOrder,
    layer: Layer<'_>,
    x: &[f32],
    out: &mut [f32],
    active: &mut [u16],
    relu: bool,
) {
    match order {
        SumOrder::Owned if relu => {
            let mut n_active = 0;
            for (i, &xi) in x.iter().enumerate() {
                // NaN is not zero, so it still propagates to the output, as in Actor.
                if xi != 0.0 {
                    active[n_active] = i as u16;
                    n_active += 1;
                }
            }
            let active = &active[..n_active];
            for (j, o) in out.iter_mut().enumerate() {
                let row = layer.row(j);
                let w = |i: u16| read_f32(&row[4 * i as usize..4 * i as usize + 4]);
                let mut acc = layer.bias(j);
                let mut quads = active.chunks_exact(4);
                for q in &mut quads {
                    let (i0, i1, i2, i3) = (q[0], q[1], q[2], q[3]);
                    acc += x[i0 as usize] * w(i0)
                        + x[i1 as usize] * w(i1)
                        + x[i2 as usize] * w(i2)
                        + x[i3 as usize] * w(i3);
                }
                for &i in quads.remainder() {
                    acc += x[i as usize] * w(i);
                }
                *o = acc.max(0.0);
            }
        }
        SumOrder::Owned => {
            for (j, o) in out.iter_mut().enumerate() {
                *o = layer.bias(j) + dot_owned(layer.row(j), x);
            }
        }
        SumOrder::View => {
            for (j, o) in out.iter_mut().enumerate() {
                let v = layer.bias(j) + dot_view(layer.row(j), x);
                // The view's ReLU: `v > 0 ? v : 0` (NaN → 0), see blob::relu_mask.
                *o = if !relu || v > 0.0 { v } else { 0.0 };
            }
        }
    }
}

impl<B: AsRef<[u8]>, const MAX_IN: usize, const MAX_H: usize, const MAX_A: usize>
    RuntimeActor<B, MAX_IN, MAX_H, MAX_A>
{
    /// Validates `blob` completely (as [`crate::blob::inspect`]) and checks its sizes against
    /// the maxima; the actor then reads its weights from `blob` in place.
    pub fn new(blob: B, order: SumOrder) -> Result<Self, BlobError> {
        let parsed = parse(blob.as_ref())?;
        let meta = parsed.meta;
        for (field, size, max) in [
            ("obs", meta.sizes.obs, MAX_IN),
            ("h1", meta.sizes.h1, MAX_H),
            ("h2", meta.sizes.h2, MAX_H),
            ("act", meta.sizes.act, MAX_A),
        ] {
            // The owned order indexes inputs with u16 (any stored size fits).
            if usize::from(size) > max {
                return Err(BlobError::LayerTooLarge {
                    field,
                    size: usize::from(size),
                    max,
                });
            }
        }
        let pair_bytes = 4 * (usize::from(meta.sizes.obs) + usize::from(meta.sizes.act));
        let golden_count = parsed.golden.len() / pair_bytes.max(1);
        let layout = Layout::of(parsed.header_len, meta.sizes, golden_count);
        Ok(RuntimeActor {
            blob,
            meta,
            order,
            layout,
        })
    }

    /// The blob's metadata.
    pub fn meta(&self) -> &BlobMeta {
        &self.meta
    }

    /// The layer sizes.
    pub fn sizes(&self) -> LayerSizes {
        self.meta.sizes
    }

    /// Observation length.
    pub fn obs_dim(&self) -> usize {
        usize::from(self.meta.sizes.obs)
    }

    /// Action length.
    pub fn act_dim(&self) -> usize {
        usize::from(self.meta.sizes.act)
    }

    /// The summation order in use.
    pub fn order(&self) -> SumOrder {
        self.order
    }

    /// The blob bytes the actor reads.
    pub fn blob(&self) -> &[u8] {
        self.blob.as_ref()
    }

    /// Golden pairs in the blob.
    pub fn golden_count(&self) -> usize {
        self.layout.golden_count
    }

    fn section(&self, at: usize, floats: usize) -> &[u8] {
        // The layout was computed from a validated blob of these sizes, so this is in range;
        // an empty slice (never reached) would make every read below a no-op, not a panic.
        self.blob
            .as_ref()
            .get(at..at + 4 * floats)
            .unwrap_or_default()
    }

    fn layer(&self, (w, b): (usize, usize), rows: usize, cols: usize) -> Layer<'_> {
        Layer {
            w: self.section(w, rows * cols),
            b: self.section(b, rows),
            cols,
        }
    }

    /// Golden pair `k` into `obs` (length obs) and `action` (length act); `None` if there is no
    /// such pair or the buffers have the wrong lengths.
    pub fn golden(&self, k: usize, obs: &mut [f32], action: &mut [f32]) -> Option<()> {
        let (n_obs, n_act) = (self.obs_dim(), self.act_dim());
        if k >= self.layout.golden_count || obs.len() != n_obs || action.len() != n_act {
            return None;
        }
        let pair = self.section(self.layout.golden + 4 * k * (n_obs + n_act), n_obs + n_act);
        let mut values = pair.chunks_exact(4).map(read_f32);
        obs.iter_mut()
            .chain(action.iter_mut())
            .for_each(|v| *v = values.next().unwrap_or(f32::NAN));
        Some(())
    }

    fn check(&self, what: &'static str, expected: usize, found: usize) -> Result<(), ShapeError> {
        if expected == found {
            Ok(())
        } else {
            Err(ShapeError {
                what,
                expected,
                found,
            })
        }
    }

    /// The post-ReLU second hidden layer for `obs` into `h2` (length h2).
    fn hidden(&self, obs: &[f32], h2: &mut [f32]) {
        let s = self.meta.sizes;
        let (n_obs, n1, n2) = (usize::from(s.obs), usize::from(s.h1), usize::from(s.h2));
        let l = &self.layout;
        let mut h1 = [0.0f32; MAX_H];
        let h1 = &mut h1[..n1];
        // Scratch for the owned order's lists of nonzero inputs, one per layer width bound.
        let (mut obs_active, mut h1_active) = ([0u16; MAX_IN], [0u16; MAX_H]);
        dense(
            self.order,
            self.layer((l.w1, l.b1), n1, n_obs),
            obs,
            h1,
            &mut obs_active[..n_obs],
            true,
        );
        dense(
            self.order,
            self.layer((l.w2, l.b2), n2, n1),
            h1,
            h2,
            &mut h1_active[..n1],
            true,
        );
    }

    /// The mean head μ(obs) into `mean` (both of the blob's lengths).
    pub fn mean(&self, obs: &[f32], mean: &mut [f32]) -> Result<(), ShapeError> {
        self.check("observation", self.obs_dim(), obs.len())?;
        self.check("mean", self.act_dim(), mean.len())?;
        let (n2, act) = (usize::from(self.meta.sizes.h2), self.act_dim());
        let mut h2 = [0.0f32; MAX_H];
        let h2 = &mut h2[..n2];
        self.hidden(obs, h2);
        let l = &self.layout;
        dense(
            self.order,
            self.layer((l.w_mean, l.b_mean), act, n2),
            h2,
            mean,
            &mut [],
            false,
        );
        Ok(())
    }

    /// Both heads: μ into `mean` and the clamped log σ into `log_std`.
    pub fn heads(
        &self,
        obs: &[f32],
        mean: &mut [f32],
        log_std: &mut [f32],
    ) -> Result<(), ShapeError> {
        self.check("observation", self.obs_dim(), obs.len())?;
        self.check("mean", self.act_dim(), mean.len())?;
        self.check("log_std", self.act_dim(), log_std.len())?;
        let (n2, act) = (usize::from(self.meta.sizes.h2), self.act_dim());
        let mut h2 = [0.0f32; MAX_H];
        let h2 = &mut h2[..n2];
        self.hidden(obs, h2);
        let l = &self.layout;
        dense(
            self.order,
            self.layer((l.w_mean, l.b_mean), act, n2),
            h2,
            mean,
            &mut [],
            false,
        );
        dense(
            self.order,
            self.layer((l.w_log_std, l.b_log_std), act, n2),
            h2,
            log_std,
            &mut [],
            false,
        );
        let (min, max) = (self.meta.log_std_min, self.meta.log_std_max);
        log_std.iter_mut().for_each(|v| *v = v.clamp(min, max));
        Ok(())
    }

    /// The deterministic action tanh(μ(obs)) into `action`.
    pub fn act(&self, obs: &[f32], action: &mut [f32]) -> Result<(), ShapeError> {
        self.mean(obs, action)?;
        action.iter_mut().for_each(|a| *a = libm::tanhf(*a));
        Ok(())
    }

    /// The stochastic action tanh(μ + σ·ε) for a given standard-normal `eps` into `action`;
    /// returns log π(a|o), as [`crate::Policy::act_with_eps`].
    pub fn act_with_eps(
        &self,
        obs: &[f32],
        eps: &[f32],
        action: &mut [f32],
    ) -> Result<f32, ShapeError> {
        let act = self.act_dim();
        self.check("eps", act, eps.len())?;
        self.check("action", act, action.len())?;
        let (mut mean, mut log_std) = ([0.0f32; MAX_A], [0.0f32; MAX_A]);
        self.heads(obs, &mut mean[..act], &mut log_std[..act])?;
        let mut log_prob = 0.0;
        for d in 0..act {
            let (_, a, term) = squash_dim(mean[d], log_std[d], eps[d]);
            action[d] = a;
            log_prob += term;
        }
        Ok(log_prob)
    }

    /// The stochastic action with ε ~ N(0, I) drawn from `rng` (act normals in dimension
    /// order, as [`crate::Policy::sample`]); returns log π(a|o).
    pub fn sample<R: RngCore + ?Sized>(
        &self,
        obs: &[f32],
        rng: &mut R,
        action: &mut [f32],
    ) -> Result<f32, ShapeError> {
        let act = self.act_dim();
        self.check("action", act, action.len())?;
        let mut eps = [0.0f32; MAX_A];
        eps[..act]
            .iter_mut()
            .for_each(|e| *e = standard_normal(rng));
        self.act_with_eps(obs, &eps[..act], action)
    }

    /// The boot self-test on the blob's own golden pairs, as [`crate::blob::self_test`]: fails
    /// on the first pair whose largest action error exceeds `tolerance` or is NaN.
    pub fn self_test(&self, tolerance: f32) -> Result<SelfTestReport, SelfTestError> {
        let (n_obs, act) = (self.obs_dim(), self.act_dim());
        let mut worst = 0.0f32;
        for pair in 0..self.layout.golden_count {
            let (mut obs, mut want, mut got) = ([0.0f32; MAX_IN], [0.0f32; MAX_A], [0.0f32; MAX_A]);
            let fail = SelfTestError {
                pair,
                max_abs_error: f32::NAN,
                tolerance,
            };
            self.golden(pair, &mut obs[..n_obs], &mut want[..act])
                .ok_or(fail)?;
            self.act(&obs[..n_obs], &mut got[..act]).map_err(|_| fail)?;
            let mut err = 0.0f32;
            for (a, b) in got[..act].iter().zip(&want[..act]) {
                let e = libm::fabsf(a - b);
                // NaN must fail, so it is propagated instead of being lost by max().
                err = if e.is_nan() || err.is_nan() {
                    f32::NAN
                } else {
                    err.max(e)
                };
            }
            if err.is_nan() || err > tolerance {
                return Err(SelfTestError {
                    max_abs_error: err,
                    ..fail
                });
            }
            worst = worst.max(err);
        }
        Ok(SelfTestReport {
            pairs: self.layout.golden_count,
            max_abs_error: worst,
        })
    }

    /// The weights in blob order (W1, b1, W2, b2, W_mean, b_mean, W_logstd, b_logstd) into
    /// `out`, which must have exactly [`LayerSizes::param_count`] values.
    pub fn write_flat(&self, out: &mut [f32]) -> Result<(), ShapeError> {
        let count = self.meta.sizes.param_count();
        self.check("flat weights", count, out.len())?;
        let weights = self.section(self.layout.w1, count);
        out.iter_mut()
            .zip(weights.chunks_exact(4))
            .for_each(|(o, w)| *o = read_f32(w));
        Ok(())
    }
}

//! Transition storage and batch sampling (SPEC §5 "Batch sampling", §7).
//!
//! [`ReplayBuffer`] is a fixed-capacity FIFO of joint transitions `(o, a, r, o', done)` in flat
//! f32 arrays (no per-row allocation). It serves as the real buffer B_env and, for MAMBPO, as the
//! model buffer B_model (cleared and refilled every env step).
//!
//! [`sample_batch`] builds one actor-critic batch: `batch − real_rows` rows from the *AC source*
//! and then `real_rows` rows from B_env, each uniform with replacement. The AC source is anything
//! implementing [`TransitionSource`]: B_env itself for MASAC (so every row is real), B_model for
//! MAMBPO. Rows are copied into a preallocated [`Batch`] so the hot path does not allocate.

use crate::rng::Draws;
use serde::{Deserialize, Serialize};

/// Row dimensions of a joint transition.
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq, Eq)]
pub struct RowDims {
    /// Joint observation length (N × per-agent observation).
    pub obs: usize,
    /// Joint action length (N × per-agent action).
    pub act: usize,
}

impl RowDims {
    /// The joint row of `n_agents` agents with `obs_dim` observations and `act_dim` actions each.
    pub fn joint(n_agents: usize, obs_dim: usize, act_dim: usize) -> Self {
        Self {
            obs: n_agents * obs_dim,
            act: n_agents * act_dim,
        }
    }
}

/// A store of transitions that batches can be drawn from (shared by the threads that fill a
/// gradient step's batches).
pub trait TransitionSource: Sync {
    /// Number of rows that can be sampled.
    fn len(&self) -> usize;
    /// Whether no row can be sampled.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Copies row `idx` (< `len()`) into row `row` of `batch`.
    fn copy_row(&self, idx: usize, batch: &mut Batch, row: usize);
    /// Copies the observation and action of row `idx` into row `row` of `batch`; the rest of
    /// that batch row is unspecified. For batches whose consumer reads `(o, a)` only.
    fn copy_obs_act(&self, idx: usize, batch: &mut Batch, row: usize) {
        self.copy_row(idx, batch, row);
    }
    /// Asks the CPU to start loading row `idx` (< `len()`) into its caches; a hint with no
    /// effect on any value.
    fn prefetch(&self, _idx: usize) {}
}

/// Rows ahead that [`fill_batch`] prefetches: the batch rows are scattered over buffers of
/// several MB, and each copy waited on its own cache misses (about 210 ns per row).
const PREFETCH_AHEAD: usize = 8;

/// What the consumer of a batch reads: the critic regression needs whole transitions; the actor
/// and α updates read only the observations and actions (SPEC §5 steps 2–3).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Needs {
    /// `(o, a, r, o', done)`.
    Transition,
    /// `(o, a)`; the batch's `rew`, `next_obs` and `done` of AC rows are left unspecified.
    ObsAct,
}

/// Fixed-capacity FIFO of joint transitions.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct ReplayBuffer {
    dims: RowDims,
    capacity: usize,
    /// Rows currently held (≤ capacity).
    len: usize,
    /// Slot the next push writes (the oldest row once full).
    next: usize,
    obs: Vec<f32>,
    act: Vec<f32>,
    rew: Vec<f32>,
    next_obs: Vec<f32>,
    done: Vec<f32>,
}

impl ReplayBuffer {
    /// An empty buffer; all storage is allocated here, once.
    pub fn new(dims: RowDims, capacity: usize) -> Self {
        Self {
            dims,
            capacity,
            len: 0,
            next: 0,
            obs: vec![0.0; capacity * dims.obs],
            act: vec![0.0; capacity * dims.act],
            rew: vec![0.0; capacity],
            next_obs: vec![0.0; capacity * dims.obs],
            done: vec![0.0; capacity],
        }
    }

    /// Row dimensions.
    pub fn dims(&self) -> RowDims {
        self.dims
    }

    /// Maximum rows held.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Empties the buffer and hands out its first `n` rows (≤ capacity) to be written, in
    /// storage order: afterwards it holds exactly those `n` rows, as if they had been pushed one
    /// by one after [`ReplayBuffer::clear`]. For writing a whole buffer from parallel tasks.
    ///
    /// # Panics
    /// If `n` exceeds the capacity.
    pub fn refill(&mut self, n: usize) -> RowsMut<'_> {
        assert!(
            n <= self.capacity,
            "refill: {n} rows > capacity {}",
            self.capacity
        );
        let (o, a) = (self.dims.obs, self.dims.act);
        self.len = n;
        self.next = n % self.capacity.max(1);
        RowsMut {
            obs: &mut self.obs[..n * o],
            act: &mut self.act[..n * a],
            rew: &mut self.rew[..n],
            next_obs: &mut self.next_obs[..n * o],
            done: &mut self.done[..n],
        }
    }

    /// Appends a transition, overwriting the oldest once full.
    pub fn push(&mut self, obs: &[f32], act: &[f32], rew: f32, next_obs: &[f32], done: f32) {
        let (o, a) = (self.dims.obs, self.dims.act);
        debug_assert!(obs.len() == o && next_obs.len() == o && act.len() == a);
        let s = self.next;
        self.obs[s * o..(s + 1) * o].copy_from_slice(obs);
        self.act[s * a..(s + 1) * a].copy_from_slice(act);
        self.rew[s] = rew;
        self.next_obs[s * o..(s + 1) * o].copy_from_slice(next_obs);
        self.done[s] = done;
        self.next = (s + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
    }

    /// Empties the buffer without freeing storage (B_model is refilled every env step).
    pub fn clear(&mut self) {
        self.len = 0;
        self.next = 0;
    }

    /// Observation of row `idx` in storage order (slot index, not age).
    pub fn obs_row(&self, idx: usize) -> &[f32] {
        &self.obs[idx * self.dims.obs..(idx + 1) * self.dims.obs]
    }

    /// Reward of slot `idx`.
    pub fn reward(&self, idx: usize) -> f32 {
        self.rew[idx]
    }

    /// Whether the stored data has the given row shape (checkpoint consistency).
    pub fn fits(&self) -> bool {
        let RowDims { obs, act } = self.dims;
        self.len <= self.capacity
            && self.next < self.capacity.max(1)
            && self.obs.len() == self.capacity * obs
            && self.next_obs.len() == self.capacity * obs
            && self.act.len() == self.capacity * act
            && self.rew.len() == self.capacity
            && self.done.len() == self.capacity
    }
}

impl TransitionSource for ReplayBuffer {
    fn len(&self) -> usize {
        self.len
    }

    fn prefetch(&self, idx: usize) {
        let (o, a) = (self.dims.obs, self.dims.act);
        crate::kernels::simd::prefetch_slice(&self.obs[idx * o..(idx + 1) * o]);
        crate::kernels::simd::prefetch_slice(&self.next_obs[idx * o..(idx + 1) * o]);
        crate::kernels::simd::prefetch_slice(&self.act[idx * a..(idx + 1) * a]);
        crate::kernels::simd::prefetch_slice(&self.rew[idx..idx + 1]);
        crate::kernels::simd::prefetch_slice(&self.done[idx..idx + 1]);
    }

    fn copy_row(&self, idx: usize, batch: &mut Batch, row: usize) {
        let (o, a) = (self.dims.obs, self.dims.act);
        batch.obs[row * o..(row + 1) * o].copy_from_slice(&self.obs[idx * o..(idx + 1) * o]);
        batch.act[row * a..(row + 1) * a].copy_from_slice(&self.act[idx * a..(idx + 1) * a]);
        batch.rew[row] = self.rew[idx];
        batch.next_obs[row * o..(row + 1) * o]
            .copy_from_slice(&self.next_obs[idx * o..(idx + 1) * o]);
        batch.done[row] = self.done[idx];
    }
}

/// The first rows of a [`ReplayBuffer`], writable ([`ReplayBuffer::refill`]), row-major.
#[derive(Debug)]
pub struct RowsMut<'a> {
    /// Joint observations, `rows × obs`.
    pub obs: &'a mut [f32],
    /// Joint actions, `rows × act`.
    pub act: &'a mut [f32],
    /// Rewards.
    pub rew: &'a mut [f32],
    /// Joint successor observations, `rows × obs`.
    pub next_obs: &'a mut [f32],
    /// Done flags (1.0 or 0.0).
    pub done: &'a mut [f32],
}

/// A preallocated batch of joint transitions, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Batch {
    /// Row dimensions.
    pub dims: RowDims,
    /// Rows.
    pub rows: usize,
    /// `rows × dims.obs`.
    pub obs: Vec<f32>,
    /// `rows × dims.act`.
    pub act: Vec<f32>,
    /// `rows`.
    pub rew: Vec<f32>,
    /// `rows × dims.obs`.
    pub next_obs: Vec<f32>,
    /// `rows`.
    pub done: Vec<f32>,
}

impl Batch {
    /// A zeroed batch of `rows` rows.
    pub fn new(dims: RowDims, rows: usize) -> Self {
        Self {
            dims,
            rows,
            obs: vec![0.0; rows * dims.obs],
            act: vec![0.0; rows * dims.act],
            rew: vec![0.0; rows],
            next_obs: vec![0.0; rows * dims.obs],
            done: vec![0.0; rows],
        }
    }
}

/// Fills `out` with `out.rows − real_rows` rows from `ac` followed by `real_rows` rows from
/// `real`, all uniform with replacement, drawing indices from `rng` in that order. `needs` says
/// what of the AC rows is read (the draws are the same either way).
///
/// Both sources must be non-empty (the schedule only samples once B_env holds a batch).
pub fn sample_batch<D: Draws + ?Sized>(
    ac: &dyn TransitionSource,
    real: &ReplayBuffer,
    real_rows: usize,
    rng: &mut D,
    out: &mut Batch,
    needs: Needs,
) {
    let mut idx = Vec::with_capacity(out.rows);
    draw_batch_rows(ac.len(), real.len(), real_rows, out.rows, rng, &mut idx);
    fill_batch(ac, real, real_rows, &idx, out, needs);
}

/// The row draws of [`sample_batch`] alone (`rows − real_rows` AC indices, then `real_rows`
/// real ones, into `idx`), so that the copies can run elsewhere ([`fill_batch`]).
pub fn draw_batch_rows<D: Draws + ?Sized>(
    n_ac: usize,
    n_real: usize,
    real_rows: usize,
    rows: usize,
    rng: &mut D,
    idx: &mut Vec<usize>,
) {
    assert!(n_ac > 0 && n_real > 0, "sample_batch from an empty buffer");
    idx.clear();
    idx.extend((0..rows - real_rows).map(|_| rng.index(n_ac)));
    idx.extend((0..real_rows).map(|_| rng.index(n_real)));
}

/// The copies of [`sample_batch`] for the draws `idx` of [`draw_batch_rows`] (one per row of
/// `out`): the first `out.rows − real_rows` from `ac`, the rest from `real`.
pub fn fill_batch(
    ac: &dyn TransitionSource,
    real: &ReplayBuffer,
    real_rows: usize,
    idx: &[usize],
    out: &mut Batch,
    needs: Needs,
) {
    assert_eq!(idx.len(), out.rows, "fill_batch: one draw per batch row");
    let ac_rows = out.rows - real_rows;
    for (row, &i) in idx.iter().enumerate() {
        if let Some(&ahead) = idx.get(row + PREFETCH_AHEAD) {
            if row + PREFETCH_AHEAD < ac_rows {
                ac.prefetch(ahead);
            } else {
                real.prefetch(ahead);
            }
        }
        if row < ac_rows {
            match needs {
                Needs::Transition => ac.copy_row(i, out, row),
                Needs::ObsAct => ac.copy_obs_act(i, out, row),
            }
        } else {
            real.copy_row(i, out, row);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{stream_rng, Stream};

    const DIMS: RowDims = RowDims { obs: 2, act: 1 };

    fn push_tagged(buf: &mut ReplayBuffer, tag: f32) {
        buf.push(&[tag, tag], &[tag], tag, &[tag + 0.5, tag + 0.5], 0.0);
    }

    #[test]
    fn fifo_overwrites_oldest() {
        let mut buf = ReplayBuffer::new(DIMS, 3);
        for t in 0..5 {
            push_tagged(&mut buf, t as f32);
        }
        assert_eq!(buf.len(), 3);
        // Rows 0 and 1 were evicted; 2, 3, 4 remain (slots hold 3, 4, 2).
        let mut held: Vec<f32> = (0..3).map(|i| buf.reward(i)).collect();
        held.sort_by(f32::total_cmp);
        assert_eq!(held, vec![2.0, 3.0, 4.0]);
        assert_eq!(buf.reward(0), 3.0);
        // The next push replaces the oldest (2.0, in slot 2).
        push_tagged(&mut buf, 5.0);
        assert_eq!(buf.reward(2), 5.0);
        buf.clear();
        assert!(buf.is_empty());
    }

    /// Writing `n` rows through `refill` leaves the buffer as clearing it and pushing the same
    /// rows would, the next push included.
    #[test]
    fn refill_equals_clear_and_push() {
        for n in [0usize, 2, 3] {
            let mut pushed = ReplayBuffer::new(DIMS, 3);
            let mut refilled = pushed.clone();
            for t in 0..4 {
                push_tagged(&mut pushed, 10.0 + t as f32);
                push_tagged(&mut refilled, 10.0 + t as f32);
            }
            pushed.clear();
            for t in 0..n {
                push_tagged(&mut pushed, t as f32);
            }
            let rows = refilled.refill(n);
            for t in 0..n {
                let v = t as f32;
                rows.obs[2 * t..2 * t + 2].copy_from_slice(&[v, v]);
                rows.act[t] = v;
                rows.rew[t] = v;
                rows.next_obs[2 * t..2 * t + 2].copy_from_slice(&[v + 0.5, v + 0.5]);
                rows.done[t] = 0.0;
            }
            push_tagged(&mut pushed, 7.0);
            push_tagged(&mut refilled, 7.0);
            assert_eq!(refilled.len(), pushed.len(), "{n} rows");
            for i in 0..refilled.len() {
                assert_eq!(refilled.reward(i), pushed.reward(i), "{n} rows, slot {i}");
                assert_eq!(refilled.obs_row(i), pushed.obs_row(i), "{n} rows, slot {i}");
            }
        }
    }

    #[test]
    fn batch_mixes_ac_and_real_rows_in_order() {
        let mut real = ReplayBuffer::new(DIMS, 10);
        let mut model = ReplayBuffer::new(DIMS, 10);
        for t in 0..10 {
            push_tagged(&mut real, t as f32); // real rewards 0..9
            push_tagged(&mut model, 100.0 + t as f32); // model rewards 100..109
        }
        let mut batch = Batch::new(DIMS, 256);
        let mut rng = stream_rng(0, Stream::Replay);
        sample_batch(&model, &real, 25, &mut rng, &mut batch, Needs::Transition);
        assert!(batch.rew[..231].iter().all(|&r| r >= 100.0));
        assert!(batch.rew[231..].iter().all(|&r| r < 100.0));
        // Whole rows are copied together.
        for row in 0..256 {
            let r = batch.rew[row];
            assert_eq!(batch.obs[row * 2..row * 2 + 2], [r, r]);
            assert_eq!(batch.next_obs[row * 2], r + 0.5);
            assert_eq!(batch.act[row], r);
        }
        // With replacement and uniform: 231 draws over 10 rows hit every row (P(miss) ≈ 3e-10).
        for t in 0..10 {
            assert!(batch.rew[..231].contains(&(100.0 + t as f32)));
        }
    }

    /// MASAC draws both parts of a batch from B_env itself: every row of the batch is the
    /// buffer row its draw names (the AC part's draws index the AC source, the real part's
    /// B_env), in draw order.
    #[test]
    fn masac_batch_rows_are_the_drawn_rows_of_the_real_buffer() {
        let mut real = ReplayBuffer::new(DIMS, 7);
        for t in 0..7 {
            push_tagged(&mut real, t as f32);
        }
        let mut batch = Batch::new(DIMS, 16);
        let mut rng = stream_rng(1, Stream::Replay);
        let mut replay = rng.clone();
        sample_batch(&real, &real, 5, &mut rng, &mut batch, Needs::Transition);
        let mut idx = Vec::new();
        draw_batch_rows(7, 7, 5, 16, &mut replay, &mut idx);
        let rewards: Vec<f32> = idx.iter().map(|&i| i as f32).collect();
        assert_eq!(batch.rew, rewards);
        // Not all one row: the draws do vary.
        assert!(idx.iter().any(|&i| i != idx[0]));
    }
}

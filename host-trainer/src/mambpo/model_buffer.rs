//! B_model, and which of its rows the gradient steps will draw (the drawn-rows shortcut).

use crate::buffer::{Batch, ReplayBuffer, RowDims, TransitionSource};
use crate::rng::{index, Rng};
use std::sync::atomic::{AtomicUsize, Ordering};

/// The B_model indices that `grad_steps` gradient steps of `n_agents` agents will draw from a
/// source of `model_rows` rows, given the replay stream they start from; in draw order, with
/// repeats.
///
/// This replays [`crate::masac::Masac::gradient_step`]'s sampling: per step, `2·N` batches (the
/// critic batches of agents 0..N, then their actor batches), each drawing `batch − real_rows`
/// AC indices and then `real_rows` real indices through [`crate::buffer::sample_batch`]. A test
/// checks it against the indices a real gradient step requests.
#[allow(clippy::too_many_arguments)]
pub fn drawn_model_indices(
    replay: &Rng,
    n_agents: usize,
    grad_steps: u32,
    batch: usize,
    real_rows: usize,
    model_rows: usize,
    real_len: usize,
) -> Vec<usize> {
    let mut rng = replay.clone();
    let ac_rows = batch - real_rows;
    let mut out = Vec::with_capacity(grad_steps as usize * 2 * n_agents * ac_rows);
    for _ in 0..grad_steps {
        for _ in 0..2 * n_agents {
            for _ in 0..ac_rows {
                out.push(index(&mut rng, model_rows));
            }
            for _ in 0..real_rows {
                index(&mut rng, real_len);
            }
        }
    }
    out
}

/// Whether draw number `position` of [`drawn_model_indices`] belongs to a critic batch (the
/// first `N` of each gradient step's `2·N` batches) rather than an actor batch.
pub fn is_critic_draw(position: usize, ac_rows: usize, n_agents: usize) -> bool {
    (position / ac_rows) % (2 * n_agents) < n_agents
}

/// B_model: M logical rows, of which the generated ones are stored in `rows`.
///
/// `slot[i]` is where logical row `i` is stored, or [`NOT_GENERATED`]. Asking for a row that was
/// not generated is a bug in the drawn-rows prediction; it is counted in `misses` and turned into
/// an error at the next learner call, instead of silently training on a wrong row.
#[derive(Debug)]
pub struct ModelBuffer {
    pub(super) rows: ReplayBuffer,
    pub(super) slot: Vec<u32>,
    /// Per stored row: generated without the model (shortcut 3), so only `(o, a)` are valid.
    pub(super) obs_act_only: Vec<bool>,
    pub(super) logical_len: usize,
    pub(super) misses: AtomicUsize,
}

/// Marks a logical B_model row that was not generated.
pub const NOT_GENERATED: u32 = u32::MAX;

impl ModelBuffer {
    pub(super) fn new(dims: RowDims, capacity: usize) -> Self {
        Self {
            rows: ReplayBuffer::new(dims, capacity),
            slot: vec![NOT_GENERATED; capacity],
            obs_act_only: Vec::with_capacity(capacity),
            logical_len: 0,
            misses: AtomicUsize::new(0),
        }
    }

    /// Rows actually generated at the last rollout.
    pub fn generated(&self) -> usize {
        self.rows.len()
    }

    /// The stored copy of logical row `i`, if it was generated.
    pub fn stored(&self, i: usize) -> Option<usize> {
        match self.slot.get(i) {
            Some(&s) if s != NOT_GENERATED => Some(s as usize),
            _ => None,
        }
    }

    /// The underlying storage of the generated rows (in generation order).
    pub fn storage(&self) -> &ReplayBuffer {
        &self.rows
    }

    /// Whether stored row `s` holds `(o, a)` only (its reward and successor were not generated).
    pub fn is_obs_act_only(&self, s: usize) -> bool {
        self.obs_act_only[s]
    }

    fn miss(&self, batch: &mut Batch, row: usize) {
        self.misses.fetch_add(1, Ordering::Relaxed);
        // Keep the batch well-formed; the run stops at the next learner call.
        self.rows.copy_row(0, batch, row);
    }
}

impl TransitionSource for ModelBuffer {
    fn len(&self) -> usize {
        self.logical_len
    }

    fn copy_row(&self, idx: usize, batch: &mut Batch, row: usize) {
        match self.stored(idx) {
            Some(s) if !self.obs_act_only[s] => self.rows.copy_row(s, batch, row),
            _ => self.miss(batch, row),
        }
    }

    fn copy_obs_act(&self, idx: usize, batch: &mut Batch, row: usize) {
        match self.stored(idx) {
            Some(s) => self.rows.copy_row(s, batch, row),
            None => self.miss(batch, row),
        }
    }

    fn prefetch(&self, idx: usize) {
        if let Some(s) = self.stored(idx) {
            self.rows.prefetch(s);
        }
    }
}

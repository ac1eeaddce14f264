//! Reused `f32` buffers for the temporaries of the fused network kernels.
//!
//! One gradient step calls the kernels of [`crate::nn::fused`] a few dozen times, and each call
//! needs temporaries of up to `rows × 256` values (hidden activations and their gradients).
//! Allocated fresh, every one of them costs a `malloc`, a zero fill and cache lines that nobody
//! has touched yet. Instead each thread keeps the buffers its kernels have released in a small
//! pool and hands them out again, the best-fitting one first, so after the first step no
//! temporary is allocated and the ones in use are the ones most recently in cache.
//!
//! The memory invariant: a thread holds at most [`POOL_CAP`] released buffers, each as long as
//! the longest request it has served. The contents of a buffer from [`Buf::uninit`] are whatever
//! its last user left, so every kernel writes such a buffer in full before it reads it; in debug
//! builds and unit tests they are filled with NaN, so a read before the write shows up as NaN in
//! the kernels' tests. [`Buf::zeroed`] is for buffers that are accumulated into.

use std::cell::RefCell;
use std::ops::{Deref, DerefMut};

/// Released buffers a thread keeps; more than a kernel holds at once, so none is dropped in
/// steady state.
pub const POOL_CAP: usize = 32;

thread_local! {
    static POOL: RefCell<Vec<Vec<f32>>> = const { RefCell::new(Vec::new()) };
    /// The thread's one reused list of row indices ([`RowList`]).
    static ROW_LIST: std::cell::Cell<Vec<usize>> = const { std::cell::Cell::new(Vec::new()) };
}

/// An empty list of row indices, taken from its thread's one reused list and handed back when
/// dropped: a kernel that selects rows (the actor loss's rows of each critic) allocates only
/// the first time. A second list alive at once on the same thread is a fresh one.
#[derive(Debug)]
pub struct RowList(Vec<usize>);

impl RowList {
    /// An empty list.
    pub fn new() -> Self {
        let mut rows = ROW_LIST.try_with(std::cell::Cell::take).unwrap_or_default();
        rows.clear();
        Self(rows)
    }
}

impl Default for RowList {
    fn default() -> Self {
        Self::new()
    }
}

impl Drop for RowList {
    fn drop(&mut self) {
        let rows = std::mem::take(&mut self.0);
        let _ = ROW_LIST.try_with(|kept| {
            // Keep the longer of the two, so a nested list does not shrink the kept one.
            let other = kept.take();
            kept.set(if rows.capacity() >= other.capacity() {
                rows
            } else {
                other
            });
        });
    }
}

impl Deref for RowList {
    type Target = Vec<usize>;
    fn deref(&self) -> &Vec<usize> {
        &self.0
    }
}

impl DerefMut for RowList {
    fn deref_mut(&mut self) -> &mut Vec<usize> {
        &mut self.0
    }
}

/// A temporary of `len` values, back in its thread's pool when dropped.
#[derive(Debug)]
pub struct Buf {
    data: Vec<f32>,
    len: usize,
}

impl Buf {
    /// `len` values with unspecified contents (NaN in debug builds and unit tests).
    pub fn uninit(len: usize) -> Self {
        let mut data = POOL
            .try_with(|pool| take_best_fit(&mut pool.borrow_mut(), len))
            .ok()
            .flatten()
            .unwrap_or_default();
        if data.len() < len {
            data.resize(len, 0.0);
        }
        if cfg!(any(debug_assertions, test)) {
            data[..len].fill(f32::NAN);
        }
        Self { data, len }
    }

    /// `len` zeros.
    pub fn zeroed(len: usize) -> Self {
        let mut buf = Self::uninit(len);
        buf.fill(0.0);
        buf
    }
}

/// Removes and returns the shortest pooled buffer that holds `len` values, or else the longest
/// one (which the caller grows), or `None` if the pool is empty.
fn take_best_fit(pool: &mut Vec<Vec<f32>>, len: usize) -> Option<Vec<f32>> {
    let fits = pool
        .iter()
        .enumerate()
        .filter(|(_, b)| b.len() >= len)
        .min_by_key(|(_, b)| b.len())
        .map(|(i, _)| i);
    let pick = fits.or_else(|| {
        pool.iter()
            .enumerate()
            .max_by_key(|(_, b)| b.len())
            .map(|(i, _)| i)
    })?;
    Some(pool.swap_remove(pick))
}

impl Drop for Buf {
    fn drop(&mut self) {
        let data = std::mem::take(&mut self.data);
        // A thread that is shutting down has no pool left; the buffer is simply freed then.
        let _ = POOL.try_with(|pool| {
            let mut pool = pool.borrow_mut();
            if pool.len() < POOL_CAP {
                pool.push(data);
            }
        });
    }
}

impl Deref for Buf {
    type Target = [f32];
    fn deref(&self) -> &[f32] {
        &self.data[..self.len]
    }
}

impl DerefMut for Buf {
    fn deref_mut(&mut self) -> &mut [f32] {
        &mut self.data[..self.len]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pooled_lengths() -> Vec<usize> {
        POOL.with(|p| {
            let mut l: Vec<usize> = p.borrow().iter().map(Vec::len).collect();
            l.sort_unstable();
            l
        })
    }

    #[test]
    fn row_lists_reuse_their_threads_storage_and_a_nested_one_is_fresh() {
        {
            let mut rows = RowList::new();
            rows.extend(0..100);
        }
        let rows = RowList::new();
        assert!(rows.is_empty() && rows.capacity() >= 100);
        let nested = RowList::new();
        assert_eq!(nested.capacity(), 0);
        drop((nested, rows));
        // The longer list is the one kept, whatever order the two are dropped in.
        assert!(RowList::new().capacity() >= 100);
    }

    #[test]
    fn buffers_are_reused_best_fit_first_and_sized_to_the_request() {
        POOL.with(|p| p.borrow_mut().clear());
        {
            let (a, b) = (Buf::uninit(10), Buf::uninit(1000));
            assert_eq!((a.len(), b.len()), (10, 1000));
        }
        assert_eq!(pooled_lengths(), vec![10, 1000]);
        // A request of 8 takes the 10-long buffer, not the 1000-long one.
        let small = Buf::zeroed(8);
        assert_eq!(&*small, &[0.0; 8]);
        assert_eq!(pooled_lengths(), vec![1000]);
        // A request longer than every pooled buffer grows the longest.
        let big = Buf::uninit(2000);
        assert_eq!(big.len(), 2000);
        assert!(pooled_lengths().is_empty());
        drop((small, big));
        assert_eq!(pooled_lengths(), vec![10, 2000]);
    }

    #[test]
    fn uninitialised_buffers_are_poisoned_in_tests_and_the_pool_is_bounded() {
        POOL.with(|p| p.borrow_mut().clear());
        {
            let mut b = Buf::uninit(4);
            b.fill(1.0);
        }
        // The reused buffer's old ones are not visible: a read before a write gives NaN.
        assert!(Buf::uninit(4).iter().all(|v| v.is_nan()));
        let held: Vec<Buf> = (0..POOL_CAP + 5).map(|_| Buf::uninit(3)).collect();
        drop(held);
        assert_eq!(pooled_lengths().len(), POOL_CAP);
    }
}

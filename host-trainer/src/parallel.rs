//! Agent-level parallelism: run independent tasks on a few scoped threads.
//!
//! Tasks are split into contiguous chunks, one per thread; the calling thread runs the first
//! chunk. Each task owns disjoint state and draws no random numbers, so the result does not depend
//! on thread timing or on the thread count. Workers get the caller's floating-point environment
//! ([`crate::fpenv`]) for the same reason.

/// Runs `f` on every item, using up to `threads` threads (1 = serial on the caller).
pub fn for_each_parallel<T: Send, F: Fn(&mut T) + Sync>(items: &mut [T], threads: usize, f: F) {
    let threads = threads.clamp(1, items.len().max(1));
    if threads == 1 {
        items.iter_mut().for_each(&f);
        return;
    }
    let chunk = items.len().div_ceil(threads);
    let fp = crate::fpenv::current();
    std::thread::scope(|scope| {
        let mut chunks = items.chunks_mut(chunk);
        let first = chunks.next();
        for c in chunks {
            let f = &f;
            scope.spawn(move || {
                crate::fpenv::apply(fp);
                c.iter_mut().for_each(f)
            });
        }
        if let Some(c) = first {
            c.iter_mut().for_each(&f);
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_item_once_for_any_thread_count() {
        for threads in 1..5 {
            let mut items: Vec<(usize, u32)> = (0..7).map(|i| (i, 0)).collect();
            for_each_parallel(&mut items, threads, |(i, n)| *n += *i as u32 + 1);
            assert_eq!(
                items.iter().map(|x| x.1).collect::<Vec<_>>(),
                vec![1, 2, 3, 4, 5, 6, 7]
            );
        }
    }
}

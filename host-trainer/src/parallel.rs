//! Agent-level parallelism: run independent tasks on a few threads of the process's worker pool.
//!
//! Tasks are split into contiguous chunks, one per thread, and each chunk runs as one job on the
//! rayon pool (the one burn-flex also uses). Each task owns disjoint state and draws no random
//! numbers, so the result does not depend on thread timing, on the thread count, or on which
//! worker ran a chunk. Every job runs under the caller's floating-point environment
//! ([`crate::fpenv`]) for the same reason, and gives the worker its own back afterwards.
//!
//! Why a pool and not a scoped thread per chunk: a gradient step has four parallel phases, and
//! a fresh thread per phase costs a spawn each time. The measured gain is small (2-thread tag
//! MAMBPO bench, five alternations: median 324.9 against 337.0 ms per env step, inside the
//! machine's noise); the pool is kept because it is no slower and does less per phase.

/// Runs `f` on every item, using up to `threads` threads (1 = serial on the caller).
pub fn for_each_parallel<T: Send, F: Fn(&mut T) + Sync>(items: &mut [T], threads: usize, f: F) {
    let threads = threads.clamp(1, items.len().max(1));
    if threads == 1 {
        items.iter_mut().for_each(&f);
        return;
    }
    let chunk = items.len().div_ceil(threads);
    let fp = crate::fpenv::current();
    rayon::scope(|scope| {
        for c in items.chunks_mut(chunk) {
            let f = &f;
            scope.spawn(move |_| {
                let worker = crate::fpenv::current();
                crate::fpenv::apply(fp);
                c.iter_mut().for_each(f);
                crate::fpenv::apply(worker);
            });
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

    /// Every task runs under its caller's floating-point environment, whichever pool worker
    /// runs it, and a caller with the IEEE default after one that flushed still gets the default.
    #[test]
    fn tasks_run_under_the_callers_fp_environment() {
        let seen = |threads| {
            let mut items = vec![false; 8];
            for_each_parallel(&mut items, threads, |f| {
                // Enough work that both workers take part.
                let mut x = 1.0f32;
                for _ in 0..100_000 {
                    x = std::hint::black_box(x * 1.000_001);
                }
                *f = crate::fpenv::flushes_subnormals() && x > 0.0;
            });
            items
        };
        std::thread::spawn(move || {
            crate::fpenv::flush_subnormals();
            assert_eq!(seen(2), vec![true; 8]);
        })
        .join()
        .unwrap();
        std::thread::spawn(move || {
            assert!(!crate::fpenv::flushes_subnormals());
            assert_eq!(seen(2), vec![false; 8]);
        })
        .join()
        .unwrap();
    }
}

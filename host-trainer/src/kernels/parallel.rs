//! The trainer's one threading layer: run independent tasks on a few threads.
//!
//! Every parallel phase of the trainer (the agents' updates of a MASAC gradient step, the world
//! model's shards, the rollouts' groups) goes through [`for_each_parallel`] or
//! [`map_parallel`]; nothing else in the crate starts threads for computation.
//!
//! # Contract
//! - **Same results whatever the threads.** Each task owns disjoint state and draws no random
//!   numbers (callers draw them first, on their own thread), so the result does not depend on
//!   thread timing, on the thread count, or on which thread ran a task.
//! - **Same floating-point environment.** Every task runs under the caller's environment
//!   ([`crate::kernels::fpenv`]: subnormals flushed or kept), and a helper gets its own back
//!   afterwards.
//! - **At most one thread per core.** Threads beyond [`cores`] are not used: the split does not
//!   change the results, and oversubscribed cores would take turns with the hand-over.
//! - **Nesting is serial.** A call made while another is running (from inside a task, or from a
//!   second thread such as a parallel test) runs its tasks serially on its own thread: the same
//!   results, no deadlock.
//! - **Panics reach the caller.** A panicking task is re-raised on the calling thread after
//!   every helper has finished; the helpers stay usable.
//!
//! # How
//! Tasks are split into contiguous chunks, one per thread. The calling thread runs the first
//! chunk itself and hands each other chunk to a helper thread of a small persistent set.
//!
//! # Why own helpers, and not rayon's pool
//! A gradient step has six parallel phases of 0.2–3 ms each, some 65 per env step. Through
//! `rayon::scope` from the trainer's thread each phase paid about 100 µs on a 2-core VM
//! between the slowest chunk's work and the caller going on (the job is injected into the pool,
//! a sleeping worker is woken, and the caller, asleep on a latch, is woken in turn): 5 % of a
//! two-thread MAMBPO env step. Here the caller works on its own chunk instead of sleeping, then
//! yields its core until the helpers' chunks are done; a helper parks as soon as the caller has
//! taken its result, and the next phase's hand-over unparks it.
//!
//! Helpers used to spin for 200 µs after each chunk before parking, so that the next phase
//! would find them awake. An interleaved A/B on an idle 2-core VM (six pairs of `bench`,
//! alternating order) did not show that it paid: MASAC G=1 on two threads took 26.94 ms per env
//! step spinning against 26.82 ms parking at once, MAMBPO G=10 531.4 against 477.2 ms, and in no
//! pair was spinning faster by more than 3.4 %. Against that spinning binary, this one's medians
//! are within 1.3 % (six pairs; MAMBPO G=10 467.4 against 462.3 ms, pair ratios 1.00–1.26 on a
//! machine whose pairs vary by that much; `results/bench/spin-ab/`). So helpers no longer spin.

use std::panic::{catch_unwind, resume_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, AtomicPtr, AtomicU8, Ordering};
use std::sync::{Arc, Mutex, TryLockError};
use std::thread::Thread;

/// Tasks a [`Tasks`] list holds without allocating: the two row halves of 32 agents.
pub const INLINE_TASKS: usize = 64;

/// A phase's list of tasks (or of the references they share), on the stack up to
/// [`INLINE_TASKS`] items, so that building one allocates nothing on the hot path; a longer
/// list moves to the heap.
pub type Tasks<T> = smallvec::SmallVec<[T; INLINE_TASKS]>;

/// Threads whose chunk bookkeeping stays on the stack; more cores than this allocate it.
const INLINE_THREADS: usize = 16;

/// Runs `f` on every item, using up to `threads` threads (1 = serial on the caller), and never
/// more threads than the machine has cores: the split does not change the results, and with
/// more threads than cores the hand-over would take turns with the work (a two-thread MAMBPO env
/// step took 287.8 ms on 4 threads against 129.8 ms on 2 on a 2-core VM, with spinning helpers).
pub fn for_each_parallel<T: Send, F: Fn(&mut T) + Sync>(items: &mut [T], threads: usize, f: F) {
    let threads = threads.min(cores()).clamp(1, items.len().max(1));
    if threads == 1 {
        items.iter_mut().for_each(&f);
        return;
    }
    let mut helpers = match HELPERS.try_lock() {
        Ok(h) => h,
        // A helper's task panicked inside an earlier call; that call waited for every helper
        // before passing the panic on, so the slots are idle and usable.
        Err(TryLockError::Poisoned(p)) => p.into_inner(),
        Err(TryLockError::WouldBlock) => {
            items.iter_mut().for_each(&f);
            return;
        }
    };
    let chunk = items.len().div_ceil(threads);
    let fp = crate::kernels::fpenv::current();
    // Each chunk behind its own lock: a helper takes its chunk through a shared `Fn`.
    let chunks: smallvec::SmallVec<[Mutex<&mut [T]>; INLINE_THREADS]> =
        items.chunks_mut(chunk).map(Mutex::new).collect();
    let run = |i: usize| {
        let mut c = chunks[i].lock().unwrap_or_else(|p| p.into_inner());
        let own = crate::kernels::fpenv::current();
        crate::kernels::fpenv::apply(fp);
        c.iter_mut().for_each(&f);
        crate::kernels::fpenv::apply(own);
    };
    while helpers.len() < chunks.len() - 1 {
        let n = helpers.len();
        helpers.push(Slot::spawn(n));
    }
    let jobs: smallvec::SmallVec<[Job<'_>; INLINE_THREADS]> = (1..chunks.len())
        .map(|index| Job { run: &run, index })
        .collect();
    for (slot, job) in helpers.iter().zip(&jobs) {
        slot.publish(job);
    }
    let mine = catch_unwind(AssertUnwindSafe(|| run(0)));
    // Every helper is waited for before anything else happens, a panic included: their jobs
    // borrow this frame.
    let mut helper_panicked = false;
    for slot in helpers.iter().take(jobs.len()) {
        helper_panicked |= slot.wait();
    }
    drop(helpers);
    if let Err(payload) = mine {
        resume_unwind(payload);
    }
    assert!(
        !helper_panicked,
        "a parallel task panicked on a helper thread"
    );
}

/// Runs `f` on every item, one thread per item (as many as [`for_each_parallel`] allows), and
/// returns the results in item order.
pub fn map_parallel<T: Send, R: Send>(items: &mut [T], f: impl Fn(&mut T) -> R + Sync) -> Tasks<R> {
    let mut slots: Tasks<(&mut T, Option<R>)> = items.iter_mut().map(|item| (item, None)).collect();
    let threads = slots.len();
    for_each_parallel(&mut slots, threads, |(item, out)| *out = Some(f(item)));
    slots
        .into_iter()
        .map(|(_, out)| out.expect("for_each_parallel visits every item"))
        .collect()
}

/// The cores this process may use (`std::thread::available_parallelism`), read once.
pub fn cores() -> usize {
    static CORES: std::sync::OnceLock<usize> = std::sync::OnceLock::new();
    *CORES.get_or_init(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
}

/// The helper threads, one slot each, started on first use and kept for the process.
static HELPERS: Mutex<Vec<Arc<Slot>>> = Mutex::new(Vec::new());

/// One chunk for a helper: `run(index)`.
struct Job<'a> {
    run: &'a (dyn Fn(usize) + Sync),
    index: usize,
}

const IDLE: u8 = 0;
const WORK: u8 = 1;
const DONE: u8 = 2;
const ASLEEP: u8 = 3;

/// The hand-over between the caller and one helper. The caller moves the state IDLE/ASLEEP →
/// WORK (publishing a job) and DONE → IDLE (taking the result); the helper moves WORK → DONE
/// and IDLE → ASLEEP (then parks until the caller's next WORK unparks it).
struct Slot {
    state: AtomicU8,
    /// The published `Job`, valid while the state is WORK.
    job: AtomicPtr<()>,
    panicked: AtomicBool,
    thread: Thread,
}

impl Slot {
    fn spawn(n: usize) -> Arc<Slot> {
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::Builder::new()
            .name(format!("host-trainer-helper-{n}"))
            .spawn(move || {
                let slot = Arc::new(Slot {
                    state: AtomicU8::new(IDLE),
                    job: AtomicPtr::new(std::ptr::null_mut()),
                    panicked: AtomicBool::new(false),
                    thread: std::thread::current(),
                });
                tx.send(Arc::clone(&slot))
                    .expect("the spawning caller waits for the slot");
                slot.serve();
            })
            .expect("failed to start a helper thread");
        rx.recv().expect("a helper thread died before it started")
    }

    /// The helper's loop: park until a job is published, run it, report.
    fn serve(&self) {
        loop {
            loop {
                match self.state.load(Ordering::Acquire) {
                    WORK => break,
                    IDLE => {
                        if self
                            .state
                            .compare_exchange(IDLE, ASLEEP, Ordering::AcqRel, Ordering::Acquire)
                            .is_ok()
                        {
                            while self.state.load(Ordering::Acquire) == ASLEEP {
                                std::thread::park();
                            }
                        }
                    }
                    // DONE: the caller, still on its own chunk, has not taken the result yet.
                    _ => std::hint::spin_loop(),
                }
            }
            let job = self.job.load(Ordering::Acquire).cast::<Job<'_>>();
            // SAFETY: the caller stored a pointer to a `Job` in its own frame before it set
            // WORK (released, acquired above), and it does not leave that frame or touch the
            // job until it has seen the DONE stored below.
            let job = unsafe { &*job };
            let ok = catch_unwind(AssertUnwindSafe(|| (job.run)(job.index))).is_ok();
            self.panicked.store(!ok, Ordering::Relaxed);
            self.state.store(DONE, Ordering::Release);
        }
    }

    /// Hands `job` to the helper (the caller's side of IDLE/ASLEEP → WORK).
    fn publish(&self, job: &Job<'_>) {
        self.job
            .store(std::ptr::from_ref(job).cast_mut().cast(), Ordering::Release);
        if self.state.swap(WORK, Ordering::AcqRel) == ASLEEP {
            self.thread.unpark();
        }
    }

    /// Waits for the published job to finish (DONE → IDLE); true if it panicked.
    fn wait(&self) -> bool {
        while self.state.load(Ordering::Acquire) != DONE {
            // Give the core to whoever else needs it: the helper itself, if the machine is
            // busy and it was descheduled.
            std::thread::yield_now();
        }
        self.state.store(IDLE, Ordering::Release);
        self.panicked.load(Ordering::Relaxed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn every_item_once_for_any_thread_count() {
        // More threads than items, and more than this machine's cores.
        for threads in [1, 2, 3, 4, 64] {
            let mut items: Vec<(usize, u32)> = (0..7).map(|i| (i, 0)).collect();
            for_each_parallel(&mut items, threads, |(i, n)| *n += *i as u32 + 1);
            assert_eq!(
                items.iter().map(|x| x.1).collect::<Vec<_>>(),
                vec![1, 2, 3, 4, 5, 6, 7]
            );
        }
    }

    /// Repeats `attempt` until a helper thread ran part of it (another test may hold the
    /// helpers, and then a call runs serially), so the test below it covers the hand-over.
    /// `attempt` says whether some task ran off the calling thread. On a one-core machine every
    /// call is serial and the serial path is what gets tested.
    fn until_a_helper_ran(mut attempt: impl FnMut() -> bool) {
        if cores() < 2 {
            attempt();
            return;
        }
        for _ in 0..1000 {
            if attempt() {
                return;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        panic!("no call reached a helper thread in 1000 attempts");
    }

    /// A call from inside a task (the lock is taken) runs serially and gives the same values;
    /// so does a call after the helpers have parked, which must wake them.
    #[test]
    fn nested_calls_and_parked_helpers_give_the_same_results() {
        let expected: Vec<u64> = (0..6u64)
            .map(|i| (0..5).map(|j| i * 10 + j).sum())
            .collect();
        let caller = std::thread::current().id();
        for pause in [0, 2] {
            until_a_helper_ran(|| {
                // (i, sum of the inner results, ran on a helper)
                let mut outer: Vec<(u64, u64, bool)> = (0..6).map(|i| (i, 0, false)).collect();
                for_each_parallel(&mut outer, 2, |(i, sum, off_caller)| {
                    let mut inner: Vec<u64> = (0..5).map(|j| *i * 10 + j).collect();
                    for_each_parallel(&mut inner, 2, |v| *v += 0);
                    *sum = inner.iter().sum();
                    *off_caller = std::thread::current().id() != caller;
                });
                assert_eq!(outer.iter().map(|x| x.1).collect::<Vec<_>>(), expected);
                outer.iter().any(|x| x.2)
            });
            // The helpers park after each call; the next call must wake them, also after a pause.
            std::thread::sleep(Duration::from_millis(pause));
        }
    }

    /// A panic in any chunk, the caller's or a helper's, reaches the caller after every helper
    /// has finished, and the helpers serve the next call.
    #[test]
    fn a_panicking_task_reaches_the_caller_and_the_helpers_survive() {
        let caller = std::thread::current().id();
        // Task 0 is in the caller's chunk, task 7 in the helper's.
        for bad in [0usize, 7] {
            until_a_helper_ran(|| {
                let off_caller = AtomicBool::new(false);
                let result = catch_unwind(AssertUnwindSafe(|| {
                    let mut items: Vec<usize> = (0..8).collect();
                    for_each_parallel(&mut items, 2, |i| {
                        if std::thread::current().id() != caller {
                            off_caller.store(true, Ordering::Relaxed);
                        }
                        if *i == bad {
                            panic!("task {bad} fails");
                        }
                    });
                }));
                assert!(result.is_err(), "the panic of task {bad} was lost");
                off_caller.into_inner()
            });
        }
        let mut items = vec![1u32; 8];
        for_each_parallel(&mut items, 2, |v| *v *= 3);
        assert_eq!(items, vec![3; 8]);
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
                *f = crate::kernels::fpenv::flushes_subnormals() && x > 0.0;
            });
            items
        };
        std::thread::spawn(move || {
            crate::kernels::fpenv::flush_subnormals();
            assert_eq!(seen(2), vec![true; 8]);
        })
        .join()
        .unwrap();
        std::thread::spawn(move || {
            assert!(!crate::kernels::fpenv::flushes_subnormals());
            assert_eq!(seen(2), vec![false; 8]);
        })
        .join()
        .unwrap();
    }
}

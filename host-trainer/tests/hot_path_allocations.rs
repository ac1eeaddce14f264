//! The training hot path makes no heap allocation, at any swarm size and thread count: once
//! every buffer has reached its size, an episode allocates the same few times (its metrics and
//! progress records) whether it runs 1 or 4 gradient steps per env step, for 3 or 6 robots, on
//! 1 or 2 threads, with MASAC or with MAMBPO's model training and rollouts. A gradient step, a
//! rollout or a model fit that allocated would add to the count with every repetition.
//!
//! A `main` without libtest (`harness = false` in Cargo.toml): the counter is process-wide, so
//! nothing else may run in the process, not even the harness's timers and reports.

use host_trainer::config::{Algo, ScenarioName, TrainConfig};
use host_trainer::trainer::Trainer;
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

struct Counting;

static COUNTING: AtomicBool = AtomicBool::new(false);
static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

// SAFETY: every call goes to the system allocator unchanged; counting touches two atomics.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, size: usize) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.realloc(ptr, layout, size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Navigation with `n` robots and `n` landmarks, the paper's full observation.
fn swarm(n: usize) -> ScenarioName {
    let mut spec = firmware_sim::world::swarm::ScenarioSpec::simple_spread();
    spec.robots.count = n;
    spec.landmarks.count = n;
    ScenarioName::Swarm(spec)
}

/// Allocations of each of `measured` episodes, after `settle` episodes past the warm-up.
fn allocations_per_episode(cfg: TrainConfig, settle: u64, measured: u64) -> Vec<u64> {
    let mut t = Trainer::new(cfg).unwrap();
    for _ in 0..settle {
        t.run_episode().unwrap();
    }
    (0..measured)
        .map(|_| {
            ALLOCATIONS.store(0, Ordering::SeqCst);
            COUNTING.store(true, Ordering::SeqCst);
            t.run_episode().unwrap();
            COUNTING.store(false, Ordering::SeqCst);
            ALLOCATIONS.load(Ordering::SeqCst)
        })
        .collect()
}

fn small(n: usize, threads: usize, grad_steps: u32) -> TrainConfig {
    TrainConfig {
        scenario: swarm(n),
        seed: 5,
        grad_steps,
        // Learning from the third episode on.
        warmup_calls: 60,
        batch_size: 32,
        real_rows: 4,
        actor_hidden: 16,
        critic_hidden: 16,
        threads,
        ..TrainConfig::default()
    }
}

fn mambpo(n: usize, threads: usize, grad_steps: u32) -> TrainConfig {
    TrainConfig {
        algo: Algo::Mambpo,
        model_hidden: 16,
        model_ensemble: 3,
        // A model training, and the rollouts that refill the model buffer, every other episode.
        model_train_every: 50,
        model_train_steps: 3,
        model_batch_size: 32,
        model_rollouts_per_grad_step: 40,
        ..small(n, threads, grad_steps)
    }
}

fn main() {
    training_allocates_per_episode_only_whatever_the_steps_swarm_and_threads();
    println!("hot_path_allocations: ok");
}

fn training_allocates_per_episode_only_whatever_the_steps_swarm_and_threads() {
    let mut seen = Vec::new();
    for (algo, make) in [
        ("masac", small as fn(usize, usize, u32) -> TrainConfig),
        ("mambpo", mambpo),
    ] {
        for n in [3, 6] {
            for threads in [1, 2] {
                // Four episodes each: two with a model training and two without under MAMBPO.
                let one = allocations_per_episode(make(n, threads, 1), 6, 4);
                let four = allocations_per_episode(make(n, threads, 4), 6, 4);
                assert_eq!(
                    one, four,
                    "{algo}, {n} robots, {threads} thread(s): allocations per episode with 1 and \
                     with 4 gradient steps per env step differ, so a gradient step allocates"
                );
                seen.push((algo, n, threads, one));
            }
        }
    }
    // What remains is the episode's own bookkeeping, the same for every swarm size and
    // thread count: a few records, not something that grows with the robots.
    let first = &seen[0].3;
    for (algo, n, threads, counts) in &seen {
        assert!(
            counts.iter().all(|&c| c <= 16),
            "{algo}, {n} robots, {threads} thread(s): {counts:?} allocations per episode"
        );
        if *algo == "masac" {
            assert_eq!(counts, first, "{algo}, {n} robots, {threads} thread(s)");
        }
    }
    eprintln!("allocations per episode: {seen:?}");
}

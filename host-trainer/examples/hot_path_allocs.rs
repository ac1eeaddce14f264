//! Heap allocations on the training hot path, on navigation swarms of N = 3, 6 and 12 robots (N
//! landmarks, the paper's full observation), counted by a global allocator over whole episodes
//! after learning has started and every buffer has reached its size: per gradient step of MASAC
//! (G = 1, paper sizes, on 1 and 2 threads), and per env step of MAMBPO (G = 10 on model
//! rollouts, smaller networks and model so that it runs in seconds, over episodes that include
//! a model training). The share made inside the `gemm` crate is attributed by backtrace.
//! `host-trainer/tests/hot_path_allocations.rs` holds the trainer to zero.
//!
//! `cargo run --release -p host-trainer --example hot_path_allocs`

use host_trainer::config::{Algo, ScenarioName, TrainConfig};
use host_trainer::trainer::Trainer;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

struct Counting;

static COUNTING: AtomicBool = AtomicBool::new(false);
static TOTAL: AtomicU64 = AtomicU64::new(0);
static IN_GEMM: AtomicU64 = AtomicU64::new(0);
/// Every `SAMPLE`-th counted allocation is attributed by its backtrace.
const SAMPLE: u64 = 16;
static SAMPLED: AtomicU64 = AtomicU64::new(0);

thread_local! {
    /// Set while a backtrace is being taken (which allocates itself).
    static INSIDE: Cell<bool> = const { Cell::new(false) };
}

fn count() {
    if !COUNTING.load(Ordering::Relaxed) || INSIDE.with(Cell::get) {
        return;
    }
    let k = TOTAL.fetch_add(1, Ordering::Relaxed);
    if k.is_multiple_of(SAMPLE) {
        INSIDE.with(|c| c.set(true));
        let trace = std::backtrace::Backtrace::force_capture().to_string();
        SAMPLED.fetch_add(1, Ordering::Relaxed);
        if trace.contains("gemm_common") || trace.contains("gemm::") {
            IN_GEMM.fetch_add(1, Ordering::Relaxed);
        }
        INSIDE.with(|c| c.set(false));
    }
}

// SAFETY: forwards every call to the system allocator unchanged; the counting touches only
// atomics and a thread-local flag.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations counted while `f` runs, and the sampled share inside gemm.
fn counted(f: impl FnOnce() -> anyhow::Result<()>) -> anyhow::Result<(u64, f64)> {
    TOTAL.store(0, Ordering::Relaxed);
    IN_GEMM.store(0, Ordering::Relaxed);
    SAMPLED.store(0, Ordering::Relaxed);
    COUNTING.store(true, Ordering::Relaxed);
    let result = f();
    COUNTING.store(false, Ordering::Relaxed);
    result?;
    let share =
        IN_GEMM.load(Ordering::Relaxed) as f64 / SAMPLED.load(Ordering::Relaxed).max(1) as f64;
    Ok((TOTAL.load(Ordering::Relaxed), share))
}

fn swarm(n: usize) -> ScenarioName {
    let mut spec = firmware_sim::world::swarm::ScenarioSpec::simple_spread();
    spec.robots.count = n;
    spec.landmarks.count = n;
    ScenarioName::Swarm(spec)
}

fn main() -> anyhow::Result<()> {
    println!("MASAC G=1, paper sizes: allocations per gradient step (share inside gemm, sampled 1 in {SAMPLE})");
    println!("N    1 thread           2 threads");
    for n in [3usize, 6, 12] {
        let mut row = format!("{n:<4}");
        for threads in [1, 2] {
            let cfg = TrainConfig {
                scenario: swarm(n),
                warmup_calls: 60,
                threads,
                ..TrainConfig::default()
            };
            let mut t = Trainer::new(cfg)?;
            for _ in 0..12 {
                t.run_episode()?;
            }
            let before = t.masac.grad_steps;
            let (total, gemm) = counted(|| Ok(t.run_episode().map(|_| ())?))?;
            let steps = (t.masac.grad_steps - before) as f64;
            row += &format!(" {:>8.2} ({:>5.1} %)", total as f64 / steps, 100.0 * gemm);
        }
        println!("{row}");
    }
    println!();
    println!("MAMBPO G=10, 32-wide networks, 4-member model trained every 50 calls: allocations per env step");
    println!("N    1 thread           2 threads");
    for n in [3usize, 6, 12] {
        let mut row = format!("{n:<4}");
        for threads in [1, 2] {
            let cfg = TrainConfig {
                scenario: swarm(n),
                algo: Algo::Mambpo,
                grad_steps: 10,
                warmup_calls: 60,
                batch_size: 64,
                actor_hidden: 32,
                critic_hidden: 32,
                model_hidden: 32,
                model_ensemble: 4,
                model_train_every: 50,
                model_train_steps: 5,
                model_batch_size: 64,
                model_rollouts_per_grad_step: 50,
                threads,
                ..TrainConfig::default()
            };
            let mut t = Trainer::new(cfg)?;
            for _ in 0..8 {
                t.run_episode()?;
            }
            let episodes = 4;
            let (total, gemm) = counted(|| {
                for _ in 0..episodes {
                    t.run_episode()?;
                }
                Ok(())
            })?;
            let env_steps = (episodes * 25) as f64;
            row += &format!(
                " {:>8.2} ({:>5.1} %)",
                total as f64 / env_steps,
                100.0 * gemm
            );
        }
        println!("{row}");
    }
    Ok(())
}

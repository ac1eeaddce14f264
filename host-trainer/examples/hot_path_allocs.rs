//! Heap allocations per gradient step of MASAC on navigation swarms of N = 3, 6 and 12 robots
//! (N landmarks, the paper's full observation), counted by a global allocator over one episode
//! after learning has started, and split into those made inside the `gemm` crate (its
//! per-call packing bookkeeping) and the trainer's own.
//!
//! `cargo run --release -p host-trainer --example hot_path_allocs`

use host_trainer::config::{ScenarioName, TrainConfig};
use host_trainer::nn::Compute;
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

fn main() -> anyhow::Result<()> {
    println!("N   allocations per gradient step   of them inside gemm (sampled 1 in {SAMPLE})");
    for n in [3usize, 6, 12] {
        let mut spec = firmware_sim::world::swarm::ScenarioSpec::simple_spread();
        spec.robots.count = n;
        spec.landmarks.count = n;
        let cfg = TrainConfig {
            scenario: ScenarioName::Swarm(spec),
            warmup_calls: 60,
            threads: 1,
            ..TrainConfig::default()
        };
        let mut t = Trainer::new(cfg, Compute::flex())?;
        // Past the warm-up and the first batches, so every buffer has reached its size.
        for _ in 0..12 {
            t.run_episode()?;
        }
        let steps_before = t.masac.grad_steps;
        TOTAL.store(0, Ordering::Relaxed);
        IN_GEMM.store(0, Ordering::Relaxed);
        SAMPLED.store(0, Ordering::Relaxed);
        COUNTING.store(true, Ordering::Relaxed);
        t.run_episode()?;
        COUNTING.store(false, Ordering::Relaxed);
        let steps = (t.masac.grad_steps - steps_before) as f64;
        let per_step = TOTAL.load(Ordering::Relaxed) as f64 / steps;
        let gemm_share =
            IN_GEMM.load(Ordering::Relaxed) as f64 / SAMPLED.load(Ordering::Relaxed).max(1) as f64;
        println!(
            "{n:<3} {per_step:>10.1}                      {:>5.1} %",
            100.0 * gemm_share
        );
    }
    Ok(())
}

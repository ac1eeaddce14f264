//! The heap policy of the trainer process: freed tensor memory is kept for reuse.
//!
//! Why: burn allocates a fresh buffer for almost every tensor operation, and the world model's
//! activations are megabytes each (`10 members × 512 rows × 200 units × 4 bytes` = 4 MB). glibc
//! serves blocks above its mmap threshold with their own `mmap` and returns them with `munmap`
//! on free, and it trims the top of the heap when more than 128 KiB is free. Either way the next
//! allocation of that size faults in fresh, zeroed pages from the kernel: in a profile of the
//! model's train step, page faults and page clearing took about 6 % of the time. Raising both
//! thresholds keeps those blocks in the heap's free lists. Measured on this project's machine
//! (`cargo run --release -p host-trainer --example model_timing`, alternating pairs on a loaded
//! machine, ms per model train step): with glibc's defaults against this policy, 252 / 317 / 313
//! against 218 / 303 / 278; an earlier round that set the thresholds through glibc's environment
//! variables gave 245 / 261 / 239 against 211 / 211 / 208. The cost is memory that stays mapped
//! after a peak, bounded by the largest working set the process has had.
//!
//! Only glibc has these knobs; on other targets [`keep_freed_memory`] does nothing.

use std::sync::atomic::{AtomicBool, Ordering};

/// Largest block glibc may still serve from the heap instead of `mmap`: its documented maximum
/// on 64-bit targets (`DEFAULT_MMAP_THRESHOLD_MAX`, 32 MiB), well above any tensor the trainer
/// makes.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
const MMAP_THRESHOLD: libc::c_int = 32 * 1024 * 1024;
/// Free memory at the top of the heap that glibc keeps instead of returning it (1 GiB).
#[cfg(all(target_os = "linux", target_env = "gnu"))]
const TRIM_THRESHOLD: libc::c_int = 1 << 30;

/// Whether [`keep_freed_memory`] has been applied successfully in this process.
static KEPT: AtomicBool = AtomicBool::new(false);

/// Sets the policy for the whole process. Call once at start-up, before the heavy work; returns
/// whether the allocator accepted it (false on non-glibc targets).
pub fn keep_freed_memory() -> bool {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: `mallopt` only changes allocator parameters; both values are within the ranges
    // glibc documents, and it is safe to call at any time.
    let accepted = unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD) == 1
            && libc::mallopt(libc::M_TRIM_THRESHOLD, TRIM_THRESHOLD) == 1
    };
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    let accepted = false;
    KEPT.fetch_or(accepted, Ordering::Relaxed);
    accepted
}

/// Whether this process runs with the policy (recorded in benchmark files).
pub fn keeps_freed_memory() -> bool {
    KEPT.load(Ordering::Relaxed)
}

#[cfg(test)]
mod tests {
    /// glibc accepts both values (mallopt returns 1 on success, 0 for an out-of-range value).
    #[test]
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    fn glibc_accepts_the_policy() {
        assert!(super::keep_freed_memory());
        assert!(super::keeps_freed_memory());
    }
}

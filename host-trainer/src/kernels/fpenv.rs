//! The floating-point environment of the trainer's threads: subnormals flushed to zero.
//!
//! Why: a long run produces subnormal values (for example Adam's second-moment estimates of
//! weights whose gradient is exactly zero, as for dead ReLU units, shrink by 0.999 per step and
//! spend some 16,000 steps in the subnormal range on their way to zero). On x86 an arithmetic
//! instruction that reads or produces a subnormal can take a microcode assist of a hundred cycles
//! or more. Measured on this project's machine: a MASAC run resumed at 1500 episodes ran 1.8–2.1×
//! faster per episode with flushing than without, same binary (`results/subnormals/`).
//! Flush-to-zero (FTZ) and denormals-are-zero (DAZ) turn those values into exact zeros;
//! PyTorch offers the same switch (`torch.set_flush_denormal`). Magnitudes below 1.2e-38 carry
//! no information for f32 networks.
//!
//! The setting is per thread (it lives in the MXCSR register), so [`crate::kernels::parallel`] and the
//! world model's threads copy the caller's setting into every thread they start: a result never
//! depends on which thread computed it. The `host-trainer` binary turns flushing on at start-up
//! ([`flush_subnormals`]); library users (and the tests) keep the IEEE default unless they call
//! it.
//!
//! On other architectures these functions do nothing.

/// MXCSR bit 15: flush subnormal results to zero.
#[cfg(target_arch = "x86_64")]
const FTZ: u32 = 1 << 15;
/// MXCSR bit 6: treat subnormal inputs as zero.
#[cfg(target_arch = "x86_64")]
const DAZ: u32 = 1 << 6;

/// This thread's floating-point control state (opaque; hand it to [`apply`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FpState(u32);

/// The calling thread's floating-point control state.
pub fn current() -> FpState {
    #[cfg(target_arch = "x86_64")]
    {
        let mut csr: u32 = 0;
        // SAFETY: `stmxcsr` stores the 32-bit MXCSR register to the given, valid, aligned
        // address; it has no other effect.
        unsafe {
            core::arch::asm!("stmxcsr [{}]", in(reg) &mut csr, options(nostack, preserves_flags));
        }
        FpState(csr)
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        FpState(0)
    }
}

/// Sets the calling thread's floating-point control state to `state` (from [`current`]).
pub fn apply(state: FpState) {
    #[cfg(target_arch = "x86_64")]
    {
        let csr = state.0;
        // SAFETY: `ldmxcsr` loads MXCSR from a valid address. The value came from `stmxcsr`
        // (optionally with the FTZ/DAZ bits set), so no reserved bit is set and it cannot fault.
        unsafe {
            core::arch::asm!("ldmxcsr [{}]", in(reg) &csr, options(nostack, readonly, preserves_flags));
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = state;
}

/// Whether the calling thread flushes subnormals to zero.
pub fn flushes_subnormals() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        current().0 & (FTZ | DAZ) == FTZ | DAZ
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Turns on flush-to-zero and denormals-are-zero for the calling thread (and, through
/// [`crate::kernels::parallel`], for the threads it starts from now on).
pub fn flush_subnormals() {
    #[cfg(target_arch = "x86_64")]
    apply(FpState(current().0 | FTZ | DAZ));
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::hint::black_box;

    #[test]
    #[cfg(target_arch = "x86_64")]
    fn flushing_turns_subnormal_products_into_zero_and_is_inherited_by_parallel_workers() {
        let tiny = black_box(f32::MIN_POSITIVE); // 1.18e-38, the smallest normal f32
        let ieee = std::thread::spawn(move || black_box(tiny) * black_box(0.5))
            .join()
            .unwrap();
        assert!(
            ieee > 0.0 && !ieee.is_normal(),
            "IEEE default keeps subnormals"
        );

        let flushed = std::thread::spawn(move || {
            flush_subnormals();
            assert!(flushes_subnormals());
            let here = black_box(tiny) * black_box(0.5);
            // Workers started by for_each_parallel get the caller's setting.
            let mut items = [0.0f32; 4];
            crate::kernels::parallel::for_each_parallel(&mut items, 4, |x| {
                *x = black_box(tiny) * black_box(0.5)
            });
            (here, items)
        })
        .join()
        .unwrap();
        assert_eq!(flushed.0, 0.0);
        assert_eq!(flushed.1, [0.0; 4]);
    }
}

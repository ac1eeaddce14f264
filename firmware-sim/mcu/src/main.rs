//! Example robot firmware for a Cortex-M4F (`thumbv7em-none-eabihf`).
//!
//! The policy blob is embedded in flash at build time (`POLICY_BLOB`, see `build.rs`, which also
//! reads its layer sizes so that the actor type fits any exported blob) and used in place
//! through `policy-core`'s zero-copy `ActorView`, so the weights need no RAM. At boot
//! the image validates the blob, runs the golden self-test, then computes the deterministic
//! action for each observation of a fixed list and reports it over semihosting:
//!
//! ```text
//! policy-mcu scenario=<0|1|2> agent=<i> run_id=<text> checkpoint=<episodes> seed=<n> crc32=<hex> blob_bytes=<n> observations=<k> n_robots=<N> fingerprint=<16 hex> sizes=<obs>-<h1>-<h2>-2
//! selftest pass pairs=<n> max_abs_error=<f32 bits, hex>
//! action <row> <a0 bits hex> <a1 bits hex>
//! stack control_step_bytes=<n>
//! systick control_step_ticks=<n> nop100k_ticks=<n>
//! done
//! ```
//!
//! Actions are printed as raw f32 bits so the host can compare them exactly. The image exits
//! QEMU through semihosting: status 0 on success, 1 if the blob is invalid or the self-test fails.
#![no_std]
#![no_main]

use core::ptr;

use cortex_m::peripheral::syst::SystClkSource;
use cortex_m::peripheral::SYST;
use cortex_m_rt::entry;
use cortex_m_semihosting::{debug, hprintln};
use panic_semihosting as _;
use policy_core::blob::{self, Aligned, GoldenPair, SELF_TEST_TOLERANCE};
use policy_core::Policy;

/// The robot's blob, copied from `POLICY_BLOB` by `build.rs`, 4-byte aligned so that the view
/// can load each weight from flash straight into an FPU register.
static BLOB: &Aligned<[u8]> = &Aligned(*include_bytes!(concat!(env!("OUT_DIR"), "/policy.blob")));
// The embedded blob's layer sizes `OBS`, `H1`, `H2` (build.rs).
include!(concat!(env!("OUT_DIR"), "/sizes.rs"));

/// Little-endian f32 observations (`POLICY_OBS`), possibly empty.
static OBSERVATIONS: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/observations.bin"));

/// Word written over the free stack before the measured call.
const PAINT: u32 = 0x5AFE_C0DE;
/// Free stack left unpainted under the painter's own frame.
const PAINT_MARGIN: usize = 256;

extern "C" {
    /// First free RAM word after `.data`/`.bss` (cortex-m-rt's link.x); the stack grows down to
    /// it.
    static __sheap: u32;
}

#[entry]
fn main() -> ! {
    let ok = run();
    debug::exit(if ok {
        debug::EXIT_SUCCESS
    } else {
        debug::EXIT_FAILURE
    });
    loop {
        cortex_m::asm::wfi();
    }
}

fn run() -> bool {
    let meta = match blob::inspect(&BLOB.0) {
        Ok(meta) => meta,
        Err(e) => {
            hprintln!("error: invalid policy blob: {}", e);
            return false;
        }
    };
    let obs_dim = usize::from(meta.sizes.obs).max(1);
    // Which swarm this robot belongs to, in the form of the export's swarm.json, so that a
    // flashed fleet can be checked against its manifest from the boot logs (FORMAT.md).
    let crc = BLOB.0.len().checked_sub(4).map_or(0, |at| {
        u32::from_le_bytes([BLOB.0[at], BLOB.0[at + 1], BLOB.0[at + 2], BLOB.0[at + 3]])
    });
    hprintln!(
        "policy-mcu scenario={} agent={} run_id={} checkpoint={} seed={} crc32={:08x} blob_bytes={} observations={} n_robots={} fingerprint={:016x} sizes={}-{}-{}-{}",
        meta.scenario.id(),
        meta.agent_index,
        meta.run_id_text(),
        meta.episodes_trained,
        meta.seed,
        crc,
        BLOB.0.len(),
        OBSERVATIONS.len() / 4 / obs_dim,
        meta.n_robots,
        meta.fingerprint,
        meta.sizes.obs,
        meta.sizes.h1,
        meta.sizes.h2,
        meta.sizes.act
    );
    run_actor()
}

/// The actor at the sizes build.rs read from the blob (the view checks them again).
fn run_actor() -> bool {
    let (view, info) = match blob::view_aligned::<OBS, H1, H2, 2>(BLOB) {
        Ok(v) => v,
        Err(e) => {
            hprintln!("error: invalid policy blob: {}", e);
            return false;
        }
    };
    #[cfg(feature = "ram-weights")]
    if (OBS, H1, H2) == (18, 128, 128) {
        if let Some(actor) = ram_weights::spread_actor() {
            return match blob::decode_into(&BLOB.0, actor) {
                Ok(info) => {
                    hprintln!("weights in RAM (owned actor)");
                    evaluate(&*actor, &info.golden)
                }
                Err(e) => {
                    hprintln!("error: invalid policy blob: {}", e);
                    false
                }
            };
        }
    }
    hprintln!("weights in flash (zero-copy view)");
    evaluate(&view, &info.golden)
}

/// Self-test, the listed actions, and the stack and time figures, for either weight store.
fn evaluate<const OBS: usize, P: Policy<OBS, 2>>(actor: &P, golden: &[GoldenPair<OBS, 2>]) -> bool {
    match blob::self_test(actor, golden, SELF_TEST_TOLERANCE) {
        Ok(report) if report.pairs > 0 => hprintln!(
            "selftest pass pairs={} max_abs_error={:08x}",
            report.pairs,
            report.max_abs_error.to_bits()
        ),
        Ok(_) => {
            hprintln!("selftest fail: the blob has no golden pairs");
            return false;
        }
        Err(e) => {
            hprintln!("selftest fail: {}", e);
            return false;
        }
    }

    let print = |row: usize, a: [f32; 2]| {
        hprintln!(
            "action {} {:08x} {:08x}",
            row,
            a[0].to_bits(),
            a[1].to_bits()
        )
    };
    if OBSERVATIONS.is_empty() {
        for (row, g) in golden.iter().enumerate() {
            print(row, actor.act(&g.obs));
        }
    } else {
        for (row, chunk) in OBSERVATIONS.chunks_exact(4 * OBS).enumerate() {
            print(row, actor.act(&read_obs::<OBS>(chunk)));
        }
    }

    let probe = golden.first().map(|g| g.obs).unwrap_or([0.0; OBS]);
    let stack = measure_stack(|| {
        core::hint::black_box(actor.act(core::hint::black_box(&probe)));
    });
    hprintln!("stack control_step_bytes={}", stack);
    let mut syst = cortex_m::Peripherals::take().map(|p| p.SYST);
    if let Some(syst) = syst.as_mut() {
        let ticks = systick_ticks(syst, || {
            core::hint::black_box(actor.act(core::hint::black_box(&probe)));
        });
        let calibration = systick_ticks(syst, nop_100k);
        hprintln!(
            "systick control_step_ticks={} nop100k_ticks={}",
            ticks,
            calibration
        );
    }
    hprintln!("done");
    true
}

/// With the `ram-weights` feature the spread actor's weights are copied from the blob into RAM
/// (77,848 B, the owned `policy_core::Actor`) instead of being read in place from flash. It
/// exists to measure that trade-off; blobs of other sizes still use the view.
#[cfg(feature = "ram-weights")]
mod ram_weights {
    use core::mem::MaybeUninit;
    use core::sync::atomic::{AtomicBool, Ordering};
    use policy_core::SpreadActor;

    /// All-zero bytes: placed in `.bss`, so the image carries no 77 KB initialiser.
    static mut SLOT: MaybeUninit<SpreadActor> = MaybeUninit::zeroed();
    static TAKEN: AtomicBool = AtomicBool::new(false);

    /// The RAM actor, handed out once.
    pub fn spread_actor() -> Option<&'static mut SpreadActor> {
        if TAKEN.swap(true, Ordering::AcqRel) {
            return None;
        }
        // SAFETY: `SpreadActor` holds only `f32`s, for which all-zero bytes are a valid value
        // (0.0), so the zeroed slot is initialised; `TAKEN` makes this the only reference.
        Some(unsafe { (*core::ptr::addr_of_mut!(SLOT)).assume_init_mut() })
    }
}

/// One observation row from little-endian bytes.
fn read_obs<const OBS: usize>(chunk: &[u8]) -> [f32; OBS] {
    core::array::from_fn(|k| {
        f32::from_le_bytes([
            chunk[4 * k],
            chunk[4 * k + 1],
            chunk[4 * k + 2],
            chunk[4 * k + 3],
        ])
    })
}

/// Stack bytes `f` uses below the caller's stack pointer: paint the free stack, call, and find
/// the lowest word that changed. No interrupts are enabled, so nothing else writes there.
#[inline(never)]
fn measure_stack(f: impl FnOnce()) -> usize {
    // SAFETY: [__sheap, sp − margin) is free RAM between the statics and the live stack; only
    // this function touches it, with aligned word accesses, before and after `f` ran there.
    let heap_start = ptr::addr_of!(__sheap) as usize;
    let sp = cortex_m::register::msp::read() as usize;
    let top = sp - PAINT_MARGIN;
    let mut addr = heap_start;
    while addr < top {
        unsafe { ptr::write_volatile(addr as *mut u32, PAINT) };
        addr += 4;
    }
    f();
    let mut lowest = top;
    let mut addr = heap_start;
    while addr < top {
        if unsafe { ptr::read_volatile(addr as *const u32) } != PAINT {
            lowest = addr;
            break;
        }
        addr += 4;
    }
    sp - lowest
}

// A leaf function of exactly 1,000 `nop`s and a return, in its own section so that it cannot
// disturb the placement of the compiler's literal pools.
core::arch::global_asm!(
    ".section .text.nop_1000, \"ax\", %progbits",
    ".global nop_1000",
    ".type nop_1000, %function",
    ".thumb_func",
    "nop_1000:",
    ".rept 1000",
    "nop",
    ".endr",
    "bx lr",
);

extern "C" {
    /// 1,000 `nop`s (see the `global_asm!` above).
    fn nop_1000();
}

/// 100,000 `nop`s (plus ~0.5 % call and loop overhead), to turn SysTick ticks into
/// instructions under QEMU's `-icount`, where every instruction advances the clock equally.
#[inline(never)]
fn nop_100k() {
    for _ in 0..core::hint::black_box(100u32) {
        // SAFETY: `nop_1000` only executes `nop`s and returns; it touches no state.
        unsafe { nop_1000() };
    }
}

/// SysTick ticks (core clock) that `f` takes; the counter runs down from 2²⁴−1.
fn systick_ticks(syst: &mut SYST, f: impl FnOnce()) -> u32 {
    syst.set_clock_source(SystClkSource::Core);
    syst.set_reload(0x00FF_FFFF);
    syst.clear_current();
    syst.enable_counter();
    let start = SYST::get_current();
    f();
    let end = SYST::get_current();
    syst.disable_counter();
    start.wrapping_sub(end) & 0x00FF_FFFF
}

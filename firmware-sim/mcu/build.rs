//! Embeds the policy at build time.
//!
//! * `POLICY_BLOB` (required): path of one robot's `.blob` (as written by `host-trainer export`).
//! * `POLICY_OBS` (optional): path of a file of little-endian f32 observations, `obs_dim` values
//!   per row, that the image evaluates after the self-test; without it the image evaluates the
//!   blob's own golden observations.
//!
//! * `MCU_MEMORY` (optional): `mps2-an386` (default, `memory-mps2-an386.x`: the STM32F405
//!   budget at the addresses of QEMU's MPS2 AN386 board) or `stm32f405` (`memory-stm32f405.x`:
//!   the real part's memory map, for a board or QEMU's `netduinoplus2`).
//!
//! Blob and observations are copied into `OUT_DIR` and included with `include_bytes!`, so the
//! image carries them in flash. The chosen memory layout is put on the linker path as
//! `memory.x` for `cortex-m-rt`'s `link.x` (no file of that name may sit in the crate root: the
//! linker would find it first).

use std::path::PathBuf;
use std::{env, fs};

fn main() {
    let out = PathBuf::from(env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"));
    println!("cargo:rerun-if-env-changed=POLICY_BLOB");
    println!("cargo:rerun-if-env-changed=POLICY_OBS");
    println!("cargo:rerun-if-env-changed=MCU_MEMORY");
    println!("cargo:rerun-if-changed=memory-mps2-an386.x");
    println!("cargo:rerun-if-changed=memory-stm32f405.x");

    // An empty value counts as unset, so `POLICY_OBS= cargo build` does the obvious thing.
    let var = |name: &str| env::var_os(name).filter(|v| !v.is_empty());
    let blob = var("POLICY_BLOB").unwrap_or_else(|| {
        panic!(
            "POLICY_BLOB is not set: point it at one robot's blob, e.g. \
             POLICY_BLOB=/path/to/robot_0.blob cargo build --release"
        )
    });
    let blob = PathBuf::from(blob);
    println!("cargo:rerun-if-changed={}", blob.display());
    let bytes = fs::read(&blob)
        .unwrap_or_else(|e| panic!("POLICY_BLOB={}: cannot read: {e}", blob.display()));
    fs::write(out.join("policy.blob"), &bytes).expect("write OUT_DIR/policy.blob");

    let obs = match var("POLICY_OBS") {
        Some(path) => {
            let path = PathBuf::from(path);
            println!("cargo:rerun-if-changed={}", path.display());
            let obs = fs::read(&path)
                .unwrap_or_else(|e| panic!("POLICY_OBS={}: cannot read: {e}", path.display()));
            if obs.len() % 4 != 0 {
                panic!(
                    "POLICY_OBS={}: {} bytes is not a whole number of f32 values",
                    path.display(),
                    obs.len()
                );
            }
            obs
        }
        None => Vec::new(),
    };
    fs::write(out.join("observations.bin"), &obs).expect("write OUT_DIR/observations.bin");

    let layout = match var("MCU_MEMORY").as_deref().map(|v| v.to_string_lossy()) {
        None => "memory-mps2-an386.x",
        Some(v) if v == "mps2-an386" => "memory-mps2-an386.x",
        Some(v) if v == "stm32f405" => "memory-stm32f405.x",
        Some(other) => {
            panic!("MCU_MEMORY={other}: expected \"mps2-an386\" (default) or \"stm32f405\"")
        }
    };
    fs::copy(layout, out.join("memory.x")).unwrap_or_else(|e| panic!("copy {layout}: {e}"));
    println!("cargo:rustc-link-search={}", out.display());
}

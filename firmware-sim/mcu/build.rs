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
//! image carries them in flash. The blob's layer sizes are read from its header (FORMAT.md:
//! `obs`, `h1`, `h2`, `act` at bytes 16..24 in both format versions) and written to
//! `OUT_DIR/sizes.rs`, so the image instantiates the const-generic actor with exactly the sizes
//! of the blob it embeds: any blob the trainer exports builds. (The image still validates the
//! whole blob at boot; the build only needs the sizes.) The chosen memory layout is put on the linker path as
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
    let sizes =
        layer_sizes(&bytes).unwrap_or_else(|why| panic!("POLICY_BLOB={}: {why}", blob.display()));
    fs::write(
        out.join("sizes.rs"),
        format!(
            "/// The embedded blob's layer sizes, read from its header by build.rs.\n\
             pub const OBS: usize = {};\npub const H1: usize = {};\npub const H2: usize = {};\n",
            sizes[0], sizes[1], sizes[2]
        ),
    )
    .expect("write OUT_DIR/sizes.rs");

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

/// `[obs, h1, h2]` from a blob header (magic and version checked; the act size must be 2, the
/// robots' 2-D force). Everything else is checked by the image at boot.
fn layer_sizes(bytes: &[u8]) -> Result<[usize; 3], String> {
    if bytes.len() < 24 || &bytes[..8] != b"MAMBPOpb" {
        return Err("not a policy blob (too short, or no MAMBPOpb magic)".into());
    }
    let u16_at = |at: usize| usize::from(u16::from_le_bytes([bytes[at], bytes[at + 1]]));
    let version = u16_at(8);
    if version != 1 && version != 2 {
        return Err(format!(
            "blob format version {version}; this image reads 1 and 2"
        ));
    }
    let (obs, h1, h2, act) = (u16_at(16), u16_at(18), u16_at(20), u16_at(22));
    if act != 2 {
        return Err(format!(
            "the blob has {act} action outputs; the robots take 2"
        ));
    }
    if obs == 0 || h1 == 0 || h2 == 0 {
        return Err("a layer size is zero".into());
    }
    Ok([obs, h1, h2])
}

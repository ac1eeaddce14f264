//! Embeds the policy at build time.
//!
//! * `POLICY_BLOB` (required): path of one robot's `.blob` (as written by `host-trainer export`).
//! * `POLICY_OBS` (optional): path of a file of little-endian f32 observations, `obs_dim` values
//!   per row, that the image evaluates after the self-test; without it the image evaluates the
//!   blob's own golden observations.
//!
//! Both are copied into `OUT_DIR` and included with `include_bytes!`, so the image carries
//! them in flash. `memory.x` is put on the linker path for `cortex-m-rt`'s `link.x`.

use std::path::PathBuf;
use std::{env, fs};

fn main() {
    let out = PathBuf::from(env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"));
    println!("cargo:rerun-if-env-changed=POLICY_BLOB");
    println!("cargo:rerun-if-env-changed=POLICY_OBS");
    println!("cargo:rerun-if-changed=memory.x");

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

    fs::copy("memory.x", out.join("memory.x")).expect("copy memory.x");
    println!("cargo:rustc-link-search={}", out.display());
}

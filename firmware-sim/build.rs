//! Records the commit that the binaries are built from, so that a result file names the code
//! that produced it even when a pinned binary runs from a newer checkout (the run-time
//! `git rev-parse HEAD` names the checkout, not the binary).

use std::process::Command;

fn main() {
    let git = |args: &[&str]| -> Option<String> {
        let out = Command::new("git").args(args).output().ok()?;
        out.status
            .success()
            .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
    };
    let commit = git(&["rev-parse", "HEAD"]).unwrap_or_else(|| "unknown".into());
    println!("cargo:rustc-env=FIRMWARE_SIM_BUILD_COMMIT={commit}");

    // Build again when HEAD moves: HEAD itself (a branch switch or a detached checkout), the
    // branch's ref file (a commit) and packed-refs (refs packed by gc). Only files that exist
    // are named: a missing one would make Cargo rerun this script, and rebuild every crate that
    // depends on this one, on every build.
    println!("cargo:rerun-if-changed=build.rs");
    let mut watched = vec![git(&["rev-parse", "--git-path", "HEAD"])];
    if let Some(branch) = git(&["symbolic-ref", "-q", "HEAD"]) {
        watched.push(git(&["rev-parse", "--git-path", &branch]));
    }
    watched.push(git(&["rev-parse", "--git-path", "packed-refs"]));
    for path in watched.into_iter().flatten() {
        if std::path::Path::new(&path).exists() {
            println!("cargo:rerun-if-changed={path}");
        }
    }
}

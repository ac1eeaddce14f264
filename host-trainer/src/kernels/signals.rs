//! The signal policy of the trainer process.

/// Restores the default disposition of `SIGPIPE`, which the Rust runtime sets to "ignore", so
/// that a closed stdout (`host-trainer eval RUN | head -1`) ends the process quietly, as it
/// does other Unix tools, instead of a panic at the next print. Results are files written
/// atomically, so each is either complete or absent. Call it first thing in `main`, before any
/// other thread exists. Only Linux with glibc is handled; elsewhere it does nothing.
pub fn restore_default_sigpipe() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: `signal` only changes this process's disposition of one signal; it is called
    // before any other thread exists (see above), so no handler can be running.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

//! The particle world of the paper's MPE fork, and the firmware runner.
//!
//! - [`world`]: the two scenarios (`simple_spread`, `simple_tag_coop`) behind one [`world::Env`]
//!   interface shared by the trainer, the firmware runner, replay and the benchmark;
//! - [`replay`]: the conformance/debugging replay of a JSON trace (`firmware-sim replay`);
//! - [`bench`]: the environment-throughput benchmark (`firmware-sim bench`).

pub mod atomic_file;
pub mod bench;
pub mod replay;
pub mod trajectory;
pub mod validate;
pub mod world;

//! The particle world of the paper's MPE fork, and the firmware runner.
//!
//! “SPEC §n” (or “SPEC.md §n”) in this crate refers to `docs/SPEC.md` in the repository.
//!
//! - [`world`]: the two scenarios (`simple_spread`, `simple_tag_coop`) behind one [`world::Env`]
//!   interface shared by the trainer, the firmware runner, replay and the benchmark;
//! - [`replay`]: the conformance/debugging replay of a JSON trace (`firmware-sim replay`);
//! - [`bench`](mod@bench): the environment-throughput benchmark (`firmware-sim bench`);
//! - [`firmware`]: one `policy-core` firmware instance per robot (a runtime-sized actor, any
//!   layer sizes up to 256 wide), booted from its own blob and acting on its own observation
//!   only, and the swarm of N of them that runs in a [`world::swarm::SwarmWorld`] (or the
//!   3-robot [`world::Env`]) (`firmware-sim run`);
//! - [`manifest`]: `swarm.json`, written beside the blobs at export with the world's scenario
//!   spec, and the check that a set of blobs is one co-trained swarm (same run and checkpoint,
//!   team size and world, the exported blobs);
//! - [`validate`] with the [`trajectory`] file type: onboard actions and closed-loop episodes
//!   against the trainer's (`firmware-sim validate`);
//! - [`footprint`]: blob size, RAM per robot instance and time per action (`firmware-sim
//!   footprint`);
//! - [`render`]: SVG pictures of episodes like the paper's Fig. 4 (`firmware-sim run --render`),
//!   written with [`svg`], the workspace's one SVG writer (the trainer's charts use it too);
//! - [`testkit`]: seeded random policies with an independent f64 forward pass, for tests.

pub mod atomic_file;
pub mod bench;
pub mod firmware;
pub mod footprint;
pub mod manifest;
pub mod provenance;
pub mod render;
pub mod replay;
pub mod svg;
pub mod testkit;
pub mod trajectory;
pub mod validate;
pub mod world;

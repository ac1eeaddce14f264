//! Onboard actor inference for one robot, and the policy blob format.
//!
//! “SPEC §n” in this crate refers to `docs/SPEC.md` in the repository.
//!
//! This crate is what runs on each robot: `#![no_std]`, no heap, no `unsafe`. It has three
//! layers:
//! * [`actor`]: the decentralised actor of SPEC §5 (`obs → 128 → ReLU → 128 → ReLU → mean,
//!   log-std`, tanh-Gaussian head) with sizes as const generics, behind the [`Policy`] trait
//!   (deterministic [`Policy::act`], reproducible [`Policy::act_with_eps`], sampled
//!   [`Policy::sample`] with a caller-supplied `rand_core` generator and [`normal`]).
//! * [`blob`]: the versioned, CRC-checked weight file the trainer writes and the firmware reads
//!   (byte layout in `FORMAT.md`), decoded either into an owned [`Actor`] in place or as a
//!   zero-copy [`blob::ActorView`] over the bytes ([`blob::view`], or [`blob::view_aligned`] for
//!   a 4-aligned blob in flash, about as fast as the owned actor on a Cortex-M4F), plus the boot
//!   [`blob::self_test`].
//! * [`runtime`]: [`RuntimeActor`], the same actor with run-time layer sizes (any blob up to
//!   const-generic maxima, 256 wide by default) read in place from the blob, bit-identical to
//!   [`Actor`] or [`blob::ActorView`] ([`SumOrder`]).
//! * small leaves: [`crc`], [`normal`], [`error`].
//!
//! # Memory budget (scenario sizes 18-128-128-2; tag's 16-128-128-2 is 1 KiB smaller)
//! * Weights: 19,460 f32 = 77,840 bytes. In an owned [`Actor`] (77,848 bytes with the two
//!   log-std bounds; checked by a `size_of` test) kept in a `static`/`Box`/caller buffer and
//!   filled in place, or not in RAM at all with [`blob::ActorView`] reading flash.
//! * Stack per action: the two hidden activations, `4·(128+128)` = 1 KiB, plus the owned
//!   actor's list of nonzero layer inputs (`[u16; 128]`, 256 bytes) or the view's bit mask of
//!   them (32 bytes), and a few scalars; the budget is 2 KiB. Decoding copies at most
//!   [`blob::MAX_GOLDEN`] golden pairs (8·20·4 = 640 bytes) into the returned [`blob::BlobInfo`].
//!
//! # Example
//! ```
//! use policy_core::blob::{self, Algorithm, BlobMeta, GoldenRef, LayerSizes, Scenario};
//! use policy_core::{Policy, SpreadActor};
//!
//! // Trainer side: flat weights in blob order (here all 0.01) and one golden pair.
//! let flat = vec![0.01f32; SpreadActor::PARAM_COUNT];
//! let meta = BlobMeta {
//!     scenario: Scenario::SimpleSpread, agent_index: 0, algorithm: Algorithm::Mambpo,
//!     sizes: LayerSizes { obs: 18, h1: 128, h2: 128, act: 2 },
//!     log_std_min: -20.0, log_std_max: 2.0, action_scale: 5.0,
//!     seed: 1, episodes_trained: 100, run_id: *b"example-run-0001",
//!     n_robots: 3, fingerprint: blob::SIMPLE_SPREAD_FINGERPRINT,
//! };
//! let obs = [0.5f32; 18];
//! let mut reference = SpreadActor::boxed_zeroed();
//! reference.load_flat(&flat).unwrap();
//! let action = reference.act(&obs);
//! let bytes = blob::encode(&meta, &flat, &[GoldenRef { obs: &obs, action: &action }]).unwrap();
//!
//! // Robot side: check what the blob is, then run it in place from the bytes.
//! assert_eq!(blob::inspect(&bytes).unwrap().scenario, Scenario::SimpleSpread);
//! let (actor, info) = blob::view::<18, 128, 128, 2>(&bytes).unwrap();
//! blob::self_test(&actor, &info.golden, blob::SELF_TEST_TOLERANCE).unwrap();
//! let force = actor.act(&obs).map(|a| a * info.meta.action_scale);
//! assert!(force.iter().all(|f| f.abs() < 5.0));
//! ```
//!
//! A wrong observation size is a compile error, not a run-time one:
//! ```compile_fail
//! use policy_core::{Policy, SpreadActor};
//! let actor = SpreadActor::boxed_zeroed();
//! actor.act(&[0.0f32; 16]); // a tag observation given to the spread actor
//! ```
//!
//! # Features
//! `alloc` (default) adds [`blob::encode`] and [`Actor::boxed_zeroed`]; firmware builds with
//! `--no-default-features` (the no-allocation [`blob::encode_into`] is always there).
#![no_std]
#![forbid(unsafe_code)]
#![deny(missing_docs)]

#[cfg(feature = "alloc")]
extern crate alloc;

pub mod actor;
pub mod blob;
pub mod crc;
pub mod error;
pub mod normal;
pub mod runtime;

pub use actor::{Actor, Heads, Policy, Sampled};
pub use blob::{BlobInfo, BlobMeta, GoldenPair};
pub use error::{BlobError, SelfTestError, ShapeError};
pub use runtime::{RuntimeActor, SumOrder};

/// Owned weights struct; the same type as [`Actor`] (the name the issue uses for it).
pub type ActorWeights<const OBS: usize, const H1: usize, const H2: usize, const ACT: usize> =
    Actor<OBS, H1, H2, ACT>;

/// The simple_spread actor: observation 18, hidden 128/128, action 2.
pub type SpreadActor = Actor<18, 128, 128, 2>;
/// The simple_tag_coop predator actor: observation 16, hidden 128/128, action 2.
pub type TagActor = Actor<16, 128, 128, 2>;
/// Zero-copy simple_spread actor over blob bytes.
pub type SpreadActorView<'a> = blob::ActorView<'a, 18, 128, 128, 2>;
/// Zero-copy simple_tag_coop actor over blob bytes.
pub type TagActorView<'a> = blob::ActorView<'a, 16, 128, 128, 2>;

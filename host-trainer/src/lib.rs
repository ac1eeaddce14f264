//! MASAC and MAMBPO training for decentralized multi-robot policies.
//!
//! “SPEC §n” in this crate refers to `docs/SPEC.md` in the repository.
//!
//! Layers, bottom to top:
//! - [`rng`]: the seeded random streams; [`config`]: every hyperparameter;
//! - [`buffer`]: the FIFO replay buffer and batch sampling (pluggable actor-critic source);
//! - [`optim`]: the one Adam (PyTorch's arithmetic, coupled L2, global-norm clipping, AMSGrad
//!   for the world model); [`nets`]: flat parameters and
//!   the kernel functions, computed by [`fused_nets`] (hand-fused host kernels on [`dense`]),
//!   their temporaries reused through [`scratch`]; `oracle` (feature `burn-oracle`, off by
//!   default): burn's implementations that the kernels' tests compare against; [`parallel`]: agent-level threads; [`fpenv`]: subnormals flushed to zero; [`heap`]: freed
//!   tensor memory kept for reuse;
//! - [`conformance`]: the learner against vectors recorded from the authors' own code;
//! - [`masac`]: the agents' networks and one gradient step (SPEC §5);
//! - [`trainer`]: the episode loop and schedule of SPEC §4/§7, with the hook for MAMBPO's model;
//! - [`run`]: a run directory (checkpoints, metrics, progress, Ctrl-C, resume); [`progress`]:
//!   a bar with rate and ETA on a terminal, plain lines in logs;
//! - [`checkpoint`], [`metrics`], [`plot`], [`eval`], [`export`], [`mod@bench`], [`peak`]: the
//!   program's outputs; [`chart`]: the one SVG line-chart writer they and the reports use.
//!
//! The MAMBPO world model and its schedule (`model`, with its fused kernels in
//! [`ensemble_kernels`]; `mambpo`) plug into [`trainer::ModelHook`].

pub mod bench;
pub mod buffer;
pub mod chart;
pub mod checkpoint;
pub mod config;
pub mod conformance;
pub mod dense;
pub mod ensemble_kernels;
pub mod eval;
pub mod experiments;
pub mod export;
pub mod fastmath;
pub mod fpenv;
pub mod fused_nets;
pub mod heap;
pub mod mambpo;
pub mod mambpo_bench;
pub mod masac;
pub mod metrics;
pub mod model;
pub mod model_report;
pub mod nets;
pub mod optim;
#[cfg(feature = "burn-oracle")]
pub mod oracle;
pub mod parallel;
pub mod peak;
pub mod plot;
pub mod progress;
pub mod rng;
pub mod run;
pub mod scratch;
pub mod simd;
pub mod trainer;

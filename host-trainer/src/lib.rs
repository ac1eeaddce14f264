//! MASAC and MAMBPO training for decentralized multi-robot policies.
//!
//! “SPEC §n” in this crate refers to `docs/SPEC.md` in the repository.
//!
//! # Layers
//!
//! The crate is built in layers; a module uses the layers below it and never one above.
//! Bottom to top:
//!
//! - [`kernels`]: the machine. Matrix products ([`kernels::dense`], on `gemm`), the run-time
//!   choice of a wide SIMD build for element-wise loops ([`kernels::simd`], [`wide_fn!`]),
//!   branch-free fast maths, per-thread scratch buffers, the floating-point environment, the
//!   heap and signal policy, the helper threads of the parallel phases and the measured FMA
//!   peak. All of the crate's `unsafe`, `target_feature` builds and intrinsics live here,
//!   behind safe functions.
//! - [`rng`] (the seeded random streams), [`config`] (every hyperparameter), [`chart`] (the one
//!   SVG line-chart writer), [`buffer`] (the replay buffer and batch sampling) and [`optim`]
//!   (the one Adam, with an AMSGrad flag): plain building blocks.
//! - [`nn`]: the networks. The MLP's flat parameters and initialisation, the actor's
//!   tanh-Gaussian policy, the critic, the world model's ensemble, each with its hand-written
//!   forward and backward passes; with the `burn-oracle` feature also burn's implementations,
//!   which the tests compare against.
//! - [`masac`]: the agents and one gradient step (SPEC §5). [`trainer`]: the episode loop and
//!   schedule of SPEC §4/§7, with the hook ([`trainer::ModelHook`]) that [`mambpo`] fills:
//!   the world model ([`mambpo::model`]), its training and its rollouts (SPEC §6–§7).
//! - [`run`]: a run on disk (run directory, checkpoints, metrics, progress, Ctrl-C, resume,
//!   learning curve); [`eval`] (SPEC §8) and [`export`] (the firmware's policy blob) read its
//!   checkpoints.
//! - [`lab`]: measurement and experiments on top of everything else: throughput benches, the
//!   FMA peak, the world model's report, conformance with the authors' code, sweeps, reports
//!   and their cost.
//!
//! The command-line program (`src/bin/host-trainer/`) is a thin layer over [`run`], [`eval`],
//! [`export`] and [`lab`].

pub mod buffer;
pub mod chart;
pub mod config;
pub mod eval;
pub mod export;
pub mod kernels;
pub mod lab;
pub mod mambpo;
pub mod masac;
pub mod nn;
pub mod optim;
pub mod rng;
pub mod run;
pub mod trainer;

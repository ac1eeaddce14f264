//! Measurement and experiments, on top of the trainer: nothing below this folder imports it.
//!
//! - [`mod@bench`] and [`mambpo_bench`]: throughput of MASAC and MAMBPO steps against the
//!   machine's FMA peak ([`crate::kernels::peak`]);
//! - [`model_report`]: the world model's prediction quality over a run (Fig. 5);
//! - [`conformance`]: the learner against vectors recorded from the authors' own code;
//! - [`experiments`]: sweeps of runs, their aggregation, reports and cost estimates.

pub mod bench;
pub mod conformance;
pub mod experiments;
pub mod mambpo_bench;
pub mod model_report;

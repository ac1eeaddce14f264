//! The experiment layer: from a manifest of runs to the paper's figures and tables.
//!
//! * [`manifest`]: the sweep file format and its expansion into one training command per run;
//! * [`sweep`]: skip complete runs, resume interrupted ones, run the rest as child processes;
//! * [`rundir`]: reading a run directory (config, metrics log, checkpoints, evaluations);
//! * [`rundata`]: the per-run data the report works on, independent of the file layout;
//! * [`aggregate`]: the arithmetic (moving average, mean ± SEM, threshold crossing, success
//!   rates), as pure functions;
//! * [`report`]: Fig. 3, the sample-efficiency ratio, Table 1, Fig. 5, Table 3 and `SUMMARY.md`;
//! * [`paper`]: the published numbers everything is compared against;
//! * [`cost`]: what a manifest costs, from `host-trainer bench` measurements;
//! * [`cli`]: the `sweep` and `report` subcommands (arguments and drivers);
//! * [`authors`]: runs of the authors' own code imported as run directories.

pub mod aggregate;
pub mod authors;
pub mod cli;
pub mod cost;
pub mod manifest;
pub mod paper;
pub mod report;
pub mod rundata;
pub mod rundir;
pub mod sweep;

//! `host-trainer conformance`: the learner against vectors recorded from the authors' code.

use anyhow::{anyhow, Context, Result};
use std::path::PathBuf;

use crate::failure::{input, Failure};

/// `host-trainer conformance`: every file checked; status 1 if any tensor is off, 2 if a file
/// cannot be read or does not fit the trainer.
pub(crate) fn conformance(files: &[PathBuf], summary: bool) -> Result<(), Failure> {
    use host_trainer::lab::conformance::{check_file, ATOL, RTOL};
    let mut failed = Vec::new();
    for f in files {
        let report = check_file(f)
            .with_context(|| format!("conformance vectors {}", f.display()))
            .map_err(input)?;
        if !summary {
            println!("{}: {}", f.display(), report.provenance);
            print!("{}", report.table());
        }
        let verdict = if report.passes() { "PASS" } else { "FAIL" };
        println!(
            "{verdict} {}: {} tensors, worst relative error {:.3e} (tolerance {ATOL:e} + {RTOL:e} * max|x|){}",
            f.display(),
            report.rows.len(),
            report.worst_rel(),
            if report.faults.is_empty() {
                String::new()
            } else {
                format!(", {} faults", report.faults.len())
            }
        );
        if !report.passes() {
            failed.push(f.display().to_string());
        }
    }
    if failed.is_empty() {
        Ok(())
    } else {
        Err(Failure {
            status: 1,
            error: anyhow!(
                "the trainer differs from the authors' code on {}",
                failed.join(", ")
            ),
        })
    }
}

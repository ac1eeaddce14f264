//! `host-trainer export`: a checkpoint as one blob per robot, the swarm manifest and the
//! trajectory file.

use anyhow::Result;

use crate::evaluate::load_checkpoint;
use crate::failure::{input, Failure};

pub(crate) fn export(
    run: &std::path::Path,
    which: &str,
    out: &std::path::Path,
    episodes: u64,
    seed: u64,
) -> Result<(), Failure> {
    let ckpt = load_checkpoint(run, which)?;
    let provenance = format!(
        "host-trainer export {} --checkpoint {} (binary built from commit {}, run in checkout {})",
        run.display(),
        ckpt.episode,
        firmware_sim::provenance::build_commit(),
        firmware_sim::provenance::git_commit()
    );
    let summary = host_trainer::export::export(&ckpt, out, episodes, seed, &provenance).map_err(
        |e| match e {
            host_trainer::export::ExportError::Write { .. } => input(e.into()),
            other => Failure {
                status: 1,
                error: other.into(),
            },
        },
    )?;
    for b in &summary.blobs {
        println!("wrote {}", b.display());
    }
    println!(
        "wrote {} ({} closed-loop episodes, seed {seed})",
        summary.trajectories.display(),
        summary.episodes
    );
    println!(
        "wrote {} (the swarm manifest: run id, checkpoint, the world's scenario spec and each \
         robot's blob CRC)",
        summary.manifest.display()
    );
    Ok(())
}

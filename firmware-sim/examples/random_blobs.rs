//! Writes a team of seeded random-weight blobs (`robot_0.blob` … `robot_2.blob`) with golden
//! pairs, so the firmware runner, the validator and the MCU image can be tried before any
//! training run exists:
//!
//! `cargo run --release -p firmware-sim --example random_blobs -- OUT_DIR [simple_spread|simple_tag_coop] [SEED]`

use anyhow::{bail, Context};
use firmware_sim::firmware::blob_path;
use firmware_sim::testkit::{random_team, team_blobs};
use firmware_sim::world::Scenario;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(dir) = args.first() else {
        bail!("usage: random_blobs OUT_DIR [simple_spread|simple_tag_coop] [SEED]");
    };
    let scenario: Scenario = args
        .get(1)
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(Scenario::SimpleSpread);
    let seed: u64 = args
        .get(2)
        .map(|s| s.parse().context("SEED must be an integer"))
        .transpose()?
        .unwrap_or(0);
    let dir = std::path::Path::new(dir);
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let team = random_team(scenario, seed);
    for (agent, bytes) in team_blobs(&team, 4).iter().enumerate() {
        let path = blob_path(dir, agent);
        firmware_sim::atomic_file::write_atomic(&path, bytes)
            .with_context(|| format!("cannot write {}", path.display()))?;
        println!("{} ({} bytes)", path.display(), bytes.len());
    }
    Ok(())
}

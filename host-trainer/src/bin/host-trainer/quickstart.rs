//! `host-trainer quickstart`: train, evaluate, export and check the swarm in firmware-sim.

use anyhow::{anyhow, Context, Result};

use crate::evaluate::eval;
use crate::export::export;
use crate::failure::Failure;
use crate::train::{train, Overrides};

pub(crate) fn quickstart(
    scenario: &str,
    out: &std::path::Path,
    episodes: u64,
    seed: u64,
) -> Result<(), Failure> {
    let overrides = Overrides {
        scenario: Some(scenario.to_string()),
        seed: Some(seed),
        episodes: Some(episodes),
        ..Overrides::default()
    };
    train(out.to_path_buf(), None, false, &overrides)?;
    eval(out, "last", 50, 1_000_000, None)?;
    let export_dir = out.join("export");
    export(out, "last", &export_dir, 3, 1_000_000)?;
    validate_in_firmware(&export_dir)
}

/// The last step of the quickstart: boot one firmware instance per robot from the exported
/// blobs (checks + golden self-test) and compare their actions and closed-loop episodes with
/// the trainer's, exactly as `firmware-sim validate` does. Writes `DIR/validation.json`.
pub(crate) fn validate_in_firmware(export_dir: &std::path::Path) -> Result<(), Failure> {
    use firmware_sim::firmware::{Mixing, Swarm};
    use firmware_sim::validate::{
        validate, TrajectoryFile, DEFAULT_ACTION_TOLERANCE, DEFAULT_POSITION_TOLERANCE,
    };
    let runtime = |error: anyhow::Error| Failure { status: 1, error };
    let file = TrajectoryFile::read(&export_dir.join("trajectories.json"))
        .map_err(|e| runtime(e.into()))?;
    // The world is the export's own (swarm.json's spec), whatever its team size.
    let (swarm, _) = Swarm::load_export(export_dir, None, Mixing::Refuse)
        .with_context(|| format!("firmware refused the blobs in {}", export_dir.display()))
        .map_err(runtime)?;
    let report = validate(
        &swarm,
        &file,
        DEFAULT_ACTION_TOLERANCE,
        DEFAULT_POSITION_TOLERANCE,
    )
    .map_err(|e| runtime(e.into()))?;
    let path = export_dir.join("validation.json");
    let json = serde_json::to_vec_pretty(&report).map_err(|e| runtime(e.into()))?;
    firmware_sim::atomic_file::write_atomic(&path, &json)
        .with_context(|| format!("cannot write {}", path.display()))
        .map_err(runtime)?;
    for r in &report.robots {
        println!(
            "firmware robot {}: deterministic max abs {:.2e}, sampled max abs {:.2e}: {}",
            r.agent,
            r.deterministic.max_abs,
            r.sampled.max_abs,
            if r.pass { "pass" } else { "FAIL" }
        );
    }
    println!(
        "firmware closed loop: max position divergence {:.2e} over {} episodes; wrote {}",
        report.max_position_divergence,
        report.episodes.len(),
        path.display()
    );
    if report.pass {
        println!("quickstart: the firmware reproduces the trainer (tolerance {DEFAULT_ACTION_TOLERANCE:e} on actions)");
        Ok(())
    } else {
        Err(runtime(anyhow!(
            "firmware validation failed: see {}",
            path.display()
        )))
    }
}

//! Trainer → blob → firmware: the robots run exactly what the trainer trained.
//!
//! A short real MASAC run is exported with `host-trainer`'s exporter; the firmware boots each
//! robot from its blob and must (1) hold bit-identical weights, (2) pass validation against the
//! trainer's own actions, open and closed loop, and (3) report the same evaluation as the
//! trainer's evaluator on the same seeds.

mod firmware_support;

use firmware_sim::firmware::{run_swarm, FirmwareError, Mixing, Swarm};
use firmware_sim::validate::{validate, TrajectoryFile};
use firmware_sim::world::Scenario;
use firmware_support::{export_to, firmware_sim_binary, scratch_dir, short_training};
use host_trainer::config::ScenarioName;
use host_trainer::nn::Net;

/// The trainer's `W[in][out]` layers rewritten in the blob's `W[out][in]` order, written here
/// independently of the exporter.
fn pytorch_order(net: &Net) -> Vec<f32> {
    let mut out = Vec::new();
    let mut offset = 0;
    for &(fan_in, fan_out) in &net.shapes {
        let w = &net.params[offset..offset + fan_in * fan_out];
        let b = &net.params[offset + fan_in * fan_out..offset + fan_in * fan_out + fan_out];
        for o in 0..fan_out {
            for i in 0..fan_in {
                out.push(w[i * fan_out + o]);
            }
        }
        out.extend_from_slice(b);
        offset += fan_in * fan_out + fan_out;
    }
    assert_eq!(offset, net.params.len());
    out
}

#[test]
fn exported_policies_run_onboard_exactly_as_trained() {
    for (name, scenario) in [
        (ScenarioName::SimpleSpread, Scenario::SimpleSpread),
        (ScenarioName::SimpleTagCoop, Scenario::SimpleTagCoop),
    ] {
        let ckpt = short_training(name, 17);
        let dir = scratch_dir(&format!("firmware_trainer_{}", scenario.name()));
        let summary = export_to(&ckpt, &dir, 3, 2024);

        // (1) Weights: zero difference, bit for bit.
        let swarm = Swarm::load_dir(&dir, scenario, None).unwrap();
        for (robot, actor) in swarm.robots().iter().zip(&ckpt.actors) {
            let onboard: Vec<u32> = robot
                .actor()
                .flat_weights()
                .iter()
                .map(|w| w.to_bits())
                .collect();
            let trained: Vec<u32> = pytorch_order(actor).iter().map(|w| w.to_bits()).collect();
            assert_eq!(onboard, trained, "{scenario} robot {}", robot.agent());
            assert!(robot.self_test().pairs > 0);
        }

        // (2) Actions and paths against the trainer's own forward passes.
        let file = TrajectoryFile::read(&summary.trajectories).unwrap();
        let report = validate(&swarm, &file, 1e-5, 1e-4).unwrap();
        for r in &report.robots {
            println!(
                "{scenario} robot {}: det max {:.3e} rmse {:.3e} cos {:.9} | sampled max {:.3e} rmse {:.3e} cos {:.9}",
                r.agent,
                r.deterministic.max_abs,
                r.deterministic.rmse,
                r.deterministic.cosine,
                r.sampled.max_abs,
                r.sampled.rmse,
                r.sampled.cosine
            );
            assert_eq!(r.deterministic.count, 3 * 25);
        }
        println!(
            "{scenario}: closed-loop max position divergence {:.3e} over {} episodes",
            report.max_position_divergence,
            report.episodes.len()
        );
        assert!(report.pass, "{report:#?}");

        // (3) The same evaluation numbers as the trainer's evaluator on the same seeds.
        let mut swarm = swarm;
        let (onboard, _) = run_swarm(&mut swarm, 99, 20, false);
        let trainer = host_trainer::eval::evaluate(&ckpt, 20, 99).unwrap();
        println!(
            "{scenario}: onboard return {:.6} success {:.3}; trainer return {:.6} success {:.3}",
            onboard.mean_return, onboard.success_rate, trainer.mean_return, trainer.success_rate
        );
        assert!((onboard.mean_return - trainer.mean_return).abs() < 1e-3);
        assert_eq!(onboard.success_rate, trainer.success_rate);
        // Navigation has a failure breakdown on both sides, predator-prey on neither: a side
        // that lost its breakdown fails here instead of skipping the comparison.
        match (&onboard.nav_failures, &trainer.nav_failures) {
            (Some(a), Some(b)) => {
                assert_eq!(scenario, Scenario::SimpleSpread);
                assert_eq!(a.failed, b.failed);
                assert_eq!(
                    (a.collision_only, a.not_covered_only, a.both),
                    (b.collision_only, b.not_covered_only, b.both)
                );
            }
            (None, None) => assert_eq!(scenario, Scenario::SimpleTagCoop),
            (a, b) => panic!("{scenario}: failure breakdown onboard {a:?}, trainer {b:?}"),
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

/// A wrong policy that is still a valid blob: robot 1's blob from another seed's run (correct
/// scenario, agent index and CRC, its own golden pairs, so it boots). The swarm check refuses
/// it (another run); let through for the experiment, both validation checks must still fail,
/// open loop for robot 1 only and closed loop, and `firmware-sim validate --allow-mixed-swarm`
/// must exit 1.
#[test]
fn a_valid_blob_of_another_run_fails_validation() {
    let dir = scratch_dir("firmware_wrong_blob");
    let (mine, other) = (dir.join("mine"), dir.join("other"));
    std::fs::create_dir_all(&mine).unwrap();
    std::fs::create_dir_all(&other).unwrap();
    let summary = export_to(&short_training(ScenarioName::SimpleSpread, 31), &mine, 2, 5);
    export_to(
        &short_training(ScenarioName::SimpleSpread, 32),
        &other,
        2,
        5,
    );
    std::fs::copy(other.join("robot_1.blob"), mine.join("robot_1.blob")).unwrap();

    assert!(matches!(
        Swarm::load_dir(&mine, Scenario::SimpleSpread, None),
        Err(FirmwareError::MixedSwarm { .. })
    ));
    let (swarm, _) =
        Swarm::load_dir_checked(&mine, Scenario::SimpleSpread, None, Mixing::Allow).unwrap();
    let file = TrajectoryFile::read(&summary.trajectories).unwrap();
    let report = validate(&swarm, &file, 1e-5, 1e-4).unwrap();
    assert!(!report.pass);
    let passed: Vec<bool> = report.robots.iter().map(|r| r.pass).collect();
    assert_eq!(passed, vec![true, false, true], "open loop per robot");
    assert!(
        report.robots[1].deterministic.max_abs > 1e-2,
        "{:?}",
        report.robots[1]
    );
    assert!(
        report.max_position_divergence > 1e-2,
        "closed loop: {}",
        report.max_position_divergence
    );
    assert!(
        report.episodes.iter().all(|e| !e.pass),
        "{:?}",
        report.episodes
    );

    let bin = firmware_sim_binary();
    let out = std::process::Command::new(&bin)
        .args(["validate", "--allow-mixed-swarm", "--blobs"])
        .arg(&mine)
        .arg("--trajectories")
        .arg(&summary.trajectories)
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

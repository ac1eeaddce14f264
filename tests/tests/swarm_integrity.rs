//! Swarm integrity: co-trained policies only work together, so a set of blobs that is not one
//! swarm (another run, another checkpoint, not the exported blob, a robot missing from the
//! manifest) is refused by `firmware-sim run` and `validate`, naming the robots and what
//! differs, unless the experiment asks for a mixed swarm.

mod firmware_support;

use firmware_sim::firmware::{FirmwareError, Mixing, Swarm};
use firmware_sim::manifest::{Reference, SwarmDifference, SwarmManifest, MANIFEST_FILE};
use firmware_sim::world::Scenario;
use firmware_support::{
    export_to, firmware_sim_binary as firmware_sim, scratch_dir, short_training,
};
use host_trainer::config::ScenarioName;
use std::path::Path;
use std::process::Command;

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        std::fs::copy(entry.path(), to.join(entry.file_name())).unwrap();
    }
}

fn mixed(dir: &Path) -> Vec<SwarmDifference> {
    match Swarm::load_dir(dir, Scenario::SimpleSpread, None) {
        Err(FirmwareError::MixedSwarm { differences }) => {
            let (_, check) =
                Swarm::load_dir_checked(dir, Scenario::SimpleSpread, None, Mixing::Allow).unwrap();
            assert_eq!(check.differences, differences);
            differences
        }
        Err(other) => panic!("{}: expected a mixed swarm, got {other}", dir.display()),
        Ok(_) => panic!("{}: a mixed swarm was accepted", dir.display()),
    }
}

#[test]
fn export_writes_a_manifest_that_matches_its_blobs() {
    let dir = scratch_dir("swarm_manifest");
    let ckpt = short_training(ScenarioName::SimpleSpread, 41);
    let summary = export_to(&ckpt, &dir, 1, 3);
    let manifest = SwarmManifest::read_if_present(&summary.manifest)
        .unwrap()
        .unwrap();
    assert_eq!(summary.manifest, dir.join(MANIFEST_FILE));
    assert_eq!(
        (
            manifest.checkpoint_episodes,
            manifest.seed,
            manifest.scenario.as_str(),
            manifest.algorithm.as_str()
        ),
        (ckpt.episode, 41, "simple_spread", "masac")
    );
    assert_eq!(manifest.robots.len(), 3);
    for (i, robot) in manifest.robots.iter().enumerate() {
        let bytes = std::fs::read(dir.join(&robot.file)).unwrap();
        let meta = policy_core::blob::inspect(&bytes).unwrap();
        assert_eq!(
            (robot.agent, robot.file.as_str()),
            (i, &*format!("robot_{i}.blob"))
        );
        assert_eq!(robot.bytes, bytes.len() as u64);
        // The CRC recomputed here over everything before it, not read from the blob.
        let crc = policy_core::crc::crc32(&bytes[..bytes.len() - 4]);
        assert_eq!(robot.crc32, format!("{crc:08x}"));
        assert_eq!(meta.run_id_text().to_string(), manifest.run_id);
        // The trainer's run id is 16 hex digits of a hash, printed as they are.
        assert!(
            manifest.run_id.len() == 16 && manifest.run_id.chars().all(|c| c.is_ascii_hexdigit()),
            "{}",
            manifest.run_id
        );
    }
    let (_, check) =
        Swarm::load_dir_checked(&dir, Scenario::SimpleSpread, None, Mixing::Refuse).unwrap();
    assert!(check.manifest && check.differences.is_empty(), "{check:?}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn blobs_that_are_not_one_swarm_are_refused_and_named() {
    let dir = scratch_dir("swarm_mixed");
    let ckpt = short_training(ScenarioName::SimpleSpread, 43);
    let mine = dir.join("mine");
    export_to(&ckpt, &mine, 1, 3);
    let other = dir.join("other");
    export_to(
        &short_training(ScenarioName::SimpleSpread, 44),
        &other,
        1,
        3,
    );
    // The same run's weights as if exported at another checkpoint.
    let later = dir.join("later");
    let mut at_300 = ckpt.clone();
    at_300.episode = 300;
    export_to(&at_300, &later, 1, 3);
    let manifest = SwarmManifest::read_if_present(&mine.join(MANIFEST_FILE))
        .unwrap()
        .unwrap();
    let run_of = |d: &Path| {
        SwarmManifest::read_if_present(&d.join(MANIFEST_FILE))
            .unwrap()
            .unwrap()
            .run_id
    };

    // Robot 1 from another run: its run id and seed differ from the manifest's, and it is not
    // the blob the manifest lists.
    let case = dir.join("foreign");
    copy_dir(&mine, &case);
    std::fs::copy(other.join("robot_1.blob"), case.join("robot_1.blob")).unwrap();
    let d = mixed(&case);
    assert_eq!(d.len(), 3, "{d:?}");
    assert_eq!(
        d[0],
        SwarmDifference::Field {
            robot: 1,
            field: "run id",
            found: run_of(&other),
            expected: manifest.run_id.clone(),
            reference: Reference::Manifest,
        }
    );
    assert!(
        matches!(&d[1], SwarmDifference::Field { robot: 1, field: "seed", found, expected, .. } if found == "44" && expected == "43")
    );
    assert!(matches!(&d[2], SwarmDifference::Crc { robot: 1, .. }));

    // Robot 2 from another checkpoint of the same run.
    let case = dir.join("stale");
    copy_dir(&mine, &case);
    std::fs::copy(later.join("robot_2.blob"), case.join("robot_2.blob")).unwrap();
    let d = mixed(&case);
    let text: Vec<String> = d.iter().map(ToString::to_string).collect();
    assert_eq!(
        text,
        vec![
            format!(
                "robot 2: checkpoint is 300, the manifest's is {}",
                ckpt.episode
            ),
            text[1].clone(),
        ]
    );
    assert!(text[1].starts_with("robot 2: blob CRC-32 is "), "{text:?}");

    // Without a manifest, robot 0's header is the reference: the stale robot is still found.
    std::fs::remove_file(case.join(MANIFEST_FILE)).unwrap();
    let d = mixed(&case);
    assert!(
        matches!(
            &d[..],
            [SwarmDifference::Field {
                robot: 2,
                field: "checkpoint",
                reference: Reference::Robot0,
                ..
            }]
        ),
        "{d:?}"
    );

    // The manifest of another export: every robot's CRC differs.
    let case = dir.join("manifest_of_other_export");
    copy_dir(&mine, &case);
    std::fs::copy(later.join(MANIFEST_FILE), case.join(MANIFEST_FILE)).unwrap();
    let d = mixed(&case);
    let crc_robots: Vec<usize> = d
        .iter()
        .filter_map(|x| match x {
            SwarmDifference::Crc { robot, .. } => Some(*robot),
            _ => None,
        })
        .collect();
    assert_eq!(crc_robots, vec![0, 1, 2], "{d:?}");

    // A manifest that lists only two robots.
    let case = dir.join("short_manifest");
    copy_dir(&mine, &case);
    let mut two = manifest.clone();
    two.robots.truncate(2);
    two.write(&case.join(MANIFEST_FILE)).unwrap();
    let d = mixed(&case);
    assert!(
        matches!(&d[..], [SwarmDifference::Robots { listed, expected: 3 }] if listed.len() == 2),
        "{d:?}"
    );

    // A damaged manifest is an error of its own, not a pass.
    std::fs::write(case.join(MANIFEST_FILE), "{ not json").unwrap();
    let err = Swarm::load_dir(&case, Scenario::SimpleSpread, None).unwrap_err();
    assert!(matches!(err, FirmwareError::Manifest(_)), "{err}");

    // The command line: refused with exit 2, naming the robot and the way out; allowed with
    // the flag, with each difference as a warning.
    let foreign = dir.join("foreign");
    let o = Command::new(firmware_sim())
        .args([
            "run",
            "--scenario",
            "simple_spread",
            "--episodes",
            "1",
            "--blobs",
        ])
        .arg(&foreign)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("robot 1: run id is") && err.contains("--allow-mixed-swarm"),
        "{err}"
    );
    let o = Command::new(firmware_sim())
        .args([
            "run",
            "--scenario",
            "simple_spread",
            "--episodes",
            "1",
            "--allow-mixed-swarm",
            "--blobs",
        ])
        .arg(&foreign)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert_eq!(
        err.matches("warning: mixed swarm: robot 1:").count(),
        3,
        "{err}"
    );
    let o = Command::new(firmware_sim())
        .args(["validate", "--blobs"])
        .arg(&foreign)
        .arg("--trajectories")
        .arg(foreign.join("trajectories.json"))
        .output()
        .unwrap();
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    // The exported swarm itself runs without a word about mixing.
    let o = Command::new(firmware_sim())
        .args([
            "run",
            "--scenario",
            "simple_spread",
            "--episodes",
            "1",
            "--blobs",
        ])
        .arg(&mine)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.success() && !err.contains("mixed") && !err.contains("note:"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

//! N-robot swarms through the firmware runner, as a user calls it: six robots of a k-nearest
//! navigation world (random weights from the testkit, whose f64 forward pass is the "trainer"),
//! exported with a format-2 `swarm.json` carrying the spec. `run` and `validate` (against the
//! trainer's actions and closed-loop episodes) and `footprint` pass; blobs whose team size,
//! world fingerprint or count differ from the world are refused before anything runs, with exit
//! status 2 and both values in the message; version-1 exports keep running in their preset.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use firmware_sim::firmware::{blob_path, Mixing, Swarm, WorldIdentity};
use firmware_sim::manifest::{SwarmManifest, MANIFEST_FILE};
use firmware_sim::testkit::{random_swarm_team, swarm_blobs, swarm_trajectories};
use firmware_sim::world::swarm::{ObservationMode, ScenarioSpec};
use policy_core::blob;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_firmware-sim"))
}

fn run(cmd: &mut Command) -> (i32, String, String) {
    let Output {
        status,
        stdout,
        stderr,
    } = cmd.output().unwrap();
    (
        status.code().unwrap_or(-1),
        String::from_utf8_lossy(&stdout).into_owned(),
        String::from_utf8_lossy(&stderr).into_owned(),
    )
}

fn arg(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Six robots, six landmarks, each robot seeing its 3 nearest robots and landmarks.
fn k_nearest_spec(n: usize) -> ScenarioSpec {
    let mut s = ScenarioSpec::simple_spread();
    s.robots.count = n;
    s.landmarks.count = n;
    s.observation = ObservationMode::KNearest {
        robots: 3,
        landmarks: 3,
        obstacles: 0,
    };
    s
}

/// An export directory for `spec`: blobs (hidden 48/32), trajectories and the manifest.
fn export_dir(name: &str, spec: &ScenarioSpec, seed: u64) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("fw_swarm_{name}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let world = WorldIdentity::of(spec).unwrap();
    let team = random_swarm_team(&world, (48, 32), seed);
    let blobs = swarm_blobs(&team, 3);
    for (i, b) in blobs.iter().enumerate() {
        std::fs::write(blob_path(&dir, i), b).unwrap();
    }
    swarm_trajectories(&team, 4, 2)
        .write(&dir.join("trajectories.json"))
        .unwrap();
    let metas: Vec<_> = blobs.iter().map(|b| blob::inspect(b).unwrap()).collect();
    SwarmManifest::describe_world(&metas, &blobs, spec)
        .write(&dir.join(MANIFEST_FILE))
        .unwrap();
    dir
}

#[test]
fn six_robots_run_and_validate_against_the_trainer() {
    let spec = k_nearest_spec(6);
    let dir = export_dir("ok", &spec, 60);
    let (code, stdout, stderr) = run(bin().args(["run", "--blobs", arg(&dir), "--episodes", "4"]));
    assert_eq!(code, 0, "{stderr}");
    let summary: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(summary["n_robots"], 6);
    assert_eq!(summary["episodes"], 4);
    assert_eq!(
        summary["fingerprint"],
        format!("{:016x}", spec.fingerprint())
    );
    assert_eq!(summary["task"], "navigation");
    for i in 0..6 {
        assert!(stderr.contains(&format!("robot {i}: booted")), "{stderr}");
    }

    let (code, stdout, stderr) = run(bin().args([
        "validate",
        "--blobs",
        arg(&dir),
        "--trajectories",
        arg(&dir.join("trajectories.json")),
    ]));
    assert_eq!(code, 0, "{stderr}");
    let report: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(report["pass"], true);
    assert_eq!(report["robots"].as_array().unwrap().len(), 6);
    assert_eq!(report["episodes"].as_array().unwrap().len(), 2);
    assert!(report["unchecked_robots"].as_array().unwrap().is_empty());

    let (code, stdout, stderr) = run(bin().args([
        "footprint",
        "--blobs",
        arg(&dir),
        "--actions",
        "200",
        "--runs",
        "1",
    ]));
    assert_eq!(code, 0, "{stderr}");
    let fp: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    // 22 → 48 → 32 → (2, 2).
    let params = 48 * 22 + 48 + 32 * 48 + 32 + 2 * (2 * 32 + 2);
    assert_eq!(fp["memory"]["weight_params"], params);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_library_runs_the_same_six_robots_in_the_swarm_world() {
    let spec = k_nearest_spec(6);
    let dir = export_dir("lib", &spec, 61);
    let (mut swarm, check) = Swarm::load_export(&dir, None, Mixing::Refuse).unwrap();
    assert!(check.manifest && check.differences.is_empty());
    assert_eq!(swarm.robots().len(), 6);
    let file =
        firmware_sim::validate::TrajectoryFile::read(&dir.join("trajectories.json")).unwrap();
    let report = firmware_sim::validate::validate(&swarm, &file, 1e-5, 1e-4).unwrap();
    assert!(report.pass, "{report:#?}");
    // Each closed-loop episode again, by hand: the firmware's actions are the trainer's.
    let mut world = swarm.new_world().unwrap();
    for ep in &file.episodes {
        let mut t = 0;
        swarm
            .run_world_episode(&mut world, ep.seed, ep.episode, |_, step| {
                if let Some((actions, _)) = step {
                    assert_eq!(actions.len(), 6);
                    for (a, b) in actions.iter().zip(&ep.actions[t]) {
                        for d in 0..2 {
                            assert!((a[d] - f64::from(b[d])).abs() < 1e-5);
                        }
                    }
                    t += 1;
                }
            })
            .unwrap();
        assert_eq!(t, spec.episode_len);
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Replaces robot `k`'s blob with robot `k` of another export and refreshes the manifest (so
/// that only the world check can object).
fn swap_in(dir: &Path, other: &Path, k: usize, spec: &ScenarioSpec) {
    std::fs::copy(blob_path(other, k), blob_path(dir, k)).unwrap();
    let blobs: Vec<Vec<u8>> = (0..spec.robots.count)
        .map(|i| std::fs::read(blob_path(dir, i)).unwrap())
        .collect();
    let metas: Vec<_> = blobs.iter().map(|b| blob::inspect(b).unwrap()).collect();
    SwarmManifest::describe_world(&metas, &blobs, spec)
        .write(&dir.join(MANIFEST_FILE))
        .unwrap();
}

#[test]
fn blobs_of_another_team_size_world_or_count_are_refused_naming_both_values() {
    let spec = k_nearest_spec(6);
    let traj = |dir: &Path| dir.join("trajectories.json");

    // Robot 2 trained in a team of 5 (k-nearest: the same 22-number observation).
    let five = export_dir("five", &k_nearest_spec(5), 70);
    let dir = export_dir("team", &spec, 71);
    swap_in(&dir, &five, 2, &spec);
    for cmd in [
        vec!["run", "--blobs", arg(&dir)],
        vec![
            "validate",
            "--blobs",
            arg(&dir),
            "--trajectories",
            arg(&traj(&dir)),
        ],
        vec!["footprint", "--blobs", arg(&dir)],
    ] {
        let (code, stdout, stderr) = run(bin().args(&cmd));
        assert_eq!(code, 2, "{cmd:?}: {stderr}");
        assert!(stdout.is_empty(), "nothing ran: {stdout}");
        let want =
            "robot 2: blob was trained in a team of 5 robots (n_robots), but the world has 6";
        assert!(stderr.contains(want), "{cmd:?}: {stderr}");
    }

    // Robot 3 trained in another six-robot world (a harsher collision penalty).
    let mut harsh = spec;
    harsh.reward.collision_penalty = 3.0;
    let other = export_dir("harsh", &harsh, 72);
    let dir = export_dir("world", &spec, 73);
    swap_in(&dir, &other, 3, &spec);
    let (code, stdout, stderr) = run(bin().args(["run", "--blobs", arg(&dir)]));
    assert_eq!(code, 2, "{stderr}");
    assert!(stdout.is_empty());
    let want = format!(
        "robot 3: blob was trained in world {:#018x} (scenario fingerprint), but the swarm runs \
         world {:#018x}",
        harsh.fingerprint(),
        spec.fingerprint()
    );
    assert!(stderr.contains(&want), "{stderr}");
    // A mixed swarm may be allowed; a foreign world may not.
    let (code, _, stderr) = run(bin().args(["run", "--blobs", arg(&dir), "--allow-mixed-swarm"]));
    assert_eq!(code, 2, "{stderr}");

    // Five blobs for a six-robot world, and seven.
    let dir = export_dir("count", &spec, 74);
    std::fs::remove_file(blob_path(&dir, 5)).unwrap();
    let (code, _, stderr) = run(bin().args(["run", "--blobs", arg(&dir)]));
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains("the world has 6 robots, but there are 5 blobs"),
        "{stderr}"
    );
    std::fs::copy(blob_path(&dir, 4), blob_path(&dir, 5)).unwrap();
    std::fs::copy(blob_path(&dir, 4), blob_path(&dir, 6)).unwrap();
    let (code, _, stderr) = run(bin().args(["run", "--blobs", arg(&dir)]));
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains("the world has 6 robots, but there are 7 blobs"),
        "{stderr}"
    );

    // A manifest whose spec was edited after export no longer hashes to its fingerprint.
    let dir = export_dir("edited", &spec, 75);
    let path = dir.join(MANIFEST_FILE);
    let text = std::fs::read_to_string(&path).unwrap();
    let edited = text.replacen("\"episode_len\": 25", "\"episode_len\": 30", 1);
    assert_ne!(text, edited);
    std::fs::write(&path, edited).unwrap();
    let (code, _, stderr) = run(bin().args(["run", "--blobs", arg(&dir)]));
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("hashes to"), "{stderr}");
    for d in [five, other] {
        std::fs::remove_dir_all(d).unwrap();
    }
}

/// The committed exports under `results/` (version-1 blobs; two without a manifest, two with
/// a format-1 one) run and validate in their preset world, and print byte for byte what
/// `firmware-sim` printed when those results were recorded (before version 2 and the swarm
/// runner), on the same 250 episodes of seed 1000000.
#[test]
fn version_1_exports_reproduce_their_recorded_outputs_byte_for_byte() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../results");
    for (dir, scenario, run_file, validate_file) in [
        (
            "masac-g1-seed1/spread/export",
            "simple_spread",
            "firmware_run.json",
            "validation.json",
        ),
        (
            "masac-g1-seed1/tag/export",
            "simple_tag_coop",
            "firmware_run.json",
            "validation.json",
        ),
        (
            "table1-masac-g1/spread-masac-g1-s1/export",
            "simple_spread",
            "run_seed1000000.json",
            "validate.json",
        ),
        (
            "table1-masac-g1/spread-masac-g1-s2/export",
            "simple_spread",
            "run_seed1000000.json",
            "validate.json",
        ),
    ] {
        let dir = root.join(dir);
        let args = ["--episodes", "250", "--seed", "1000000"];
        let (code, stdout, stderr) = run(bin().args(["run", "--blobs", arg(&dir)]).args(args));
        assert_eq!(code, 0, "{stderr}");
        assert_eq!(stdout, std::fs::read_to_string(dir.join(run_file)).unwrap());
        let (code, named, stderr) = run(bin()
            .args(["run", "--blobs", arg(&dir), "--scenario", scenario])
            .args(args));
        assert_eq!(code, 0, "{stderr}");
        assert_eq!(named, stdout);
        let (code, stdout, stderr) = run(bin().args([
            "validate",
            "--blobs",
            arg(&dir),
            "--trajectories",
            arg(&dir.join("trajectories.json")),
        ]));
        assert_eq!(code, 0, "{stderr}");
        assert_eq!(
            stdout,
            std::fs::read_to_string(dir.join(validate_file)).unwrap()
        );
    }
}

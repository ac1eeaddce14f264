//! The `run`, `validate` and `footprint` subcommands as a user calls them: output formats, exit
//! statuses (0 ok, 1 a failed validation, 2 bad input) and error messages that name the robot.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use firmware_sim::firmware::blob_path;
use firmware_sim::testkit::{random_team, reference_trajectories, team_blobs};
use firmware_sim::world::Scenario;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_firmware-sim"))
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("fw_cli_{name}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A directory with a random team's blobs and, from the same team, a trajectory file.
fn team_dir(name: &str, scenario: Scenario) -> PathBuf {
    let dir = scratch(name);
    let team = random_team(scenario, 8);
    for (agent, bytes) in team_blobs(&team, 2).iter().enumerate() {
        std::fs::write(blob_path(&dir, agent), bytes).unwrap();
    }
    reference_trajectories(&team, 3, 2)
        .write(&dir.join("trajectories.json"))
        .unwrap();
    dir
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

#[test]
fn run_prints_and_writes_the_summary_and_renders_pictures() {
    let dir = team_dir("run", Scenario::SimpleSpread);
    let out = dir.join("summary.json");
    let pics = dir.join("pics");
    let (code, stdout, stderr) = run(bin().args([
        "run",
        "--blobs",
        arg(&dir),
        "--scenario",
        "simple_spread",
        "--episodes",
        "6",
        "--seed",
        "4",
        "--render",
        arg(&pics),
        "--render-episodes",
        "2",
        "--out",
        arg(&out),
    ]));
    assert_eq!(code, 0, "{stderr}");
    let printed: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let written: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(printed, written);
    assert_eq!(written["episodes"], 6);
    assert_eq!(written["seed"], 4);
    assert_eq!(written["scenario"], "simple_spread");
    let rate = written["success_rate"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&rate));
    let f = &written["nav_failures"];
    let sum = f["collision_only"].as_f64().unwrap()
        + f["not_covered_only"].as_f64().unwrap()
        + f["both"].as_f64().unwrap();
    // Fractions of the failed episodes: they add up to 1 whenever something failed.
    if f["failed"].as_u64().unwrap() > 0 {
        assert!((sum - 1.0).abs() < 1e-12);
    }
    let mut names: Vec<String> = std::fs::read_dir(&pics)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(
        names,
        [
            "simple_spread_seed4_episode0000.svg",
            "simple_spread_seed4_episode0001.svg"
        ]
    );
    assert!(stderr.contains("robot 2: booted, self-test passed"));
    // Rendered to pixels, every robot's path shows in its own colour.
    for name in &names {
        let svg = std::fs::read_to_string(pics.join(name)).unwrap();
        assert!(!svg.contains("NaN"), "{name}");
        for colour in ["#1f77b4", "#ff7f0e", "#9467bd"] {
            let n = pixels_of(&svg, colour);
            assert!(n >= 50, "{name}: {n} pixels of {colour}");
        }
    }

    // The same command again gives the same numbers; --stochastic gives other ones.
    let (_, again, _) = run(bin().args([
        "run",
        "--blobs",
        arg(&dir),
        "--scenario",
        "simple_spread",
        "--episodes",
        "6",
        "--seed",
        "4",
    ]));
    assert_eq!(
        serde_json::from_str::<serde_json::Value>(&again).unwrap(),
        written
    );
    let (code, noisy, _) = run(bin().args([
        "run",
        "--blobs",
        arg(&dir),
        "--scenario",
        "simple_spread",
        "--episodes",
        "6",
        "--seed",
        "4",
        "--stochastic",
    ]));
    assert_eq!(code, 0);
    let noisy: serde_json::Value = serde_json::from_str(&noisy).unwrap();
    assert_eq!(noisy["stochastic"], true);
    assert_ne!(noisy["mean_return"], written["mean_return"]);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_blobs_exit_2_naming_the_robot() {
    let dir = team_dir("bad", Scenario::SimpleSpread);
    let mut bytes = std::fs::read(blob_path(&dir, 1)).unwrap();
    bytes[4000] ^= 0x10;
    std::fs::write(blob_path(&dir, 1), &bytes).unwrap();
    let (code, _, stderr) =
        run(bin().args(["run", "--blobs", arg(&dir), "--scenario", "simple_spread"]));
    assert_eq!(code, 2);
    assert!(
        stderr.contains("robot 1: invalid blob: CRC-32 mismatch"),
        "{stderr}"
    );

    std::fs::write(blob_path(&dir, 1), &bytes[..bytes.len() / 2]).unwrap();
    let (code, _, stderr) = run(bin().args([
        "validate",
        "--blobs",
        arg(&dir),
        "--trajectories",
        arg(&dir.join("trajectories.json")),
    ]));
    assert_eq!(code, 2);
    assert!(
        stderr.contains("robot 1: invalid blob: blob truncated"),
        "{stderr}"
    );

    let (code, _, stderr) =
        run(bin().args(["run", "--blobs", arg(&dir), "--scenario", "simple_tag_coop"]));
    assert_eq!(code, 2);
    assert!(
        stderr.contains("robot 0: blob is for scenario simple_spread"),
        "{stderr}"
    );

    std::fs::remove_file(blob_path(&dir, 2)).unwrap();
    let (code, _, stderr) = run(bin().args([
        "footprint",
        "--blobs",
        arg(&dir),
        "--scenario",
        "simple_spread",
    ]));
    assert_eq!(code, 2);
    assert!(stderr.contains("robot 2: cannot read blob"), "{stderr}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn validate_passes_on_matching_files_and_exits_1_on_a_mismatch() {
    let dir = team_dir("validate", Scenario::SimpleTagCoop);
    let traj = dir.join("trajectories.json");
    let report = dir.join("report.json");
    let (code, stdout, stderr) = run(bin().args([
        "validate",
        "--blobs",
        arg(&dir),
        "--trajectories",
        arg(&traj),
        "--out",
        arg(&report),
    ]));
    assert_eq!(code, 0, "{stderr}");
    let doc: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(doc["pass"], true);
    assert_eq!(doc["robots"].as_array().unwrap().len(), 3);
    assert_eq!(doc["episodes"].as_array().unwrap().len(), 2);
    assert!(report.exists());
    assert!(stderr.contains("validation passed"));

    // Shift one recorded trainer action by 1e-3: robot 0 fails, exit 1.
    let mut file = firmware_sim::validate::TrajectoryFile::read(&traj).unwrap();
    file.robots[0].records[5].det_action[1] += 1e-3;
    file.write(&traj).unwrap();
    let (code, stdout, stderr) = run(bin().args([
        "validate",
        "--blobs",
        arg(&dir),
        "--trajectories",
        arg(&traj),
    ]));
    assert_eq!(code, 1, "{stderr}");
    let doc: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(doc["pass"], false);
    assert_eq!(doc["robots"][0]["pass"], false);
    assert_eq!(doc["robots"][1]["pass"], true);
    assert!(
        stderr.contains("robot 0: deterministic max abs 1.000e-3"),
        "{stderr}"
    );

    // A file that is not a trajectory file, and a bad tolerance: input errors.
    std::fs::write(&traj, "[1, 2, 3]").unwrap();
    let (code, _, stderr) = run(bin().args([
        "validate",
        "--blobs",
        arg(&dir),
        "--trajectories",
        arg(&traj),
    ]));
    assert_eq!(code, 2);
    assert!(stderr.contains("not a valid trajectory file"), "{stderr}");
    let (code, _, stderr) = run(bin().args([
        "validate",
        "--blobs",
        arg(&dir),
        "--trajectories",
        arg(&traj),
        "--tolerance",
        "NaN",
    ]));
    assert_eq!(code, 2);
    assert!(stderr.contains("--tolerance"), "{stderr}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn footprint_reports_memory_and_timing() {
    let dir = team_dir("footprint", Scenario::SimpleSpread);
    let log = dir.join("mcu.log");
    std::fs::write(
        &log,
        "stack control_step_bytes=1692\nsystick control_step_ticks=2211 nop100k_ticks=2510\n",
    )
    .unwrap();
    let (code, stdout, stderr) = run(bin().args([
        "footprint",
        "--blobs",
        arg(&dir),
        "--scenario",
        "simple_spread",
        "--actions",
        "200",
        "--runs",
        "3",
        "--mcu-log",
        arg(&log),
    ]));
    assert_eq!(code, 0, "{stderr}");
    let doc: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let m = &doc["memory"];
    // SPEC §5 sizes: 18·128 + 128 + 128·128 + 128 + 2·(2·128 + 2) parameters.
    assert_eq!(m["weight_params"], 19_460);
    assert_eq!(m["weight_bytes"], 77_840);
    assert_eq!(
        m["blob_bytes"].as_u64().unwrap(),
        std::fs::metadata(blob_path(&dir, 0)).unwrap().len()
    );
    assert_eq!(doc["timing"]["runs"], 3);
    assert!(doc["timing"]["owned_ns_per_action"].as_f64().unwrap() > 0.0);
    assert_eq!(doc["mcu"]["control_step_stack_bytes"], 1692);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Renders `svg` and counts the opaque pixels within 40 of `colour` on every channel.
fn pixels_of(svg: &str, colour: &str) -> usize {
    let tree = resvg::usvg::Tree::from_str(svg, &resvg::usvg::Options::default()).unwrap();
    let size = tree.size().to_int_size();
    let mut pixmap = resvg::tiny_skia::Pixmap::new(size.width(), size.height()).unwrap();
    resvg::render(
        &tree,
        resvg::tiny_skia::Transform::default(),
        &mut pixmap.as_mut(),
    );
    let v = u32::from_str_radix(colour.trim_start_matches('#'), 16).unwrap();
    let want = [
        (v >> 16) as i32 & 255,
        (v >> 8) as i32 & 255,
        v as i32 & 255,
    ];
    pixmap
        .pixels()
        .iter()
        .filter(|p| {
            let got = [p.red() as i32, p.green() as i32, p.blue() as i32];
            p.alpha() > 200 && got.iter().zip(&want).all(|(a, b)| (a - b).abs() <= 40)
        })
        .count()
}

//! The bare-metal Cortex-M4F image (`firmware-sim/mcu`) under QEMU, against the host and the
//! trainer.
//!
//! A short real training run is exported; robot 0's blob and some of its recorded observations
//! are embedded into the image at build time; QEMU (`mps2-an386`, semihosting) runs it; the
//! actions it prints as f32 bits are compared with policy-core on the host (the same zero-copy
//! code path: bit-identical), with the owned actor the simulated swarm uses, and with the
//! trainer's own actions (tolerance). A second image with a wrong golden pair must refuse to
//! start with a non-zero exit. Flash and RAM use are read from the ELF's section headers. A
//! second test embeds one robot of a six-robot k-nearest navigation swarm (a 22-number
//! observation, hidden 64/40: sizes the image learns from the blob at build time) and checks
//! the same agreement.
//!
//! Needs `qemu-system-arm` (or `QEMU_SYSTEM_ARM=path`) and the `thumbv7em-none-eabihf` target;
//! without them the test says SKIPPED and why (`.ci/run` installs both).

mod firmware_support;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use firmware_sim::firmware::{blob_path, Robot};
use firmware_sim::manifest::SwarmManifest;
use firmware_sim::testkit::ReferencePolicy;
use firmware_sim::validate::TrajectoryFile;
use firmware_sim::world::{Scenario, MAX_OBS_DIM};
use firmware_support::{export_to, scratch_dir, short_training};
use host_trainer::config::ScenarioName;
use policy_core::blob::{self, GoldenRef};
use policy_core::Policy;

/// The emulator, overridable with `QEMU_SYSTEM_ARM=/path/to/qemu-system-arm`.
fn qemu() -> String {
    std::env::var("QEMU_SYSTEM_ARM").unwrap_or_else(|_| "qemu-system-arm".into())
}
const TARGET: &str = "thumbv7em-none-eabihf";
/// Observations evaluated by the image.
const ROWS: usize = 12;

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Why the test cannot run here, if it cannot.
fn missing_tools() -> Option<String> {
    let found = Command::new(qemu())
        .arg("--version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status();
    if !matches!(found, Ok(s) if s.success()) {
        return Some(format!(
            "{} not found (Debian: apt-get install qemu-system-arm)",
            qemu()
        ));
    }
    let rustc = std::env::var("RUSTC").unwrap_or_else(|_| "rustc".into());
    let libdir = Command::new(rustc)
        .args(["--print", "target-libdir", "--target", TARGET])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| PathBuf::from(String::from_utf8_lossy(&o.stdout).trim()));
    let has_core = libdir
        .and_then(|d| std::fs::read_dir(d).ok())
        .is_some_and(|mut entries| {
            entries
                .any(|e| e.is_ok_and(|e| e.file_name().to_string_lossy().starts_with("libcore-")))
        });
    if !has_core {
        return Some(format!(
            "Rust target {TARGET} not installed (rustup target add {TARGET})"
        ));
    }
    None
}

/// Builds the image with `blob` and `obs` embedded for the memory layout `memory`
/// (`mps2-an386` or `stm32f405`, see the image's build.rs) with cargo `features`; returns the
/// ELF path.
fn build_image(blob: &Path, obs: &Path, memory: &str, features: &str) -> PathBuf {
    let mcu = workspace().join("firmware-sim/mcu");
    // Beside the outer build's own target directory when it has one of its own.
    let target_dir = std::env::var_os("CARGO_TARGET_DIR")
        .map_or_else(|| workspace().join("target"), PathBuf::from)
        .join("mcu");
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut cmd = Command::new(cargo);
    cmd.current_dir(&mcu)
        .args(["build", "--release", "--features", features])
        .env("POLICY_BLOB", blob)
        .env("POLICY_OBS", obs)
        .env("MCU_MEMORY", memory)
        .env("CARGO_TARGET_DIR", &target_dir);
    // The outer `cargo test` exports its own build settings; the image has its own (.cargo/).
    for (key, _) in std::env::vars() {
        if (key.starts_with("CARGO_") && key != "CARGO_HOME") || key.contains("RUSTFLAGS") {
            cmd.env_remove(key);
        }
    }
    cmd.env("CARGO_TARGET_DIR", &target_dir);
    let out = cmd.output().expect("run cargo for the MCU image");
    assert!(
        out.status.success(),
        "building the MCU image failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    target_dir.join(TARGET).join("release/policy-mcu")
}

/// Runs the image on QEMU board `machine` (`mps2-an386`: a Cortex-M4F; `netduinoplus2`: an
/// STM32F405) with `-icount` (instruction-counting virtual clock); returns the exit code and
/// the semihosting output.
fn run_image(elf: &Path, machine: &str) -> (i32, String) {
    let mut child = Command::new(qemu())
        .args(["-machine", machine])
        .args([
            "-nographic",
            "-monitor",
            "none",
            "-semihosting-config",
            "enable=on,target=native",
            "-icount",
            "shift=0",
            "-kernel",
        ])
        .arg(elf)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start qemu");
    let deadline = Instant::now() + Duration::from_secs(60);
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            panic!("the MCU image did not exit within 60 s");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let out = child.wait_with_output().unwrap();
    let text =
        String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr);
    (status.code().unwrap_or(-1), text)
}

/// `action <row> <hex> <hex>` lines.
fn parse_actions(log: &str) -> Vec<[u32; 2]> {
    log.lines()
        .filter_map(|l| l.strip_prefix("action "))
        .map(|rest| {
            let parts: Vec<&str> = rest.split_whitespace().collect();
            assert_eq!(parts.len(), 3, "{rest}");
            [
                u32::from_str_radix(parts[1], 16).unwrap(),
                u32::from_str_radix(parts[2], 16).unwrap(),
            ]
        })
        .collect()
}

/// Flash and RAM bytes of an ELF32 image from its section headers: flash holds every allocated
/// section with contents (vector table, code, read-only data, the initial `.data`); RAM holds
/// every allocated section at or above 0x2000_0000 (`.data`, `.bss`, `.uninit`).
fn flash_and_ram(elf: &[u8]) -> (u64, u64) {
    let u16_at = |o: usize| u16::from_le_bytes([elf[o], elf[o + 1]]) as usize;
    let u32_at = |o: usize| u32::from_le_bytes([elf[o], elf[o + 1], elf[o + 2], elf[o + 3]]);
    assert_eq!(&elf[..4], b"\x7fELF");
    assert_eq!(elf[4], 1, "ELF32");
    let (shoff, shentsize, shnum) = (u32_at(0x20) as usize, u16_at(0x2e), u16_at(0x30));
    const SHF_ALLOC: u32 = 0x2;
    const SHT_NOBITS: u32 = 8;
    let (mut flash, mut ram) = (0u64, 0u64);
    for k in 0..shnum {
        let h = shoff + k * shentsize;
        let (kind, flags, addr, size) =
            (u32_at(h + 4), u32_at(h + 8), u32_at(h + 12), u32_at(h + 20));
        if flags & SHF_ALLOC == 0 {
            continue;
        }
        if kind != SHT_NOBITS {
            flash += u64::from(size);
        }
        if addr >= 0x2000_0000 {
            ram += u64::from(size);
        }
    }
    (flash, ram)
}

fn le_bytes(rows: &[Vec<f32>]) -> Vec<u8> {
    rows.iter()
        .flatten()
        .flat_map(|v| v.to_le_bytes())
        .collect()
}

#[test]
fn mcu_image_under_qemu_matches_host_and_trainer() {
    if let Some(why) = missing_tools() {
        // Under CI (`CI` set, as `.ci/run` and CI services do) the emulator is installed by
        // `.ci/run`, so a missing one is a failure, not a skip.
        assert!(
            std::env::var_os("CI").is_none_or(|v| v.is_empty() || v == "false"),
            "mcu_qemu: {why}, and CI is set: .ci/run must install it"
        );
        // Written to the stderr handle directly: the test harness captures `eprintln!` of a
        // passing test, and a skip must not be silent.
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), "SKIPPED: mcu_qemu: {why}");
        return;
    }
    let dir = scratch_dir("mcu_qemu");
    let ckpt = short_training(ScenarioName::SimpleSpread, 5);
    let summary = export_to(&ckpt, &dir, 1, 77);
    let file = TrajectoryFile::read(&summary.trajectories).unwrap();
    let records = &file.robots.iter().find(|r| r.agent == 0).unwrap().records;
    let rows: Vec<Vec<f32>> = records.iter().take(ROWS).map(|r| r.obs.clone()).collect();
    let obs_path = dir.join("observations.bin");
    std::fs::write(&obs_path, le_bytes(&rows)).unwrap();
    let blob_file = blob_path(&dir, 0);
    let bytes = std::fs::read(&blob_file).unwrap();

    let elf = build_image(&blob_file, &obs_path, "mps2-an386", "");
    let (code, log) = run_image(&elf, "mps2-an386");
    println!("{log}");
    assert_eq!(code, 0, "image failed:\n{log}");
    assert!(log.contains("selftest pass"), "{log}");
    // The boot line names the swarm as the export's manifest does.
    let manifest = SwarmManifest::read_if_present(&summary.manifest)
        .unwrap()
        .unwrap();
    let boot = log
        .lines()
        .find(|l| l.starts_with("policy-mcu "))
        .unwrap_or_else(|| panic!("no boot line:\n{log}"));
    for field in [
        format!("run_id={}", manifest.run_id),
        format!("checkpoint={}", manifest.checkpoint_episodes),
        format!("seed={}", manifest.seed),
        format!("crc32={}", manifest.robots[0].crc32),
        format!("blob_bytes={}", manifest.robots[0].bytes),
        "agent=0".to_string(),
    ] {
        assert!(
            boot.split(' ').any(|f| f == field),
            "{field} not in the boot line {boot:?}"
        );
    }
    let mcu = parse_actions(&log);
    assert_eq!(mcu.len(), ROWS);

    // The same zero-copy code path on the host: bit-identical.
    let (view, _) = blob::view::<18, 128, 128, 2>(&bytes).unwrap();
    // The owned actor the simulated swarm uses: same maths, other summation order.
    let robot = Robot::boot(&bytes, 0, Scenario::SimpleSpread).unwrap();
    let (mut max_vs_owned, mut max_vs_trainer) = (0.0f32, 0.0f32);
    for (k, (row, rec)) in rows.iter().zip(records).enumerate() {
        let obs: [f32; 18] = row.as_slice().try_into().unwrap();
        let host = view.act(&obs);
        assert_eq!(
            mcu[k],
            host.map(f32::to_bits),
            "row {k}: MCU and host policy-core differ"
        );
        let mcu_f = mcu[k].map(f32::from_bits);
        let mut buf = [0.0f64; MAX_OBS_DIM];
        for (b, &o) in buf.iter_mut().zip(row) {
            *b = f64::from(o);
        }
        let owned = robot.actor().act(&buf);
        for d in 0..2 {
            max_vs_owned = max_vs_owned.max((mcu_f[d] - owned[d]).abs());
            max_vs_trainer = max_vs_trainer.max((mcu_f[d] - rec.det_action[d]).abs());
        }
    }
    let (flash, ram) = flash_and_ram(&std::fs::read(&elf).unwrap());
    println!(
        "MCU vs host zero-copy view: bit-identical on {ROWS} rows; max |MCU − owned actor| {max_vs_owned:.3e}; \
         max |MCU − trainer| {max_vs_trainer:.3e}; flash {flash} B (blob {} B), static RAM {ram} B",
        bytes.len()
    );
    assert!(max_vs_owned < 1e-5 && max_vs_trainer < 1e-5);
    assert!(flash > bytes.len() as u64 && flash < 1024 * 1024);
    assert!(ram < 128 * 1024);
    let stack: u64 = log
        .split_whitespace()
        .find_map(|t| t.strip_prefix("control_step_bytes=")?.parse().ok())
        .expect("stack figure");
    // The two hidden activations alone are 2·128 f32 = 1 KiB.
    assert!((1024..4096).contains(&stack), "stack {stack}");

    // The same image linked for the STM32F405's real memory map (flash at 0x0800_0000), on
    // QEMU's model of that chip: the same actions, bit for bit.
    let stm32 = build_image(&blob_file, &obs_path, "stm32f405", "");
    let (code, stm32_log) = run_image(&stm32, "netduinoplus2");
    assert_eq!(code, 0, "STM32F405 image failed:\n{stm32_log}");
    assert_eq!(parse_actions(&stm32_log), mcu, "{stm32_log}");
    println!("STM32F405 memory map on netduinoplus2: the same {ROWS} actions, bit for bit");

    // Weights copied into RAM (the owned actor, as in the simulated swarm): bit-identical to
    // the host's owned actor.
    let ram = build_image(&blob_file, &obs_path, "mps2-an386", "ram-weights");
    let (code, ram_log) = run_image(&ram, "mps2-an386");
    assert_eq!(code, 0, "RAM-weights image failed:\n{ram_log}");
    assert!(ram_log.contains("weights in RAM"), "{ram_log}");
    let ram_actions = parse_actions(&ram_log);
    assert_eq!(ram_actions.len(), ROWS);
    for (k, row) in rows.iter().enumerate() {
        let mut buf = [0.0f64; MAX_OBS_DIM];
        for (b, &o) in buf.iter_mut().zip(row) {
            *b = f64::from(o);
        }
        assert_eq!(
            ram_actions[k],
            robot.actor().act(&buf).map(f32::to_bits),
            "row {k}: MCU RAM actor and host owned actor differ"
        );
    }
    let figure = |log: &str, key: &str| -> u64 {
        log.split_whitespace()
            .find_map(|t| t.strip_prefix(key)?.strip_prefix('=')?.parse().ok())
            .unwrap_or(0)
    };
    println!(
        "RAM weights: bit-identical to the host's owned actor; {} vs {} SysTick ticks per action \
         (flash view), nop100k {}; static RAM {} B",
        figure(&ram_log, "control_step_ticks"),
        figure(&log, "control_step_ticks"),
        figure(&ram_log, "nop100k_ticks"),
        flash_and_ram(&std::fs::read(&ram).unwrap()).1
    );

    // A blob whose golden action is off by 1e-3: the image must refuse to start.
    let policy = ReferencePolicy::random(Scenario::SimpleSpread, 3);
    let obs = policy.sample_observations(1, 9);
    let wrong = policy.act_f64(&obs[0]).map(|a| a as f32 + 1e-3);
    let bad = blob::encode(
        &policy.meta(0),
        &policy.flat,
        &[GoldenRef {
            obs: &obs[0],
            action: &wrong,
        }],
    )
    .unwrap();
    let bad_path = dir.join("bad_golden.blob");
    std::fs::write(&bad_path, bad).unwrap();
    let (code, log) = run_image(
        &build_image(&bad_path, &obs_path, "mps2-an386", ""),
        "mps2-an386",
    );
    println!("{log}");
    assert_ne!(code, 0, "a failing self-test must exit non-zero");
    assert!(log.contains("selftest fail"), "{log}");
    assert!(
        parse_actions(&log).is_empty(),
        "no actions after a failed self-test"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Like the skip at the top of the first test: `true` (after saying SKIPPED) when the tools are
/// missing outside CI.
fn skip(name: &str) -> bool {
    let Some(why) = missing_tools() else {
        return false;
    };
    assert!(
        std::env::var_os("CI").is_none_or(|v| v.is_empty() || v == "false"),
        "{name}: {why}, and CI is set: .ci/run must install it"
    );
    use std::io::Write as _;
    let _ = writeln!(std::io::stderr(), "SKIPPED: {name}: {why}");
    true
}

#[test]
fn mcu_image_runs_one_robot_of_a_six_robot_k_nearest_swarm() {
    use firmware_sim::firmware::WorldIdentity;
    use firmware_sim::testkit::{random_swarm_team, swarm_blobs, swarm_trajectories};
    use firmware_sim::world::swarm::{ObservationMode, ScenarioSpec};
    use policy_core::runtime::{RuntimeActor, SumOrder};
    if skip("mcu_qemu (six-robot swarm)") {
        return;
    }
    let mut spec = ScenarioSpec::simple_spread();
    spec.robots.count = 6;
    spec.landmarks.count = 6;
    spec.observation = ObservationMode::KNearest {
        robots: 3,
        landmarks: 3,
        obstacles: 0,
    };
    let world = WorldIdentity::of(&spec).unwrap();
    // [v, p] + 3 landmark slots + 3 robot slots of [dx, dy, valid].
    assert_eq!(world.obs_dim, 4 + 3 * 3 + 3 * 3);
    let team = random_swarm_team(&world, (64, 40), 606);
    let blobs = swarm_blobs(&team, 4);
    let agent = 4;
    let file = swarm_trajectories(&team, 5, 1);
    let records = &file.robots[agent].records;
    let rows: Vec<Vec<f32>> = records.iter().take(ROWS).map(|r| r.obs.clone()).collect();

    let dir = scratch_dir("mcu_qemu_swarm");
    let obs_path = dir.join("observations.bin");
    std::fs::write(&obs_path, le_bytes(&rows)).unwrap();
    let blob_file = dir.join("robot_4.blob");
    std::fs::write(&blob_file, &blobs[agent]).unwrap();
    let elf = build_image(&blob_file, &obs_path, "mps2-an386", "");
    let (code, log) = run_image(&elf, "mps2-an386");
    println!("{log}");
    assert_eq!(code, 0, "image failed:\n{log}");
    assert!(log.contains("selftest pass pairs=4"), "{log}");
    let boot = log
        .lines()
        .find(|l| l.starts_with("policy-mcu "))
        .unwrap_or_else(|| panic!("no boot line:\n{log}"));
    for field in [
        "scenario=2".to_string(),
        format!("agent={agent}"),
        "n_robots=6".to_string(),
        format!("fingerprint={:016x}", spec.fingerprint()),
        "sizes=22-64-40-2".to_string(),
    ] {
        assert!(
            boot.split(' ').any(|f| f == field),
            "{field} not in the boot line {boot:?}"
        );
    }
    let mcu = parse_actions(&log);
    assert_eq!(mcu.len(), ROWS);
    // The host's view-order runtime actor is the MCU's arithmetic: bit-identical.
    let host = RuntimeActor::<&[u8]>::new(&blobs[agent], SumOrder::View).unwrap();
    // The simulated swarm's robot (owned order) and the f64 reference: within 1e-5.
    let robot = Robot::boot_in(&blobs[agent], agent, &world).unwrap();
    for (k, row) in rows.iter().enumerate() {
        let mut want = [0.0f32; 2];
        host.act(row, &mut want).unwrap();
        assert_eq!(
            mcu[k],
            want.map(f32::to_bits),
            "row {k}: MCU and host differ"
        );
        let onboard = robot.actor().act_f32(row).unwrap();
        let reference = team[agent].act_f64(row);
        for d in 0..2 {
            let m = f32::from_bits(mcu[k][d]);
            assert!((m - onboard[d]).abs() < 1e-5, "row {k}");
            assert!((f64::from(m) - reference[d]).abs() < 1e-5, "row {k}");
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

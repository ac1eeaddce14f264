//! `experiments/slurm-array.sh` on a real Slurm: the test starts a private single-node cluster
//! on localhost (munged with a fresh key, slurmctld and slurmd with a generated `slurm.conf` and
//! free ports, everything under a scratch directory), submits a tiny two-run manifest as a job
//! array exactly as the script's header says (`sbatch --array=0-1 experiments/slurm-array.sh
//! MANIFEST`, from the directory the manifest's relative `runs_dir` is meant for), and checks
//! that the array produced what the local pool (`host-trainer sweep MANIFEST --jobs 1`) produces
//! for the same manifest: checkpoints, evaluations and configs byte for byte, metrics up to their
//! timing fields, and byte-identical reports. Resubmitting the finished array changes nothing.
//!
//! Needs root and the Debian packages `slurm-wlm` and `munge`; without them, or when the cluster
//! does not come up, the test says SKIPPED and why, except under CI with `SLURM_TEST_REQUIRED`
//! set (`CI=true`; `.ci/run` sets it once it has installed Slurm), where that is a failure.
//! All daemons are stopped at the end, also when the test fails (a drop guard).

use std::collections::BTreeMap;
use std::io::Write as _;
use std::os::unix::fs::{DirBuilderExt, OpenOptionsExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

mod common;
use common::scratch;

/// The tiny manifest of `report_end_to_end.rs` (two runs, seconds each), with a relative
/// `runs_dir` as in the real manifests: it resolves against the submission directory.
const MANIFEST: &str = r#"name = "tiny-slurm"
runs_dir = "runs"

[[group]]
algorithm = "masac"
grad_steps = 1
scenarios = ["spread"]
seeds = [0]
episodes = 2
eval_checkpoints = [2]
eval_episodes = 2
[group.overrides]
threads = 1
warmup_calls = 30
checkpoint_every = 2
batch_size = 16
real_rows = 2

[[group]]
algorithm = "mambpo"
grad_steps = 1
scenarios = ["spread"]
seeds = [0]
episodes = 2
eval_checkpoints = [2]
eval_episodes = 2
[group.overrides]
threads = 1
warmup_calls = 30
checkpoint_every = 2
batch_size = 16
real_rows = 2
model_ensemble = 2
model_train_every = 25
model_train_steps = 2
model_rollouts_per_grad_step = 16
model_batch_size = 16
model_r2_episodes = 2
"#;
const RUNS: usize = 2;

/// How long the daemons get to bring the node to `idle` before the test gives up (SKIPPED).
const CLUSTER_TIMEOUT: Duration = Duration::from_secs(45);
/// How long the array may take once submitted (the runs take seconds).
const JOB_TIMEOUT: Duration = Duration::from_secs(240);

/// Under CI with `SLURM_TEST_REQUIRED` set, a missing or broken Slurm fails the test.
fn required() -> bool {
    std::env::var("CI").as_deref() == Ok("true")
        && std::env::var_os("SLURM_TEST_REQUIRED").is_some_and(|v| !v.is_empty())
}

/// Says SKIPPED and why (on the stderr handle itself: the harness captures `eprintln!` of a
/// passing test, and a skip must not be silent), or fails when Slurm is required.
fn skip(why: &str) {
    assert!(
        !required(),
        "slurm_cluster: {why}; CI=true and SLURM_TEST_REQUIRED is set, so this is a failure"
    );
    let _ = writeln!(std::io::stderr(), "SKIPPED: slurm_cluster: {why}");
}

/// A program on PATH or in the sbin directories (not always on a user's PATH).
fn find_program(name: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH").unwrap_or_default();
    std::env::split_paths(&path)
        .chain(["/usr/sbin", "/sbin", "/usr/local/sbin"].map(PathBuf::from))
        .map(|d| d.join(name))
        .find(|p| p.is_file())
}

/// Two TCP ports that are free on localhost now (bound together, so they differ).
fn free_ports() -> (u16, u16) {
    let a = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let b = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    (
        a.local_addr().unwrap().port(),
        b.local_addr().unwrap().port(),
    )
}

fn tail(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    format!(
        "--- {} (last lines)\n{}",
        path.display(),
        lines[lines.len().saturating_sub(25)..].join("\n")
    )
}

/// The private cluster: its programs, its configuration, and the daemons, which are stopped
/// (and any job of it cancelled) when this is dropped.
struct Cluster {
    dir: PathBuf,
    conf: PathBuf,
    bin: BTreeMap<&'static str, PathBuf>,
    /// (name, process), in start order; stopped in reverse.
    daemons: Vec<(&'static str, Child)>,
    jobs: Vec<String>,
    logs: Vec<PathBuf>,
    /// The node's memory in MB, as slurmd measured it.
    real_memory: u64,
}

impl Cluster {
    /// A Slurm client command against this cluster only: `SLURM_CONF` set, and no Slurm
    /// variables of an enclosing job (which `sbatch` would take as options).
    fn command(&self, program: &'static str) -> Command {
        let mut c = Command::new(&self.bin[program]);
        for (k, _) in std::env::vars_os() {
            let k = k.to_string_lossy();
            if k.starts_with("SLURM_") || k.starts_with("SBATCH_") || k.starts_with("SQUEUE_") {
                c.env_remove(&*k);
            }
        }
        c.env("SLURM_CONF", &self.conf).stdin(Stdio::null());
        c
    }

    fn output(&self, program: &'static str, args: &[&str]) -> Output {
        self.command(program).args(args).output().unwrap()
    }

    fn spawn(&mut self, name: &'static str, program: &'static str, args: &[&str]) {
        let log = self.dir.join("log").join(format!("{name}.out"));
        let file = std::fs::File::create(&log).unwrap();
        let child = self
            .command(program)
            .args(args)
            .stdout(file.try_clone().unwrap())
            .stderr(file)
            .spawn()
            .unwrap();
        self.logs.push(log);
        self.daemons.push((name, child));
    }

    /// The daemons' logs, for failure messages.
    fn logs(&self) -> String {
        let mut s = String::new();
        for log in &self.logs {
            s += &tail(log);
            s.push('\n');
        }
        s
    }

    /// A daemon that has already exited, with its status.
    fn exited(&mut self) -> Option<String> {
        self.daemons.iter_mut().find_map(|(name, child)| {
            child
                .try_wait()
                .unwrap()
                .map(|status| format!("{name} exited ({status})"))
        })
    }

    /// Waits until the node is `idle`; the reason when it is not within the timeout.
    fn wait_idle(&mut self) -> Result<(), String> {
        let start = Instant::now();
        loop {
            if let Some(why) = self.exited() {
                return Err(format!("{why}\n{}", self.logs()));
            }
            let out = self.output("sinfo", &["-h", "-N", "-n", "localhost", "-o", "%T"]);
            let state = String::from_utf8_lossy(&out.stdout).trim().to_owned();
            if out.status.success() && state == "idle" {
                return Ok(());
            }
            if start.elapsed() > CLUSTER_TIMEOUT {
                return Err(format!(
                    "the node is not idle after {CLUSTER_TIMEOUT:?} (sinfo: {state:?}, {})\n{}",
                    String::from_utf8_lossy(&out.stderr).trim(),
                    self.logs()
                ));
            }
            std::thread::sleep(Duration::from_millis(200));
        }
    }

    /// Submits with `sbatch --parsable`, run from `cwd`, with `path` as the job's PATH.
    fn submit(&mut self, cwd: &Path, path: &std::ffi::OsStr, args: &[&str]) -> String {
        let out = self
            .command("sbatch")
            .current_dir(cwd)
            .env("PATH", path)
            .arg("--parsable")
            .args(args)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "sbatch {args:?}: {}\n{}",
            String::from_utf8_lossy(&out.stderr),
            self.logs()
        );
        let id = String::from_utf8_lossy(&out.stdout)
            .trim()
            .split(';')
            .next()
            .unwrap()
            .to_owned();
        assert!(
            !id.is_empty() && id.chars().all(|c| c.is_ascii_digit()),
            "{id:?}"
        );
        self.jobs.push(id.clone());
        id
    }

    /// Waits until no task of job `id` is pending or running, then returns each array task's
    /// (job name, state, exit code), by task id.
    fn wait_job(&mut self, id: &str) -> BTreeMap<usize, [String; 3]> {
        let start = Instant::now();
        loop {
            let out = self.output("squeue", &["-h", "-j", id, "-o", "%i %T"]);
            // Once the controller has forgotten the job, squeue says "Invalid job id": done too.
            if String::from_utf8_lossy(&out.stdout).trim().is_empty() {
                break;
            }
            assert!(
                start.elapsed() < JOB_TIMEOUT,
                "job {id} still queued after {JOB_TIMEOUT:?}:\n{}\n{}",
                String::from_utf8_lossy(&out.stdout),
                self.logs()
            );
            std::thread::sleep(Duration::from_millis(250));
        }
        self.jobs.retain(|j| j != id);
        let out = self.output("scontrol", &["-o", "show", "job", id]);
        let text = String::from_utf8_lossy(&out.stdout).into_owned();
        assert!(out.status.success(), "scontrol show job {id}: {out:?}");
        let mut tasks = BTreeMap::new();
        for line in text.lines() {
            let field = |key: &str| {
                line.split_whitespace()
                    .find_map(|w| w.strip_prefix(key))
                    .unwrap_or("")
                    .to_owned()
            };
            let task: usize = field("ArrayTaskId=")
                .parse()
                .unwrap_or_else(|_| panic!("not an array task: {line}"));
            let name = field("JobName=");
            tasks.insert(task, [name, field("JobState="), field("ExitCode=")]);
        }
        tasks
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        // Nothing here may panic (it also runs while a failed test unwinds).
        // Cancel what is left of this cluster's jobs first, so that no trainer outlives the test.
        for id in std::mem::take(&mut self.jobs) {
            let _ = self.command("scancel").args(["--full", &id]).output();
            let start = Instant::now();
            while start.elapsed() < Duration::from_secs(15) {
                match self.command("squeue").args(["-h", "-j", &id]).output() {
                    Ok(out) if !String::from_utf8_lossy(&out.stdout).trim().is_empty() => {
                        std::thread::sleep(Duration::from_millis(200));
                    }
                    _ => break,
                }
            }
        }
        // Then the daemons, last started first: SIGTERM, and SIGKILL after 10 s.
        while let Some((_, mut child)) = self.daemons.pop() {
            if let (Ok(None), Ok(pid)) = (child.try_wait(), i32::try_from(child.id())) {
                // SAFETY: `pid` is a child of this test that has not been reaped (try_wait just
                // said it is running), so it cannot name another process.
                unsafe { libc::kill(pid, libc::SIGTERM) };
            }
            let start = Instant::now();
            while matches!(child.try_wait(), Ok(None)) && start.elapsed() < Duration::from_secs(10)
            {
                std::thread::sleep(Duration::from_millis(100));
            }
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

/// Starts munged, slurmctld and slurmd under `dir`; Err(why) when a program is missing or the
/// cluster does not come up (the daemons started so far are stopped by the guard's drop).
fn start_cluster(dir: &Path) -> Result<Cluster, String> {
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        return Err("needs root (slurmd runs the jobs, SlurmUser=root)".into());
    }
    let mut bin = BTreeMap::new();
    for name in [
        "munged",
        "slurmctld",
        "slurmd",
        "sbatch",
        "squeue",
        "sinfo",
        "scontrol",
        "scancel",
    ] {
        let path = find_program(name).ok_or_else(|| {
            format!("{name} not found (install the Debian packages slurm-wlm and munge)")
        })?;
        bin.insert(name, path);
    }
    let mkdir = |rel: &str, mode: u32| {
        let p = dir.join(rel);
        std::fs::DirBuilder::new()
            .recursive(true)
            .mode(mode)
            .create(&p)
            .unwrap();
        // Exact modes whatever the umask: munged insists on them.
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(mode)).unwrap();
        p
    };
    // Every directory up to the socket must be searchable by all (munged checks).
    std::fs::create_dir_all(dir).unwrap();
    for d in [dir, dir.parent().unwrap()] {
        std::fs::set_permissions(d, std::fs::Permissions::from_mode(0o755)).unwrap();
    }
    let munge = mkdir("munge", 0o700);
    let socket_dir = mkdir("msock", 0o755);
    let state = mkdir("state", 0o755);
    let spool = mkdir("spool", 0o755);
    let log = mkdir("log", 0o755);
    let run = mkdir("run", 0o755);

    // A fresh MUNGE key (1024 random bytes, as `dd if=/dev/urandom` in munge's docs).
    let key = munge.join("munge.key");
    let mut random = vec![0u8; 1024];
    std::io::Read::read_exact(
        &mut std::fs::File::open("/dev/urandom").unwrap(),
        &mut random,
    )
    .unwrap();
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .open(&key)
        .unwrap()
        .write_all(&random)
        .unwrap();
    let socket = socket_dir.join("socket");

    // The node as slurmd sees it: real CPUs, topology and memory.
    let out = Command::new(&bin["slurmd"])
        .arg("-C")
        .env_remove("SLURM_CONF")
        .output()
        .map_err(|e| format!("slurmd -C: {e}"))?;
    let node_line = String::from_utf8_lossy(&out.stdout)
        .lines()
        .next()
        .unwrap_or("")
        .to_owned();
    let Some(hardware) = node_line
        .strip_prefix("NodeName=")
        .and_then(|rest| rest.split_once(' '))
        .map(|(_, hw)| hw.to_owned())
    else {
        return Err(format!("slurmd -C printed {node_line:?}: {out:?}"));
    };
    let real_memory: u64 = hardware
        .split_whitespace()
        .find_map(|w| w.strip_prefix("RealMemory="))
        .and_then(|m| m.parse().ok())
        .unwrap_or(0);

    let (ctld_port, slurmd_port) = free_ports();
    let d = |p: &Path| p.display().to_string();
    let conf_text = format!(
        "ClusterName=htslurmtest\n\
         SlurmctldHost=localhost(127.0.0.1)\n\
         SlurmctldPort={ctld_port}\n\
         SlurmdPort={slurmd_port}\n\
         SlurmUser=root\n\
         SlurmdUser=root\n\
         AuthType=auth/munge\n\
         CredType=cred/munge\n\
         AuthInfo=socket={socket}\n\
         StateSaveLocation={state}\n\
         SlurmdSpoolDir={spool}\n\
         SlurmctldPidFile={run}/slurmctld.pid\n\
         SlurmdPidFile={run}/slurmd.pid\n\
         SlurmctldLogFile={log}/slurmctld.log\n\
         SlurmdLogFile={log}/slurmd.log\n\
         ProctrackType=proctrack/linuxproc\n\
         TaskPlugin=task/none\n\
         JobAcctGatherType=jobacct_gather/none\n\
         AccountingStorageType=accounting_storage/none\n\
         JobCompType=jobcomp/none\n\
         SelectType=select/cons_tres\n\
         SelectTypeParameters=CR_Core_Memory\n\
         MpiDefault=none\n\
         SwitchType=switch/none\n\
         MailProg=/bin/true\n\
         ReturnToService=2\n\
         SlurmctldDebug=info\n\
         SlurmdDebug=info\n\
         NodeName=localhost NodeAddr=127.0.0.1 {hardware} State=UNKNOWN\n\
         PartitionName=debug Nodes=localhost Default=YES MaxTime=INFINITE State=UP\n",
        socket = d(&socket),
        state = d(&state),
        spool = d(&spool),
        run = d(&run),
        log = d(&log),
    );
    let conf = dir.join("slurm.conf");
    std::fs::write(&conf, conf_text).unwrap();

    let mut cluster = Cluster {
        dir: dir.to_owned(),
        conf: conf.clone(),
        bin,
        daemons: Vec::new(),
        jobs: Vec::new(),
        logs: vec![
            munge.join("munged.log"),
            log.join("slurmctld.log"),
            log.join("slurmd.log"),
        ],
        real_memory,
    };
    let conf_s = d(&conf);
    cluster.spawn(
        "munged",
        "munged",
        &[
            "--foreground",
            &format!("--socket={}", d(&socket)),
            &format!("--key-file={}", d(&key)),
            &format!("--log-file={}", d(&munge.join("munged.log"))),
            &format!("--pid-file={}", d(&munge.join("munged.pid"))),
            &format!("--seed-file={}", d(&munge.join("munged.seed"))),
        ],
    );
    let start = Instant::now();
    while !socket.exists() {
        if let Some(why) = cluster.exited() {
            return Err(format!("{why}\n{}", cluster.logs()));
        }
        if start.elapsed() > CLUSTER_TIMEOUT {
            return Err(format!("munged made no socket\n{}", cluster.logs()));
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    // -D: foreground; -i: no state to recover; -N: this node's name whatever the hostname.
    cluster.spawn("slurmctld", "slurmctld", &["-D", "-i", "-f", &conf_s]);
    cluster.spawn(
        "slurmd",
        "slurmd",
        &["-D", "-N", "localhost", "-f", &conf_s],
    );
    cluster.wait_idle()?;
    Ok(cluster)
}

/// Drops timing fields (wall time, throughput, per-phase seconds) from a metrics or report
/// object, recursively; everything else must be equal.
fn without_timing(v: &mut serde_json::Value) {
    match v {
        serde_json::Value::Object(map) => {
            map.retain(|k, _| {
                !(k.starts_with("time/")
                    || k.contains("wall_time")
                    || k.contains("steps_per_sec")
                    || k == "wall_s")
            });
            map.values_mut().for_each(without_timing);
        }
        serde_json::Value::Array(items) => items.iter_mut().for_each(without_timing),
        _ => {}
    }
}

fn json_lines(path: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
            without_timing(&mut v);
            v
        })
        .collect()
}

/// Every file under `root`, relative to it, sorted.
fn files(root: &Path) -> Vec<PathBuf> {
    fn walk(root: &Path, dir: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(root, &p, out);
            } else {
                out.push(p.strip_prefix(root).unwrap().to_owned());
            }
        }
    }
    let mut out = Vec::new();
    walk(root, root, &mut out);
    out.sort();
    out
}

/// The run directories of the two sweeps hold the same results: every file (but the sweep's
/// log and the resume state, which carry wall times) byte for byte, metrics without their timing
/// fields. Returns how many files were compared byte for byte.
fn assert_same_runs(slurm: &Path, local: &Path) -> usize {
    let listing = files(local);
    assert_eq!(
        files(slurm),
        listing,
        "run directories differ in their files"
    );
    let checkpoints = listing
        .iter()
        .filter(|f| f.extension().is_some_and(|e| e == "ckpt"))
        .count();
    assert_eq!(
        checkpoints,
        2 * RUNS,
        "ep_000000 and ep_000002 per run: {listing:?}"
    );
    let mut bytes = 0;
    for f in &listing {
        let name = f.file_name().unwrap().to_string_lossy();
        match name.as_ref() {
            "sweep.log" | "resume.state" => {}
            "metrics.jsonl" => {
                let (a, b) = (json_lines(&slurm.join(f)), json_lines(&local.join(f)));
                assert!(!b.is_empty());
                assert_eq!(a, b, "{} differs beyond timing fields", f.display());
            }
            _ => {
                let (a, b) = (std::fs::read(slurm.join(f)), std::fs::read(local.join(f)));
                assert!(
                    a.unwrap() == b.unwrap(),
                    "{} differs between the array and the local pool",
                    f.display()
                );
                bytes += 1;
            }
        }
    }
    bytes
}

fn report(exe: &str, cwd: &Path) {
    let out = Command::new(exe)
        .current_dir(cwd)
        .args(["report", "runs", "--out", "report"])
        .output()
        .unwrap();
    assert!(out.status.success(), "report in {}: {out:?}", cwd.display());
}

#[test]
fn slurm_array_matches_local_pool() {
    let t0 = Instant::now();
    let root = scratch("slurm");
    let mut cluster = match start_cluster(&root.join("cluster")) {
        Ok(c) => c,
        Err(why) => {
            let _ = std::fs::remove_dir_all(&root);
            skip(&why);
            return;
        }
    };
    let t_up = t0.elapsed();
    let exe = env!("CARGO_BIN_EXE_host-trainer");
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    let script = repo.join("experiments/slurm-array.sh");

    // The local pool, in a directory of its own.
    let local = root.join("local");
    std::fs::create_dir_all(&local).unwrap();
    std::fs::write(local.join("tiny.toml"), MANIFEST).unwrap();
    let out = Command::new(exe)
        .current_dir(&local)
        .args(["sweep", "tiny.toml", "--jobs", "1"])
        .output()
        .unwrap();
    assert!(out.status.success(), "local sweep: {out:?}");
    let t_local = t0.elapsed();

    // The array, submitted from a directory of the same shape, as the script's header says;
    // the job finds host-trainer on the PATH it is submitted with (--export=ALL).
    let array = root.join("array");
    std::fs::create_dir_all(&array).unwrap();
    std::fs::write(array.join("tiny.toml"), MANIFEST).unwrap();
    let exe_dir = Path::new(exe).parent().unwrap().to_owned();
    let path = std::env::join_paths(std::iter::once(exe_dir).chain(std::env::split_paths(
        &std::env::var_os("PATH").unwrap_or_default(),
    )))
    .unwrap();
    let range = format!("--array=0-{}", RUNS - 1);
    let script_s = script.to_str().unwrap();
    let mut args = vec!["--export=ALL", &range];
    // The script asks for 4G per task; only a node smaller than that gets less asked of it
    // (a command-line option overrides the script's #SBATCH line).
    if cluster.real_memory < 4096 {
        args.push("--mem=256M");
    }
    args.extend([script_s, "tiny.toml"]);
    let id = cluster.submit(&array, &path, &args);
    let tasks = cluster.wait_job(&id);
    let t_array = t0.elapsed();
    let outputs: Vec<String> = (0..RUNS)
        .map(|i| {
            std::fs::read_to_string(array.join(format!("slurm-{id}_{i}.out")))
                .unwrap_or_else(|e| format!("(no slurm-{id}_{i}.out: {e})"))
        })
        .collect();
    // The script's own #SBATCH lines were read (its job name), and every task succeeded.
    let expected: BTreeMap<usize, [String; 3]> = (0..RUNS)
        .map(|i| (i, ["mambpo-sweep", "COMPLETED", "0:0"].map(str::to_owned)))
        .collect();
    assert_eq!(tasks, expected, "array tasks; their output:\n{outputs:#?}");
    for (i, text) in outputs.iter().enumerate() {
        assert!(
            text.contains("succeeded"),
            "task {i} trained its run: {text}"
        );
    }

    let compared = assert_same_runs(&array.join("runs"), &local.join("runs"));
    report(exe, &local);
    report(exe, &array);
    let report_files = files(&local.join("report"));
    assert_eq!(files(&array.join("report")), report_files);
    assert!(
        report_files.contains(&PathBuf::from("SUMMARY.md")),
        "{report_files:?}"
    );
    for f in &report_files {
        let (a, b) = (array.join("report").join(f), local.join("report").join(f));
        if f.extension().is_some_and(|e| e == "json") {
            let parse = |p: &Path| {
                let mut v: serde_json::Value =
                    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap();
                without_timing(&mut v);
                v
            };
            assert_eq!(parse(&a), parse(&b), "report {}", f.display());
        } else {
            assert!(
                std::fs::read(&a).unwrap() == std::fs::read(&b).unwrap(),
                "report {} differs between the array and the local pool",
                f.display()
            );
        }
    }

    // Resubmitting the finished array: every task finds its run complete and changes nothing.
    let before: Vec<(PathBuf, Vec<u8>)> = files(&array.join("runs"))
        .into_iter()
        .filter(|f| !f.ends_with("sweep.log"))
        .map(|f| {
            let bytes = std::fs::read(array.join("runs").join(&f)).unwrap();
            (f, bytes)
        })
        .collect();
    let again = cluster.submit(&array, &path, &args);
    let tasks = cluster.wait_job(&again);
    assert_eq!(tasks, expected, "resubmitted array tasks");
    for i in 0..RUNS {
        let text = std::fs::read_to_string(array.join(format!("slurm-{again}_{i}.out"))).unwrap();
        assert!(
            text.contains("1 already complete"),
            "task {i} of the resubmission: {text}"
        );
    }
    for (f, bytes) in &before {
        let now = std::fs::read(array.join("runs").join(f)).unwrap();
        assert!(&now == bytes, "{} changed on resubmission", f.display());
    }
    drop(cluster);
    let _ = writeln!(
        std::io::stderr(),
        "slurm_cluster: cluster up {:.1} s, local pool {:.1} s, array {:.1} s, total {:.1} s; \
         {compared} files byte-equal, reports equal",
        t_up.as_secs_f64(),
        (t_local - t_up).as_secs_f64(),
        (t_array - t_local).as_secs_f64(),
        t0.elapsed().as_secs_f64()
    );
    let _ = std::fs::remove_dir_all(&root);
}

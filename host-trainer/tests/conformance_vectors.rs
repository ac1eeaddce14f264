//! The trainer against the authors' own code: the committed vector files (recorded from their
//! PyTorch objects by `experiments/conformance/authors_vectors.py`, `docs/CONFORMANCE.md`)
//! replayed through the production learner, and the check's own power to fail.

use host_trainer::lab::conformance::{check_file, ConformanceError};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

mod common;
use common::scratch;

const FILES: [&str; 4] = [
    "masac_spread.json",
    "masac_tag.json",
    "model_spread.json",
    "model_tag.json",
];

fn vectors(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/conformance")
        .join(name)
}

fn load(name: &str) -> Value {
    serde_json::from_str(&std::fs::read_to_string(vectors(name)).unwrap()).unwrap()
}

fn write(dir: &Path, name: &str, doc: &Value) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, serde_json::to_string(doc).unwrap()).unwrap();
    path
}

/// Every committed file passes, and by a margin: the worst error over every tensor is below
/// 1e-5 of the tensor's scale. (With the second moment's `1 − β2` rounded in f32, as the
/// trainer had it before these vectors existed, it was 1.4e-5 in every second moment.)
#[test]
fn the_committed_vectors_pass() {
    for name in FILES {
        let report = check_file(&vectors(name)).unwrap();
        assert!(report.passes(), "{name}:\n{}", report.table());
        assert!(
            report.worst_rel() < 1e-5,
            "{name}: worst relative error {:.3e}\n{}",
            report.worst_rel(),
            report.table()
        );
        // Every kind of tensor is in the comparison.
        let names: Vec<&str> = report.rows.iter().map(|r| r.name.as_str()).collect();
        let wanted: &[&str] = if name.starts_with("masac") {
            &[
                "call 2 agent 2 actor",
                "call 2 agent 0 target critic 2",
                "call 1 agent 1 critic 1 Adam v",
                "call 2 agent 2 log alpha",
                "call 0 agent 0 alpha loss",
            ]
        } else {
            &[
                "model fit step 2 loss",
                "model fit heads W Adam v max",
                "rollout o'",
                "rollout r",
            ]
        };
        for w in wanted {
            assert!(names.contains(w), "{name}: no comparison of {w}");
        }
    }
}

/// One changed draw or value makes the check fail: a different row in one critic batch or one
/// model-fit batch, one agent's target-actor noise or α noise negated (the same distribution,
/// other draws), another ensemble member for one rollout row, one initial weight of the model.
#[test]
fn a_wrong_draw_or_weight_fails_the_check() {
    let dir = scratch("conformance-perturbed");
    let cases: Vec<(&str, &str, Change)> = vec![
        (
            "masac_spread.json",
            "critic batch row",
            Box::new(|d: &mut Value| {
                let r = &mut d["calls"][1]["steps"][0]["critic_rows"][0][5];
                *r = Value::from((r.as_u64().unwrap() + 1) % 200);
            }),
        ),
        (
            "masac_tag.json",
            "target-actor noise",
            Box::new(|d: &mut Value| {
                let block = &mut d["calls"][0]["steps"][0]["target_noise"][2]["f32le"];
                *block = Value::from(negate_all(block.as_str().unwrap()));
            }),
        ),
        (
            "masac_spread.json",
            "alpha noise",
            Box::new(|d: &mut Value| {
                let block = &mut d["calls"][2]["steps"][0]["alpha_noise"][2]["f32le"];
                *block = Value::from(negate_all(block.as_str().unwrap()));
            }),
        ),
        (
            "model_tag.json",
            "rollout member",
            Box::new(|d: &mut Value| {
                let m = &mut d["model"]["rollout"]["member"][3];
                *m = Value::from((m.as_u64().unwrap() + 1) % 10);
            }),
        ),
        (
            "model_spread.json",
            "model fit batch row",
            Box::new(|d: &mut Value| {
                let r = &mut d["model"]["fit"]["steps"][1]["rows"][17];
                *r = Value::from((r.as_u64().unwrap() + 3) % 200);
            }),
        ),
        (
            "model_spread.json",
            "model weight",
            Box::new(|d: &mut Value| {
                let w = &mut d["model"]["initial"][0]["net.2.weight"]["f32le"];
                *w = Value::from(replace_first_value(w.as_str().unwrap(), 0.9));
            }),
        ),
    ];
    for (file, what, change) in cases {
        let mut doc = load(file);
        change(&mut doc);
        let path = write(&dir, &format!("{what}.json").replace(' ', "_"), &doc);
        let report = check_file(&path).unwrap();
        assert!(!report.passes(), "{what} in {file}: the check still passes");
    }
}

/// Every f32 of a base64 block negated.
fn negate_all(b64: &str) -> String {
    use base64::Engine;
    let engine = base64::engine::general_purpose::STANDARD;
    let mut bytes = engine.decode(b64).unwrap();
    for v in bytes.chunks_exact_mut(4) {
        let x = -f32::from_le_bytes([v[0], v[1], v[2], v[3]]);
        v.copy_from_slice(&x.to_le_bytes());
    }
    engine.encode(bytes)
}

/// An edit of a vector file.
type Change = Box<dyn Fn(&mut Value)>;

/// The first f32 of a base64 block replaced by `value`.
fn replace_first_value(b64: &str, value: f32) -> String {
    use base64::Engine;
    let engine = base64::engine::general_purpose::STANDARD;
    let mut bytes = engine.decode(b64).unwrap();
    bytes[..4].copy_from_slice(&value.to_le_bytes());
    engine.encode(bytes)
}

/// Bad files are typed errors naming the problem, and a hyperparameter that differs from the
/// trainer's default is a mismatch, not something the check adopts.
#[test]
fn bad_files_are_named_errors() {
    let dir = scratch("conformance-bad");
    let missing = check_file(&dir.join("absent.json")).unwrap_err();
    assert!(
        matches!(missing, ConformanceError::Read { .. }),
        "{missing}"
    );

    let garbage = dir.join("garbage.json");
    std::fs::write(&garbage, "{not json").unwrap();
    let e = check_file(&garbage).unwrap_err();
    assert!(
        e.to_string().contains("not a conformance vector file"),
        "{e}"
    );

    let mut doc = load("masac_tag.json");
    doc["hyper"]["gamma"] = Value::from(0.99);
    let e = check_file(&write(&dir, "gamma.json", &doc)).unwrap_err();
    assert!(e.to_string().contains("gamma is 0.99"), "{e}");

    let mut doc = load("masac_tag.json");
    doc["initial"]["agents"][1]["actor"]["net.2.weight"]["f32le"] = Value::from("AAAA");
    let e = check_file(&write(&dir, "short.json", &doc)).unwrap_err();
    assert!(
        e.to_string().contains("agent 1 actor layer 1 weight"),
        "{e}"
    );

    let mut doc = load("masac_spread.json");
    doc["format"] = Value::from("something-else/9");
    let e = check_file(&write(&dir, "format.json", &doc)).unwrap_err();
    assert!(e.to_string().contains("format"), "{e}");

    // A recorded row beyond the buffer is reported, not indexed.
    let mut doc = load("masac_spread.json");
    doc["calls"][0]["steps"][0]["actor_rows"][1][0] = Value::from(100_000);
    let report = check_file(&write(&dir, "row.json", &doc)).unwrap();
    assert!(!report.passes());
    assert!(
        report.faults.iter().any(|f| f.contains("outside the")),
        "{:?}",
        report.faults
    );
}

/// The command: 0 when the files pass, 1 when one differs, 2 when one cannot be read.
#[test]
fn the_command_exits_by_verdict() {
    let bin = env!("CARGO_BIN_EXE_host-trainer");
    let ok = Command::new(bin)
        .args(["conformance", "--summary"])
        .arg(vectors("masac_tag.json"))
        .output()
        .unwrap();
    assert_eq!(
        ok.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    assert!(String::from_utf8_lossy(&ok.stdout).starts_with("PASS"));

    let dir = scratch("conformance-cli");
    let mut doc = load("masac_tag.json");
    let r = &mut doc["calls"][2]["steps"][0]["actor_rows"][0][0];
    *r = Value::from((r.as_u64().unwrap() + 7) % 200);
    let bad = write(&dir, "bad.json", &doc);
    let out = Command::new(bin)
        .arg("conformance")
        .arg(&bad)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stdout).contains("FAIL"));

    let out = Command::new(bin)
        .arg("conformance")
        .arg(dir.join("nothing-here.json"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("nothing-here.json"));
}

/// A PyTorch `nn.Linear` stack from a state dict, in f64: `layers` names in order, ReLU after
/// every layer but the last `heads` (which all read the last hidden layer).
struct TorchNet {
    layers: Vec<(Vec<f64>, Vec<f64>, usize)>, // weight [out][in], bias, in
}

impl TorchNet {
    fn from(doc: &Value, names: &[&str]) -> Self {
        let dec = |e: &Value| -> Vec<f64> {
            use base64::Engine;
            let bytes = base64::engine::general_purpose::STANDARD
                .decode(e["f32le"].as_str().unwrap())
                .unwrap();
            bytes
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64)
                .collect()
        };
        let layers = names
            .iter()
            .map(|n| {
                let w = &doc[format!("{n}.weight")];
                let fan_in = w["shape"][1].as_u64().unwrap() as usize;
                (dec(w), dec(&doc[format!("{n}.bias")]), fan_in)
            })
            .collect();
        Self { layers }
    }

    fn linear(&self, l: usize, x: &[f64]) -> Vec<f64> {
        let (w, b, fan_in) = &self.layers[l];
        b.iter()
            .enumerate()
            .map(|(o, bo)| bo + (0..*fan_in).map(|i| w[o * fan_in + i] * x[i]).sum::<f64>())
            .collect()
    }

    fn hidden(&self, x: &[f64], n: usize) -> Vec<f64> {
        let mut h = x.to_vec();
        for l in 0..n {
            h = self.linear(l, &h).into_iter().map(|v| v.max(0.0)).collect();
        }
        h
    }
}

/// The MASAC vectors exercise the actor's gradient clip (some recorded norm above 0.5) and both
/// branches of the twin-critic minimum in the critic target:
/// recomputed here in f64 from the file alone (target actors with the recorded noise, then the
/// two target critics), each target critic is the smaller on some rows of the first recorded
/// critic batch of every agent.
#[test]
fn the_masac_vectors_exercise_the_clip_and_both_twin_min_branches() {
    let norms: Vec<f64> = ["masac_spread.json", "masac_tag.json"]
        .iter()
        .flat_map(|name| {
            let d = load(name);
            let steps: Vec<Value> = d["calls"]
                .as_array()
                .unwrap()
                .iter()
                .flat_map(|c| c["steps"].as_array().unwrap().clone())
                .collect();
            steps
                .iter()
                .flat_map(|s| s["actor_grad_norm"].as_array().unwrap().clone())
                .map(|v| v.as_f64().unwrap())
                .collect::<Vec<_>>()
        })
        .collect();
    assert!(
        norms.iter().any(|&n| n > 0.5),
        "no recorded actor gradient norm is above the 0.5 clip: {norms:?}"
    );
    for name in ["masac_spread.json", "masac_tag.json"] {
        let d = load(name);
        let obs_dim = d["dims"]["obs"].as_u64().unwrap() as usize;
        let buffer = &d["initial"]["buffer"];
        let decode = |e: &Value| -> Vec<f64> {
            use base64::Engine;
            base64::engine::general_purpose::STANDARD
                .decode(e["f32le"].as_str().unwrap())
                .unwrap()
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64)
                .collect()
        };
        let next_obs = decode(&buffer["next_obs"]);
        let joint = 3 * obs_dim;
        let agents = &d["initial"]["agents"];
        let actors: Vec<TorchNet> = (0..3)
            .map(|j| {
                TorchNet::from(
                    &agents[j]["actor_target"],
                    &["net.0", "net.2", "mu_lay", "sigma_lay"],
                )
            })
            .collect();
        let step = &d["calls"][0]["steps"][0];
        for i in 0..3 {
            let rows: Vec<usize> = step["critic_rows"][i]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_u64().unwrap() as usize)
                .collect();
            let noise = decode(&step["target_noise"][i]); // [j][row][2]
            let critics: Vec<TorchNet> = (0..2)
                .map(|c| {
                    TorchNet::from(
                        &agents[i]["critic_targets"][c],
                        &["net.0", "net.2", "net.4"],
                    )
                })
                .collect();
            let (mut first, mut second) = (0, 0);
            for (r, &row) in rows.iter().enumerate() {
                let o2 = &next_obs[row * joint..(row + 1) * joint];
                let mut x = o2.to_vec();
                for (j, actor) in actors.iter().enumerate() {
                    let h = actor.hidden(&o2[j * obs_dim..(j + 1) * obs_dim], 2);
                    let mu = actor.linear(2, &h);
                    let log_std = actor.linear(3, &h);
                    for k in 0..2 {
                        let z = noise[(j * rows.len() + r) * 2 + k];
                        let sigma = log_std[k].clamp(-20.0, 2.0).exp();
                        x.push((mu[k] + sigma * z).tanh());
                    }
                }
                let q: Vec<f64> = critics
                    .iter()
                    .map(|c| c.linear(2, &c.hidden(&x, 2))[0])
                    .collect();
                if q[0] < q[1] {
                    first += 1;
                } else {
                    second += 1;
                }
            }
            assert!(
                first > 0 && second > 0,
                "{name} agent {i}: target critic 1 smaller on {first} rows, critic 2 on {second}"
            );
        }
    }
}

//! The actual `firmware-sim replay` binary: one reference trace, and malformed inputs that must
//! exit with status 2 and a message naming the field.

use std::path::PathBuf;
use std::process::Command;

use serde_json::Value;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_firmware-sim"))
}

fn scratch(name: &str, content: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("firmware-sim-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, content).unwrap();
    path
}

fn first_episode(scenario: &str) -> Value {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/testdata/mpe_traces.json"
    ))
    .unwrap();
    let all: Value = serde_json::from_str(&text).unwrap();
    all.as_array()
        .unwrap()
        .iter()
        .find(|e| e["input"]["scenario"] == scenario)
        .unwrap()
        .clone()
}

#[test]
fn replay_binary_reproduces_reference_traces() {
    for scenario in ["simple_spread", "simple_tag_coop"] {
        let ep = first_episode(scenario);
        let path = scratch(&format!("{scenario}.json"), &ep["input"].to_string());
        let out = bin().arg("replay").arg(&path).output().unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let got: Value = serde_json::from_slice(&out.stdout).unwrap();
        let (g, w) = (&got["steps"], &ep["expected"]["steps"]);
        assert_eq!(g.as_array().unwrap().len(), 25);
        assert_eq!(got["initial_obs"], ep["expected"]["initial_obs"]);
        for t in 0..25 {
            // Key sets must match exactly (tag steps carry no collisions/occupied).
            let gk: Vec<_> = g[t].as_object().unwrap().keys().cloned().collect();
            let wk: Vec<_> = w[t].as_object().unwrap().keys().cloned().collect();
            assert_eq!(gk, wk);
            for (a, b) in g[t]["obs"]
                .as_array()
                .unwrap()
                .iter()
                .zip(w[t]["obs"].as_array().unwrap())
            {
                for (x, y) in a.as_array().unwrap().iter().zip(b.as_array().unwrap()) {
                    assert!((x.as_f64().unwrap() - y.as_f64().unwrap()).abs() <= 1e-9);
                }
            }
            assert_eq!(g[t]["rewards"].as_array().unwrap().len(), 3);
        }
    }
}

/// Runs `replay` on `content`; asserts exit status 2 and that stderr contains every needle.
fn assert_rejected(name: &str, content: &str, needles: &[&str]) {
    let path = scratch(name, content);
    let out = bin().arg("replay").arg(&path).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{name}: stderr {stderr}");
    for n in needles {
        assert!(stderr.contains(n), "{name}: {n:?} not in {stderr:?}");
    }
    assert!(!stderr.contains("panicked"), "{name}: {stderr}");
}

fn spread_input() -> Value {
    first_episode("simple_spread")["input"].clone()
}

#[test]
fn malformed_traces_exit_2_naming_the_field() {
    assert_rejected(
        "not_json.json",
        "{\"scenario\": ",
        &["malformed JSON", "line 1"],
    );

    let mut v = spread_input();
    v.as_object_mut().unwrap().remove("landmarks");
    assert_rejected("missing.json", &v.to_string(), &["landmarks", "missing"]);

    let mut v = spread_input();
    v["agents"].as_array_mut().unwrap().pop();
    assert_rejected(
        "agents.json",
        &v.to_string(),
        &["agents", "expected 3", "got 2"],
    );

    let mut v = spread_input();
    v["steps"][4]["actions"].as_array_mut().unwrap().pop();
    assert_rejected(
        "actions.json",
        &v.to_string(),
        &["steps[4].actions", "expected 3"],
    );

    let mut v = spread_input();
    v["landmarks"]
        .as_array_mut()
        .unwrap()
        .push(serde_json::json!([0.0, 0.0]));
    assert_rejected("landmarks.json", &v.to_string(), &["landmarks", "got 4"]);

    // Python's json writes NaN and Infinity literally, and 1e999 overflows f64: the field holding
    // them must be named. A sentinel value is placed, then its text replaced.
    let with_literal = |literal: &str| {
        let mut v = spread_input();
        v["steps"][0]["actions"][0] = serde_json::json!([12345.5, 0.0]);
        v["agents"][1]["v"] = serde_json::json!([0.0, 6789.25]);
        v.to_string().replace("12345.5", literal)
    };
    assert_rejected(
        "nan.json",
        &with_literal("NaN"),
        &["steps[0].actions[0][0]", "not a finite number"],
    );
    assert_rejected(
        "inf.json",
        &with_literal("-Infinity"),
        &["steps[0].actions[0][0]", "not a finite number"],
    );
    let overflow = with_literal("0.5").replace("6789.25", "1e999");
    assert_rejected(
        "overflow.json",
        &overflow,
        &["agents[1].v[1]", "not a finite number"],
    );

    let mut v = spread_input();
    v["scenario"] = "simple_tag".into();
    assert_rejected("scenario.json", &v.to_string(), &["scenario", "simple_tag"]);

    let mut v = spread_input();
    v["steps"][2]["prey_force"] = serde_json::json!([0.1, 0.2]);
    assert_rejected("prey.json", &v.to_string(), &["steps[2].prey_force"]);

    let mut tag = first_episode("simple_tag_coop")["input"].clone();
    tag["steps"][7]
        .as_object_mut()
        .unwrap()
        .remove("prey_force");
    assert_rejected(
        "tag_prey.json",
        &tag.to_string(),
        &["steps[7].prey_force", "missing"],
    );

    let mut v = spread_input();
    v["agents"][0]["p"] = serde_json::json!([0.0, "x"]);
    assert_rejected(
        "type.json",
        &v.to_string(),
        &["agents[0].p[1]", "expected a number"],
    );

    let mut v = spread_input();
    v["agent"] = serde_json::json!([]);
    assert_rejected("unknown.json", &v.to_string(), &["agent", "unknown field"]);
}

#[test]
fn missing_file_exits_2_naming_the_path() {
    let out = bin()
        .args(["replay", "/nonexistent/trace.json"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/trace.json"));
}

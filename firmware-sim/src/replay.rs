//! Replay of a JSON trace through the world, for conformance and debugging
//! (`firmware-sim replay TRACE.json`).
//!
//! Input document:
//! ```json
//! {"scenario": "simple_spread" | "simple_tag_coop",
//!  "agents": [{"p": [x, y], "v": [vx, vy]}, ...],   // world order; for tag the prey is last
//!  "landmarks": [[x, y], ...],
//!  "steps": [{"actions": [[ax, ay], ...],           // one per learning agent
//!             "prey_force": [fx, fy]}, ...]}         // tag only: replaces the scripted prey
//! ```
//! Output document (observations and rewards after each step; `collisions` and `occupied` only
//! for spread):
//! ```json
//! {"initial_obs": [[...], ...],
//!  "steps": [{"agents": [{"p": [..], "v": [..]}, ...], "obs": [[...], ...],
//!             "rewards": [r, ...], "collisions": [c, ...], "occupied": n}, ...]}
//! ```
//!
//! The input is checked field by field; every error names the offending field by its path
//! (`steps[3].actions[1][0]`). Python's `json` writes `NaN` and `Infinity` literally, and huge
//! literals overflow to infinity, so those are recognised and reported as non-finite fields
//! instead of as a bare syntax error.

use serde::Serialize;
use serde_json::{Map, Value};

use crate::world::{Env, EnvConfig, ObsBuf, Scenario, Vec2, WorldError, ACT_DIM, N_AGENTS};

/// Why a trace could not be replayed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The text is not JSON.
    #[error("malformed JSON at line {line}, column {column}: {message}")]
    Syntax {
        /// 1-based line of the error.
        line: usize,
        /// 1-based column of the error.
        column: usize,
        /// serde_json's description.
        message: String,
    },
    /// A field is missing, of the wrong type or shape, or holds a bad value.
    #[error("{path}: {message}")]
    Field {
        /// Path of the field, e.g. `steps[3].actions[1]`.
        path: String,
        /// What is wrong with it.
        message: String,
    },
    /// The world rejected the state (should be caught by the field checks first).
    #[error(transparent)]
    World(#[from] WorldError),
}

/// One agent's state, as read and as printed.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct AgentState {
    /// Position.
    pub p: Vec2,
    /// Velocity.
    pub v: Vec2,
}

/// One step of a trace.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TraceStep {
    /// One action per learning agent.
    pub actions: [[f64; ACT_DIM]; N_AGENTS],
    /// Tag: the prey's force for this step (replaces the scripted prey). Spread: `None`.
    pub prey_force: Option<Vec2>,
}

/// A validated replay input.
#[derive(Clone, Debug, PartialEq)]
pub struct Trace {
    /// The task.
    pub scenario: Scenario,
    /// Initial agent states in world order (tag: prey last).
    pub agents: Vec<AgentState>,
    /// Landmark positions.
    pub landmarks: Vec<Vec2>,
    /// The steps to apply.
    pub steps: Vec<TraceStep>,
}

/// The state and outputs after one step.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StepRecord {
    /// Every agent's state in world order.
    pub agents: Vec<AgentState>,
    /// Each learning agent's observation.
    pub obs: Vec<Vec<f64>>,
    /// Each learning agent's reward.
    pub rewards: Vec<f64>,
    /// Spread only: per-agent collision counts, self included.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub collisions: Option<[u32; N_AGENTS]>,
    /// Spread only: occupied landmarks.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub occupied: Option<u32>,
}

/// What `firmware-sim replay` prints.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ReplayOutput {
    /// Each learning agent's observation of the initial state.
    pub initial_obs: Vec<Vec<f64>>,
    /// One record per step.
    pub steps: Vec<StepRecord>,
}

/// Parses and validates a trace document.
pub fn parse_trace(text: &str) -> Result<Trace, ReplayError> {
    let quoted = quote_non_finite(text);
    let root: Value = serde_json::from_str(&quoted).map_err(|e| ReplayError::Syntax {
        line: e.line(),
        column: e.column(),
        message: e.to_string(),
    })?;
    let root = object(
        &root,
        "(document)",
        &["scenario", "agents", "landmarks", "steps"],
    )?;

    let scenario_field = required(root, "scenario", "")?;
    let scenario = match scenario_field {
        Value::String(s) => s.parse::<Scenario>().map_err(|e| field("scenario", e))?,
        other => return Err(field("scenario", type_msg("a string", other))),
    };

    let agents_v = array(required(root, "agents", "")?, "agents")?;
    expect_len(
        "agents",
        agents_v.len(),
        scenario.n_world_agents(),
        scenario,
    )?;
    let mut agents = Vec::with_capacity(agents_v.len());
    for (i, a) in agents_v.iter().enumerate() {
        let path = format!("agents[{i}]");
        let obj = object(a, &path, &["p", "v"])?;
        agents.push(AgentState {
            p: vec2(required(obj, "p", &path)?, &format!("{path}.p"))?,
            v: vec2(required(obj, "v", &path)?, &format!("{path}.v"))?,
        });
    }

    let landmarks_v = array(required(root, "landmarks", "")?, "landmarks")?;
    expect_len(
        "landmarks",
        landmarks_v.len(),
        scenario.n_landmarks(),
        scenario,
    )?;
    let landmarks = landmarks_v
        .iter()
        .enumerate()
        .map(|(l, v)| vec2(v, &format!("landmarks[{l}]")))
        .collect::<Result<Vec<_>, _>>()?;

    let steps_v = array(required(root, "steps", "")?, "steps")?;
    let mut steps = Vec::with_capacity(steps_v.len());
    for (t, s) in steps_v.iter().enumerate() {
        let path = format!("steps[{t}]");
        let obj = object(s, &path, &["actions", "prey_force"])?;
        let actions_path = format!("{path}.actions");
        let actions_v = array(required(obj, "actions", &path)?, &actions_path)?;
        expect_len(&actions_path, actions_v.len(), N_AGENTS, scenario)?;
        let mut actions = [[0.0; ACT_DIM]; N_AGENTS];
        for (i, a) in actions_v.iter().enumerate() {
            actions[i] = vec2(a, &format!("{actions_path}[{i}]"))?;
        }
        let prey_path = format!("{path}.prey_force");
        let prey_force = match (scenario, obj.get("prey_force")) {
            (Scenario::SimpleTagCoop, Some(v)) => Some(vec2(v, &prey_path)?),
            (Scenario::SimpleTagCoop, None) => {
                return Err(field(&prey_path, "missing (required for simple_tag_coop)"))
            }
            (Scenario::SimpleSpread, Some(_)) => {
                return Err(field(&prey_path, "only allowed for simple_tag_coop"))
            }
            (Scenario::SimpleSpread, None) => None,
        };
        steps.push(TraceStep {
            actions,
            prey_force,
        });
    }

    Ok(Trace {
        scenario,
        agents,
        landmarks,
        steps,
    })
}

/// Runs a validated trace through the world.
pub fn run_trace(trace: &Trace) -> Result<ReplayOutput, ReplayError> {
    let mut env = Env::new(EnvConfig::new(trace.scenario));
    let p: Vec<Vec2> = trace.agents.iter().map(|a| a.p).collect();
    let v: Vec<Vec2> = trace.agents.iter().map(|a| a.v).collect();
    env.set_state(&p, &v, &trace.landmarks)?;
    let initial_obs = observations(&env);

    let is_spread = trace.scenario == Scenario::SimpleSpread;
    let mut steps = Vec::with_capacity(trace.steps.len());
    for step in &trace.steps {
        let info = env.step_with_prey_force(&step.actions, step.prey_force.unwrap_or([0.0; 2]));
        let agents = env
            .agent_positions()
            .iter()
            .zip(env.agent_velocities())
            .map(|(&p, &v)| AgentState { p, v })
            .collect();
        steps.push(StepRecord {
            agents,
            obs: observations(&env),
            rewards: vec![info.team_reward; N_AGENTS],
            collisions: is_spread.then_some(info.collisions),
            occupied: is_spread.then_some(info.occupied),
        });
    }
    Ok(ReplayOutput { initial_obs, steps })
}

/// Parses, validates and runs a trace document.
pub fn replay_str(text: &str) -> Result<ReplayOutput, ReplayError> {
    run_trace(&parse_trace(text)?)
}

/// Every learning agent's observation, cut to the scenario's length.
fn observations(env: &Env) -> Vec<Vec<f64>> {
    let mut buf: [ObsBuf; N_AGENTS] = Default::default();
    env.observe_all(&mut buf);
    buf.iter().map(|o| o[..env.obs_dim()].to_vec()).collect()
}

fn field(path: &str, message: impl ToString) -> ReplayError {
    ReplayError::Field {
        path: path.to_owned(),
        message: message.to_string(),
    }
}

fn type_msg(expected: &str, got: &Value) -> String {
    let kind = match got {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    };
    format!("expected {expected}, got {kind}")
}

/// `value` as an object whose keys are all in `allowed` (catches misspelt fields).
fn object<'a>(
    value: &'a Value,
    path: &str,
    allowed: &[&str],
) -> Result<&'a Map<String, Value>, ReplayError> {
    let obj = value
        .as_object()
        .ok_or_else(|| field(path, type_msg("an object", value)))?;
    if let Some(unknown) = obj.keys().find(|k| !allowed.contains(&k.as_str())) {
        let path = if path == "(document)" {
            unknown.clone()
        } else {
            format!("{path}.{unknown}")
        };
        return Err(field(&path, "unknown field"));
    }
    Ok(obj)
}

fn required<'a>(
    obj: &'a Map<String, Value>,
    key: &str,
    parent: &str,
) -> Result<&'a Value, ReplayError> {
    obj.get(key).ok_or_else(|| {
        let path = if parent.is_empty() {
            key.to_owned()
        } else {
            format!("{parent}.{key}")
        };
        field(&path, "missing")
    })
}

fn array<'a>(value: &'a Value, path: &str) -> Result<&'a Vec<Value>, ReplayError> {
    value
        .as_array()
        .ok_or_else(|| field(path, type_msg("an array", value)))
}

fn expect_len(
    path: &str,
    got: usize,
    expected: usize,
    scenario: Scenario,
) -> Result<(), ReplayError> {
    if got == expected {
        Ok(())
    } else {
        Err(field(
            path,
            format!("expected {expected} entries for {scenario}, got {got}"),
        ))
    }
}

/// A finite number; the quoted non-finite markers of [`quote_non_finite`] are reported as such.
fn number(value: &Value, path: &str) -> Result<f64, ReplayError> {
    match value {
        Value::Number(n) => match n.as_f64() {
            Some(x) if x.is_finite() => Ok(x),
            _ => Err(field(path, format!("not a finite number ({n})"))),
        },
        Value::String(s) if s.starts_with(NON_FINITE_MARK) => Err(field(
            path,
            format!("not a finite number ({})", &s[NON_FINITE_MARK.len()..]),
        )),
        other => Err(field(path, type_msg("a number", other))),
    }
}

fn vec2(value: &Value, path: &str) -> Result<Vec2, ReplayError> {
    let items = array(value, path)?;
    if items.len() != 2 {
        return Err(field(
            path,
            format!("expected 2 numbers [x, y], got {}", items.len()),
        ));
    }
    Ok([
        number(&items[0], &format!("{path}[0]"))?,
        number(&items[1], &format!("{path}[1]"))?,
    ])
}

/// Prefix of the string a non-finite literal is turned into before parsing.
const NON_FINITE_MARK: &str = "\u{0}non-finite:";

/// Rewrites the tokens `NaN`, `Infinity`, `-Infinity` and number literals that overflow f64,
/// outside strings, into marked strings, so that the field check can name the field holding
/// them. Everything else is copied unchanged, so valid JSON parses exactly as before.
fn quote_non_finite(text: &str) -> std::borrow::Cow<'_, str> {
    let bytes = text.as_bytes();
    let mut out: Option<String> = None;
    let mut copied = 0; // bytes of `text` already reflected in `out`
    let mut i = 0;
    let mut in_string = false;
    while i < bytes.len() {
        let c = bytes[i];
        if in_string {
            match c {
                b'\\' => i += 2,
                b'"' => {
                    in_string = false;
                    i += 1
                }
                _ => i += 1,
            }
            continue;
        }
        if c == b'"' {
            in_string = true;
            i += 1;
            continue;
        }
        let is_token_start = c == b'-' || c.is_ascii_digit() || c == b'N' || c == b'I';
        if !is_token_start {
            i += 1;
            continue;
        }
        let start = i;
        while i < bytes.len() && (bytes[i].is_ascii_alphanumeric() || b"+-.".contains(&bytes[i])) {
            i += 1;
        }
        let token = &text[start..i];
        let non_finite = match token {
            "NaN" | "Infinity" | "-Infinity" => true,
            _ => token.parse::<f64>().is_ok_and(|x| !x.is_finite()),
        };
        if non_finite {
            let s = out.get_or_insert_with(String::new);
            s.push_str(&text[copied..start]);
            s.push('"');
            s.push_str(&NON_FINITE_MARK.replace('\u{0}', "\\u0000"));
            s.push_str(token);
            s.push('"');
            copied = i;
        }
    }
    match out {
        None => std::borrow::Cow::Borrowed(text),
        Some(mut s) => {
            s.push_str(&text[copied..]);
            std::borrow::Cow::Owned(s)
        }
    }
}

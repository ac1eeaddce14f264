//! Conformance against the authors' own code: recorded learner calls replayed through the
//! production learner, every tensor compared (`docs/CONFORMANCE.md`).
//!
//! A vector file is written by `experiments/conformance/authors_vectors.py` from the authors'
//! PyTorch objects at run time. It holds a starting state (every network of every agent, the
//! optimiser states, log α, the real buffer B_env, the learner-call counter) and then what the
//! authors' code did from there:
//! - for MASAC, K learner calls: each call's inputs `(o_t, R, a_t)`, every random draw of its
//!   gradient steps by role (batch rows, target-actor noise, actor noise, α noise), every loss,
//!   and every tensor after the call;
//! - for MAMBPO's world model, one fit of a few AMSGrad steps on recorded batches and one rollout
//!   batch (start rows, action noise, member per row, that member's Gaussian noise, the rows
//!   produced).
//!
//! [`check_file`] loads the state into a [`Trainer`] / [`Mambpo`], replays the calls through the
//! functions `train` runs ([`Trainer::learner_call_recorded`], [`Mambpo::train_model`],
//! [`Mambpo::generate_rollouts`]) with the recorded draws in place of the seeded streams
//! ([`RecordedDraws`], [`RecordedRollout`]), and compares every tensor with the authors' values.
//!
//! # Tolerance
//! Both sides compute in f32, in a different order (PyTorch's MKL/oneDNN kernels against this
//! crate's `gemm` products and its own reductions), so results agree to rounding, not bit for
//! bit. A tensor passes when `max |ours − theirs| ≤ ATOL + RTOL · max |theirs|` (the error is
//! measured against the tensor's scale, not element by element, because an element near zero
//! has no meaningful relative error). See [`RTOL`] and [`ATOL`] for the values and why.
//!
//! One exception, for the world model's fit only: a hidden unit whose pre-activation on some
//! batch row lies within rounding of LeakyReLU's kink takes the slope 1 on one side and 0.01 on
//! the other, and every weight into and out of that unit then differs by far more than
//! rounding. With 10 members × 4 layers × 200 units × 512 rows per step, a few such units per
//! fit are expected at the authors' widths (seen: one unit of one member's layer, with its 200
//! input weights). So a model-fit tensor also passes when at most [`MODEL_KINK_FRACTION`] of
//! its values are beyond the tolerance. A real difference (a missing term, a wrong batch, a
//! member out of order) moves every value.

use crate::buffer::{ReplayBuffer, RowDims, TransitionSource};
use crate::config::{ScenarioName, TrainConfig};
use crate::mambpo::{Mambpo, MambpoSettings, RolloutDraws};
use crate::masac::{AgentState, ACT_DIM};

/// The authors' recordings are of the paper's team of three.
const N_AGENTS: usize = 3;
use crate::nn::Net;
use crate::optim::AdamState;
use crate::rng::{stream_rng, Draws, Stream};
use crate::trainer::{TrainState, Trainer};
use base64::Engine;
use serde::Deserialize;
use std::collections::{BTreeMap, VecDeque};
use std::fmt::Write as _;
use std::path::Path;

/// Relative tolerance against a tensor's largest magnitude: 1e-4. One gradient step in f32
/// with a different summation order leaves relative differences of about 1e-6 in the
/// gradients; Adam divides each moment by the square root of the second moment, which turns
/// a relative difference ε in a small gradient into about ε of the step `lr = 0.003`, and the
/// three calls compound it. Measured on the committed vectors: at most a few 1e-6
/// (`docs/CONFORMANCE.md`), so 1e-4 leaves a margin of more than 10× while any real
/// difference in the maths (a wrong batch, a missing term, a swapped network) shows as 1e-2 or
/// more.
pub const RTOL: f64 = 1e-4;
/// Absolute floor of the tolerance: 1e-6, for tensors that are (almost) all zero, such as the
/// Adam moments of a bias whose gradient vanishes.
pub const ATOL: f64 = 1e-6;
/// The fraction of a world-model-fit tensor's values that may be beyond the tolerance (units
/// at LeakyReLU's kink; see the module docs): 1 %. Measured at the authors' widths on two
/// seeds: at most 0.045 % of a layer's weights (180 of 400,000) and 0.15 % of its biases (3
/// units of 2,000); a real difference moves most values.
pub const MODEL_KINK_FRACTION: f64 = 1e-2;

/// Why a vector file could not be checked.
#[derive(Debug, thiserror::Error)]
pub enum ConformanceError {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Read {
        /// The file.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is not a vector file of a supported format.
    #[error("{0}")]
    Format(String),
    /// The file's state does not fit the trainer (dimensions, hyperparameters).
    #[error("{0}")]
    Mismatch(String),
    /// The trainer failed while replaying.
    #[error("the trainer failed while replaying: {0}")]
    Trainer(String),
}

fn format_err(msg: impl Into<String>) -> ConformanceError {
    ConformanceError::Format(msg.into())
}

// ---------------------------------------------------------------------------------------------
// The file (docs/CONFORMANCE.md).

/// The format name a vector file must carry.
pub const FORMAT: &str = "mambpo-conformance/1";

#[derive(Deserialize)]
struct VectorFile {
    format: String,
    #[serde(default)]
    source: serde_json::Value,
    scenario: String,
    seed: u64,
    config: String,
    hyper: HyperDoc,
    dims: DimsDoc,
    initial: InitialDoc,
    calls: Vec<CallDoc>,
    model: Option<ModelDoc>,
}

#[derive(Deserialize)]
struct HyperDoc {
    gamma: f64,
    tau: f64,
    lr_actor: f64,
    lr_critic: f64,
    lr_model: f64,
    l2_model: f64,
    batch_size: usize,
    real_rows: usize,
    grad_steps: u32,
    target_entropy: f64,
    actor_hidden: Vec<usize>,
    critic_hidden: Vec<usize>,
    model_hidden: Vec<usize>,
    members: usize,
}

#[derive(Deserialize)]
struct DimsDoc {
    agents: usize,
    obs: usize,
    act: usize,
}

/// A tensor: its shape and its f32 values, little-endian, base64.
#[derive(Deserialize)]
struct Enc {
    shape: Vec<usize>,
    f32le: String,
}

impl Enc {
    fn decode(&self, what: &str) -> Result<Vec<f32>, ConformanceError> {
        let bytes = base64::engine::general_purpose::STANDARD
            .decode(&self.f32le)
            .map_err(|e| format_err(format!("{what}: bad base64 ({e})")))?;
        let n: usize = self.shape.iter().product();
        if bytes.len() != 4 * n {
            return Err(format_err(format!(
                "{what}: shape {:?} needs {} bytes, the data has {}",
                self.shape,
                4 * n,
                bytes.len()
            )));
        }
        Ok(bytes
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect())
    }

    /// The values, checked to have exactly `shape`.
    fn decode_shaped(&self, what: &str, shape: &[usize]) -> Result<Vec<f32>, ConformanceError> {
        if self.shape != shape {
            return Err(ConformanceError::Mismatch(format!(
                "{what}: shape {:?} in the file, {shape:?} expected",
                self.shape
            )));
        }
        self.decode(what)
    }
}

type NetDoc = BTreeMap<String, Enc>;

#[derive(Deserialize)]
struct AdamDoc {
    step: u64,
    exp_avg: Enc,
    exp_avg_sq: Enc,
    max_exp_avg_sq: Option<Enc>,
}

#[derive(Deserialize)]
struct AgentDoc {
    actor: NetDoc,
    actor_target: NetDoc,
    critics: Vec<NetDoc>,
    critic_targets: Vec<NetDoc>,
    log_alpha: f32,
    actor_adam: Vec<AdamDoc>,
    critic_adam: Vec<Vec<AdamDoc>>,
    alpha_adam: AdamDoc,
}

#[derive(Deserialize)]
struct BufferDoc {
    rows: usize,
    next_idx: usize,
    capacity: usize,
    obs: Enc,
    act: Enc,
    rew: Enc,
    next_obs: Enc,
    done: Enc,
}

#[derive(Deserialize)]
struct InitialDoc {
    k: u64,
    buffer: BufferDoc,
    agents: Vec<AgentDoc>,
}

#[derive(Deserialize)]
struct CallInputDoc {
    obs: Enc,
    reward: f32,
    act: Enc,
}

#[derive(Deserialize)]
struct LossesDoc {
    critic: Vec<[f64; 2]>,
    actor: Vec<f64>,
    alpha: Vec<f64>,
}

#[derive(Deserialize)]
struct StepDoc {
    critic_rows: Vec<Vec<usize>>,
    target_noise: Vec<Enc>,
    actor_rows: Vec<Vec<usize>>,
    actor_noise: Vec<Enc>,
    alpha_noise: Vec<Enc>,
    losses: LossesDoc,
}

#[derive(Deserialize)]
struct AfterDoc {
    agents: Vec<AgentDoc>,
    buffer_rows: usize,
}

#[derive(Deserialize)]
struct CallDoc {
    k: u64,
    stored_transition: bool,
    input: CallInputDoc,
    steps: Vec<StepDoc>,
    after: AfterDoc,
}

#[derive(Deserialize)]
struct FitStepDoc {
    rows: Vec<usize>,
    loss: f64,
}

#[derive(Deserialize)]
struct FitDoc {
    steps: Vec<FitStepDoc>,
    after: Vec<NetDoc>,
    adam: Vec<AdamDoc>,
}

#[derive(Deserialize)]
struct RolloutRowsDoc {
    obs: Enc,
    act: Enc,
    rew: Enc,
    next_obs: Enc,
}

#[derive(Deserialize)]
struct RolloutDoc {
    start_rows: Vec<usize>,
    action_noise: Vec<Enc>,
    member: Vec<usize>,
    obs_noise: Enc,
    reward_noise: Enc,
    rows: RolloutRowsDoc,
}

#[derive(Deserialize)]
struct ModelDoc {
    initial: Vec<NetDoc>,
    fit: FitDoc,
    rollout: RolloutDoc,
}

// ---------------------------------------------------------------------------------------------
// PyTorch layout → the trainer's flat networks.

/// One PyTorch `nn.Linear` per name, in the trainer's layer order.
const ACTOR_LAYERS: [&str; 4] = ["net.0", "net.2", "mu_lay", "sigma_lay"];
const CRITIC_LAYERS: [&str; 3] = ["net.0", "net.2", "net.4"];

/// The trainer's flat layout (`W[in][out]` then `b`, layer by layer) of PyTorch tensors given
/// per parameter in `parameters()` order (`[out][in]` weight, then bias, layer by layer): used
/// for weights and for Adam moments alike.
fn flatten(
    shapes: &[(usize, usize)],
    tensors: &[&Enc],
    what: &str,
) -> Result<Vec<f32>, ConformanceError> {
    if tensors.len() != 2 * shapes.len() {
        return Err(ConformanceError::Mismatch(format!(
            "{what}: {} tensors, {} expected",
            tensors.len(),
            2 * shapes.len()
        )));
    }
    let mut flat = Vec::with_capacity(shapes.iter().map(|&(i, o)| i * o + o).sum());
    for (l, &(fan_in, fan_out)) in shapes.iter().enumerate() {
        let w = tensors[2 * l]
            .decode_shaped(&format!("{what} layer {l} weight"), &[fan_out, fan_in])?;
        let b = tensors[2 * l + 1].decode_shaped(&format!("{what} layer {l} bias"), &[fan_out])?;
        push_torch_linear(&mut flat, &w, &b, fan_in);
    }
    Ok(flat)
}

/// Appends one PyTorch `nn.Linear` (`weight [out][in]`, `bias [out]`) to a flat network in the
/// trainer's layout (`W[in][out]`, then `b`).
pub(crate) fn push_torch_linear(flat: &mut Vec<f32>, weight: &[f32], bias: &[f32], fan_in: usize) {
    let fan_out = bias.len();
    debug_assert_eq!(weight.len(), fan_in * fan_out);
    for i in 0..fan_in {
        flat.extend((0..fan_out).map(|o| weight[o * fan_in + i]));
    }
    flat.extend_from_slice(bias);
}

fn net_from_doc(
    doc: &NetDoc,
    layers: &[&str],
    shapes: &[(usize, usize)],
    what: &str,
) -> Result<Net, ConformanceError> {
    let mut tensors = Vec::with_capacity(2 * layers.len());
    for l in layers {
        for part in ["weight", "bias"] {
            let name = format!("{l}.{part}");
            tensors.push(
                doc.get(&name)
                    .ok_or_else(|| format_err(format!("{what}: no tensor {name}")))?,
            );
        }
    }
    if doc.len() != tensors.len() {
        return Err(format_err(format!(
            "{what}: {} tensors, expected exactly {layers:?}",
            doc.len()
        )));
    }
    Ok(Net {
        shapes: shapes.to_vec(),
        params: flatten(shapes, &tensors, what)?,
    })
}

fn adam_from_doc(
    docs: &[AdamDoc],
    shapes: &[(usize, usize)],
    what: &str,
) -> Result<AdamState, ConformanceError> {
    let step = docs.first().map_or(0, |d| d.step);
    if docs.iter().any(|d| d.step != step) {
        return Err(format_err(format!(
            "{what}: tensors at different Adam steps"
        )));
    }
    let m: Vec<&Enc> = docs.iter().map(|d| &d.exp_avg).collect();
    let v: Vec<&Enc> = docs.iter().map(|d| &d.exp_avg_sq).collect();
    Ok(AdamState {
        step,
        m: flatten(shapes, &m, &format!("{what} exp_avg"))?,
        v: flatten(shapes, &v, &format!("{what} exp_avg_sq"))?,
    })
}

struct Shapes {
    actor: Vec<(usize, usize)>,
    critic: Vec<(usize, usize)>,
}

fn agent_from_doc(doc: &AgentDoc, s: &Shapes, i: usize) -> Result<AgentState, ConformanceError> {
    let what = |n: &str| format!("agent {i} {n}");
    if doc.critics.len() != 2 || doc.critic_targets.len() != 2 || doc.critic_adam.len() != 2 {
        return Err(format_err(what(
            "needs two critics, two targets, two Adams",
        )));
    }
    let critic = |d: &NetDoc, n: &str| net_from_doc(d, &CRITIC_LAYERS, &s.critic, &what(n));
    let alpha = &doc.alpha_adam;
    let alpha_m = alpha.exp_avg.decode_shaped(&what("alpha exp_avg"), &[1])?;
    let alpha_v = alpha
        .exp_avg_sq
        .decode_shaped(&what("alpha exp_avg_sq"), &[1])?;
    Ok(AgentState {
        actor: net_from_doc(&doc.actor, &ACTOR_LAYERS, &s.actor, &what("actor"))?,
        actor_target: net_from_doc(
            &doc.actor_target,
            &ACTOR_LAYERS,
            &s.actor,
            &what("target actor"),
        )?,
        critics: [
            critic(&doc.critics[0], "critic 1")?,
            critic(&doc.critics[1], "critic 2")?,
        ],
        critic_targets: [
            critic(&doc.critic_targets[0], "target critic 1")?,
            critic(&doc.critic_targets[1], "target critic 2")?,
        ],
        actor_opt: adam_from_doc(&doc.actor_adam, &s.actor, &what("actor Adam"))?,
        critic_opts: [
            adam_from_doc(&doc.critic_adam[0], &s.critic, &what("critic 1 Adam"))?,
            adam_from_doc(&doc.critic_adam[1], &s.critic, &what("critic 2 Adam"))?,
        ],
        log_alpha: doc.log_alpha,
        alpha_opt: AdamState {
            step: alpha.step,
            m: alpha_m,
            v: alpha_v,
        },
    })
}

fn agents_from_docs(docs: &[AgentDoc], s: &Shapes) -> Result<Vec<AgentState>, ConformanceError> {
    if docs.len() != N_AGENTS {
        return Err(format_err(format!(
            "{} agents, {N_AGENTS} expected",
            docs.len()
        )));
    }
    docs.iter()
        .enumerate()
        .map(|(i, d)| agent_from_doc(d, s, i))
        .collect()
}

fn buffer_from_doc(doc: &BufferDoc, dims: RowDims) -> Result<ReplayBuffer, ConformanceError> {
    if doc.next_idx != doc.rows || doc.rows > doc.capacity {
        return Err(ConformanceError::Mismatch(
            "the recorded real buffer has wrapped around; record it before it is full".into(),
        ));
    }
    let n = doc.rows;
    let obs = doc.obs.decode_shaped("buffer obs", &[n, dims.obs])?;
    let act = doc.act.decode_shaped("buffer act", &[n, dims.act])?;
    let rew = doc.rew.decode_shaped("buffer rew", &[n])?;
    let next = doc
        .next_obs
        .decode_shaped("buffer next_obs", &[n, dims.obs])?;
    let done = doc.done.decode_shaped("buffer done", &[n])?;
    let mut buf = ReplayBuffer::new(dims, doc.capacity);
    for r in 0..n {
        buf.push(
            &obs[r * dims.obs..(r + 1) * dims.obs],
            &act[r * dims.act..(r + 1) * dims.act],
            rew[r],
            &next[r * dims.obs..(r + 1) * dims.obs],
            done[r],
        );
    }
    Ok(buf)
}

// ---------------------------------------------------------------------------------------------
// Recorded draws.

/// Draws replayed from a vector file in the order the trainer requests them: row indices and
/// blocks of normals. A request the recording cannot serve (exhausted, an index out of range, a
/// block of another length) is remembered in `fault`, and the check reports it.
#[derive(Debug, Default)]
pub struct RecordedDraws {
    indices: VecDeque<usize>,
    blocks: VecDeque<Vec<f32>>,
    /// The first request that did not match the recording.
    pub fault: Option<String>,
}

impl RecordedDraws {
    fn fail(&mut self, msg: String) {
        self.fault.get_or_insert(msg);
    }

    /// Whether every recorded draw was used.
    fn exhausted(&self) -> bool {
        self.indices.is_empty() && self.blocks.is_empty()
    }
}

impl Draws for RecordedDraws {
    fn index(&mut self, n: usize) -> usize {
        match self.indices.pop_front() {
            Some(i) if i < n => i,
            Some(i) => {
                self.fail(format!(
                    "recorded row {i} is outside the {n} rows of the buffer"
                ));
                0
            }
            None => {
                self.fail("the trainer drew more rows than were recorded".into());
                0
            }
        }
    }

    fn normals(&mut self, out: &mut [f32]) {
        match self.blocks.pop_front() {
            Some(b) if b.len() == out.len() => out.copy_from_slice(&b),
            Some(b) => {
                self.fail(format!(
                    "the trainer drew {} normals where the recording has {}",
                    out.len(),
                    b.len()
                ));
                out.fill(0.0);
            }
            None => {
                self.fail("the trainer drew more normals than were recorded".into());
                out.fill(0.0);
            }
        }
    }
}

/// A recorded rollout batch: each row's start row, member and noise
/// (`[action noise of every agent | observation noise | reward noise]`).
pub struct RecordedRollout {
    start: Vec<usize>,
    member: Vec<usize>,
    noise: Vec<f32>,
    noise_len: usize,
}

impl RolloutDraws for RecordedRollout {
    fn draw(
        &self,
        row: usize,
        _real_len: usize,
        _members: usize,
        noise: &mut [f32],
    ) -> (usize, usize) {
        let src = &self.noise[row * self.noise_len..][..noise.len()];
        noise.copy_from_slice(src);
        (self.start[row], self.member[row])
    }
}

// ---------------------------------------------------------------------------------------------
// Comparison.

/// One tensor compared.
#[derive(Debug, Clone, PartialEq)]
pub struct Comparison {
    /// What it is, e.g. `call 2 agent 0 critic 1`.
    pub name: String,
    /// Number of values.
    pub len: usize,
    /// max |ours − theirs|.
    pub max_abs: f64,
    /// max |theirs|.
    pub scale: f64,
    /// Values beyond the tolerance.
    pub outliers: usize,
    /// How many outliers the tensor may have and still pass (0 but for the model fit).
    pub allowed_outliers: usize,
}

impl Comparison {
    /// `max_abs / scale` (0 for an all-zero tensor compared exactly).
    pub fn max_rel(&self) -> f64 {
        if self.scale > 0.0 {
            self.max_abs / self.scale
        } else if self.max_abs == 0.0 {
            0.0
        } else {
            f64::INFINITY
        }
    }

    /// Whether it is within [`ATOL`] + [`RTOL`] · scale, but for at most its allowed outliers.
    pub fn passes(&self) -> bool {
        self.max_abs <= tolerance(self.scale) || self.outliers <= self.allowed_outliers
    }
}

fn tolerance(scale: f64) -> f64 {
    ATOL + RTOL * scale
}

fn compare(name: String, ours: &[f32], theirs: &[f32]) -> Comparison {
    if ours.len() != theirs.len() {
        return Comparison {
            name: format!("{name} (length {} against {})", ours.len(), theirs.len()),
            len: theirs.len(),
            max_abs: f64::INFINITY,
            scale: 0.0,
            outliers: theirs.len().max(1),
            allowed_outliers: 0,
        };
    }
    let scale = theirs.iter().fold(0.0f64, |s, &b| s.max((b as f64).abs()));
    let tol = tolerance(scale);
    let (mut max_abs, mut outliers) = (0.0f64, 0usize);
    for (&a, &b) in ours.iter().zip(theirs) {
        let d = (a as f64 - b as f64).abs();
        // A NaN on either side fails the comparison.
        let d = if d.is_nan() { f64::INFINITY } else { d };
        max_abs = max_abs.max(d);
        outliers += usize::from(d > tol);
    }
    Comparison {
        name,
        len: theirs.len(),
        max_abs,
        scale,
        outliers,
        allowed_outliers: 0,
    }
}

/// [`compare`] for a tensor of the world model's fit, which may have a few units at the
/// LeakyReLU kink ([`MODEL_KINK_FRACTION`]).
fn compare_model_fit(name: String, ours: &[f32], theirs: &[f32]) -> Comparison {
    let allowed = (MODEL_KINK_FRACTION * theirs.len() as f64).floor() as usize;
    Comparison {
        allowed_outliers: allowed,
        ..compare(name, ours, theirs)
    }
}

/// What [`check_file`] found.
#[derive(Debug, Clone, Default)]
pub struct Report {
    /// Where the file came from: the authors' config, seed and commit, the torch version.
    pub provenance: String,
    /// Every tensor compared, in order.
    pub rows: Vec<Comparison>,
    /// Problems that are not a tensor difference (a draw the recording could not serve, a
    /// buffer of another length).
    pub faults: Vec<String>,
}

impl Report {
    /// Whether every comparison passed and nothing else went wrong.
    pub fn passes(&self) -> bool {
        self.faults.is_empty() && self.rows.iter().all(Comparison::passes)
    }

    /// The largest relative error over all comparisons.
    pub fn worst_rel(&self) -> f64 {
        self.rows
            .iter()
            .map(Comparison::max_rel)
            .fold(0.0, f64::max)
    }

    /// A table: one line per tensor.
    pub fn table(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "{:<48} {:>8} {:>10} {:>10} {:>10} {:>9}  ok",
            "tensor", "values", "max |err|", "max |x|", "rel", "outliers"
        );
        for r in &self.rows {
            let outliers = if r.allowed_outliers > 0 {
                format!("{}/{}", r.outliers, r.allowed_outliers)
            } else {
                r.outliers.to_string()
            };
            let _ = writeln!(
                s,
                "{:<48} {:>8} {:>10.3e} {:>10.3e} {:>10.3e} {:>9}  {}",
                r.name,
                r.len,
                r.max_abs,
                r.scale,
                r.max_rel(),
                outliers,
                if r.passes() { "yes" } else { "NO" }
            );
        }
        for f in &self.faults {
            let _ = writeln!(s, "FAULT: {f}");
        }
        s
    }

    fn push(&mut self, c: Comparison) {
        self.rows.push(c);
    }
}

fn compare_agent(report: &mut Report, prefix: &str, ours: &AgentState, theirs: &AgentState) {
    let mut cmp =
        |n: &str, a: &[f32], b: &[f32]| report.push(compare(format!("{prefix} {n}"), a, b));
    cmp("actor", &ours.actor.params, &theirs.actor.params);
    cmp(
        "target actor",
        &ours.actor_target.params,
        &theirs.actor_target.params,
    );
    for c in 0..2 {
        cmp(
            &format!("critic {}", c + 1),
            &ours.critics[c].params,
            &theirs.critics[c].params,
        );
        cmp(
            &format!("target critic {}", c + 1),
            &ours.critic_targets[c].params,
            &theirs.critic_targets[c].params,
        );
        cmp(
            &format!("critic {} Adam m", c + 1),
            &ours.critic_opts[c].m,
            &theirs.critic_opts[c].m,
        );
        cmp(
            &format!("critic {} Adam v", c + 1),
            &ours.critic_opts[c].v,
            &theirs.critic_opts[c].v,
        );
    }
    cmp("actor Adam m", &ours.actor_opt.m, &theirs.actor_opt.m);
    cmp("actor Adam v", &ours.actor_opt.v, &theirs.actor_opt.v);
    cmp("log alpha", &[ours.log_alpha], &[theirs.log_alpha]);
    cmp("log alpha Adam m", &ours.alpha_opt.m, &theirs.alpha_opt.m);
    cmp("log alpha Adam v", &ours.alpha_opt.v, &theirs.alpha_opt.v);
}

// ---------------------------------------------------------------------------------------------
// The check.

/// Loads a vector file and replays it (see the module docs).
pub fn check_file(path: &Path) -> Result<Report, ConformanceError> {
    let text = std::fs::read_to_string(path).map_err(|source| ConformanceError::Read {
        path: path.display().to_string(),
        source,
    })?;
    let file: VectorFile = serde_json::from_str(&text).map_err(|e| {
        format_err(format!(
            "{}: not a conformance vector file: {e}",
            path.display()
        ))
    })?;
    check(&file)
}

/// The trainer's configuration for a vector file: the trainer's defaults, with the widths the
/// file was recorded with. Every hyperparameter the file states must equal the trainer's own
/// default; a difference is a mismatch, not something to adopt.
fn config_for(file: &VectorFile) -> Result<TrainConfig, ConformanceError> {
    let h = &file.hyper;
    let scenario =
        ScenarioName::parse(&file.scenario).map_err(|e| format_err(format!("scenario: {e}")))?;
    let width = |w: &[usize], layers: usize, what: &str| -> Result<usize, ConformanceError> {
        match w {
            [first, ..] if w.len() == layers && w.iter().all(|x| x == first) => Ok(*first),
            _ => Err(ConformanceError::Mismatch(format!(
                "{what} hidden widths {w:?}: the trainer has {layers} layers of one width"
            ))),
        }
    };
    let defaults = TrainConfig::default();
    let cfg = TrainConfig {
        scenario,
        seed: file.seed,
        grad_steps: h.grad_steps,
        actor_hidden: width(&h.actor_hidden, 2, "actor")?,
        critic_hidden: width(&h.critic_hidden, 2, "critic")?,
        model_hidden: width(&h.model_hidden, 4, "model")?,
        model_ensemble: h.members,
        threads: 1,
        ..defaults.clone()
    };
    // The trainer holds its hyperparameters in f32; the authors' Python floats must round to
    // exactly those values.
    let same = |name: &str, theirs: f64, ours: f64| -> Result<(), ConformanceError> {
        if theirs as f32 == ours as f32 {
            Ok(())
        } else {
            Err(ConformanceError::Mismatch(format!(
                "{name} is {theirs} in the authors' config but {ours} in the trainer's defaults"
            )))
        }
    };
    same("gamma", h.gamma, cfg.gamma as f64)?;
    same("tau", h.tau, cfg.tau as f64)?;
    same("lr_actor", h.lr_actor, cfg.lr_actor as f64)?;
    same("lr_critic", h.lr_critic, cfg.lr_critic as f64)?;
    // The authors' log α optimiser uses lr_actor.
    same(
        "lr_alpha (= their lr_actor)",
        h.lr_actor,
        cfg.lr_alpha as f64,
    )?;
    same("lr_model", h.lr_model, cfg.model_lr as f64)?;
    same("model L2", h.l2_model, cfg.model_weight_decay as f64)?;
    same(
        "target_entropy",
        h.target_entropy,
        cfg.target_entropy as f64,
    )?;
    same("batch_size", h.batch_size as f64, cfg.batch_size as f64)?;
    same("real rows", h.real_rows as f64, cfg.real_rows as f64)?;
    let dims = &file.dims;
    if dims.agents != N_AGENTS || dims.act != ACT_DIM {
        return Err(ConformanceError::Mismatch(format!(
            "{} agents with {}-dimensional actions; the trainer has {N_AGENTS} with {ACT_DIM}",
            dims.agents, dims.act
        )));
    }
    Ok(cfg)
}

/// Replays a parsed vector file.
fn check(file: &VectorFile) -> Result<Report, ConformanceError> {
    if file.format != FORMAT {
        return Err(format_err(format!(
            "format {:?}, expected {FORMAT:?}",
            file.format
        )));
    }
    let cfg = config_for(file)?;
    let obs_dim = file.dims.obs;
    let env_obs = Trainer::new(cfg.clone())
        .map_err(|e| ConformanceError::Mismatch(e.to_string()))?
        .obs_dim();
    if obs_dim != env_obs {
        return Err(ConformanceError::Mismatch(format!(
            "observations of {obs_dim} values in the file, {env_obs} in {}",
            file.scenario
        )));
    }
    let dims = RowDims {
        obs: obs_dim * N_AGENTS,
        act: ACT_DIM * N_AGENTS,
    };
    let shapes = Shapes {
        actor: Net::actor_shapes(obs_dim, cfg.actor_hidden),
        critic: Net::critic_shapes(dims.obs + dims.act, cfg.critic_hidden),
    };
    let initial_agents = agents_from_docs(&file.initial.agents, &shapes)?;
    let buffer = buffer_from_doc(&file.initial.buffer, dims)?;
    let text = |key: &str| {
        file.source
            .get(key)
            .and_then(|v| v.as_str())
            .unwrap_or("unknown")
    };
    let mut report = Report {
        provenance: format!(
            "{} on {}, seed {}, recorded from the authors' commit {} with torch {}",
            file.config,
            file.scenario,
            file.seed,
            text("authors_commit"),
            text("torch")
        ),
        ..Report::default()
    };

    if !file.calls.is_empty() {
        check_calls(
            file,
            &cfg,
            (dims, &shapes),
            initial_agents.clone(),
            buffer.clone(),
            &mut report,
        )?;
    }
    if let Some(model) = &file.model {
        check_model(
            model,
            &cfg,
            obs_dim,
            dims,
            initial_agents,
            &buffer,
            &mut report,
        )?;
    }
    if file.calls.is_empty() && file.model.is_none() {
        return Err(format_err(
            "the file records neither learner calls nor a world model",
        ));
    }
    Ok(report)
}

#[allow(clippy::too_many_arguments)]
fn check_calls(
    file: &VectorFile,
    cfg: &TrainConfig,
    (dims, shapes): (RowDims, &Shapes),
    initial: Vec<AgentState>,
    buffer: ReplayBuffer,
    report: &mut Report,
) -> Result<(), ConformanceError> {
    let k = file.initial.k;
    let episode_len = firmware_sim::world::EPISODE_LEN as u64;
    if !k.is_multiple_of(episode_len) || file.calls.first().is_none_or(|c| c.stored_transition) {
        return Err(ConformanceError::Mismatch(
            "the recorded calls must start at the first step of an episode".into(),
        ));
    }
    let state = TrainState {
        config: cfg.clone(),
        episode: k / episode_len,
        k,
        grad_steps: 0,
        agents: initial,
        buffer,
        exploration: stream_rng(cfg.seed, Stream::Exploration),
        replay: stream_rng(cfg.seed, Stream::Replay),
        learner: stream_rng(cfg.seed, Stream::Learner),
        model_rng: stream_rng(cfg.seed, Stream::Model),
        model_state: Vec::new(),
        wall_time_s: 0.0,
    };
    let mut trainer = Trainer::from_state(cfg.clone(), state)
        .map_err(|e| ConformanceError::Mismatch(e.to_string()))?;
    for (c, call) in file.calls.iter().enumerate() {
        if call.k != k + c as u64 {
            return Err(format_err(format!(
                "call {c} has counter {}, expected {}",
                call.k,
                k + c as u64
            )));
        }
        let obs = call
            .input
            .obs
            .decode_shaped(&format!("call {c} obs"), &[dims.obs])?;
        let act = call
            .input
            .act
            .decode_shaped(&format!("call {c} act"), &[dims.act])?;
        let mut rows = RecordedDraws::default();
        let mut noise = RecordedDraws::default();
        // In the order the trainer draws them (masac::Masac::gradient_step): per step, every
        // critic batch with its target-actor noise, then every actor batch with its noise,
        // then the α noise.
        for (g, step) in call.steps.iter().enumerate() {
            let what = |n: &str| format!("call {c} step {g} {n}");
            let n = N_AGENTS;
            if step.critic_rows.len() != n
                || step.actor_rows.len() != n
                || step.target_noise.len() != n
                || step.actor_noise.len() != n
                || step.alpha_noise.len() != n
            {
                return Err(format_err(what(
                    "needs one batch and one noise block per agent",
                )));
            }
            let batch = cfg.batch_size;
            for i in 0..n {
                if step.critic_rows[i].len() != batch {
                    return Err(format_err(what(&format!(
                        "critic batch {i} is not {batch} rows"
                    ))));
                }
                rows.indices.extend(&step.critic_rows[i]);
                noise.blocks.push_back(
                    step.target_noise[i]
                        .decode_shaped(&what("target noise"), &[n * batch, ACT_DIM])?,
                );
            }
            for i in 0..n {
                if step.actor_rows[i].len() != batch {
                    return Err(format_err(what(&format!(
                        "actor batch {i} is not {batch} rows"
                    ))));
                }
                rows.indices.extend(&step.actor_rows[i]);
                noise.blocks.push_back(
                    step.actor_noise[i].decode_shaped(&what("actor noise"), &[batch, ACT_DIM])?,
                );
            }
            for i in 0..n {
                noise.blocks.push_back(
                    step.alpha_noise[i].decode_shaped(&what("alpha noise"), &[batch, ACT_DIM])?,
                );
            }
        }
        trainer
            .learner_call_recorded(
                &obs,
                &act,
                call.input.reward,
                call.stored_transition,
                &mut rows,
                &mut noise,
            )
            .map_err(|e| ConformanceError::Trainer(e.to_string()))?;
        for d in [&rows, &noise] {
            if let Some(f) = &d.fault {
                report.faults.push(format!("call {c}: {f}"));
            } else if !d.exhausted() {
                report
                    .faults
                    .push(format!("call {c}: the trainer left recorded draws unused"));
            }
        }
        let ours_rows = trainer.buffer.len();
        if ours_rows != call.after.buffer_rows {
            report.faults.push(format!(
                "call {c}: B_env holds {ours_rows} rows, the authors' {}",
                call.after.buffer_rows
            ));
        }
        // Losses, summed over the call's gradient steps (the trainer's statistics are sums).
        let stats = trainer.masac.take_stats();
        for (i, st) in stats.iter().enumerate() {
            let sum = |f: &dyn Fn(&StepDoc) -> f64| call.steps.iter().map(f).sum::<f64>() as f32;
            let mut cmp = |n: &str, ours: f64, theirs: f32| {
                report.push(compare(
                    format!("call {c} agent {i} {n}"),
                    &[ours as f32],
                    &[theirs],
                ))
            };
            cmp(
                "critic 1 loss",
                st.qf1_loss,
                sum(&|s| s.losses.critic[i][0]),
            );
            cmp(
                "critic 2 loss",
                st.qf2_loss,
                sum(&|s| s.losses.critic[i][1]),
            );
            cmp("actor loss", st.actor_loss, sum(&|s| s.losses.actor[i]));
            cmp("alpha loss", st.alpha_loss, sum(&|s| s.losses.alpha[i]));
        }
        let theirs = agents_from_docs(&call.after.agents, shapes)?;
        for (i, (ours, theirs)) in trainer.masac.agents.iter().zip(&theirs).enumerate() {
            compare_agent(report, &format!("call {c} agent {i}"), ours, theirs);
            if ours.actor_opt.step != theirs.actor_opt.step
                || ours.critic_opts[0].step != theirs.critic_opts[0].step
                || ours.alpha_opt.step != theirs.alpha_opt.step
            {
                report
                    .faults
                    .push(format!("call {c} agent {i}: Adam step counts differ"));
            }
        }
    }
    Ok(())
}

/// The world model's tensors in the trainer's layout, from one PyTorch state dict per member
/// (or from the per-parameter Adam state in `parameters()` order, `per_param`): every hidden
/// layer `[E, in, out]` and `[E, 1, out]`, then the four heads as one layer whose columns are
/// `[Δ-mean | reward mean | obs log-var | reward log-var]` (see `crate::mambpo::model`).
fn model_tensors(
    members: &[Vec<&Enc>],
    input: usize,
    hidden: usize,
    layers: usize,
    obs: usize,
    what: &str,
) -> Result<Vec<Vec<f32>>, ConformanceError> {
    let e = members.len();
    let heads_out = 2 * (obs + 1);
    let mut out: Vec<Vec<f32>> = Vec::with_capacity(2 * (layers + 1));
    let mut fan_in = input;
    for l in 0..layers {
        let mut w = Vec::with_capacity(e * fan_in * hidden);
        let mut b = Vec::with_capacity(e * hidden);
        for (m, t) in members.iter().enumerate() {
            let tw = t[2 * l].decode_shaped(
                &format!("{what} member {m} layer {l} weight"),
                &[hidden, fan_in],
            )?;
            let tb = t[2 * l + 1]
                .decode_shaped(&format!("{what} member {m} layer {l} bias"), &[hidden])?;
            for i in 0..fan_in {
                w.extend((0..hidden).map(|o| tw[o * fan_in + i]));
            }
            b.extend(tb);
        }
        out.push(w);
        out.push(b);
        fan_in = hidden;
    }
    // Heads in parameters() order: mu_output, mu_reward, var_output, var_reward.
    let mut w = vec![0.0f32; e * hidden * heads_out];
    let mut b = vec![0.0f32; e * heads_out];
    for (m, t) in members.iter().enumerate() {
        let mut col = 0;
        for (h, width) in [obs, 1, obs, 1].into_iter().enumerate() {
            let tw = t[2 * layers + 2 * h].decode_shaped(
                &format!("{what} member {m} head {h} weight"),
                &[width, hidden],
            )?;
            let tb = t[2 * layers + 2 * h + 1]
                .decode_shaped(&format!("{what} member {m} head {h} bias"), &[width])?;
            for i in 0..hidden {
                for o in 0..width {
                    w[(m * hidden + i) * heads_out + col + o] = tw[o * hidden + i];
                }
            }
            b[m * heads_out + col..m * heads_out + col + width].copy_from_slice(&tb);
            col += width;
        }
    }
    out.push(w);
    out.push(b);
    Ok(out)
}

/// The names of one member's tensors in `parameters()` order.
fn member_names(layers: usize) -> Vec<String> {
    let mut names: Vec<String> = (0..layers)
        .flat_map(|l| {
            [
                format!("net.{}.weight", 2 * l),
                format!("net.{}.bias", 2 * l),
            ]
        })
        .collect();
    for h in ["mu_output", "mu_reward", "var_output", "var_reward"] {
        names.push(format!("{h}.weight"));
        names.push(format!("{h}.bias"));
    }
    names
}

fn members_from_docs<'a>(
    docs: &'a [NetDoc],
    layers: usize,
    what: &str,
) -> Result<Vec<Vec<&'a Enc>>, ConformanceError> {
    let names = member_names(layers);
    docs.iter()
        .enumerate()
        .map(|(m, d)| {
            if d.len() != names.len() {
                return Err(format_err(format!(
                    "{what} member {m}: {} tensors, {} expected",
                    d.len(),
                    names.len()
                )));
            }
            names
                .iter()
                .map(|n| {
                    d.get(n)
                        .ok_or_else(|| format_err(format!("{what} member {m}: no tensor {n}")))
                })
                .collect()
        })
        .collect()
}

fn check_model(
    doc: &ModelDoc,
    cfg: &TrainConfig,
    obs_dim: usize,
    dims: RowDims,
    agents: Vec<AgentState>,
    real: &ReplayBuffer,
    report: &mut Report,
) -> Result<(), ConformanceError> {
    let layers = 4;
    let members = cfg.model_ensemble;
    if doc.initial.len() != members || doc.fit.after.len() != members {
        return Err(format_err(format!("the model needs {members} members")));
    }
    let (input, hidden) = (dims.obs + dims.act, cfg.model_hidden);
    let tensors = |docs: &[NetDoc], what: &str| -> Result<Vec<Vec<f32>>, ConformanceError> {
        model_tensors(
            &members_from_docs(docs, layers, what)?,
            input,
            hidden,
            layers,
            dims.obs,
            what,
        )
    };
    let per_member = 2 * (layers + 4);
    if doc.fit.adam.len() != members * per_member {
        return Err(format_err(format!(
            "model Adam: {} tensors, {} expected",
            doc.fit.adam.len(),
            members * per_member
        )));
    }
    let adam = |pick: fn(&AdamDoc) -> Option<&Enc>,
                what: &str|
     -> Result<Vec<Vec<f32>>, ConformanceError> {
        let groups: Vec<Vec<&Enc>> = doc
            .fit
            .adam
            .chunks(per_member)
            .map(|c| {
                c.iter()
                    .map(|d| pick(d).ok_or_else(|| format_err(format!("{what} missing"))))
                    .collect()
            })
            .collect::<Result<_, _>>()?;
        model_tensors(&groups, input, hidden, layers, dims.obs, what)
    };

    // The fit: one production `train_model` call per recorded step, each drawing its batch
    // from the recording.
    let fit_cfg = TrainConfig {
        model_train_steps: 1,
        model_rollouts_per_grad_step: doc.rollout.start_rows.len(),
        ..cfg.clone()
    };
    // The recorded rollout batch holds every one of its rows, as the authors generate them:
    // the reference path of shortcut 2 generates them all too.
    let settings = MambpoSettings {
        drawn_rows_only: false,
        ..MambpoSettings::from_config(&fit_cfg)
    };
    let mut init = stream_rng(cfg.seed, Stream::Init);
    let mut mambpo = Mambpo::new(settings, obs_dim, &mut init)
        .map_err(|e| ConformanceError::Trainer(e.to_string()))?;
    let set = |m: &mut Mambpo, values: Vec<Vec<f32>>| {
        m.model_mut()
            .set_parameters(values)
            .map_err(|e| ConformanceError::Mismatch(format!("model parameters: {e}")))
    };
    set(&mut mambpo, tensors(&doc.initial, "model")?)?;
    for (s, step) in doc.fit.steps.iter().enumerate() {
        if step.rows.len() != cfg.model_batch_size {
            return Err(format_err(format!(
                "model fit step {s}: {} rows, expected {}",
                step.rows.len(),
                cfg.model_batch_size
            )));
        }
        let mut rows = RecordedDraws {
            indices: step.rows.iter().copied().collect(),
            ..Default::default()
        };
        let loss = mambpo
            .train_model(real, &mut rows)
            .map_err(|e| ConformanceError::Trainer(e.to_string()))?;
        if let Some(f) = rows.fault {
            report.faults.push(format!("model fit step {s}: {f}"));
        }
        report.push(compare(
            format!("model fit step {s} loss"),
            &[loss as f32],
            &[step.loss as f32],
        ));
    }
    let state = mambpo
        .model()
        .state()
        .map_err(|e| ConformanceError::Trainer(e.to_string()))?;
    let theirs = tensors(&doc.fit.after, "model after fit")?;
    let m = adam(|d| Some(&d.exp_avg), "model exp_avg")?;
    let v = adam(|d| Some(&d.exp_avg_sq), "model exp_avg_sq")?;
    let vmax = adam(|d| d.max_exp_avg_sq.as_ref(), "model max_exp_avg_sq")?;
    let names = tensor_names(layers);
    for (t, name) in names.iter().enumerate() {
        let ours = [
            &state.parameters[t],
            &state.first_moment[t],
            &state.second_moment[t],
            &state.max_second_moment[t],
        ];
        let theirs = [&theirs[t], &m[t], &v[t], &vmax[t]];
        for ((what, a), b) in ["", " Adam m", " Adam v", " Adam v max"]
            .iter()
            .zip(ours)
            .zip(theirs)
        {
            report.push(compare_model_fit(format!("model fit {name}{what}"), a, b));
        }
    }

    // The rollout, from the authors' fitted model (so that it is checked on its own), through
    // the production `generate_rollouts` with every row generated.
    set(&mut mambpo, theirs)?;
    let r = &doc.rollout;
    let n = r.start_rows.len();
    if r.member.len() != n || r.action_noise.len() != N_AGENTS {
        return Err(format_err(
            "rollout: one member per row and one action-noise block per agent",
        ));
    }
    let act_noise: Vec<Vec<f32>> = r
        .action_noise
        .iter()
        .map(|z| z.decode_shaped("rollout action noise", &[n, ACT_DIM]))
        .collect::<Result<_, _>>()?;
    let obs_noise = r
        .obs_noise
        .decode_shaped("rollout obs noise", &[n, dims.obs])?;
    let rew_noise = r.reward_noise.decode_shaped("rollout reward noise", &[n])?;
    let noise_len = dims.act + dims.obs + 1;
    let mut noise = Vec::with_capacity(n * noise_len);
    for row in 0..n {
        for z in &act_noise {
            noise.extend_from_slice(&z[row * ACT_DIM..(row + 1) * ACT_DIM]);
        }
        noise.extend_from_slice(&obs_noise[row * dims.obs..(row + 1) * dims.obs]);
        noise.push(rew_noise[row]);
    }
    if let Some(&bad) = r.start_rows.iter().find(|&&s| s >= real.len()) {
        return Err(format_err(format!(
            "rollout start row {bad} is outside B_env"
        )));
    }
    if let Some(&bad) = r.member.iter().find(|&&m| m >= members) {
        return Err(format_err(format!("rollout member {bad} does not exist")));
    }
    let draws = RecordedRollout {
        start: r.start_rows.clone(),
        member: r.member.clone(),
        noise,
        noise_len,
    };
    let masac = crate::masac::Masac::from_agents(cfg, obs_dim, agents, 0);
    mambpo
        .generate_rollouts(
            &masac,
            real,
            &draws,
            &stream_rng(cfg.seed, Stream::Replay),
            1,
        )
        .map_err(|e| ConformanceError::Trainer(e.to_string()))?;
    let buf = mambpo.model_buffer();
    let mut ours = [Vec::new(), Vec::new(), Vec::new(), Vec::new()];
    let mut batch = crate::buffer::Batch::new(dims, 1);
    for row in 0..n {
        match buf.stored(row) {
            Some(s) => {
                buf.storage().copy_row(s, &mut batch, 0);
                ours[0].extend_from_slice(&batch.obs);
                ours[1].extend_from_slice(&batch.act);
                ours[2].push(batch.rew[0]);
                ours[3].extend_from_slice(&batch.next_obs);
            }
            None => {
                report
                    .faults
                    .push(format!("rollout row {row} was not generated"));
                return Ok(());
            }
        }
    }
    let theirs = [
        r.rows.obs.decode_shaped("rollout obs", &[n, dims.obs])?,
        r.rows.act.decode_shaped("rollout act", &[n, dims.act])?,
        r.rows.rew.decode_shaped("rollout rew", &[n])?,
        r.rows
            .next_obs
            .decode_shaped("rollout next_obs", &[n, dims.obs])?,
    ];
    for ((name, a), b) in ["rollout o", "rollout a", "rollout r", "rollout o'"]
        .iter()
        .zip(&ours)
        .zip(&theirs)
    {
        report.push(compare(name.to_string(), a, b));
    }
    Ok(())
}

fn tensor_names(layers: usize) -> Vec<String> {
    let mut v: Vec<String> = (0..layers)
        .flat_map(|l| [format!("layer {l} W"), format!("layer {l} b")])
        .collect();
    v.push("heads W".into());
    v.push("heads b".into());
    v
}

//! Speed of one deterministic action of the simple_spread actor (18-128-128-2).
//!
//! Usage: `cargo run --release -p policy-core --example bench_actor [-- --runs R --actions N]`
//! Extra mode for instruction counts under callgrind: `-- --only <owned|view|baseline> --actions N`
//! runs just that implementation (see `policy-core/benches/run_bench.sh`).
//!
//! Every figure is the median of several runs, and each run times, back to back, the owned
//! [`SpreadActor`], the zero-copy [`SpreadActorView`] over blob bytes, and a straightforward
//! baseline: row-by-row dot products over the PyTorch `[out][in]` weights with one accumulator.
//! The single-core multiply-accumulate peak is measured in the same process with an FMA-shaped
//! loop of independent accumulators.

use policy_core::blob::{self, Algorithm, BlobMeta, LayerSizes, Scenario};
use policy_core::{Policy, SpreadActor};
use rand_core::{RngCore, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use std::hint::black_box;
use std::time::Instant;

const OBS: usize = 18;
const H: usize = 128;
const ACT: usize = 2;
/// Multiply-accumulates in one deterministic action (the log-std head is not evaluated).
const MACS_PER_ACTION: usize = OBS * H + H * H + ACT * H;

/// The straightforward implementation the optimised one is compared against.
struct Baseline {
    w1: Vec<f32>,
    b1: Vec<f32>,
    w2: Vec<f32>,
    b2: Vec<f32>,
    wm: Vec<f32>,
    bm: Vec<f32>,
}

impl Baseline {
    fn from_flat(flat: &[f32]) -> Self {
        let mut at = 0;
        let mut take = |n: usize| {
            let v = flat[at..at + n].to_vec();
            at += n;
            v
        };
        Self {
            w1: take(H * OBS),
            b1: take(H),
            w2: take(H * H),
            b2: take(H),
            wm: take(ACT * H),
            bm: take(ACT),
        }
    }

    fn dense(w: &[f32], b: &[f32], x: &[f32], out: &mut [f32], relu: bool) {
        let n_in = x.len();
        for j in 0..out.len() {
            let mut s = b[j];
            for i in 0..n_in {
                s += w[j * n_in + i] * x[i];
            }
            out[j] = if relu { s.max(0.0) } else { s };
        }
    }

    /// (fraction of layer-1 outputs the ReLU zeroes, mean MACs with nonzero inputs only): the
    /// owned actor skips zero inputs, so this is the work it actually does.
    fn sparsity(&self, obs: &[[f32; OBS]]) -> (f64, f64) {
        let (mut zeros, mut effective) = (0, 0);
        for o in obs {
            let mut h1 = [0.0; H];
            Self::dense(&self.w1, &self.b1, o, &mut h1, true);
            let mut h2 = [0.0; H];
            Self::dense(&self.w2, &self.b2, &h1, &mut h2, true);
            let nz = |v: &[f32]| v.iter().filter(|&&x| x != 0.0).count();
            zeros += H - nz(&h1);
            effective += nz(o) * H + nz(&h1) * H + ACT * H;
        }
        (
            zeros as f64 / (obs.len() * H) as f64,
            effective as f64 / obs.len() as f64,
        )
    }

    fn act(&self, obs: &[f32; OBS]) -> [f32; ACT] {
        let mut h1 = [0.0; H];
        let mut h2 = [0.0; H];
        let mut mean = [0.0; ACT];
        Self::dense(&self.w1, &self.b1, obs, &mut h1, true);
        Self::dense(&self.w2, &self.b2, &h1, &mut h2, true);
        Self::dense(&self.wm, &self.bm, &h2, &mut mean, false);
        mean.map(f32::tanh)
    }
}

#[inline(never)]
fn run_owned(actor: &SpreadActor, obs: &[[f32; OBS]], n: usize) -> f32 {
    let mut sink = 0.0;
    for k in 0..n {
        sink += actor.act(black_box(&obs[k % obs.len()]))[0];
    }
    sink
}

#[inline(never)]
fn run_view(actor: &policy_core::SpreadActorView<'_>, obs: &[[f32; OBS]], n: usize) -> f32 {
    let mut sink = 0.0;
    for k in 0..n {
        sink += actor.act(black_box(&obs[k % obs.len()]))[0];
    }
    sink
}

#[inline(never)]
fn run_baseline(actor: &Baseline, obs: &[[f32; OBS]], n: usize) -> f32 {
    let mut sink = 0.0;
    for k in 0..n {
        sink += actor.act(black_box(&obs[k % obs.len()]))[0];
    }
    sink
}

/// 64 independent accumulators (8 AVX vectors, 16 SSE vectors): enough chains to hide FMA
/// latency on two ports. One flat array, so LLVM's loop vectoriser (not SLP) handles it.
#[inline(never)]
fn mac_peak_loop(iters: usize) -> f32 {
    let x = black_box(0.999_9f32);
    let y = black_box(1e-4f32);
    let mut acc = [1.0f32; 64];
    for _ in 0..iters {
        for v in acc.iter_mut() {
            // A fused multiply-add where the target has one (target-cpu=native), else mul+add.
            *v = if cfg!(target_feature = "fma") {
                v.mul_add(x, y)
            } else {
                *v * x + y
            };
        }
    }
    acc.iter().sum()
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn arg(args: &[String], name: &str) -> Option<String> {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1).cloned())
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let runs: usize = arg(&args, "--runs").map_or(11, |s| s.parse().expect("--runs N"));
    let actions: usize =
        arg(&args, "--actions").map_or(20_000, |s| s.parse().expect("--actions N"));

    // PyTorch-default-init weights (SPEC §5) from a fixed seed, so ReLU sparsity is realistic.
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
    let mut uniform = |bound: f32| {
        let u = (rng.next_u32() >> 8) as f32 / (1u32 << 24) as f32;
        (2.0 * u - 1.0) * bound
    };
    let mut flat = Vec::with_capacity(SpreadActor::PARAM_COUNT);
    for (fan_in, n_out) in [(OBS, H), (H, H), (H, ACT), (H, ACT)] {
        let bound = 1.0 / (fan_in as f32).sqrt();
        flat.extend((0..n_out * fan_in + n_out).map(|_| uniform(bound)));
    }
    let obs: Vec<[f32; OBS]> = (0..64)
        .map(|_| core::array::from_fn(|i| if i < 14 { uniform(1.5) } else { 0.0 }))
        .collect();

    let mut owned = SpreadActor::boxed_zeroed();
    owned.load_flat(&flat).expect("sizes");
    let meta = BlobMeta {
        scenario: Scenario::SimpleSpread,
        agent_index: 0,
        algorithm: Algorithm::Masac,
        sizes: LayerSizes {
            obs: 18,
            h1: 128,
            h2: 128,
            act: 2,
        },
        log_std_min: -20.0,
        log_std_max: 2.0,
        action_scale: 5.0,
        seed: 1,
        episodes_trained: 0,
        run_id: [0; 16],
        n_robots: 3,
        fingerprint: policy_core::blob::SIMPLE_SPREAD_FINGERPRINT,
    };
    let bytes = blob::encode(&meta, &flat, &[]).expect("encode");
    let (view, _) = blob::view::<18, 128, 128, 2>(&bytes).expect("view");
    let baseline = Baseline::from_flat(&flat);

    // The three must agree before their speed means anything.
    for o in &obs {
        let (a, b, c) = (owned.act(o), view.act(o), baseline.act(o));
        for d in 0..ACT {
            assert!((a[d] - c[d]).abs() < 1e-5 && (b[d] - c[d]).abs() < 1e-5);
        }
    }

    if let Some(which) = arg(&args, "--only") {
        let s = match which.as_str() {
            "owned" => run_owned(&owned, &obs, actions),
            "view" => run_view(&view, &obs, actions),
            "baseline" => run_baseline(&baseline, &obs, actions),
            other => panic!("--only owned|view|baseline, not {other}"),
        };
        println!("{which}: {actions} actions (sink {s})");
        return;
    }

    let (mut t_owned, mut t_view, mut t_base, mut peak) = (vec![], vec![], vec![], vec![]);
    let peak_iters = 2_000_000;
    for _ in 0..runs {
        let time = |f: &mut dyn FnMut() -> f32| {
            let t = Instant::now();
            black_box(f());
            t.elapsed().as_secs_f64()
        };
        t_owned.push(time(&mut || run_owned(&owned, &obs, actions)) / actions as f64 * 1e9);
        t_view.push(time(&mut || run_view(&view, &obs, actions)) / actions as f64 * 1e9);
        t_base.push(time(&mut || run_baseline(&baseline, &obs, actions)) / actions as f64 * 1e9);
        let secs = time(&mut || mac_peak_loop(peak_iters));
        peak.push((peak_iters * 64) as f64 / secs / 1e9);
    }
    let (owned_ns, view_ns, base_ns, peak_gmac) = (
        median(&mut t_owned),
        median(&mut t_view),
        median(&mut t_base),
        median(&mut peak),
    );
    let gmac = |ns: f64| MACS_PER_ACTION as f64 / ns;
    println!("bench_actor: simple_spread actor 18-128-128-2, deterministic act()");
    println!(
        "runs {runs}, {actions} actions per run, medians; {MACS_PER_ACTION} MAC per action; \
         build target-feature fma: {}",
        cfg!(target_feature = "fma")
    );
    let (zero_fraction, effective_macs) = baseline.sparsity(&obs);
    println!(
        "layer-1 ReLU zeros on the bench observations: {:.1}%; the owned Actor skips zero inputs, \
         so it does {effective_macs:.0} MAC per action (GMAC/s below count the nominal \
         {MACS_PER_ACTION})",
        100.0 * zero_fraction
    );
    println!("measured single-core MAC peak (this build, same run): {peak_gmac:.2} GMAC/s");
    println!("stated single-core peak: 22.3 GMAC/s (44.6 GFLOP/s FMA)");
    for (name, ns) in [
        ("owned Actor (axpy)", owned_ns),
        ("ActorView (zero-copy)", view_ns),
        ("baseline row-by-row", base_ns),
    ] {
        println!(
            "{name:24} {ns:8.1} ns/action  {:6.2} GMAC/s  {:5.1}% of measured peak  {:5.1}% of 22.3  speed-up vs baseline {:.2}x",
            gmac(ns),
            100.0 * gmac(ns) / peak_gmac,
            100.0 * gmac(ns) / 22.3,
            base_ns / ns
        );
    }
    println!(
        "owned Actor, effective work: {:.2} GMAC/s = {:.1}% of measured peak, {:.1}% of 22.3",
        effective_macs / owned_ns,
        100.0 * effective_macs / owned_ns / peak_gmac,
        100.0 * effective_macs / owned_ns / 22.3
    );
}

//! What one robot's firmware costs: memory and time per action.
//!
//! * memory: the blob size (what flash must hold), the RAM of one runtime instance (the
//!   [`Robot`] struct plus its copy of the blob, whose weights its runtime-sized actor reads),
//!   and the alternative of `policy-core`'s zero-copy view whose weights stay in flash;
//! * time: nanoseconds per deterministic action on this host for the owned actor and for the
//!   zero-copy view, each as a ratio against one full environment step measured in the same run
//!   (release build, several timed runs, medians);
//! * from the bare-metal image (optional, its semihosting log): the stack one control step uses
//!   on a Cortex-M4 and its instruction count under QEMU `-icount`.
//!
//! The action loops are separate non-inlined functions so a profiler can isolate them, e.g.
//! `valgrind --tool=callgrind --toggle-collect='*footprint*owned_action_loop*' …`.

use std::hint::black_box;
use std::time::Instant;

use policy_core::blob;
use policy_core::{Policy, RuntimeActor, SumOrder};

use crate::bench::median;
use crate::firmware::{OnboardActor, Robot};
use crate::world::swarm::SwarmWorld;
use crate::world::{episode_rng, Scenario};

/// Memory of one robot.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MemoryFootprint {
    /// The scenario.
    pub scenario: Scenario,
    /// Bytes of the robot's blob (header, weights, golden pairs, CRC): the flash it needs.
    pub blob_bytes: usize,
    /// Actor parameters.
    pub weight_params: usize,
    /// Bytes of those parameters as f32.
    pub weight_bytes: usize,
    /// `size_of::<Robot>()`: index, scenario, metadata, self-test result, RNG, weight pointer.
    pub robot_struct_bytes: usize,
    /// What the robot's actor keeps on the heap: its copy of the blob, whose weights the
    /// runtime-sized actor reads in place.
    pub owned_actor_bytes: usize,
    /// RAM of one runtime instance with owned weights: struct + actor.
    pub instance_ram_bytes: usize,
    /// `size_of` of the zero-copy view, the RAM needed when the weights stay in flash.
    pub view_struct_bytes: usize,
}

/// Host timing of one deterministic action.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ActionTiming {
    /// Actions per timed run.
    pub actions_per_run: usize,
    /// Timed runs (medians are reported).
    pub runs: usize,
    /// Owned actor (what `firmware-sim run` uses): median ns per action.
    pub owned_ns_per_action: f64,
    /// Zero-copy view over the blob bytes: median ns per action.
    pub view_ns_per_action: f64,
    /// Baseline: one full step of the robot's world (`SwarmWorld`: N observations, physics,
    /// reward, info), median ns.
    pub env_step_ns: f64,
    /// `owned_ns_per_action / env_step_ns`.
    pub owned_per_env_step: f64,
    /// `view_ns_per_action / owned_ns_per_action`.
    pub view_per_owned: f64,
}

/// Figures the bare-metal image printed (see `firmware-sim/mcu`).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct McuFigures {
    /// Stack bytes of one control step (painted-stack high-water mark).
    pub control_step_stack_bytes: Option<u64>,
    /// SysTick ticks of one control step.
    pub control_step_ticks: Option<u64>,
    /// SysTick ticks of 100,000 `nop`s (calibration).
    pub nop100k_ticks: Option<u64>,
    /// Instructions per control step = ticks · 100,000 / nop-ticks; meaningful under QEMU
    /// `-icount`, where every instruction takes the same virtual time.
    pub instructions_per_action: Option<f64>,
}

impl McuFigures {
    /// Reads the `key=value` figures from the image's semihosting output.
    pub fn parse(log: &str) -> McuFigures {
        let find = |key: &str| -> Option<u64> {
            log.split_whitespace()
                .find_map(|tok| tok.strip_prefix(key)?.strip_prefix('=')?.parse().ok())
        };
        let ticks = find("control_step_ticks");
        let nops = find("nop100k_ticks");
        McuFigures {
            control_step_stack_bytes: find("control_step_bytes"),
            control_step_ticks: ticks,
            nop100k_ticks: nops,
            instructions_per_action: match (ticks, nops) {
                (Some(t), Some(n)) if n > 0 => Some(t as f64 * 100_000.0 / n as f64),
                _ => None,
            },
        }
    }
}

/// The whole report.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FootprintReport {
    /// Memory.
    pub memory: MemoryFootprint,
    /// Host timing.
    pub timing: ActionTiming,
    /// From the bare-metal image's log, if one was given.
    pub mcu: Option<McuFigures>,
}

/// Memory figures of `robot`, whose blob is `blob_bytes` long.
pub fn memory(robot: &Robot, blob_bytes: usize) -> MemoryFootprint {
    let params = robot.meta().sizes.param_count();
    let owned = robot.actor().weights_ram_bytes();
    let robot_struct = std::mem::size_of::<Robot>();
    MemoryFootprint {
        scenario: robot.scenario(),
        blob_bytes,
        weight_params: params,
        weight_bytes: 4 * params,
        robot_struct_bytes: robot_struct,
        owned_actor_bytes: owned,
        instance_ram_bytes: robot_struct + owned,
        view_struct_bytes: match robot.preset() {
            Some(Scenario::SimpleSpread) => std::mem::size_of::<policy_core::SpreadActorView<'_>>(),
            Some(Scenario::SimpleTagCoop) => std::mem::size_of::<policy_core::TagActorView<'_>>(),
            None => std::mem::size_of::<RuntimeActor<&[u8]>>(),
        },
    }
}

/// Observations the robots meet in real episodes (deterministic) of the robot's world, for
/// timing.
fn sample_observations(robot: &mut Robot, count: usize, seed: u64) -> Vec<Vec<f64>> {
    let Ok(mut world) = SwarmWorld::new(robot.world().spec) else {
        return Vec::new();
    };
    let (n, dim) = (world.n_robots(), world.obs_dim());
    let mut all = vec![0.0; n * dim];
    let mut actions = vec![[0.0; 2]; n];
    let mut out = Vec::with_capacity(count);
    let mut episode = 0;
    while out.len() < count {
        let mut rng = episode_rng(seed, episode);
        world.reset(&mut rng);
        for _ in 0..world.episode_len() {
            if world.observe_all(&mut all).is_err() {
                return out;
            }
            out.push(all[robot.agent() * dim..(robot.agent() + 1) * dim].to_vec());
            // Every robot runs this robot's policy: enough to visit realistic states.
            for (a, o) in actions.iter_mut().zip(all.chunks_exact(dim)) {
                *a = robot.control_step(o);
            }
            if world.step(&actions, &mut rng).is_err() {
                return out;
            }
        }
        episode += 1;
    }
    out.truncate(count);
    out
}

/// Deterministic actions of the owned actor over `obs`; returns a checksum so nothing is
/// optimised away.
#[inline(never)]
pub fn owned_action_loop<O: AsRef<[f64]>>(actor: &OnboardActor, obs: &[O]) -> f32 {
    let mut sum = 0.0;
    for o in obs {
        let a = actor.act(black_box(o.as_ref()));
        sum += a[0] + a[1];
    }
    sum
}

/// Deterministic actions of the zero-copy view over `obs`: `policy-core`'s const-generic
/// [`blob::ActorView`] (what the MCU image runs) for the paper's 128-wide sizes, the
/// runtime-sized actor in the view's summation order for any other.
#[inline(never)]
pub fn view_action_loop<O: AsRef<[f64]>>(bytes: &[u8], scenario: Scenario, obs: &[O]) -> f32 {
    fn run<const OBS: usize, O: AsRef<[f64]>>(bytes: &[u8], obs: &[O]) -> Option<f32> {
        let (view, _) = blob::view::<OBS, 128, 128, 2>(bytes).ok()?;
        let mut sum = 0.0;
        for o in obs {
            let o = o.as_ref();
            let x: [f32; OBS] = core::array::from_fn(|k| o.get(k).map_or(f32::NAN, |&v| v as f32));
            let a = view.act(black_box(&x));
            sum += a[0] + a[1];
        }
        Some(sum)
    }
    fn runtime<O: AsRef<[f64]>>(bytes: &[u8], obs: &[O]) -> Option<f32> {
        let actor = RuntimeActor::<&[u8]>::new(bytes, SumOrder::View).ok()?;
        let n = actor.obs_dim();
        let mut x = vec![0.0f32; n];
        let mut sum = 0.0;
        for o in obs {
            x.iter_mut()
                .zip(o.as_ref())
                .for_each(|(x, &v)| *x = v as f32);
            let mut a = [0.0; 2];
            actor.act(black_box(&x), &mut a).ok()?;
            sum += a[0] + a[1];
        }
        Some(sum)
    }
    let preset = match scenario {
        Scenario::SimpleSpread => run::<18, O>(bytes, obs),
        Scenario::SimpleTagCoop => run::<16, O>(bytes, obs),
    };
    preset.or_else(|| runtime(bytes, obs)).unwrap_or(f32::NAN)
}

/// Baseline: `steps` world steps with fixed actions, observations included.
#[inline(never)]
fn env_step_loop(world: &mut SwarmWorld, steps: usize, seed: u64) -> f64 {
    let mut rng = episode_rng(seed, u64::MAX);
    let mut obs = vec![0.0; world.joint_obs_dim()];
    let pattern = [[0.3, -0.2], [-0.1, 0.4], [0.2, 0.2]];
    let a: Vec<[f64; 2]> = (0..world.n_robots()).map(|i| pattern[i % 3]).collect();
    let mut sum = 0.0;
    for t in 0..steps {
        if t % world.episode_len() == 0 {
            world.reset(&mut rng);
        }
        sum += world
            .step(black_box(&a), &mut rng)
            .map_or(f64::NAN, |i| i.team_reward);
        if world.observe_all(&mut obs).is_ok() {
            sum += obs[0];
        }
    }
    sum
}

fn ns_per(count: usize, f: impl FnOnce()) -> f64 {
    let start = Instant::now();
    f();
    start.elapsed().as_nanos() as f64 / count.max(1) as f64
}

/// Times `actions` deterministic actions per run, `runs` runs, for both weight stores, with the
/// env step as baseline in the same runs (interleaved so drifts hit all three alike).
pub fn time_actions(robot: &Robot, blob_bytes: &[u8], actions: usize, runs: usize) -> ActionTiming {
    let mut probe = robot.clone();
    let obs = sample_observations(&mut probe, actions.max(1), 0xF007);
    let Ok(mut env) = SwarmWorld::new(robot.world().spec) else {
        return ActionTiming {
            actions_per_run: 0,
            runs: 0,
            owned_ns_per_action: f64::NAN,
            view_ns_per_action: f64::NAN,
            env_step_ns: f64::NAN,
            owned_per_env_step: f64::NAN,
            view_per_owned: f64::NAN,
        };
    };
    // One untimed pass each to warm caches and page in the weights.
    black_box(owned_action_loop(robot.actor(), &obs));
    black_box(view_action_loop(blob_bytes, robot.scenario(), &obs));
    let (mut owned, mut view, mut step) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..runs.max(1) {
        owned.push(ns_per(obs.len(), || {
            black_box(owned_action_loop(robot.actor(), &obs));
        }));
        view.push(ns_per(obs.len(), || {
            black_box(view_action_loop(blob_bytes, robot.scenario(), &obs));
        }));
        step.push(ns_per(obs.len(), || {
            black_box(env_step_loop(&mut env, obs.len(), 1));
        }));
    }
    let (owned, view, step) = (median(&owned), median(&view), median(&step));
    ActionTiming {
        actions_per_run: obs.len(),
        runs: runs.max(1),
        owned_ns_per_action: owned,
        view_ns_per_action: view,
        env_step_ns: step,
        owned_per_env_step: owned / step,
        view_per_owned: view / owned,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testkit::ReferencePolicy;

    #[test]
    fn memory_figures_follow_from_the_layer_sizes() {
        for (scenario, obs) in [(Scenario::SimpleSpread, 18), (Scenario::SimpleTagCoop, 16)] {
            let bytes = ReferencePolicy::random(scenario, 1).blob(0, 3);
            let robot = Robot::boot(&bytes, 0, scenario).unwrap();
            let m = memory(&robot, bytes.len());
            let params = 128 * obs + 128 + 128 * 128 + 128 + 2 * (2 * 128 + 2);
            assert_eq!(m.weight_params, params);
            assert_eq!(m.weight_bytes, 4 * params);
            // Header 88 (version 2; 76 in version 1, which the encoder wrote before) + weights
            // + 3 golden pairs of (obs + 2) f32 + CRC 4 (FORMAT.md).
            assert_eq!(m.blob_bytes, 88 + 4 * params + 3 * 4 * (obs + 2) + 4);
            assert!(m.owned_actor_bytes >= m.weight_bytes);
            assert_eq!(
                m.instance_ram_bytes,
                m.robot_struct_bytes + m.owned_actor_bytes
            );
            // The view holds slices into the blob, not the weights.
            assert!(m.view_struct_bytes < 256);
        }
    }

    #[test]
    fn timing_loops_compute_the_same_actions() {
        let bytes = ReferencePolicy::random(Scenario::SimpleSpread, 1).blob(0, 1);
        let mut robot = Robot::boot(&bytes, 0, Scenario::SimpleSpread).unwrap();
        let obs = sample_observations(&mut robot, 30, 1);
        let owned = owned_action_loop(robot.actor(), &obs);
        let view = view_action_loop(&bytes, Scenario::SimpleSpread, &obs);
        assert!(owned.is_finite());
        // Different summation orders: equal to f32 rounding, not bit for bit.
        assert!((owned - view).abs() < 1e-4, "{owned} vs {view}");
        let t = time_actions(&robot, &bytes, 50, 3);
        assert!(t.owned_ns_per_action > 0.0 && t.env_step_ns > 0.0);
    }

    #[test]
    fn mcu_log_figures_are_parsed() {
        let log = "policy-mcu scenario=0 agent=0\nstack control_step_bytes=1692\n\
                   systick control_step_ticks=2162 nop100k_ticks=2500\ndone\n";
        let m = McuFigures::parse(log);
        assert_eq!(m.control_step_stack_bytes, Some(1692));
        assert_eq!(m.instructions_per_action, Some(2162.0 * 40.0));
        assert_eq!(McuFigures::parse("nothing").instructions_per_action, None);
    }
}

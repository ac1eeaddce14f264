//! The parallel phases of a gradient step. Each phase is a list of independent tasks for
//! `for_each_parallel`, in one of four shapes; the functions here build those lists, so the
//! threading is written once and the steps in `masac/mod.rs` say only what one task computes.
//! The lists are agent-major and fixed, and no task draws random numbers, so the results do not
//! depend on the thread count (`crate::kernels::parallel`'s contract).

use super::buffers::{Part, Scratch};
use super::AgentState;
use crate::buffer::{Batch, Needs};
use crate::kernels::parallel::{for_each_parallel, Tasks};
use crate::nn::Net;
use crate::optim::AdamState;

/// One task per batch to fill (2·N): every agent's critic batch, then every actor batch (which
/// the actor and α updates read `(o, a)` of only), the order of the draws.
pub(super) fn on_batches(
    threads: usize,
    scratch: &mut [Scratch],
    task: impl Fn(&[usize], &mut Batch, Needs) + Sync,
) {
    let (critic, actor): (Tasks<_>, Tasks<_>) = scratch
        .iter_mut()
        .map(|s| {
            (
                (&s.critic_idx, &mut s.critic_batch, Needs::Transition),
                (&s.actor_idx, &mut s.actor_batch, Needs::ObsAct),
            )
        })
        .unzip();
    let mut tasks: Tasks<_> = critic.into_iter().chain(actor).collect();
    for_each_parallel(&mut tasks, threads, |(idx, batch, needs)| {
        task(idx, batch, *needs)
    });
}

/// One task per row half of every agent's batch (2·N): agent i, its state and buffers (read
/// only), and the half's own scratch.
pub(super) fn on_row_halves(
    threads: usize,
    agents: &[AgentState],
    scratch: &[Scratch],
    halves: &mut [[Part; 2]],
    task: impl Fn(usize, &AgentState, &Scratch, &mut Part) + Sync,
) {
    let mut tasks = Tasks::new();
    for (i, ((agent, s), [p0, p1])) in agents.iter().zip(scratch).zip(halves).enumerate() {
        tasks.push((i, agent, s, p0));
        tasks.push((i, agent, s, p1));
    }
    for_each_parallel(&mut tasks, threads, |(i, agent, s, part)| {
        task(*i, agent, s, part)
    });
}

/// One twin critic's regression: its networks and optimiser, its gradient buffer and result
/// slots, and its agent's critic input and targets.
pub(super) struct CriticTask<'a> {
    pub(super) net: &'a mut Net,
    pub(super) target: &'a mut Net,
    pub(super) opt: &'a mut AdamState,
    pub(super) grads: &'a mut [f32],
    pub(super) loss: &'a mut f32,
    pub(super) finite: &'a mut bool,
    pub(super) x: &'a [f32],
    pub(super) y: &'a [f32],
}

/// One task per twin critic of every agent (2·N).
pub(super) fn on_critics(
    threads: usize,
    agents: &mut [AgentState],
    scratch: &mut [Scratch],
    task: impl Fn(&mut CriticTask<'_>) + Sync,
) {
    let mut tasks = Tasks::new();
    for (agent, s) in agents.iter_mut().zip(scratch) {
        let AgentState {
            critics: [c1, c2],
            critic_opts: [o1, o2],
            critic_targets: [t1, t2],
            ..
        } = agent;
        let Scratch {
            x,
            y,
            critic_grads: [g1, g2],
            critic_loss: [l1, l2],
            critic_finite: [f1, f2],
            ..
        } = s;
        let (x, y) = (&x[..], &y[..]);
        for (net, target, opt, grads, loss, finite) in
            [(c1, t1, o1, g1, l1, f1), (c2, t2, o2, g2, l2, f2)]
        {
            tasks.push(CriticTask {
                net,
                target,
                opt,
                grads,
                loss,
                finite,
                x,
                y,
            });
        }
    }
    for_each_parallel(&mut tasks, threads, task);
}

/// One task per agent (N): its state, its buffers, and its two row halves' results.
pub(super) fn on_agents(
    threads: usize,
    agents: &mut [AgentState],
    scratch: &mut [Scratch],
    halves: &[[Part; 2]],
    task: impl Fn(&mut AgentState, &mut Scratch, &[Part; 2]) + Sync,
) {
    let mut tasks: Tasks<_> = agents.iter_mut().zip(scratch).zip(halves).collect();
    for_each_parallel(&mut tasks, threads, |((agent, s), halves)| {
        task(agent, s, halves)
    });
}

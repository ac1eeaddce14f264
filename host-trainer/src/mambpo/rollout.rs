//! The rollout rows' randomness and the online actors' actions on them.

use crate::kernels::parallel::for_each_parallel;
use crate::masac::{Masac, ACT_DIM};
use crate::nn::actor_sample;
use crate::rng::{fill_normal_pairs, index, splitmix64, Rng};
use rand_core::SeedableRng;

/// The generator of logical row `row` of the rollout keyed `key`.
pub(super) fn row_rng(key: u64, row: usize) -> Rng {
    Rng::seed_from_u64(splitmix64(key ^ splitmix64(row as u64 ^ 0x05EE_D0FB_0DE1)))
}

/// The random draws of the rollout rows, drawn from each row's own generator in this order:
/// the start row in B_env, the member, then the noise: action noise (N·2), observation noise
/// (D_o), reward noise (1). A row without the model draws its action noise only: the same
/// values, the first pairs of the same stream.
pub(super) struct RolloutRows {
    pub(super) start: Vec<usize>,
    pub(super) member: Vec<usize>,
    /// `rows × noise_len`, row-major; a row without the model fills its first N·2 values.
    pub(super) noise: Vec<f32>,
    pub(super) noise_len: usize,
}

impl RolloutRows {
    pub(super) fn noise(&self, r: usize) -> &[f32] {
        &self.noise[r * self.noise_len..(r + 1) * self.noise_len]
    }
}

/// Where each rollout row's draws come from: its start row in B_env, its ensemble member and
/// its noise (`[action noise of every agent | observation noise | reward noise]`, as many
/// values as `noise` holds). Called from parallel tasks, in any order.
pub trait RolloutDraws: Sync {
    /// The draws of logical B_model row `row`: `(start row < real_len, member < members)`.
    fn draw(
        &self,
        row: usize,
        real_len: usize,
        members: usize,
        noise: &mut [f32],
    ) -> (usize, usize);
}

/// The run's rollout draws: row `row` of the rollout keyed `key` draws from its own
/// counter-based stream, so rows can be drawn on any thread in any order with the same result.
#[derive(Debug, Clone, Copy)]
pub struct KeyedRollout(pub u64);

impl RolloutDraws for KeyedRollout {
    fn draw(
        &self,
        row: usize,
        real_len: usize,
        members: usize,
        noise: &mut [f32],
    ) -> (usize, usize) {
        let mut rng = row_rng(self.0, row);
        let start = index(&mut rng, real_len);
        let member = index(&mut rng, members);
        fill_normal_pairs(&mut rng, noise);
        (start, member)
    }
}

/// Rows per parallel task of the rollout draws.
pub(super) const DRAW_ROWS: usize = 256;

/// Rows per task of [`rollout_actions`]: an actor's two hidden activations for this many rows
/// (2 × 256 KiB) stay in a core's L2 cache, where those of a whole half of the ~10,000 rollout
/// rows (2 × 2.5 MiB) did not.
pub(super) const ROLLOUT_ACTOR_ROWS: usize = 512;

/// The online actors' stochastic actions for the rollout rows (`obs` joint, row-major; each
/// row's action noise from its draws), joint and row-major. Each agent's rows run in blocks of
/// [`ROLLOUT_ACTOR_ROWS`], as tasks that balance over the threads and gather their own inputs;
/// rows are independent, and the blocks do not depend on the thread count.
pub(super) fn rollout_actions(
    masac: &Masac,
    obs_dim: usize,
    obs: &[f32],
    draws: &RolloutRows,
    threads: usize,
) -> Vec<f32> {
    let n = draws.start.len();
    let n_agents = masac.n_agents();
    let (o_dim, a_dim) = (obs_dim * n_agents, ACT_DIM * n_agents);
    // (agent, rows, the agent's actions on them)
    let mut tasks: Vec<(usize, std::ops::Range<usize>, Vec<f32>)> = (0..n_agents)
        .flat_map(|j| {
            (0..n)
                .step_by(ROLLOUT_ACTOR_ROWS)
                .map(move |start| (j, start..(start + ROLLOUT_ACTOR_ROWS).min(n), Vec::new()))
        })
        .collect();
    for_each_parallel(&mut tasks, threads, |(j, rows, agent_act)| {
        let k = rows.len();
        let mut agent_obs = crate::kernels::scratch::Buf::uninit(k * obs_dim);
        let mut eps = crate::kernels::scratch::Buf::uninit(k * ACT_DIM);
        for (t, r) in rows.clone().enumerate() {
            agent_obs[t * obs_dim..(t + 1) * obs_dim]
                .copy_from_slice(&obs[r * o_dim + *j * obs_dim..][..obs_dim]);
            eps[t * ACT_DIM..(t + 1) * ACT_DIM]
                .copy_from_slice(&draws.noise(r)[*j * ACT_DIM..][..ACT_DIM]);
        }
        *agent_act = vec![0.0f32; k * ACT_DIM];
        let mut logp = crate::kernels::scratch::Buf::uninit(k);
        actor_sample(
            &masac.agents[*j].actor,
            masac.clamp(),
            &agent_obs,
            k,
            &eps,
            agent_act,
            &mut logp,
        );
    });
    let mut act = vec![0.0f32; n * a_dim];
    for (j, rows, agent_act) in &tasks {
        for (t, r) in rows.clone().enumerate() {
            act[r * a_dim + j * ACT_DIM..][..ACT_DIM]
                .copy_from_slice(&agent_act[t * ACT_DIM..][..ACT_DIM]);
        }
    }
    act
}

/// Rows per parallel task when the rollout rows are stored into B_model.
pub(super) const STORE_ROWS: usize = 512;

/// The sampled `[ô' | r̂]` of the modelled rollout rows, in the order the model produced them:
/// per member group (one group when every member ran on every row).
pub(super) struct Samples {
    pub(super) groups: Vec<Vec<f32>>,
    /// For the m-th modelled row: its group and its position in the group.
    pub(super) place: Vec<(u32, u32)>,
    pub(super) width: usize,
}

impl Samples {
    /// The sample of the m-th modelled row.
    pub(super) fn row(&self, m: usize) -> &[f32] {
        let (g, j) = self.place[m];
        &self.groups[g as usize][j as usize * self.width..][..self.width]
    }
}

crate::wide_fn! {
    /// `out = mean + e^{log_var/2}·noise`, element by element.
    pub(super) fn gaussian_sample(out: &mut [f32], mean: &[f32], log_var: &[f32], noise: &[f32]) {
        for (((v, &mu), &lv), &z) in out.iter_mut().zip(mean).zip(log_var).zip(noise) {
            *v = mu + crate::kernels::fastmath::exp(0.5 * lv) * z;
        }
    }
}

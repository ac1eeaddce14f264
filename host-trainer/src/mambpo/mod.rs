//! MAMBPO: the world model inside the training schedule (SPEC §6–§7).
//!
//! [`Mambpo`] is the trainer's [`ModelHook`]. At every learner call, after the transition is
//! stored and before the gradient steps, it
//! 1. trains the ensemble if `k % 250 == 0` and `|B_env| > 256`: 500 AMSGrad steps, each on 512
//!    rows drawn uniformly with replacement from B_env (model stream);
//! 2. if gradient steps follow, replaces B_model by fresh rollouts of length 1: a start row drawn
//!    uniformly from B_env, the current online actors' stochastic actions, one uniformly chosen
//!    member per row and a sample from that member's diagonal Gaussian.
//!
//! The G gradient steps then draw `batch − real_rows` (231) rows of each batch from B_model and
//! `real_rows` (25) from B_env.
//!
//! # Exact shortcuts
//! The reference fills B_model with M = 2000·G rows, evaluating all E members on every row and
//! keeping one. Three shortcuts give the same training batches for a fraction of the work.
//! Training always takes them; the reference paths run only in the tests that prove the
//! equality and in `bench --algo mambpo`, which set the [`MambpoSettings`] switches (the run
//! configuration's old switches are retired, `crate::config::AlwaysOn`).
//! * **chosen member only** ([`MambpoSettings::chosen_member_only`]): rows are grouped by their chosen member
//!   and each member runs only on its own rows (E× less model work);
//! * **drawn rows only** ([`MambpoSettings::drawn_rows_only`]): the gradient steps draw their B_model indices
//!   from the replay stream, whose state the hook can read before they start. Replaying those
//!   draws ([`drawn_model_indices`]) names the rows that will be used — about half of M for
//!   G = 10 — and only those are generated. B_model still has M logical rows, so the batches'
//!   index draws, and hence every other random stream, are unchanged.
//! * **critic rows only** ([`MambpoSettings::critic_rows_only`], with the previous one): the
//!   actor and α updates read a row's `(o, a)` alone, and `o` comes from B_env and `a` from the
//!   actors, so a row that only actor batches draw (about 4,100 of the 10,000 drawn for G = 10)
//!   skips the model and its Gaussian sample. Such a row is marked, and a critic batch that asks
//!   for it is an error, like a row that was not generated.
//!
//! Every row's randomness (start row, member, action noise, observation and reward noise) comes
//! from its own generator seeded by `(rollout key, row index)`, with the key drawn once per call
//! from the model stream. A row is therefore the same whichever subset is generated and however
//! rows are grouped, so the shortcut and reference paths produce identical rows (the tests check
//! this).

pub mod model;
mod model_buffer;
pub mod quality;
mod rollout;
mod settings;

pub use model_buffer::{drawn_model_indices, is_critic_draw, ModelBuffer, NOT_GENERATED};
use rollout::{
    gaussian_sample, rollout_actions, row_rng, RolloutRows, Samples, DRAW_ROWS, STORE_ROWS,
};
pub use rollout::{KeyedRollout, RolloutDraws};
pub use settings::MambpoSettings;

use crate::buffer::{Batch, ReplayBuffer, RowDims, TransitionSource};
use crate::config::TrainConfig;
use crate::kernels::parallel::for_each_parallel;
use crate::mambpo::model::{ModelError, ModelState, Prediction, WorldModel};
use crate::mambpo::quality::{one_step_samples, ModelQualityReport};
use crate::masac::{Masac, ACT_DIM};
use crate::rng::{splitmix64, Draws, Rng};
use crate::trainer::{HookContext, ModelHook};
use rand_core::{RngCore, SeedableRng};
use serde::{Deserialize, Serialize};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

/// Wall time and work of the hook, accumulated since the last [`Mambpo::take_profile`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MambpoProfile {
    /// Time in model training.
    pub model_train: Duration,
    /// Time in rollout generation (actors, model, sampling).
    pub rollout: Duration,
    /// Model trainings run.
    pub trainings: u64,
    /// Rollout generations run.
    pub rollouts: u64,
    /// Rows generated.
    pub rows_generated: u64,
    /// FLOPs of model training (forward + backward ≈ 3 × forward).
    pub model_train_flops: f64,
    /// FLOPs of rollouts (model forward passes actually evaluated, plus actor forwards).
    pub rollout_flops: f64,
    /// Σ over trainings of the mean loss of that training's steps.
    pub loss_sum: f64,
}

/// Bytes of the hook's checkpoint (postcard).
#[derive(Serialize, Deserialize)]
struct SavedHook {
    model: ModelState,
}

/// The MAMBPO model hook: ensemble, B_model and their scratch.
pub struct Mambpo {
    settings: MambpoSettings,
    model: WorldModel,
    buffer: ModelBuffer,
    obs_dim: usize,
    train_batch: Batch,
    train_x: Vec<f32>,
    train_y: Vec<f32>,
    profile: MambpoProfile,
    /// The profile at the last `take_metrics`, for per-episode metrics.
    reported: MambpoProfile,
    /// (Σ mean loss, trainings) since the last `take_metrics`. Kept apart from the profile's
    /// run-long `loss_sum`: the difference of two large running sums would lose the low bits of
    /// each loss as the run goes on.
    unreported_loss: (f64, u64),
    /// The R² measured at this episode's checkpoint, until `take_metrics` reports it.
    quality: Option<ModelQualityReport>,
    /// The rollout's draws' noise and start observations, kept for the next rollout.
    rollout_scratch: (Vec<f32>, Vec<f32>),
}

impl Mambpo {
    /// A fresh hook for per-agent observations of `obs_dim`; the ensemble is initialised from
    /// `init_rng`.
    pub fn new(
        settings: MambpoSettings,
        obs_dim: usize,
        init_rng: &mut impl RngCore,
    ) -> Result<Self, ModelError> {
        let dims = RowDims::joint(settings.n_agents(), obs_dim, ACT_DIM);
        let mut model = WorldModel::new(dims.obs, dims.act, settings.model.clone(), init_rng)?;
        // One shard per core at most: shards beyond the cores would only share them unevenly.
        model.set_threads(settings.threads.min(crate::kernels::parallel::cores()))?;
        let train_batch = Batch::new(dims, settings.train_batch);
        let capacity = settings.rollouts_per_grad_step.max(1);
        Ok(Self {
            train_x: vec![0.0; settings.train_batch * (dims.obs + dims.act)],
            train_y: vec![0.0; settings.train_batch * (dims.obs + 1)],
            buffer: ModelBuffer::new(dims, capacity),
            settings,
            model,
            obs_dim,
            train_batch,
            profile: MambpoProfile::default(),
            reported: MambpoProfile::default(),
            unreported_loss: (0.0, 0),
            quality: None,
            rollout_scratch: (Vec::new(), Vec::new()),
        })
    }

    /// The ensemble.
    pub fn model(&self) -> &WorldModel {
        &self.model
    }

    /// The ensemble, mutably (tests and tools).
    pub fn model_mut(&mut self) -> &mut WorldModel {
        &mut self.model
    }

    /// B_model.
    pub fn model_buffer(&self) -> &ModelBuffer {
        &self.buffer
    }

    /// The settings.
    pub fn settings(&self) -> &MambpoSettings {
        &self.settings
    }

    /// Returns and resets the accumulated profile.
    pub fn take_profile(&mut self) -> MambpoProfile {
        self.reported = MambpoProfile::default();
        std::mem::take(&mut self.profile)
    }

    /// Whether the schedule trains the model at learner call `k` with `real_len` rows in B_env.
    pub fn training_due(&self, k: u64, real_len: usize) -> bool {
        k.is_multiple_of(self.settings.train_every) && real_len > self.settings.train_min_rows
    }

    /// One model training: `train_steps` Adam steps on batches drawn from `real` with `rng`.
    /// Returns the mean loss over the steps.
    pub fn train_model(
        &mut self,
        real: &ReplayBuffer,
        rng: &mut dyn Draws,
    ) -> Result<f64, ModelError> {
        let t0 = Instant::now();
        let rows = self.settings.train_batch;
        let (o, a) = (real.dims().obs, real.dims().act);
        let (w, d) = (o + a, o + 1);
        let mut loss_sum = 0.0;
        for _ in 0..self.settings.train_steps {
            for r in 0..rows {
                real.copy_row(rng.index(real.len()), &mut self.train_batch, r);
            }
            let b = &self.train_batch;
            for r in 0..rows {
                self.train_x[r * w..r * w + o].copy_from_slice(&b.obs[r * o..(r + 1) * o]);
                self.train_x[r * w + o..(r + 1) * w].copy_from_slice(&b.act[r * a..(r + 1) * a]);
                self.train_y[r * d..r * d + o].copy_from_slice(&b.next_obs[r * o..(r + 1) * o]);
                self.train_y[r * d + o] = b.rew[r];
            }
            loss_sum += self.model.train_step(&self.train_x, &self.train_y, rows)? as f64;
        }
        let steps = self.settings.train_steps.max(1) as f64;
        let mean = loss_sum / steps;
        self.profile.model_train += t0.elapsed();
        self.profile.trainings += 1;
        self.profile.loss_sum += mean;
        self.unreported_loss.0 += mean;
        self.unreported_loss.1 += 1;
        self.profile.model_train_flops += 3.0
            * self.settings.train_steps as f64
            * rows as f64
            * self.model.members() as f64
            * self.model.forward_flops_per_row() as f64;
        Ok(mean)
    }

    /// Replaces B_model by fresh rollouts for the coming `grad_steps` gradient steps.
    ///
    /// `source` gives every row its start row, member and noise ([`KeyedRollout`] in a run);
    /// `replay` is the replay stream the gradient steps will start from (used by the
    /// drawn-rows shortcut only).
    pub fn generate_rollouts(
        &mut self,
        masac: &Masac,
        real: &ReplayBuffer,
        source: &dyn RolloutDraws,
        replay: &Rng,
        grad_steps: u32,
    ) -> Result<(), ModelError> {
        let t0 = Instant::now();
        let m_rows = self.settings.rollouts_per_grad_step * grad_steps as usize;
        if self.buffer.slot.len() < m_rows {
            self.buffer = ModelBuffer::new(real.dims(), m_rows);
        }
        let (wanted, modelled) = self.rows_to_generate(replay, grad_steps, m_rows, real.len());
        let n = wanted.len();
        let dims = real.dims();
        let (o_dim, a_dim) = (dims.obs, dims.act);
        let noise_len = a_dim + o_dim + 1;
        let members = self.model.members();
        // Each row's draws come from its own counter-based stream, so they can be drawn on any
        // thread in any order with the same result. The tasks also gather the start
        // observations from B_env.
        // The two large arrays are reused from the last call (only growing is zeroed): every
        // value that is read is written below first.
        let (mut noise, mut obs) = std::mem::take(&mut self.rollout_scratch);
        noise.resize(n * noise_len, 0.0);
        obs.resize(n * o_dim, 0.0);
        let mut draws = RolloutRows {
            start: vec![0; n],
            member: vec![0; n],
            noise,
            noise_len,
        };
        {
            let mut tasks: Vec<_> = wanted
                .chunks(DRAW_ROWS)
                .zip(modelled.chunks(DRAW_ROWS))
                .zip(draws.start.chunks_mut(DRAW_ROWS))
                .zip(draws.member.chunks_mut(DRAW_ROWS))
                .zip(draws.noise.chunks_mut(DRAW_ROWS * noise_len))
                .zip(obs.chunks_mut(DRAW_ROWS * o_dim))
                .collect();
            for_each_parallel(
                &mut tasks,
                self.settings.threads,
                |(((((rows, modelled), start), member), noise), obs)| {
                    for (t, (&i, &m)) in rows.iter().zip(modelled.iter()).enumerate() {
                        let len = if m { noise_len } else { a_dim };
                        let row_noise = &mut noise[t * noise_len..t * noise_len + len];
                        (start[t], member[t]) = source.draw(i, real.len(), members, row_noise);
                        obs[t * o_dim..(t + 1) * o_dim].copy_from_slice(real.obs_row(start[t]));
                    }
                },
            );
        }

        // The online actors' stochastic actions, and for the modelled rows a sample
        // `[ô' | r̂]` of their chosen member.
        let act = rollout_actions(masac, self.obs_dim, &obs, &draws, self.settings.threads);
        self.profile.rollout_flops +=
            n as f64 * masac.n_agents() as f64 * actor_flops_per_row(masac);
        let rows: Vec<usize> = (0..n).filter(|&r| modelled[r]).collect();
        let sampled = self.model_samples(&rows, &obs, &act, &draws, dims)?;

        // Store (o, a, r̂, ô', done = 0), in parallel blocks of rows; a row without the model
        // holds NaN in place of r̂ and ô', which only `copy_obs_act` may hand out.
        let mut sample_of = vec![u32::MAX; n];
        for (m, &r) in rows.iter().enumerate() {
            sample_of[r] = m as u32;
        }
        let buffer = &mut self.buffer;
        buffer.slot.iter_mut().for_each(|s| *s = NOT_GENERATED);
        for (r, &i) in wanted.iter().enumerate() {
            buffer.slot[i] = r as u32;
        }
        buffer.obs_act_only.clear();
        buffer.obs_act_only.extend(modelled.iter().map(|&m| !m));
        buffer.logical_len = m_rows;
        let stored = buffer.rows.refill(n);
        let mut blocks: Vec<_> = stored
            .obs
            .chunks_mut(STORE_ROWS * o_dim)
            .zip(stored.act.chunks_mut(STORE_ROWS * a_dim))
            .zip(stored.rew.chunks_mut(STORE_ROWS))
            .zip(stored.next_obs.chunks_mut(STORE_ROWS * o_dim))
            .zip(stored.done.chunks_mut(STORE_ROWS))
            .enumerate()
            .collect();
        for_each_parallel(
            &mut blocks,
            self.settings.threads,
            |(b, ((((o, a), rew), next), done))| {
                for (t, rew) in rew.iter_mut().enumerate() {
                    let r = *b * STORE_ROWS + t;
                    o[t * o_dim..(t + 1) * o_dim].copy_from_slice(&obs[r * o_dim..(r + 1) * o_dim]);
                    a[t * a_dim..(t + 1) * a_dim].copy_from_slice(&act[r * a_dim..(r + 1) * a_dim]);
                    let next = &mut next[t * o_dim..(t + 1) * o_dim];
                    match sample_of[r] {
                        u32::MAX => {
                            *rew = f32::NAN;
                            next.fill(f32::NAN);
                        }
                        m => {
                            let s = sampled.row(m as usize);
                            *rew = s[o_dim];
                            next.copy_from_slice(&s[..o_dim]);
                        }
                    }
                    done[t] = 0.0;
                }
            },
        );
        self.rollout_scratch = (draws.noise, obs);
        self.profile.rollout += t0.elapsed();
        self.profile.rollouts += 1;
        self.profile.rows_generated += n as u64;
        Ok(())
    }

    /// The logical B_model rows to generate, each once, in ascending order, and for each
    /// whether it needs the model (a critic batch draws it); every row without shortcut 2.
    fn rows_to_generate(
        &self,
        replay: &Rng,
        grad_steps: u32,
        m_rows: usize,
        real_len: usize,
    ) -> (Vec<usize>, Vec<bool>) {
        let s = &self.settings;
        if !s.drawn_rows_only {
            return ((0..m_rows).collect(), vec![true; m_rows]);
        }
        // 0 = not drawn, 1 = drawn by actor batches only, 2 = drawn by a critic batch.
        let mut drawn = vec![0u8; m_rows];
        let ac_rows = s.ac_batch - s.real_rows;
        let draws = drawn_model_indices(
            replay,
            s.n_agents(),
            grad_steps,
            s.ac_batch,
            s.real_rows,
            m_rows,
            real_len,
        );
        for (p, &i) in draws.iter().enumerate() {
            let need = if !s.critic_rows_only || is_critic_draw(p, ac_rows, s.n_agents()) {
                2
            } else {
                1
            };
            drawn[i] = drawn[i].max(need);
        }
        (0..m_rows)
            .filter(|&i| drawn[i] > 0)
            .map(|i| (i, drawn[i] == 2))
            .unzip()
    }

    /// `[ô' | r̂]` for rows `rows` of `obs`/`act`: each row's chosen member's Gaussian, sampled
    /// with the row's observation and reward noise.
    fn model_samples(
        &mut self,
        rows: &[usize],
        obs: &[f32],
        act: &[f32],
        draws: &RolloutRows,
        dims: RowDims,
    ) -> Result<Samples, ModelError> {
        let (o_dim, a_dim) = (dims.obs, dims.act);
        let (nm, w, d) = (rows.len(), o_dim + a_dim, o_dim + 1);
        let members = self.model.members();
        let threads = self.settings.threads;
        let row_flops = self.model.forward_flops_per_row() as f64;
        let input_row = |r: usize, out: &mut Vec<f32>| {
            out.extend_from_slice(&obs[r * o_dim..(r + 1) * o_dim]);
            out.extend_from_slice(&act[r * a_dim..(r + 1) * a_dim]);
        };
        if self.settings.chosen_member_only {
            // Rows grouped by their member; each member runs once, on its own rows only, and
            // its samples stay in group order (`place` says where each row's sample is).
            let mut groups: Vec<Vec<usize>> = vec![Vec::new(); members];
            let mut place = Vec::with_capacity(nm);
            for &r in rows {
                let g = &mut groups[draws.member[r]];
                place.push((draws.member[r] as u32, g.len() as u32));
                g.push(r);
            }
            let mut inputs: Vec<(&[usize], Vec<f32>)> =
                groups.iter().map(|g| (g.as_slice(), Vec::new())).collect();
            for_each_parallel(&mut inputs, threads, |(g, input)| {
                input.reserve_exact(g.len() * w);
                g.iter().for_each(|&r| input_row(r, input));
            });
            let counts: Vec<usize> = groups.iter().map(Vec::len).collect();
            let inputs: Vec<Vec<f32>> = inputs.into_iter().map(|(_, x)| x).collect();
            let predictions = self.model.predict_members(&inputs, &counts)?;
            let mut out: Vec<(&[usize], &Prediction, Vec<f32>)> = groups
                .iter()
                .zip(&predictions)
                .map(|(g, p)| (g.as_slice(), p, Vec::new()))
                .collect();
            for_each_parallel(&mut out, threads, |(g, p, sampled)| {
                sampled.resize(g.len() * d, 0.0);
                for (j, &r) in g.iter().enumerate() {
                    let row = j * d..(j + 1) * d;
                    let noise = &draws.noise(r)[a_dim..];
                    gaussian_sample(
                        &mut sampled[row.clone()],
                        &p.mean[row.clone()],
                        &p.log_var[row],
                        noise,
                    );
                }
            });
            self.profile.rollout_flops += nm as f64 * row_flops;
            Ok(Samples {
                groups: out.into_iter().map(|(_, _, s)| s).collect(),
                place,
                width: d,
            })
        } else {
            // Every member on every row; each row keeps its chosen member's prediction.
            let mut sampled = vec![0.0f32; nm * d];
            if nm > 0 {
                let mut x = Vec::with_capacity(nm * w);
                rows.iter().for_each(|&r| input_row(r, &mut x));
                let Prediction {
                    mean: all_mean,
                    log_var: all_lv,
                    ..
                } = self.model.predict_all(&x, nm)?;
                let mut out_rows: Vec<(usize, &mut [f32])> =
                    sampled.chunks_mut(d).enumerate().collect();
                for_each_parallel(&mut out_rows, threads, |(m, out)| {
                    let r = rows[*m];
                    let src = (draws.member[r] * nm + *m) * d;
                    let noise = &draws.noise(r)[a_dim..];
                    gaussian_sample(out, &all_mean[src..src + d], &all_lv[src..src + d], noise);
                });
                self.profile.rollout_flops += (nm * members) as f64 * row_flops;
            }
            Ok(Samples {
                groups: vec![sampled],
                place: (0..nm as u32).map(|m| (0, m)).collect(),
                width: d,
            })
        }
    }
}

/// The trainer's hook factory for `algo = mambpo` ([`crate::run::RunOptions::model_hook`]).
///
/// The ensemble is initialised from its own stream, derived from the run seed, so adding the
/// model does not shift the actor-critic initialisation of the same seed.
pub fn make_hook(cfg: &TrainConfig, obs_dim: usize) -> Result<Box<dyn ModelHook>, String> {
    make_hook_with(cfg.seed, MambpoSettings::from_config(cfg), obs_dim)
}

/// [`make_hook`] with its settings given, for the tests and benches that compare the exact
/// shortcuts with their reference paths (`settings` from [`MambpoSettings::from_config`] of a
/// run with seed `seed`, switches changed).
pub fn make_hook_with(
    seed: u64,
    settings: MambpoSettings,
    obs_dim: usize,
) -> Result<Box<dyn ModelHook>, String> {
    let mut init = Rng::seed_from_u64(splitmix64(seed ^ 0x4D4F_4445_4C49_4E49));
    let hook =
        Mambpo::new(settings, obs_dim, &mut init).map_err(|e| format!("world model: {e}"))?;
    Ok(Box::new(hook))
}

/// FLOPs of one actor forward on one row (for the rollout FLOP count).
fn actor_flops_per_row(masac: &Masac) -> f64 {
    crate::nn::forward_flops_per_row(&masac.agents[0].actor)
}

impl ModelHook for Mambpo {
    fn before_policy_updates(&mut self, ctx: HookContext<'_>) -> Result<(), String> {
        let misses = self.buffer.misses.swap(0, Ordering::Relaxed);
        if misses > 0 {
            return Err(format!(
                "{misses} B_model rows were drawn that the drawn-rows shortcut did not generate, \
                 or critic batches drew rows generated for actor batches only (its replay of the \
                 batch sampling is out of date: a bug of this build, please report it)"
            ));
        }
        let episode_len = self.settings.episode_len();
        let episode_start = ctx.k.is_multiple_of(episode_len);
        let episode = ctx.k / episode_len;
        if episode_start {
            // Before this call's training: the measured model is the checkpoint's.
            if let Some(q) = self.checkpoint_quality(ctx.masac, episode)? {
                self.quality = Some(q);
            }
        }
        if self.training_due(ctx.k, ctx.real.len()) {
            self.train_model(ctx.real, ctx.rng)
                .map_err(|e| e.to_string())?;
        }
        if ctx.policy_due {
            let key = ctx.rng.next_u64();
            self.generate_rollouts(
                ctx.masac,
                ctx.real,
                &KeyedRollout(key),
                ctx.replay,
                ctx.grad_steps,
            )
            .map_err(|e| e.to_string())?;
        }
        Ok(())
    }

    fn ac_source(&self) -> &dyn TransitionSource {
        &self.buffer
    }

    fn save_state(&self) -> Vec<u8> {
        let state = self
            .model
            .state()
            .expect("host readback of the Flex backend cannot fail");
        postcard::to_stdvec(&SavedHook { model: state })
            .expect("serialising plain numbers cannot fail")
    }

    fn load_state(&mut self, bytes: &[u8]) -> Result<(), String> {
        let saved: SavedHook = postcard::from_bytes(bytes)
            .map_err(|e| format!("world-model state is corrupt: {e}"))?;
        if saved.model.obs_dim != self.model.obs_dim()
            || saved.model.act_dim != self.model.act_dim()
            || saved.model.config != *self.model.config()
        {
            return Err(
                "world-model state was saved with different dimensions or model settings".into(),
            );
        }
        let mut model = WorldModel::from_state(saved.model).map_err(|e| e.to_string())?;
        model
            .set_threads(self.settings.threads.min(crate::kernels::parallel::cores()))
            .map_err(|e| e.to_string())?;
        model.set_kernels(self.model.kernels());
        self.model = model;
        Ok(())
    }

    fn take_metrics(&mut self) -> Vec<(String, f64)> {
        let now = self.profile;
        let before = std::mem::replace(&mut self.reported, now);
        let mut out = vec![
            (
                "time/model_train_s".to_string(),
                (now.model_train - before.model_train).as_secs_f64(),
            ),
            (
                "time/rollout_s".to_string(),
                (now.rollout - before.rollout).as_secs_f64(),
            ),
            (
                "model/rows_generated".to_string(),
                (now.rows_generated - before.rows_generated) as f64,
            ),
        ];
        let (loss_sum, trainings) = std::mem::take(&mut self.unreported_loss);
        if trainings > 0 {
            out.push(("losses/model_loss".to_string(), loss_sum / trainings as f64));
        }
        if let Some(q) = self.quality.take() {
            out.extend(q.metrics());
        }
        out
    }

    fn final_checkpoint_metrics(
        &self,
        masac: &Masac,
        episode: u64,
    ) -> Result<Vec<(String, f64)>, String> {
        // The same measurement (streams from seed and episode) that the first learner call of
        // episode `episode` would make, were the run extended.
        Ok(self
            .checkpoint_quality(masac, episode)?
            .map(|q| q.metrics())
            .unwrap_or_default())
    }
}

impl Mambpo {
    /// The R² measurement of the checkpoint after `episode` episodes, if that is a checkpoint
    /// and measurements are on (`r2_episodes > 0`).
    fn checkpoint_quality(
        &self,
        masac: &Masac,
        episode: u64,
    ) -> Result<Option<ModelQualityReport>, String> {
        if self.settings.r2_episodes == 0 || !episode.is_multiple_of(self.settings.checkpoint_every)
        {
            return Ok(None);
        }
        self.measure_quality(masac, episode)
            .map(Some)
            .map_err(|e| e.to_string())
    }

    /// The SPEC §8 one-step R² of the current model and actors, at the checkpoint after
    /// `episode` training episodes. Its streams are derived from (seed, episode) alone, so the
    /// measurement does not disturb training and is the same on a resumed run.
    pub fn measure_quality(
        &self,
        masac: &Masac,
        episode: u64,
    ) -> Result<ModelQualityReport, ModelError> {
        let eval_seed = splitmix64(self.settings.seed ^ 0x0052_325F_4556_414C);
        let mut rng = row_rng(eval_seed, episode as usize);
        let samples = one_step_samples(
            &self.model,
            masac,
            self.settings.world,
            self.settings.r2_episodes,
            eval_seed,
            &mut rng,
        )?;
        Ok(samples.quality())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::buffer::{sample_batch, Needs};
    use crate::config::ScenarioName;
    use crate::rng::{stream_rng, Stream};
    use std::sync::Mutex;

    const OBS: usize = 16; // simple_tag_coop per-agent observation
    /// The preset's team size.
    const N_AGENTS: usize = 3;

    fn small_config() -> TrainConfig {
        TrainConfig {
            scenario: ScenarioName::SimpleTagCoop,
            algo: crate::config::Algo::Mambpo,
            grad_steps: 2,
            batch_size: 32,
            real_rows: 5,
            actor_hidden: 16,
            critic_hidden: 16,
            model_hidden: 16,
            model_ensemble: 4,
            model_rollouts_per_grad_step: 40,
            model_train_steps: 3,
            model_batch_size: 16,
            model_r2_episodes: 4,
            threads: 1,
            ..TrainConfig::default()
        }
    }

    fn dims() -> RowDims {
        RowDims {
            obs: OBS * N_AGENTS,
            act: ACT_DIM * N_AGENTS,
        }
    }

    /// A real buffer of `n` rows whose values tag the row: obs = row + k/100, reward = row.
    fn real_buffer(n: usize) -> ReplayBuffer {
        let d = dims();
        let mut buf = ReplayBuffer::new(d, n);
        for r in 0..n {
            let obs: Vec<f32> = (0..d.obs)
                .map(|k| (r as f32 + k as f32 / 100.0) * 0.01)
                .collect();
            let act: Vec<f32> = (0..d.act)
                .map(|k| ((r + k) % 7) as f32 / 7.0 - 0.5)
                .collect();
            let next: Vec<f32> = obs.iter().map(|o| o + 0.05).collect();
            buf.push(&obs, &act, r as f32, &next, 0.0);
        }
        buf
    }

    fn setup(cfg: &TrainConfig) -> (Mambpo, Masac) {
        let masac = Masac::new(cfg, N_AGENTS, OBS, &mut stream_rng(1, Stream::Init));
        let hook = Mambpo::new(
            MambpoSettings::from_config(cfg),
            OBS,
            &mut stream_rng(2, Stream::Init),
        )
        .unwrap();
        (hook, masac)
    }

    /// A source that records which rows the batch sampling asks for (in order on one thread).
    struct Recording {
        len: usize,
        asked: Mutex<Vec<usize>>,
        inner: ReplayBuffer,
    }

    impl TransitionSource for Recording {
        fn len(&self) -> usize {
            self.len
        }
        fn copy_row(&self, idx: usize, batch: &mut Batch, row: usize) {
            self.asked.lock().unwrap().push(idx);
            self.inner.copy_row(idx % self.inner.len(), batch, row);
        }
    }

    /// The replayed draws are exactly the indices real gradient steps request.
    #[test]
    fn drawn_indices_match_real_gradient_steps() {
        let cfg = small_config();
        let (_, mut masac) = setup(&cfg);
        let real = real_buffer(70);
        let source = Recording {
            len: 80,
            asked: Mutex::new(Vec::new()),
            inner: real_buffer(80),
        };
        let mut replay = stream_rng(3, Stream::Replay);
        let predicted = drawn_model_indices(
            &replay,
            N_AGENTS,
            2,
            cfg.batch_size,
            cfg.real_rows,
            80,
            real.len(),
        );
        let mut learner = stream_rng(3, Stream::Learner);
        for _ in 0..2 {
            masac
                .gradient_step(&source, &real, &mut replay, &mut learner)
                .unwrap();
        }
        assert_eq!(predicted.len(), 2 * 6 * 27);
        assert_eq!(*source.asked.lock().unwrap(), predicted);
    }

    /// A rollout with shortcut 1 (`chosen`), 2 (`drawn`) and 3 (`critic_only`) on or off.
    fn rollout_with(
        cfg: &TrainConfig,
        (chosen, drawn, critic_only): (bool, bool, bool),
        key: u64,
    ) -> (Mambpo, Rng, ReplayBuffer) {
        let cfg = TrainConfig {
            // The shortcut paths also run on two threads: threads must not change rows either.
            threads: if chosen || drawn { 2 } else { 1 },
            ..cfg.clone()
        };
        let (mut hook, masac) = setup(&cfg);
        hook.settings.chosen_member_only = chosen;
        hook.settings.drawn_rows_only = drawn;
        hook.settings.critic_rows_only = critic_only;
        let real = real_buffer(50);
        let replay = stream_rng(4, Stream::Replay);
        hook.generate_rollouts(&masac, &real, &KeyedRollout(key), &replay, cfg.grad_steps)
            .unwrap();
        (hook, replay, real)
    }

    /// Shortcuts 1 and 2 as given, shortcut 3 off.
    fn rollout(
        cfg: &TrainConfig,
        chosen: bool,
        drawn: bool,
        key: u64,
    ) -> (Mambpo, Rng, ReplayBuffer) {
        rollout_with(cfg, (chosen, drawn, false), key)
    }

    fn assert_rows_close(a: &ModelBuffer, b: &ModelBuffer, logical: usize) {
        let d = dims();
        let mut ba = Batch::new(d, 1);
        let mut bb = Batch::new(d, 1);
        a.copy_row(logical, &mut ba, 0);
        b.copy_row(logical, &mut bb, 0);
        assert_eq!(ba.obs, bb.obs, "start obs of row {logical}");
        assert_eq!(ba.act, bb.act, "actions of row {logical}");
        for (x, y) in ba
            .next_obs
            .iter()
            .zip(&bb.next_obs)
            .chain([(&ba.rew[0], &bb.rew[0])])
        {
            assert!((x - y).abs() < 1e-5, "row {logical}: {x} vs {y}");
        }
    }

    /// Draws every batch of the coming gradient steps from both hooks' B_model with the same
    /// replay stream, batch `b` read as `needs(b)`: the observations and actions must be equal,
    /// and for whole transitions the successors and rewards within 1e-5.
    fn assert_same_batches(
        reference: &Mambpo,
        short: &Mambpo,
        real: &ReplayBuffer,
        cfg: &TrainConfig,
        replay: Rng,
        needs: impl Fn(usize) -> Needs,
    ) {
        let (mut r1, mut r2) = (replay.clone(), replay);
        let mut b1 = Batch::new(dims(), cfg.batch_size);
        let mut b2 = Batch::new(dims(), cfg.batch_size);
        for b in 0..cfg.grad_steps as usize * 2 * N_AGENTS {
            let needs = needs(b);
            sample_batch(
                reference.model_buffer(),
                real,
                cfg.real_rows,
                &mut r1,
                &mut b1,
                needs,
            );
            sample_batch(
                short.model_buffer(),
                real,
                cfg.real_rows,
                &mut r2,
                &mut b2,
                needs,
            );
            assert_eq!(b1.obs, b2.obs, "batch {b}");
            assert_eq!(b1.act, b2.act, "batch {b}");
            if needs == Needs::Transition {
                for (x, y) in b1
                    .next_obs
                    .iter()
                    .zip(&b2.next_obs)
                    .chain(b1.rew.iter().zip(&b2.rew))
                {
                    assert!((x - y).abs() < 1e-5, "batch {b}: {x} vs {y}");
                }
            }
        }
    }

    /// Shortcut 1: evaluating only the chosen member gives the same rows as evaluating all
    /// members and keeping one (same key, so same draws).
    #[test]
    fn chosen_member_only_gives_the_reference_rows() {
        let cfg = small_config();
        let (full, _, _) = rollout(&cfg, false, false, 77);
        let (short, _, _) = rollout(&cfg, true, false, 77);
        assert_eq!(full.model_buffer().generated(), 80);
        assert_eq!(short.model_buffer().generated(), 80);
        for i in 0..80 {
            assert_rows_close(full.model_buffer(), short.model_buffer(), i);
        }
        // The model work differs by the ensemble size: 80·(4 − 1) fewer member evaluations.
        let (f, s) = (full.profile.rollout_flops, short.profile.rollout_flops);
        let row = full.model().forward_flops_per_row() as f64;
        assert_eq!(f - s, 80.0 * 3.0 * row, "full {f} vs chosen-only {s}");
    }

    /// Shortcut 2: generating only the drawn rows yields the same batches as generating all M.
    #[test]
    fn drawn_rows_only_gives_the_reference_batches() {
        let cfg = small_config();
        let (full, replay, real) = rollout(&cfg, true, false, 91);
        let (short, replay2, _) = rollout(&cfg, true, true, 91);
        assert_eq!(replay, replay2);
        let generated = short.model_buffer().generated();
        assert!(
            generated < 80,
            "only drawn rows are generated ({generated})"
        );
        assert_eq!(full.model_buffer().len(), short.model_buffer().len());
        // Every batch of the coming gradient steps is identical, whole transitions included.
        assert_same_batches(&full, &short, &real, &cfg, replay, |_| Needs::Transition);
        assert_eq!(short.model_buffer().misses.load(Ordering::Relaxed), 0);
        // The rows not drawn are absent, and asking for one is recorded as an error.
        let missing = (0..80)
            .find(|&i| short.model_buffer().stored(i).is_none())
            .unwrap();
        short
            .model_buffer()
            .copy_row(missing, &mut Batch::new(dims(), 1), 0);
        assert_eq!(short.model_buffer().misses.load(Ordering::Relaxed), 1);
    }

    /// Shortcut 3: rows that only actor batches draw get (o, a) without the model; every
    /// critic batch is the same as with the model run on all drawn rows, every actor batch has
    /// the same (o, a), and a critic batch asking for an (o, a)-only row is an error.
    #[test]
    fn critic_rows_only_gives_the_reference_batches() {
        let cfg = small_config();
        let (drawn, replay, real) = rollout_with(&cfg, (true, true, false), 93);
        let (short, replay2, _) = rollout_with(&cfg, (true, true, true), 93);
        assert_eq!(replay, replay2);
        let (gd, gs) = (
            drawn.model_buffer().generated(),
            short.model_buffer().generated(),
        );
        assert_eq!(gd, gs, "the same rows are generated");
        let obs_act_only = (0..gs)
            .filter(|&s| short.model_buffer().is_obs_act_only(s))
            .count();
        assert!(
            obs_act_only > 0,
            "some rows are drawn by actor batches only"
        );
        // The model ran on the other rows only.
        let row = short.model().forward_flops_per_row() as f64;
        let (fd, fs) = (drawn.profile.rollout_flops, short.profile.rollout_flops);
        assert_eq!(fd - fs, obs_act_only as f64 * row);
        // Critic batches are identical whole; actor batches in their (o, a).
        assert_same_batches(&drawn, &short, &real, &cfg, replay, |b| {
            if is_critic_draw(b, 1, N_AGENTS) {
                Needs::Transition
            } else {
                Needs::ObsAct
            }
        });
        assert_eq!(short.model_buffer().misses.load(Ordering::Relaxed), 0);
        // An (o, a)-only row: its (o, a) are those of the reference row; a whole-transition
        // copy of it is refused and counted.
        let s = (0..gs)
            .find(|&s| short.model_buffer().is_obs_act_only(s))
            .unwrap();
        let logical = (0..short.model_buffer().len())
            .find(|&i| short.model_buffer().stored(i) == Some(s))
            .unwrap();
        let (mut a, mut c) = (Batch::new(dims(), 1), Batch::new(dims(), 1));
        short.model_buffer().copy_obs_act(logical, &mut a, 0);
        drawn.model_buffer().copy_row(logical, &mut c, 0);
        assert_eq!((a.obs, a.act), (c.obs, c.act));
        assert_eq!(short.model_buffer().misses.load(Ordering::Relaxed), 0);
        short
            .model_buffer()
            .copy_row(logical, &mut Batch::new(dims(), 1), 0);
        assert_eq!(short.model_buffer().misses.load(Ordering::Relaxed), 1);
    }

    /// B_model rows: start obs from B_env, fresh actions in (−1, 1), done 0, replaced per call;
    /// the batches hold batch − real_rows model rows then real_rows real rows.
    #[test]
    fn rollout_buffer_composition() {
        let cfg = small_config();
        let (mut hook, masac) = setup(&cfg);
        let real = real_buffer(50);
        let replay = stream_rng(5, Stream::Replay);
        hook.generate_rollouts(&masac, &real, &KeyedRollout(1), &replay, 2)
            .unwrap();
        let d = dims();
        let stored = hook.model_buffer().storage();
        let starts: Vec<Vec<f32>> = (0..50).map(|i| real.obs_row(i).to_vec()).collect();
        let mut row = Batch::new(d, 1);
        for s in 0..stored.len() {
            stored.copy_row(s, &mut row, 0);
            assert!(starts.contains(&row.obs), "start row {s} comes from B_env");
            assert!(row.act.iter().all(|a| a.abs() < 1.0));
            assert_eq!(row.done[0], 0.0);
            // The model's prediction, not the stored successor (+0.05) or reward (row index);
            // a row for actor batches only has none.
            if hook.model_buffer().is_obs_act_only(s) {
                assert!(row.next_obs.iter().all(|x| x.is_nan()) && row.rew[0].is_nan());
            } else {
                assert!(row.next_obs.iter().all(|x| x.is_finite()));
            }
        }
        let first: Vec<f32> = stored.obs_row(0).to_vec();
        let mut batch = Batch::new(d, cfg.batch_size);
        let mut r = replay.clone();
        sample_batch(
            hook.model_buffer(),
            &real,
            cfg.real_rows,
            &mut r,
            &mut batch,
            Needs::Transition,
        );
        for i in 0..cfg.batch_size {
            let is_real = (0..50).any(|j| {
                let mut b = Batch::new(d, 1);
                real.copy_row(j, &mut b, 0);
                b.next_obs == batch.next_obs[i * d.obs..(i + 1) * d.obs] && b.rew[0] == batch.rew[i]
            });
            assert_eq!(is_real, i >= cfg.batch_size - cfg.real_rows, "row {i}");
        }
        // A new call replaces B_model (new key: new rows), same logical size.
        hook.generate_rollouts(&masac, &real, &KeyedRollout(2), &replay, 2)
            .unwrap();
        assert_eq!(hook.model_buffer().len(), 80);
        let mut b = Batch::new(d, 1);
        hook.model_buffer().storage().copy_row(0, &mut b, 0);
        assert!(b.obs != first || b.next_obs != row.next_obs);
    }

    #[test]
    fn training_schedule_follows_the_spec() {
        let cfg = TrainConfig::default();
        let hook = Mambpo::new(
            MambpoSettings::from_config(&cfg),
            OBS,
            &mut stream_rng(0, Stream::Init),
        )
        .unwrap();
        // 24 rows per episode: k = 250 has 240 rows (no), k = 500 has 480 (yes).
        assert!(!hook.training_due(250, 240));
        assert!(hook.training_due(500, 480));
        assert!(!hook.training_due(501, 480));
        assert!(!hook.training_due(0, 0));
        assert!(hook.training_due(750, 720));
        assert!(!hook.training_due(500, 256));
        assert!(hook.training_due(500, 257));
    }

    /// Rows are drawn uniformly over members, and the sampled successors follow the member's
    /// Gaussian: standardised residuals have mean 0 and variance 1.
    #[test]
    fn rollout_samples_have_the_model_distribution() {
        let cfg = TrainConfig {
            model_rollouts_per_grad_step: 2000,
            grad_steps: 1,
            ..small_config()
        };
        let (mut hook, masac) = setup(&cfg);
        hook.settings.drawn_rows_only = false;
        let real = real_buffer(50);
        hook.generate_rollouts(
            &masac,
            &real,
            &KeyedRollout(5),
            &stream_rng(6, Stream::Replay),
            1,
        )
        .unwrap();
        let n = 2000;
        let mut counts = [0usize; 4];
        let (mut sum, mut sum_sq, mut count) = (0.0f64, 0.0f64, 0usize);
        let d = dims();
        let w = d.obs + d.act;
        let mut b = Batch::new(d, 1);
        for i in 0..n {
            let mut noise = vec![0.0; d.act + d.obs + 1];
            let (_, member) = KeyedRollout(5).draw(i, real.len(), 4, &mut noise);
            counts[member] += 1;
            hook.model_buffer().copy_row(i, &mut b, 0);
            let mut x = b.obs.clone();
            x.extend_from_slice(&b.act);
            assert_eq!(x.len(), w);
            let p = hook.model().predict_member(member, &x, 1).unwrap();
            for k in 0..d.obs {
                let z = (b.next_obs[k] - p.mean[k]) as f64 / (0.5 * p.log_var[k] as f64).exp();
                sum += z;
                sum_sq += z * z;
                count += 1;
            }
        }
        // Each member expects 500 of 2000 (SD ≈ 19).
        assert!(
            counts.iter().all(|&c| (400..600).contains(&c)),
            "{counts:?}"
        );
        let mean = sum / count as f64;
        let var = sum_sq / count as f64 - mean * mean;
        // 96,000 values: SE of the mean 0.0032, of the variance 0.0046.
        assert!(mean.abs() < 0.02, "mean {mean}");
        assert!((var - 1.0).abs() < 0.03, "var {var}");
    }

    /// The checkpoint measurement pools one step of each evaluation episode, is reproducible,
    /// and the true rewards are the tag task's (0, 10, 20 or 30).
    #[test]
    fn quality_measurement_pools_one_step_per_episode() {
        let cfg = small_config();
        let (hook, masac) = setup(&cfg);
        let q = hook.measure_quality(&masac, 250).unwrap();
        assert_eq!(q.samples, 4);
        assert_eq!(q.r2_obs.len(), OBS * N_AGENTS);
        let again = hook.measure_quality(&masac, 250).unwrap();
        assert_eq!(format!("{q:?}"), format!("{again:?}"));
        let samples = one_step_samples(
            hook.model(),
            &masac,
            hook.settings().world,
            6,
            9,
            &mut stream_rng(1, Stream::Model),
        )
        .unwrap();
        assert_eq!(samples.obs_true.len(), 6 * OBS * N_AGENTS);
        assert_eq!(samples.obs_pred.len(), 6 * OBS * N_AGENTS);
        assert!(samples
            .reward_true
            .iter()
            .all(|r| [0.0, 10.0, 20.0, 30.0].contains(r)));
        assert_eq!(samples.reward_pred.len(), 6);
    }

    /// `losses/model_loss` is the mean of the losses of the trainings since the last report,
    /// exactly, however long the run: a run-long sum keeps growing, and the difference of two
    /// such sums rounds (it did in the last bit within these 30 trainings).
    #[test]
    fn model_loss_metric_is_the_mean_of_this_episodes_trainings() {
        let cfg = small_config();
        let (mut hook, _) = setup(&cfg);
        let real = real_buffer(50);
        let mut rng = stream_rng(7, Stream::Model);
        let loss_of = |m: &[(String, f64)]| {
            m.iter()
                .find(|(k, _)| k == "losses/model_loss")
                .map(|(_, v)| *v)
        };
        for _ in 0..30 {
            let mean = hook.train_model(&real, &mut rng).unwrap();
            assert_eq!(loss_of(&hook.take_metrics()), Some(mean));
        }
        let (a, b) = (
            hook.train_model(&real, &mut rng).unwrap(),
            hook.train_model(&real, &mut rng).unwrap(),
        );
        assert_eq!(loss_of(&hook.take_metrics()), Some((a + b) / 2.0));
        assert_eq!(loss_of(&hook.take_metrics()), None, "no training, no loss");
    }

    #[test]
    fn hook_state_round_trips_and_rejects_corruption() {
        let cfg = small_config();
        let (mut hook, _) = setup(&cfg);
        let real = real_buffer(50);
        hook.train_model(&real, &mut stream_rng(7, Stream::Model))
            .unwrap();
        let bytes = hook.save_state();
        let (mut other, _) = setup(&cfg);
        other.load_state(&bytes).unwrap();
        assert_eq!(
            other.model().parameters().unwrap(),
            hook.model().parameters().unwrap()
        );
        assert_eq!(other.model().optimizer_steps(), 3);
        assert!(other.load_state(&bytes[..bytes.len() / 2]).is_err());
        let bigger = TrainConfig {
            model_hidden: 17,
            ..cfg
        };
        let (mut mismatched, _) = setup(&bigger);
        assert!(mismatched.load_state(&bytes).is_err());
    }
}

use super::*;
use crate::rng::{fill_normal, stream_rng, Stream};

const OBS: usize = 3;
/// The paper's team size.
const N: usize = 3;

fn tiny_config() -> TrainConfig {
    TrainConfig {
        actor_hidden: 5,
        critic_hidden: 6,
        batch_size: 4,
        real_rows: 1,
        ..TrainConfig::default()
    }
}

/// Plain f64 forward of a ReLU MLP (hidden layers 0..2), written independently of `nets`.
fn forward(net: &Net, layers: &[usize], x: &[f64]) -> Vec<f64> {
    let mut h = x.to_vec();
    for (n, &l) in layers.iter().enumerate() {
        let (i, o) = net.shapes[l];
        let (w, b) = net.layer(l);
        let out: Vec<f64> = (0..o)
            .map(|k| b[k] as f64 + (0..i).map(|j| h[j] * w[j * o + k] as f64).sum::<f64>())
            .collect();
        h = if n < 2 {
            out.into_iter().map(|v| v.max(0.0)).collect()
        } else {
            out
        };
    }
    h
}

/// Plain tanh-Gaussian sample: (action, log-prob) from the SPEC §5 formula.
fn plain_policy(actor: &Net, obs: &[f64], eps: [f64; 2]) -> ([f64; 2], f64) {
    let mu = forward(actor, &[0, 1, 2], obs);
    let rho = forward(actor, &[0, 1, 3], obs);
    let mut a = [0.0; 2];
    let mut logp = 0.0;
    for d in 0..2 {
        let ls = rho[d].clamp(-20.0, 2.0);
        let u = mu[d] + ls.exp() * eps[d];
        a[d] = u.tanh();
        logp += -0.5 * eps[d] * eps[d] - ls - 0.5 * (2.0 * std::f64::consts::PI).ln();
        logp -= 2.0 * (2f64.ln() - u - (-2.0 * u).exp().ln_1p());
    }
    (a, logp)
}

/// A learner of `n` agents with random batches and targets that differ from the online
/// networks. The plain-computation tests run for the paper's three agents and for five.
fn filled_learner(n: usize) -> (Masac, TrainConfig) {
    let cfg = tiny_config();
    let mut rng = stream_rng(11, Stream::Init);
    let mut m = Masac::new(&cfg, n, OBS, &mut rng);
    // Make the targets differ from the online networks so the test can tell them apart.
    for a in m.agents.iter_mut() {
        for p in a.actor_target.params.iter_mut() {
            *p *= 0.7;
        }
        for c in a.critic_targets.iter_mut() {
            for p in c.params.iter_mut() {
                *p += 0.05;
            }
        }
        a.log_alpha = -0.4;
    }
    let mut data = stream_rng(12, Stream::Replay);
    for s in m.scratch.iter_mut() {
        for v in s
            .critic_batch
            .obs
            .iter_mut()
            .chain(s.critic_batch.next_obs.iter_mut())
            .chain(s.actor_batch.obs.iter_mut())
        {
            *v = crate::rng::standard_normal(&mut data);
        }
        for v in s
            .critic_batch
            .act
            .iter_mut()
            .chain(s.actor_batch.act.iter_mut())
        {
            *v = crate::rng::standard_normal(&mut data).tanh();
        }
        for (r, v) in s.critic_batch.rew.iter_mut().enumerate() {
            *v = r as f32 - 1.5;
        }
        s.critic_batch.done.fill(0.0);
        fill_normal(&mut data, &mut s.target_eps);
        fill_normal(&mut data, &mut s.actor_eps);
    }
    (m, cfg)
}

#[test]
fn critic_target_matches_plain_computation() {
    for n in [N, 5] {
        critic_target_matches_plain_computation_for(n);
    }
}

fn critic_target_matches_plain_computation_for(n: usize) {
    let (mut m, cfg) = filled_learner(n);
    let rows = cfg.batch_size;
    for i in 0..n {
        let targets: Vec<&Net> = m.agents.iter().map(|a| &a.actor_target).collect();
        let h = m.hyper;
        let agent = m.agents[i].clone();
        let s = &mut m.scratch[i];
        for part in m.halves[i].iter_mut() {
            critic_target_part(
                &h,
                i,
                &targets,
                &agent,
                &s.critic_batch,
                &s.target_eps,
                part,
            );
            s.y[part.start..part.start + part.rows].copy_from_slice(&part.y);
        }
        let s = &m.scratch[i];
        let b = &s.critic_batch;
        for r in 0..rows {
            let next_obs: Vec<f64> = b.next_obs[r * n * OBS..(r + 1) * n * OBS]
                .iter()
                .map(|&v| v as f64)
                .collect();
            let mut joint_act = Vec::new();
            let mut own_logp = 0.0;
            for (j, a) in m.agents.iter().enumerate() {
                let k = (j * rows + r) * 2;
                let eps = [s.target_eps[k] as f64, s.target_eps[k + 1] as f64];
                let own_obs = &next_obs[j * OBS..(j + 1) * OBS];
                let (act, lp) = plain_policy(&a.actor_target, own_obs, eps);
                joint_act.extend_from_slice(&act);
                if j == i {
                    own_logp = lp;
                }
            }
            let x: Vec<f64> = next_obs.iter().copied().chain(joint_act).collect();
            let q1 = forward(&agent.critic_targets[0], &[0, 1, 2], &x)[0];
            let q2 = forward(&agent.critic_targets[1], &[0, 1, 2], &x)[0];
            let alpha = (-0.4f64).exp();
            let y = b.rew[r] as f64 + 0.95 * (q1.min(q2) - alpha * own_logp);
            assert!(
                (s.y[r] as f64 - y).abs() < 1e-4,
                "{n} agents, agent {i} row {r}: {} vs {y}",
                s.y[r]
            );
        }
    }
}

/// The actor loss of agent i with its own action resampled and the others from the batch.
/// Row r of agent i's actor batch in f64: `(Q₁, Q₂, log π)` with `actor` sampling the
/// agent's own action (its noise from the batch's), the other actions from the batch.
fn plain_actor_row(m: &Masac, i: usize, actor: &Net, r: usize) -> (f64, f64, f64) {
    let s = &m.scratch[i];
    let b = &s.actor_batch;
    let n = m.n_agents();
    let obs: Vec<f64> = b.obs[r * n * OBS..(r + 1) * n * OBS]
        .iter()
        .map(|&v| v as f64)
        .collect();
    let eps = [s.actor_eps[2 * r] as f64, s.actor_eps[2 * r + 1] as f64];
    let (a_i, logp) = plain_policy(actor, &obs[i * OBS..(i + 1) * OBS], eps);
    let mut act: Vec<f64> = b.act[r * 2 * n..(r + 1) * 2 * n]
        .iter()
        .map(|&v| v as f64)
        .collect();
    act[2 * i..2 * i + 2].copy_from_slice(&a_i);
    let x: Vec<f64> = obs.into_iter().chain(act).collect();
    let q1 = forward(&m.agents[i].critics[0], &[0, 1, 2], &x)[0];
    let q2 = forward(&m.agents[i].critics[1], &[0, 1, 2], &x)[0];
    (q1, q2, logp)
}

fn plain_actor_loss(m: &Masac, i: usize, actor: &Net) -> f64 {
    let rows = m.scratch[i].actor_batch.rows;
    let alpha = (m.agents[i].log_alpha as f64).exp();
    let total: f64 = (0..rows)
        .map(|r| {
            let (q1, q2, logp) = plain_actor_row(m, i, actor, r);
            alpha * logp - q1.min(q2)
        })
        .sum();
    total / rows as f64
}

/// `Q₁ − Q₂` of agent i on each row of its actor batch, with the policy's own action.
fn critic_gaps(m: &Masac, i: usize) -> Vec<f64> {
    (0..m.scratch[i].actor_batch.rows)
        .map(|r| {
            let (q1, q2, _) = plain_actor_row(m, i, &m.agents[i].actor, r);
            q1 - q2
        })
        .collect()
}

/// The α step split into its two row halves: the mean log π against the plain policy on the
/// agent's own observations, and the first Adam step of log α, which for one parameter is
/// `−lr · g / (|g| + ε)` with `g = −(mean log π + H̄)`.
#[test]
fn alpha_step_matches_plain_computation() {
    for n in [N, 5] {
        alpha_step_matches_plain_computation_for(n);
    }
}

fn alpha_step_matches_plain_computation_for(n: usize) {
    let (mut m, _) = filled_learner(n);
    let h = m.hyper;
    let mut data = stream_rng(13, Stream::Learner);
    let w = n * OBS;
    let alpha_obs: Vec<f32> = (0..h.batch * w)
        .map(|_| crate::rng::standard_normal(&mut data))
        .collect();
    for i in 0..n {
        fill_normal(&mut data, &mut m.scratch[i].alpha_eps);
        let eps = m.scratch[i].alpha_eps.clone();
        let want_mean = (0..h.batch)
            .map(|r| {
                let obs: Vec<f64> = alpha_obs[r * w + i * OBS..r * w + (i + 1) * OBS]
                    .iter()
                    .map(|&v| v as f64)
                    .collect();
                let e = [eps[2 * r] as f64, eps[2 * r + 1] as f64];
                plain_policy(&m.agents[i].actor, &obs, e).1
            })
            .sum::<f64>()
            / h.batch as f64;
        let agent = m.agents[i].clone();
        let halves = &mut m.halves[i];
        for part in halves.iter_mut() {
            alpha_logp_part(&h, i, &alpha_obs, &agent, &eps, part);
        }
        let mean: f64 = halves.iter().map(|p| p.alpha_logp_sum).sum::<f64>() / h.batch as f64;
        assert!(
            (mean - want_mean).abs() < 1e-4,
            "agent {i}: {mean} vs {want_mean}"
        );
        let before = m.agents[i].log_alpha as f64;
        let mut stats = AgentStats::default();
        alpha_step(&h, mean, &mut m.agents[i], &mut stats);
        let g = -(want_mean + h.target_entropy as f64);
        let want = before - h.alpha_opt.lr * g / (g.abs() + 1e-8);
        let got = m.agents[i].log_alpha as f64;
        assert!(
            (got - want).abs() < 1e-6,
            "agent {i}: log α {got} vs {want}"
        );
        assert!(
            (stats.alpha_loss - before * g).abs() < 1e-4,
            "agent {i}: α loss"
        );
        // A second step with another mean log π: unlike the first (which moves by lr
        // whatever |g|), it depends on the two gradients' sizes. PyTorch's Adam by hand,
        // in f64: m = 0.9m + 0.1g, v = 0.999v + 0.001g², θ −= lr·m̂ / (√v̂ + ε).
        // g₂ = −3·g₁: the step is then about −0.49·lr.
        let mean2 = 3.0 * g - h.target_entropy as f64;
        alpha_step(&h, mean2, &mut m.agents[i], &mut stats);
        let g2 = -(mean2 + h.target_entropy as f64);
        let lr = h.alpha_opt.lr;
        let (m1, v1) = (0.1 * g, 0.001 * g * g);
        let (m2, v2) = (0.9 * m1 + 0.1 * g2, 0.999 * v1 + 0.001 * g2 * g2);
        let step2 = lr * (m2 / (1.0 - 0.81)) / ((v2 / (1.0 - 0.999f64.powi(2))).sqrt() + 1e-8);
        let want2 = want - step2;
        let got2 = m.agents[i].log_alpha as f64;
        assert!(
            (got2 - want2).abs() < 1e-6,
            "agent {i}: log α after two steps {got2} vs {want2}"
        );
        // The second step's size is not lr: it carries the gradients' magnitudes.
        assert!((step2.abs() - lr).abs() > 1e-5, "agent {i}: step {step2}");
    }
}

#[test]
fn actor_loss_and_gradient_match_plain_computation() {
    for n in [N, 5] {
        actor_loss_and_gradient_match_plain_computation_for(n);
    }
}

fn actor_loss_and_gradient_match_plain_computation_for(n: usize) {
    let (mut m, _) = filled_learner(n);
    let h = m.hyper;
    for i in 0..n {
        // Each critic's backward pass runs on the rows where it is the minimum: both kinds
        // of row must be present for the test to check that split.
        // Shift critic 1's output bias to the middle of the two gaps around the median,
        // so that it is the minimum on half of the rows and critic 2 on the others.
        let mut gaps = critic_gaps(&m, i);
        gaps.sort_by(f64::total_cmp);
        let mid = (gaps[h.batch / 2 - 1] + gaps[h.batch / 2]) / 2.0;
        let last = m.agents[i].critics[0].params.len() - 1;
        m.agents[i].critics[0].params[last] -= mid as f32;
        let first = critic_gaps(&m, i).iter().filter(|&&g| g <= 0.0).count();
        assert_eq!(first, h.batch / 2, "agent {i}");
        let before = m.agents[i].actor.clone();
        let want = plain_actor_loss(&m, i, &before);
        let agent = m.agents[i].clone();
        let s = &mut m.scratch[i];
        for part in m.halves[i].iter_mut() {
            actor_loss_part(&h, i, &agent, &s.actor_batch, &s.actor_eps, part);
        }
        combine_actor_parts(s, &m.halves[i], h.batch);
        let got = s.actor_out.0 as f64;
        assert!((got - want).abs() < 1e-4, "agent {i}: loss {got} vs {want}");
        let grads = s.actor_grads.clone();
        // The whole-batch gradient against central differences of the plain (f64) loss,
        // for every parameter, each with the step its f32 value really took: within 1e-5
        // of the gradient's largest entry (measured: below 1e-6, f32 rounding and the
        // kernels' fast tanh, exp and softplus; the old bound of 2e-3·(1 + |fd|) accepted
        // 20 % errors on entries near 1e-2). Steps of ±2e-4: at ±1e-3 one row of the
        // five-agent case crosses a ReLU or twin-min kink, which a difference cannot see.
        let fd: Vec<f64> = (0..grads.len())
            .map(|k| {
                let (mut plus, mut minus) = (before.clone(), before.clone());
                plus.params[k] += 2e-4;
                minus.params[k] -= 2e-4;
                let step = plus.params[k] as f64 - minus.params[k] as f64;
                (plain_actor_loss(&m, i, &plus) - plain_actor_loss(&m, i, &minus)) / step
            })
            .collect();
        let scale = fd.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        for (k, (&grad, &d)) in grads.iter().zip(&fd).enumerate() {
            assert!(
                (grad as f64 - d).abs() <= 1e-5 * scale,
                "agent {i} param {k}: {grad} vs {d} (scale {scale})"
            );
        }
    }
}

/// A replay buffer of 8 transitions `(o, a, r, o' = o, done = 0)` of the tests' three agents,
/// each row filled with the constants `(obs, act, reward)` that `row(t)` gives.
fn eight_transitions(row: impl Fn(usize) -> (f32, f32, f32)) -> ReplayBuffer {
    let mut buf = ReplayBuffer::new(RowDims { obs: 9, act: 6 }, 16);
    for t in 0..8 {
        let (obs, act, rew) = row(t);
        let o = [obs; 9];
        buf.push(&o, &[act; 6], rew, &o, 0.0);
    }
    buf
}

/// SPEC §5 step 4: after a gradient step every target network is `(1−τ)θ'_before + τθ_after`
/// of its online network (the soft updates run inside the step's phases, right after each
/// Adam step), and the online networks did change.
#[test]
fn targets_are_polyak_averages_of_the_updated_networks() {
    let cfg = tiny_config();
    let mut rng = stream_rng(5, Stream::Init);
    let buf = eight_transitions(|t| (t as f32 * 0.1 - 0.3, 0.2, t as f32 - 4.0));
    let mut m = Masac::new(&cfg, N, OBS, &mut rng);
    for a in m.agents.iter_mut() {
        // Targets unequal to their online networks, so the average is visible.
        a.actor_target.params.iter_mut().for_each(|p| *p *= 0.5);
        for c in a.critic_targets.iter_mut() {
            c.params.iter_mut().for_each(|p| *p -= 0.1);
        }
    }
    let before: Vec<AgentState> = m.agents.clone();
    let (mut replay, mut noise) = (
        stream_rng(5, Stream::Replay),
        stream_rng(5, Stream::Learner),
    );
    m.gradient_step(&buf, &buf, &mut replay, &mut noise)
        .unwrap();
    let tau = f64::from(cfg.tau);
    let check = |name: &str, old_target: &Net, online_before: &Net, online: &Net, target: &Net| {
        assert_ne!(online.params, online_before.params, "{name}: no update");
        for (k, &t) in target.params.iter().enumerate() {
            let want =
                (1.0 - tau) * f64::from(old_target.params[k]) + tau * f64::from(online.params[k]);
            assert!((f64::from(t) - want).abs() < 1e-6, "{name} parameter {k}");
        }
    };
    for (i, (a, b)) in m.agents.iter().zip(&before).enumerate() {
        check(
            &format!("actor {i}"),
            &b.actor_target,
            &b.actor,
            &a.actor,
            &a.actor_target,
        );
        for c in 0..2 {
            check(
                &format!("critic {c} of {i}"),
                &b.critic_targets[c],
                &b.critics[c],
                &a.critics[c],
                &a.critic_targets[c],
            );
        }
    }
}

#[test]
fn non_finite_weights_stop_the_step_naming_the_network() {
    let cfg = tiny_config();
    let mut rng = stream_rng(3, Stream::Init);
    let buf = eight_transitions(|t| (t as f32 * 0.1, 0.1, -1.0));
    let mut replay = stream_rng(3, Stream::Replay);
    let mut noise = stream_rng(3, Stream::Learner);

    let mut m = Masac::new(&cfg, N, OBS, &mut rng);
    m.gradient_step(&buf, &buf, &mut replay, &mut noise)
        .unwrap();
    m.agents[1].critics[1].params[0] = f32::NAN;
    let err = m
        .gradient_step(&buf, &buf, &mut replay, &mut noise)
        .unwrap_err();
    assert_eq!(err.network, "critic 2 of agent 1");
    assert_eq!(err.grad_step, 1);

    let mut m = Masac::new(&cfg, N, OBS, &mut rng);
    m.agents[2].actor.params[1] = f32::INFINITY;
    let err = m
        .gradient_step(&buf, &buf, &mut replay, &mut noise)
        .unwrap_err();
    assert_eq!(err.network, "actor of agent 2");
    assert!(err.to_string().contains("not finite"), "{err}");
}

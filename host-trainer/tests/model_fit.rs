//! A short fit of the world-model ensemble on a deterministic synthetic system reaches a stated
//! one-step R² (SPEC §8 measure: one random member, *sampled* prediction), measured on what the
//! model has to learn: the change of the observation `o′ − o` (the residual connection gives
//! `o` itself for free, so R² on `o′` is 0.86–0.97 for a model that learned nothing) and the
//! reward.
//!
//! System (joint obs 4, joint action 2, all inputs U(−1, 1)):
//! `o′ = o + 0.8·[a₀, a₁, 2·a₀·a₁, sin(2·o₀)]`, `r = o₀ − 0.5·o₁ + a₀`.
//! Every target (each change and the reward) has variance ≥ 0.21 while the clamp keeps the
//! model's noise σ ≥ 0.082 (variance 0.0067), so a perfect model's sampled R² is about 0.97 on
//! the smallest; the test asks for the thresholds below after 600 steps, and checks that an
//! untrained ensemble is far from them.

use host_trainer::mambpo::model::{ModelConfig, WorldModel};
use host_trainer::mambpo::quality::r_squared;
use host_trainer::rng::{index, standard_normal, stream_rng, unit_f64, Stream};

const OBS: usize = 4;
const ACT: usize = 2;

fn system(rng: &mut host_trainer::rng::Rng, rows: usize) -> (Vec<f32>, Vec<f32>) {
    let mut x = Vec::with_capacity(rows * (OBS + ACT));
    let mut y = Vec::with_capacity(rows * (OBS + 1));
    for _ in 0..rows {
        let v: Vec<f64> = (0..OBS + ACT).map(|_| 2.0 * unit_f64(rng) - 1.0).collect();
        let (o, a) = (&v[..OBS], &v[OBS..]);
        let delta = [a[0], a[1], 2.0 * a[0] * a[1], (2.0 * o[0]).sin()];
        x.extend(v.iter().map(|&z| z as f32));
        y.extend((0..OBS).map(|k| (o[k] + 0.8 * delta[k]) as f32));
        y.push((o[0] - 0.5 * o[1] + a[0]) as f32);
    }
    (x, y)
}

/// One-step R² of every target dimension (the observation changes, then the reward): sampled
/// and mean predictions of one random member per held-out row.
fn r2_of_changes(model: &WorldModel, rng: &mut host_trainer::rng::Rng) -> Vec<(f64, f64)> {
    let n = 1000;
    let (x, y) = system(rng, n);
    let d = OBS + 1;
    let w = OBS + ACT;
    // Subtracting o (the first OBS inputs of the row) turns next observations into changes.
    let minus_o = |r: usize, k: usize, v: f64| {
        if k < OBS {
            v - x[r * w + k] as f64
        } else {
            v
        }
    };
    let (mut sampled, mut mean) = (vec![0.0f64; n * d], vec![0.0f64; n * d]);
    for r in 0..n {
        let member = index(rng, model.members());
        let p = model
            .predict_member(member, &x[r * w..(r + 1) * w], 1)
            .unwrap();
        for k in 0..d {
            mean[r * d + k] = minus_o(r, k, p.mean[k] as f64);
            let s = p.mean[k] + (0.5 * p.log_var[k]).exp() * standard_normal(rng);
            sampled[r * d + k] = minus_o(r, k, s as f64);
        }
    }
    (0..d)
        .map(|k| {
            let col = |v: &[f64]| (0..n).map(|r| v[r * d + k]).collect::<Vec<_>>();
            let truth: Vec<f64> = (0..n).map(|r| minus_o(r, k, y[r * d + k] as f64)).collect();
            (
                r_squared(&col(&sampled), &truth),
                r_squared(&col(&mean), &truth),
            )
        })
        .collect()
}

#[test]
fn short_fit_reaches_the_stated_r2() {
    let config = ModelConfig {
        members: 3,
        hidden: 64,
        hidden_layers: 2,
        ..ModelConfig::default()
    };
    let mut rng = stream_rng(42, Stream::Model);
    let mut model = WorldModel::new(OBS, ACT, config, &mut rng).unwrap();
    // Untrained, the ensemble explains none of the changes.
    for (k, (sampled, mean)) in r2_of_changes(&model, &mut rng).into_iter().enumerate() {
        eprintln!("untrained dim {k}: sampled {sampled:.3} mean {mean:.3}");
        assert!(
            sampled < 0.5 && mean < 0.5,
            "dim {k}: untrained R² {sampled} / {mean}"
        );
    }
    for _ in 0..600 {
        let (x, y) = system(&mut rng, 256);
        model.train_step(&x, &y, 256).unwrap();
    }
    for (k, (sampled, mean)) in r2_of_changes(&model, &mut rng).into_iter().enumerate() {
        eprintln!("trained dim {k}: sampled {sampled:.3} mean {mean:.3}");
        assert!(sampled > 0.9, "dim {k}: sampled R² {sampled}");
        assert!(mean > 0.95, "dim {k}: mean R² {mean}");
    }
}

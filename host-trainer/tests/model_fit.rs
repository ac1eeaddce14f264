//! A short fit of the world-model ensemble on a deterministic synthetic system reaches a stated
//! one-step R² (SPEC §8 measure: one random member, *sampled* prediction).
//!
//! System (joint obs 4, joint action 2, all inputs U(−1, 1)):
//! `o' = o + 0.3·[a₀, a₁, a₀·a₁, sin(2·o₀)]`, `r = o₀ − 0.5·o₁ + a₀`.
//! Every target has variance ≥ 0.33 while the clamp keeps the model's noise σ ≥ 0.082
//! (variance 0.0067), so a good fit can reach R² ≈ 0.98; the test asks for 0.9 (sampled) and
//! 0.95 (mean prediction) after 600 steps.

use burn::tensor::Device;
use host_trainer::model::{ModelConfig, WorldModel};
use host_trainer::model_report::r_squared;
use host_trainer::rng::{index, standard_normal, stream_rng, unit_f64, Stream};

const OBS: usize = 4;
const ACT: usize = 2;

fn system(rng: &mut host_trainer::rng::Rng, rows: usize) -> (Vec<f32>, Vec<f32>) {
    let mut x = Vec::with_capacity(rows * (OBS + ACT));
    let mut y = Vec::with_capacity(rows * (OBS + 1));
    for _ in 0..rows {
        let v: Vec<f64> = (0..OBS + ACT).map(|_| 2.0 * unit_f64(rng) - 1.0).collect();
        let (o, a) = (&v[..OBS], &v[OBS..]);
        let delta = [a[0], a[1], a[0] * a[1], (2.0 * o[0]).sin()];
        x.extend(v.iter().map(|&z| z as f32));
        y.extend((0..OBS).map(|k| (o[k] + 0.3 * delta[k]) as f32));
        y.push((o[0] - 0.5 * o[1] + a[0]) as f32);
    }
    (x, y)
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
    let mut model = WorldModel::new(OBS, ACT, config, &mut rng, &Device::flex()).unwrap();
    for _ in 0..600 {
        let (x, y) = system(&mut rng, 256);
        model.train_step(&x, &y, 256).unwrap();
    }
    // Held-out rows, one random member each, sampled and mean predictions.
    let n = 1000;
    let (x, y) = system(&mut rng, n);
    let d = OBS + 1;
    let (mut sampled, mut mean) = (vec![0.0f64; n * d], vec![0.0f64; n * d]);
    for r in 0..n {
        let member = index(&mut rng, 3);
        let p = model
            .predict_member(member, &x[r * 6..(r + 1) * 6], 1)
            .unwrap();
        for k in 0..d {
            mean[r * d + k] = p.mean[k] as f64;
            sampled[r * d + k] =
                (p.mean[k] + (0.5 * p.log_var[k]).exp() * standard_normal(&mut rng)) as f64;
        }
    }
    for k in 0..d {
        let col = |v: &[f64]| (0..n).map(|r| v[r * d + k]).collect::<Vec<_>>();
        let truth: Vec<f64> = (0..n).map(|r| y[r * d + k] as f64).collect();
        let r2_sampled = r_squared(&col(&sampled), &truth);
        let r2_mean = r_squared(&col(&mean), &truth);
        assert!(r2_sampled > 0.9, "dim {k}: sampled R² {r2_sampled}");
        assert!(r2_mean > 0.95, "dim {k}: mean R² {r2_mean}");
    }
}

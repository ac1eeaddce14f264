//! Times the world model's phases (train step, forward on rollout-sized inputs) in isolation.
//! `cargo run --release -p host-trainer --example model_timing` (set `GLIBC_HEAP_DEFAULTS=1` to
//! time it with glibc's default heap policy instead of `host_trainer::kernels::heap`'s; built with
//! `--features burn-oracle`, `MODEL_KERNELS=burn` times burn's kernels instead of the fused ones).
use host_trainer::mambpo::model::{ModelConfig, WorldModel};
#[cfg(feature = "burn-oracle")]
use host_trainer::nn::Kernels;
use rand_core::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;
use std::time::Instant;

fn main() {
    if std::env::var_os("GLIBC_HEAP_DEFAULTS").is_none() {
        host_trainer::kernels::heap::keep_freed_memory();
    }
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
    let mut model = WorldModel::new(48, 6, ModelConfig::default(), &mut rng).unwrap();
    #[cfg(feature = "burn-oracle")]
    if std::env::var("MODEL_KERNELS").as_deref() == Ok("burn") {
        model.set_kernels(Kernels::Burn);
    }
    println!("kernels: {:?}", model.kernels());
    let rows = 512;
    let x: Vec<f32> = (0..rows * 54)
        .map(|i| ((i * 7919) % 1000) as f32 / 1000.0 - 0.5)
        .collect();
    let y: Vec<f32> = (0..rows * 49)
        .map(|i| ((i * 104729) % 1000) as f32 / 1000.0 - 0.5)
        .collect();
    let f = model.forward_flops_per_row() as f64;
    for _ in 0..2 {
        model.train_step(&x, &y, rows).unwrap();
    }
    let n = 10;
    let t = Instant::now();
    for _ in 0..n {
        model.train_step(&x, &y, rows).unwrap();
    }
    let s = t.elapsed().as_secs_f64() / n as f64;
    println!(
        "train step: {:.1} ms, {:.1} GFLOP/s (3x forward)",
        s * 1e3,
        3.0 * f * 512.0 * 10.0 / s / 1e9
    );
    let t = Instant::now();
    for _ in 0..n {
        model.loss(&x, &y, rows).unwrap();
    }
    let s = t.elapsed().as_secs_f64() / n as f64;
    println!(
        "loss (forward all members): {:.1} ms, {:.1} GFLOP/s",
        s * 1e3,
        f * 512.0 * 10.0 / s / 1e9
    );
    let t = Instant::now();
    for _ in 0..n {
        model.loss_gradients(&x, &y, rows).unwrap();
    }
    let s = t.elapsed().as_secs_f64() / n as f64;
    println!(
        "forward + backward (+ host copy of grads): {:.1} ms",
        s * 1e3
    );
    model.set_threads(2).unwrap();
    let t = Instant::now();
    for _ in 0..n {
        model.train_step(&x, &y, rows).unwrap();
    }
    let s = t.elapsed().as_secs_f64() / n as f64;
    println!(
        "train step, 2 threads: {:.1} ms, {:.1} GFLOP/s",
        s * 1e3,
        3.0 * f * 512.0 * 10.0 / s / 1e9
    );
    let big: Vec<f32> = (0..1000 * 54)
        .map(|i| ((i * 7919) % 1000) as f32 / 1000.0 - 0.5)
        .collect();
    let t = Instant::now();
    for m in 0..10 {
        model.predict_member(m, &big, 1000).unwrap();
    }
    let s = t.elapsed().as_secs_f64();
    println!(
        "predict_member x10 (1000 rows each): {:.1} ms, {:.1} GFLOP/s",
        s * 1e3,
        f * 10000.0 / s / 1e9
    );
}

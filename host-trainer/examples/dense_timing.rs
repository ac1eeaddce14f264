//! Times `dense::matmul` on the shapes of one MASAC critic regression and one world-model train
//! step (GFLOP/s per shape), to see which products fall short of the kernels' peak.
//! `cargo run --release -p host-trainer --example dense_timing`
use host_trainer::kernels::dense::{linear_heads, matmul, Stored};
use std::time::Instant;

fn main() {
    use Stored::{AsIs as N, Transposed as T};
    let shapes: &[(&str, usize, usize, usize, Stored, Stored)] = &[
        ("critic fwd L0 x·W0", 256, 54, 256, N, N),
        ("critic fwd L1 h1·W1", 256, 256, 256, N, N),
        ("critic fwd L1, half batch", 128, 256, 256, N, N),
        ("critic dh1, half batch", 128, 256, 256, N, T),
        ("critic fwd head h2·W2", 256, 256, 1, N, N),
        ("critic dW2 h2ᵀ·dq", 256, 256, 1, T, N),
        ("critic dh2 dq·W2ᵀ (k = 1)", 256, 1, 256, N, T),
        ("critic dW1 h1ᵀ·dz2", 256, 256, 256, T, N),
        ("critic dh1 dz2·W1ᵀ", 256, 256, 256, N, T),
        ("critic dW0 xᵀ·dz1", 54, 256, 256, T, N),
        ("actor d_act dh1·W0[a]ᵀ", 256, 256, 2, N, T),
        ("actor head, half batch", 128, 128, 2, N, N),
        ("actor head, rollout block", 512, 128, 2, N, N),
        ("actor dW head h2ᵀ·dμ", 128, 128, 2, T, N),
        ("actor dh2 dμ·Wᵀ", 128, 2, 128, N, T),
        ("critic head, half batch", 128, 256, 1, N, N),
        ("model fwd L0", 512, 54, 200, N, N),
        ("model fwd L1", 512, 200, 200, N, N),
        ("model fwd head", 512, 200, 98, N, N),
        ("model dW1", 200, 512, 200, T, N),
        ("model dh1", 512, 200, 200, N, T),
        ("model dW0", 54, 512, 200, T, N),
        ("model dWh", 200, 512, 98, T, N),
        ("model dh head", 512, 98, 200, N, T),
    ];
    for &(name, m, k, n, sa, sb) in shapes {
        let a: Vec<f32> = (0..m * k).map(|i| (i % 97) as f32 * 0.01).collect();
        let b: Vec<f32> = (0..k * n).map(|i| (i % 89) as f32 * 0.01).collect();
        let mut c = vec![0.0f32; m * n];
        let reps = (2e9 / (2.0 * (m * k * n) as f64)).clamp(10.0, 1e6) as usize;
        for _ in 0..reps / 10 + 1 {
            matmul(&mut c, &a, sa, &b, sb, (m, k, n), false);
        }
        let t = Instant::now();
        for _ in 0..reps {
            matmul(&mut c, &a, sa, &b, sb, (m, k, n), false);
        }
        let s = t.elapsed().as_secs_f64() / reps as f64;
        println!(
            "{name:28} {m:4}x{k:4}x{n:4}: {:8.2} us, {:6.1} GFLOP/s",
            s * 1e6,
            2.0 * (m * k * n) as f64 / s / 1e9
        );
    }
    // The actor's μ and log σ heads in one pass (`dense::linear_heads`), as the rollouts (512
    // rows) and the gradient steps' halves (128 rows) call it.
    for rows in [128usize, 512] {
        let h: Vec<f32> = (0..rows * 128).map(|i| (i % 97) as f32 * 0.01).collect();
        let w: Vec<f32> = (0..128 * 2).map(|i| (i % 89) as f32 * 0.01).collect();
        let b = [0.1f32, 0.2];
        let (mut mu, mut ls) = (vec![0.0f32; rows * 2], vec![0.0f32; rows * 2]);
        let reps = 20_000;
        let t = Instant::now();
        for _ in 0..reps {
            linear_heads((&mut mu, &mut ls), &h, rows, (&w, &b), (&w, &b), 128);
        }
        let s = t.elapsed().as_secs_f64() / reps as f64;
        println!(
            "actor heads (both), linear_heads {rows:4}x 128x   4: {:8.2} us, {:6.1} GFLOP/s",
            s * 1e6,
            2.0 * (rows * 128 * 4) as f64 / s / 1e9
        );
    }
}

//! Times `rng::fill_normal_pairs` on the ~300,000 normals of one MAMBPO rollout, in one call
//! and in rows of 55 (one rollout row's noise).
//! `cargo run --release -p host-trainer --example normal_timing`
use host_trainer::rng::{fill_normal_pairs, stream_rng, Stream};
use std::time::Instant;

fn main() {
    let mut rng = stream_rng(1, Stream::Model);
    let mut out = vec![0.0f32; 300_000];
    for _ in 0..3 {
        let t = Instant::now();
        fill_normal_pairs(&mut rng, &mut out);
        println!(
            "300k normals in one call: {:.2} ms",
            t.elapsed().as_secs_f64() * 1e3
        );
        let t = Instant::now();
        for row in out.chunks_mut(55) {
            fill_normal_pairs(&mut rng, row);
        }
        println!(
            "300k normals in rows of 55: {:.2} ms",
            t.elapsed().as_secs_f64() * 1e3
        );
    }
    // Keeps the values live.
    println!("checksum {}", out.iter().sum::<f32>());
}

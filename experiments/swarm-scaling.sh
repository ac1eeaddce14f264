#!/usr/bin/env bash
# How the cost grows with the swarm: navigation with N = 3, 6 and 12 robots (N landmarks, each
# robot observing its 3 nearest neighbours and 3 nearest landmarks, so the actor's input stays
# 22 wide), against the paper's simple_spread (N = 3, full observation) in the same session.
#
#   experiments/swarm-scaling.sh [OUT_DIR]        # default results/swarm-scaling
#
# Writes OUT_DIR/*.json and *.txt from `host-trainer bench` (MASAC G=1 and MAMBPO G=10, ms per
# env step by phase, GFLOP/s), the world's agent-steps per second
# (firmware-sim/examples/swarm_throughput.rs) and the allocations per gradient step
# (host-trainer/examples/hot_path_allocs.rs). Ratios are only meaningful within one session.
set -euo pipefail
out=${1:-results/swarm-scaling}
ht=${HOST_TRAINER:-target/release/host-trainer}
mkdir -p "$out"
knn() { # N: the --set flags of the k-nearest navigation swarm of N robots
  echo "--set scenario.robots.count=$1 --set scenario.landmarks.count=$1" \
    "--set scenario.observation.mode=\"k_nearest\" --set scenario.observation.robots=3" \
    "--set scenario.observation.landmarks=3"
}
uptime > "$out/load.txt"
echo "== MASAC G=1, 1 thread"
"$ht" bench --scenario simple_spread --threads-list 1 --repeats 3 --measure-episodes 2 \
  --json "$out/masac_spread_paper.json" | tee "$out/masac_spread_paper.txt"
for n in 3 6 12; do
  # shellcheck disable=SC2046
  "$ht" bench --scenario simple_spread $(knn $n) --threads-list 1 --repeats 3 \
    --measure-episodes 2 --json "$out/masac_knn_n$n.json" | tee "$out/masac_knn_n$n.txt"
done
echo "== MAMBPO G=10, 1 thread, default path"
"$ht" bench --algo mambpo --scenario simple_spread --threads 1 --repeats 3 --default-path-only \
  --mambpo-env-steps 3 --json "$out/mambpo_spread_paper.json" | tee "$out/mambpo_spread_paper.txt"
for n in 3 6 12; do
  # shellcheck disable=SC2046
  "$ht" bench --algo mambpo --scenario simple_spread $(knn $n) --threads 1 --repeats 3 \
    --default-path-only --mambpo-env-steps 3 --json "$out/mambpo_knn_n$n.json" \
    | tee "$out/mambpo_knn_n$n.txt"
done
echo "== world throughput"
cargo run --release -q -p firmware-sim --example swarm_throughput -- 200000 5 | tee "$out/world.txt"
echo "== allocations per gradient step"
cargo run --release -q -p host-trainer --example hot_path_allocs | tee "$out/allocations.txt"
uptime >> "$out/load.txt"

#!/usr/bin/env bash
# One-thread benches of every setting the manifests use (MASAC G=1, MASAC G=10, MAMBPO G=10 on
# both tasks), the inputs of `host-trainer sweep MANIFEST --estimate OUT/*.json`.
#
#   experiments/cost-bench.sh [OUT_DIR]      (default results/cost/<commit>)
#
# HT names the trainer binary (default: target/release/host-trainer, built first). Run it on an
# idle machine (stop training runs first); the load average is recorded at start and end.
set -euo pipefail
if [ -z "${HT:-}" ]; then
  cargo build --release -p host-trainer
  HT=target/release/host-trainer
fi
out=${1:-results/cost/$(git rev-parse --short HEAD)}
mkdir -p "$out"
cat /proc/loadavg > "$out/loadavg_start.txt"
for s in simple_spread simple_tag; do
  sc=$s
  [ "$s" = simple_tag ] && sc=simple_tag_coop
  "$HT" bench --algo masac --grad-steps 1 --scenario "$sc" --threads-list 1 --repeats 3 \
    --measure-episodes 4 --json "$out/masac_g1_$s.json" > "$out/masac_g1_$s.log" 2>&1
  "$HT" bench --algo masac --grad-steps 10 --scenario "$sc" --threads-list 1 --repeats 3 \
    --measure-episodes 1 --json "$out/masac_g10_$s.json" > "$out/masac_g10_$s.log" 2>&1
  "$HT" bench --algo mambpo --grad-steps 10 --scenario "$sc" --threads 1 --repeats 3 \
    --default-path-only --json "$out/mambpo_g10_$s.json" > "$out/mambpo_g10_$s.log" 2>&1
done
cat /proc/loadavg > "$out/loadavg_end.txt"
echo "wrote $out; next: host-trainer sweep MANIFEST --jobs 2 --estimate $out/*.json"

#!/usr/bin/env bash
# The authors' PyTorch MAMBPO learner against this trainer, same session, same machine:
# simple_tag_coop, G = 10, M = 20,000, E = 10, at 1 and 2 threads.
#
#   experiments/authors-baseline.sh AUTHORS_DIR [OUT_DIR]
#
# AUTHORS_DIR is a checkout of the authors' public repository danielwillemsen/MAMBPO (not part of
# this project; see experiments/pytorch-reference/authors_bench.py for the files it imports).
# PYTHON_TORCH names a Python with torch (default: python3); HT the trainer binary (default:
# target/release/host-trainer, built first). Run it on an idle machine: stop training runs
# (kill -STOP PID, later kill -CONT PID); the load average is recorded at start and end.
set -euo pipefail
authors=${1:?usage: experiments/authors-baseline.sh AUTHORS_DIR [OUT_DIR]}
out=${2:-results/authors-baseline}
py=${PYTHON_TORCH:-python3}
if [ -z "${HT:-}" ]; then
  cargo build --release -p host-trainer
  HT=target/release/host-trainer
fi
mkdir -p "$out"
cat /proc/loadavg > "$out/loadavg_start.txt"
for t in 1 2; do
  # PASSIVE: OpenMP threads sleep instead of spinning when a core is taken by someone else.
  OMP_WAIT_POLICY=PASSIVE "$py" experiments/pytorch-reference/authors_bench.py \
    --authors-dir "$authors" --threads "$t" --steps 5 --repeats 3 --warmup 2 \
    --json "$out/authors_mambpo_tag_g10_t$t.json" > "$out/authors_mambpo_tag_g10_t$t.txt" 2>&1
done
for t in 1 2; do
  "$HT" bench --algo mambpo --scenario simple_tag_coop --grad-steps 10 --threads "$t" \
    --repeats 3 --json "$out/trainer_mambpo_tag_g10_t$t.json" > "$out/trainer_mambpo_tag_g10_t$t.txt"
done
cat /proc/loadavg > "$out/loadavg_end.txt"

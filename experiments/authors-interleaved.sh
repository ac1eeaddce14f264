#!/usr/bin/env bash
# The authors' PyTorch MAMBPO learner and this trainer, alternated in rounds on the same machine:
# simple_tag_coop, G = 10, M = 20,000, E = 10; each round runs both at 2 threads, then both at
# 1 thread. On a machine whose speed drifts from minute to minute, each ratio compares two
# measurements taken a minute apart, so the drift cancels in the ratio more than in a block of
# runs of one program followed by a block of the other (experiments/authors-baseline.sh).
#
#   experiments/authors-interleaved.sh AUTHORS_DIR [OUT_DIR] [ROUNDS]
#
# PYTHON_TORCH names a Python with torch (default: python3); HT the trainer binary (default:
# target/release/host-trainer, built first); THREADS the thread counts of each round (default:
# "2 1"). Stop training runs first (kill -STOP PID).
set -euo pipefail
authors=${1:?usage: experiments/authors-interleaved.sh AUTHORS_DIR [OUT_DIR] [ROUNDS]}
out=${2:-results/authors-baseline/interleaved}
rounds=${3:-3}
py=${PYTHON_TORCH:-python3}
if [ -z "${HT:-}" ]; then
  cargo build --release -p host-trainer
  HT=target/release/host-trainer
fi
mkdir -p "$out"
threads=${THREADS:-2 1}
for r in $(seq 1 "$rounds"); do
  for t in $threads; do
    cat /proc/loadavg > "$out/loadavg_r${r}_t${t}.txt"
    OMP_WAIT_POLICY=PASSIVE "$py" experiments/pytorch-reference/authors_bench.py \
      --authors-dir "$authors" --threads "$t" --steps 5 --repeats 3 --warmup 2 \
      --json "$out/authors_r${r}_t${t}.json" > "$out/authors_r${r}_t${t}.txt" 2>&1
    "$HT" bench --algo mambpo --scenario simple_tag_coop --grad-steps 10 --threads "$t" \
      --repeats 3 --default-path-only --json "$out/trainer_r${r}_t${t}.json" \
      > "$out/trainer_r${r}_t${t}.txt" 2>&1
    echo "$(date -u +%H:%M:%S) round $r, $t thread(s) done"
  done
done
# The ratio of each pair, and the medians over rounds.
"$py" - "$out" "$rounds" $threads <<'PY'
import json, statistics, sys
out, rounds = sys.argv[1], int(sys.argv[2])
for t in map(int, sys.argv[3:]):
    ratios = []
    for r in range(1, rounds + 1):
        a = json.load(open(f"{out}/authors_r{r}_t{t}.json"))["ms_per_env_step"]
        h = json.load(open(f"{out}/trainer_r{r}_t{t}.json"))["results"][0]["ms_per_env_step"]
        ratios.append(a / h)
        print(f"{t} thread(s), round {r}: authors {a:.1f} ms, trainer {h:.1f} ms, {a / h:.2f}x")
    print(f"{t} thread(s): median ratio {statistics.median(ratios):.2f}x")
# Each program at its faster thread count of the round (the authors' PyTorch code is sometimes
# faster on one thread than on two): the machine-level comparison.
counts = list(map(int, sys.argv[3:]))
if len(counts) > 1:
    best = []
    for r in range(1, rounds + 1):
        a = min(json.load(open(f"{out}/authors_r{r}_t{t}.json"))["ms_per_env_step"] for t in counts)
        h = min(json.load(open(f"{out}/trainer_r{r}_t{t}.json"))["results"][0]["ms_per_env_step"]
                for t in counts)
        best.append(a / h)
        print(f"best thread count of each, round {r}: authors {a:.1f} ms, trainer {h:.1f} ms, {a / h:.2f}x")
    print(f"best thread count of each: median ratio {statistics.median(best):.2f}x")
PY

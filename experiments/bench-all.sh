#!/usr/bin/env bash
# Every trainer throughput figure of the issues, each with its baseline, in one session on an
# otherwise idle machine (stop other jobs first: ratios are only meaningful within one session).
#
#   experiments/bench-all.sh [OUT_DIR]         # default results/bench
#
# Needs a release build (cargo build --release -p host-trainer) and, for the PyTorch baseline,
# torch in a virtual environment:
#   python3 -m venv .venv-torch && .venv-torch/bin/pip install torch numpy
# (PYTHON_TORCH=path/to/python overrides the interpreter; without torch those steps are skipped.)
set -euo pipefail
out=${1:-results/bench}
ht=${HOST_TRAINER:-target/release/host-trainer}
py=${PYTHON_TORCH:-.venv-torch/bin/python}
mkdir -p "$out"
have_torch=0
if "$py" -c "import torch" 2>/dev/null; then have_torch=1; else echo "no torch at $py: skipping the PyTorch baseline"; fi

echo "== 1. MASAC G=1 simple_spread, 1 vs 2 threads (issue #4 target: <= 25 ms on 2 cores)"
"$ht" bench --scenario simple_spread --grad-steps 1 --threads-list 1,2 --repeats 7 \
  --json "$out/masac_spread_g1.json" | tee "$out/masac_spread_g1.txt"

echo "== 2. Do two single-thread jobs scale on this machine's two logical cores?"
"$ht" bench --scenario simple_spread --grad-steps 1 --threads-list 1 --repeats 5 \
  --json "$out/scaling_alone.json" > "$out/scaling_alone.txt"
"$ht" bench --scenario simple_spread --grad-steps 1 --threads-list 1 --repeats 5 \
  --json "$out/scaling_pair_a.json" > "$out/scaling_pair_a.txt" &
"$ht" bench --scenario simple_spread --grad-steps 1 --threads-list 1 --repeats 5 \
  --json "$out/scaling_pair_b.json" > "$out/scaling_pair_b.txt"
wait
grep -h "^threads 1" "$out"/scaling_*.txt

if [ "$have_torch" = 1 ]; then
  echo "== 3. PyTorch baseline, MASAC G=1 simple_spread"
  for t in 2 1; do
    "$py" experiments/pytorch-reference/bench.py --algo masac --scenario spread --grad-steps 1 \
      --threads $t --env-steps 20 --repeats 5 --json "$out/pytorch_masac_spread_g1_t$t.json" | tail -n 2
  done
fi

echo "== 4. MAMBPO simple_tag_coop (G=10, M=20000, E=10), shortcuts on/off, 2 threads"
"$ht" bench --algo mambpo --scenario simple_tag_coop --grad-steps 10 --threads 2 --repeats 3 \
  --mambpo-env-steps 3 --mambpo-train-steps 10 --json "$out/mambpo_tag_g10_t2.json" \
  | tee "$out/mambpo_tag_g10_t2.txt"

if [ "$have_torch" = 1 ]; then
  echo "== 5. PyTorch baseline, MAMBPO simple_tag_coop (reference work: all members on all rows)"
  "$py" experiments/pytorch-reference/bench.py --algo mambpo --scenario tag --grad-steps 10 \
    --threads 2 --env-steps 3 --repeats 3 --model-steps 10 --json "$out/pytorch_mambpo_tag_g10_t2.json" | tail -n 2
fi
echo "results in $out"

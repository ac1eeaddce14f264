#!/usr/bin/env bash
# Short reference runs whose checkpoints and metrics a refactoring must reproduce byte for byte.
#
#   experiments/reference-runs.sh HOST_TRAINER_BINARY OUT_DIR
#
# Three runs, each with a shortened warm-up and 32-row batches, so that learning starts in the
# third episode and every checkpoint after the first holds trained networks:
#   masac-g1-spread   MASAC G=1 on navigation
#   masac-g10-tag     MASAC G=10 on predator-prey
#   mambpo-tag        MAMBPO G=2 on predator-prey, past two model fits and their rollouts
# Then OUT_DIR/digest.txt lists the SHA-256 of every policy checkpoint and of metrics.jsonl
# without its timing tags (charts/steps_per_sec, charts/wall_time, time/*), which differ from
# run to run. Two binaries reproduce each other when their digests are equal:
#   diff OUT_A/digest.txt OUT_B/digest.txt
set -euo pipefail
bin=${1:?usage: experiments/reference-runs.sh HOST_TRAINER_BINARY OUT_DIR}
out=${2:?usage: experiments/reference-runs.sh HOST_TRAINER_BINARY OUT_DIR}
mkdir -p "$out"
rm -rf "$out"/masac-g1-spread "$out"/masac-g10-tag "$out"/mambpo-tag
short="--set warmup_calls=60 --set batch_size=32 --set real_rows=3 --set checkpoint_every=4"
"$bin" train --scenario simple_spread --algo masac --seed 3 --episodes 8 --grad-steps 1 \
  --threads 1 $short --out "$out/masac-g1-spread" > /dev/null
"$bin" train --scenario simple_tag_coop --algo masac --seed 4 --episodes 8 --grad-steps 10 \
  --threads 2 $short --out "$out/masac-g10-tag" > /dev/null
"$bin" train --scenario simple_tag_coop --algo mambpo --seed 5 --episodes 12 --grad-steps 2 \
  --threads 2 $short --set model_train_every=50 --set model_train_steps=5 \
  --set model_batch_size=64 --set model_rollouts_per_grad_step=200 --set model_r2_episodes=8 \
  --out "$out/mambpo-tag" > /dev/null
{
  for run in masac-g1-spread masac-g10-tag mambpo-tag; do
    # (resume.state is left out: it records the run's wall time.)
    for f in "$out/$run"/checkpoints/*.ckpt; do
      echo "$(sha256sum < "$f" | cut -c1-64)  $run/${f#"$out/$run/"}"
    done
    digest=$(python3 -c '
import json, sys
for line in open(sys.argv[1]):
    d = json.loads(line)
    for k in [k for k in d if k.startswith("time/") or k in ("charts/steps_per_sec", "charts/wall_time")]:
        del d[k]
    print(json.dumps(d, sort_keys=True))
' "$out/$run/metrics.jsonl" | sha256sum | cut -c1-64)
    echo "$digest  $run/metrics.jsonl (without timing tags)"
  done
} > "$out/digest.txt"
cat "$out/digest.txt"

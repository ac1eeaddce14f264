#!/usr/bin/env bash
# Evaluates every policy checkpoint of a finished (or interrupted) run, exports the last one,
# runs it on the simulated firmware swarm (same seeds as the trainer's evaluation) and validates
# it, then copies the small, committed part of the run into results/.
#   experiments/finish-run.sh RUN_DIR RESULTS_DIR [EVAL_EPISODES]
set -euo pipefail
run=$1 dest=$2 episodes=${3:-250}
trainer=${HOST_TRAINER:-target/release/host-trainer}
fw=${FIRMWARE_SIM:-target/release/firmware-sim}
scenario=$(sed -n 's/^scenario = "\(.*\)"/\1/p' "$run/config.toml")
# A preset names its scenario; a configured swarm (a [scenario] table) has its world in the
# export's swarm.json, and pictures are drawn for the presets only.
if [ -n "$scenario" ]; then
  world=(--scenario "$scenario" --render "$run/export/render" --render-episodes 3)
else
  world=()
fi
for ckpt in "$run"/checkpoints/ep_*.ckpt; do
  k=$(basename "$ckpt" .ckpt); k=$((10#${k#ep_}))
  [ "$k" -eq 0 ] && continue
  "$trainer" eval "$run" --checkpoint "$k" --episodes "$episodes"
done
"$trainer" export "$run" --checkpoint last --out "$run/export"
"$fw" validate --blobs "$run/export" --trajectories "$run/export/trajectories.json" \
  --out "$run/export/validation.json" > /dev/null
"$fw" run --blobs "$run/export" "${world[@]}" --episodes "$episodes" --seed 1000000 \
  --out "$run/export/firmware_run.json" > /dev/null
"$trainer" plot "$run"
mkdir -p "$dest"
cp -r "$run/config.toml" "$run/metrics.jsonl" "$run/curve.svg" "$run/eval" "$run/export" "$dest/"
echo "finished $run -> $dest"

#!/usr/bin/env bash
# Finishes one run of a Table 1 sweep for results/: exports a checkpoint, validates the export
# in firmware-sim, scores the firmware swarm on the paper's 250 evaluation episodes, plots the
# curve, and copies the run's committed part (config, metrics, evaluations, curve, export).
#
#   experiments/finish-sweep-run.sh RUN_DIR RESULTS_DIR [CHECKPOINT]
#
# CHECKPOINT defaults to `last`. Unlike experiments/finish-run.sh it evaluates nothing: the
# sweep has already evaluated every checkpoint with the run's own pinned build (`--trainer`),
# fixed and fresh episodes, and those files are copied as they are. HOST_TRAINER and
# FIRMWARE_SIM name the binaries (default: this checkout's release builds); they only export,
# validate and plot, which read the checkpoint and do not depend on the training build.
set -euo pipefail
run=${1:?usage: experiments/finish-sweep-run.sh RUN_DIR RESULTS_DIR [CHECKPOINT]}
dest=${2:?usage: experiments/finish-sweep-run.sh RUN_DIR RESULTS_DIR [CHECKPOINT]}
checkpoint=${3:-last}
trainer=${HOST_TRAINER:-target/release/host-trainer}
fw=${FIRMWARE_SIM:-target/release/firmware-sim}
[ -f "$run/config.toml" ] || { echo "error: $run is not a run directory (no config.toml)" >&2; exit 2; }
scenario=$(sed -n 's/^scenario = "\(.*\)"/\1/p' "$run/config.toml")
[ -n "$scenario" ] || { echo "error: $run/config.toml names no preset scenario" >&2; exit 2; }
ls "$run"/eval/ep_*.json > /dev/null 2>&1 || {
  echo "error: $run has no evaluations; run the sweep again to make them" >&2; exit 2; }

rm -rf "$run/export"
"$trainer" export "$run" --checkpoint "$checkpoint" --out "$run/export" > /dev/null
# validate exits non-zero when the export does not reproduce the trainer's actions.
"$fw" validate --blobs "$run/export" --trajectories "$run/export/trajectories.json" \
  > "$run/export/validate.json"
"$fw" run --blobs "$run/export" --scenario "$scenario" --episodes 250 --seed 1000000 \
  --out "$run/export/run_seed1000000.json" > /dev/null
"$trainer" plot "$run" > /dev/null

mkdir -p "$dest"
cp -r "$run/config.toml" "$run/metrics.jsonl" "$run/curve.svg" "$run/eval" "$run/export" "$dest/"
echo "finished $run -> $dest"

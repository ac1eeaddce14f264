#!/usr/bin/env bash
# Issue #21's evidence: MASAC and MAMBPO on a six-robot navigation swarm with the k-nearest
# observation (experiments/scenarios/navigation6-knearest.toml), long enough to show learning
# against the uniform random policy of the warm-up episodes; then each run's last checkpoint is
# evaluated on the paper's protocol (250 fixed episodes) and on 1000 fresh ones.
#
#   experiments/swarm6.sh HOST_TRAINER_BINARY RUNS_DIR      # resumable: rerun to continue
#
# One thread each; the two runs go side by side on a 2-core machine, where MASAC's 1500 episodes
# take about 40 minutes and MAMBPO's (G = 10 gradient steps per env step) about 25 s each, so
# MAMBPO runs 250 episodes (as many gradient steps as MASAC's 1500: 150 learning episodes of 250
# steps against 1400 of 25): its claim is sample efficiency, read against MASAC at the same episode.
# MASAC_EPISODES and MAMBPO_EPISODES override the lengths.
set -euo pipefail
bin=${1:?usage: experiments/swarm6.sh HOST_TRAINER_BINARY RUNS_DIR}
runs=${2:?usage: experiments/swarm6.sh HOST_TRAINER_BINARY RUNS_DIR}
here=$(cd "$(dirname "$0")" && pwd)
scenario="$here/scenarios/navigation6-knearest.toml"
mkdir -p "$runs"
train() { # NAME EPISODES FLAGS...
  local name=$1 episodes=$2
  shift 2
  if [ -f "$runs/$name/resume.state" ]; then
    "$bin" train --out "$runs/$name" --resume --episodes "$episodes" --threads 1
  else
    "$bin" train --out "$runs/$name" --scenario "$scenario" --episodes "$episodes" --seed 1 \
      --threads 1 "$@"
  fi > "$runs/$name.log" 2>&1
  local last
  last=$(ls "$runs/$name/checkpoints" | sed -n 's/^ep_0*\([0-9][0-9]*\)\.ckpt$/\1/p' | sort -n | tail -1)
  "$bin" eval "$runs/$name" --checkpoint "$last" >> "$runs/$name.log"
  "$bin" eval "$runs/$name" --checkpoint "$last" --fresh >> "$runs/$name.log"
}
train swarm6-masac-g1 "${MASAC_EPISODES:-1500}" --algo masac &
train swarm6-mambpo-g10 "${MAMBPO_EPISODES:-250}" --algo mambpo &
wait

#!/usr/bin/env bash
# Two runs at one thread each, side by side, against one run at two threads: which gets more
# env steps per second out of a 2-core machine? For each of MASAC G=1 (navigation), MASAC G=10
# and MAMBPO G=10 (predator-prey), `ROUNDS` rounds of: the setting alone at 1 and 2 threads,
# then two 1-thread benches started together. Stop everything else first (training runs:
# `pkill -STOP -f 'host-trainer train'`, then `-CONT`); the machine must be otherwise idle.
#
#   experiments/side-by-side-bench.sh HOST_TRAINER_BINARY OUT_DIR [ROUNDS]
#
# Writes one `host-trainer bench` JSON and log per measurement into OUT_DIR; read the medians
# with `grep 'ms/env step' OUT_DIR/*.log`.
set -euo pipefail
ht=${1:?usage: side-by-side-bench.sh HOST_TRAINER_BINARY OUT_DIR [ROUNDS]}
out=${2:?usage: side-by-side-bench.sh HOST_TRAINER_BINARY OUT_DIR [ROUNDS]}
rounds=${3:-2}
mkdir -p "$out"

bench() { # NAME ARGS... : one bench, its JSON and log under OUT_DIR
  local name=$1; shift
  "$ht" bench "$@" --repeats 3 --json "$out/$name.json" > "$out/$name.log" 2>&1
}

for round in $(seq 1 "$rounds"); do
  for setting in "masac 1 simple_spread 4" "masac 10 simple_tag_coop 1" "mambpo 10 simple_tag_coop -"; do
    read -r algo g scenario episodes <<< "$setting"
    tag=$algo-g$g-$scenario-r$round
    if [ "$algo" = masac ]; then
      common=(--algo masac --grad-steps "$g" --scenario "$scenario" --measure-episodes "$episodes")
      bench "$tag-alone" "${common[@]}" --threads-list 1,2
      bench "$tag-paira" "${common[@]}" --threads-list 1 &
      bench "$tag-pairb" "${common[@]}" --threads-list 1 &
      wait
    else
      common=(--algo mambpo --grad-steps "$g" --scenario "$scenario" --default-path-only)
      bench "$tag-alone-t1" "${common[@]}" --threads 1
      bench "$tag-alone-t2" "${common[@]}" --threads 2
      bench "$tag-paira" "${common[@]}" --threads 1 &
      bench "$tag-pairb" "${common[@]}" --threads 1 &
      wait
    fi
  done
done
echo "wrote $out"

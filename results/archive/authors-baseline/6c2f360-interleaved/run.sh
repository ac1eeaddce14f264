#!/bin/bash
# Authors' learner and the trainer alternated, 3 rounds, 2 then 1 thread.
cd REPO_DIR
out=OUT_DIR
for r in 1 2 3; do
  for t in 2 1; do
    cat /proc/loadavg > $out/loadavg_r${r}_t${t}.txt
    OMP_WAIT_POLICY=PASSIVE <venv>/bin/python experiments/pytorch-reference/authors_bench.py \
      --authors-dir AUTHORS_DIR --threads $t --steps 5 --repeats 3 --warmup 2 \
      --json $out/authors_r${r}_t${t}.json > $out/authors_r${r}_t${t}.txt 2>&1
    host-trainer bench --algo mambpo --scenario simple_tag_coop --grad-steps 10 --threads $t \
      --repeats 3 --default-path-only --json $out/trainer_r${r}_t${t}.json > $out/trainer_r${r}_t${t}.txt 2>&1
    echo "$(date +%H:%M:%S) round $r threads $t done"
  done
done

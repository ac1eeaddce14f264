#!/bin/bash
# A/B of the subnormal flush on a resumed run: per-episode wall time of episodes 1503.. on a copy of
# runs/masac_g1_tag_s1 at its 1500-episode checkpoint.
set -e
src=SCRATCH_DIR/A
for round in 1 2; do
for cfg in "avx2-ieee:host-trainer-avx2:" "avx512-ieee:host-trainer-new:--keep-subnormals" "avx512-ftz:host-trainer-new:"; do
  name=${cfg%%:*}; rest=${cfg#*:}; bin=${rest%%:*}; flag=${rest#*:}
  d=SCRATCH_DIR/subn_${name}_${round}; rm -rf $d; mkdir -p $d
  cp -r $src/config.toml $src/checkpoints $src/resume.state $d/
  head -n 1500 $src/metrics.jsonl > $d/metrics.jsonl
  timeout 40 $bin $flag train --out $d --resume --episodes 1600 > $d.log 2>&1 || true
  python3 - "$d" "$name" "$round" <<'PY'
import json,sys,statistics
d,name,rnd=sys.argv[1:]
rows=[json.loads(l) for l in open(d+"/metrics.jsonl")]
rows=[r for r in rows if r["episode"]>=1500]
t=[r["charts/wall_time"] for r in rows]
dt=[b-a for a,b in zip(t[2:],t[3:])]
print(f"{name} round {rnd}: {len(dt)} episodes, median {statistics.median(dt)*1000:.0f} ms/episode, load {open('/proc/loadavg').read().split()[0]}")
PY
done; done

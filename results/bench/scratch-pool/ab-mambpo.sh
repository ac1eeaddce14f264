#!/bin/bash
# A/B of two builds on the MAMBPO default path, alternated.
for i in 1 2 3; do for b in base scratch; do for t in 2 1; do
  r=$(host-trainer-$b bench --algo mambpo --scenario simple_tag_coop --grad-steps 10 --threads $t --repeats 3 --default-path-only 2>&1 | grep "^chosen-member")
  echo "$b t$t $r"
done; done; done

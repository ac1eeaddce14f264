#!/usr/bin/env bash
# Runs the actor benchmark (timings + callgrind instruction counts) and writes
# results/bench/policy-core-bench.txt atomically. Usage, from the workspace root:
#   policy-core/benches/run_bench.sh
set -euo pipefail
out=results/bench/policy-core-bench.txt
tmp=$(mktemp results/bench/.policy-core-bench.XXXXXX)
trap 'rm -f "$tmp"' EXIT
mkdir -p results
cargo build --release -p policy-core --example bench_actor
bin=target/release/examples/bench_actor
{
  echo "command: policy-core/benches/run_bench.sh (cargo run --release -p policy-core --example bench_actor)"
  echo "commit: $(git rev-parse HEAD)"
  echo "machine: $(lscpu | sed -n 's/^Model name:[[:space:]]*//p'), $(nproc) cores visible"
  echo "date: $(date -u +%Y-%m-%dT%H:%M:%SZ)"
  echo
  "$bin" --runs 11 --actions 20000
  echo
  echo "callgrind instructions per action (Ir inside the timed loop function / actions):"
  for which in owned view baseline; do
    n=2000
    cg=$(mktemp /tmp/callgrind.XXXXXX)
    valgrind --tool=callgrind --callgrind-out-file="$cg" \
      --toggle-collect="*run_${which}*" "$bin" --only "$which" --actions "$n" >/dev/null 2>&1
    ir=$(callgrind_annotate "$cg" 2>/dev/null | sed -n 's/^ *\([0-9,]*\) .*PROGRAM TOTALS.*/\1/p' | tr -d ,)
    rm -f "$cg"
    echo "  $which: $((ir / n)) instructions/action"
  done
  echo
  echo "same benchmark built with RUSTFLAGS='-C target-cpu=native' (own target dir, so the shared"
  echo "one is not rebuilt); its peak loop uses fused multiply-adds, i.e. measures the FMA peak:"
  native_dir=${TMPDIR:-/tmp}/policy-core-native-target
  CARGO_TARGET_DIR=$native_dir RUSTFLAGS="-C target-cpu=native" \
    cargo build --release -p policy-core --example bench_actor 2>/dev/null
  "$native_dir/release/examples/bench_actor" --runs 11 --actions 20000
} >"$tmp"
mv "$tmp" "$out"
trap - EXIT
cat "$out"

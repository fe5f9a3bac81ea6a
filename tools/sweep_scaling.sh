#!/bin/bash
# The local backend's scaling figure (docs/sweep.md): runs tools/sweep_scaling.json (24 jobs)
# with -j 1 and then -j 2 into fresh directories under OUT, prints both wall times, their ratio,
# and whether the two results.csv agree on every column that is not a timing or host column.
# Usage: tools/sweep_scaling.sh OUT [BIN]   (BIN defaults to build/bin/superodom)
set -euo pipefail
out=${1:?usage: tools/sweep_scaling.sh OUT [BIN]}
bin=${2:-build/bin/superodom}
repo=$(cd "$(dirname "$0")/.." && pwd)
mkdir -p "$out"
declare -A wall
for j in 1 2; do
  rm -rf "$out/j$j"
  start=$(date +%s.%N)
  "$bin" sweep "$repo/tools/sweep_scaling.json" --out "$out/j$j" -j "$j" > "$out/j$j.log" 2>&1
  wall[$j]=$(echo "$(date +%s.%N) - $start" | bc)
  echo "-j $j: wall ${wall[$j]} s (load average $(cut -d' ' -f1-3 /proc/loadavg))"
done
echo "ratio -j 2 / -j 1: $(echo "scale=3; ${wall[2]} / ${wall[1]}" | bc)"
# Columns that legitimately differ between the two runs: wall times, host, and timing_* / real-time.
keep=$(head -1 "$out/j1/results.csv" | tr , '\n' | grep -nvE '^(wall_time_s|simulate_s|host|run_wall_time_s|real_time_factor)$|^timing_' | cut -d: -f1 | paste -sd,)
if cmp -s <(cut -d, -f"$keep" "$out/j1/results.csv") <(cut -d, -f"$keep" "$out/j2/results.csv"); then
  echo "results: identical (every non-timing column of results.csv)"
else
  echo "results: DIFFER"; exit 1
fi

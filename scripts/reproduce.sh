#!/usr/bin/env bash
# Regenerates docs/results.md: every figure on that page, measured from scratch with the CLI and
# the evaluation built into superodom, then written into the page by tools/results_page.py.
#
#   scripts/reproduce.sh [table2|husky|euroc|scanpair|bench|all ...]   (default: all)
#
# Settings (environment): OUT (default out/reproduce), JOBS (sweep workers, default 2),
# SEEDS (Table II seeds, default "1 2 3 4 5"), SUPERODOM_DATA (default ../shared/data),
# PAGE (default docs/results.md), BIN_DIR (default build/bin). Builds the Release tree first if
# build/bin is missing.
# Only the sections named are rewritten on the page; the others stay as they are. An interrupted
# Table II sweep resumes where it stopped when the script is run again with the same OUT.
set -euo pipefail
cd "$(dirname "$0")/.."
repo=$PWD
out=${OUT:-out/reproduce}
jobs=${JOBS:-2}
seeds=${SEEDS:-1 2 3 4 5}
page=${PAGE:-docs/results.md}
export SUPERODOM_DATA="${SUPERODOM_DATA:-$(cd .. && pwd)/shared/data}"
bin=${BIN_DIR:-$repo/build/bin}

all=(table2 husky euroc scanpair bench)
sections=("$@")
[ ${#sections[@]} -eq 0 ] && sections=(all)
if [ "${sections[*]}" = all ]; then sections=("${all[@]}"); fi
for s in "${sections[@]}"; do
  case " ${all[*]} " in *" $s "*) ;; *) echo "reproduce.sh: unknown section '$s' (${all[*]} or all)" >&2; exit 2 ;; esac
done

if [ -z "${BIN_DIR:-}" ] && { [ ! -x "$bin/superodom" ] || [ ! -x "$bin/superodom_bench" ]; }; then
  echo "reproduce.sh: building the Release tree (build/)"
  cmake -S . -B build -DCMAKE_BUILD_TYPE=Release >/dev/null
  cmake --build build -j"$jobs" >/dev/null
fi
commit=$(git rev-parse --short HEAD 2>/dev/null || echo unknown)
if [ -n "$(git status --porcelain --untracked-files=no 2>/dev/null)" ]; then commit="$commit+changes"; fi
cpu=$(sed -n 's/^model name[[:space:]]*: //p' /proc/cpuinfo | head -1)
machine="$(nproc) x ${cpu:-unknown CPU}, $(uname -sr)"

total=${#sections[@]}
n=0
t_all=$(date +%s)
step() {  # progress line: [section k/total] what (elapsed since the start)
  echo "[$n/$total $1 +$(( $(date +%s) - t_all ))s] $2"
}
provenance() {  # OUT/<section>/provenance.json: what the page says about where a table came from
  local command="scripts/reproduce.sh $1"
  if [ "$1" = table2 ] && [ "$seeds" != "1 2 3 4 5" ]; then command="SEEDS='$seeds' $command"; fi
  printf '{"commit": "%s", "machine": "%s", "wall_s": %s, "command": "%s", "load": "%s"}\n' \
    "$commit" "$machine" "$2" "$command" "$3" > "$out/$1/provenance.json"
}

for s in "${sections[@]}"; do
  n=$((n + 1))
  d=$out/$s
  # The sweep resumes an interrupted Table II run in place (it redoes only missing jobs); every
  # other section starts clean. Remove OUT to measure everything afresh (e.g. at a new commit).
  if [ "$s" != table2 ]; then rm -rf "$d"; fi
  mkdir -p "$d"
  t0=$(date +%s)
  load0=$(cut -d' ' -f1 /proc/loadavg)
  case $s in
    table2)
      step table2 "superodom sweep tools/table2.json --seeds $seeds -j $jobs (its own progress below)"
      # shellcheck disable=SC2086
      "$bin/superodom" sweep tools/table2.json --out "$d" -j "$jobs" --seeds $seeds
      ;;
    husky)
      husky=$SUPERODOM_DATA/robot_localization_husky_test1
      step husky "gnss-track (the GPS reference)"
      "$bin/superodom" gnss-track "$husky/test1.bag" --topic /fix --out "$d/gps.tum" > "$d/gnss_track.log"
      step husky "run configs/husky.json"
      "$bin/superodom" run configs/husky.json --out "$d/husky" > "$d/husky.log" 2>&1
      "$bin/superodom" eval --est "$d/husky/keyframes.tum" --gt "$d/gps.tum" --align posyaw \
        --horizontal --max-time-diff 0.1 --json > "$d/husky_eval.json"
      step husky "run configs/husky_gps.json"
      "$bin/superodom" run configs/husky_gps.json --out "$d/husky_gps" > "$d/husky_gps.log" 2>&1
      "$bin/superodom" eval --est "$d/husky_gps/trajectory_enu.tum" --gt "$d/gps.tum" --align none \
        --horizontal --max-time-diff 0.1 --json > "$d/husky_gps_eval.json"
      ;;
    euroc)
      step euroc "run configs/euroc.json"
      "$bin/superodom" run configs/euroc.json --out "$d/euroc" > "$d/euroc.log" 2>&1
      "$bin/superodom" eval --est "$d/euroc/trajectory.tum" \
        --gt "$SUPERODOM_DATA/openvins_euroc_groundtruth/V1_01_easy.txt" --align se3 --json \
        > "$d/euroc_eval.json"
      ;;
    scanpair)
      pair=$SUPERODOM_DATA/small_gicp_scan_pair
      step scanpair "superodom-lidar-align source.ply target.ply"
      "$bin/superodom-lidar-align" "$pair/source.ply" "$pair/target.ply" --init "0.4 0.1 0 0 0 0.01" \
        > "$d/align.txt"
      cp "$pair/T_target_source.txt" "$d/"
      ;;
    bench)
      filter='^BM_(ImuPreintegration|ImuPropagation|WindowSolve|LioScan/.*|OctreeInsertScan|OctreeKnnPass/.*|VioFrame/.*|RosbagSourceHuskyBag|EurocSourceImu|DecodePointCloud2Velodyne|EvalPipeline/.*|(OctreeMapUpdateQuery|KdTreeRebuildQuery)/passes:2/radius_every:16/points:1200/moments:1/sorted:1.*)$'
      step bench "superodom_bench, 5 repetitions (a few minutes)"
      "$bin/superodom_bench" --benchmark_filter="$filter" --benchmark_repetitions=5 \
        --benchmark_report_aggregates_only=true --benchmark_format=json --benchmark_out="$d/bench.json" \
        --benchmark_out_format=json > "$d/bench.log" 2>&1
      ;;
  esac
  provenance "$s" $(( $(date +%s) - t0 )) "$load0 at the start, $(cut -d' ' -f1 /proc/loadavg) at the end"
  python3 tools/results_page.py "$out" "$page" "$s"
  step "$s" "done in $(( $(date +%s) - t0 )) s; $page updated"
done
echo "reproduce.sh: ${sections[*]} regenerated in $page ($(( $(date +%s) - t_all )) s); git diff $page shows what changed"

#!/usr/bin/env bash
# The main job on the bundled default: installs the Debian dependencies, builds, runs the
# default deployment (configs/husky.json: the real Husky drive, IMU + wheel odometry), prints
# its summary, and scores the result against the drive's GPS track (position + yaw alignment).
# Outputs go to out/husky (or the directory given as the first argument).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install_deps.sh
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build build -j"${SUPERODOM_JOBS:-2}" >/dev/null
export SUPERODOM_DATA="${SUPERODOM_DATA:-$(cd .. && pwd)/shared/data}"
out="${1:-out/husky}"
build/bin/superodom run configs/husky.json --out "$out"
build/bin/superodom gnss-track "$SUPERODOM_DATA/robot_localization_husky_test1/test1.bag" \
  --topic /fix --out "$out/gps_track.tum"
echo "accuracy against the GPS track (GPS not fused; its own sigma is about 0.9 m horizontally;"
echo "its altitude wanders by tens of metres, so the comparison is horizontal):"
build/bin/superodom eval --est "$out/keyframes.tum" --gt "$out/gps_track.tum" --align posyaw \
  --horizontal --max-time-diff 0.1 --plot "$out/trajectory.png"

#!/usr/bin/env bash
# The main job on the bundled default: installs the Debian dependencies, builds, runs the
# default deployment (configs/husky.json) and prints its summary. Outputs go to out/husky.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install_deps.sh
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build build -j"${SUPERODOM_JOBS:-2}" >/dev/null
export SUPERODOM_DATA="${SUPERODOM_DATA:-$(cd .. && pwd)/shared/data}"
build/bin/superodom run configs/husky.json --out "${1:-out/husky}"

#!/usr/bin/env bash
# Runs every superodom test on a fresh clone: installs the Debian dependencies, builds, runs
# ctest (unit, integration and the out-of-tree plugin built against the installed SDK).
# Extra arguments go to ctest (e.g. -L unit, -R config, -LE long).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install_deps.sh
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build build -j"${SUPERODOM_JOBS:-2}"
ctest --test-dir build --output-on-failure -j"${SUPERODOM_JOBS:-2}" --timeout 900 "$@"

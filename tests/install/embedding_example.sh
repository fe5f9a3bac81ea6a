#!/usr/bin/env bash
# Usage: embedding_example.sh BUILD_DIR SOURCE_DIR DATA_DIR
# The embedding API as a third party sees it: install superodom into a temporary prefix, build
# examples/embedding against it with find_package(superodom COMPONENTS runtime), run the program
# on the Husky drive's CSV exports, and compare its keyframes with `superodom run` on the bag.
set -euo pipefail
build=$1
src=$2
data=$3/robot_localization_husky_test1
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
prefix=$work/prefix
cmake --install "$build" --prefix "$prefix" >/dev/null
test -f "$prefix/include/superodom/runtime.hpp"
test -f "$prefix/lib/cmake/superodom/superodomConfig.cmake"

cmake -S "$src/examples/embedding" -B "$work/build" \
  -DCMAKE_PREFIX_PATH="$prefix" -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$work/build" 2>&1 | tee "$work/build.log" >/dev/null
if grep -q "warning:" "$work/build.log"; then
  echo "embedding example build has warnings:"; cat "$work/build.log"; exit 1
fi
# Only the runtime's namespace is exported by the library the program links.
leaked=$(nm -D --defined-only "$prefix"/lib/libsuperodom_runtime.so | c++filt | awk '{ $1=""; $2=""; print }' \
  | grep -v 'superodom::runtime::' | grep -v '^ *$' || true)
if [ -n "$leaked" ]; then echo "libsuperodom_runtime.so exports more than superodom::runtime:"; echo "$leaked" | head; exit 1; fi

# The program, run from elsewhere: it finds the installed plugins beside the library.
cd "$work"
SUPERODOM_DATA=$3 "$work/build/husky_csv_odometry" "$src/configs/husky.json" \
  "$data/imu.csv" "$data/wheel_odom.csv" "$work/embedded" | tee "$work/embedded.log"
grep -q "keyframes; outputs in" "$work/embedded.log"
for f in trajectory.tum keyframes.tum keyframes.csv report.json; do test -s "$work/embedded/$f"; done
if ls "$work/embedded" | grep -q '\.tmp'; then echo "temporary files left"; exit 1; fi

# The same drive through `superodom run` on the bag: the CSV export rounds the values to ten
# significant digits, so the two runs are not bit-identical, but their keyframes must agree.
SUPERODOM_DATA=$3 "$prefix/bin/superodom" run "$src/configs/husky.json" --out "$work/replay" --quiet >/dev/null
"$prefix/bin/superodom" eval --est "$work/embedded/keyframes.tum" --gt "$work/replay/keyframes.tum" \
  --align none --json > "$work/ate.json"
cat "$work/ate.json"
python3 - "$work/ate.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
rmse = r["ate"]["translation_m"]["rmse"]
count = r["ate"]["translation_m"]["count"]
print(f"embedded vs replay keyframes: ATE rmse {rmse:.4f} m over {count} keyframes (no alignment)")
assert count > 1000, count
# 5 cm over a 395 s, 359 m drive: the embedded run sees the same data to 1e-10.
assert rmse < 0.05, rmse
PY
echo "embedding example: built against the installed package, ran, agrees with superodom run"

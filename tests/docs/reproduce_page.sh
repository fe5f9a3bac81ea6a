#!/bin/bash
# scripts/reproduce.sh's cheap sections (euroc, scanpair) on a copy of docs/results.md: the
# script runs, fills exactly those sections from what superodom wrote, and leaves the others as
# they were. Usage: reproduce_page.sh BUILD_DIR SOURCE_DIR
set -euo pipefail
build=$1
src=$2
tmp=$(mktemp -d "${TMPDIR:-/tmp}/superodom_reproduce.XXXXXX")
trap 'rm -rf "$tmp"' EXIT
cp "$src/docs/results.md" "$tmp/page.md"
OUT=$tmp/out PAGE=$tmp/page.md BIN_DIR=$build/bin "$src/scripts/reproduce.sh" euroc scanpair > "$tmp/log" 2>&1 ||
  { cat "$tmp/log"; echo "FAIL: reproduce.sh exited non-zero"; exit 1; }
fail() { echo "FAIL: $*"; cat "$tmp/log"; exit 1; }
block() { sed -n "/<!-- begin $1 -->/,/<!-- end $1 -->/p" "$2"; }
# The EuRoC row carries eval's own rmse (mm, 2 decimals) of the run the script made.
rmse=$(python3 -c "import json,sys; print('%.2f' % (1000*json.load(open(sys.argv[1]))['ate']['translation_m']['rmse']))" "$tmp/out/euroc/euroc_eval.json")
block euroc "$tmp/page.md" | grep -q "^| $rmse | " || fail "euroc section does not show eval's rmse $rmse mm"
block scanpair "$tmp/page.md" | grep -qE '^\| [0-9.]+ \| [0-9.]+ \| none \|$' || fail "scanpair row missing"
# Sections not asked for are byte-identical to the committed page.
for s in table2 husky bench; do
  cmp -s <(block $s "$src/docs/results.md") <(block $s "$tmp/page.md") || fail "section $s changed"
done
# A section whose measurements are missing fails with one message and leaves the page untouched.
cp "$tmp/page.md" "$tmp/before.md"
if python3 "$src/tools/results_page.py" "$tmp/out" "$tmp/page.md" husky 2> "$tmp/err"; then
  fail "results_page.py accepted a section with no measurements"
fi
grep -q "section husky" "$tmp/err" || fail "no clear message: $(cat "$tmp/err")"
cmp -s "$tmp/before.md" "$tmp/page.md" || fail "a failed section changed the page"
echo "reproduce_page: ok"

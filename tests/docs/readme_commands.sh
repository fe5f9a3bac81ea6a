#!/usr/bin/env bash
# Runs the hand-run commands of README.md ("Building by hand") against a build tree, as a user
# would paste them after the set-up commands, so that the README cannot rot silently. The first
# ```sh block under that heading is extracted; the lines listed in skip_patterns below are
# skipped; every other line runs, in order, in one bash with `set -e`, from a
# scratch directory that looks like a clone (configs/ and build/ linked in, ../shared linked to
# the data folder beside the source tree). Any failing command fails the test, and so does a
# README whose block no longer has the commands this test expects.
# Usage: readme_commands.sh BUILD_DIR SOURCE_DIR
set -euo pipefail
build=$(cd "$1" && pwd)
src=$(cd "$2" && pwd)
readme="$src/README.md"

block=$(awk '
  /^## / { in_section = ($0 == "## Building by hand") }
  in_section && /^```sh$/ && !done { in_block = 1; next }
  in_block && /^```$/ { in_block = 0; done = 1; next }
  in_block { print }
' "$readme")
if [ -z "$block" ]; then
  echo "readme_commands: no \`\`\`sh block under '## Building by hand' in $readme" >&2
  exit 1
fi

# Lines not run here. Each pattern must match a line of the block, so a README that drops or
# renames one fails here rather than running fewer commands unnoticed.
# - set-up and install: the build tree exists; the install is tests/install's;
# - the Husky drive (run, its GPS track, its eval): 395 s of data, ~30-90 s of replay; the same
#   three commands on the same deployment are tests/cli/test_husky.cpp's, which also bounds the
#   figure. `validate configs/husky.json` (run here) resolves ${SUPERODOM_DATA} and checks that
#   the drive's bag exists, so the README's data setting is still tested.
skip_patterns=('^scripts/install_deps\.sh' '^cmake -S \. -B build' '^cmake --install build'
  '^build/bin/superodom run configs/husky\.json ' '^build/bin/superodom gnss-track .*--out out/run1/'
  '^build/bin/superodom eval --est out/run1/')
for p in "${skip_patterns[@]}"; do
  if ! grep -Eq "$p" <<<"$block"; then
    echo "readme_commands: the README block has no line matching '$p'; update this test" >&2
    exit 1
  fi
done

script=""
count=0
while IFS= read -r line; do
  cmd=${line%%#*}                       # a trailing comment is not part of the command
  cmd=${cmd%"${cmd##*[![:space:]]}"}
  [ -z "$cmd" ] && continue
  skip=0
  for p in "${skip_patterns[@]}"; do
    if grep -Eq "$p" <<<"$cmd"; then skip=1; fi
  done
  [ "$skip" = 1 ] && continue
  script+="echo '+ ${cmd//\'/\'\\\'\'}'"$'\n'"$cmd"$'\n'
  count=$((count + 1))
done <<<"$block"
if [ "$count" -lt 5 ]; then
  echo "readme_commands: only $count commands left to run in the README block" >&2
  exit 1
fi

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
mkdir "$work/clone"
ln -s "$src/configs" "$work/clone/configs"
ln -s "$build" "$work/clone/build"
if [ -e "$src/../shared" ]; then
  ln -s "$(cd "$src/.." && pwd)/shared" "$work/shared"
fi
cd "$work/clone"
env -u SUPERODOM_DATA -u SUPERODOM_PLUGIN_PATH bash -euo pipefail -c "$script"
echo "readme_commands: $count README commands ran"

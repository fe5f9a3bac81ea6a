#!/usr/bin/env bash
# Usage: third_party_plugin.sh BUILD_DIR SOURCE_DIR
set -euo pipefail
build=$1
src=$2
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
prefix=$work/prefix
cmake --install "$build" --prefix "$prefix" >/dev/null
test -x "$prefix/bin/superodom"
test -x "$prefix/bin/superodom-plugin-process"  # out-of-process plugins (plugin-check)
test -f "$prefix/include/superodom/plugin_abi.h"
test -f "$prefix/lib/cmake/superodom_sdk/superodom_sdkConfig.cmake"

# The example plugin, as its author would build it.
cmake -S "$src/examples/third_party_plugin" -B "$work/build" \
  -DCMAKE_PREFIX_PATH="$prefix" -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$work/build" 2>&1 | tee "$work/build.log" >/dev/null
if grep -q "warning:" "$work/build.log"; then
  echo "example plugin build has warnings:"; cat "$work/build.log"; exit 1
fi
cmake --install "$work/build" --prefix "$work/plugin_prefix" >/dev/null
plugin_dir=$work/plugin_prefix/lib/superodom/plugins
test -f "$plugin_dir/libsuperodom_zupt.so"

# Only the entry symbol is exported.
exported=$(nm -D --defined-only "$plugin_dir/libsuperodom_zupt.so" | awk '$2 ~ /[TD]/ {print $3}' | grep -v '^_' || true)
if [ "$exported" != "superodom_plugin_entry" ]; then
  echo "unexpected exported symbols: $exported"; exit 1
fi

# The installed CLI finds its own in-tree plugins with no configuration, and the third-party
# one through SUPERODOM_PLUGIN_PATH.
SUPERODOM_PLUGIN_PATH=$plugin_dir "$prefix/bin/superodom" plugins > "$work/plugins.txt"
cat "$work/plugins.txt"
grep -q "^zupt " "$work/plugins.txt"
SUPERODOM_PLUGIN_PATH=$plugin_dir "$prefix/bin/superodom" plugin-check zupt \
  --params '{"threshold": 1e9}'
echo "third-party plugin: built against the installed SDK, listed and checked by the installed CLI"

#!/usr/bin/env bash
# Runs `superodom ros` on a simulated LiDAR bag (`superodom simulate`, courtyard) with rviz
# (configs/rviz/superodom.rviz) under Xvfb, and saves a screenshot of the rviz window.
#
#   scripts/rviz_screenshot.sh [OUT.png]        default docs/live_rviz.png
#
# Environment: BUILD (build directory, default build), SECONDS_PLAYED (default 30), SCENARIO
# (default courtyard). Needs the Debian packages rviz, xvfb and imagemagick besides what
# scripts/install_deps.sh installs. Everything runs on a private ROS master on a free loopback
# port, with ROS_HOME in a temporary directory; all of it is stopped on exit.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-docs/live_rviz.png}
BIN=${BUILD:-build}/bin/superodom
SECONDS_PLAYED=${SECONDS_PLAYED:-30}
SCENARIO=${SCENARIO:-courtyard}
PY=/usr/bin/python3
for tool in rviz Xvfb import rosmaster rosbag "$BIN"; do
  command -v "$tool" >/dev/null || {
    echo "rviz_screenshot: '$tool' not found (apt-get install rviz xvfb imagemagick; build first)" >&2
    exit 1
  }
done

TMP=$(mktemp -d)
PIDS=()
cleanup() {
  # Newest first: rviz before the X server, the node before the master.
  for ((i = ${#PIDS[@]} - 1; i >= 0; i--)); do kill -INT "${PIDS[i]}" 2>/dev/null || true; done
  sleep 1
  for p in "${PIDS[@]}"; do kill -KILL "$p" 2>/dev/null || true; done
  wait 2>/dev/null || true
  rm -rf "$TMP"
}
trap cleanup EXIT

PORT=$($PY -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
export ROS_MASTER_URI=http://127.0.0.1:$PORT ROS_IP=127.0.0.1 ROS_HOSTNAME=127.0.0.1
export ROS_HOME=$TMP/ros_home ROS_LOG_DIR=$TMP/log
mkdir -p "$ROS_HOME" "$ROS_LOG_DIR"

echo "rviz_screenshot: simulating $SCENARIO ($SECONDS_PLAYED s, LiDAR + IMU)" >&2
"$BIN" simulate --scenario "$SCENARIO" --duration "$SECONDS_PLAYED" --seed 1 --no-gnss --no-wheel \
  --no-camera --out "$TMP/sim.bag" >/dev/null
# configs/sim_lio.json with its source block swapped for a live one on the same topics.
$PY - "$TMP/live.json" <<'PYEOF'
import json, sys
d = json.load(open("configs/sim_lio.json"))
d["source"] = {"type": "ros", "topics": d["source"]["topics"], "use_sim_time": True}
json.dump(d, open(sys.argv[1], "w"), indent=2)
PYEOF

rosmaster --core -p "$PORT" >"$TMP/master.log" 2>&1 &
PIDS+=($!)
for _ in $(seq 100); do $PY -c "import socket; socket.create_connection(('127.0.0.1', $PORT), 1)" \
  2>/dev/null && break; sleep 0.1; done

"$BIN" ros "$TMP/live.json" --no-output >"$TMP/node.log" 2>&1 &
PIDS+=($!)
for _ in $(seq 300); do grep -q "subscribed to" "$TMP/node.log" && break; sleep 0.1; done
grep -q "subscribed to" "$TMP/node.log" || { cat "$TMP/node.log" >&2; exit 1; }

Xvfb -displayfd 3 -screen 0 1280x800x24 -nolisten tcp 3>"$TMP/display" 2>"$TMP/xvfb.log" &
PIDS+=($!)
for _ in $(seq 100); do [ -s "$TMP/display" ] && break; sleep 0.1; done
export DISPLAY=:$(cat "$TMP/display")
# rviz starts after the node, which has set /use_sim_time: rviz follows the bag's /clock too.
rviz -d configs/rviz/superodom.rviz >"$TMP/rviz.log" 2>&1 &
PIDS+=($!)
sleep 5

echo "rviz_screenshot: playing the bag at 1x" >&2
rosbag play --clock -q --wait-for-subscribers "$TMP/sim.bag" --topics /imu/data /velodyne_points
sleep 2
mkdir -p "$(dirname "$OUT")"
import -window root "$TMP/shot.png"
convert "$TMP/shot.png" -colors 192 "PNG8:$OUT"  # a palette image: a third of the size
echo "rviz_screenshot: wrote $OUT" >&2

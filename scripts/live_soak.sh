#!/usr/bin/env bash
# Memory and latency of `superodom ros` over a long live run: simulates a bag of DURATION
# seconds (default 660) for the deployment CONFIG (default sim_lio: IMU + LiDAR; sim_wheel: IMU
# + wheels), plays it at RATE (default 1) into the node on a private ROS master (free loopback
# port), samples the node's VmRSS from /proc/PID/status every 10 s, and prints the samples and
# the node's report.json "live" section.
#
#   scripts/live_soak.sh OUT_DIR   (BUILD=build CONFIG=sim_lio DURATION=660 RATE=1 SCENARIO=courtyard)
# BAG=FILE plays an existing bag instead of simulating one.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:?usage: scripts/live_soak.sh OUT_DIR}
BIN=${BUILD:-build}/bin/superodom
DURATION=${DURATION:-660}
RATE=${RATE:-1}
SCENARIO=${SCENARIO:-courtyard}
CONFIG=${CONFIG:-sim_lio}
case "$CONFIG" in
  sim_lio) SIMFLAGS="--no-gnss --no-wheel --no-camera" ;;
  sim_wheel) SIMFLAGS="--no-gnss --no-lidar --no-camera" ;;
  *) echo "live_soak: CONFIG must be sim_lio or sim_wheel" >&2; exit 1 ;;
esac
PY=/usr/bin/python3
mkdir -p "$OUT"
TMP=$(mktemp -d)
PIDS=()
cleanup() {
  for p in "${PIDS[@]}"; do kill -KILL "$p" 2>/dev/null || true; done
  rm -rf "$TMP"
}
trap cleanup EXIT
PORT=$($PY -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
export ROS_MASTER_URI=http://127.0.0.1:$PORT ROS_IP=127.0.0.1 ROS_HOSTNAME=127.0.0.1
export ROS_HOME=$TMP/ros_home ROS_LOG_DIR=$TMP/log
mkdir -p "$ROS_HOME" "$ROS_LOG_DIR"

BAG=${BAG:-}
if [ -z "$BAG" ]; then
  BAG=$TMP/sim.bag
  # shellcheck disable=SC2086
  "$BIN" simulate --scenario "$SCENARIO" --duration "$DURATION" --seed 1 $SIMFLAGS \
    --out "$BAG" >/dev/null
fi
# configs/$CONFIG.json with its source block swapped for a live one on the same topics.
TOPICS=$($PY - "configs/$CONFIG.json" "$TMP/live.json" <<'PYEOF'
import json, sys
d = json.load(open(sys.argv[1]))
d["source"] = {"type": "ros", "topics": d["source"]["topics"], "use_sim_time": True}
json.dump(d, open(sys.argv[2], "w"), indent=2)
print(" ".join(d["source"]["topics"]))
PYEOF
)
rosmaster --core -p "$PORT" >"$TMP/master.log" 2>&1 &
PIDS+=($!)
for _ in $(seq 100); do $PY -c "import socket; socket.create_connection(('127.0.0.1', $PORT), 1)" \
  2>/dev/null && break; sleep 0.1; done
"$BIN" ros "$TMP/live.json" --out "$OUT/live" >"$OUT/node.log" 2>&1 &
NODE=$!
PIDS+=($NODE)
for _ in $(seq 300); do grep -q "subscribed to" "$OUT/node.log" && break; sleep 0.1; done
# shellcheck disable=SC2086
rosbag play --clock -q --wait-for-subscribers -r "$RATE" "$BAG" --topics $TOPICS \
  >"$OUT/play.log" 2>&1 &
PLAY=$!
PIDS+=($PLAY)
T0=$(date +%s)
echo "elapsed_s,vmrss_kb" >"$OUT/rss.csv"
while kill -0 "$PLAY" 2>/dev/null; do
  echo "$(( $(date +%s) - T0 )),$(awk '/VmRSS/ {print $2}' /proc/$NODE/status)" >>"$OUT/rss.csv"
  sleep 10
done
kill -INT "$NODE"
wait "$NODE"
cat "$OUT/rss.csv"
$PY -c "import json; print(json.dumps(json.load(open('$OUT/live/report.json'))['live'], indent=1))" \
  | head -40

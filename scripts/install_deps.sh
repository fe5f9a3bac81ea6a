#!/usr/bin/env bash
# Installs every build and test dependency of superodom from Debian packages.
# Idempotent: does nothing (fast) when everything is already installed.
set -euo pipefail
PACKAGES=(
  build-essential cmake pkg-config git
  libeigen3-dev libceres-dev libpcl-dev libopencv-dev libboost-dev libboost-filesystem-dev
  nlohmann-json3-dev libspdlog-dev libcli11-dev libgeographiclib-dev zlib1g-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  librosbag-storage-dev librcpputils-dev librcutils-dev libsensor-msgs-dev libnav-msgs-dev
  libgeometry-msgs-dev python3-rosbag python3-numpy python3-scipy
  slurm-wlm munge
  cyclonedds-dev cyclonedds-tools libsqlite3-dev
  libroscpp-dev libtf2-ros-dev libtopic-tools-dev libdiagnostic-msgs-dev libtf2-msgs-dev
  libros-rosgraph-msgs-dev python3-rosmaster python3-rostopic python3-rospy python3-sensor-msgs
  python3-nav-msgs python3-geometry-msgs python3-diagnostic-msgs python3-tf2-msgs
  libzstd-dev liblz4-dev libsqlite3-dev zlib1g-dev libyaml-cpp-dev
)
missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  exit 0
fi
echo "superodom: installing ${#missing[@]} Debian packages: ${missing[*]}" >&2
SUDO=""
if [ "$(id -u)" != "0" ]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null

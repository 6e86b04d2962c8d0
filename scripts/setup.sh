#!/usr/bin/env bash
# Create .venv and install deconav with its test and benchmark extras. Idempotent.
# torch is installed first from the pinned CPU build (no GPU is needed anywhere).
set -euo pipefail
cd "$(dirname "$0")/.."
# ROS 1 from Debian for `deconav ros-node` / `ros-sim` and their tests; the venv reaches these
# system packages through deconav.deploy.ros.import_rospy (docs/deploy.md). Skipped where they
# are installed already or apt-get is missing (not Debian).
ROS_PKGS="ros-core python3-rospy python3-sensor-msgs python3-nav-msgs python3-geometry-msgs python3-tf2-msgs python3-rosgraph-msgs"
# shellcheck disable=SC2086
if command -v apt-get >/dev/null && ! dpkg -s $ROS_PKGS >/dev/null 2>&1; then
    SUDO=$([ "$(id -u)" = 0 ] || echo sudo)
    $SUDO apt-get update -q
    $SUDO env DEBIAN_FRONTEND=noninteractive apt-get install -y -q $ROS_PKGS
fi
PY=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PY" -m venv .venv
. .venv/bin/activate
python -m pip install -q --upgrade pip
python -c "import torch" 2>/dev/null || python -m pip install -q "torch==2.13.0"
python -m pip install -q -e ".[dev,bench]"
# Compile the numba kernels once into their on-disk cache (about 1.5 min the first time, a few
# seconds afterwards), so the first command and the test workers start warm.
python -m deconav.precompile

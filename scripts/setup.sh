#!/usr/bin/env bash
# Create .venv and install deconav with its test and benchmark extras. Idempotent.
# torch is installed first from the pinned CPU build (no GPU is needed anywhere).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PY" -m venv .venv
. .venv/bin/activate
python -m pip install -q --upgrade pip
python -c "import torch" 2>/dev/null || python -m pip install -q "torch==2.13.0"
python -m pip install -q -e ".[dev,bench]"
# Compile the numba kernels once into their on-disk cache (about 1.5 min the first time, a few
# seconds afterwards), so the first command and the test workers start warm.
python -m deconav.precompile

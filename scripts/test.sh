#!/usr/bin/env bash
# Set up (if needed) and run the whole test suite, slow tests included, plus the linter.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
. .venv/bin/activate
ruff check .
ruff format --check .
python -m pytest -q -n 2 --durations=15 "$@"

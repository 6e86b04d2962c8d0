#!/usr/bin/env bash
# Set up (if needed) and run the main job: one episode on the default scenario, drawn to a GIF.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
. .venv/bin/activate
mkdir -p out
deconav scenarios
deconav render env1-static goal-seeker --out out/env1-static.gif
deconav render env2-dynamic goal-seeker --out out/env2-dynamic.png --seed 3
echo "wrote out/env1-static.gif and out/env2-dynamic.png"

#!/usr/bin/env bash
# Set up (if needed) and run the main job: train PPO-S on the default scenario (env1-static),
# evaluate it on 1000 held-out seeded episodes and write out/report.md with a learning curve and a
# GIF of one episode. About a minute of training on a 2-core laptop.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
. .venv/bin/activate
mkdir -p out
deconav train env1-static --algo ppo-s --steps 600000 --seed 0 --out out/env1-static-ppo-s
deconav eval env1-static out/env1-static-ppo-s --episodes 1000 --report out/report.md
deconav render env1-static out/env1-static-ppo-s --out out/env1-static-ppo-s.gif --seed 0
echo "wrote out/report.md (with out/report-curve.png) and out/env1-static-ppo-s.gif"

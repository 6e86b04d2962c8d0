#!/usr/bin/env bash
# Set up (if needed) and run the main job on the default scenario (env1-static):
#  1. the shipped pretrained PPO-S model, evaluated on 1000 held-out seeded episodes, with a GIF
#     of one episode (seconds: a trained robot within a minute of a fresh setup);
#  2. PPO-S trained from scratch (600,000 steps, under a minute on 2 cores), evaluated on the same
#     1000 episodes, written to out/report.md with its learning curve, and its GIF.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
. .venv/bin/activate
mkdir -p out
deconav eval env1-static models/env1-static/ppo-s --episodes 1000 --report out/pretrained-report.md
deconav render env1-static models/env1-static/ppo-s --out out/pretrained-ppo-s.gif --seed 0
deconav train env1-static --algo ppo-s --steps 600000 --seed 0 --out out/env1-static-ppo-s
deconav eval env1-static out/env1-static-ppo-s --episodes 1000 --report out/report.md
deconav render env1-static out/env1-static-ppo-s --out out/env1-static-ppo-s.gif --seed 0
echo "wrote out/pretrained-report.md, out/pretrained-ppo-s.gif (the shipped model) and"
echo "out/report.md (with out/report-curve.png), out/env1-static-ppo-s.gif (trained just now)"

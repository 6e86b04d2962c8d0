"""What training on the lidar tracker's output costs (``obstacle_source: tracker``, docs/deploy.md).

    python benchmarks/tracker_cost.py [--scenario env1-dynamic] [--rounds 5] [--iterations 4]

Short PPO-SCA trainings with the observation of the shipped lookahead model of the scenario
(72 beams, 3 tracks, its lookahead), one with the true disc states and one with the tracker,
alternated in rounds on the same host (it is shared: only ratios mean something). Prints the
median seconds per 1,000 environment steps of the rollouts (simulator + observation + policy)
and of the whole iteration (rollout + update), and their ratios tracker / truth; a JSON line last.
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
import tempfile
from pathlib import Path

from deconav.agents.config import train_config
from deconav.agents.policy import load_policy
from deconav.agents.ppo import train

MODELS = Path(__file__).resolve().parent.parent / "models"
#: Env options of the shipped model that are not its observation's (taken from the command line).
_NOT_OBSERVATION = ("reward", "obstacle_source")


def _seconds_per_kstep(scenario: str, source: str, iterations: int, tmp: Path) -> tuple:
    options = load_policy(MODELS / scenario / "ppo-sca-lookahead").env_options()
    env = {k: v for k, v in options.items() if k not in _NOT_OBSERVATION}
    overrides = {"num_envs": 32, "n_steps": 128, "total_steps": iterations * 32 * 128,
                 "eval_every": 10**9, "eval_episodes": 1, "tensorboard": False,
                 "sim_threads": 1, "obstacle_source": source, **env}  # fmt: skip
    out = tmp / f"{source}-{len(list(tmp.iterdir()))}"
    train(scenario, train_config("ppo-sca", overrides=overrides), out, progress=False)
    with (out / "metrics.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))[1:]  # the first iteration loads kernels and warms up
    steps = 32 * 128 * len(rows) / 1000
    rollout = sum(float(r["rollout_seconds"]) for r in rows)
    update = sum(float(r["update_seconds"]) for r in rows)
    return rollout / steps, (rollout + update) / steps


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="env1-dynamic")
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--iterations", type=int, default=4, help="PPO iterations per training")
    args = p.parse_args()
    times = {"truth": [], "tracker": []}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.rounds):
            for source in times:
                times[source].append(_seconds_per_kstep(args.scenario, source, args.iterations,
                                                        Path(tmp)))  # fmt: skip
    row = {"scenario": args.scenario, "rounds": args.rounds}
    for i, part in enumerate(("rollout", "iteration")):
        for source, t in times.items():
            row[f"{part}_s_per_kstep_{source}"] = round(statistics.median(x[i] for x in t), 4)
        row[f"{part}_ratio"] = round(
            row[f"{part}_s_per_kstep_tracker"] / row[f"{part}_s_per_kstep_truth"], 3
        )
    print(json.dumps(row))


if __name__ == "__main__":
    main()

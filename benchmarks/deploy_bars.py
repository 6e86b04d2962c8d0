"""Issue 24's bars for the sensor-level navigator (docs/deploy.md, docs/benchmarks.md).

    python benchmarks/deploy_bars.py equal [--episodes 200]      same actions as deconav eval
    python benchmarks/deploy_bars.py turtlebot [--episodes 200]  360-ray TurtleBot3 scan
    python benchmarks/deploy_bars.py tracker [--episodes 200]    dynamic models from the scan alone
    python benchmarks/deploy_bars.py latency [--commands 2000]   per-command time, torch vs onnx

Every model under models/ (or those given with --model). Prints one line per model and a JSON
line at the end.
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from deconav.deploy.simfeed import (
    TurtleBotScan,
    drive_episodes,
    sim_obstacles,
    sim_odometry,
    sim_scan,
)
from deconav.envs.core import SUCCESS
from deconav.evaluation.evaluate import evaluate

MODELS = Path(__file__).resolve().parent.parent / "models"


def _models(args, kinds: tuple[str, ...]) -> list[Path]:
    if args.model:
        return [Path(m).resolve() for m in args.model]
    return [p for p in sorted(MODELS.glob("*/*")) if p.parent.name.endswith(kinds)]


def equal(args) -> list[dict]:
    """Navigator fed raw scans/odometry/goals vs eval; track models get what they were trained
    on: the true disc states, or (``obstacle_source: tracker``) the navigator's lidar tracker."""
    rows = []
    for model in _models(args, ("static", "dynamic")):
        t0 = time.perf_counter()
        driven = drive_episodes(str(model), range(args.seed, args.seed + args.episodes))
        ev = evaluate(model.parent.name, str(model), episodes=args.episodes, seed=args.seed)
        row = {
            "model": str(model.relative_to(MODELS.parent)),
            "commands": driven.commands,
            "action_mismatches": driven.mismatches,
            "max_action_diff": driven.max_action_diff,
            "outcome_mismatches": int(np.sum(driven.outcome != ev.episodes.outcome)),
            "success_nav": float(np.mean(driven.outcome == SUCCESS)),
            "success_eval": float(np.mean(ev.episodes.outcome == SUCCESS)),
            "seconds": round(time.perf_counter() - t0, 1),
        }
        print(json.dumps(row), flush=True)
        rows.append(row)
    return rows


def _success_vs_eval(args, kinds, **drive) -> list[dict]:
    rows = []
    for model in _models(args, kinds):
        seeds = range(args.seed, args.seed + args.episodes)
        driven = drive_episodes(str(model), seeds, compare=False, **drive)
        ev = evaluate(model.parent.name, str(model), episodes=args.episodes, seed=args.seed)
        nav, base = np.mean(driven.outcome == SUCCESS), np.mean(ev.episodes.outcome == SUCCESS)
        row = {
            "model": str(model.relative_to(MODELS.parent)),
            "success_nav": float(nav),
            "success_eval": float(base),
            "points": round(100 * float(nav - base), 1),
        }
        print(json.dumps(row), flush=True)
        rows.append(row)
    return rows


def turtlebot(args) -> list[dict]:
    """24-beam static models from a 360-ray, 0.12-3.5 m scan with 1 % noise and dropouts."""
    return _success_vs_eval(args, ("1-static", "2-static"), scan=TurtleBotScan(seed=args.seed))


def tracker(args) -> list[dict]:
    """Models that read moving obstacles, from the lidar tracker instead of the true states."""
    args.model = args.model or [str(p) for p in sorted(MODELS.glob("*-dynamic/ppo-sca-*"))]
    return _success_vs_eval(args, ("dynamic",), obstacles="tracker")


def latency(args) -> list[dict]:
    """Median time of one command (resample + observe + policy; + the lidar tracker for a model
    trained on its output), torch vs onnxruntime, one thread, on recorded messages, the two
    alternated in rounds (the host is shared)."""
    from deconav.deploy.export import export_onnx
    from deconav.deploy.navigator import Navigator
    from deconav.envs.core import NavCore

    rows = []
    for model in (
        _models(args, ("static", "dynamic"))
        if args.model
        else [
            MODELS / "env1-static/ppo-sca",
            MODELS / "env2-dynamic/ppo-sca-lookahead",
            MODELS / "env2-dynamic/ppo-sca-lookahead-tracker",
        ]
    ):
        with tempfile.TemporaryDirectory() as tmp:
            onnx = Path(tmp) / "policy.onnx"
            export_onnx(str(model), onnx)
            envs = 8  # one navigator per robot: its goal (and geodesic map) stays put
            navs = {
                "torch": [Navigator(str(model)) for _ in range(envs)],
                "onnx": [Navigator(str(onnx)) for _ in range(envs)],
            }
            # A model trained on the tracker's output runs its own tracker on the scan, as on
            # a robot; the others are given the discs' true states.
            own_tracker = navs["torch"][0].core.config.obstacle_source == "tracker"
            opts = navs["torch"][0].policy.env_options()
            core = NavCore(navs["torch"][0].policy.scenario, envs, seed=0, **opts)
            core.reset()
            msgs = []
            for _ in range(args.commands // envs):
                for i in range(envs):
                    msgs.append((i, sim_scan(core, i), sim_odometry(core, i),
                                 core.sim.goal[i].copy(), sim_obstacles(core, i)))  # fmt: skip
                core.step(np.full(envs, 7))  # ahead at half speed
            for nav in navs["torch"] + navs["onnx"]:
                nav.warm_up()
            times = {k: [] for k in navs}
            for _ in range(args.rounds):
                for name, robots in navs.items():
                    for nav in robots:  # the tracks start again with the recorded scans
                        nav.reset()
                    t = []
                    for i, scan, odom, goal, obs in msgs:
                        t0 = time.perf_counter()
                        robots[i].command(scan, odom, goal, obstacles=None if own_tracker else obs)
                        t.append(time.perf_counter() - t0)
                    times[name].append(statistics.median(t) * 1e3)
            row = {"model": str(model.relative_to(MODELS.parent))}
            for name, ms in times.items():
                row[f"{name}_ms"] = round(statistics.median(ms), 3)
            print(json.dumps(row), flush=True)
            rows.append(row)
    return rows


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("bar", choices=["equal", "turtlebot", "tracker", "latency"])
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--model", action="append", help="a model directory (default: all shipped)")
    p.add_argument("--commands", type=int, default=2000, help="latency: commands per round")
    p.add_argument("--rounds", type=int, default=5, help="latency: alternated rounds")
    args = p.parse_args()
    rows = globals()[args.bar](args)
    print(json.dumps({"bar": args.bar, "episodes": args.episodes, "rows": rows}))


if __name__ == "__main__":
    main()

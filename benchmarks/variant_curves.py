"""Learning curves of the PPO variants over seeds (the paper's Fig. 8 and 10, on our simulator).

    python benchmarks/variant_curves.py --scenario env1-static --steps 600000 --seeds 0 1 2 \
        --algos ppo ppo-s ppo-sc ppo-sa ppo-sca --jobs 2 --out benchmarks/results/variants-env1-static

Each (variant, seed) is one `deconav train` run in its own process (one torch and one numba thread
each, `--jobs` at a time); completed runs are reused. Writes `curves.json` (greedy success on the
fixed evaluation episodes and the training episode return, per run) and `curves.png` (mean over
seeds with the min-max band), and prints a table of the final greedy success per run.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np


def run_one(scenario: str, algo: str, seed: int, steps: int, out: Path, extra: list[str]) -> Path:
    run = out / f"{algo}-s{seed}"
    if (run / "model.pt").is_file() and (run / "metrics.csv").is_file():
        return run  # reuse a completed run
    env = {**os.environ, "NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "deconav.cli", "train", scenario, "--algo", algo,
           "--steps", str(steps), "--seed", str(seed), "--out", str(run), "--quiet",
           "--set", "tensorboard=false", *extra]  # fmt: skip
    subprocess.run(cmd, check=True, env=env)
    return run


def read_curve(run: Path) -> dict[str, list]:
    with (run / "metrics.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    ev = [
        (int(r["global_step"]), float(r["eval_success_rate"]))
        for r in rows
        if r["eval_success_rate"]
    ]
    ret = [(int(r["global_step"]), float(r["episode_return"])) for r in rows if r["episode_return"]]
    return {"eval_success": ev, "episode_return": ret, "wall_time": float(rows[-1]["wall_time"])}


def plot(curves: dict, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for algo, runs in curves.items():
        for ax, key, scale in ((axes[0], "episode_return", 1.0), (axes[1], "eval_success", 100.0)):
            lo = max(r[key][0][0] for r in runs.values())
            grid = np.linspace(lo, min(r[key][-1][0] for r in runs.values()), 60)
            ys = np.array(
                [np.interp(grid, *np.array(r[key], dtype=float).T) * scale for r in runs.values()]
            )
            line = ax.plot(grid, ys.mean(0), label=f"{algo} ({len(ys)} seeds)")[0]
            ax.fill_between(grid, ys.min(0), ys.max(0), color=line.get_color(), alpha=0.15)
    axes[0].set(xlabel="environment steps", ylabel="training episode return\n(ppo: eq. 10 only)")
    axes[1].set(xlabel="environment steps", ylabel="greedy success (%)", ylim=(0, 102))
    from matplotlib.ticker import FuncFormatter

    for ax in axes:
        ax.grid(alpha=0.3)
        ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x / 1000:.0f}k"))
    axes[1].legend(fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="env1-static")
    p.add_argument("--algos", nargs="+", default=["ppo", "ppo-s", "ppo-sc", "ppo-sa", "ppo-sca"])
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    p.add_argument("--steps", type=int, default=600_000)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--set", action="append", default=[], help="passed to every run")
    args = p.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    extra = [x for kv in args.set for x in ("--set", kv)]
    jobs = [(a, s) for a in args.algos for s in args.seeds]
    with ThreadPoolExecutor(args.jobs) as pool:
        runs = list(
            pool.map(lambda j: run_one(args.scenario, *j, args.steps, args.out, extra), jobs)
        )
    curves: dict[str, dict[int, dict]] = {}
    for (algo, seed), run in zip(jobs, runs, strict=True):
        curves.setdefault(algo, {})[seed] = read_curve(run)
    (args.out / "curves.json").write_text(json.dumps(curves))
    plot(curves, args.out / "curves.png", f"{args.scenario}, {args.steps:,} steps per run")
    print(f"{'variant':<8} " + " ".join(f"seed {s:>2}" for s in args.seeds) + "   wall (s)")
    for algo, runs in curves.items():
        finals = " ".join(f"{runs[s]['eval_success'][-1][1]:>7.0%}" for s in args.seeds)
        walls = "/".join(f"{runs[s]['wall_time']:.0f}" for s in args.seeds)
        print(f"{algo:<8} {finals}   {walls}")


if __name__ == "__main__":
    main()

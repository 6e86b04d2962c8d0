"""Learning curves of the PPO variants over seeds (the paper's Fig. 8 and 10, on our simulator).

    python benchmarks/variant_curves.py --scenario env1-static --steps 600000 --seeds 0 1 2 \
        --algos ppo ppo-s ppo-sc ppo-sa ppo-sca --jobs 2 --out benchmarks/results/variants-env1-static

Each (variant, seed) is one `deconav train` job of :mod:`deconav.evaluation.jobs` (its own
process, one thread, `--jobs` at a time; a finished job is reused, an interrupted one resumes).
Writes `curves.json` (greedy success on the fixed evaluation episodes and the training episode
return, per run) and `curves.png` (mean over seeds with the 95 % band of
:mod:`deconav.evaluation.curves`), and prints a table of the final greedy success per run.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from deconav.evaluation.curves import aggregate, plot_curves, read_series
from deconav.evaluation.jobs import Job, run_jobs


def train_job(scenario: str, algo: str, seed: int, steps: int, out: Path, extra: list[str]) -> Job:
    run = out / f"{algo}-s{seed}"
    argv = ("train", scenario, "--algo", algo, "--steps", str(steps), "--seed", str(seed),
            "--out", str(run), "--quiet", "--set", "tensorboard=false", *extra)  # fmt: skip
    return Job(f"train/{scenario}/{algo}/s{seed}", argv, str(run),
               resume_argv=("train", "--resume", str(run), "--quiet"), cost=steps)  # fmt: skip


def read_curve(run: Path) -> dict[str, list]:
    """One run's curves as ``[step, value]`` pairs, and its training wall clock (s)."""

    def pairs(column: str) -> list:
        steps, values = read_series(run, column)
        return [[int(s), float(v)] for s, v in zip(steps, values, strict=True)]

    return {
        "eval_success": pairs("eval_success_rate"),
        "episode_return": pairs("episode_return"),
        "wall_time": float(read_series(run, "wall_time")[1][-1]),
    }


def plot(runs: dict[str, list[Path]], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    ret = {algo: aggregate(r, "episode_return") for algo, r in runs.items()}
    suc = {algo: aggregate(r, "eval_success_rate") for algo, r in runs.items()}
    plot_curves(axes[0], ret, "training episode return\n(ppo: eq. 10 only)")
    plot_curves(axes[1], suc, "greedy success", percent=True)
    axes[1].set_ylim(0, 102)
    for ax in axes:
        ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x / 1000:.0f}k"))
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
    jobs = {
        (a, s): train_job(args.scenario, a, s, args.steps, args.out, extra)
        for a in args.algos
        for s in args.seeds
    }
    run_jobs(list(jobs.values()), workers=args.jobs)
    runs: dict[str, list[Path]] = {}
    curves: dict[str, dict[int, dict]] = {}
    for (algo, seed), job in jobs.items():
        runs.setdefault(algo, []).append(Path(job.workdir))
        curves.setdefault(algo, {})[seed] = read_curve(Path(job.workdir))
    (args.out / "curves.json").write_text(json.dumps(curves))
    plot(runs, args.out / "curves.png", f"{args.scenario}, {args.steps:,} steps per run")
    print(f"{'variant':<8} " + " ".join(f"seed {s:>2}" for s in args.seeds) + "   wall (s)")
    for algo, per_seed in curves.items():
        finals = " ".join(f"{per_seed[s]['eval_success'][-1][1]:>7.0%}" for s in args.seeds)
        walls = "/".join(f"{per_seed[s]['wall_time']:.0f}" for s in args.seeds)
        print(f"{algo:<8} {finals}   {walls}")


if __name__ == "__main__":
    main()

"""DDPG (Stable-Baselines3) baseline on the four scenarios, over seeds, with its wall clock.

    python benchmarks/ddpg_bench.py --steps 300000 --seeds 0 1 2 --jobs 2 \
        --out runs/ddpg-bench --summary benchmarks/results/ddpg/summary.json

For every (scenario, seed): one `deconav train SCENARIO --algo ddpg` job of
:mod:`deconav.evaluation.jobs` (its own process, one thread, `--jobs` at a time; a finished job is
reused, an interrupted one resumes), then `deconav eval SCENARIO RUN --episodes 200 --json` on the
held-out suite (seed 0, not the episodes evaluated during training). Writes a JSON summary (per scenario per seed: success and its Wilson
95 % interval, collision / timeout rates, path-difference ratio, training wall clock, steps and
steps/s; per scenario the median success over seeds) and prints a table.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from deconav.evaluation.curves import read_series
from deconav.evaluation.jobs import Job, run_jobs

SCENARIOS = ("env1-static", "env1-dynamic", "env2-static", "env2-dynamic")


def jobs_of(scenario: str, seed: int, steps: int, out: Path, extra: list[str], episodes: int):
    """The training job of one (scenario, seed) and the held-out evaluation of its model."""
    run = out / f"{scenario}-s{seed}"
    argv = ("train", scenario, "--algo", "ddpg", "--steps", str(steps), "--seed", str(seed),
            "--out", str(run), "--quiet", *extra)  # fmt: skip
    train = Job(f"train/{scenario}/s{seed}", argv, str(run),
                resume_argv=("train", "--resume", str(run), "--quiet"), cost=steps)  # fmt: skip
    result = out / "evals" / f"{scenario}-s{seed}-{episodes}.json"
    argv = ("eval", scenario, str(run), "--episodes", str(episodes), "--json")
    evaluate = Job(f"eval/{scenario}/s{seed}", argv, str(result.with_suffix("")),
                   stdout_to=str(result), cost=episodes)  # fmt: skip
    return train, evaluate


def summarise(scenario: str, seed: int, train: Job, evaluate: Job) -> dict:
    run = Path(train.workdir)
    ev = json.loads(Path(evaluate.stdout_to).read_text())
    steps, wall = read_series(run, "wall_time")
    speed = read_series(run, "steps_per_second")[1]
    return {
        "scenario": scenario,
        "seed": seed,
        "run": str(run),
        "steps": int(read_series(run, "global_step")[1][-1]),
        "wall_clock_s": round(float(wall[-1]), 1),
        "steps_per_second": round(float(speed[-1]), 1),
        "success_rate": ev["success_rate"],
        "success_ci95": ev["success_ci95"],
        "collision_rate": ev["collision_rate"],
        "timeout_rate": ev["timeout_rate"],
        "path_ratio_mean": ev["path_ratio_mean"],
        "eval_episodes": ev["episodes"],
        "training_eval_success": [
            [int(s), float(v)] for s, v in zip(*read_series(run, "eval_success_rate"), strict=True)
        ],
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    p.add_argument("--steps", type=int, default=300_000)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--episodes", type=int, default=200, help="held-out evaluation episodes")
    p.add_argument("--out", type=Path, default=Path("runs/ddpg-bench"))
    p.add_argument("--summary", type=Path, default=Path("benchmarks/results/ddpg/summary.json"))
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = p.parse_args()
    extra = [x for kv in args.set for x in ("--set", kv)]
    pairs = [(sc, s) for sc in args.scenarios for s in args.seeds]
    jobs = {(sc, s): jobs_of(sc, s, args.steps, args.out, extra, args.episodes) for sc, s in pairs}
    # Every model is trained before any is evaluated (the runner starts jobs side by side).
    run_jobs([train for train, _ in jobs.values()], workers=args.jobs)
    run_jobs([evaluate for _, evaluate in jobs.values()], workers=args.jobs)
    results = [summarise(sc, s, *jobs[sc, s]) for sc, s in pairs]
    summary: dict = {
        "algo": "ddpg (stable-baselines3)",
        "steps_per_run": args.steps,
        "overrides": args.set,
        "eval": f"deconav eval SCENARIO RUN --episodes {args.episodes} --json (suite seed 0)",
        "scenarios": {},
    }
    print(
        f"{'scenario':<14} {'seed':>4} {'success':>8} {'collision':>9} {'wall s':>7} {'steps/s':>8}"
    )
    for sc in args.scenarios:
        runs = [r for r in results if r["scenario"] == sc]
        summary["scenarios"][sc] = {
            "median_success": float(np.median([r["success_rate"] for r in runs])),
            "median_wall_clock_s": float(np.median([r["wall_clock_s"] for r in runs])),
            "seeds": {str(r["seed"]): r for r in runs},
        }
        for r in runs:
            print(
                f"{sc:<14} {r['seed']:>4} {r['success_rate']:>8.1%} {r['collision_rate']:>9.1%} "
                f"{r['wall_clock_s']:>7.0f} {r['steps_per_second']:>8.0f}"
            )
    args.summary.parent.mkdir(parents=True, exist_ok=True)
    args.summary.write_text(json.dumps(summary, indent=1) + "\n")
    print(f"wrote {args.summary}")


if __name__ == "__main__":
    main()

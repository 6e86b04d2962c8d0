"""Train, evaluate and publish the pretrained models under ``models/``, with the project's commands.

    python scripts/make_pretrained.py [--workers 2] [--only SCENARIO/ALGO ...] [--dry-run]

For every (scenario, variant): ``deconav train`` with seed 0 and the budget below, then
``deconav eval`` on 1000 held-out episodes (suite seed 0). Published beside each ``model.pt``:
``config.yaml`` (the run's full config), ``metrics.csv`` (its learning curve), ``eval.json`` (the summary) and ``info.json`` (seed,
steps, commit, the exact commands, wall clock). Runs live in ``runs/pretrained/`` and are reused,
so an interrupted build continues; ``--only env2-static/ppo-sca`` rebuilds one model.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

from deconav.evaluation.jobs import Job, run_jobs

ROOT = Path(__file__).resolve().parent.parent
PPO = ("ppo", "ppo-s", "ppo-sc", "ppo-sa", "ppo-sca")
STEPS = {"env1-static": 600_000, "env1-dynamic": 1_500_000, "env2-static": 3_000_000,
         "env2-dynamic": 1_500_000}  # fmt: skip
DDPG_STEPS = 150_000
# env2: the geodesic path hint, a constant learning rate and a smaller entropy bonus (what took
# PPO-SCA to 99.5 %, docs/benchmarks-archive.md).
OVERRIDES = {"env2-static": ("path_hint=true", "anneal_lr=false", "ent_coef=0.003"),
             "env2-dynamic": ("path_hint=true", "anneal_lr=false", "ent_coef=0.003")}  # fmt: skip
EPISODES = 1000


def plan(only: set[str] | None) -> list[tuple[str, str, list[str]]]:
    """``(scenario, algo, train argv)`` of every model."""
    out = []
    for scenario, steps in STEPS.items():
        for algo in (*PPO, "ddpg"):
            if only and f"{scenario}/{algo}" not in only:
                continue
            run = Path("runs") / "pretrained" / scenario / algo  # relative: commands stay short
            argv = ["train", scenario, "--algo", algo, "--seed", "0", "--out", str(run),
                    "--quiet", "--set", "tensorboard=false",
                    "--steps", str(DDPG_STEPS if algo == "ddpg" else steps)]  # fmt: skip
            if algo != "ddpg":
                for s in OVERRIDES.get(scenario, ()):
                    argv += ["--set", s]
            out.append((scenario, algo, argv))
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--only", nargs="*", help="SCENARIO/ALGO pairs to (re)build")
    p.add_argument("--dry-run", action="store_true", help="print the commands only")
    args = p.parse_args()
    os.chdir(ROOT)
    todo = plan(set(args.only) if args.only else None)
    train_jobs, eval_jobs = [], []
    for scenario, algo, argv in todo:
        run = Path(argv[argv.index("--out") + 1])
        steps = int(argv[argv.index("--steps") + 1])
        train_jobs.append(Job(f"train/{scenario}/{algo}", tuple(argv), str(run),
                              resume_argv=("train", "--resume", str(run), "--quiet"),
                              cost=steps * (20 if algo == "ddpg" else 1)))  # fmt: skip
        eval_argv = ("eval", scenario, str(run), "--episodes", str(EPISODES), "--seed", "0",
                     "--json")  # fmt: skip
        eval_jobs.append(Job(f"eval/{scenario}/{algo}", eval_argv, str(run / "eval"),
                             stdout_to=str(run / "eval.json")))  # fmt: skip
    if args.dry_run:
        for job in train_jobs + eval_jobs:
            print("deconav " + " ".join(job.argv))
        return 0
    # The code the models are trained with: the commit now, and whether the tree differs from it.
    commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                            cwd=ROOT).stdout.strip()  # fmt: skip
    dirty = bool(subprocess.run(["git", "status", "--porcelain", "src"], capture_output=True,
                                text=True, cwd=ROOT).stdout.strip())  # fmt: skip
    times = run_jobs(train_jobs, workers=args.workers)
    run_jobs(eval_jobs, workers=args.workers)
    for (scenario, algo, argv), tj in zip(todo, train_jobs, strict=True):
        run, dest = Path(tj.workdir), ROOT / "models" / scenario / algo
        dest.mkdir(parents=True, exist_ok=True)
        shutil.copy2(run / "model.pt", dest / "model.pt")
        shutil.copy2(run / "config.yaml", dest / "config.yaml")
        shutil.copy2(run / "metrics.csv", dest / "metrics.csv")  # the learning curve
        shutil.copy2(run / "eval.json", dest / "eval.json")
        mark = json.loads((run / "job.json").read_text())
        info = {
            "scenario": scenario,
            "algo": algo,
            "seed": 0,
            "steps": int(argv[argv.index("--steps") + 1]),
            "commit": commit,
            "uncommitted_changes_in_src": dirty,
            "train_command": "deconav " + " ".join(argv),
            "eval_command": f"deconav eval {scenario} models/{scenario}/{algo} "
            f"--episodes {EPISODES} --seed 0",
            "train_wall_time_s": times.get(tj.name, mark["wall_time_s"]),
        }
        (dest / "info.json").write_text(json.dumps(info, indent=1) + "\n")
        summary = json.loads((run / "eval.json").read_text())
        print(f"models/{scenario}/{algo}: success {summary['success_rate']:.1%} on {EPISODES}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

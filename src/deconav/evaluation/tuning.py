"""``deconav tune SCENARIO --algo A SPEC.yaml``: hyperparameter search with Ray Tune and ASHA.

Each trial is an ordinary ``deconav train`` run (a subprocess, one CPU) whose periodic greedy
evaluations (``eval_success_rate`` rows of its ``metrics.csv``) are reported to Tune as they
appear; ASHA stops the trials that trail at its rungs (the trial's training gets SIGTERM, saves
its checkpoint and exits). The best trial's hyperparameters are written as a YAML file that
``deconav train SCENARIO --algo A --config best.yaml`` takes. The spec::

    steps: 60000           # environment steps per trial (ASHA's max_t)
    eval_every: 10000      # steps between the evaluations ASHA sees
    eval_episodes: 30      # episodes of each evaluation
    samples: 8             # trials
    grace_period: 20000    # steps before ASHA may stop a trial (default eval_every)
    reduction_factor: 2    # ASHA keeps the top 1/reduction_factor at each rung (default 2)
    seed: 0                # training seed of every trial (default 0)
    search_seed: 0         # seed of the sampling of the space (default 0)
    set: {num_envs: 16}    # fixed fields of every trial
    space:                 # the search space: field: {distribution: arguments}
      lr: {loguniform: [1.0e-4, 1.0e-3]}
      ent_coef: {choice: [0.0, 0.003, 0.01]}
      clip_coef: {uniform: [0.1, 0.3]}
      update_epochs: {randint: [4, 11]}   # 4..10

The best trial is the one with the highest final evaluation among those that ran the whole
budget; ties go to the higher mean over its evaluations (it learned sooner).
"""

from __future__ import annotations

import csv
import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import yaml

from deconav.errors import ConfigError, DecoNavError
from deconav.evaluation.jobs import threaded_env

KEYS = ("steps", "eval_every", "eval_episodes", "samples", "grace_period", "reduction_factor",
        "seed", "search_seed", "set", "space")  # fmt: skip
DISTRIBUTIONS = {"uniform": 2, "loguniform": 2, "choice": None, "randint": 2}
METRIC = "eval_success_rate"


def _integer(path, data, key, default, low=1):
    value = data.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ConfigError(path, key, f"expected an integer >= {low}, got {value!r}")
    return value


def load_spec(path: str | Path, algo: str) -> dict[str, Any]:
    """Read and check a tune spec (module docstring); the fixed fields and every distribution's
    bounds are checked against the variant's config before anything runs."""
    from deconav.agents.config import train_config
    from deconav.agents.settings import read_yaml

    path = Path(path)
    data = read_yaml(path)
    for key in data:
        if key not in KEYS:
            raise ConfigError(path, key, f"unknown key; known: {', '.join(KEYS)}")
    spec = {"steps": _integer(path, data, "steps", None if "steps" not in data else 0)}
    spec["eval_every"] = _integer(path, data, "eval_every", max(1, spec["steps"] // 5))
    spec["eval_episodes"] = _integer(path, data, "eval_episodes", 30)
    spec["samples"] = _integer(path, data, "samples", 8)
    spec["grace_period"] = _integer(path, data, "grace_period", spec["eval_every"])
    spec["reduction_factor"] = _integer(path, data, "reduction_factor", 2, low=2)
    spec["seed"] = _integer(path, data, "seed", 0, low=0)
    spec["search_seed"] = _integer(path, data, "search_seed", 0, low=0)
    fixed = data.get("set") or {}
    if not isinstance(fixed, dict):
        raise ConfigError(path, "set", f"expected a mapping of fields, got {fixed!r}")
    space = data.get("space")
    if not isinstance(space, dict) or not space:
        raise ConfigError(path, "space", "missing or empty; give field: {distribution: args}")
    for key, dist in space.items():
        where = f"space.{key}"
        if not isinstance(dist, dict) or len(dist) != 1 or next(iter(dist)) not in DISTRIBUTIONS:
            raise ConfigError(path, where, f"expected one of {', '.join(DISTRIBUTIONS)}: args")
        ((kind, args),) = dist.items()
        n = DISTRIBUTIONS[kind]
        if not isinstance(args, list) or (n and len(args) != n) or not args:
            raise ConfigError(path, where, f"{kind}: expected a list of {n or 'some'} values")
        if n and not all(isinstance(a, (int, float)) and not isinstance(a, bool) for a in args):
            raise ConfigError(path, where, f"{kind}: bounds must be numbers, got {args!r}")
        if n and not args[0] < args[1]:
            raise ConfigError(path, where, f"{kind}: expected low < high, got {args!r}")
        samples = args if kind == "choice" else args[:1]
        for value in samples:
            try:
                train_config(algo, None, {**fixed, key: value})
            except ConfigError as exc:
                raise ConfigError(path, where, str(exc)) from None
    spec["set"], spec["space"] = dict(fixed), dict(space)
    return spec


def search_space(space: dict[str, dict]) -> dict[str, Any]:
    """The spec's ``space`` as Ray Tune distributions."""
    from ray import tune

    made = {}
    for key, dist in space.items():
        ((kind, args),) = dist.items()
        made[key] = tune.choice(args) if kind == "choice" else getattr(tune, kind)(*args)
    return made


def eval_rows(metrics: Path) -> list[tuple[int, float]]:
    """``(global_step, eval_success_rate)`` of each periodic evaluation written so far (a
    half-written last line is left for the next read)."""
    try:
        text = metrics.read_text()
    except FileNotFoundError:
        return []
    text = text[: text.rfind("\n") + 1]
    rows = []
    for row in csv.DictReader(io.StringIO(text)):
        value = row.get(METRIC)
        if value not in (None, ""):
            rows.append((int(float(row["global_step"])), float(value)))
    return rows


def trial_command(scenario, algo, spec, config, out) -> list[str]:
    """The ``deconav train`` command of one trial."""
    fields = {**spec["set"], **config, "eval_every": spec["eval_every"],
              "eval_episodes": spec["eval_episodes"], "tensorboard": False}  # fmt: skip
    argv = [sys.executable, "-m", "deconav.cli", "train", scenario, "--algo", algo,
            "--steps", str(spec["steps"]), "--seed", str(spec["seed"]), "--out", str(out),
            "--quiet"]  # fmt: skip
    for key, value in fields.items():
        argv += ["--set", f"{key}={json.dumps(value)}"]
    return argv


def run_trial(config: dict, scenario: str, algo: str, spec: dict, cwd: str, pythonpath: str):
    """A Tune trial: train in a subprocess, report each evaluation as it lands."""
    from ray import tune

    from deconav.evaluation.ray_jobs import die_with_parent

    out = Path(tune.get_context().get_trial_dir()) / "run"
    out.parent.mkdir(parents=True, exist_ok=True)
    env = threaded_env(1)
    env["PYTHONPATH"] = pythonpath
    log = open(out.parent / "train.log", "w")  # noqa: SIM115 (closed below)
    proc = subprocess.Popen(
        trial_command(scenario, algo, spec, config, out), cwd=cwd, stdout=log, stderr=log,
        env=env, preexec_fn=die_with_parent(),
    )  # fmt: skip
    seen = 0
    try:
        while True:
            rc = proc.poll()
            rows = eval_rows(out / "metrics.csv")
            for step, success in rows[seen:]:
                tune.report({METRIC: success, "global_step": step})
            seen = len(rows)
            if rc is not None:
                break
            time.sleep(0.5)
    finally:
        if proc.poll() is None:  # stopped by ASHA: checkpoint and exit
            proc.send_signal(signal.SIGINT)
            proc.wait()
        log.close()
    if rc != 0:
        raise RuntimeError(f"{out}: training failed (exit {rc}); see {out.parent / 'train.log'}")


def best_trial(results) -> tuple[dict, dict]:
    """``(config, summary)`` of the best trial (module docstring) of a Tune ``ResultGrid``."""
    candidates = []
    for r in results:
        if r.error is not None or r.metrics_dataframe is None or r.metrics_dataframe.empty:
            continue
        df = r.metrics_dataframe
        candidates.append((int(df["global_step"].max()), float(df[METRIC].iloc[-1]),
                           float(df[METRIC].mean()), r))  # fmt: skip
    if not candidates:
        raise DecoNavError("tune: no trial reported an evaluation; see the trials' train.log")
    longest = max(c[0] for c in candidates)
    step, final, mean, r = max((c for c in candidates if c[0] == longest), key=lambda c: c[1:3])
    summary = {"trial": Path(r.path).name, "global_step": step, "final_success": final,
               "mean_success": mean, "trials": len(candidates),
               "ran_full_budget": sum(c[0] == longest for c in candidates)}  # fmt: skip
    return dict(r.config), summary


def write_best(path: Path, scenario: str, algo: str, spec: dict, config: dict, summary: dict):
    """The best config as a ``deconav train --config`` file (checked by loading it back)."""
    from deconav.agents.config import train_config

    values = {"algo": algo, **spec["set"], **config}
    header = (
        f"# deconav tune {scenario} --algo {algo}: best of {summary['trials']} trials "
        f"({summary['trial']}): eval success {summary['final_success']:.0%} at step "
        f"{summary['global_step']:,} (mean over its evaluations {summary['mean_success']:.0%}).\n"
        f"# Train with: deconav train {scenario} --algo {algo} --config {path.name}\n"
    )
    path.write_text(header + yaml.safe_dump(values, sort_keys=False))
    train_config(algo, path)
    return path


def tune(scenario: str, algo: str, spec_path: str | Path, out: str | Path,
         address: str | None = None, workers: int = 2, echo=print) -> Path:  # fmt: skip
    """Run the search; write ``out/best.yaml`` (returned) and ``out/trials.json``."""
    from deconav.envs.scenario import load_scenario
    from deconav.evaluation.ray_jobs import code_path, connect

    spec = load_spec(spec_path, algo)
    load_scenario(scenario)
    ray = connect(address, workers)
    from ray import tune as ray_tune
    from ray.tune.schedulers import ASHAScheduler
    from ray.tune.search.basic_variant import BasicVariantGenerator

    out = Path(out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    scheduler = ASHAScheduler(time_attr="global_step", max_t=spec["steps"],
                              grace_period=min(spec["grace_period"], spec["steps"]),
                              reduction_factor=spec["reduction_factor"])  # fmt: skip
    trainable = ray_tune.with_parameters(run_trial, scenario=scenario, algo=algo, spec=spec,
                                         cwd=os.getcwd(), pythonpath=code_path())  # fmt: skip
    tuner = ray_tune.Tuner(
        ray_tune.with_resources(trainable, {"cpu": 1}),
        param_space=search_space(spec["space"]),
        tune_config=ray_tune.TuneConfig(
            metric=METRIC, mode="max", scheduler=scheduler, num_samples=spec["samples"],
            search_alg=BasicVariantGenerator(random_state=spec["search_seed"]),
        ),
        run_config=ray_tune.RunConfig(storage_path=str(out), name="trials", verbose=0),
    )  # fmt: skip
    echo(f"tune: {spec['samples']} trials of {spec['steps']:,} steps on "
         f"{int(ray.cluster_resources().get('CPU', 1))} CPUs; trials in {out / 'trials'}")  # fmt: skip
    sigint = signal.getsignal(signal.SIGINT)
    try:
        results = tuner.fit()
    finally:
        ray.shutdown()
        # Tune leaves its own Ctrl-C handler installed; later work in this process (a caller's
        # own run, the next test) must get KeyboardInterrupt again.
        signal.signal(signal.SIGINT, sigint)
    config, summary = best_trial(results)
    trials = [{"trial": Path(r.path).name, "config": r.config,
               "evaluations": [] if r.metrics_dataframe is None else
               r.metrics_dataframe[["global_step", METRIC]].values.tolist()}
              for r in results]  # fmt: skip
    (out / "trials.json").write_text(json.dumps({"best": summary, "trials": trials}, indent=1))
    best = write_best(out / "best.yaml", scenario, algo, spec, config, summary)
    echo(f"{best}: best of {summary['trials']} trials, eval success {summary['final_success']:.0%}"
         f" at step {summary['global_step']:,}")  # fmt: skip
    return best

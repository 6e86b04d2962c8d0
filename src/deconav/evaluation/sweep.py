"""``deconav sweep SPEC.yaml``: a grid of training runs, their held-out evaluations, one table.

The spec (every key but ``scenarios`` and ``variants`` optional)::

    scenarios: [env1-static]           # built-in names or scenario YAML paths
    variants: [ppo-s, ppo-sa]          # --algo values (the PPO family or ddpg)
    seeds: [0, 1, 2]                   # training seeds of every cell (default 0, 1, 2)
    steps: 100000                      # environment steps per run (default: the config's)
    episodes: 200                      # held-out episodes per run (suite seed 0; default 200)
    set: [eval_every=20000]            # --set fields of every run (a list or a mapping)
    grid:                              # each combination of these --set values is a cell
      ent_coef: [0.0, 0.01]

A cell is one (scenario, variant, grid combination); its seeds are its samples. Every run is an
ordinary ``deconav train`` job followed by a ``deconav eval ... --json`` job, on the local or the
Ray backend (:mod:`deconav.evaluation.jobs`), so finished runs are reused and an interrupted
sweep resumes. The summary gives each cell's held-out success, mean over seeds with a 95 %
bootstrap interval (:func:`~deconav.evaluation.stats.bootstrap_mean_ci`), as ``summary.md``,
``summary.csv`` and ``summary.png``.
"""

from __future__ import annotations

import csv
import itertools
import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from deconav.errors import ConfigError
from deconav.evaluation.jobs import Backend, Job, as_shell, eval_job, run_jobs, train_job
from deconav.evaluation.stats import bootstrap_mean_ci

KEYS = ("scenarios", "variants", "seeds", "steps", "episodes", "set", "grid")


@dataclass(frozen=True)
class SweepSpec:
    """A parsed sweep spec (module docstring). ``sets`` are ``KEY=VALUE`` strings."""

    scenarios: tuple[str, ...]
    variants: tuple[str, ...]
    seeds: tuple[int, ...] = (0, 1, 2)
    steps: int | None = None
    episodes: int = 200
    sets: tuple[str, ...] = ()
    grid: dict[str, tuple[Any, ...]] = field(default_factory=dict)

    def cells(self):
        """``(scenario, variant, combination)`` of every cell; ``combination`` is a tuple of
        ``KEY=VALUE`` strings."""
        keys = list(self.grid)
        combos = [tuple(f"{k}={_yaml_value(v)}" for k, v in zip(keys, values, strict=True))
                  for values in itertools.product(*(self.grid[k] for k in keys))]  # fmt: skip
        for scenario in self.scenarios:
            for variant in self.variants:
                for combo in combos:
                    yield scenario, variant, combo


def _yaml_value(value: Any) -> str:
    import yaml

    return yaml.safe_dump(value, default_flow_style=True).strip().removesuffix("...").strip()


def _names(spec_path: Path, data: dict, key: str, kind: type, required: bool) -> tuple:
    value = data.get(key)
    if value is None:
        if required:
            raise ConfigError(spec_path, key, "missing; give a list")
        return ()
    if not isinstance(value, list) or not value:
        raise ConfigError(spec_path, key, f"expected a non-empty list, got {value!r}")
    for v in value:
        if isinstance(v, bool) or not isinstance(v, kind):
            raise ConfigError(spec_path, key, f"expected {kind.__name__}s, got {v!r}")
    return tuple(value)


def _sets(spec_path: Path, value: Any) -> tuple[str, ...]:
    if value is None:
        return ()
    if isinstance(value, dict):
        return tuple(f"{k}={_yaml_value(v)}" for k, v in value.items())
    if isinstance(value, list) and all(isinstance(v, str) and "=" in v for v in value):
        return tuple(value)
    raise ConfigError(spec_path, "set", f"expected KEY=VALUE strings or a mapping, got {value!r}")


def _positive(spec_path: Path, data: dict, key: str, default):
    value = data.get(key, default)
    if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 1):
        raise ConfigError(spec_path, key, f"expected a positive integer, got {value!r}")
    return value


def load_spec(path: str | Path) -> SweepSpec:
    """Read and check a sweep spec; every run's config is checked too, before anything runs."""
    from deconav.agents.config import parse_overrides, train_config
    from deconav.agents.settings import read_yaml
    from deconav.envs.scenario import load_scenario

    path = Path(path)
    data = read_yaml(path)
    for key in data:
        if key not in KEYS:
            raise ConfigError(path, key, f"unknown key; known: {', '.join(KEYS)}")
    grid = data.get("grid") or {}
    if not isinstance(grid, dict):
        raise ConfigError(path, "grid", f"expected a mapping of field: [values], got {grid!r}")
    for key, values in grid.items():
        if not isinstance(values, list) or not values:
            raise ConfigError(path, f"grid.{key}", f"expected a non-empty list, got {values!r}")
    spec = SweepSpec(
        scenarios=_names(path, data, "scenarios", str, True),
        variants=_names(path, data, "variants", str, True),
        seeds=_names(path, data, "seeds", int, False) or (0, 1, 2),
        steps=_positive(path, data, "steps", None),
        episodes=_positive(path, data, "episodes", 200),
        sets=_sets(path, data.get("set")),
        grid={k: tuple(v) for k, v in grid.items()},
    )
    for scenario in spec.scenarios:
        load_scenario(scenario)
    for _, variant, combo in spec.cells():
        try:
            train_config(variant, None, parse_overrides([*spec.sets, *combo]))
        except ConfigError as exc:
            raise ConfigError(path, f"{variant} with {', '.join(combo) or 'no grid'}",
                              str(exc)) from None  # fmt: skip
    return spec


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.=,+-]+", "_", text) or "default"


def cell_name(scenario: str, variant: str, combo: tuple[str, ...]) -> str:
    """The directory (and table) name of a cell."""
    stem = Path(scenario).stem if scenario.endswith((".yaml", ".yml")) else scenario
    return f"{_slug(stem)}/{_slug(','.join((variant, *combo)))}"


def build_jobs(spec: SweepSpec, root: Path) -> list[Job]:
    """A training and an evaluation job per (cell, seed)."""
    jobs = []
    for scenario, variant, combo in spec.cells():
        cell = cell_name(scenario, variant, combo)
        for seed in spec.seeds:
            run = root / "runs" / cell / f"s{seed}"
            sets = ("tensorboard=false", *spec.sets, *combo)
            jobs.append(train_job(f"train/{cell}/s{seed}", scenario, variant, spec.steps,
                                  seed, run, sets))  # fmt: skip
            result = root / "evals" / cell / f"s{seed}.json"
            jobs.append(eval_job(f"eval/{cell}/s{seed}", scenario, str(run), spec.episodes,
                                 result))  # fmt: skip
    return jobs


def summarise(spec: SweepSpec, root: Path) -> list[dict[str, Any]]:
    """One row per cell: held-out success (mean and 95 % bootstrap interval over seeds),
    collision rate and path ratio means."""
    rows = []
    for scenario, variant, combo in spec.cells():
        cell = cell_name(scenario, variant, combo)
        evals = [json.loads((root / "evals" / cell / f"s{s}.json").read_text()) for s in spec.seeds]
        success = np.array([e["success_rate"] for e in evals])
        lo, hi = bootstrap_mean_ci(success)
        ratios = [e["path_ratio_mean"] for e in evals if e.get("path_ratio_mean") is not None]
        rows.append({
            "scenario": scenario, "variant": variant, "overrides": " ".join(combo),
            "seeds": len(evals), "success_mean": float(success.mean()),
            "success_ci_low": lo, "success_ci_high": hi,
            "collision_mean": float(np.mean([e["collision_rate"] for e in evals])),
            "path_ratio_mean": float(np.mean(ratios)) if ratios else None,
            "per_seed_success": [float(x) for x in success],
        })  # fmt: skip
    return rows


def write_summary(spec: SweepSpec, root: Path, rows: list[dict[str, Any]], command: str) -> Path:
    """``summary.md`` (returned), ``summary.csv`` and ``summary.png`` in ``root``."""
    with (root / "summary.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    seeds = ", ".join(map(str, spec.seeds))
    lines = [
        f"# Sweep: {len(rows)} cells x {len(spec.seeds)} seeds", "", f"`{command}`", "",
        f"Held-out success over {spec.episodes} episodes (suite seed 0) per run; mean over "
        f"seeds {seeds} with a 95 % bootstrap interval of the mean.", "",
        "| scenario | variant | overrides | success | 95 % interval | per seed | collision "
        "| path ratio |", "|---|---|---|---|---|---|---|---|",
    ]  # fmt: skip
    for r in rows:
        ratio = "" if r["path_ratio_mean"] is None else f"{r['path_ratio_mean']:.3f}"
        per_seed = " ".join(f"{x:.0%}" for x in r["per_seed_success"])
        lines.append(
            f"| {r['scenario']} | {r['variant']} | {r['overrides'] or '-'} | "
            f"{r['success_mean']:.1%} | {r['success_ci_low']:.1%} to {r['success_ci_high']:.1%} "
            f"| {per_seed} | {r['collision_mean']:.1%} | {ratio} |"
        )
    lines += ["", "![held-out success per cell](summary.png)", ""]
    _plot(rows, root / "summary.png")
    path = root / "summary.md"
    path.write_text("\n".join(lines))
    return path


def _plot(rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib.pyplot as plt

    labels = [" ".join(x for x in (r["scenario"], r["variant"], r["overrides"]) if x) for r in rows]
    mean = np.array([r["success_mean"] for r in rows]) * 100
    err = np.array([[r["success_mean"] - r["success_ci_low"], r["success_ci_high"] - r["success_mean"]]
                    for r in rows]).T * 100  # fmt: skip
    fig, ax = plt.subplots(figsize=(7, 0.45 * len(rows) + 1.2))
    y = np.arange(len(rows))
    ax.barh(y, mean, xerr=err, color="tab:blue", alpha=0.8, capsize=3)
    for k, r in enumerate(rows):
        ax.scatter(np.array(r["per_seed_success"]) * 100, np.full(r["seeds"], k), color="k", s=8,
                   zorder=3)  # fmt: skip
    ax.set_yticks(y, labels)
    ax.invert_yaxis()
    ax.set_xlim(0, 100)
    ax.set_xlabel("held-out success (%): mean over seeds, 95 % interval, dots per seed")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def sweep(spec_path: str | Path, out: str | Path, backend: Backend, echo=print) -> Path:
    """Run (or reuse) every job of the sweep on ``backend``; write and return ``summary.md``."""
    spec = load_spec(spec_path)
    root = Path(out)
    root.mkdir(parents=True, exist_ok=True)
    jobs = build_jobs(spec, root)
    (root / "jobs.sh").write_text(as_shell(jobs))
    echo(f"{len(jobs)} jobs ({len(jobs) // 2 // len(spec.seeds)} cells x {len(spec.seeds)} seeds), "
         f"{backend.slots} at a time; list in {root / 'jobs.sh'}")  # fmt: skip
    run_jobs(jobs, echo=echo, backend=backend)
    rows = summarise(spec, root)
    summary = write_summary(spec, root, rows, f"deconav sweep {spec_path} --out {out}")
    echo(f"{summary}: written")
    return summary

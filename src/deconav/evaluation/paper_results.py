"""What the report of ``deconav reproduce`` reads: every (scenario, method)'s evaluation, pooled
over seeds, and the rliable aggregate over environment 1 (IQM, probability of improvement)."""

from __future__ import annotations

import json
import math

import numpy as np

from deconav.evaluation import aggregate as agg
from deconav.evaluation.curves import read_series
from deconav.evaluation.paper_plan import LABEL, TRAINING, Layout, Profile
from deconav.evaluation.stats import wilson_interval


def pct(x: float | None) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{100 * x:.1f}"


class Results:
    """The evaluation JSON of every (scenario, method), pooled over seeds for trained ones."""

    def __init__(self, profile: Profile, layout: Layout):
        self.profile, self.layout = profile, layout

    def one(self, scenario: str, method: str, episodes: int) -> dict | None:
        path = self.layout.eval_json(scenario, method, episodes)
        return json.loads(path.read_text()) if path.is_file() else None

    def method(self, scenario: str, method: str, episodes: int) -> dict | None:
        """A planner's summary, or a trained variant's over seeds: pooled success with its
        Wilson interval, per-seed success, median over seeds, mean path ratio."""
        if method not in TRAINING.get(scenario, ()):
            s = self.one(scenario, method, episodes)
            if s is not None:
                s = {**s, "per_seed": [s["success_rate"]], "median": s["success_rate"]}
            return s
        runs = [self.one(scenario, f"{method}-s{k}", episodes) for k in self.profile.seeds]
        runs = [r for r in runs if r is not None]
        if not runs:
            return None
        n = sum(r["episodes"] for r in runs)
        succ = sum(round(r["success_rate"] * r["episodes"]) for r in runs)
        ratios = [r["path_ratio_mean"] for r in runs if r["path_ratio_mean"] is not None]
        return {
            "episodes": n,
            "success_rate": succ / n,
            "success_ci95": list(wilson_interval(succ, n)),
            "collision_rate": float(np.mean([r["collision_rate"] for r in runs])),
            "timeout_rate": float(np.mean([r["timeout_rate"] for r in runs])),
            "path_ratio_mean": float(np.mean(ratios)) if ratios else None,
            "per_seed": [r["success_rate"] for r in runs],
            "median": float(np.median([r["success_rate"] for r in runs])),
        }


ENV1_ALGOS = ("ppo", "ppo-s", "ppo-sc", "ppo-sa")
"""The variants trained on both env1 scenarios: what the aggregate scores compare."""


def _run_scores(res: Results, scenario: str, algo: str, kind: str) -> list[float] | None:
    """One score per seed: ``final`` held-out success or ``auc``, the mean greedy success over
    training (how fast it learns). None if any seed is missing."""
    out = []
    for seed in res.profile.seeds:
        if kind == "final":
            s = res.one(scenario, f"{algo}-s{seed}", res.profile.episodes)
            if s is None:
                return None
            out.append(s["success_rate"])
        else:
            run = res.layout.run(scenario, algo, seed)
            if not (run / "metrics.csv").is_file():
                return None
            _, v = read_series(run, "eval_success_rate")
            if not len(v):
                return None
            out.append(float(np.mean(v)))
    return out


def faster(res: Results, scenario: str, x: str, y: str, auc: dict):
    """Verdict and evidence for "x learns faster than y": P(a run of x has the higher area under
    its greedy-success curve) with rliable's interval; inconclusive when it straddles 1/2."""
    sx = _run_scores(res, scenario, x, "auc")
    sy = _run_scores(res, scenario, y, "auc")
    means = (
        f"mean greedy success over training: {LABEL[x]} {pct(auc[x])} %, {LABEL[y]} {pct(auc[y])} %"
    )
    if sx is None or sy is None:
        return None, means
    p = agg.probability_of_improvement(np.c_[sx], np.c_[sy])
    v = agg.verdict(p)
    return ("inconclusive" if v is None else v), (
        f"{means}; P({LABEL[x]} > {LABEL[y]}) = {p.value:.2f} ({p.low:.2f} - {p.high:.2f}) over "
        f"{len(sx)} seeds each"
    )


def aggregate_section(res: Results) -> list[str]:
    """IQM and mean over both env1 scenarios and every seed, and P(variant > PPO-S)."""
    tasks = ("env1-static", "env1-dynamic")
    lines = [
        "",
        "## Aggregate over environment 1 (rliable)",
        "",
        f"Each variant's {len(res.profile.seeds)} seeds x {len(tasks)} scenarios pooled: the "
        "interquartile mean (IQM) and mean of held-out success, of learning speed (the mean "
        "greedy success over training, the area under the curve), and the probability that a "
        "run of the variant beats a run of PPO-S on the same scenario; 95 % stratified-bootstrap "
        "intervals ([rliable](https://github.com/google-research/rliable)).",
        "",
        "| variant | final success: IQM | mean | learning speed: IQM | P(> PPO-S), final | "
        "P(> PPO-S), speed |",
        "|---|---|---|---|---|---|",
    ]
    matrices: dict[str, dict[str, np.ndarray]] = {"final": {}, "auc": {}}
    for kind, mats in matrices.items():
        for algo in ENV1_ALGOS:
            cols = {t: _run_scores(res, t, algo, kind) for t in tasks}
            if all(c is not None for c in cols.values()):
                mats[algo] = agg.score_matrix(cols)  # type: ignore[arg-type]
    if not matrices["final"] or not matrices["auc"]:
        return [
            *lines[:3],
            "Aggregate scores missing: not every env1 run finished and was evaluated.",
            "",
        ]
    final = agg.iqm_and_mean(matrices["final"])
    speed = agg.iqm_and_mean(matrices["auc"])

    def est(e: agg.Estimate, percent: bool = True) -> str:
        if percent:
            return f"{pct(e.value)} ({pct(e.low)} - {pct(e.high)})"
        return f"{e.value:.2f} ({e.low:.2f} - {e.high:.2f})"

    for algo in ENV1_ALGOS:
        if algo not in final or algo not in speed:
            continue
        p = {
            kind: (
                "-"
                if algo == "ppo-s" or "ppo-s" not in matrices[kind]
                else est(agg.probability_of_improvement(mats[algo], mats["ppo-s"]), percent=False)
            )
            for kind, mats in matrices.items()
        }
        lines.append(
            f"| {LABEL[algo]} | {est(final[algo][0])} | {est(final[algo][1])} | "
            f"{est(speed[algo][0])} | {p['final']} | {p['auc']} |"
        )
    return lines

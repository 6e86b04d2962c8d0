"""The report of ``deconav reproduce``: the paper's figures and Table I beside ours, and which of
its claims held. Everything here reads files the jobs wrote (runs' ``metrics.csv``, evaluation
JSON, pictures); nothing is trained or evaluated here, so the report can be rebuilt at will."""

from __future__ import annotations

import json
import math
import platform
import subprocess
import time
from pathlib import Path

import numpy as np

from deconav.evaluation import aggregate as agg
from deconav.evaluation.curves import Curve, aggregate, plot_curves, read_series
from deconav.evaluation.reproduce import (
    PAPER_TABLE_I,
    PICTURES,
    PLANNERS,
    TRAINING,
    Layout,
    Profile,
)
from deconav.evaluation.stats import wilson_interval

LABEL = {
    "ppo": "PPO",
    "ppo-s": "PPO-S",
    "ppo-sc": "PPO-SC",
    "ppo-sa": "PPO-SA",
    "ppo-sca": "PPO-SCA",
    "ddpg": "DDPG",
    "astar": "A*",
    "astar-replan": "A* (replanning)",
    "rrt": "RRT",
    "rrt-connect": "RRT-Connect",
    "rrt-star": "RRT*",
}


def _pct(x: float | None) -> str:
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


def _curves(layout: Layout, profile: Profile, scenario: str, algos, column: str, smooth=1):
    out = {}
    for algo in algos:
        runs = [layout.run(scenario, algo, s) for s in profile.seeds]
        runs = [r for r in runs if (r / "metrics.csv").is_file()]
        out[LABEL[algo]] = aggregate(runs, column, smooth=smooth) if runs else None
    return out


def _figure(path: Path, panels) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter

    fig, axes = plt.subplots(1, len(panels), figsize=(4.6 * len(panels), 3.4), squeeze=False)
    for ax, (title, curves, ylabel, percent, refs) in zip(axes[0], panels, strict=True):
        plot_curves(ax, curves, ylabel, percent, refs)
        ax.set_title(title, fontsize=9)
        ax.xaxis.set_major_formatter(FuncFormatter(_steps_label))
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _steps_label(x: float, _pos=None) -> str:
    if abs(x) >= 1e6:
        return f"{x / 1e6:g}M"
    return f"{x / 1e3:g}k" if abs(x) >= 1e3 else f"{x:g}"


def _auc(c: Curve | None) -> float:
    """Mean of a curve over training (area under it, per step): higher learns faster."""
    return float(np.mean(c.mean)) if c is not None and len(c.mean) else float("nan")


def _shown(path: Path) -> str:
    """A path as a command in the report shows it: relative to the working directory when
    inside it (the report is read in the repository, not on the machine that ran it)."""
    path = Path(path)
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def _timing(root: Path) -> str:
    """The run's cost: the jobs' own wall clocks (``job.json``) summed; a run resumed over several
    invocations is costed by its jobs, not by the last invocation."""
    jobs = [json.loads(f.read_text()) for f in root.rglob("job.json")]
    job_s = sum(float(j.get("wall_time_s", 0.0)) for j in jobs)
    wall = root / "wall_clock.json"
    sessions = json.loads(wall.read_text())["sessions"] if wall.is_file() else []
    text = f"the {len(jobs)} jobs ran for {job_s / 3600:.1f} h together"
    if sessions:
        w = max(int(sessions[-1].get("workers", 1)), 1)
        text += f" ({w} at a time: about {job_s / w / 3600:.1f} h of wall clock)"
    return text


def _jobs_commit(root: Path) -> str:
    pinned = root / "PINNED"
    if pinned.is_file():
        return f"; the jobs ran at commit `{pinned.read_text().strip()[:7]}` (`PINNED`)"
    return ""


def _commit() -> str:
    try:
        return subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
            cwd=Path(__file__).parent,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def write_paper_report(profile: Profile, layout: Layout) -> Path:
    """Write ``layout.root/report.md`` and its figures; returns the report's path."""
    root, figs = layout.root, layout.root / "figures"
    res = Results(profile, layout)
    ep, t1 = profile.episodes, profile.table_episodes
    seeds = ", ".join(map(str, profile.seeds))
    lines = [
        "# The paper's experiments, reproduced with deconav",
        "",
        f"Profile **{profile.name}** (training seeds {seeds}; {ep} held-out episodes per method "
        f"and scenario, suite seed 0). Generated {time.strftime('%Y-%m-%d %H:%M')} at commit "
        f"`{_commit()}`{_jobs_commit(root)} on {platform.machine()} with {_cpus()} CPUs; "
        f"{_timing(root)}. Command: `deconav reproduce"
        f"{' --quick' if profile.name == 'quick' else ''}"
        f"{' --profile smoke' if profile.name == 'smoke' else ''} --out {_shown(root)}`.",
        "",
        "Every number below is regenerated by the `deconav` command printed beside it; the "
        "whole job list is [`jobs.sh`](jobs.sh). Curves are means over seeds with a 95 % "
        "bootstrap band (min-max with fewer than 3 seeds); rates carry Wilson 95 % intervals.",
    ]
    if profile.name != "full":
        lines += [
            "",
            f"> The {profile.name} profile trains for a fraction of the full budgets: "
            "its numbers show the pipeline, not the methods' final quality.",
        ]
    claims: list[tuple[str, bool | None, str]] = []

    # -- Fig. 8 / 9 ------------------------------------------------------------------------------
    lines += ["", "## Fig. 8 and 9: PPO, PPO-S and PPO-SC on environment 1", ""]
    auc = {}
    for k, scenario in enumerate(("env1-static", "env1-dynamic")):
        algos = ("ppo", "ppo-s", "ppo-sc")
        ret = _curves(layout, profile, scenario, algos, "episode_return", smooth=5)
        suc = _curves(layout, profile, scenario, algos, "eval_success_rate")
        png = _figure(
            figs / f"fig{8 + k}-{scenario}.png",
            [
                (f"{scenario}: episode return (training)", ret, "episode return", False, None),
                (f"{scenario}: greedy success on evaluation episodes", suc, "success", True, None),
            ],
        )
        lines += [f"![Fig. {8 + k}]({png.relative_to(root)})", ""]
        auc[scenario] = {a: _auc(suc[LABEL[a]]) for a in algos}
    ppo_final = res.method("env1-static", "ppo", ep)
    if ppo_final:
        stays = (
            ppo_final["success_rate"] < 0.5
            and ppo_final["timeout_rate"] > ppo_final["collision_rate"]
        )
        claims.append(
            (
                "Plain PPO fails on env1-static and ends up staying in place (Fig. 8a).",
                stays,
                f"PPO success {_pct(ppo_final['success_rate'])} %, timeouts "
                f"{_pct(ppo_final['timeout_rate'])} %, collisions {_pct(ppo_final['collision_rate'])} %",
            )
        )
    for scenario, a in auc.items():
        claims.append(
            (
                f"PPO-SC learns faster than PPO-S on {scenario} (Fig. {8 if 'static' in scenario else 9}b).",
                *_faster(res, scenario, "ppo-sc", "ppo-s", a),
            )
        )

    # -- Fig. 10 ---------------------------------------------------------------------------------
    lines += ["## Fig. 10: PPO-S and PPO-SA, static and dynamic", ""]
    panels = []
    for scenario in ("env1-static", "env1-dynamic"):
        ret = _curves(layout, profile, scenario, ("ppo-s", "ppo-sa"), "episode_return", smooth=5)
        suc = _curves(layout, profile, scenario, ("ppo-s", "ppo-sa"), "eval_success_rate")
        panels += [
            (f"{scenario}: episode return", ret, "episode return", False, None),
            (f"{scenario}: greedy success", suc, "success", True, None),
        ]
        a = {"ppo-sa": _auc(suc["PPO-SA"]), "ppo-s": _auc(suc["PPO-S"])}
        claims.append(
            (
                f"PPO-SA learns faster than PPO-S on {scenario} (Fig. 10).",
                *_faster(res, scenario, "ppo-sa", "ppo-s", a),
            )
        )
    png = _figure(figs / "fig10.png", panels[:2])
    png2 = _figure(figs / "fig10-dynamic.png", panels[2:])
    lines += [
        f"![Fig. 10 static]({png.relative_to(root)})",
        "",
        f"![Fig. 10 dynamic]({png2.relative_to(root)})",
        "",
    ]

    # -- Fig. 11 / 12 ----------------------------------------------------------------------------
    lines += [
        "## Fig. 11 and 12: path-difference ratio (L - L*) / L* over training",
        "",
        "L* is the geodesic optimum (fast marching on the grid inflated by the collision "
        "radius); the planners, which do not train, are drawn as reference lines at their "
        "held-out ratio.",
        "",
    ]
    for k, (scenario, algos) in enumerate(
        (("env1-static", ("ppo-s", "ddpg")), ("env2-static", ("ppo-s", "ppo-sca", "ddpg")))
    ):
        ratio = _curves(layout, profile, scenario, algos, "eval_path_ratio")
        refs = {}
        for planner in PLANNERS[scenario]:
            s = res.method(scenario, planner, ep)
            refs[LABEL[planner]] = s["path_ratio_mean"] if s else None
        png = _figure(
            figs / f"fig{11 + k}-{scenario}.png",
            [
                (
                    f"{scenario}: path-difference ratio of successes",
                    ratio,
                    "(L - L*) / L*",
                    True,
                    refs,
                )
            ],
        )
        lines += [f"![Fig. {11 + k}]({png.relative_to(root)})", ""]
        ours = res.method(scenario, "ppo-s", ep)
        best_planner = min((v for v in refs.values() if v is not None), default=None)
        if ours and ours["path_ratio_mean"] is not None and best_planner is not None:
            claims.append(
                (
                    f"PPO-S finds shorter paths than the planners on {scenario} (Fig. {11 + k}).",
                    ours["path_ratio_mean"] < best_planner,
                    f"PPO-S {_pct(ours['path_ratio_mean'])} %, best planner {_pct(best_planner)} %",
                )
            )

    # -- Table I ---------------------------------------------------------------------------------
    lines += [
        "## Table I: success on static environment 2",
        "",
        f"Ours over {t1} trials (the paper's 50; trained methods: median over seeds, each "
        f"seed's in brackets) and over {ep} held-out episodes (pooled over seeds, Wilson 95 % "
        f"interval). The command evaluates seed 0 on the larger suite (`--episodes {t1}` gives "
        "the first column; replace `-s0` for the other seeds).",
        "",
        f"| method | paper (50 trials) | ours, {t1} trials | ours, {ep} episodes | command |",
        "|---|---|---|---|---|",
    ]
    table_methods = ("ppo-s", "ppo-sca", "ddpg", "astar", "rrt-connect", "rrt-star", "rrt")
    ours_best = {}
    for method in table_methods:
        small, big = res.method("env2-static", method, t1), res.method("env2-static", method, ep)
        paper = PAPER_TABLE_I.get(LABEL[method])
        ctrl = (
            _shown(layout.run("env2-static", method, profile.seeds[0]))
            if method in TRAINING["env2-static"]
            else method
        )
        cmd = f"`deconav eval env2-static {ctrl} --episodes {ep} --seed 0`"
        if small is None or big is None:
            lines.append(f"| {LABEL[method]} | {paper or '-'} | missing | missing | {cmd} |")
            continue
        seeds_txt = (
            ""
            if len(small["per_seed"]) == 1
            else " (" + ", ".join(_pct(x) for x in small["per_seed"]) + ")"
        )
        lo, hi = big["success_ci95"]
        lines.append(
            f"| {LABEL[method]} | {paper if paper is not None else '-'} | "
            f"{_pct(small['median'])}{seeds_txt} | {_pct(big['success_rate'])} "
            f"({_pct(lo)} - {_pct(hi)}) | {cmd} |"
        )
        ours_best[method] = big["success_rate"]
    if ours_best:
        rl = [m for m in ("ppo-s", "ppo-sca") if m in ours_best]
        best_rl = max(rl, key=ours_best.get) if rl else None
        others = {m: v for m, v in ours_best.items() if m not in rl}
        if best_rl:
            claims.append(
                (
                    "Our best PPO variant reaches the paper's 94 % on env2-static (Table I).",
                    ours_best[best_rl] >= 0.94,
                    f"{LABEL[best_rl]} {_pct(ours_best[best_rl])} % over {ep} episodes",
                )
            )
            if others:
                top = max(others, key=others.get)
                claims.append(
                    (
                        "PPO beats DDPG, A* and RRT on env2-static (Table I).",
                        ours_best[best_rl] > others[top],
                        f"{LABEL[best_rl]} {_pct(ours_best[best_rl])} %, best other {LABEL[top]} {_pct(others[top])} %",
                    )
                )

    # -- dynamic scenes ----------------------------------------------------------------------------
    lines += [
        "",
        "## Dynamic scenes: PPO-SA against planning once and replanning A*",
        "",
        "| scenario | method | success (95 % CI) | collision | timeout | command |",
        "|---|---|---|---|---|---|",
    ]
    for scenario in ("env1-dynamic", "env2-dynamic"):
        for method in ("ppo-sa", "astar", "astar-replan"):
            s = res.method(scenario, method, ep)
            ctrl = (
                _shown(layout.run(scenario, method, profile.seeds[0]))
                if method in TRAINING[scenario]
                else method
            )
            cmd = f"`deconav eval {scenario} {ctrl} --episodes {ep} --seed 0`"
            if s is None:
                lines.append(f"| {scenario} | {LABEL[method]} | missing | | | {cmd} |")
                continue
            lo, hi = s["success_ci95"]
            lines.append(
                f"| {scenario} | {LABEL[method]} | {_pct(s['success_rate'])} ({_pct(lo)} - "
                f"{_pct(hi)}) | {_pct(s['collision_rate'])} | {_pct(s['timeout_rate'])} | {cmd} |"
            )
        rl, rp = res.method(scenario, "ppo-sa", ep), res.method(scenario, "astar-replan", ep)
        if rl and rp:
            claims.append(
                (
                    f"PPO-SA copes with moving obstacles better than (replanning) A* on {scenario}.",
                    rl["success_rate"] > rp["success_rate"],
                    f"PPO-SA {_pct(rl['success_rate'])} %, replanning A* {_pct(rp['success_rate'])} %",
                )
            )

    lines += _aggregate_section(res)

    # -- every evaluation --------------------------------------------------------------------------
    lines += [
        "",
        f"## Every evaluation ({ep} held-out episodes)",
        "",
        "| scenario | method | success (95 % CI) | collision | timeout | path ratio |",
        "|---|---|---|---|---|---|",
    ]
    for scenario in TRAINING:
        for method in (*TRAINING[scenario], *PLANNERS.get(scenario, ())):
            s = res.method(scenario, method, ep)
            if s is None:
                continue
            lo, hi = s["success_ci95"]
            lines.append(
                f"| {scenario} | {LABEL[method]} | {_pct(s['success_rate'])} ({_pct(lo)} - {_pct(hi)}) "
                f"| {_pct(s['collision_rate'])} | {_pct(s['timeout_rate'])} | {_pct(s['path_ratio_mean'])} |"
            )

    # -- claims ------------------------------------------------------------------------------------
    lines += ["", "## Which of the paper's claims held", ""]
    words = {True: "held", False: "did not hold", None: "not measurable"}
    for claim, held, evidence in claims:
        verdict = words.get(held, held)  # or "inconclusive": the runs cannot tell
        lines.append(f"- **{verdict}**: {claim} ({evidence})")

    # -- pictures ----------------------------------------------------------------------------------
    lines += ["", "## One episode per method (episode seed 1)", ""]
    for scenario, methods in PICTURES.items():
        cells = []
        for method in methods:
            pic = layout.picture(scenario, method)
            if pic.is_file():
                cells.append(f"![{LABEL[method]} on {scenario}]({pic.relative_to(root)})")
        lines += [
            f"**{scenario}**: " + ", ".join(LABEL[m] for m in methods),
            "",
            " ".join(cells),
            "",
        ]

    report = root / "report.md"
    report.write_text("\n".join(lines) + "\n")
    return report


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


def _faster(res: Results, scenario: str, x: str, y: str, auc: dict):
    """Verdict and evidence for "x learns faster than y": P(a run of x has the higher area under
    its greedy-success curve) with rliable's interval; inconclusive when it straddles 1/2."""
    sx = _run_scores(res, scenario, x, "auc")
    sy = _run_scores(res, scenario, y, "auc")
    means = f"mean greedy success over training: {LABEL[x]} {_pct(auc[x])} %, {LABEL[y]} {_pct(auc[y])} %"
    if sx is None or sy is None:
        return None, means
    p = agg.probability_of_improvement(np.c_[sx], np.c_[sy])
    v = agg.verdict(p)
    return ("inconclusive" if v is None else v), (
        f"{means}; P({LABEL[x]} > {LABEL[y]}) = {p.value:.2f} ({p.low:.2f} - {p.high:.2f}) over "
        f"{len(sx)} seeds each"
    )


def _aggregate_section(res: Results) -> list[str]:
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

    def est(e: agg.Estimate, pct: bool = True) -> str:
        if pct:
            return f"{_pct(e.value)} ({_pct(e.low)} - {_pct(e.high)})"
        return f"{e.value:.2f} ({e.low:.2f} - {e.high:.2f})"

    for algo in ENV1_ALGOS:
        if algo not in final or algo not in speed:
            continue
        p = {
            kind: (
                "-"
                if algo == "ppo-s" or "ppo-s" not in matrices[kind]
                else est(agg.probability_of_improvement(mats[algo], mats["ppo-s"]), pct=False)
            )
            for kind, mats in matrices.items()
        }
        lines.append(
            f"| {LABEL[algo]} | {est(final[algo][0])} | {est(final[algo][1])} | "
            f"{est(speed[algo][0])} | {p['final']} | {p['auc']} |"
        )
    return lines


def _cpus() -> int:
    import os

    return os.cpu_count() or 1

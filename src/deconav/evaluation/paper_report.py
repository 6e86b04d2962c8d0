"""The report of ``deconav reproduce``: the paper's figures and Table I beside ours, and which of
its claims held. Everything here reads files the jobs wrote (runs' ``metrics.csv``, evaluation
JSON, pictures); nothing is trained or evaluated here, so the report can be rebuilt at will."""

from __future__ import annotations

import json
import platform
import subprocess
import time
from pathlib import Path

import numpy as np

from deconav.evaluation.curves import Curve, aggregate, plot_curves
from deconav.evaluation.generalisation_report import generalisation_section
from deconav.evaluation.paper_plan import (
    LABEL,
    PAPER_TABLE_I,
    PICTURES,
    PLANNERS,
    TRAINING,
    Layout,
    Profile,
    shipped_models,
)
from deconav.evaluation.paper_results import Results, aggregate_section, faster, pct

_SHIPPED_NOTE = "map-based cues in the observation; recipe in its info.json"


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


class _Report:
    """What every section of the report reads, and the paper's claims they have checked so far
    (``(claim, held, evidence)``; held is True, False, None when not measurable, or
    ``"inconclusive"``)."""

    def __init__(self, profile: Profile, layout: Layout):
        self.profile, self.layout = profile, layout
        self.root, self.figs = layout.root, layout.root / "figures"
        self.res = Results(profile, layout)
        self.ep, self.t1 = profile.episodes, profile.table_episodes
        self.claims: list[tuple[str, bool | str | None, str]] = []

    def curves(self, scenario: str, algos, column: str, smooth: int = 1):
        return _curves(self.layout, self.profile, scenario, algos, column, smooth=smooth)

    def controller(self, scenario: str, method: str) -> str:
        """What ``deconav eval`` takes for ``method``: seed 0's run, or the planner's name."""
        if method in TRAINING[scenario]:
            return _shown(self.layout.run(scenario, method, self.profile.seeds[0]))
        return method


def write_paper_report(profile: Profile, layout: Layout, generalist: Path | None = None) -> Path:
    """Write ``layout.root/report.md`` and its figures; returns the report's path.
    ``generalist``: the model directory of the generalisation section (None: not evaluated)."""
    r = _Report(profile, layout)
    lines = _header(r)
    lines += _fig8_9(r)
    lines += _fig10(r)
    lines += _fig11_12(r)
    lines += _table_i(r)
    lines += _dynamic(r)
    shown = _shown(generalist) if generalist is not None else None
    lines += generalisation_section(layout, profile.held_out_episodes, shown)
    lines += aggregate_section(r.res)
    lines += _every_evaluation(r)
    lines += _claims_held(r)  # after every section that checks a claim
    lines += _pictures(r)
    report = r.root / "report.md"
    report.write_text("\n".join(lines) + "\n")
    return report


def _header(r: _Report) -> list[str]:
    profile, root = r.profile, r.root
    seeds = ", ".join(map(str, profile.seeds))
    lines = [
        "# The paper's experiments, reproduced with deconav",
        "",
        f"Profile **{profile.name}** (training seeds {seeds}; {r.ep} held-out episodes per method "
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
    return lines


def _fig8_9(r: _Report) -> list[str]:
    """Fig. 8 and 9: PPO, PPO-S and PPO-SC on environment 1; plain PPO stays in place, PPO-SC
    learns faster than PPO-S."""
    lines = ["", "## Fig. 8 and 9: PPO, PPO-S and PPO-SC on environment 1", ""]
    auc = {}
    for k, scenario in enumerate(("env1-static", "env1-dynamic")):
        algos = ("ppo", "ppo-s", "ppo-sc")
        ret = r.curves(scenario, algos, "episode_return", smooth=5)
        suc = r.curves(scenario, algos, "eval_success_rate")
        png = _figure(
            r.figs / f"fig{8 + k}-{scenario}.png",
            [
                (f"{scenario}: episode return (training)", ret, "episode return", False, None),
                (f"{scenario}: greedy success on evaluation episodes", suc, "success", True, None),
            ],
        )
        lines += [f"![Fig. {8 + k}]({png.relative_to(r.root)})", ""]
        auc[scenario] = {a: _auc(suc[LABEL[a]]) for a in algos}
    ppo_final = r.res.method("env1-static", "ppo", r.ep)
    if ppo_final:
        stays = (
            ppo_final["success_rate"] < 0.5
            and ppo_final["timeout_rate"] > ppo_final["collision_rate"]
        )
        r.claims.append(
            (
                "Plain PPO fails on env1-static and ends up staying in place (Fig. 8a).",
                stays,
                f"PPO success {pct(ppo_final['success_rate'])} %, timeouts "
                f"{pct(ppo_final['timeout_rate'])} %, collisions {pct(ppo_final['collision_rate'])} %",
            )
        )
    for scenario, a in auc.items():
        r.claims.append(
            (
                f"PPO-SC learns faster than PPO-S on {scenario} (Fig. {8 if 'static' in scenario else 9}b).",
                *faster(r.res, scenario, "ppo-sc", "ppo-s", a),
            )
        )
    return lines


def _fig10(r: _Report) -> list[str]:
    """Fig. 10: PPO-S and PPO-SA, static and dynamic; PPO-SA learns faster."""
    lines = ["## Fig. 10: PPO-S and PPO-SA, static and dynamic", ""]
    panels = []
    for scenario in ("env1-static", "env1-dynamic"):
        ret = r.curves(scenario, ("ppo-s", "ppo-sa"), "episode_return", smooth=5)
        suc = r.curves(scenario, ("ppo-s", "ppo-sa"), "eval_success_rate")
        panels += [
            (f"{scenario}: episode return", ret, "episode return", False, None),
            (f"{scenario}: greedy success", suc, "success", True, None),
        ]
        a = {"ppo-sa": _auc(suc["PPO-SA"]), "ppo-s": _auc(suc["PPO-S"])}
        r.claims.append(
            (
                f"PPO-SA learns faster than PPO-S on {scenario} (Fig. 10).",
                *faster(r.res, scenario, "ppo-sa", "ppo-s", a),
            )
        )
    png = _figure(r.figs / "fig10.png", panels[:2])
    png2 = _figure(r.figs / "fig10-dynamic.png", panels[2:])
    return lines + [
        f"![Fig. 10 static]({png.relative_to(r.root)})",
        "",
        f"![Fig. 10 dynamic]({png2.relative_to(r.root)})",
        "",
    ]


def _fig11_12(r: _Report) -> list[str]:
    """Fig. 11 and 12: the path-difference ratio over training, the planners as reference
    lines; PPO-S finds shorter paths than the planners."""
    lines = [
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
        ratio = r.curves(scenario, algos, "eval_path_ratio")
        refs = {}
        for planner in PLANNERS[scenario]:
            s = r.res.method(scenario, planner, r.ep)
            refs[LABEL[planner]] = s["path_ratio_mean"] if s else None
        title = f"{scenario}: path-difference ratio of successes"
        png = _figure(
            r.figs / f"fig{11 + k}-{scenario}.png", [(title, ratio, "(L - L*) / L*", True, refs)]
        )
        lines += [f"![Fig. {11 + k}]({png.relative_to(r.root)})", ""]
        ours = r.res.method(scenario, "ppo-s", r.ep)
        best_planner = min((v for v in refs.values() if v is not None), default=None)
        if ours and ours["path_ratio_mean"] is not None and best_planner is not None:
            r.claims.append(
                (
                    f"PPO-S finds shorter paths than the planners on {scenario} (Fig. {11 + k}).",
                    ours["path_ratio_mean"] < best_planner,
                    f"PPO-S {pct(ours['path_ratio_mean'])} %, best planner {pct(best_planner)} %",
                )
            )
    return lines


def _table_i(r: _Report) -> list[str]:
    """Table I: success on env2-static beside the paper's; our best PPO variant reaches 94 %
    and beats DDPG, A* and RRT."""
    ep, t1 = r.ep, r.t1
    lines = [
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
    ours_best = {}
    for method in ("ppo-s", "ppo-sca", "ddpg", "astar", "rrt-connect", "rrt-star", "rrt"):
        small, big = (
            r.res.method("env2-static", method, t1),
            r.res.method("env2-static", method, ep),
        )
        paper = PAPER_TABLE_I.get(LABEL[method])
        cmd = f"`deconav eval env2-static {r.controller('env2-static', method)} --episodes {ep} --seed 0`"
        if small is None or big is None:
            lines.append(f"| {LABEL[method]} | {paper or '-'} | missing | missing | {cmd} |")
            continue
        seeds_txt = (
            ""
            if len(small["per_seed"]) == 1
            else " (" + ", ".join(pct(x) for x in small["per_seed"]) + ")"
        )
        lo, hi = big["success_ci95"]
        lines.append(
            f"| {LABEL[method]} | {paper if paper is not None else '-'} | "
            f"{pct(small['median'])}{seeds_txt} | {pct(big['success_rate'])} "
            f"({pct(lo)} - {pct(hi)}) | {cmd} |"
        )
        ours_best[method] = big["success_rate"]
    rl = [m for m in ("ppo-s", "ppo-sca") if m in ours_best]
    if not rl:
        return lines
    best_rl = max(rl, key=ours_best.get)
    others = {m: v for m, v in ours_best.items() if m not in rl}
    r.claims.append(
        (
            "Our best PPO variant reaches the paper's 94 % on env2-static (Table I).",
            ours_best[best_rl] >= 0.94,
            f"{LABEL[best_rl]} {pct(ours_best[best_rl])} % over {ep} episodes",
        )
    )
    if others:
        top = max(others, key=others.get)
        r.claims.append(
            (
                "PPO beats DDPG, A* and RRT on env2-static (Table I).",
                ours_best[best_rl] > others[top],
                f"{LABEL[best_rl]} {pct(ours_best[best_rl])} %, best other {LABEL[top]} {pct(others[top])} %",
            )
        )
    return lines


def _dynamic(r: _Report) -> list[str]:
    """The dynamic scenes: PPO-SA against planning once and replanning A* (and the shipped
    models beyond the paper); PPO-SA copes better than replanning A*."""
    ep = r.ep
    lines = [
        "",
        "## Dynamic scenes: PPO-SA against planning once and replanning A*",
        "",
        "| scenario | method | success (95 % CI) | collision | timeout | command |",
        "|---|---|---|---|---|---|",
    ]
    for scenario in ("env1-dynamic", "env2-dynamic"):
        rows = [  # (label, summary, controller argument)
            (LABEL[m], r.res.method(scenario, m, ep), r.controller(scenario, m))
            for m in ("ppo-sa", "astar", "astar-replan")
        ]
        for name, shipped, path in shipped_models(scenario):
            label = f"{LABEL[name]} (shipped, beyond the paper: {_SHIPPED_NOTE})"
            rows.append((label, r.res.one(scenario, shipped, ep), _shown(path)))
        for label, s, ctrl in rows:
            cmd = f"`deconav eval {scenario} {ctrl} --episodes {ep} --seed 0`"
            if s is None:
                lines.append(f"| {scenario} | {label} | missing | | | {cmd} |")
                continue
            lo, hi = s["success_ci95"]
            lines.append(
                f"| {scenario} | {label} | {pct(s['success_rate'])} ({pct(lo)} - "
                f"{pct(hi)}) | {pct(s['collision_rate'])} | {pct(s['timeout_rate'])} | {cmd} |"
            )
        rl, rp = r.res.method(scenario, "ppo-sa", ep), r.res.method(scenario, "astar-replan", ep)
        if rl and rp:
            r.claims.append(
                (
                    f"PPO-SA copes with moving obstacles better than (replanning) A* on {scenario}.",
                    rl["success_rate"] > rp["success_rate"],
                    f"PPO-SA {pct(rl['success_rate'])} %, replanning A* {pct(rp['success_rate'])} %",
                )
            )
    return lines


def _every_evaluation(r: _Report) -> list[str]:
    lines = [
        "",
        f"## Every evaluation ({r.ep} held-out episodes)",
        "",
        "| scenario | method | success (95 % CI) | collision | timeout | path ratio |",
        "|---|---|---|---|---|---|",
    ]
    for scenario in TRAINING:
        for method in (*TRAINING[scenario], *PLANNERS.get(scenario, ())):
            s = r.res.method(scenario, method, r.ep)
            if s is None:
                continue
            lo, hi = s["success_ci95"]
            lines.append(
                f"| {scenario} | {LABEL[method]} | {pct(s['success_rate'])} ({pct(lo)} - {pct(hi)}) "
                f"| {pct(s['collision_rate'])} | {pct(s['timeout_rate'])} | {pct(s['path_ratio_mean'])} |"
            )
    return lines


def _claims_held(r: _Report) -> list[str]:
    lines = ["", "## Which of the paper's claims held", ""]
    words = {True: "held", False: "did not hold", None: "not measurable"}
    for claim, held, evidence in r.claims:
        verdict = words.get(held, held)  # or "inconclusive": the runs cannot tell
        lines.append(f"- **{verdict}**: {claim} ({evidence})")
    return lines


def _pictures(r: _Report) -> list[str]:
    lines = ["", "## One episode per method (episode seed 1)", ""]
    for scenario, methods in PICTURES.items():
        cells = []
        for method in methods:
            pic = r.layout.picture(scenario, method)
            if pic.is_file():
                cells.append(f"![{LABEL[method]} on {scenario}]({pic.relative_to(r.root)})")
        lines += [
            f"**{scenario}**: " + ", ".join(LABEL[m] for m in methods),
            "",
            " ".join(cells),
            "",
        ]
    return lines


def _cpus() -> int:
    import os

    return os.cpu_count() or 1

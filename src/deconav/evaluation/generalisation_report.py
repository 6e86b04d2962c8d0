"""The generalisation section of ``deconav reproduce``'s report (issue 23): the generalist
policy beside A* with the tracker and replanning A*, each planning on the known plan and on the
true map, on the same held-out episodes of every scenario of ``GENERALISATION_SUITE``; the bars,
and where the generalist loses. It reads the evaluation JSON the jobs wrote, nothing else."""

from __future__ import annotations

import json

from deconav.evaluation.paper_plan import (
    BASELINE,
    GENERALISATION_LABEL,
    GENERALISATION_METHODS,
    GENERALISATION_SEED,
    GENERALISATION_SUITE,
    Layout,
)
from deconav.evaluation.paper_results import pct


def _cell(s: dict | None) -> str:
    if s is None:
        return "missing"
    lo, hi = s["success_ci95"]
    return f"{pct(s['success_rate'])} ({pct(lo)} - {pct(hi)})"


def generalisation_section(layout: Layout, episodes: int, generalist: str | None) -> list[str]:
    """The section's lines.

    Args:
        layout: where the reproduction's files are.
        episodes: episodes per method and scenario (the profile's ``held_out_episodes``).
        generalist: the generalist model directory as the commands show it; None: no generalist
            was evaluated (the row says how to give one).
    """
    names = [h.scenario for h in GENERALISATION_SUITE]
    results = {
        (sc, m): _read(layout, sc, m, episodes) for sc in names for m in GENERALISATION_METHODS
    }
    lines = [
        "",
        "## Generalisation: held-out floors and rooms never trained on (issue 23)",
        "",
        f"Every row runs the same {episodes} episodes of each scenario: episode seeds "
        f"{GENERALISATION_SEED:_} .. {GENERALISATION_SEED + episodes - 1:_} (on the sites, "
        "floors no training run draws; the generalist never trained on the other scenarios). "
        "Success (%) with its Wilson 95 % interval. *Known plan*: the planner is given the "
        "walls, columns and doors (`Scenario.known_plan`) and sees clutter and people only "
        "through its lidar, as the generalist does; *true map*: it is given the clutter too, "
        "which no robot is (on the paper's rooms and floor20-far the two maps are the same).",
        "",
        "| method | " + " | ".join(names) + " | command (SCENARIO: each column) |",
        "|---|" + "---|" * (len(names) + 1),
        "| bar for the generalist | "
        + " | ".join(f">= {pct(h.bar)}" for h in GENERALISATION_SUITE)
        + " | |",
    ]
    for method in GENERALISATION_METHODS:
        controller = method if method != "generalist" else generalist
        label = GENERALISATION_LABEL[method]
        if controller is None:
            note = "not evaluated: no model at `models/sites/generalist`; `--generalist DIR`"
            lines.append(f"| {label} | " + " | ".join("-" for _ in names) + f" | {note} |")
            continue
        cells = " | ".join(_cell(results[sc, method]) for sc in names)
        cmd = (f"`deconav eval SCENARIO {controller} --episodes {episodes} "
               f"--seed {GENERALISATION_SEED}`")  # fmt: skip
        lines.append(f"| {label} | {cells} | {cmd} |")
    if generalist is not None:
        lines += ["", *_losses(results)]
    return lines


def _read(layout: Layout, scenario: str, method: str, episodes: int) -> dict | None:
    path = layout.held_out_json(scenario, method, episodes)
    return json.loads(path.read_text()) if path.is_file() else None


def _losses(results: dict) -> list[str]:
    """Where the generalist misses its bar, and where it does worse than the baseline
    (replanning A* on the known plan): clearly (the intervals apart) or within them."""
    base = GENERALISATION_LABEL[BASELINE]
    lines = [f"**Where the generalist loses** (its bars, and {base}, the honest baseline):", ""]
    for held in GENERALISATION_SUITE:
        g, b = results[held.scenario, "generalist"], results[held.scenario, BASELINE]
        if g is None or b is None:
            lines.append(f"- {held.scenario}: not measured")
            continue
        rate, other = g["success_rate"], b["success_rate"]
        said = []
        if rate < held.bar:
            said.append(f"below its bar ({pct(rate)} % < {pct(held.bar)} %)")
        if rate < other:
            apart = g["success_ci95"][1] < b["success_ci95"][0]
            how = "clearly, the intervals apart" if apart else "within the intervals"
            said.append(f"behind {base} ({pct(rate)} % < {pct(other)} %, {how})")
        verdict = "; ".join(said) if said else (
            f"meets its bar and {base} ({pct(rate)} %, {pct(other)} %)"
        )  # fmt: skip
        lines.append(f"- {held.scenario} ({held.what}): {verdict}")
    return lines
